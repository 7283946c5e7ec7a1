// Acceptance tests of FuseFlight against the simulator's truth (issue 3):
// RTK road flight (float stretch + 3 s dropout), single-point GNSS, no
// heading, injected outlier and time gap, bad input, radar priors.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>

#include "orthofuse/fusion/ekf.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace fusion {
namespace {

using ::testing::Contains;
using ::testing::HasSubstr;

constexpr double kRadToDeg = 180.0 / M_PI;

// One simulated flight per configuration, shared by the tests (Simulate is
// deterministic, so sharing changes nothing but the run time).
const sim::SimulatedFlight& Sim(sim::GnssMode gnss, bool heading) {
  static std::map<std::pair<int, bool>, std::unique_ptr<sim::SimulatedFlight>> cache;
  auto& slot = cache[{static_cast<int>(gnss), heading}];
  if (!slot) {
    sim::SimOptions o;
    o.scene = sim::SceneKind::kRoad;
    o.seed = 7;
    o.gnss = gnss;
    o.heading = heading;
    o.radar = false;
    slot = std::make_unique<sim::SimulatedFlight>(sim::Simulate(o));
  }
  return *slot;
}
const sim::SimulatedFlight& RtkSim() { return Sim(sim::GnssMode::kRtk, true); }

struct CameraErrors {
  double position_rmse_m = 0;
  double rotation_rmse_deg = 0;
  double yaw_rmse_deg = 0;
};

CameraErrors Errors(const sim::SimulatedFlight& s, const std::vector<PoseWithCovariance>& cams,
                    int min_strip = 0) {
  CameraErrors e;
  int n = 0;
  for (size_t i = 0; i < cams.size(); ++i) {
    if (s.truth.frame_strip[i] < min_strip) continue;
    const Rigid3d& truth = s.truth.world_from_cam[i];
    const Eigen::Vector3d dtheta = LogQuat(truth.rotation * cams[i].world_from_x.rotation.conjugate());
    e.position_rmse_m += (cams[i].world_from_x.translation - truth.translation).squaredNorm();
    e.rotation_rmse_deg += std::pow(dtheta.norm() * kRadToDeg, 2);
    e.yaw_rmse_deg += std::pow(dtheta.z() * kRadToDeg, 2);
    ++n;
  }
  e.position_rmse_m = std::sqrt(e.position_rmse_m / n);
  e.rotation_rmse_deg = std::sqrt(e.rotation_rmse_deg / n);
  e.yaw_rmse_deg = std::sqrt(e.yaw_rmse_deg / n);
  return e;
}

// Largest body position error at the IMU samples in [begin, end).
double MaxBodyError(const sim::SimulatedFlight& s, const FusedTrajectory& traj, int64_t begin_ns,
                    int64_t end_ns) {
  double worst = 0;
  for (size_t i = 0; i < s.truth.body_t_ns.size(); ++i) {
    const int64_t t = s.truth.body_t_ns[i];
    if (t < begin_ns || t >= end_ns || !traj.Covers(t)) continue;
    worst =
        std::max(worst, (traj.WorldFromBody(t).translation - s.truth.world_from_body[i].translation).norm());
  }
  return worst;
}

FusedTrajectory Fuse(const Flight& flight, const FusionOptions& o, FusionReport* report) {
  return FuseFlight(flight, LocalFrame(flight.Origin()), o, report);
}

TEST(FuseFlightTest, RtkRoadFlightMeetsTheAccuracyTargets) {
  const sim::SimulatedFlight& s = RtkSim();
  FusionReport report;
  const FusedTrajectory traj = Fuse(s.flight, FusionOptions(), &report);
  const CameraErrors e = Errors(s, CameraPriors(s.flight, traj));
  EXPECT_LE(e.position_rmse_m, 0.05);
  EXPECT_LE(e.rotation_rmse_deg, 0.3);
  // The simulator's 3 s dropout is detected (as the gap between the fixes
  // around it) and the smoothed position stays within 0.3 m through it.
  ASSERT_EQ(report.gnss_gaps.size(), 1u);
  EXPECT_NEAR(report.gnss_gaps[0].duration_s(), 3.1, 0.051);
  EXPECT_LT(report.gnss_gaps[0].begin_t_ns, s.truth.gnss_dropout_begin_ns);
  EXPECT_GE(report.gnss_gaps[0].end_t_ns, s.truth.gnss_dropout_end_ns);
  EXPECT_LE(MaxBodyError(s, traj, s.truth.gnss_dropout_begin_ns, s.truth.gnss_dropout_end_ns), 0.3);
  EXPECT_EQ(report.gnss_no_fix, 30);
  EXPECT_EQ(report.gnss_rejected, 0);
  EXPECT_EQ(report.gnss_used + report.gnss_no_fix, report.gnss_rows);
  EXPECT_EQ(report.init_attitude_source, "gravity + dual-antenna heading");
  EXPECT_TRUE(report.smoothed);
}

TEST(FuseFlightTest, ForwardFilterCoastsThroughTheDropout) {
  // Online mode: no smoother to bridge the gap from both sides; the filter
  // coasts 3 s on the IMU alone.
  const sim::SimulatedFlight& s = RtkSim();
  FusionOptions o;
  o.online = true;
  const FusedTrajectory traj = Fuse(s.flight, o, nullptr);
  EXPECT_LE(MaxBodyError(s, traj, s.truth.gnss_dropout_begin_ns, s.truth.gnss_dropout_end_ns), 0.3);
  const CameraErrors online = Errors(s, CameraPriors(s.flight, traj));
  const CameraErrors smoothed = Errors(s, CameraPriors(s.flight, Fuse(s.flight, FusionOptions(), nullptr)));
  EXPECT_LT(smoothed.rotation_rmse_deg, online.rotation_rmse_deg);
  EXPECT_LT(smoothed.position_rmse_m, online.position_rmse_m);
}

TEST(FuseFlightTest, PriorSigmasAreConsistentWithTheErrors) {
  // At least 90 % of the frames within 3 sigma per position axis and in
  // rotation (a filter that reported its precision instead of its accuracy
  // would fail this on the correlated RTK errors).
  const sim::SimulatedFlight& s = RtkSim();
  const std::vector<PoseWithCovariance> cams =
      CameraPriors(s.flight, Fuse(s.flight, FusionOptions(), nullptr));
  int inside = 0, total = 0;
  for (size_t i = 0; i < cams.size(); ++i) {
    const Rigid3d& truth = s.truth.world_from_cam[i];
    const Eigen::Vector3d dp = truth.translation - cams[i].world_from_x.translation;
    const Eigen::Vector3d dtheta = LogQuat(truth.rotation * cams[i].world_from_x.rotation.conjugate());
    for (int k = 0; k < 3; ++k) {
      inside += std::abs(dp(k)) <= 3 * std::sqrt(cams[i].covariance(3 + k, 3 + k));
      inside += std::abs(dtheta(k)) <= 3 * std::sqrt(cams[i].covariance(k, k));
      total += 2;
    }
    // And not absurdly conservative: position sigma below 10 cm off the float stretch.
    if (s.flight.cam.frames[i].t_ns < s.truth.rtk_float_begin_ns - 2000000000LL ||
        s.flight.cam.frames[i].t_ns > s.truth.rtk_float_end_ns + 2000000000LL) {
      EXPECT_LT(std::sqrt(cams[i].covariance.bottomRightCorner<3, 3>().trace()), 0.1) << i;
    }
  }
  EXPECT_GE(inside, 0.9 * total);
}

TEST(FuseFlightTest, SinglePointGnssStaysConsistentWithItsNoise) {
  const sim::SimulatedFlight& s = Sim(sim::GnssMode::kSingle, true);
  FusionReport report;
  const FusedTrajectory traj = Fuse(s.flight, FusionOptions(), &report);
  const std::vector<PoseWithCovariance> cams = CameraPriors(s.flight, traj);
  EXPECT_LE(Errors(s, cams).rotation_rmse_deg, 0.5);
  // Position: the fused antenna follows the receiver's (metre-level, slowly
  // varying) error and nothing worse: no larger than it, close to it at
  // every epoch, within 3 reported sigma, no divergence.
  double diff2 = 0, gnss2 = 0, fused2 = 0;
  int n = 0, within = 0;
  for (size_t i = 0; i < s.flight.gnss.samples.size(); ++i) {
    const GnssSample& g = s.flight.gnss.samples[i];
    if (!g.has_position() || !traj.Covers(g.t_ns)) continue;
    const Rigid3d world_from_body = traj.WorldFromBody(g.t_ns);
    const Eigen::Vector3d antenna = world_from_body * s.flight.gnss.lever_arm_m;
    const Eigen::Vector3d truth = s.truth.WorldFromBodyAt(g.t_ns) * s.flight.gnss.lever_arm_m;
    const Eigen::Vector3d err = antenna - truth;
    diff2 += (err - s.truth.gnss_error_enu_m[i]).squaredNorm();
    gnss2 += s.truth.gnss_error_enu_m[i].squaredNorm();
    fused2 += err.squaredNorm();
    within += (err.array().abs() <= 3 * g.sigma_enu_m.array()).all();
    ++n;
  }
  ASSERT_GT(n, 700);
  const double gnss_rms = std::sqrt(gnss2 / n), fused_rms = std::sqrt(fused2 / n);
  EXPECT_GT(gnss_rms, 1.0);  // the receiver really is metre-level
  EXPECT_LT(fused_rms, 1.1 * gnss_rms);
  // Follows it: what is left is the white part (0.66 m RMS) smoothed away
  // and some lag on the slow part.
  EXPECT_LT(std::sqrt(diff2 / n), 0.35 * gnss_rms);
  EXPECT_GE(within, 0.95 * n);
  EXPECT_EQ(report.gnss_rejected, 0);
  // The reported sigma says metres, not centimetres.
  EXPECT_GT(std::sqrt(cams[40].covariance(3, 3)), 1.0);
}

TEST(FuseFlightTest, WithoutHeadingYawConvergesOnceMoving) {
  const sim::SimulatedFlight& s = Sim(sim::GnssMode::kRtk, false);
  ASSERT_FALSE(s.flight.HasHeading());
  FusionOptions o;
  o.online = true;  // convergence of the filter itself, no help from the future
  FusionReport report;
  const FusedTrajectory traj = Fuse(s.flight, o, &report);
  EXPECT_EQ(report.init_attitude_source, "gravity + GNSS track");
  EXPECT_THAT(report.warnings, Contains(HasSubstr("no heading: yaw initialised from GNSS track")));
  EXPECT_EQ(report.heading_used, 0);
  // The simulated drone crabs by ~2.6 deg on its first strip, so the track
  // yaw starts off by that much; on the straight strip the yaw is not
  // observable, the first turn makes it so.
  const auto& nodes = traj.nodes();
  const Eigen::Vector3d dtheta0 = LogQuat(s.truth.WorldFromBodyAt(traj.start_t_ns()).rotation *
                                          traj.WorldFromBody(traj.start_t_ns()).rotation.conjugate());
  EXPECT_GT(std::abs(dtheta0.z()) * kRadToDeg, 1.0);
  EXPECT_GT(std::sqrt(nodes.front().covariance_after(2, 2)) * kRadToDeg, 3.0);
  double min_sigma_deg = 1e9;
  for (const auto& n : nodes)
    min_sigma_deg = std::min(min_sigma_deg, std::sqrt(n.covariance_after(2, 2)) * kRadToDeg);
  EXPECT_LT(min_sigma_deg, 0.7);
  EXPECT_LT(Errors(s, CameraPriors(s.flight, traj), /*min_strip=*/1).yaw_rmse_deg, 0.5);
  // Smoothed: the whole flight, the first strip included.
  EXPECT_LT(Errors(s, CameraPriors(s.flight, Fuse(s.flight, FusionOptions(), nullptr))).rotation_rmse_deg,
            0.3);
}

// Index of the GNSS row nearest to the middle of the flight that is RTK
// fixed and away from the float stretch and the dropout.
size_t QuietFixIndex(const sim::SimulatedFlight& s, double fraction) {
  const auto& g = s.flight.gnss.samples;
  for (size_t i = static_cast<size_t>(fraction * g.size()); i < g.size(); ++i) {
    const int64_t t = g[i].t_ns;
    const bool near_float =
        t > s.truth.rtk_float_begin_ns - 3000000000LL && t < s.truth.rtk_float_end_ns + 3000000000LL;
    const bool near_drop =
        t > s.truth.gnss_dropout_begin_ns - 3000000000LL && t < s.truth.gnss_dropout_end_ns + 3000000000LL;
    if (g[i].fix == GnssFix::kRtkFixed && !near_float && !near_drop) return i;
  }
  return g.size() / 2;
}

TEST(FuseFlightTest, OutlierFixIsRejectedAndReported) {
  const sim::SimulatedFlight& s = RtkSim();
  Flight flight = s.flight;
  const LocalFrame frame(flight.Origin());
  const size_t k = QuietFixIndex(s, 0.45);
  GnssSample& bad = flight.gnss.samples[k];
  bad.position = frame.ToGeodetic(frame.ToEnu(bad.position) + Eigen::Vector3d(20, 0, 0));
  const int64_t t_bad = bad.t_ns;

  FusionReport report;
  const FusedTrajectory traj = FuseFlight(flight, frame, FusionOptions(), &report);
  EXPECT_EQ(report.gnss_rejected, 1);
  EXPECT_THAT(report.gnss_rejected_t_ns, Contains(t_bad));
  EXPECT_EQ(report.gnss_used + report.gnss_rejected + report.gnss_no_fix, report.gnss_rows);
  EXPECT_LE(MaxBodyError(s, traj, t_bad - 1000000000LL, t_bad + 1000000000LL), 0.05);
  EXPECT_LE(Errors(s, CameraPriors(flight, traj)).position_rmse_m, 0.05);

  // Without the gate the same fix is fused and pulls the trajectory away
  // (so the assertions above do test the gate).
  FusionOptions no_gate;
  no_gate.gating.enabled = false;
  FusionReport report2;
  const FusedTrajectory fused = FuseFlight(flight, frame, no_gate, &report2);
  EXPECT_EQ(report2.gnss_rejected, 0);
  EXPECT_GT(MaxBodyError(s, fused, t_bad - 1000000000LL, t_bad + 1000000000LL), 0.5);
}

TEST(FuseFlightTest, OutlierInSinglePointFlightIsRejected) {
  const sim::SimulatedFlight& s = Sim(sim::GnssMode::kSingle, true);
  Flight flight = s.flight;
  const LocalFrame frame(flight.Origin());
  const size_t k = QuietFixIndex(s, 0.3);
  GnssSample& bad = flight.gnss.samples[k];
  bad.position = frame.ToGeodetic(frame.ToEnu(bad.position) + Eigen::Vector3d(0, 20, 0));
  FusionReport report;
  FuseFlight(flight, frame, FusionOptions(), &report);
  EXPECT_EQ(report.gnss_rejected, 1);
  EXPECT_THAT(report.gnss_rejected_t_ns, Contains(bad.t_ns));
}

TEST(FuseFlightTest, TimeGapIsReportedAndBridged) {
  const sim::SimulatedFlight& s = RtkSim();
  Flight flight = s.flight;
  auto& g = flight.gnss.samples;
  const size_t k = QuietFixIndex(s, 0.8);
  const int64_t gap_begin = g[k - 1].t_ns;
  g.erase(g.begin() + k, g.begin() + k + 50);  // 5 s without any GNSS row
  const int64_t gap_end = g[k].t_ns;
  FusionReport report;
  const FusedTrajectory traj = Fuse(flight, FusionOptions(), &report);
  ASSERT_EQ(report.gnss_gaps.size(), 2u);  // the simulator's dropout and ours
  const TimeGap& ours = report.gnss_gaps[1];
  EXPECT_EQ(ours.begin_t_ns, gap_begin);
  EXPECT_EQ(ours.end_t_ns, gap_end);
  EXPECT_NEAR(ours.duration_s(), 5.1, 1e-9);
  EXPECT_THAT(report.warnings, Contains(HasSubstr("GNSS gap of 5.1")));
  EXPECT_LE(MaxBodyError(s, traj, gap_begin, gap_end), 0.3);
}

TEST(FuseFlightTest, RejectsImuThatStartsAfterTheFirstFrame) {
  Flight flight = RtkSim().flight;
  flight.root = "/flights/road7";
  auto& imu = flight.imu.samples;
  const int64_t first_frame = flight.cam.frames.front().t_ns;
  imu.erase(imu.begin(),
            std::find_if(imu.begin(), imu.end(), [&](const ImuSample& m) { return m.t_ns > first_frame; }));
  try {
    Fuse(flight, FusionOptions(), nullptr);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "/flights/road7/imu0/data.csv");
    EXPECT_THAT(e.problem(), HasSubstr("no IMU samples before the first frame"));
  }
}

