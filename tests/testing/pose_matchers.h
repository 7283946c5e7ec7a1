// GMock matchers for poses: EXPECT_THAT(est, PoseNear(truth, 0.01, 0.1)).
#pragma once

#include <gmock/gmock.h>

#include <string>

#include "orthofuse/geometry/rigid3.h"

namespace orthofuse {
namespace testing {

// Translation within `max_m` metres and rotation within `max_deg` degrees.
::testing::Matcher<const Rigid3d&> PoseNear(const Rigid3d& expected, double max_m, double max_deg);

// Test data folder: $ORTHOFUSE_SOURCE_DIR (set by ctest) or the compile-time source dir.
std::string SourceDir();
// A fresh empty directory under the system temp dir, unique to this test;
// all are removed at exit unless ORTHOFUSE_KEEP_TEST_DIRS is set.
std::string MakeTempDir(const std::string& tag);

}  // namespace testing
}  // namespace orthofuse
