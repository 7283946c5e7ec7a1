// Flight plan and smooth body trajectory of a simulated flight (internal).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "orthofuse/sim/bspline.h"
#include "orthofuse/sensor/camera.h"
#include "orthofuse/sim/simulator.h"

namespace orthofuse {
namespace sim {
namespace internal {

constexpr double kGravity = 9.80665;              // m/s^2
constexpr int64_t kClockEpochNs = 1700000000000000000;  // trajectory time 0 on the common clock

struct BodyState {
  Eigen::Vector3d p_in_world = Eigen::Vector3d::Zero();  // m
  Eigen::Vector3d v_in_world = Eigen::Vector3d::Zero();  // m/s
  Eigen::Vector3d a_in_world = Eigen::Vector3d::Zero();  // m/s^2
  Eigen::Quaterniond world_from_body = Eigen::Quaterniond::Identity();
  Eigen::Vector3d omega_in_body = Eigen::Vector3d::Zero();  // rad/s
  Eigen::Vector3d rpy = Eigen::Vector3d::Zero();            // roll, pitch, yaw (rad)

  Rigid3d WorldFromBody() const { return Rigid3d(world_from_body, p_in_world); }
  // Specific force in the body frame: R_wb^T (a - g), g = (0, 0, -9.80665).
  Eigen::Vector3d SpecificForceInBody() const {
    return world_from_body.conjugate() * (a_in_world + Eigen::Vector3d(0, 0, kGravity));
  }
};

// Body trajectory: position and roll/pitch/yaw as quintic B-splines of the
// trajectory time t_s = (t_ns - kClockEpochNs) * 1e-9.
class Trajectory {
 public:
  Trajectory() = default;
  Trajectory(QuinticSpline position, QuinticSpline rpy) : position_(std::move(position)), rpy_(std::move(rpy)) {}
  BodyState At(double t_s) const;
  double begin_time() const { return std::max(position_.begin_time(), rpy_.begin_time()); }
  double end_time() const { return std::min(position_.end_time(), rpy_.end_time()); }

 private:
  QuinticSpline position_;
  QuinticSpline rpy_;
};

inline double SecondsOf(int64_t t_ns) { return static_cast<double>(t_ns - kClockEpochNs) * 1e-9; }
inline int64_t NanosOf(double t_s) { return kClockEpochNs + static_cast<int64_t>(std::llround(t_s * 1e9)); }

struct FlightPlan {
  Trajectory trajectory;
  std::vector<int64_t> frame_t_ns;
  std::vector<int> frame_strip;
  int num_strips = 0;
  std::vector<double> strip_begin_s, strip_end_s;  // first / last frame time of each strip
  double strip_spacing_m = 0;
  double footprint_width_m = 0, footprint_height_m = 0;  // at nominal AGL
  int64_t data_begin_ns = 0, data_end_ns = 0;             // sensor span
};

// The sensor rig (see simulator.h for the conventions).
constexpr double kFocalPxAt1920 = 1430.0;  // ~3.5 cm GSD at 50 m AGL
CameraModel SimCamera(const SimOptions& options);
Rigid3d SimBodyFromCam();
Rigid3d SimBodyFromRadar();
Eigen::Vector3d SimGnssLeverArm();

// Default frames per strip of a scene.
int DefaultFramesPerStrip(SceneKind kind);

FlightPlan PlanFlight(const SimOptions& options, const Scene& scene);

}  // namespace internal
}  // namespace sim
}  // namespace orthofuse
