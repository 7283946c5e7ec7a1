// The orthofuse command as a user runs it: exit codes, usage errors, --help.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <string>
#include <sys/wait.h>

#include "orthofuse/sensor/flight_io.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

struct Result {
  int exit_code;
  std::string output;  // stdout and stderr
};

Result RunCli(const std::string& args) {
  const std::string cmd = std::string(ORTHOFUSE_BIN) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  Result r{-1, ""};
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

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
