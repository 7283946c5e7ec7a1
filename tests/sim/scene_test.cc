// Scene: terrain ranges, ray intersections, texture prefiltering, batching.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "orthofuse/sim/simulator.h"

namespace orthofuse {
namespace sim {
namespace {

struct Range {
  double lo = 1e300, hi = -1e300;
};

// Heights over the area a default flight covers (~450 x 400 m around the origin).
Range HeightRange(const Scene& scene) {
  Range r;
  for (double x = -220; x <= 220; x += 5) {
    for (double y = -200; y <= 200; y += 5) {
      const double h = scene.GroundHeight(x, y);
      r.lo = std::min(r.lo, h);
      r.hi = std::max(r.hi, h);
    }
  }
  return r;
}

TEST(SceneTest, TerrainHeightsMatchTheSceneKinds) {
  for (uint64_t seed : {1, 2, 3}) {
    const Range road = HeightRange(Scene(SceneKind::kRoad, seed));
    EXPECT_GE(road.lo, 10.0) << "seed " << seed;
    EXPECT_LE(road.hi, 18.0) << "seed " << seed;
    EXPECT_GT(road.hi - road.lo, 3.0) << "road terrain should not be flat, seed " << seed;
    const Range hill = HeightRange(Scene(SceneKind::kHill, seed));
    EXPECT_GE(hill.lo, 19.0) << "seed " << seed;
    EXPECT_LE(hill.hi, 33.5) << "seed " << seed;
    EXPECT_GT(hill.hi - hill.lo, 8.0) << "seed " << seed;
    const Range flat = HeightRange(Scene(SceneKind::kFlat, seed));
    EXPECT_GT(flat.lo, 4.8);
    EXPECT_LT(flat.hi, 5.2);
  }
}

TEST(SceneTest, DeterministicForSeedAndDifferentAcrossSeeds) {
  const Scene a(SceneKind::kRoad, 7), b(SceneKind::kRoad, 7), c(SceneKind::kRoad, 8);
  const Scene a_copy = a;
  int differ = 0;
  for (int i = 0; i < 50; ++i) {
    const double x = -100 + 4.1 * i, y = 30 - 1.3 * i;
    EXPECT_EQ(a.GroundHeight(x, y), b.GroundHeight(x, y));
    EXPECT_EQ(a.Albedo(x, y, 0.035), b.Albedo(x, y, 0.035));
    EXPECT_EQ(a.Albedo(x, y, 0.035), a_copy.Albedo(x, y, 0.035));
    EXPECT_EQ(a.SurfaceHeight(x, y), b.SurfaceHeight(x, y));
    if (a.Albedo(x, y, 0.035) != c.Albedo(x, y, 0.035)) ++differ;
  }
  EXPECT_GT(differ, 40);
  EXPECT_NE(a.FieldAzimuthRad(), c.FieldAzimuthRad());
}

TEST(SceneTest, IntersectGroundLandsOnTheTerrain) {
  const Scene scene(SceneKind::kHill, 4);
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d origin(100 * u(rng), 100 * u(rng), 80.0);
    const Eigen::Vector3d dir(0.8 * u(rng), 0.8 * u(rng), -1.0);
    double t;
    ASSERT_TRUE(scene.IntersectGround(origin, dir, 1e3, &t));
    const Eigen::Vector3d p = origin + t * dir;
    EXPECT_NEAR(p.z(), scene.GroundHeight(p.x(), p.y()), 1e-6);
  }
  double t;
  EXPECT_FALSE(scene.IntersectGround({0, 0, 80}, {0, 0, 1}, 1e3, &t)) << "upward ray";
  EXPECT_FALSE(scene.IntersectGround({0, 0, 80}, {0, 0, -1}, 10.0, &t)) << "beyond max_t";
}

TEST(SceneTest, SurfaceHasTreesAndRaysHitTheSurfaceTheyReport) {
  const Scene scene(SceneKind::kRoad, 1);
  int canopy = 0, n = 0;
  for (double x = -200; x <= 200; x += 2.5) {
    for (double y = -200; y <= 200; y += 2.5, ++n) {
      const double g = scene.GroundHeight(x, y), s = scene.SurfaceHeight(x, y);
      ASSERT_GE(s, g);
      if (s - g > 2.0) ++canopy;
    }
  }
  const double frac = static_cast<double>(canopy) / n;
  EXPECT_GT(frac, 0.005);
  EXPECT_LT(frac, 0.3);

  // Rays from a radar at 50 m AGL: the hit lies on the reported surface.
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int hits_canopy = 0;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d origin(150 * u(rng), 150 * u(rng), 65.0);
    const Eigen::Vector3d dir(1.2 * u(rng), 0.6 * u(rng), -1.0);
    double t;
    SurfaceType type;
    ASSERT_TRUE(scene.IntersectSurface(origin, dir, 200.0, &t, &type));
    const Eigen::Vector3d p = origin + t * dir;
    double t_ground;
    ASSERT_TRUE(scene.IntersectGround(origin, dir, 200.0, &t_ground));
    EXPECT_LE(t, t_ground + 1e-9);
    if (type == SurfaceType::kGround) {
      EXPECT_NEAR(p.z(), scene.GroundHeight(p.x(), p.y()), 1e-6);
    } else if (type == SurfaceType::kCanopy) {
      ++hits_canopy;
      EXPECT_GT(p.z(), scene.GroundHeight(p.x(), p.y()) + 0.05);
      EXPECT_LE(p.z(), scene.SurfaceHeight(p.x(), p.y()) + 0.05);
    } else {
      EXPECT_GT(p.z(), scene.GroundHeight(p.x(), p.y()));
    }
  }
  EXPECT_GT(hits_canopy, 15);
}

TEST(SceneTest, CropHeightOnlyInVegetatedParcels) {
  const Scene scene(SceneKind::kRoad, 1);
  int zero = 0, positive = 0;
  for (double x = -200; x <= 200; x += 3) {
    for (double y = -200; y <= 200; y += 3) {
      const double c = scene.CropHeight(x, y);
      ASSERT_GE(c, 0.0);
      ASSERT_LE(c, 1.0);
      (c > 0 ? positive : zero)++;
    }
  }
  EXPECT_GT(positive, 1000);
  EXPECT_GT(zero, 1000);
}

TEST(SceneTest, AlbedoBatchEqualsSingleCalls) {
  const Scene scene(SceneKind::kRoad, 5);
  std::vector<double> xs, ys, fps;
  // A tile of nearby points (the renderer's use) and scattered ones.
  for (int i = 0; i < 81; ++i) {
    xs.push_back(12.3 + 0.035 * (i % 9));
    ys.push_back(-40.1 + 0.035 * (i / 9));
    fps.push_back(0.035 + 0.001 * (i % 3));
  }
  for (int i = 0; i < 40; ++i) {
    xs.push_back(-150 + 7.7 * i);
    ys.push_back(80 - 3.9 * i);
    fps.push_back(0.2);
  }
  std::vector<Eigen::Vector3f> batch(xs.size());
  scene.AlbedoBatch(xs.data(), ys.data(), fps.data(), 81, batch.data());
  scene.AlbedoBatch(xs.data() + 81, ys.data() + 81, fps.data() + 81, 40, batch.data() + 81);
  for (size_t i = 0; i < xs.size(); ++i) {
    ASSERT_EQ(batch[i], scene.Albedo(xs[i], ys[i], fps[i])) << "point " << i;
    for (int c = 0; c < 3; ++c) {
      EXPECT_GE(batch[i][c], 0.0f);
      EXPECT_LE(batch[i][c], 1.0f);
    }
  }
}

double Luma(const Eigen::Vector3f& c) { return 0.3 * c.x() + 0.59 * c.y() + 0.11 * c.z(); }

// A coarse sample (footprint F) must approximate the area average of the
// fine texture over its pixel (what a camera pixel integrates), better than
// a point sample of the fine texture does (which aliases the fine grain).
TEST(SceneTest, AlbedoIsPrefilteredByTheFootprint) {
  const Scene scene(SceneKind::kRoad, 1);
  const double coarse = 0.28, fine = 0.035;
  const int k = 8;  // fine samples per coarse pixel side
  double res_pre = 0, res_point = 0, mean_box = 0, mean_pre = 0;
  int n = 0;
  for (const Eigen::Vector2d& origin : {Eigen::Vector2d(30, -60), Eigen::Vector2d(-80, 40), Eigen::Vector2d(5, 5)}) {
    for (int j = 0; j < 16; ++j) {
      for (int i = 0; i < 16; ++i, ++n) {
        const double x0 = origin.x() + i * coarse, y0 = origin.y() + j * coarse;  // pixel corner
        double box = 0;
        for (int b = 0; b < k; ++b) {
          for (int a = 0; a < k; ++a) box += Luma(scene.Albedo(x0 + (a + 0.5) * fine, y0 + (b + 0.5) * fine, fine));
        }
        box /= k * k;
        const double cx = x0 + 0.5 * coarse, cy = y0 + 0.5 * coarse;
        const double pre = Luma(scene.Albedo(cx, cy, coarse)), point = Luma(scene.Albedo(cx, cy, fine));
        res_pre += (pre - box) * (pre - box);
        res_point += (point - box) * (point - box);
        mean_box += box;
        mean_pre += pre;
      }
    }
  }
  res_pre = std::sqrt(res_pre / n);
  res_point = std::sqrt(res_point / n);
  EXPECT_GT(res_point / (mean_box / n), 0.02) << "there must be fine texture that aliases";
  EXPECT_LT(res_pre, 0.6 * res_point) << "prefiltered " << res_pre << " vs point sampled " << res_point;
  EXPECT_NEAR(mean_pre / mean_box, 1.0, 0.02);
}

}  // namespace
}  // namespace sim
}  // namespace orthofuse
