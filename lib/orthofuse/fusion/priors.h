// Prior poses of the rigidly mounted sensors from the fused body
// trajectory, and their files.
//
// world_from_sensor = world_from_body(t) * body_from_sensor. The covariance
// is propagated through the extrinsic, which is taken as exact: with the
// world-frame rotation error dtheta (shared by body and sensor) and the
// sensor origin p_s = p_b + R_wb t_bs,
//   [dtheta; dp_s] = J [dtheta; dp_b],  J = [[I, 0], [-[R_wb t_bs]x, I]],
//   Sigma_s = J Sigma_b J'.
// The sensor velocity is v_b + w_world x (R_wb t_bs).
#pragma once

#include <string>
#include <vector>

#include "orthofuse/fusion/trajectory.h"
#include "orthofuse/fusion/types.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace fusion {

// Pose of a sensor at t_ns. Throws std::out_of_range outside the trajectory.
PoseWithCovariance SensorPose(const FusedTrajectory& trajectory, int64_t t_ns,
                              const Rigid3d& body_from_sensor);

// One world_from_cam prior per flight.cam.frames entry (same order), at
// CameraFrame::t_ns (the common clock: cam0 time_offset_ns already applied).
std::vector<PoseWithCovariance> CameraPriors(const Flight& flight, const FusedTrajectory& trajectory);

// One world_from_radar prior per flight.radar->scans entry; empty when the
// flight has no radar.
std::vector<PoseWithCovariance> RadarPriors(const Flight& flight, const FusedTrajectory& trajectory);

// Output file names inside the output folder.
constexpr const char* kPriorTrajectoryFile = "prior_trajectory.txt";
constexpr const char* kPriorSigmasFile = "prior_sigmas.csv";

// Writes, each atomically:
//  - out_dir/prior_trajectory.txt: TUM format, one line per frame,
//    "t_seconds tx ty tz qx qy qz qw", camera-to-world (world_from_cam),
//    world = ENU at frame.origin(); t exact to the nanosecond; '#' header
//    lines name the origin;
//  - out_dir/prior_sigmas.csv: "#frame,timestamp [ns],filename,sigma_e [m],
//    sigma_n [m],sigma_u [m],sigma_rot_e [deg],sigma_rot_n [deg],
//    sigma_rot_u [deg]": 1-sigma of the camera position and of the rotation
//    error about the world E, N, U axes (sigma_rot_u ~ yaw).
// out_dir is created if missing. cams.size() must equal the frame count.
void WriteCameraPriors(const Flight& flight, const LocalFrame& frame,
                       const std::vector<PoseWithCovariance>& cams, const std::string& out_dir);

// Reads the two files back (as written by WriteCameraPriors): poses with a
// diagonal covariance from the sigmas. Throws InputError naming the file
// and line on malformed content, or a sigma row that does not match the
// trajectory row.
std::vector<PoseWithCovariance> ReadCameraPriors(const std::string& out_dir);

// "1234.000000123" for t_ns = 1234000000123 (exact, any sign).
std::string FormatSecondsExact(int64_t t_ns);

}  // namespace fusion
}  // namespace orthofuse
