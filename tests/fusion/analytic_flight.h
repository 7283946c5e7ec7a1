// A small analytic flight for the filter's own tests: a figure eight at
// ~10 m/s with gentle roll/pitch oscillation, an IMU derived exactly from the
// trajectory (plus seeded white noise and constant biases) and GNSS fixes of
// the antenna (plus seeded white noise). Independent of the simulator, so the
// filter can be checked against a trajectory whose every derivative is known.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <random>

#include "orthofuse/fusion/ekf.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace fusion {
namespace testing {

struct AnalyticOptions {
  uint64_t seed = 1;
  double duration_s = 30;
  double imu_rate_hz = 200;
  double gnss_rate_hz = 10;
  double camera_period_s = 1.0;
  double first_frame_s = 1.0;  // after the IMU start
  double size_m = 80;          // half-width of the figure eight
  double omega_radps = 0.12;   // its angular rate (speed ~10 m/s)
  double hover_s = 0;          // hover this long first (position fixed)
  double ramp_s = 0;           // then speed up smoothly over this long
  double height_m = 50;
  double gravity_mps2 = 9.80665;
  bool heading = true;
  double gyro_density = 1.7e-4;   // rad/s/sqrt(Hz); 0 = noise free
  double accel_density = 2.0e-3;  // m/s^2/sqrt(Hz)
  Eigen::Vector3d gyro_bias_radps{0.002, -0.001, 0.0015};
  Eigen::Vector3d accel_bias_mps2{0.03, -0.02, 0.04};
  double gnss_sigma_m = 0.02;  // horizontal; vertical is 1.5x
  double heading_sigma_deg = 0.1;
  int64_t t0_ns = 1700000000000000000LL;  // large on purpose (Unix-epoch-like)
};

class AnalyticFlight {
 public:
  explicit AnalyticFlight(const AnalyticOptions& o) : o_(o), frame_(GeodeticPoint{45.05, 7.6, 260.0}) {
    Build();
  }

  const Flight& flight() const { return flight_; }
  Flight& mutable_flight() { return flight_; }
  const LocalFrame& frame() const { return frame_; }
  const AnalyticOptions& options() const { return o_; }

  double Seconds(int64_t t_ns) const { return 1e-9 * static_cast<double>(t_ns - o_.t0_ns); }
  int64_t Ns(double t_s) const { return o_.t0_ns + static_cast<int64_t>(std::llround(t_s * 1e9)); }

