// 'orthofuse simulate' argument handling (the subcommand is compiled in).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace cli {
namespace {

using ::testing::HasSubstr;

int RunCli(std::vector<std::string> args) {
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  return RunSimulate(static_cast<int>(argv.size()), argv.data());
}

std::string UsageMessage(std::vector<std::string> args) {
  try {
    RunCli(std::move(args));
  } catch (const UsageError& e) {
    return e.message;
  }
  return "";
}

TEST(CmdSimulateTest, RejectsBadArguments) {
  EXPECT_THAT(UsageMessage({"--scene", "road"}), HasSubstr("--out"));
  EXPECT_THAT(UsageMessage({"--out", "/tmp/x", "--scene", "moon"}), HasSubstr("--scene"));
  EXPECT_THAT(UsageMessage({"--out", "/tmp/x", "--frames", "0"}), HasSubstr("--frames"));
  EXPECT_THAT(UsageMessage({"--out", "/tmp/x", "--frames", "ten"}), HasSubstr("not an integer"));
  EXPECT_THAT(UsageMessage({"--out", "/tmp/x", "--width", "4"}), HasSubstr("--width"));
  EXPECT_THAT(UsageMessage({"--out", "/tmp/x", "--gnss", "ppp"}), HasSubstr("--gnss"));
  EXPECT_THAT(UsageMessage({"--out", "/tmp/x", "--seed", "-3"}), HasSubstr("--seed"));
  EXPECT_EQ(RunCli({"--bogus"}), kUsage);
  EXPECT_EQ(RunCli({"--help"}), kOk);
}

TEST(CmdSimulateTest, WritesAReadableFlight) {
  const std::string out = testing::MakeTempDir("cmd_simulate");
  ASSERT_EQ(RunCli({"--out", out, "--scene", "flat", "--seed", "5", "--frames", "3", "--width", "64", "--height", "36",
                 "--gnss", "single", "--no-radar", "--no-heading"}),
            kOk);
  const Flight f = ReadFlight(out + "/flight");
  EXPECT_EQ(f.cam.frames.size(), 3u);
  EXPECT_EQ(f.cam.model.width, 64);
  EXPECT_FALSE(f.radar.has_value());
  EXPECT_FALSE(f.HasHeading());
  EXPECT_EQ(f.gnss.samples[0].fix, GnssFix::kSingle);
  const sim::LoadedTruth t = sim::LoadTruth(out + "/truth");
  EXPECT_EQ(t.options.scene, sim::SceneKind::kFlat);
  EXPECT_EQ(t.options.seed, 5u);
  EXPECT_EQ(t.truth.frame_t_ns.size(), 3u);
}

}  // namespace
}  // namespace cli
}  // namespace orthofuse
