#include "orthofuse/sfm/absolute_pose.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace sfm {
namespace {

struct PnpScene {
  Rigid3d cam_from_world;  // truth
  std::vector<Eigen::Vector2d> normalized;
  std::vector<Eigen::Vector3d> points;
  std::vector<char> is_outlier;
};

// Nadir camera 50 m above undulating ground; `outliers` of the 2D points
// replaced by random positions; `noise` in normalised units.
PnpScene MakeScene(int n, double outlier_fraction, double noise, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> g(0, 1);
  PnpScene s;
  const Rigid3d world_from_cam(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())) *
                                   Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ())),
                               Eigen::Vector3d(12, -7, 65));
  s.cam_from_world = world_from_cam.Inverse();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d x(0.65 * u(rng), 0.37 * u(rng));
    Eigen::Vector3d ray = world_from_cam.rotation * Eigen::Vector3d(x.x(), x.y(), 1);
    // Ground z = 15 + 2 sin(...): intersect approximately by iteration.
    double t = (65 - 15) / -ray.z();
    for (int k = 0; k < 20; ++k) {
      const Eigen::Vector3d p = world_from_cam.translation + t * ray;
      const double gz = 15 + 2 * std::sin(0.05 * p.x()) * std::cos(0.04 * p.y());
      t = (world_from_cam.translation.z() - gz) / -ray.z();
    }
    s.points.push_back(world_from_cam.translation + t * ray);
    const bool outlier = u(rng) * 0.5 + 0.5 < outlier_fraction;
    s.is_outlier.push_back(outlier);
    s.normalized.push_back(outlier ? Eigen::Vector2d(0.65 * u(rng), 0.37 * u(rng))
                                   : Eigen::Vector2d(x + noise * Eigen::Vector2d(g(rng), g(rng))));
  }
  return s;
}

Rigid3d Perturb(const Rigid3d& cam_from_world, double metres, double degrees) {
  Rigid3d world_from_cam = cam_from_world.Inverse();
  world_from_cam.translation += Eigen::Vector3d(0.6, -0.8, 0.0) * metres;
  world_from_cam.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(degrees * M_PI / 180, Eigen::Vector3d(1, 1, 0).normalized())) *
      world_from_cam.rotation;
  return world_from_cam.Inverse();
}

TEST(EstimateAbsolutePose, RecoversThePoseFromAnOffPriorWithOutliers) {
  const PnpScene s = MakeScene(400, 0.3, 0.0, 1);
  std::mt19937_64 rng(7);
  const double focal = 1430;
  const AbsolutePoseResult r =
      EstimateAbsolutePose(s.normalized, s.points, Perturb(s.cam_from_world, 3.0, 1.0), focal, {}, &rng);
  ASSERT_TRUE(r.success);
  EXPECT_THAT(r.cam_from_world.Inverse(),
              orthofuse::testing::PoseNear(s.cam_from_world.Inverse(), 1e-6, 1e-6));
  // The inliers are exactly the clean correspondences (outliers land far away).
  size_t wrong = 0, clean = 0;
  for (size_t i = 0; i < s.points.size(); ++i) {
    clean += !s.is_outlier[i];
    wrong += (r.inlier_mask[i] != 0) == (s.is_outlier[i] != 0);
  }
  EXPECT_LE(wrong, 2u);
  EXPECT_NEAR(static_cast<double>(r.num_inliers), static_cast<double>(clean), 2.0);
  EXPECT_LT(r.inlier_rmse_px, 1e-3);
  EXPECT_LE(r.num_trials, 300);
}

TEST(EstimateAbsolutePose, NoisyObservationsGiveAnAccuratePose) {
  const double focal = 1430;
  const PnpScene s = MakeScene(600, 0.05, 0.5 / focal, 2);
  std::mt19937_64 rng(8);
  const AbsolutePoseResult r =
      EstimateAbsolutePose(s.normalized, s.points, Perturb(s.cam_from_world, 1.5, 0.3), focal, {}, &rng);
  ASSERT_TRUE(r.success);
  // 0.5 px noise, 600 points: centimetres and hundredths of a degree.
  EXPECT_THAT(r.cam_from_world.Inverse(),
              orthofuse::testing::PoseNear(s.cam_from_world.Inverse(), 0.03, 0.01));
  EXPECT_GT(r.inlier_rmse_px, 0.4);
  EXPECT_LT(r.inlier_rmse_px, 1.0);
}

