// The static orthofuse binary of scripts/build_static.sh (docs/static.md):
// `ldd` calls it not a dynamic executable, and it prints what the normal
// (dynamic) build prints. Skipped when the static binary has not been built
// (it is not part of every build: OpenCV from source takes ~15 min).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <regex>
#include <string>

#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

int RunShell(const std::string& cmd, std::string* output) {
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return -1;
  std::array<char, 4096> buf;
  size_t n;
  output->clear();
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) output->append(buf.data(), n);
  const int status = pclose(p);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// ORTHOFUSE_STATIC_BIN, else build-static/tools/orthofuse/orthofuse in the source tree.
std::string StaticBinaryPath() {
  if (const char* env = std::getenv("ORTHOFUSE_STATIC_BIN")) return env;
  return std::string(ORTHOFUSE_SOURCE) + "/build-static/tools/orthofuse/orthofuse";
}

class StaticBinary : public ::testing::Test {
 protected:
  void SetUp() override {
    bin_ = StaticBinaryPath();
    struct stat st;
    if (::stat(bin_.c_str(), &st) != 0)
      GTEST_SKIP() << "no static binary at " << bin_ << " (scripts/build_static.sh)";
  }
  std::string bin_;
};

TEST_F(StaticBinary, LddSaysNotDynamic) {
  std::string out;
  const int rc = RunShell("ldd " + bin_, &out);
  EXPECT_NE(rc, 0) << out;  // ldd fails on a static executable
  EXPECT_THAT(out, HasSubstr("not a dynamic executable"));
  ASSERT_EQ(RunShell("file -b " + bin_ + " || true", &out), 0);
  if (!out.empty() && out.find("cannot open") == std::string::npos &&
      out.find("not found") == std::string::npos) {
    EXPECT_THAT(out, HasSubstr("statically linked"));
  }
}

TEST_F(StaticBinary, PrintsWhatTheDynamicBuildPrints) {
  std::string s, d;
  ASSERT_EQ(RunShell(bin_ + " --version", &s), 0) << s;
  ASSERT_EQ(RunShell(std::string(ORTHOFUSE_BIN) + " --version", &d), 0) << d;
  EXPECT_EQ(s, d);
  // `info` on the bundled sample: reader, camera model, GNSS / radar summaries.
  const std::string flight = std::string(ORTHOFUSE_SOURCE) + "/data_samples/road24/flight";
  ASSERT_EQ(RunShell(bin_ + " info " + flight, &s), 0) << s;
  ASSERT_EQ(RunShell(std::string(ORTHOFUSE_BIN) + " info " + flight, &d), 0) << d;
  const std::regex timing("\\(read in [0-9.]+ s\\)");  // the one timing field
  EXPECT_EQ(std::regex_replace(s, timing, "(read in T)"), std::regex_replace(d, timing, "(read in T)"));
  // A usage error exits 2 in both.
  EXPECT_EQ(RunShell(bin_ + " frobnicate", &s), 2);
}

// The README demo stages (scripts/demo.sh: fuse, terrain, ortho) with both
// binaries: every output file byte for byte the same.
TEST_F(StaticBinary, DemoOutputsAreIdentical) {
  const std::string flight = std::string(ORTHOFUSE_SOURCE) + "/data_samples/road24/flight";
  const std::string out_static = testing::MakeTempDir("static_demo"),
                    out_dynamic = testing::MakeTempDir("dynamic_demo");
  std::string log;
  for (const char* stage : {"fuse", "terrain", "ortho"}) {
    ASSERT_EQ(RunShell(bin_ + " " + stage + " " + flight + " " + out_static, &log), 0) << log;
    ASSERT_EQ(RunShell(std::string(ORTHOFUSE_BIN) + " " + stage + " " + flight + " " + out_dynamic, &log), 0)
        << log;
  }
  for (const char* file : {"prior_trajectory.txt", "prior_sigmas.csv", "dtm.tif", "ortho.tif"}) {
    const std::string a = ReadTextFile(out_static + "/" + file), b = ReadTextFile(out_dynamic + "/" + file);
    EXPECT_GT(a.size(), 100u) << file;
    EXPECT_TRUE(a == b) << file << " differs: " << a.size() << " vs " << b.size() << " bytes";
  }
}

}  // namespace
}  // namespace orthofuse
