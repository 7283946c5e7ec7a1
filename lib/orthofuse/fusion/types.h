// Plain data types of the fusion module.
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "orthofuse/geometry/rigid3.h"

namespace orthofuse {
namespace fusion {

// A pose at one time with its uncertainty.
//
// The rotation error is a small rotation vector in the WORLD frame (left
// perturbation): world_from_x_true = Exp(dtheta) * world_from_x, and the
// position error is dp = p_true - p, both in W. `covariance` is the 6x6
// covariance of [dtheta (rad), dp (m)] in that order.
struct PoseWithCovariance {
  int64_t t_ns = 0;
  Rigid3d world_from_x;                                         // x = body, camera or radar, by context
  Eigen::Vector3d velocity_in_world = Eigen::Vector3d::Zero();  // m/s, of the frame x origin
  // 6x6 covariance of [rotation error (rad, world frame), position (m)].
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();
};

}  // namespace fusion
}  // namespace orthofuse
