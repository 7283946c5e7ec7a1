// `orthofuse fuse FLIGHT OUT` as a user runs it, on a simulated flight
// written to disk.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

#include "orthofuse/fusion/fusion.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
#include "testing/pose_matchers.h"
#include "testing/run_cli.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

using Result = testing::CliResult;

// The orthofuse binary under test with `args`.
Result RunCli(const std::string& args) { return testing::RunCli(ORTHOFUSE_BIN, args); }

sim::SimulatedFlight SmallSim() {
  sim::SimOptions o;
  o.seed = 11;
  o.num_frames = 24;
  o.radar = false;
  return sim::Simulate(o);
}

TEST(FuseCommandTest, WritesCameraPriorsThatMatchTheTruth) {
  const sim::SimulatedFlight s = SmallSim();
  const std::string dir = orthofuse::testing::MakeTempDir("fuse_cmd");
  WriteFlight(s.flight, dir + "/flight");
  const Result r = RunCli("fuse " + dir + "/flight " + dir + "/out");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("forward filter + RTS smoother"));
  EXPECT_THAT(r.output, HasSubstr("wrote 24 camera priors"));
  const std::vector<fusion::PoseWithCovariance> cams = fusion::ReadCameraPriors(dir + "/out");
  ASSERT_EQ(cams.size(), 24u);
  // The files hold what the library computes on the flight as read back ...
  FlightReadOptions read_options;
  read_options.check_frames = false;
  const Flight flight = ReadFlight(dir + "/flight", read_options);
  const LocalFrame frame(flight.Origin());
  const std::vector<fusion::PoseWithCovariance> expected =
      fusion::CameraPriors(flight, fusion::FuseFlight(flight, frame, fusion::FusionOptions(), nullptr));
  double err2 = 0;
  for (size_t i = 0; i < cams.size(); ++i) {
    EXPECT_EQ(cams[i].t_ns, s.flight.cam.frames[i].t_ns);
    EXPECT_THAT(cams[i].world_from_x, orthofuse::testing::PoseNear(expected[i].world_from_x, 2e-6, 1e-6))
        << i;
    for (int k = 0; k < 6; ++k) {
      EXPECT_NEAR(std::sqrt(cams[i].covariance(k, k)), std::sqrt(expected[i].covariance(k, k)), 1e-6) << i;
    }
    // ... and that is near the truth (one straight strip: roll/pitch are
    // only as good as the accelerometer bias allows, ~0.5 deg).
    EXPECT_THAT(cams[i].world_from_x, orthofuse::testing::PoseNear(s.truth.world_from_cam[i], 0.15, 1.0))
        << i;
    err2 += (cams[i].world_from_x.translation - s.truth.world_from_cam[i].translation).squaredNorm();
  }
  EXPECT_LT(std::sqrt(err2 / cams.size()), 0.05);
}

TEST(FuseCommandTest, OnlineAndNoHeadingOptions) {
  const sim::SimulatedFlight s = SmallSim();
  const std::string dir = orthofuse::testing::MakeTempDir("fuse_cmd_opts");
  WriteFlight(s.flight, dir + "/flight");
  const Result r = RunCli("fuse " + dir + "/flight " + dir + "/out --online --no-heading");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("forward filter only (online)"));
  EXPECT_THAT(r.output, HasSubstr("attitude initialised from gravity + GNSS track"));
  EXPECT_THAT(r.output, HasSubstr("heading updates used 0"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/out/prior_sigmas.csv"));
}

TEST(FuseCommandTest, BadInputExitsWith3AndNamesTheFile) {
  sim::SimulatedFlight s = SmallSim();
  for (GnssSample& g : s.flight.gnss.samples) {
    g.fix = GnssFix::kNone;
    g.heading_deg = g.sigma_heading_deg = NAN;
  }
  s.flight.origin_hint = s.options.origin;  // the reader needs an origin
  const std::string dir = orthofuse::testing::MakeTempDir("fuse_cmd_bad");
  WriteFlight(s.flight, dir + "/flight");
  const Result r = RunCli("fuse " + dir + "/flight " + dir + "/out");
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output, HasSubstr(dir + "/flight/gnss0/data.csv"));
  // The reader already refuses it (FuseFlight would too, see fuse_flight_test).
  EXPECT_THAT(r.output, HasSubstr("fix 0"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/out/prior_trajectory.txt"));

  const Result usage = RunCli("fuse " + dir + "/flight");
  EXPECT_EQ(usage.exit_code, 2) << usage.output;
  const Result bad_option = RunCli("fuse " + dir + "/flight " + dir + "/out --gnss-sigma-scale 0");
  EXPECT_EQ(bad_option.exit_code, 2) << bad_option.output;
}

}  // namespace
}  // namespace orthofuse