TEST(FuseFlightTest, RejectsFlightWithoutAnyValidFix) {
  Flight flight = RtkSim().flight;
  flight.root = "/flights/road7";
  for (GnssSample& g : flight.gnss.samples) g.fix = GnssFix::kNone;
  try {
    FuseFlight(flight, LocalFrame(RtkSim().options.origin), FusionOptions(), nullptr);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "/flights/road7/gnss0/data.csv");
    EXPECT_THAT(e.problem(), HasSubstr("no valid GNSS fix"));
  }
}

TEST(FuseFlightTest, RadarPriorsAtEveryScan) {
  sim::SimOptions o;
  o.seed = 3;
  o.num_frames = 30;
  o.radar_points_per_scan = 10;
  const sim::SimulatedFlight s = sim::Simulate(o);
  ASSERT_TRUE(s.flight.radar.has_value());
  const FusedTrajectory traj = Fuse(s.flight, FusionOptions(), nullptr);
  const std::vector<PoseWithCovariance> radar = RadarPriors(s.flight, traj);
  ASSERT_EQ(radar.size(), s.flight.radar->scans.size());
  double err2 = 0, rot2 = 0;
  for (size_t i = 0; i < radar.size(); ++i) {
    const int64_t t = s.flight.radar->scans[i].t_ns;
    EXPECT_EQ(radar[i].t_ns, t);
    // Exactly the body pose composed with the extrinsic ...
    const Rigid3d expected = traj.WorldFromBody(t) * s.flight.radar->body_from_radar;
    ASSERT_THAT(radar[i].world_from_x, orthofuse::testing::PoseNear(expected, 1e-9, 1e-7)) << i;
    // ... and close to the truth.
    const Rigid3d truth = s.truth.WorldFromBodyAt(t) * s.flight.radar->body_from_radar;
    err2 += (radar[i].world_from_x.translation - truth.translation).squaredNorm();
    rot2 += std::pow(RotationDistanceRad(radar[i].world_from_x.rotation, truth.rotation) * kRadToDeg, 2);
  }
  EXPECT_LT(std::sqrt(err2 / radar.size()), 0.05);
  EXPECT_LT(std::sqrt(rot2 / radar.size()), 0.3);
}

}  // namespace
}  // namespace fusion
}  // namespace orthofuse