  // A figure eight (so that the body-frame specific force changes and the
  // accelerometer biases are observable), nose along the track, flown along
  // the path coordinate tau(t): tau = t, or with options.hover_s a hover
  // (tau = 0) and a smooth start over options.ramp_s.
  Eigen::Vector3d Position(double t) const { return Path(Tau(t), 0); }
  Eigen::Vector3d Velocity(double t) const { return Path(Tau(t), 1) * TauDot(t); }
  Eigen::Vector3d Acceleration(double t) const {
    const double td = TauDot(t);
    return Path(Tau(t), 2) * td * td + Path(Tau(t), 1) * TauDdot(t);
  }
  Eigen::Quaterniond Attitude(double t) const {
    const Eigen::Vector3d v = Path(Tau(t), 1);  // the tangent, also while hovering
    const double yaw = std::atan2(v.y(), v.x());
    const double roll = 0.05 * std::sin(0.7 * t) - 0.03;
    const double pitch = 0.04 * std::cos(0.5 * t);
    return Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                              Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                              Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()));
  }
  Rigid3d WorldFromBody(double t) const { return Rigid3d(Attitude(t), Position(t)); }
  // Body angular rate (rad/s) by a central difference of the attitude.
  Eigen::Vector3d BodyRate(double t) const {
    const double h = 1e-5;
    return LogQuat(Attitude(t - h).conjugate() * Attitude(t + h)) / (2 * h);
  }

 private:
  // d^k/dtau^k of the figure eight.
  Eigen::Vector3d Path(double tau, int k) const {
    const double w = o_.omega_radps, a = o_.size_m, b = 0.4 * o_.size_m;
    const double s1 = std::sin(w * tau), c1 = std::cos(w * tau), s2 = std::sin(2 * w * tau),
                 c2 = std::cos(2 * w * tau), s3 = std::sin(0.3 * tau), c3 = std::cos(0.3 * tau);
    if (k == 0) return {a * s1, b * s2, o_.height_m + 2.0 * s3};
    if (k == 1) return {a * w * c1, 2 * b * w * c2, 0.6 * c3};
    return {-a * w * w * s1, -4 * b * w * w * s2, -0.18 * s3};
  }
  // Path coordinate: 0 while hovering, then a smoothstep ramp of the speed.
  double Tau(double t) const {
    const double u = (t - o_.hover_s) / std::max(o_.ramp_s, 1e-9);
    if (u <= 0) return 0;
    if (u < 1) return o_.ramp_s * (u * u * u - 0.5 * u * u * u * u);
    return 0.5 * o_.ramp_s + (t - o_.hover_s - o_.ramp_s);
  }
  double TauDot(double t) const {
    const double u = (t - o_.hover_s) / std::max(o_.ramp_s, 1e-9);
    if (u <= 0) return 0;
    if (u < 1) return 3 * u * u - 2 * u * u * u;
    return 1;
  }
  double TauDdot(double t) const {
    const double u = (t - o_.hover_s) / std::max(o_.ramp_s, 1e-9);
    if (u <= 0 || u >= 1) return 0;
    return (6 * u - 6 * u * u) / o_.ramp_s;
  }

  void Build() {
    std::mt19937_64 rng(o_.seed);
    std::normal_distribution<double> n01(0.0, 1.0);
    auto noise3 = [&](double s) { return Eigen::Vector3d(s * n01(rng), s * n01(rng), s * n01(rng)); };
    flight_.name = "analytic";
    flight_.origin_hint = frame_.origin();
    flight_.imu.rate_hz = o_.imu_rate_hz;
    flight_.imu.noise.gyro_noise_density = std::max(o_.gyro_density, 1e-6);
    flight_.imu.noise.accel_noise_density = std::max(o_.accel_density, 1e-5);
    flight_.imu.noise.gyro_random_walk = 1e-5;
    flight_.imu.noise.accel_random_walk = 1e-4;
    const Eigen::Vector3d g(0, 0, -o_.gravity_mps2);
    const int n_imu = static_cast<int>(o_.duration_s * o_.imu_rate_hz) + 1;
    const double gs = o_.gyro_density * std::sqrt(o_.imu_rate_hz);
    const double as = o_.accel_density * std::sqrt(o_.imu_rate_hz);
    for (int i = 0; i < n_imu; ++i) {
      const double t = i / o_.imu_rate_hz;
      ImuSample s;
      s.t_ns = Ns(t);
      s.gyro_radps = BodyRate(t) + o_.gyro_bias_radps + noise3(gs);
      s.accel_mps2 = Attitude(t).conjugate() * (Acceleration(t) - g) + o_.accel_bias_mps2 + noise3(as);
      flight_.imu.samples.push_back(s);
    }
    flight_.gnss.rate_hz = o_.gnss_rate_hz;
    flight_.gnss.lever_arm_m = {0.10, -0.05, 0.25};
    // GNSS epochs are offset from the IMU samples on purpose (1.3 ms).
    for (double t = 0.0013; t < o_.duration_s; t += 1.0 / o_.gnss_rate_hz) {
      GnssSample s;
      s.t_ns = Ns(t);
      const Eigen::Vector3d sig(o_.gnss_sigma_m, o_.gnss_sigma_m, 1.5 * o_.gnss_sigma_m);
      const Eigen::Vector3d antenna = WorldFromBody(t) * flight_.gnss.lever_arm_m;
      s.position = frame_.ToGeodetic(antenna + sig.cwiseProduct(noise3(1.0)));
      s.sigma_enu_m = sig;
      s.fix = GnssFix::kRtkFixed;
      if (o_.heading) {
        const Eigen::Vector3d x_axis = Attitude(t) * Eigen::Vector3d::UnitX();
        const double yaw_deg = std::atan2(x_axis.y(), x_axis.x()) * 180 / M_PI;
        s.heading_deg = std::remainder(90.0 - yaw_deg + o_.heading_sigma_deg * n01(rng), 360.0);
        if (s.heading_deg < 0) s.heading_deg += 360;
        s.sigma_heading_deg = o_.heading_sigma_deg;
      } else {
        s.heading_deg = NAN;
        s.sigma_heading_deg = NAN;
      }
      flight_.gnss.samples.push_back(s);
    }
    Eigen::Matrix3d r_bc;
    r_bc << 0, -1, 0, -1, 0, 0, 0, 0, -1;  // nadir: camera z = body -z
    flight_.cam.body_from_cam = Rigid3d(Eigen::Quaterniond(r_bc), Eigen::Vector3d(0.05, 0.0, -0.10));
    for (double t = o_.first_frame_s; t < o_.duration_s - 0.5; t += o_.camera_period_s) {
      CameraFrame f;
      f.t_ns = Ns(t) + 417;  // not on the IMU grid
      f.filename = "frame_" + std::to_string(flight_.cam.frames.size()) + ".jpg";
      flight_.cam.frames.push_back(f);
    }
  }

  AnalyticOptions o_;
  LocalFrame frame_;
  Flight flight_;
};

}  // namespace testing
}  // namespace fusion
}  // namespace orthofuse
