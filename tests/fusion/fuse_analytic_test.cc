// FuseFlight on the analytic circle flight (analytic_flight.h): the filter
// against a trajectory with exactly known derivatives, input rejection, and
// the query API. The acceptance tests on the simulator are in
// fuse_flight_test.cc.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "fusion/analytic_flight.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace fusion {
namespace {

using testing::AnalyticFlight;
using testing::AnalyticOptions;
using ::testing::HasSubstr;

struct Errors {
  double max_position_m = 0;
  double rms_position_m = 0;
  double max_rotation_deg = 0;
  double rms_rotation_deg = 0;
};

// Errors of the camera priors against the analytic truth.
Errors CameraErrors(const AnalyticFlight& a, const std::vector<PoseWithCovariance>& cams) {
  Errors e;
  const auto& frames = a.flight().cam.frames;
  for (size_t i = 0; i < frames.size(); ++i) {
    const Rigid3d truth = a.WorldFromBody(a.Seconds(frames[i].t_ns)) * a.flight().cam.body_from_cam;
    const double dp = (cams[i].world_from_x.translation - truth.translation).norm();
    const double dr = RotationDistanceRad(cams[i].world_from_x.rotation, truth.rotation) * 180 / M_PI;
    e.max_position_m = std::max(e.max_position_m, dp);
    e.max_rotation_deg = std::max(e.max_rotation_deg, dr);
    e.rms_position_m += dp * dp;
    e.rms_rotation_deg += dr * dr;
  }
  e.rms_position_m = std::sqrt(e.rms_position_m / frames.size());
  e.rms_rotation_deg = std::sqrt(e.rms_rotation_deg / frames.size());
  return e;
}

FusionOptions Options(const AnalyticFlight& a) {
  FusionOptions o;
  o.imu.gravity_mps2 = a.options().gravity_mps2;
  return o;
}

TEST(FuseAnalyticTest, NoiseFreeFlightIsRecoveredToMillimetres) {
  AnalyticOptions ao;
  ao.gyro_density = 0;
  ao.accel_density = 0;
  ao.gnss_sigma_m = 1e-4;  // fixes nearly exact; the sigma in the file stays 5 mm (floor)
  ao.heading_sigma_deg = 0;
  ao.gyro_bias_radps.setZero();
  ao.accel_bias_mps2.setZero();
  const AnalyticFlight a(ao);
  FusionReport report;
  const FusedTrajectory traj = FuseFlight(a.flight(), a.frame(), Options(a), &report);
  const Errors e = CameraErrors(a, CameraPriors(a.flight(), traj));
  EXPECT_LT(e.max_position_m, 0.003);
  EXPECT_LT(e.max_rotation_deg, 0.02);
  EXPECT_EQ(report.gnss_rejected, 0);
  EXPECT_EQ(report.gnss_used, static_cast<int>(a.flight().gnss.samples.size()));
  EXPECT_EQ(report.init_attitude_source, "gravity + dual-antenna heading");
  EXPECT_TRUE(report.smoothed);
}

TEST(FuseAnalyticTest, NoisyRtkFlightMeetsTheAccuracyTargetsAndEstimatesBiases) {
  const AnalyticFlight a(AnalyticOptions{});
  FusionReport report;
  const FusedTrajectory traj = FuseFlight(a.flight(), a.frame(), Options(a), &report);
  const Errors e = CameraErrors(a, CameraPriors(a.flight(), traj));
  EXPECT_LT(e.rms_position_m, 0.02);
  EXPECT_LT(e.rms_rotation_deg, 0.1);
  // Biases of the generator (constant): gyro to 0.02 deg/s, accel to 1 cm/s^2.
  const int64_t mid = a.Ns(15.0);
  EXPECT_LT((traj.GyroBiasAt(mid) - a.options().gyro_bias_radps).norm(), 3.5e-4);
  EXPECT_LT((traj.AccelBiasAt(mid) - a.options().accel_bias_mps2).norm(), 0.01);
}

TEST(FuseAnalyticTest, SmootherBeatsTheForwardFilter) {
  const AnalyticFlight a(AnalyticOptions{});
  FusionOptions o = Options(a);
  const Errors smoothed =
      CameraErrors(a, CameraPriors(a.flight(), FuseFlight(a.flight(), a.frame(), o, nullptr)));
  o.online = true;
  FusionReport report;
  const FusedTrajectory online = FuseFlight(a.flight(), a.frame(), o, &report);
  EXPECT_FALSE(report.smoothed);
  EXPECT_FALSE(online.smoothed());
  const Errors forward = CameraErrors(a, CameraPriors(a.flight(), online));
  EXPECT_LT(smoothed.rms_rotation_deg, 0.8 * forward.rms_rotation_deg);
  EXPECT_LT(smoothed.rms_position_m, forward.rms_position_m);
}

// Largest step-to-step velocity change not explained by the true
// acceleration: the forward filter jumps at every GNSS update, a correct
// smoother is continuous (also across its nodes).
double MaxVelocityJump(const AnalyticFlight& a, const FusedTrajectory& traj) {
  double worst = 0;
  const auto& s = traj.samples();
  for (size_t i = 0; i + 1 < s.size(); ++i) {
    const double t0 = a.Seconds(s[i].t_ns), t1 = a.Seconds(s[i + 1].t_ns);
    const Eigen::Vector3d expected = 0.5 * (a.Acceleration(t0) + a.Acceleration(t1)) * (t1 - t0);
    worst = std::max(worst, (s[i + 1].v_in_world - s[i].v_in_world - expected).norm());
  }
  return worst;
}

TEST(FuseAnalyticTest, SmoothedTrajectoryIsContinuousAcrossNodes) {
  const AnalyticFlight a(AnalyticOptions{});
  FusionOptions o = Options(a);
  const FusedTrajectory smoothed = FuseFlight(a.flight(), a.frame(), o, nullptr);
  o.online = true;
  const FusedTrajectory forward = FuseFlight(a.flight(), a.frame(), o, nullptr);
  EXPECT_LT(MaxVelocityJump(a, smoothed), 1e-3);
  EXPECT_GT(MaxVelocityJump(a, forward), 3e-3);
}

TEST(FuseAnalyticTest, CovarianceIsConsistentWithTheErrors) {
  // Normalised estimation error squared of the body position, averaged over
  // the flight, should be near 3 (chi-square, 3 dof) for a consistent
  // filter; accept [0.3, 10] since the samples are strongly correlated.
  // The analytic GNSS errors are white: the filter's own covariance (without
  // the correlated-error floor) is the one to check.
  const AnalyticFlight a(AnalyticOptions{});
  FusionOptions o = Options(a);
  o.gnss.correlated_error_fraction = 0;
  const FusedTrajectory traj = FuseFlight(a.flight(), a.frame(), o, nullptr);
  double nees = 0;
  int n = 0;
  for (double t = 2; t < 28; t += 0.25) {
    const PoseWithCovariance p = traj.BodyAt(a.Ns(t));
    const Eigen::Vector3d err = a.Position(t) - p.world_from_x.translation;
    nees += err.dot(p.covariance.bottomRightCorner<3, 3>().inverse() * err);
    ++n;
  }
  nees /= n;
  EXPECT_GT(nees, 0.3);
  EXPECT_LT(nees, 10.0);
}

TEST(FuseAnalyticTest, IsDeterministic) {
  const AnalyticFlight a(AnalyticOptions{});
  const FusedTrajectory t1 = FuseFlight(a.flight(), a.frame(), Options(a), nullptr);
  const FusedTrajectory t2 = FuseFlight(a.flight(), a.frame(), Options(a), nullptr);
  ASSERT_EQ(t1.samples().size(), t2.samples().size());
  for (size_t i = 0; i < t1.samples().size(); i += 97) {
    EXPECT_EQ(t1.samples()[i].p_in_world, t2.samples()[i].p_in_world);
    EXPECT_EQ(t1.samples()[i].world_from_body.coeffs(), t2.samples()[i].world_from_body.coeffs());
  }
}

TEST(FuseAnalyticTest, YawFromTrackWithoutHeading) {
  AnalyticOptions ao;
  ao.heading = false;
  const AnalyticFlight a(ao);
  FusionReport report;
  const FusedTrajectory traj = FuseFlight(a.flight(), a.frame(), Options(a), &report);
  EXPECT_EQ(report.init_attitude_source, "gravity + GNSS track");
  EXPECT_THAT(report.warnings, ::testing::Contains(HasSubstr("no heading: yaw initialised from GNSS track")));
  EXPECT_EQ(report.heading_used, 0);
  const Errors e = CameraErrors(a, CameraPriors(a.flight(), traj));
  EXPECT_LT(e.rms_rotation_deg, 0.3);
  EXPECT_LT(e.rms_position_m, 0.03);
}

TEST(FuseAnalyticTest, HoverStartWithoutHeadingWaitsForMotionAndCarriesTheYawBack) {
  // 4 s hover, 3 s speed-up, no heading: the track yaw is only available
  // once moving, and is carried back to the start by the gyro.
  AnalyticOptions ao;
  ao.heading = false;
  ao.hover_s = 4;
  ao.ramp_s = 3;
  const AnalyticFlight a(ao);
  ASSERT_LT((a.Position(0) - a.Position(3.9)).norm(), 1e-12);
  FusionReport report;
  const FusedTrajectory traj = FuseFlight(a.flight(), a.frame(), Options(a), &report);
  EXPECT_EQ(report.init_attitude_source, "gravity + GNSS track");
  EXPECT_THAT(report.warnings, ::testing::Contains(HasSubstr("yaw initialised from GNSS track at")));
  EXPECT_EQ(traj.start_t_ns(), a.flight().imu.samples.front().t_ns);  // started at once, not when moving
  // The yaw during the hover is right too (carried back, then smoothed).
  for (double t : {0.5, 2.0, 3.5}) {
    EXPECT_THAT(traj.WorldFromBody(a.Ns(t)), orthofuse::testing::PoseNear(a.WorldFromBody(t), 0.03, 0.3))
        << t;
  }
  const Errors e = CameraErrors(a, CameraPriors(a.flight(), traj));
  EXPECT_LT(e.rms_rotation_deg, 0.3);

  // With a shorter allowed delay the filter starts later instead, and the
  // frames before that are refused.
  FusionOptions o = Options(a);
  o.init.max_yaw_delay_s = 1.0;
  try {
    FuseFlight(a.flight(), a.frame(), o, nullptr);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_THAT(e.problem(), HasSubstr("after the first frame"));
  }
}

TEST(FuseAnalyticTest, QueriesOutsideTheTrajectoryThrow) {
  const AnalyticFlight a(AnalyticOptions{});
  const FusedTrajectory traj = FuseFlight(a.flight(), a.frame(), Options(a), nullptr);
  EXPECT_TRUE(traj.Covers(traj.start_t_ns()));
  EXPECT_TRUE(traj.Covers(traj.end_t_ns()));
  EXPECT_NO_THROW(traj.WorldFromBody(traj.end_t_ns()));
  EXPECT_THROW(traj.WorldFromBody(traj.end_t_ns() + 1), std::out_of_range);
  EXPECT_THROW(traj.BodyAt(traj.start_t_ns() - 1), std::out_of_range);
  try {
    traj.BodyAt(traj.end_t_ns() + 1000000000);
    FAIL();
  } catch (const std::out_of_range& e) {
    EXPECT_THAT(e.what(), HasSubstr("outside the covered range"));
  }
}

TEST(FuseAnalyticTest, InterpolatesBetweenImuSamples) {
  const AnalyticFlight a(AnalyticOptions{});
  const FusedTrajectory traj = FuseFlight(a.flight(), a.frame(), Options(a), nullptr);
  // Between two samples the interpolated pose must track the truth as well
  // as the samples do (Hermite position, slerp attitude).
  for (double t = 5.0; t < 6.0; t += 0.0011) {
    EXPECT_THAT(traj.WorldFromBody(a.Ns(t)), orthofuse::testing::PoseNear(a.WorldFromBody(t), 0.03, 0.15))
        << t;
  }
}

TEST(FuseAnalyticTest, RejectsBadOptions) {
  const AnalyticFlight a(AnalyticOptions{});
  FusionOptions o;
  o.max_node_interval_s = 0;
  EXPECT_THAT(o.Validate(), HasSubstr("max_node_interval_s"));
  EXPECT_THROW(FuseFlight(a.flight(), a.frame(), o, nullptr), OptionsError);
  o = FusionOptions();
  o.gating.position_chi2 = -1;
  EXPECT_THAT(o.Validate(), HasSubstr("gating.position_chi2"));
  o = FusionOptions();
  o.gnss.use_single = o.gnss.use_dgps = o.gnss.use_rtk_float = o.gnss.use_rtk_fixed = false;
  EXPECT_THAT(o.Validate(), HasSubstr("every fix type is disabled"));
  o = FusionOptions();
  o.imu.gravity_mps2 = 3;
  EXPECT_THAT(o.Validate(), HasSubstr("imu.gravity_mps2"));
  EXPECT_EQ(FusionOptions().Validate(), "");
}

TEST(FuseAnalyticTest, RejectsFlightWithoutImuBeforeTheFirstFrame) {
  AnalyticFlight a(AnalyticOptions{});
  Flight& f = a.mutable_flight();
  f.root = "/data/flight7";
  f.cam.frames.front().t_ns = f.imu.samples.front().t_ns - 1000;
  try {
    FuseFlight(f, a.frame(), Options(a), nullptr);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "/data/flight7/imu0/data.csv");
    EXPECT_THAT(e.problem(), HasSubstr("no IMU samples before the first frame"));
  }
}

