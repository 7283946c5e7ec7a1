// The fused body trajectory: IMU-rate states (smoothed in offline mode)
// with pose covariances, queried at arbitrary times.
//
//   fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, opt, &report);
//   if (traj.Covers(t_ns)) {
//     Rigid3d world_from_body = traj.WorldFromBody(t_ns);
//     fusion::PoseWithCovariance p = traj.BodyAt(t_ns);   // + velocity, 6x6 covariance
//   }
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "orthofuse/fusion/types.h"
#include "orthofuse/geometry/rigid3.h"

namespace orthofuse {
namespace fusion {

class FusedTrajectory {
 public:
  // The body state at one IMU sample time.
  struct Sample {
    int64_t t_ns = 0;
    Eigen::Quaterniond world_from_body = Eigen::Quaterniond::Identity();
    Eigen::Vector3d p_in_world = Eigen::Vector3d::Zero();  // m
    Eigen::Vector3d v_in_world = Eigen::Vector3d::Zero();  // m/s
  };
  // Uncertainty and biases at a covariance node (a subset of the sample
  // times, at least every FusionOptions::max_node_interval_s). Between two
  // nodes a and b the pose covariance is interpolated linearly from
  // a.covariance_after to b.covariance_before (they differ in the forward
  // filter, where a GNSS update shrinks it; equal when smoothed).
  struct Node {
    int64_t t_ns = 0;
    // 6x6 of [rotation error (rad, world frame), position (m)].
    Eigen::Matrix<double, 6, 6> covariance_before = Eigen::Matrix<double, 6, 6>::Identity();
    Eigen::Matrix<double, 6, 6> covariance_after = Eigen::Matrix<double, 6, 6>::Identity();
    Eigen::Vector3d velocity_sigma_mps = Eigen::Vector3d::Zero();  // 1-sigma, world axes
    Eigen::Vector3d gyro_bias_radps = Eigen::Vector3d::Zero();     // body frame
    Eigen::Vector3d accel_bias_mps2 = Eigen::Vector3d::Zero();     // body frame
  };

  FusedTrajectory() = default;
  // Samples strictly increasing in time (>= 2); nodes increasing, the first
  // at the first sample time and the last at the last one. Checked.
  FusedTrajectory(std::vector<Sample> samples, std::vector<Node> nodes, bool smoothed);

  bool empty() const { return samples_.empty(); }
  int64_t start_t_ns() const { return samples_.empty() ? 0 : samples_.front().t_ns; }
  int64_t end_t_ns() const { return samples_.empty() ? 0 : samples_.back().t_ns; }
  bool Covers(int64_t t_ns) const { return !samples_.empty() && t_ns >= start_t_ns() && t_ns <= end_t_ns(); }
  bool smoothed() const { return smoothed_; }

  // Pose of the body at t_ns: slerp of the attitude and cubic Hermite
  // interpolation of the position (with the velocities) between the two
  // enclosing samples. Throws std::out_of_range if !Covers(t_ns).
  Rigid3d WorldFromBody(int64_t t_ns) const;
  // The same with the velocity and the interpolated 6x6 covariance.
  PoseWithCovariance BodyAt(int64_t t_ns) const;
  // Angular velocity of the body at t_ns, world frame, rad/s (from the
  // attitude of the enclosing samples). Throws like WorldFromBody.
  Eigen::Vector3d AngularVelocityInWorld(int64_t t_ns) const;
  // Estimated IMU biases at t_ns (interpolated between nodes).
  Eigen::Vector3d GyroBiasAt(int64_t t_ns) const;
  Eigen::Vector3d AccelBiasAt(int64_t t_ns) const;

  const std::vector<Sample>& samples() const { return samples_; }
  const std::vector<Node>& nodes() const { return nodes_; }

 private:
  // Index i with samples_[i].t_ns <= t_ns < samples_[i + 1].t_ns (the last
  // interval includes its end) and the fraction in it.
  size_t Locate(int64_t t_ns, double* alpha) const;
  size_t LocateNode(int64_t t_ns, double* alpha) const;
  void CheckCovers(int64_t t_ns) const;

  std::vector<Sample> samples_;
  std::vector<Node> nodes_;
  bool smoothed_ = false;
};

}  // namespace fusion
}  // namespace orthofuse
