// Terrain::FromPoints: control values, spike check, ground filter, fill.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "orthofuse/terrain/terrain.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace terrain {
namespace {

// Points on z = f(x, y) over [x0, x1] x [y0, y1], `per_m2` per square metre
// (jittered lattice), with Gaussian noise.
template <typename F>
std::vector<Eigen::Vector3d> SurfacePoints(F f, double x0, double y0, double x1, double y1, double per_m2,
                                           double sigma_m, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  std::normal_distribution<double> n(0, 1);
  const double step = 1.0 / std::sqrt(per_m2);
  std::vector<Eigen::Vector3d> out;
  for (double y = y0 + 0.5 * step; y < y1; y += step) {
    for (double x = x0 + 0.5 * step; x < x1; x += step) {
      const double px = x + step * u(rng), py = y + step * u(rng);
      out.emplace_back(px, py, f(px, py) + sigma_m * n(rng));
    }
  }
  return out;
}

// Only percentile + fill.
GridOptions NoFilters() {
  GridOptions o;
  o.low_outlier_margin_m = 0;
  o.spike_window_cells = 0;
  o.ground_max_window_m = 0;
  o.smooth_window_cells = 0;
  return o;
}

TEST(FromPointsTest, ControlValueIsTheConfiguredPercentile) {
  // Ten points in cell (0, 0) with heights 0..9 and one in cell (3, 0).
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < 10; ++i) p.emplace_back(0.1 * (i % 3), -0.2, 9 - i);
  p.emplace_back(3.0, 0.0, 42.0);
  GridOptions o = NoFilters();
  o.max_fill_distance_m = 0;
  for (double percentile : {0.0, 10.0, 50.0, 100.0}) {
    o.ground_percentile = percentile;
    GridReport report;
    const Terrain t = Terrain::FromPoints(p, o, &report);
    ASSERT_EQ(t.geometry().cols, 4);
    ASSERT_EQ(t.geometry().rows, 1);
    // Linear interpolation between order statistics: position p/100 * 9.
    EXPECT_NEAR(t.CellHeight(0, 0), 9 * percentile / 100, 1e-6);
    EXPECT_NEAR(t.CellHeight(3, 0), 42, 1e-6);
    EXPECT_TRUE(std::isnan(t.CellHeight(1, 0)));
    EXPECT_EQ(report.points_in, 11u);
    EXPECT_EQ(report.points_used, 11u);
    EXPECT_EQ(report.cells_measured, 2u);
    EXPECT_EQ(report.cells_nodata, 2u);
  }
}

TEST(FromPointsTest, MinPointsPerCellLeavesSparseCellsToTheFill) {
  std::vector<Eigen::Vector3d> p = {{0, 0, 1}, {0.1, 0, 1}, {1, 0, 5}, {2, 0, 1}, {2.1, 0, 1}};
  GridOptions o = NoFilters();
  o.min_points_per_cell = 2;
  GridReport report;
  const Terrain t = Terrain::FromPoints(p, o, &report);
  EXPECT_EQ(report.cells_measured, 2u);
  EXPECT_EQ(report.cells_filled, 1u);
  EXPECT_NEAR(t.CellHeight(1, 0), 1.0, 1e-6);  // filled from its neighbours, not its lone point
}

TEST(FromPointsTest, FillReachesExactlyMaxFillDistance) {
  // One measured cell in a 41 x 41 grid: cells within 7.5 m of it are filled
  // with its value, the rest stay no data.
  GridOptions o = NoFilters();
  o.bounds = {-20, -20, 20, 20};
  o.max_fill_distance_m = 7.5;
  GridReport report;
  const Terrain t = Terrain::FromPoints({{0, 0, 3}}, o, &report);
  ASSERT_EQ(t.geometry().cols, 41);
  size_t expected_valid = 0;
  for (int dy = -20; dy <= 20; ++dy) {
    for (int dx = -20; dx <= 20; ++dx) {
      const bool reach = dx * dx + dy * dy <= 7.5 * 7.5;
      expected_valid += reach;
      const float h = t.CellHeight(dx + 20, dy + 20);
      if (reach) {
        EXPECT_FLOAT_EQ(h, 3.0f) << dx << "," << dy;
      } else {
        EXPECT_TRUE(std::isnan(h)) << dx << "," << dy;
      }
    }
  }
  EXPECT_EQ(t.NumValidCells(), expected_valid);
  EXPECT_EQ(report.cells_filled, expected_valid - 1);
  EXPECT_EQ(report.cells_nodata, 41u * 41u - expected_valid);
}

