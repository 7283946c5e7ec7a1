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
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace fusion {

struct PoseWithCovariance {
  int64_t t_ns = 0;
  Rigid3d world_from_x;                 // x = body or camera, by context
  Eigen::Vector3d velocity_in_world = Eigen::Vector3d::Zero();
  // 6x6 covariance of [rotation error (rad, world frame), position (m)].
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();
};

struct FusionOptions;   // defined in ekf.h by the fusion module
struct FusionReport;

}  // namespace fusion
}  // namespace orthofuse
