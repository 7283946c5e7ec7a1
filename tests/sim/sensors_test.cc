// The simulated IMU, GNSS and radar against the truth.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/sim/simulator.h"
#include "testing/synthetic_flight.h"

namespace orthofuse {
namespace sim {
namespace {

using orthofuse::testing::SmallFlight;
using orthofuse::testing::SmallFlightSpec;

constexpr double kDeg = M_PI / 180.0;

struct StrapdownError {
  double position_m, velocity_mps, attitude_deg;
};

// Integrates IMU samples [k0, k0 + n] from the truth state at k0 (biases
// from the truth subtracted), trapezoidal rates, and compares with the truth.
StrapdownError Strapdown(const SimulatedFlight& s, size_t k0, size_t n) {
  const std::vector<ImuSample>& imu = s.flight.imu.samples;
  const Truth& t = s.truth;
  Eigen::Quaterniond q = t.world_from_body[k0].rotation;
  Eigen::Vector3d p = t.world_from_body[k0].translation, v = t.velocity_in_world[k0];
  const Eigen::Vector3d g(0, 0, -9.80665);
  for (size_t k = k0; k < k0 + n; ++k) {
    const double dt = (imu[k + 1].t_ns - imu[k].t_ns) * 1e-9;
    const Eigen::Vector3d w =
        0.5 * (imu[k].gyro_radps - t.gyro_bias[k] + imu[k + 1].gyro_radps - t.gyro_bias[k + 1]);
    const double angle = w.norm() * dt;
    const Eigen::Quaterniond dq(Eigen::AngleAxisd(angle, angle > 0 ? w.normalized() : Eigen::Vector3d::UnitX()));
    const Eigen::Quaterniond q1 = (q * dq).normalized();
    const Eigen::Vector3d a0 = q * (imu[k].accel_mps2 - t.accel_bias[k]) + g;
    const Eigen::Vector3d a1 = q1 * (imu[k + 1].accel_mps2 - t.accel_bias[k + 1]) + g;
    p += v * dt + (a0 / 3.0 + a1 / 6.0) * dt * dt;
    v += 0.5 * (a0 + a1) * dt;
    q = q1;
  }
  const Rigid3d& end = t.world_from_body[k0 + n];
  return {(p - end.translation).norm(), (v - t.velocity_in_world[k0 + n]).norm(),
          RotationDistanceRad(q, end.rotation) / kDeg};
}

TEST(ImuTest, NoiseFreeImuIntegratesToTheTruthOver10s) {
  SmallFlightSpec spec;
  spec.frames = 30;
  spec.imu_noise = false;
  spec.radar = false;
  const SimulatedFlight s = SmallFlight(spec);
  const size_t n = 2000;  // 10 s at 200 Hz
  ASSERT_GT(s.flight.imu.samples.size(), 2 * n + 1);
  for (size_t k0 : {size_t{0}, s.flight.imu.samples.size() - n - 1}) {
    const StrapdownError e = Strapdown(s, k0, n);
    EXPECT_LT(e.position_m, 0.01) << "from sample " << k0;
    EXPECT_LT(e.velocity_mps, 0.002);
    EXPECT_LT(e.attitude_deg, 0.001);
  }
  for (const Eigen::Vector3d& b : s.truth.gyro_bias) ASSERT_EQ(b, Eigen::Vector3d::Zero());
}

TEST(ImuTest, NoisyImuWithTruthBiasesIntegratesWithinTolerance) {
  // A flight with a turn: 2 strips.
  SmallFlightSpec spec;
  spec.frames = 16;
  spec.strips = 2;
  spec.radar = false;
  const SimulatedFlight s = SmallFlight(spec);
  // Gyro white noise alone gives ~0.03 deg per axis after 10 s.
  const size_t n = 2000;
  double sum2_deg = 0;
  int windows = 0;
  for (size_t k0 = 0; k0 + n < s.flight.imu.samples.size(); k0 += 1500, ++windows) {
    const StrapdownError e = Strapdown(s, k0, n);
    EXPECT_LT(e.position_m, 0.5) << "from sample " << k0;
    EXPECT_LT(e.attitude_deg, 0.2) << "from sample " << k0;
    sum2_deg += e.attitude_deg * e.attitude_deg;
  }
  ASSERT_GE(windows, 3);
  EXPECT_LT(std::sqrt(sum2_deg / windows), 0.1);
  // Biases: initial magnitude and random walk.
  const Eigen::Vector3d& bg0 = s.truth.gyro_bias.front();
  EXPECT_GT(bg0.norm(), 1e-5);
  EXPECT_LT(bg0.norm(), 0.02);
  EXPECT_NE(s.truth.accel_bias.front(), s.truth.accel_bias.back());
  // White noise level: sample-to-sample differences of the gyro.
  double sum2 = 0;
  const auto& imu = s.flight.imu.samples;
  for (size_t k = 1; k < imu.size(); ++k) sum2 += (imu[k].gyro_radps - imu[k - 1].gyro_radps).squaredNorm();
  const double sigma = std::sqrt(sum2 / (3.0 * (imu.size() - 1)) / 2.0);
  EXPECT_NEAR(sigma, s.flight.imu.noise.gyro_noise_density * std::sqrt(200.0), 0.0005);
}

TEST(ImuTest, StationaryLevelReadsPlusGravity) {
  // Average specific force over a strip (constant velocity, small tilt): ~+g on z.
  SmallFlightSpec spec;
  spec.imu_noise = false;
  spec.radar = false;
  const SimulatedFlight s = SmallFlight(spec);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const ImuSample& m : s.flight.imu.samples) mean += m.accel_mps2;
  mean /= s.flight.imu.samples.size();
  EXPECT_NEAR(mean.z(), 9.80665, 0.1);
}

// The true antenna position of GNSS sample i.
Eigen::Vector3d AntennaTruth(const SimulatedFlight& s, size_t i) {
  return s.truth.WorldFromBodyAt(s.flight.gnss.samples[i].t_ns) * s.flight.gnss.lever_arm_m;
}

TEST(GnssTest, RtkErrorsAreConsistentWithTheirSigmas) {
  SmallFlightSpec spec;
  spec.frames = 60;
  spec.strips = 2;
  spec.radar = false;
  spec.rtk_float_s = 12;
  spec.gnss_dropout_s = 3;
  const SimulatedFlight s = SmallFlight(spec);
  const LocalFrame frame(s.options.origin);
  const Truth& t = s.truth;
  ASSERT_GT(t.rtk_float_end_ns, t.rtk_float_begin_ns);
  ASSERT_GT(t.gnss_dropout_end_ns, t.gnss_dropout_begin_ns);
  // Both windows lie inside strips (between their first and last frames).
  EXPECT_GT(t.rtk_float_begin_ns, t.frame_t_ns.front());
  EXPECT_LT(t.gnss_dropout_end_ns, t.frame_t_ns.back());
  int fixed = 0, fixed_within_3_sigma = 0, floats = 0, floats_within = 0, drops = 0, heading_ok = 0, headings = 0;
  double sum2_e = 0;
  for (size_t i = 0; i < s.flight.gnss.samples.size(); ++i) {
    const GnssSample& g = s.flight.gnss.samples[i];
    if (g.fix == GnssFix::kNone) {
      ++drops;
      EXPECT_GE(g.t_ns, t.gnss_dropout_begin_ns);
      EXPECT_LT(g.t_ns, t.gnss_dropout_end_ns);
      EXPECT_TRUE(std::isnan(g.position.lat_deg));
      EXPECT_FALSE(g.has_heading());
      continue;
    }
    const Eigen::Vector3d err = frame.ToEnu(g.position) - AntennaTruth(s, i);
    EXPECT_NEAR((err - t.gnss_error_enu_m[i]).norm(), 0.0, 1e-4) << "labelled error, row " << i;
    const bool within = (err.array().abs() <= 3.0 * g.sigma_enu_m.array()).all();
    if (g.fix == GnssFix::kRtkFixed) {
      ++fixed;
      fixed_within_3_sigma += within;
      sum2_e += err.x() * err.x();
      EXPECT_LT(g.sigma_enu_m.x(), 0.03);
    } else {
      ASSERT_EQ(g.fix, GnssFix::kRtkFloat);
      EXPECT_GE(g.t_ns, t.rtk_float_begin_ns);
      EXPECT_LT(g.t_ns, t.rtk_float_end_ns);
      ++floats;
      floats_within += within;
    }
    // Heading: body x axis, clockwise from north.
    ASSERT_TRUE(g.has_heading());
    const Eigen::Vector3d x_axis = s.truth.WorldFromBodyAt(g.t_ns).rotation * Eigen::Vector3d::UnitX();
    const double truth_deg = 90.0 - std::atan2(x_axis.y(), x_axis.x()) / kDeg;
    const double d = std::remainder(g.heading_deg - truth_deg, 360.0);
    ++headings;
    heading_ok += std::abs(d) <= 3.0 * g.sigma_heading_deg;
  }
  EXPECT_EQ(drops, 30);
  EXPECT_EQ(floats, 120);
  EXPECT_GE(fixed_within_3_sigma, 0.99 * fixed);
  EXPECT_GE(floats_within, 0.97 * floats);
  EXPECT_GE(heading_ok, 0.99 * headings);
  const double rms_e = std::sqrt(sum2_e / fixed);
  EXPECT_GT(rms_e, 0.004);  // errors are really there...
  EXPECT_LT(rms_e, 0.015);  // ...and about the stated 1.2 cm
}

TEST(GnssTest, SinglePointHasMetreLevelCorrelatedErrorsAndNoHeadingWhenDisabled) {
  SmallFlightSpec spec;
  spec.frames = 80;
  spec.radar = false;
  spec.gnss = GnssMode::kSingle;
  spec.heading = false;
  const SimulatedFlight s = SmallFlight(spec);
  EXPECT_EQ(s.flight.gnss.antenna_baseline_m, 0.0);
  EXPECT_FALSE(s.flight.HasHeading());
  std::vector<double> e;
  for (size_t i = 0; i < s.flight.gnss.samples.size(); ++i) {
    const GnssSample& g = s.flight.gnss.samples[i];
    ASSERT_EQ(g.fix, GnssFix::kSingle);
    EXPECT_GT(g.sigma_enu_m.x(), 1.0);
    EXPECT_TRUE(std::isnan(g.heading_deg));
    e.push_back(s.truth.gnss_error_enu_m[i].x());
  }
  double sum2 = 0, lag1 = 0;
  for (size_t i = 0; i < e.size(); ++i) sum2 += e[i] * e[i];
  for (size_t i = 1; i < e.size(); ++i) lag1 += e[i] * e[i - 1];
  EXPECT_GT(std::sqrt(sum2 / e.size()), 0.2);
  EXPECT_LT(std::sqrt(sum2 / e.size()), 5.0);
  EXPECT_GT(lag1 / sum2, 0.9) << "single-point errors must be time-correlated";
}

TEST(RadarTest, ReturnsLieOnTheSurfaceTheyAreLabelledWith) {
  SmallFlightSpec spec;
  spec.frames = 8;
  spec.scene = SceneKind::kRoad;
  const SimulatedFlight s = SmallFlight(spec);
  ASSERT_TRUE(s.flight.radar.has_value());
  const RadarSensor& radar = *s.flight.radar;
  ASSERT_EQ(s.truth.radar_return.size(), radar.points.size());
  std::vector<double> ground_dz, doppler_err;
  int counts[5] = {0, 0, 0, 0, 0}, multipath_below = 0, veg_above = 0;
  for (const RadarScan& scan : radar.scans) {
    EXPECT_GT(scan.end - scan.begin, 200u);
    EXPECT_LE(scan.end - scan.begin, 250u);
    const Rigid3d world_from_radar = s.truth.WorldFromBodyAt(scan.t_ns) * radar.body_from_radar;
    for (uint32_t i = scan.begin; i < scan.end; ++i) {
      const RadarPoint& rp = radar.points[i];
      const Eigen::Vector3d p_r(rp.x, rp.y, rp.z);
      EXPECT_LE(std::abs(std::atan2(p_r.x(), p_r.z())), 60 * kDeg + 1e-6);  // inside the FOV
      EXPECT_LE(std::abs(std::atan2(p_r.y(), p_r.z())), 30 * kDeg + 1e-6);
      const Eigen::Vector3d p = world_from_radar * p_r;
      const double dz = p.z() - s.scene->GroundHeight(p.x(), p.y());
      const Truth::RadarReturn kind = s.truth.radar_return[i];
      ++counts[static_cast<int>(kind)];
      if (kind == Truth::RadarReturn::kGround) ground_dz.push_back(std::abs(dz));
      if (kind == Truth::RadarReturn::kMultipath) multipath_below += dz < -0.5;
      if (kind == Truth::RadarReturn::kVegetation) veg_above += dz > 0.0;
    }
  }
  const int total = static_cast<int>(radar.points.size());
  std::sort(ground_dz.begin(), ground_dz.end());
  const double median = ground_dz[ground_dz.size() / 2], p95 = ground_dz[ground_dz.size() * 95 / 100];
  EXPECT_LT(median, 0.25) << "ground returns within range/angle noise of the terrain";
  EXPECT_LT(p95, 1.0);
  EXPECT_GT(median, 0.02) << "the returns are noisy";
  EXPECT_NEAR(counts[3] / static_cast<double>(total), 0.06, 0.015) << "clutter fraction";
  EXPECT_NEAR(counts[4] / static_cast<double>(total), 0.04, 0.015) << "multipath fraction";
  EXPECT_GT(counts[1], total / 20) << "vegetation returns";
  EXPECT_GT(multipath_below, 0.9 * counts[4]);
  EXPECT_GT(veg_above, 0.7 * counts[1]);
}

TEST(RadarTest, DopplerIsTheRadialVelocity) {
  SmallFlightSpec spec;
  spec.frames = 6;
  const SimulatedFlight s = SmallFlight(spec);
  const RadarSensor& radar = *s.flight.radar;
  int checked = 0, good = 0;
  for (size_t si = 0; si < radar.scans.size(); si += 7) {
    const RadarScan& scan = radar.scans[si];
    // Radar velocity from the truth trajectory by central differences.
    const int64_t h = 5000000;
    const Rigid3d a = s.truth.WorldFromBodyAt(scan.t_ns - h) * radar.body_from_radar;
    const Rigid3d b = s.truth.WorldFromBodyAt(scan.t_ns + h) * radar.body_from_radar;
    const Eigen::Vector3d v = (b.translation - a.translation) / (2 * h * 1e-9);
    const Rigid3d world_from_radar = s.truth.WorldFromBodyAt(scan.t_ns) * radar.body_from_radar;
    for (uint32_t i = scan.begin; i < scan.end; ++i) {
      if (s.truth.radar_return[i] != Truth::RadarReturn::kGround) continue;
      const RadarPoint& rp = radar.points[i];
      const Eigen::Vector3d u = (world_from_radar.rotation * Eigen::Vector3d(rp.x, rp.y, rp.z)).normalized();
      ++checked;
      good += std::abs(rp.doppler_mps - (-v.dot(u))) < 0.25;
    }
  }
  ASSERT_GT(checked, 1000);
  EXPECT_GT(good, 0.99 * checked);
}

}  // namespace
}  // namespace sim
}  // namespace orthofuse
