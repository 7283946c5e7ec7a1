#include "orthofuse/sfm/terrain_prior.h"

#include <gtest/gtest.h>

#include <cmath>

namespace orthofuse {
namespace sfm {
namespace {

TEST(TerrainPrior, PlaneAndGradient) {
  const TerrainHeightFn plane = [](double x, double y) { return 3.0 + 0.2 * x - 0.1 * y; };
  double h = 0;
  Eigen::Vector2d g;
  ASSERT_TRUE(TerrainPlaneAt(plane, 10, 20, 1.0, &h, &g));
  EXPECT_NEAR(h, 3.0, 1e-12);
  EXPECT_NEAR(g.x(), 0.2, 1e-12);
  EXPECT_NEAR(g.y(), -0.1, 1e-12);
  const TerrainHeightFn holes = [](double x, double) { return x > 10.5 ? std::nan("") : 0.0; };
  EXPECT_FALSE(TerrainPlaneAt(holes, 10, 0, 1.0, &h, &g));
  EXPECT_FALSE(TerrainPlaneAt(TerrainHeightFn(), 0, 0, 1.0, &h, &g));
}

TEST(TerrainPrior, IntersectsRaysWithTheTerrain) {
  const TerrainHeightFn hills = [](double x, double y) {
    return 12.0 + 4.0 * std::sin(0.05 * x) * std::cos(0.03 * y);
  };
  const Eigen::Vector3d origin(5, -3, 70);
  for (const Eigen::Vector3d& dir :
       {Eigen::Vector3d(0, 0, -1), Eigen::Vector3d(0.4, -0.2, -1), Eigen::Vector3d(-3, 1, -5)}) {
    Eigen::Vector3d hit;
    ASSERT_TRUE(IntersectTerrain(hills, origin, dir, 1000, &hit));
    EXPECT_NEAR(hit.z(), hills(hit.x(), hit.y()), 1e-6);
    // On the ray.
    const Eigen::Vector3d d = (hit - origin).normalized();
    EXPECT_NEAR((d - dir.normalized()).norm(), 0.0, 1e-9);
  }
  Eigen::Vector3d hit;
  EXPECT_FALSE(IntersectTerrain(hills, origin, Eigen::Vector3d(1, 0, 0.1), 1000, &hit));  // upward
  EXPECT_FALSE(IntersectTerrain(hills, origin, Eigen::Vector3d(0, 0, -1), 20, &hit));     // out of range
  EXPECT_FALSE(
      IntersectTerrain(hills, Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(0, 0, -1), 1000, &hit));  // below
  const TerrainHeightFn unknown = [](double, double) { return std::nan(""); };
  EXPECT_FALSE(IntersectTerrain(unknown, origin, Eigen::Vector3d(0, 0, -1), 1000, &hit));
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
