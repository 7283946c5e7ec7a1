#include "orthofuse/terrain/terrain.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace terrain {
namespace {

constexpr float kNan = std::numeric_limits<float>::quiet_NaN();

// A terrain whose cells sample f at their centres.
template <typename F>
Terrain Sampled(const GridGeometry& g, F f) {
  std::vector<float> h(g.NumCells());
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) h[g.Index(c, r)] = static_cast<float>(f(g.CellX(c), g.CellY(r)));
  }
  return Terrain(g, std::move(h));
}

TEST(GridGeometryTest, CoveringAlignsCentresToMultiplesOfTheCell) {
  const GridGeometry g = GridGeometry::Covering({0.3, -7.6, 10.7, 2.4}, 1.0);
  EXPECT_DOUBLE_EQ(g.x0_m, 0.0);   // cell 0 covers [-0.5, 0.5) which holds 0.3
  EXPECT_DOUBLE_EQ(g.y0_m, -8.0);  // cell -8 covers [-8.5, -7.5) which holds -7.6
  EXPECT_EQ(g.cols, 12);           // cells 0 .. 11 (10.7 is in [10.5, 11.5))
  EXPECT_EQ(g.rows, 11);           // cells -8 .. 2
  int c, r;
  ASSERT_TRUE(g.CellOf(10.49, 2.49, &c, &r));
  EXPECT_EQ(c, 10);
  EXPECT_EQ(r, 10);
  ASSERT_TRUE(g.CellOf(10.51, -8.49, &c, &r));
  EXPECT_EQ(c, 11);
  EXPECT_EQ(r, 0);
  EXPECT_FALSE(g.CellOf(11.51, 0, &c, &r));
  EXPECT_FALSE(g.CellOf(0, -8.51, &c, &r));
  const Bounds2d e = g.Extent();
  EXPECT_DOUBLE_EQ(e.x_min_m, -0.5);
  EXPECT_DOUBLE_EQ(e.x_max_m, 11.5);
}

TEST(GridGeometryTest, CoveringHoldsTheBoundsForOtherCellSizes) {
  const GridGeometry g = GridGeometry::Covering({-3.3, 4.1, 17.9, 5.0}, 2.5);
  const Bounds2d e = g.Extent();
  EXPECT_LE(e.x_min_m, -3.3);
  EXPECT_GE(e.x_max_m, 17.9);
  EXPECT_LE(e.y_min_m, 4.1);
  EXPECT_GE(e.y_max_m, 5.0);
  EXPECT_DOUBLE_EQ(std::remainder(g.x0_m, 2.5), 0.0);
  EXPECT_LT(e.x_max_m - e.x_min_m, 17.9 + 3.3 + 2 * 2.5);
}

TEST(TerrainTest, BilinearHeightIsExactOnAPlaneAndNanOutside) {
  const GridGeometry g{-10, 5, 0.5, 40, 30};
  const Terrain t = Sampled(g, [](double x, double y) { return 3.0 + 0.2 * x - 0.1 * y; });
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> ux(-10.25, -10.25 + 40 * 0.5), uy(4.75, 4.75 + 30 * 0.5);
  for (int i = 0; i < 200; ++i) {
    const double x = ux(rng), y = uy(rng);
    // Inside the outer cell centres the interpolation is exact; in the
    // outer half cell it clamps to the edge centres.
    const double xc = std::clamp(x, -10.0, -10.0 + 39 * 0.5), yc = std::clamp(y, 5.0, 5.0 + 29 * 0.5);
    EXPECT_NEAR(t.Height(x, y), 3.0 + 0.2 * xc - 0.1 * yc, 1e-5) << x << " " << y;
  }
  EXPECT_TRUE(std::isnan(t.Height(-10.26, 6)));
  EXPECT_TRUE(std::isnan(t.Height(0, 4.74)));
  EXPECT_TRUE(std::isnan(t.Height(0, 5 + 29 * 0.5 + 0.26)));
  EXPECT_DOUBLE_EQ(t.min_height_m(), static_cast<float>(3.0 + 0.2 * -10 - 0.1 * (5 + 29 * 0.5)));
  EXPECT_EQ(t.NumValidCells(), 1200u);
}

TEST(TerrainTest, HeightRenormalisesOverCornersWithData) {
  const GridGeometry g{0, 0, 1, 3, 3};
  std::vector<float> h = {1, 2,    3,  //
                          4, kNan, 6,  //
                          7, 8,    9};
  const Terrain t(g, h);
  // Between cells (0,0)=1, (1,0)=2, (0,1)=4, (1,1)=NaN at fx = fy = 0.5:
  // weights 1/4 each without the NaN -> (1 + 2 + 4) / 3.
  EXPECT_NEAR(t.Height(0.5, 0.5), 7.0 / 3.0, 1e-6);
  // At the centre of the no-data cell no corner has weight: NaN.
  EXPECT_TRUE(std::isnan(t.Height(1.0, 1.0)));
  EXPECT_NEAR(t.Height(2.0, 2.0), 9.0, 1e-6);
  EXPECT_EQ(t.NumValidCells(), 8u);
}

