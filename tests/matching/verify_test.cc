#include "orthofuse/matching/verify.h"

#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <random>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace matching {
namespace {

struct Correspondences {
  CameraModel camera;
  std::vector<Eigen::Vector2d> na, nb;  // normalized undistorted coordinates
  std::vector<FeatureMatch> matches;
  std::vector<bool> is_inlier;
  Eigen::Matrix3d b_from_a_rotation;
  Eigen::Vector3d b_from_a_direction;
  Rigid3d b_from_a;
};

// Two nadir views 10 m apart over hilly ground (+-10 m), 300 true
// correspondences with 0.3 px noise and 100 random outliers, shuffled.
Correspondences Make(uint64_t seed) {
  Correspondences c;
  c.camera.width = 1280;
  c.camera.height = 720;
  c.camera.fx = c.camera.fy = 950;
  c.camera.cx = 640;
  c.camera.cy = 360;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> noise(0, 0.3);
  const Eigen::Matrix3d down = Eigen::Vector3d(1, -1, -1).asDiagonal();
  const Rigid3d world_from_a(Eigen::Quaterniond(down), {0, 0, 50});
  const Eigen::Quaterniond tilt(Eigen::AngleAxisd(0.03, Eigen::Vector3d(0.3, 1, 0.2).normalized()));
  const Rigid3d world_from_b(tilt * Eigen::Quaterniond(down), {8, 6, 51});
  const Rigid3d b_from_a = world_from_b.Inverse() * world_from_a;
  c.b_from_a = b_from_a;
  c.b_from_a_rotation = b_from_a.rotation.toRotationMatrix();
  c.b_from_a_direction = b_from_a.translation.normalized();
  const Rigid3d a_from_world = world_from_a.Inverse(), b_from_world = world_from_b.Inverse();
  auto to_normalized = [&](const Eigen::Vector3d& p) { return Eigen::Vector2d(p.x() / p.z(), p.y() / p.z()); };
  for (int k = 0; k < 300; ++k) {
    const double x = 20 * u(rng), y = 12 * u(rng);
    const Eigen::Vector3d p(x, y, 6 * std::sin(0.2 * x) + 4 * std::cos(0.3 * y));
    Eigen::Vector2d a = to_normalized(a_from_world * p), b = to_normalized(b_from_world * p);
    a += Eigen::Vector2d(noise(rng), noise(rng)) / c.camera.fx;
    b += Eigen::Vector2d(noise(rng), noise(rng)) / c.camera.fx;
    c.na.push_back(a);
    c.nb.push_back(b);
    c.is_inlier.push_back(true);
  }
  for (int k = 0; k < 100; ++k) {
    c.na.push_back({0.6 * u(rng), 0.35 * u(rng)});
    c.nb.push_back({0.6 * u(rng), 0.35 * u(rng)});
    c.is_inlier.push_back(false);
  }
  std::vector<uint32_t> order(c.na.size());
  for (uint32_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  for (uint32_t i : order) c.matches.push_back({i, i, 0.0f});
  return c;
}

double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180 / M_PI;
}

TEST(VerifyPairTest, SeparatesInliersFromOutliersAndRecoversThePose) {
  const Correspondences c = Make(1);
  const Verification v = VerifyPair(c.na, c.nb, c.matches, c.camera, VerifyOptions(), 7);
  ASSERT_TRUE(v.verified);
  ASSERT_EQ(v.inlier.size(), c.matches.size());
  int true_kept = 0, false_kept = 0, kept = 0;
  for (size_t k = 0; k < c.matches.size(); ++k) {
    kept += v.inlier[k];
    if (c.is_inlier[c.matches[k].a]) true_kept += v.inlier[k];
    else false_kept += v.inlier[k];
  }
  EXPECT_EQ(kept, v.num_inliers);
  EXPECT_GE(true_kept, 285);  // of 300 (1.5 px threshold, 0.3 px noise)
  EXPECT_LE(false_kept, 3);   // of 100 random pairs, a few may lie on their epipolar line
  EXPECT_LT(AngleDeg(v.b_from_a_rotation, c.b_from_a_rotation), 0.1);
  EXPECT_NEAR(v.b_from_a_direction.norm(), 1.0, 1e-9);
  EXPECT_LT(std::acos(std::clamp(v.b_from_a_direction.dot(c.b_from_a_direction), -1.0, 1.0)) * 180 / M_PI, 1.0);
}

TEST(VerifyPairTest, GrowsTheModelFromAGoodPriorAndFallsBackToRansacFromABadOne) {
  const Correspondences c = Make(5);
  // A prior 0.3 deg and a few degrees of direction off: refined to the truth.
  Rigid3d prior = c.b_from_a;
  prior.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * M_PI / 180, Eigen::Vector3d(1, 2, 0).normalized())) *
                   prior.rotation;
  prior.translation += 0.05 * prior.translation.norm() * Eigen::Vector3d(1, -1, 0.5);
  const Verification good = VerifyPair(c.na, c.nb, c.matches, c.camera, VerifyOptions(), 7, &prior);
  ASSERT_TRUE(good.verified);
  EXPECT_TRUE(good.from_prior);
  int true_kept = 0, false_kept = 0;
  for (size_t k = 0; k < c.matches.size(); ++k) {
    if (c.is_inlier[c.matches[k].a]) true_kept += good.inlier[k];
    else false_kept += good.inlier[k];
  }
  EXPECT_GE(true_kept, 285);
  EXPECT_LE(false_kept, 3);
  EXPECT_LT(AngleDeg(good.b_from_a_rotation, c.b_from_a_rotation), 0.1);
  EXPECT_LT(std::acos(std::clamp(good.b_from_a_direction.dot(c.b_from_a_direction), -1.0, 1.0)) * 180 / M_PI, 1.0);
  // A prior 40 deg off explains nothing: RANSAC decides.
  Rigid3d bad = c.b_from_a;
  bad.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(40 * M_PI / 180, Eigen::Vector3d::UnitX())) * bad.rotation;
  const Verification fallback = VerifyPair(c.na, c.nb, c.matches, c.camera, VerifyOptions(), 7, &bad);
  ASSERT_TRUE(fallback.verified);
  EXPECT_FALSE(fallback.from_prior);
  EXPECT_GE(fallback.num_inliers, 285);
  // The prior can be switched off.
  VerifyOptions no_prior;
  no_prior.use_prior = false;
  EXPECT_FALSE(VerifyPair(c.na, c.nb, c.matches, c.camera, no_prior, 7, &prior).from_prior);
}