namespace orthofuse {
namespace fusion {
namespace {

// Per world axis: RMS of the true attitude error of the camera priors and
// RMS of the reported 1-sigma, over all frames, deg.
struct AttitudeCalibration {
  Eigen::Vector3d error_rms_deg = Eigen::Vector3d::Zero();
  Eigen::Vector3d sigma_rms_deg = Eigen::Vector3d::Zero();
};

AttitudeCalibration Calibration(const sim::SimulatedFlight& s, const std::vector<PoseWithCovariance>& cams) {
  AttitudeCalibration c;
  for (size_t i = 0; i < cams.size(); ++i) {
    const Eigen::Vector3d dtheta =
        LogQuat(s.truth.world_from_cam[i].rotation * cams[i].world_from_x.rotation.conjugate());
    c.error_rms_deg += (dtheta * kRadToDeg).cwiseAbs2();
    c.sigma_rms_deg += cams[i].covariance.topLeftCorner<3, 3>().diagonal() * kRadToDeg * kRadToDeg;
  }
  c.error_rms_deg = (c.error_rms_deg / cams.size()).cwiseSqrt();
  c.sigma_rms_deg = (c.sigma_rms_deg / cams.size()).cwiseSqrt();
  return c;
}

// The reported attitude sigma of the camera priors matches the true error
// per world axis (RMS over the frames) on RTK and single-point flights: a
// filter that is over-confident (ratio < 0.7) makes BA trust a biased
// attitude; one that is over-cautious (ratio > 1.6) throws away the IMU's
// tilt information.
TEST(FuseFlightTest, AttitudeSigmaIsCalibrated) {
  for (sim::GnssMode mode : {sim::GnssMode::kRtk, sim::GnssMode::kSingle}) {
    const sim::SimulatedFlight& s = Sim(mode, true);
    const AttitudeCalibration c = Calibration(s, CameraPriors(s.flight, Fuse(s.flight, FusionOptions(), nullptr)));
    for (int k = 0; k < 3; ++k) {
      const double ratio = c.sigma_rms_deg(k) / c.error_rms_deg(k);
      EXPECT_GT(ratio, 0.7) << "mode " << static_cast<int>(mode) << " axis " << k << ": sigma "
                            << c.sigma_rms_deg(k) << " deg, error " << c.error_rms_deg(k) << " deg";
      EXPECT_LT(ratio, 1.6) << "mode " << static_cast<int>(mode) << " axis " << k << ": sigma "
                            << c.sigma_rms_deg(k) << " deg, error " << c.error_rms_deg(k) << " deg";
    }
    // And the error itself stays that of a good EKF.
    EXPECT_LT(c.error_rms_deg.norm(), 0.12);
  }
}

}  // namespace
}  // namespace fusion
}  // namespace orthofuse
