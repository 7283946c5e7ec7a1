#include "orthofuse/ortho/tum.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = testing::MakeTempDir("tum") + "/" + name;
  std::ofstream(path) << text;
  return path;
}

TEST(Tum, RoundTripIsExactToTheNanosecondAndKeepsTheOrigin) {
  ortho::TumTrajectory t;
  t.origin = GeodeticPoint{45.05, 7.6, 260.25};
  t.poses.push_back(
      {1700000000123456789, Rigid3d(Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5), {1.5, -2.25, 50.125})});
  t.poses.push_back({1700000000923456789, Rigid3d(Eigen::Quaterniond(0, 1, 0, 0), {-3, 4, 51})});
  const std::string path = testing::MakeTempDir("tum") + "/t.txt";
  ortho::WriteTumTrajectory(path, t, "test trajectory");
  const ortho::TumTrajectory r = ortho::ReadTumTrajectory(path);
  ASSERT_EQ(r.poses.size(), 2u);
  ASSERT_TRUE(r.origin.has_value());
  EXPECT_NEAR(r.origin->lat_deg, 45.05, 1e-9);
  EXPECT_NEAR(r.origin->lon_deg, 7.6, 1e-9);
  EXPECT_NEAR(r.origin->height_m, 260.25, 1e-4);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(r.poses[i].t_ns, t.poses[i].t_ns);
    EXPECT_THAT(r.poses[i].world_from_x, testing::PoseNear(t.poses[i].world_from_x, 1e-6, 1e-6));
  }
}

TEST(Tum, ReadsTheFusionHeader) {
  const std::string path = Write("prior.txt",
                                 "# orthofuse prior camera trajectory of flight 'x' (GNSS/IMU EKF)\n"
                                 "# camera-to-world (world_from_cam); world = ENU at lat 45.050000000 deg, "
                                 "lon 7.600000000 deg, h 260.0000 "
                                 "m (WGS84 ellipsoidal)\n"
                                 "# t_seconds tx ty tz qx qy qz qw\n"
                                 "1700000001.5 1 2 3 0 0 0 1\n");
  const ortho::TumTrajectory r = ortho::ReadTumTrajectory(path);
  ASSERT_TRUE(r.origin.has_value());
  EXPECT_EQ(r.poses.at(0).t_ns, 1700000001500000000);
  // Without such a line there is no origin.
  EXPECT_FALSE(ortho::ReadTumTrajectory(Write("plain.txt", "1 0 0 0 0 0 0 1\n")).origin.has_value());
}

TEST(Tum, RejectsMalformedLinesNamingFileAndLine) {
  struct Case {
    std::string text, problem;
  };
  const std::vector<Case> cases = {
      {"# h\n1 2 3 4 0 0 0\n", ":2: expected 8 fields"},
      {"1 2 3 x 0 0 0 1\n", ":1: bad number 'x' in field 4"},
      {"1 2 3 4 0 0 0 2\n", ":1: quaternion (qx qy qz qw) is not unit"},
      {"2 0 0 0 0 0 0 1\n\n1 0 0 0 0 0 0 1\n", ":3: timestamp 1 does not increase"},
      {"1.2.3 0 0 0 0 0 0 1\n", ":1: bad timestamp '1.2.3'"},
      {"1 nan 0 0 0 0 0 1\n", ":1: bad number 'nan'"},
      {"# only comments\n", ": no pose in the file"},
  };
  for (const Case& c : cases) {
    const std::string path = Write("bad.txt", c.text);
    try {
      ortho::ReadTumTrajectory(path);
      ADD_FAILURE() << "accepted: " << c.text;
    } catch (const InputError& e) {
      EXPECT_THAT(e.what(), HasSubstr(path + c.problem)) << c.text;
    }
  }
  EXPECT_THROW(ortho::ReadTumTrajectory("/nonexistent/t.txt"), InputError);
}

TEST(Tum, PosesAtTimesMatchesInterpolatesOrLeavesOut) {
  ortho::TumTrajectory t;
  t.poses.push_back({1000000000, Rigid3d(Eigen::Quaterniond::Identity(), {0, 0, 0})});
  t.poses.push_back({2000000000, Rigid3d(Eigen::Quaterniond::Identity(), {10, 0, 0})});
  t.poses.push_back({9000000000, Rigid3d(Eigen::Quaterniond::Identity(), {20, 0, 0})});
  const std::vector<int64_t> times = {1000000500, 1500000000, 2000000000, 5000000000, 10000000000};
  const std::vector<Rigid3d> exact = ortho::PosesAtTimes(t, times);
  EXPECT_EQ(exact[0].translation.x(), 0);  // within 1 ms
  EXPECT_TRUE(std::isnan(exact[1].translation.x()));
  EXPECT_EQ(exact[2].translation.x(), 10);
  EXPECT_TRUE(std::isnan(exact[3].translation.x()));
  EXPECT_TRUE(std::isnan(exact[4].translation.x()));
  const std::vector<Rigid3d> interp = ortho::PosesAtTimes(t, times, 1000000, true, 2000000000);
  EXPECT_NEAR(interp[1].translation.x(), 5.0, 1e-12);
  EXPECT_TRUE(std::isnan(interp[3].translation.x()));  // the 7 s gap is too long
  EXPECT_TRUE(std::isnan(interp[4].translation.x()));  // no extrapolation
}

TEST(Tum, ParseSecondsToNs) {
  int64_t t = 0;
  EXPECT_TRUE(ortho::ParseSecondsToNs("1700000000.000000001", &t));
  EXPECT_EQ(t, 1700000000000000001);
  EXPECT_TRUE(ortho::ParseSecondsToNs("12", &t));
  EXPECT_EQ(t, 12000000000);
  EXPECT_TRUE(ortho::ParseSecondsToNs("-0.5", &t));
  EXPECT_EQ(t, -500000000);
  EXPECT_TRUE(ortho::ParseSecondsToNs(".25", &t));
  EXPECT_EQ(t, 250000000);
  EXPECT_TRUE(ortho::ParseSecondsToNs("1.1234567899", &t));  // digits past ns are cut
  EXPECT_EQ(t, 1123456789);
  for (const char* bad : {"", ".", "1e9", "1.5s", "99999999999999999999", "+-1"}) {
    EXPECT_FALSE(ortho::ParseSecondsToNs(bad, &t)) << bad;
  }
}

}  // namespace
}  // namespace orthofuse