TEST(VerifyPairTest, SameSeedSameResult) {
  const Correspondences c = Make(2);
  const Verification a = VerifyPair(c.na, c.nb, c.matches, c.camera, VerifyOptions(), 99);
  const Verification b = VerifyPair(c.na, c.nb, c.matches, c.camera, VerifyOptions(), 99);
  EXPECT_EQ(a.inlier, b.inlier);
  EXPECT_EQ(a.b_from_a_rotation, b.b_from_a_rotation);
  // Another seed: another random sequence, but the same answer up to a few
  // borderline points.
  const Verification d = VerifyPair(c.na, c.nb, c.matches, c.camera, VerifyOptions(), 12345);
  ASSERT_TRUE(d.verified);
  int differ = 0;
  for (size_t k = 0; k < a.inlier.size(); ++k) differ += a.inlier[k] != d.inlier[k];
  EXPECT_LE(differ, 20);  // of 400: points within a fraction of a pixel of the threshold
  EXPECT_NE(PairSeed(1, 2, 3), PairSeed(1, 3, 2));
  EXPECT_NE(PairSeed(1, 2, 3), PairSeed(2, 2, 3));
  EXPECT_EQ(PairSeed(5, 6, 7), PairSeed(5, 6, 7));
}

TEST(VerifyPairTest, TooFewOrOnlyRandomMatchesAreNotVerified) {
  Correspondences c = Make(3);
  std::vector<FeatureMatch> few(c.matches.begin(), c.matches.begin() + 10);
  EXPECT_FALSE(VerifyPair(c.na, c.nb, few, c.camera, VerifyOptions(), 1).verified);
  std::vector<FeatureMatch> random;
  for (const FeatureMatch& m : c.matches) {
    if (!c.is_inlier[m.a]) random.push_back(m);
  }
  const Verification v = VerifyPair(c.na, c.nb, random, c.camera, VerifyOptions(), 1);
  EXPECT_LT(v.num_inliers, VerifyOptions().min_inliers + 5);
  // Degenerate: every point the same.
  std::vector<Eigen::Vector2d> same(400, Eigen::Vector2d(0.1, 0.1));
  EXPECT_FALSE(VerifyPair(same, same, c.matches, c.camera, VerifyOptions(), 1).verified);
}

TEST(VerifyOptionsTest, BadOptionsAreRejected) {
  EXPECT_EQ(VerifyOptions().Validate(), "");
  VerifyOptions o;
  o.max_error_px = 0;
  EXPECT_NE(o.Validate().find("max_error_px"), std::string::npos);
  o = VerifyOptions();
  o.confidence = 1.0;
  EXPECT_NE(o.Validate().find("confidence"), std::string::npos);
  o = VerifyOptions();
  o.prior_accept_ratio = 1.5;
  EXPECT_NE(o.Validate().find("prior_accept_ratio"), std::string::npos);
  o = VerifyOptions();
  o.min_inliers = 4;
  EXPECT_NE(o.Validate().find("min_inliers"), std::string::npos);
  const Correspondences c = Make(4);
  EXPECT_THROW(VerifyPair(c.na, c.nb, c.matches, c.camera, o, 1), OptionsError);
}

}  // namespace
}  // namespace matching
}  // namespace orthofuse