TEST(FuseAnalyticTest, RejectsFlightWhoseImuEndsBeforeTheLastFrame) {
  AnalyticFlight a(AnalyticOptions{});
  Flight& f = a.mutable_flight();
  f.imu.samples.resize(f.imu.samples.size() / 2);
  try {
    FuseFlight(f, a.frame(), Options(a), nullptr);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_THAT(e.file(), HasSubstr("imu0/data.csv"));
    EXPECT_THAT(e.problem(), HasSubstr("after the last frame"));
  }
}

TEST(FuseAnalyticTest, RejectsFlightWithAllGnssInvalid) {
  AnalyticFlight a(AnalyticOptions{});
  Flight& f = a.mutable_flight();
  f.root = "/data/flight7";
  for (GnssSample& s : f.gnss.samples) s.fix = GnssFix::kNone;
  try {
    FuseFlight(f, a.frame(), Options(a), nullptr);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "/data/flight7/gnss0/data.csv");
    EXPECT_THAT(e.problem(), HasSubstr("no valid GNSS fix"));
  }
  f.gnss.samples.clear();
  EXPECT_THROW(FuseFlight(f, a.frame(), Options(a), nullptr), InputError);
}

TEST(FuseAnalyticTest, RejectsMalformedImu) {
  AnalyticFlight a(AnalyticOptions{});
  Flight& f = a.mutable_flight();
  f.imu.samples[100].t_ns = f.imu.samples[99].t_ns;
  EXPECT_THROW(
      {
        try {
          FuseFlight(f, a.frame(), Options(a), nullptr);
        } catch (const InputError& e) {
          EXPECT_THAT(e.problem(), HasSubstr("not strictly increasing at sample 100"));
          throw;
        }
      },
      InputError);
  AnalyticFlight b(AnalyticOptions{});
  b.mutable_flight().imu.samples[7].accel_mps2.x() = NAN;
  EXPECT_THROW(FuseFlight(b.flight(), b.frame(), Options(b), nullptr), InputError);
  b.mutable_flight().imu.samples.resize(1);
  EXPECT_THROW(FuseFlight(b.flight(), b.frame(), Options(b), nullptr), InputError);
}

TEST(FuseAnalyticTest, RejectsStartAfterTheFirstFrame) {
  AnalyticFlight a(AnalyticOptions{});
  Flight& f = a.mutable_flight();
  // No position before t = 3 s while the first frame is at t = 1 s.
  for (GnssSample& s : f.gnss.samples) {
    if (a.Seconds(s.t_ns) < 3.0) s.fix = GnssFix::kNone;
  }
  try {
    FuseFlight(f, a.frame(), Options(a), nullptr);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_THAT(e.file(), HasSubstr("gnss0/data.csv"));
    EXPECT_THAT(e.problem(), HasSubstr("after the first frame"));
  }
}

}  // namespace
}  // namespace fusion
}  // namespace orthofuse
