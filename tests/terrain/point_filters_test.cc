#include "orthofuse/terrain/point_filters.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace terrain {
namespace {

TEST(VoxelDownsampleTest, OneCentroidPerVoxelIndependentOfOrder) {
  std::vector<Eigen::Vector3d> points = {
      {0.01, 0.02, 0.03},   {0.09, 0.08, 0.07},   // voxel (0, 0, 0) at 0.1 m
      {0.15, 0.05, 0.05},                         // voxel (1, 0, 0)
      {-0.05, 0.05, 0.05},  {-0.01, 0.01, 0.01},  // voxel (-1, 0, 0)
      {std::nan(""), 0, 0},                       // dropped
  };
  std::vector<Eigen::Vector3d> out = VoxelDownsample(points, 0.1);
  ASSERT_EQ(out.size(), 3u);
  // Key order: by y, then x, then z voxel index (here one row along x).
  EXPECT_TRUE(out[0].isApprox(Eigen::Vector3d(-0.03, 0.03, 0.03), 1e-12));
  EXPECT_TRUE(out[1].isApprox(Eigen::Vector3d(0.05, 0.05, 0.05), 1e-12));
  EXPECT_TRUE(out[2].isApprox(Eigen::Vector3d(0.15, 0.05, 0.05), 1e-12));

  // Many random points: shuffled input gives the identical output.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-20, 20);
  std::vector<Eigen::Vector3d> cloud(20000);
  for (auto& p : cloud) p = {u(rng), u(rng), 0.1 * u(rng)};
  const std::vector<Eigen::Vector3d> a = VoxelDownsample(cloud, 0.5);
  std::shuffle(cloud.begin(), cloud.end(), rng);
  const std::vector<Eigen::Vector3d> b = VoxelDownsample(cloud, 0.5);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) ASSERT_TRUE(a[i].isApprox(b[i], 1e-12));
  // 40 x 40 x 4 m at 0.5 m = 51200 voxels for 20000 points: about
  // 51200 (1 - exp(-20000 / 51200)) = 16.5k occupied; all outputs distinct.
  EXPECT_GT(a.size(), 16000u);
  EXPECT_LT(a.size(), 17000u);
  for (size_t i = 1; i < a.size(); ++i) {
    ASSERT_FALSE(((a[i] / 0.5).array().floor() == (a[i - 1] / 0.5).array().floor()).all());
  }
}

TEST(VoxelDownsampleTest, ZeroVoxelKeepsFinitePoints) {
  const std::vector<Eigen::Vector3d> points = {{1, 2, 3}, {std::nan(""), 0, 0}, {4, 5, 6}};
  const std::vector<Eigen::Vector3d> out = VoxelDownsample(points, 0.0);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[1], Eigen::Vector3d(4, 5, 6));
}

// Brute-force reference for MeanNeighborDistances.
std::vector<double> BruteForce(const std::vector<Eigen::Vector3d>& p, int k, double max_d) {
  std::vector<double> out(p.size());
  for (size_t i = 0; i < p.size(); ++i) {
    std::vector<double> d;
    for (size_t j = 0; j < p.size(); ++j) {
      if (j != i) d.push_back(std::min((p[i] - p[j]).norm(), max_d));
    }
    std::sort(d.begin(), d.end());
    double sum = 0;
    for (int a = 0; a < k; ++a) sum += a < static_cast<int>(d.size()) ? d[a] : max_d;
    out[i] = sum / k;
  }
  return out;
}

TEST(MeanNeighborDistancesTest, MatchesBruteForce) {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Eigen::Vector3d> p;
  // A noisy ground sheet, a tall stack (vegetation-like) and a few far points.
  for (int i = 0; i < 1500; ++i) p.emplace_back(30 * u(rng), 20 * u(rng), 0.1 * u(rng));
  for (int i = 0; i < 200; ++i) p.emplace_back(10 + u(rng), 10 + u(rng), 15 * u(rng));
  for (int i = 0; i < 10; ++i) p.emplace_back(30 * u(rng), 20 * u(rng), 10 + 20 * u(rng));
  for (int k : {1, 5, 8}) {
    for (double max_d : {0.5, 3.0, 100.0}) {
      const std::vector<double> fast = MeanNeighborDistances(p, k, max_d);
      const std::vector<double> slow = BruteForce(p, k, max_d);
      int wrong = 0;
      for (size_t i = 0; i < p.size(); ++i) wrong += std::abs(fast[i] - slow[i]) > 1e-9;
      EXPECT_EQ(wrong, 0) << "k=" << k << " max_d=" << max_d;
    }
  }
}

TEST(StatisticalInliersTest, FlagsIsolatedPointsOnly) {
  std::vector<Eigen::Vector3d> p;
  for (int x = 0; x < 60; ++x) {
    for (int y = 0; y < 60; ++y) p.emplace_back(0.5 * x, 0.5 * y, 0.01 * ((x * 7 + y * 3) % 5));
  }
  const size_t num_ground = p.size();
  // Isolated clutter above and multipath below the sheet.
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < 40; ++i) p.emplace_back(30 * u(rng), 30 * u(rng), (i % 2 ? 1 : -1) * (4 + 20 * u(rng)));
  const std::vector<bool> keep = StatisticalInliers(p, {});
  size_t ground_kept = 0, clutter_kept = 0;
  for (size_t i = 0; i < p.size(); ++i) (i < num_ground ? ground_kept : clutter_kept) += keep[i];
  EXPECT_EQ(ground_kept, num_ground);
  EXPECT_EQ(clutter_kept, 0u);
}

TEST(StatisticalInliersTest, RejectsBadOptions) {
  OutlierOptions o;
  o.neighbors = 0;
  EXPECT_THROW(StatisticalInliers({}, o), OptionsError);
  o = {};
  o.std_multiplier = -1;
  EXPECT_THROW(StatisticalInliers({}, o), OptionsError);
  o = {};
  o.max_distance_m = 0;
  EXPECT_THROW(StatisticalInliers({}, o), OptionsError);
}

}  // namespace
}  // namespace terrain
}  // namespace orthofuse