TEST(TerrainTest, ConstructorRejectsMismatchedHeights) {
  EXPECT_THROW(Terrain(GridGeometry{0, 0, 1, 3, 3}, std::vector<float>(8, 0.f)), OptionsError);
  EXPECT_THROW(Terrain(GridGeometry{0, 0, 0, 3, 3}, std::vector<float>(9, 0.f)), OptionsError);
  EXPECT_THROW(Terrain::Plane(1, {0, 0, -1, 1}), OptionsError);
  EXPECT_THROW(Terrain::Plane(std::nan(""), {0, 0, 1, 1}), OptionsError);
}

TEST(TerrainTest, EmptyTerrainAnswersNothing) {
  const Terrain t;
  EXPECT_TRUE(t.empty());
  EXPECT_TRUE(std::isnan(t.Height(0, 0)));
  Eigen::Vector3d hit;
  EXPECT_FALSE(t.IntersectRay({0, 0, 10}, {0, 0, -1}, &hit));
}

TEST(TerrainTest, PlaneRayIntersectionIsExact) {
  const Terrain t = Terrain::Plane(-12.5, {-100, -100, 100, 100});
  EXPECT_DOUBLE_EQ(t.Height(37.2, -81.0), -12.5);
  Eigen::Vector3d hit;
  ASSERT_TRUE(t.IntersectRay({1, 2, 50}, {0.3, -0.2, -1}, &hit));
  const double s = (50 + 12.5);
  EXPECT_NEAR(hit.x(), 1 + 0.3 * s, 1e-4);
  EXPECT_NEAR(hit.y(), 2 - 0.2 * s, 1e-4);
  EXPECT_NEAR(hit.z(), -12.5, 1e-4);
  // Vertical ray.
  ASSERT_TRUE(t.IntersectRay({5, 5, 0}, {0, 0, -3}, &hit));
  EXPECT_NEAR(hit.z(), -12.5, 1e-4);
  // Upwards, leaving the grid before reaching it, or parallel above it: misses.
  EXPECT_FALSE(t.IntersectRay({1, 2, 50}, {0.3, -0.2, 1}, &hit));
  EXPECT_FALSE(t.IntersectRay({1, 2, 50}, {10, 0, -1}, &hit));
  EXPECT_FALSE(t.IntersectRay({1, 2, 50}, {1, 0, 0}, &hit));
}

TEST(TerrainTest, RayHitsTheFirstCrossingOfARoughSurface) {
  const GridGeometry g{-200, -200, 1, 401, 401};
  auto f = [](double x, double y) { return 8 * std::sin(0.05 * x) * std::cos(0.07 * y) + 0.05 * x; };
  const Terrain t = Sampled(g, f);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d origin(50 * u(rng), 50 * u(rng), 60);
    const Eigen::Vector3d dir(0.8 * u(rng), 0.8 * u(rng), -1);  // up to ~48 deg off nadir
    Eigen::Vector3d hit;
    ASSERT_TRUE(t.IntersectRay(origin, dir, &hit));
    EXPECT_NEAR(hit.z(), t.Height(hit.x(), hit.y()), 1e-4);
    // The hit is on the ray and nothing before it is below the surface.
    const double s = (hit - origin).norm() / dir.norm();
    EXPECT_NEAR((origin + s * dir - hit).norm(), 0, 1e-6);
    for (double a = 0; a < s - 0.01; a += 0.05) {
      const Eigen::Vector3d p = origin + a * dir;
      ASSERT_GT(p.z(), t.Height(p.x(), p.y())) << "crossing before the reported hit";
    }
  }
}

TEST(TerrainTest, RayCrossesNoDataHolesToTheSurfaceBeyond) {
  const GridGeometry g{0, 0, 1, 100, 10};
  std::vector<float> h(g.NumCells(), 0.0f);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 20; c < 60; ++c) h[g.Index(c, r)] = kNan;
  }
  const Terrain t(g, h);
  Eigen::Vector3d hit;
  // Slanted ray that would reach z = 0 over the hole at x = 40, stays NaN
  // there and meets no surface: miss. A steeper one reaching x = 70 hits.
  EXPECT_FALSE(t.IntersectRay({0, 5, 10}, {4, 0, -1}, &hit));
  ASSERT_TRUE(t.IntersectRay({0, 5, 10}, {7, 0, -1}, &hit));
  EXPECT_NEAR(hit.x(), 70, 1e-3);
}

}  // namespace
}  // namespace terrain
}  // namespace orthofuse