TEST(EstimateAbsolutePose, SameSeedSameResultAndFailureIsReported) {
  const PnpScene s = MakeScene(200, 0.4, 0.3 / 1430, 3);
  const Rigid3d prior = Perturb(s.cam_from_world, 2.0, 0.5);
  std::mt19937_64 a(5), b(5);
  const AbsolutePoseResult ra = EstimateAbsolutePose(s.normalized, s.points, prior, 1430, {}, &a);
  const AbsolutePoseResult rb = EstimateAbsolutePose(s.normalized, s.points, prior, 1430, {}, &b);
  EXPECT_EQ(ra.cam_from_world.translation, rb.cam_from_world.translation);
  EXPECT_EQ(ra.inlier_mask, rb.inlier_mask);
  EXPECT_EQ(ra.num_trials, rb.num_trials);

  // All outliers: no pose, the prior is returned.
  PnpScene junk = MakeScene(100, 1.01, 0.0, 4);
  const AbsolutePoseResult rj = EstimateAbsolutePose(junk.normalized, junk.points, prior, 1430, {}, &a);
  EXPECT_FALSE(rj.success);
  // Too few correspondences.
  std::vector<Eigen::Vector2d> few(s.normalized.begin(), s.normalized.begin() + 5);
  std::vector<Eigen::Vector3d> few3(s.points.begin(), s.points.begin() + 5);
  const AbsolutePoseResult rf = EstimateAbsolutePose(few, few3, prior, 1430, {}, &a);
  EXPECT_FALSE(rf.success);
  EXPECT_EQ(rf.cam_from_world.translation, prior.translation);

  AbsolutePoseOptions bad;
  bad.max_num_trials = 1;
  bad.min_num_trials = 5;
  EXPECT_THAT(bad.Validate(), ::testing::HasSubstr("max_num_trials"));
  EXPECT_THROW(EstimateAbsolutePose(s.normalized, s.points, prior, 1430, bad, &a), OptionsError);
}

// The position alone at a known attitude: from 3 m off it recovers the
// camera centre to millimetres on noise-free data with 20 % outliers, holds
// the rotation exactly, and flags the outliers; with the rotation 0.05 deg
// off (a fused attitude) the centre is still within its tilt x depth (5 cm).
TEST(EstimateAbsolutePosition, RecoversThePositionAtTheGivenAttitude) {
  const PnpScene s = MakeScene(200, 0.2, 0.0, 31);
  const Rigid3d start = Perturb(s.cam_from_world, 3.0, 0.0);
  const AbsolutePoseResult r = EstimateAbsolutePosition(s.normalized, s.points, start, 1430, {});
  ASSERT_TRUE(r.success);
  EXPECT_EQ(r.cam_from_world.rotation.coeffs(), start.rotation.coeffs());
  EXPECT_LT((r.cam_from_world.Inverse().translation - s.cam_from_world.Inverse().translation).norm(), 1e-3);
  size_t flagged_outliers = 0, outliers = 0;
  for (size_t i = 0; i < s.is_outlier.size(); ++i) {
    outliers += s.is_outlier[i];
    flagged_outliers += s.is_outlier[i] && !r.inlier_mask[i];
  }
  EXPECT_GE(flagged_outliers + 2, outliers);
  EXPECT_GE(r.num_inliers, s.is_outlier.size() - outliers);

  const Rigid3d tilted = Perturb(s.cam_from_world, 3.0, 0.05);
  const AbsolutePoseResult t = EstimateAbsolutePosition(s.normalized, s.points, tilted, 1430, {});
  ASSERT_TRUE(t.success);
  const double dp = (t.cam_from_world.Inverse().translation - s.cam_from_world.Inverse().translation).norm();
  EXPECT_GT(dp, 0.005);  // the attitude error shows up as a shift...
  EXPECT_LT(dp, 0.05 * M_PI / 180 * 50 * 1.5);  // ...of about tilt x depth

  // Too few correspondences: no success, the initial pose returned.
  const std::vector<Eigen::Vector2d> few(s.normalized.begin(), s.normalized.begin() + 5);
  const std::vector<Eigen::Vector3d> few3(s.points.begin(), s.points.begin() + 5);
  const AbsolutePoseResult f = EstimateAbsolutePosition(few, few3, start, 1430, {});
  EXPECT_FALSE(f.success);
  EXPECT_EQ(f.cam_from_world.translation, start.translation);
  AbsolutePoseOptions bad;
  bad.max_error_px = 0;
  EXPECT_THROW(EstimateAbsolutePosition(s.normalized, s.points, start, 1430, bad), OptionsError);
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
