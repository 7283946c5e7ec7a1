// Sensor models of the simulator (internal): each fills its part of the
// Flight and the Truth from the flight plan, with its own random stream.
#pragma once

#include "orthofuse/sim/simulator.h"
#include "orthofuse/sim/trajectory.h"

namespace orthofuse {
namespace sim {
namespace internal {

// 200 Hz IMU: exact body rate and specific force + constant-plus-random-walk
// biases (initial gyro ~N(0, 0.002 rad/s), accel ~N(0, 0.05 m/s^2) per axis)
// + white noise sigma = density * sqrt(rate). Fills flight->imu and the
// truth body states and biases at every IMU sample.
void SimulateImu(const SimOptions& options, const FlightPlan& plan, Flight* flight, Truth* truth);

// 10 Hz GNSS antenna positions and dual-antenna heading.
//  RTK fixed: white (0.7, 0.7, 1.2) cm + Gauss-Markov (0.8, 0.8, 1.5) cm,
//    tau 20 s; reported sigma (1.2, 1.2, 2.0) cm, fix 4.
//  RTK float (rtk_float_s in the middle of strip 0): + Gauss-Markov
//    (15, 15, 25) cm, tau 4 s, starting at 0; reported (25, 25, 40) cm, fix 5.
//  Single: Gauss-Markov (1.5, 1.5, 2.5) m, tau 60 s + white (0.3, 0.3, 0.5)
//    m; reported (1.53, 1.53, 2.55) m, fix 1.
//  Dropout (both modes, gnss_dropout_s in the middle of strip 1, or late in
//    strip 0 for single-strip flights): fix 0, NaN position and heading.
//  Heading: white 0.25 deg (0.35 in RTK float) + Gauss-Markov 0.05 deg
//    (tau 100 s); reported 0.3 deg (0.45 in RTK float), conservative like
//    real receivers; NaN when options.heading is false.
void SimulateGnss(const SimOptions& options, const FlightPlan& plan, Flight* flight, Truth* truth);

// 20 Hz radar scans of ~radar_points_per_scan points: 6 % clutter (uniform
// in the FOV, range 2-120 m, SNR 3-10 dB), 4 % multipath (1.5-8 m behind the
// ground hit, i.e. below ground), the rest ray-cast against the scene
// (ground, tree crowns - 30 % of them penetrate to the ground -, roofs; in
// crop parcels 40 % of the ground rays return from the crop canopy at 50-100 %
// of the crop height). Noise: range 6 cm, azimuth and elevation 0.5 deg,
// doppler 5 cm/s. Directions are uniform in (azimuth, elevation).
void SimulateRadar(const SimOptions& options, const FlightPlan& plan, const Scene& scene, Flight* flight,
                   Truth* truth);

}  // namespace internal
}  // namespace sim
}  // namespace orthofuse
