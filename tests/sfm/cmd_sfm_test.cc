// `orthofuse sfm` as a user runs it, on a small simulated flight.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>

#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"
#include "testing/run_cli.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

using Result = testing::CliResult;

// The orthofuse binary under test with `args`.
Result RunCli(const std::string& args) { return testing::RunCli(ORTHOFUSE_BIN, args); }

TEST(CmdSfm, ReconstructsASimulatedFlight) {
  const std::string dir = testing::MakeTempDir("cmd_sfm");
  sim::SimOptions o;
  o.num_frames = 14;
  o.frames_per_strip = 14;
  o.width = 640;
  o.height = 360;
  o.seed = 4;
  o.rtk_float_s = 0;  // a 14-frame flight would be all RTK float
  const sim::SimulatedFlight s = sim::Simulate(o);
  sim::WriteSimulation(s, dir + "/sim");

  const std::string out = dir + "/out";
  const Result r = RunCli("sfm " + dir + "/sim/flight " + out + " --synthetic-observations " + dir +
                          "/sim/truth --synthetic-features 800 --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("registered 14 / 14 frames"));
  for (const char* f : {"trajectory.txt", "sparse/cameras.txt", "sparse/images.txt", "sparse/points3D.txt",
                        "points.ply", "summary.json"}) {
    EXPECT_TRUE(std::filesystem::exists(out + "/" + f)) << f;
  }
  EXPECT_THAT(ReadTextFile(out + "/summary.json"), HasSubstr("\"registered_frames\": 14,"));
  EXPECT_THAT(ReadTextFile(out + "/summary.json"), HasSubstr("\"global_ba_gauge\": \"priors\""));
  // The trajectory is the camera-to-world pose of every frame, near the truth.
  std::istringstream in(ReadTextFile(out + "/trajectory.txt"));
  size_t i = 0;
  double sq = 0;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream l(line);
    std::string t;
    double x, y, z;
    l >> t >> x >> y >> z;
    ASSERT_LT(i, s.truth.world_from_cam.size());
    sq += (Eigen::Vector3d(x, y, z) - s.truth.world_from_cam[i].translation).squaredNorm();
    ++i;
  }
  EXPECT_EQ(i, 14u);
  EXPECT_LT(std::sqrt(sq / 14), 0.05);  // RTK fixed (and a 3 s dropout)
}

TEST(CmdSfm, ExitCodes) {
  Result r = RunCli("sfm /nonexistent/flight /tmp/x");
  EXPECT_EQ(r.exit_code, 3) << r.output;  // bad input names the file
  EXPECT_THAT(r.output, HasSubstr("/nonexistent/flight"));
  r = RunCli("sfm a b --threads 0");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = RunCli("sfm --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("--synthetic-observations"));
}

// Real frames: extraction, prior-guided matching and the mapper.
TEST(CmdSfm, ReconstructsTheRenderedFrames) {
  const std::string dir = testing::MakeTempDir("cmd_sfm");
  sim::SimOptions o;
  o.num_frames = 12;
  o.frames_per_strip = 12;
  o.width = 640;
  o.height = 360;
  o.seed = 5;
  o.rtk_float_s = 0;
  o.gnss_dropout_s = 0;
  const sim::SimulatedFlight s = sim::Simulate(o);
  sim::WriteSimulation(s, dir + "/sim");
  const std::string out = dir + "/out";
  const Result r = RunCli("sfm " + dir + "/sim/flight " + out + " --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("registered 12 / 12 frames"));
  EXPECT_THAT(r.output, HasSubstr("[5/9] match"));
  const std::string summary = ReadTextFile(out + "/summary.json");
  EXPECT_THAT(summary, HasSubstr("\"registered_frames\": 12,"));
  for (const char* f : {"trajectory.txt", "sparse/cameras.txt", "sparse/images.txt", "sparse/points3D.txt",
                        "points.ply"}) {
    EXPECT_TRUE(std::filesystem::exists(out + "/" + f)) << f;
  }
  std::istringstream in(ReadTextFile(out + "/trajectory.txt"));
  size_t i = 0;
  double sq = 0;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream l(line);
    std::string t;
    double x, y, z;
    l >> t >> x >> y >> z;
    ASSERT_LT(i, s.truth.world_from_cam.size());
    sq += (Eigen::Vector3d(x, y, z) - s.truth.world_from_cam[i].translation).squaredNorm();
    ++i;
  }
  EXPECT_EQ(i, 12u);
  EXPECT_LT(std::sqrt(sq / 12), 0.05);  // RTK fixed
}

}  // namespace
}  // namespace orthofuse
