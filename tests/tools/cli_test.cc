// The orthofuse command as a user runs it: exit codes, usage errors, --help.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <string>
#include <sys/wait.h>

#include "orthofuse/sensor/flight_io.h"
#include "testing/pose_matchers.h"
#include "testing/run_cli.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

using Result = testing::CliResult;

// The orthofuse binary under test with `args`.
Result RunCli(const std::string& args) { return testing::RunCli(ORTHOFUSE_BIN, args); }

TEST(Cli, UsageErrorsExitWithTwo) {
  Result r = RunCli("");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("usage: orthofuse COMMAND"));
  r = RunCli("frobnicate");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("unknown command 'frobnicate'"));
  r = RunCli("info");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("missing argument FLIGHT"));
  r = RunCli("info a b");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("unexpected argument 'b'"));
  r = RunCli("info --bogus x");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("unknown option '--bogus'"));
}

TEST(Cli, EveryCommandHasHelp) {
  const Result top = RunCli("--help");
  EXPECT_EQ(top.exit_code, 0);
  for (const char* cmd : {"simulate", "info", "fuse", "terrain", "sfm", "ortho", "evaluate"}) {
    EXPECT_THAT(top.output, HasSubstr(cmd));
    const Result r = RunCli(std::string(cmd) + " --help");
    EXPECT_EQ(r.exit_code, 0) << cmd << ": " << r.output;
    EXPECT_THAT(r.output, HasSubstr("usage: orthofuse " + std::string(cmd))) << r.output;
  }
}

TEST(Cli, InfoRejectsABadFlightWithExitThreeAndNamesTheFile) {
  const Result r = RunCli("info /nonexistent/flight");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_THAT(r.output, HasSubstr("/nonexistent/flight: flight folder does not exist"));
  const std::string dir = testing::MakeTempDir("cli");
  const Result r2 = RunCli("info " + dir);
  EXPECT_EQ(r2.exit_code, 3);
  EXPECT_THAT(r2.output, HasSubstr(dir + "/cam0: missing folder"));
}

}  // namespace
}  // namespace orthofuse