TEST(FromPointsTest, FillIsInverseDistanceWeightedOverKNearest) {
  // Measured cells at (0,0)=0, (4,0)=4 and (10,0)=10 on a 1-row grid; cell
  // (2,0) with k = 2 uses the two at distance 2: (0 + 4) / 2. Cell (1,0)
  // uses distances 1 and 3: (0 / 1 + 4 / 9) / (1 + 1 / 9) with power 2.
  GridOptions o = NoFilters();
  o.fill_neighbors = 2;
  o.max_fill_distance_m = 20;
  const Terrain t = Terrain::FromPoints({{0, 0, 0}, {4, 0, 4}, {10, 0, 10}}, o);
  EXPECT_NEAR(t.CellHeight(2, 0), 2.0, 1e-6);
  EXPECT_NEAR(t.CellHeight(1, 0), (4.0 / 9.0) / (1 + 1.0 / 9.0), 1e-6);
  // Cell (7,0): nearest are (4,0) at 3 and (10,0) at 3 -> 7.
  EXPECT_NEAR(t.CellHeight(7, 0), 7.0, 1e-6);
}

TEST(FromPointsTest, GapInCoverageIsFilledAndFarCellsStayNodata) {
  // A tilted, gently curved surface sampled everywhere except a 12 m wide
  // band; the grid extends 25 m beyond the data on every side.
  auto f = [](double x, double y) { return 0.1 * x + 0.05 * y + 2 * std::sin(x / 40); };
  std::vector<Eigen::Vector3d> p = SurfacePoints(f, 0, 0, 100, 60, 3, 0.03, 1);
  p.erase(
      std::remove_if(p.begin(), p.end(), [](const Eigen::Vector3d& q) { return q.x() > 44 && q.x() < 56; }),
      p.end());
  GridOptions o;
  o.margin_m = 25;
  o.max_fill_distance_m = 10;
  GridReport report;
  const Terrain t = Terrain::FromPoints(p, o, &report);
  GridOptions with_gradients = o;
  with_gradients.fill_gradient_window_cells = 2;
  const Terrain tg = Terrain::FromPoints(p, with_gradients);
  const GridGeometry& g = t.geometry();
  double max_gap_error = 0, max_gap_error_gradients = 0;
  int gap_cells = 0;
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      const double x = g.CellX(c), y = g.CellY(r);
      const float h = t.CellHeight(c, r);
      if (x >= 45 && x <= 55 && y >= 1 && y <= 59) {  // inside the gap (<= 6 m from data)
        ASSERT_FALSE(std::isnan(h)) << x << "," << y;
        max_gap_error = std::max(max_gap_error, std::abs(h - f(x, y)));
        max_gap_error_gradients = std::max(max_gap_error_gradients, std::abs(tg.CellHeight(c, r) - f(x, y)));
        ++gap_cells;
      }
      const double dx = std::max({0.0, -x, x - 100}), dy = std::max({0.0, -y, y - 60});
      if (std::hypot(dx, dy) > 11) {
        EXPECT_TRUE(std::isnan(h)) << x << "," << y;  // beyond reach
      }
      if (std::hypot(dx, dy) < 9) {
        EXPECT_FALSE(std::isnan(h)) << x << "," << y;
      }
    }
  }
  EXPECT_GT(gap_cells, 500);
  // Across a 12 m gap of a smooth surface sloping 0.12: plain IDW is off by
  // up to about slope x 6 m = 0.7 m (flat plateaus near each side), the
  // gradient-extrapolated fill is not.
  std::printf("max gap error %.3f m plain IDW, %.3f m with gradients\n", max_gap_error,
              max_gap_error_gradients);
  EXPECT_LT(max_gap_error, 0.8);
  EXPECT_GT(max_gap_error, 0.5);
  EXPECT_LT(max_gap_error_gradients, 0.35);
  EXPECT_GT(report.cells_nodata, 0u);
  EXPECT_GT(report.cells_filled, 0u);
}

TEST(FromPointsTest, SpikeCheckRejectsIsolatedLowAndHighCells) {
  auto f = [](double x, double) { return 0.2 * x; };  // a 20 % slope
  std::vector<Eigen::Vector3d> p = SurfacePoints(f, 0, 0, 40, 40, 4, 0.02, 2);
  // Multipath-like: every point in cell (10, 10) 4 m low; canopy-like: cell (30, 20) 3 m high.
  size_t low_points = 0;
  for (Eigen::Vector3d& q : p) {
    if (std::abs(q.x() - 10) < 0.5 && std::abs(q.y() - 10) < 0.5) {
      q.z() -= 4;
      ++low_points;
    }
    if (std::abs(q.x() - 30) < 0.5 && std::abs(q.y() - 20) < 0.5) q.z() += 3;
  }
  GridOptions o;
  o.ground_max_window_m = 0;
  o.smooth_window_cells = 0;
  GridReport report;
  const Terrain t = Terrain::FromPoints(p, o, &report);
  int c, r;
  ASSERT_TRUE(t.geometry().CellOf(10, 10, &c, &r));
  EXPECT_NEAR(t.CellHeight(c, r), f(10, 10), 0.15);
  ASSERT_TRUE(t.geometry().CellOf(30, 20, &c, &r));
  EXPECT_NEAR(t.CellHeight(c, r), f(30, 20), 0.15);
  // The low cell's points go in the low-outlier pass (the cell is then
  // empty and filled), the high cell in the spike check; nothing else on
  // the clean slope is touched.
  EXPECT_GT(low_points, 0u);
  EXPECT_EQ(report.points_below_ground, low_points);
  EXPECT_EQ(report.cells_rejected, 1u);
  // Without the low-outlier pass the spike check catches the low cell too.
  o.low_outlier_margin_m = 0;
  const Terrain t2 = Terrain::FromPoints(p, o, &report);
  ASSERT_TRUE(t2.geometry().CellOf(10, 10, &c, &r));
  EXPECT_NEAR(t2.CellHeight(c, r), f(10, 10), 0.15);
  EXPECT_EQ(report.points_below_ground, 0u);
  EXPECT_EQ(report.cells_rejected, 2u);
}

