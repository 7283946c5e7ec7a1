#include "testing/pose_matchers.h"

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

namespace orthofuse {
namespace testing {
namespace {

class PoseNearMatcher : public ::testing::MatcherInterface<const Rigid3d&> {
 public:
  PoseNearMatcher(const Rigid3d& expected, double max_m, double max_deg)
      : expected_(expected), max_m_(max_m), max_deg_(max_deg) {}
  bool MatchAndExplain(const Rigid3d& actual, ::testing::MatchResultListener* listener) const override {
    const double dt = (actual.translation - expected_.translation).norm();
    const double dr = RotationDistanceRad(actual.rotation, expected_.rotation) * 180.0 / M_PI;
    *listener << "translation differs by " << dt << " m, rotation by " << dr << " deg";
    return dt <= max_m_ && dr <= max_deg_;
  }
  void DescribeTo(std::ostream* os) const override {
    *os << "is a pose within " << max_m_ << " m and " << max_deg_ << " deg of t=["
        << expected_.translation.transpose() << "]";
  }

 private:
  Rigid3d expected_;
  double max_m_, max_deg_;
};

}  // namespace

::testing::Matcher<const Rigid3d&> PoseNear(const Rigid3d& expected, double max_m, double max_deg) {
  return ::testing::MakeMatcher(new PoseNearMatcher(expected, max_m, max_deg));
}

std::string SourceDir() {
  const char* env = std::getenv("ORTHOFUSE_SOURCE_DIR");
  if (env && *env) return env;
  return ORTHOFUSE_TEST_SOURCE_DIR;
}

namespace {
std::filesystem::path TestRoot() {
  return std::filesystem::temp_directory_path() / ("orthofuse_test_" + std::to_string(::getpid()));
}
void RemoveTestRoot() {
  std::error_code ec;
  if (!std::getenv("ORTHOFUSE_KEEP_TEST_DIRS")) std::filesystem::remove_all(TestRoot(), ec);
}
}  // namespace

std::string MakeTempDir(const std::string& tag) {
  static const bool registered = (std::atexit(RemoveTestRoot), true);
  (void)registered;
  const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = tag;
  if (info) name += std::string("_") + info->test_suite_name() + "_" + info->name();
  for (char& c : name) {
    if (c == '/') c = '_';
  }
  const std::filesystem::path dir = TestRoot() / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

}  // namespace testing
}  // namespace orthofuse
