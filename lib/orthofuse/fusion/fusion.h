// GNSS/IMU fusion: an error-state EKF (position, velocity, attitude, gyro and
// accelerometer biases) with a backward RTS smoothing pass, and the prior
// pose of every camera frame and radar scan.
//
// CONTRACT (other modules code against these names; extend, do not rename):
//   fusion::FusionOptions opt;                 // Validate() == "" when usable
//   fusion::FusionReport report;
//   fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, opt, &report);
//   Rigid3d world_from_body = traj.WorldFromBody(t_ns);
//   fusion::PoseWithCovariance p = traj.BodyAt(t_ns);
//   std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(flight, traj);
//   fusion::WriteCameraPriors(flight, frame, cams, out_dir);   // TUM + sigma CSV
//
// Algorithm (FuseFlight):
//  1. Initialisation at the first usable GNSS fix: roll and pitch from the
//     mean specific force (gravity), yaw from the dual-antenna heading, or,
//     without one, from the GNSS track once the drone moves (carried back to
//     the start by the gyro); velocity from the first fixes; position from
//     the first fix minus the lever arm.
//  2. Forward pass at the IMU rate: strapdown mechanisation in ENU with
//     gravity, covariance propagation of the 15-dim error state (ekf.h) in
//     20 ms blocks, and at each GNSS epoch (at the nearest IMU sample, the
//     time difference compensated) a position update (lever arm, per-fix
//     sigmas) and a heading update, both chi-square gated. Through GNSS
//     dropouts the filter coasts on the IMU.
//  3. Backward pass (offline mode): Rauch-Tung-Striebel on the error state
//     over the covariance nodes (Rauch, Tung, Striebel, AIAA J. 3(8), 1965;
//     error-state form as in Sola 2017), and inside each node interval the
//     exact fixed-interval smoothing of the IMU-rate states by the adjoint
//     recursion dx_j = P_j Phi(k+1, j)' P_{k+1|k}^-1 dx_{k+1} evaluated with
//     matrix-vector products only (see fuse_flight.cc).
// Reported covariances add the GNSS fixes' own sigma to the position block
// (FusionOptions::Gnss::correlated_error_fraction): receiver errors are
// time-correlated, and the filter's covariance alone would state the
// precision, not the accuracy.
#pragma once

#include <vector>

#include "orthofuse/fusion/options.h"
#include "orthofuse/fusion/priors.h"
#include "orthofuse/fusion/trajectory.h"
#include "orthofuse/fusion/types.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace fusion {

// Fuses flight.imu and flight.gnss into the body trajectory, world = ENU
// of `frame`. `report` (may be null) receives the counts, gaps and warnings.
//
// Throws OptionsError if options.Validate() fails, and InputError (naming
// flight.root + "/imu0/data.csv" or "/gnss0/data.csv") when the IMU has
// fewer than two samples, non-increasing or non-finite samples, does not
// cover the camera frames ("no IMU samples before the first frame"), when
// there is no valid GNSS fix, or when the attitude cannot be initialised
// before the first frame (no heading and no motion).
FusedTrajectory FuseFlight(const Flight& flight, const LocalFrame& frame, const FusionOptions& options,
                           FusionReport* report);

// The file a message about a sensor of `flight` names: flight.root + "/" +
// relative ("<in-memory flight NAME>/relative" for in-memory flights).
std::string FlightFilePath(const Flight& flight, const std::string& relative);

}  // namespace fusion
}  // namespace orthofuse