TEST(FromPointsTest, GroundFilterRemovesBuildingsAndKeepsHills) {
  // A Gaussian hill (25 m high, sigma 40 m) with a 14 x 10 m, 8 m tall
  // building on its flank and a 7 m wide 12 m tall tree crown.
  auto ground = [](double x, double y) {
    return 25 * std::exp(-((x - 60) * (x - 60) + (y - 60) * (y - 60)) / 3200);
  };
  auto in_building = [](double x, double y) { return x > 20 && x < 34 && y > 50 && y < 60; };
  auto in_tree = [](double x, double y) { return std::hypot(x - 90, y - 80) < 3.5; };
  std::vector<Eigen::Vector3d> p = SurfacePoints(ground, 0, 0, 120, 120, 3, 0.03, 3);
  for (Eigen::Vector3d& q : p) {
    if (in_building(q.x(), q.y())) q.z() += 8;
    if (in_tree(q.x(), q.y())) q.z() += 12;
  }
  GridOptions o;
  o.ground_max_window_m = 20;
  o.fill_gradient_window_cells = 2;  // the building sits on a 30 % slope
  GridReport report;
  const Terrain t = Terrain::FromPoints(p, o, &report);
  const GridGeometry& g = t.geometry();
  double max_object_error = 0, max_ground_error = 0;
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      const double x = g.CellX(c), y = g.CellY(r);
      const double e = std::abs(t.CellHeight(c, r) - ground(x, y));
      // Rim cells (within 1.5 m of an object) mix both; judged with neither.
      bool near_object = false;
      for (double dy = -1.5; dy <= 1.5; dy += 0.5) {
        for (double dx = -1.5; dx <= 1.5; dx += 0.5) {
          near_object |= in_building(x + dx, y + dy) || in_tree(x + dx, y + dy);
        }
      }
      if (in_building(x, y) || in_tree(x, y)) {
        max_object_error = std::max(max_object_error, e);
      } else if (!near_object && x > 2 && y > 2 && x < 118 && y < 118) {
        max_ground_error = std::max(max_ground_error, e);
      }
    }
  }
  std::printf("max error: under objects %.3f m, elsewhere %.3f m\n", max_object_error, max_ground_error);
  EXPECT_LT(max_object_error, 0.6);  // 8 m building and 12 m crown replaced by interpolated ground
  EXPECT_LT(max_ground_error, 0.3);  // the hill itself is not eroded
  EXPECT_GE(report.cells_rejected, 14u * 10u);
}

TEST(FromPointsTest, NoUsablePointGivesAnEmptyTerrain) {
  GridReport report;
  const Terrain t = Terrain::FromPoints({{std::nan(""), 0, 0}}, GridOptions(), &report);
  EXPECT_TRUE(t.empty());
  EXPECT_EQ(report.points_in, 1u);
  EXPECT_EQ(report.points_used, 0u);
}

TEST(FromPointsTest, RejectsBadOptionsAndHugeExtents) {
  auto expect_bad = [](auto mutate) {
    GridOptions o;
    mutate(o);
    EXPECT_THROW(Terrain::FromPoints({{0, 0, 0}}, o), OptionsError);
  };
  expect_bad([](GridOptions& o) { o.cell_m = 0; });
  expect_bad([](GridOptions& o) { o.ground_percentile = 101; });
  expect_bad([](GridOptions& o) { o.min_points_per_cell = 0; });
  expect_bad([](GridOptions& o) { o.fill_neighbors = 0; });
  expect_bad([](GridOptions& o) { o.max_fill_distance_m = -1; });
  expect_bad([](GridOptions& o) { o.spike_threshold_m = 0; });
  expect_bad([](GridOptions& o) { o.ground_max_threshold_m = 0.1; });
  expect_bad([](GridOptions& o) { o.bounds = {0, 0, 0, 5}; });
  // A stray point 1000 km away would need 1e12 cells.
  EXPECT_THROW(Terrain::FromPoints({{0, 0, 0}, {1e6, 1e6, 0}}, GridOptions()), OptionsError);
}

}  // namespace
}  // namespace terrain
}  // namespace orthofuse
