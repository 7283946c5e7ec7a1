#include "orthofuse/sfm/triangulation.h"

#include <gtest/gtest.h>

#include <random>

namespace orthofuse {
namespace sfm {
namespace {

Rigid3d NadirCamFromWorld(const Eigen::Vector3d& center) {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())), center).Inverse();
}

Eigen::Vector2d Observe(const Rigid3d& cam_from_world, const Eigen::Vector3d& X) {
  const Eigen::Vector3d p = cam_from_world * X;
  return p.head<2>() / p.z();
}

TEST(TriangulateMultiView, ExactWithoutNoise) {
  const std::vector<Rigid3d> cams = {NadirCamFromWorld({0, 0, 50}), NadirCamFromWorld({8, 0, 50.5}),
                                     NadirCamFromWorld({16, 0.3, 49.8})};
  const Eigen::Vector3d X(7.3, -4.1, 12.25);
  std::vector<Eigen::Vector2d> xs;
  for (const Rigid3d& c : cams) xs.push_back(Observe(c, X));
  Eigen::Vector3d out;
  ASSERT_TRUE(TriangulateMultiView(cams, xs, 0, &out));  // DLT alone
  EXPECT_LT((out - X).norm(), 1e-8);
  ASSERT_TRUE(TriangulateMultiView({cams[0], cams[1]}, {xs[0], xs[1]}, 3, &out));
  EXPECT_LT((out - X).norm(), 1e-9);
  // Baseline 8 m at ~38 m: angle = 2 atan(4 / 38) ~ 12 deg.
  const double angle = TriangulationAngleDeg({0, 0, 50}, {8, 0, 50.5}, X);
  const Eigen::Vector3d a = Eigen::Vector3d(0, 0, 50) - X, b = Eigen::Vector3d(8, 0, 50.5) - X;
  EXPECT_NEAR(angle, std::acos(a.normalized().dot(b.normalized())) * 180 / M_PI, 1e-12);
  EXPECT_GT(angle, 10);
  EXPECT_LT(angle, 14);
}

TEST(TriangulateMultiView, RefinementReducesTheErrorUnderNoise) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0, 1.0 / 1430);  // 1 px
  double dlt = 0, refined = 0;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<Rigid3d> cams;
    std::vector<Eigen::Vector2d> xs;
    const Eigen::Vector3d X(5 + trial * 0.01, -3, 10);
    for (int i = 0; i < 5; ++i) {
      cams.push_back(NadirCamFromWorld({8.0 * i, 0, 50}));
      xs.push_back(Observe(cams.back(), X) + Eigen::Vector2d(n(rng), n(rng)));
    }
    Eigen::Vector3d a, b;
    ASSERT_TRUE(TriangulateMultiView(cams, xs, 0, &a));
    ASSERT_TRUE(TriangulateMultiView(cams, xs, 5, &b));
    dlt += (a - X).squaredNorm();
    refined += (b - X).squaredNorm();
  }
  // 5 views, 1 px at 40 m depth: a few cm.
  EXPECT_LT(std::sqrt(refined / 200), 0.08);
  EXPECT_LE(refined, dlt * 1.0001);
}

TEST(TriangulateMultiView, RejectsDegenerateAndBehindTheCamera) {
  const Rigid3d c = NadirCamFromWorld({0, 0, 50});
  Eigen::Vector3d out;
  EXPECT_FALSE(TriangulateMultiView({c}, {Eigen::Vector2d(0, 0)}, 0, &out));
  // Rays that meet above the cameras (behind them).
  const Rigid3d d = NadirCamFromWorld({10, 0, 50});
  const Eigen::Vector3d above(5, 0, 80);
  const Eigen::Vector3d pa = c * above, pd = d * above;
  EXPECT_FALSE(TriangulateMultiView({c, d}, {pa.head<2>() / pa.z(), pd.head<2>() / pd.z()}, 3, &out));
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
