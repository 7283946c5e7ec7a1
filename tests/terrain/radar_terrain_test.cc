// BuildRadarTerrain: gating and transform on hand-made scans, and the
// issue's acceptance numbers on simulated flights (truth poses, the
// simulator's default clutter, vegetation and multipath).
#include "orthofuse/terrain/radar_terrain.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/dtm_evaluation.h"
#include "orthofuse/util/error.h"
#include "terrain/synthetic_radar.h"

namespace orthofuse {
namespace terrain {
namespace {

// ---------------------------------------------------------------------------
// Gating and transform.

RadarPoint Return(double x, double y, double z, double snr_db = 20) {
  RadarPoint p;
  p.x = static_cast<float>(x);
  p.y = static_cast<float>(y);
  p.z = static_cast<float>(z);
  p.snr_db = static_cast<float>(snr_db);
  return p;
}

TEST(RadarPointsInWorldTest, GatesCountAndTransformWithTheScanPose) {
  RadarSensor radar;
  radar.body_from_radar = testing::DownwardRadarInBody();
  radar.fov_azimuth_deg = 120;
  radar.fov_elevation_deg = 60;
  radar.min_range_m = 0.5;
  radar.max_range_m = 120;
  radar.points = {
      Return(1, 2, 50),                    // accepted
      Return(0, 0, 0.3),                   // too close
      Return(0, 0, 150),                   // too far
      Return(std::nan(""), 0, 10),         // not a number: range gate
      Return(50 * std::tan(1.1), 0, 50),   // azimuth 63 deg > 60
      Return(0, 50 * std::tan(0.55), 50),  // elevation 31.5 deg > 30
      Return(0, 0, -20),                   // behind the sensor
      Return(1, 1, 40, 5.0),               // weak
      Return(50 * std::tan(0.8), 0, 50),   // azimuth 45.8 deg: inside the fov, off-nadir > 40
      Return(-3, 4, 30),                   // accepted (second scan)
      Return(0, 0, 30),                    // in no scan: no time, no pose
      Return(0, 1, 30),                    // third scan, which has no pose
  };
  radar.scans = {{1000, 0, 9}, {2000, 9, 10}, {3000, 11, 12}};
  const Rigid3d pose_a(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ())), {10, 20, 60});
  const Rigid3d pose_b(Eigen::Quaterniond(Eigen::AngleAxisd(-1.2, Eigen::Vector3d::UnitZ())), {-5, 7, 55});
  auto pose_at = [&](int64_t t) -> std::optional<Rigid3d> {
    if (t == 3000) return std::nullopt;
    return t == 1000 ? pose_a : pose_b;
  };
  RadarGatingOptions gating;
  gating.min_snr_db = 10;
  RadarTerrainReport report;
  const std::vector<Eigen::Vector3d> world = RadarPointsInWorld(radar, pose_at, gating, &report);
  EXPECT_EQ(report.points_in, 12u);
  EXPECT_EQ(report.scans, 3u);
  EXPECT_EQ(report.scans_without_pose, 1u);
  EXPECT_EQ(report.points_without_pose, 2u);
  EXPECT_EQ(report.points_out_of_range, 3u);
  EXPECT_EQ(report.points_out_of_fov, 3u);
  EXPECT_EQ(report.points_low_snr, 1u);
  EXPECT_EQ(report.points_off_nadir, 1u);
  EXPECT_EQ(report.points_gated, 2u);
  ASSERT_EQ(world.size(), 2u);
  const Eigen::Vector3d expected_a = pose_a * (radar.body_from_radar * Eigen::Vector3d(1, 2, 50));
  const Eigen::Vector3d expected_b = pose_b * (radar.body_from_radar * Eigen::Vector3d(-3, 4, 30));
  EXPECT_LT((world[0] - expected_a).norm(), 1e-9);
  EXPECT_LT((world[1] - expected_b).norm(), 1e-9);
  // Straight down from 60 m: the radar (0.1 m below the body) sees z = 60 - 0.1 - 50.
  EXPECT_NEAR(world[0].z(), 60 - 0.1 - 50, 1e-9);

  // A wider incidence gate and a narrower range keep / drop accordingly.
  gating.max_off_nadir_deg = 60;
  gating.max_range_m = 45;
  const std::vector<Eigen::Vector3d> wide = RadarPointsInWorld(radar, pose_at, gating, &report);
  EXPECT_EQ(report.points_off_nadir, 0u);
  // + the accepted 50 m return and the 58.7 m, 71.8 m and 110 m returns the
  // fov / incidence gates had (the range gate comes first).
  EXPECT_EQ(report.points_out_of_range, 7u);
  EXPECT_EQ(wide.size(), 1u);
}

TEST(RadarPointsInWorldTest, RejectsScansThatDoNotIndexThePoints) {
  RadarSensor radar;
  radar.points = {Return(0, 0, 10), Return(0, 0, 11)};
  auto pose_at = [](int64_t) { return Rigid3d(); };
  radar.scans = {{0, 0, 3}};
  EXPECT_THROW(RadarPointsInWorld(radar, pose_at, {}), InputError);
  radar.scans = {{0, 0, 2}, {1, 1, 2}};  // overlapping
  EXPECT_THROW(RadarPointsInWorld(radar, pose_at, {}), InputError);
}

TEST(BuildRadarTerrainTest, RejectsBadOptions) {
  const RadarSensor radar;
  auto pose_at = [](int64_t) { return Rigid3d(); };
  auto expect_bad = [&](auto mutate) {
    RadarTerrainOptions o;
    mutate(o);
    EXPECT_FALSE(o.Validate().empty());
    EXPECT_THROW(BuildRadarTerrain(radar, pose_at, o), OptionsError);
  };
  expect_bad([](RadarTerrainOptions& o) { o.voxel_m = -1; });
  expect_bad([](RadarTerrainOptions& o) { o.gating.max_off_nadir_deg = 0; });
  expect_bad([](RadarTerrainOptions& o) { o.gating.max_range_m = 0; });
  expect_bad([](RadarTerrainOptions& o) { o.gating.fov_margin_deg = -1; });
  expect_bad([](RadarTerrainOptions& o) { o.outliers.neighbors = 0; });
  expect_bad([](RadarTerrainOptions& o) { o.grid.cell_m = 0; });
  EXPECT_EQ(RadarTerrainOptions().Validate(), "");
}

TEST(BuildRadarTerrainTest, RecoversAnAnalyticSurfaceFromASyntheticRadar) {
  auto surface = [](double x, double y) { return 3 * std::sin(x / 25) + 0.1 * y; };
  testing::SyntheticRadarOptions o;
  o.x_end_m = 150;
  o.agl_m = 40;
  const testing::SyntheticRadar s = testing::MakeSyntheticRadar(surface, o);
  RadarTerrainReport report;
  const Terrain t = BuildRadarTerrain(
      s.radar, [&](int64_t t_ns) { return s.WorldFromBodyAt(t_ns); }, {}, &report);
  std::vector<double> errors;
  for (double x = 10; x <= 140; x += 1) {
    for (double y = -15; y <= 15; y += 1) errors.push_back(std::abs(t.Height(x, y) - surface(x, y)));
  }
  std::sort(errors.begin(), errors.end());
  EXPECT_LT(errors[errors.size() / 2], 0.1);
  EXPECT_LT(errors.back(), 0.5);  // also rejects NaN (no coverage)
  EXPECT_EQ(report.points_in, s.radar.points.size());
  EXPECT_GT(report.grid.cells_measured, 3000u);
}

// ---------------------------------------------------------------------------
// Simulated flights.

Terrain BuildWithTruth(const sim::SimulatedFlight& s, const RadarSensor& radar,
                       const RadarTerrainOptions& options = {}, RadarTerrainReport* report = nullptr) {
  return BuildRadarTerrain(
      radar, [&](int64_t t) { return s.truth.WorldFromBodyAt(t); }, options, report);
}

GridGeometry TruthGrid(const sim::Truth& truth) {
  return {truth.grid_x0_m, truth.grid_y0_m, truth.grid_cell_m, truth.grid_cols, truth.grid_rows};
}

// Cells under the flight: within the camera footprint half-width of the
// strips (polylines through the true camera positions of each strip).
std::vector<uint8_t> UnderTheFlight(const sim::SimulatedFlight& s) {
  std::vector<std::vector<Eigen::Vector2d>> tracks;
  for (size_t i = 0; i < s.truth.world_from_cam.size(); ++i) {
    if (i == 0 || s.truth.frame_strip[i] != s.truth.frame_strip[i - 1]) tracks.emplace_back();
    tracks.back().push_back(s.truth.world_from_cam[i].translation.head<2>());
  }
  const double half_width_m = 0.5 * s.options.agl_m * s.flight.cam.model.width / s.flight.cam.model.fx;
  return CellsNearTracks(TruthGrid(s.truth), tracks, half_width_m);
}

sim::SimulatedFlight SimulateScene(sim::SceneKind kind, int frames = 84) {
  sim::SimOptions o;
  o.scene = kind;
  o.seed = 1;
  o.num_frames = frames;
  o.width = 480;  // no pixels are rendered; the footprint does not depend on the resolution
  o.height = 270;
  return sim::Simulate(o);
}

class SimulatedSceneTest : public ::testing::TestWithParam<sim::SceneKind> {};

// The acceptance: median |DTM - truth| <= 0.25 m and p95 <= 0.6 m
// over the cells under the flight, with every such cell covered.
TEST_P(SimulatedSceneTest, MeetsTheAccuracyTargetUnderTheFlight) {
  const sim::SimulatedFlight s = SimulateScene(GetParam());
  RadarTerrainReport report;
  const Terrain dtm = BuildWithTruth(s, *s.flight.radar, {}, &report);
  const DtmErrorStats stats =
      CompareToReference(dtm, TruthGrid(s.truth), s.truth.grid_height_m, UnderTheFlight(s));
  std::printf("%s: %s\n  %s\n", sim::SceneKindName(GetParam()), report.Summary().c_str(),
              stats.Summary().c_str());
  EXPECT_GT(stats.cells, 20000u);
  EXPECT_EQ(stats.coverage, 1.0);
  EXPECT_LE(stats.median_abs_m, 0.25);
  EXPECT_LE(stats.p95_abs_m, 0.6);
  EXPECT_GT(report.points_in, 300000u);
  EXPECT_GT(report.outliers_removed, 10000u);  // the clutter and multipath are there, and go
}

INSTANTIATE_TEST_SUITE_P(RoadAndHill, SimulatedSceneTest,
                         ::testing::Values(sim::SceneKind::kRoad, sim::SceneKind::kHill),
                         [](const auto& info) { return std::string(sim::SceneKindName(info.param)); });

// 20 % of the returns gross outliers (random ranges 2..120 m along random
// rays of the field of view, with ground-like SNR so that no SNR gate can
// help) move the DTM on open ground by at most 0.3 m. Within 2 m of trees
// and roofs (16 % of the cells here) the ground under the crown is estimated
// from the few returns that penetrate it and a handful of cells move more
// (0.33 m at most here): the test asks p99.9 <= 0.3 m and max <= 0.6 m over
// all cells under the flight.
TEST(SimulatedFlightTest, TwentyPercentGrossOutliersMoveOpenGroundByAtMost30cm) {
  const sim::SimulatedFlight s = SimulateScene(sim::SceneKind::kRoad, 42);
  const RadarSensor& clean = *s.flight.radar;
  RadarSensor dirty = clean;
  dirty.points.clear();
  dirty.scans.clear();
  std::mt19937_64 rng(20);
  std::uniform_real_distribution<double> u(0, 1);
  const double tan_az = std::tan(0.5 * clean.fov_azimuth_deg * M_PI / 180);
  const double tan_el = std::tan(0.5 * clean.fov_elevation_deg * M_PI / 180);
  for (const RadarScan& scan : clean.scans) {
    RadarScan out{scan.t_ns, static_cast<uint32_t>(dirty.points.size()), 0};
    const uint32_t n = scan.end - scan.begin;
    dirty.points.insert(dirty.points.end(), clean.points.begin() + scan.begin,
                        clean.points.begin() + scan.end);
    for (uint32_t k = 0; k < n / 4; ++k) {  // n / 4 added = 20 % of the result
      const Eigen::Vector3d dir =
          Eigen::Vector3d((2 * u(rng) - 1) * tan_az, (2 * u(rng) - 1) * tan_el, 1.0).normalized();
      const Eigen::Vector3d p = (2 + 118 * u(rng)) * dir;
      dirty.points.push_back(Return(p.x(), p.y(), p.z(), 20 + 10 * u(rng)));
    }
    out.end = static_cast<uint32_t>(dirty.points.size());
    dirty.scans.push_back(out);
  }
  const double outlier_fraction = 1.0 - static_cast<double>(clean.points.size()) / dirty.points.size();
  ASSERT_NEAR(outlier_fraction, 0.2, 0.01);

  const Terrain a = BuildWithTruth(s, clean);
  const Terrain b = BuildWithTruth(s, dirty);
  const GridGeometry g = TruthGrid(s.truth);
  const std::vector<uint8_t> under = UnderTheFlight(s);
  double max_shift_open = 0;
  std::vector<double> shifts;
  size_t cells = 0, near_objects = 0;
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      if (!under[g.Index(c, r)]) continue;
      ++cells;
      const double x = g.CellX(c), y = g.CellY(r);
      const double ha = a.Height(x, y), hb = b.Height(x, y);
      ASSERT_FALSE(std::isnan(ha) || std::isnan(hb)) << x << "," << y;
      const double shift = std::abs(ha - hb);
      shifts.push_back(shift);
      bool near_object = false;  // any tree or roof within 2 m (simulator's surface model)
      for (double dy = -2; dy <= 2; dy += 1) {
        for (double dx = -2; dx <= 2; dx += 1) {
          near_object |= s.scene->SurfaceHeight(x + dx, y + dy) - s.scene->GroundHeight(x + dx, y + dy) > 0.5;
        }
      }
      near_objects += near_object;
      if (!near_object) max_shift_open = std::max(max_shift_open, shift);
    }
  }
  std::sort(shifts.begin(), shifts.end());
  const double p999 = shifts[shifts.size() * 999 / 1000], max_shift = shifts.back();
  std::printf(
      "|dtm(outliers) - dtm(clean)| over %zu cells: open ground (%zu) max %.3f m; all: p99.9 %.3f m, "
      "max %.3f m\n",
      cells, cells - near_objects, max_shift_open, p999, max_shift);
  EXPECT_GT(cells, 10000u);
  EXPECT_GT(cells - near_objects, cells / 2);
  EXPECT_LE(max_shift_open, 0.3);
  EXPECT_LE(p999, 0.3);
  EXPECT_LE(max_shift, 0.6);
  // And the outlier DTM still meets the accuracy target against the truth.
  const DtmErrorStats stats = CompareToReference(b, g, s.truth.grid_height_m, under);
  EXPECT_LE(stats.median_abs_m, 0.25);
  EXPECT_LE(stats.p95_abs_m, 0.6);
}

// A hole in the radar coverage: no return lands in a 60 x 60 m square in the
// middle of the survey. Cells up to max_fill_distance_m inside it are filled
// (close to the truth), the core beyond reach stays no data.
TEST(SimulatedFlightTest, CoverageGapIsFilledUpToReachAndNodataBeyond) {
  const sim::SimulatedFlight s = SimulateScene(sim::SceneKind::kRoad, 84);
  const size_t mid = s.truth.world_from_cam.size() / 2;
  const Eigen::Vector2d centre = s.truth.world_from_cam[mid].translation.head<2>();
  const double half = 30;
  // Drop returns that land in the square (judged with the truth pose).
  RadarSensor radar = *s.flight.radar;
  RadarSensor holed = radar;
  holed.points.clear();
  holed.scans.clear();
  for (const RadarScan& scan : radar.scans) {
    const Rigid3d world_from_radar = s.truth.WorldFromBodyAt(scan.t_ns) * radar.body_from_radar;
    RadarScan out{scan.t_ns, static_cast<uint32_t>(holed.points.size()), 0};
    for (uint32_t i = scan.begin; i < scan.end; ++i) {
      const RadarPoint& p = radar.points[i];
      const Eigen::Vector3d w = world_from_radar * Eigen::Vector3d(p.x, p.y, p.z);
      if ((w.head<2>() - centre).cwiseAbs().maxCoeff() < half) continue;
      holed.points.push_back(p);
    }
    out.end = static_cast<uint32_t>(holed.points.size());
    holed.scans.push_back(out);
  }
  RadarTerrainOptions options;
  ASSERT_EQ(options.grid.max_fill_distance_m, 10.0);
  RadarTerrainReport report;
  const Terrain dtm = BuildWithTruth(s, holed, options, &report);
  const GridGeometry g = TruthGrid(s.truth);
  size_t filled = 0, nodata = 0, near_edge = 0;
  double max_fill_error = 0;
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      const Eigen::Vector2d p(g.CellX(c), g.CellY(r));
      const double depth = half - (p - centre).cwiseAbs().maxCoeff();  // distance inside the square
      if (depth <= 0) continue;
      const double h = dtm.Height(p.x(), p.y());
      if (depth > 11.5) {  // beyond reach of any return (+ the bilinear half cell)
        EXPECT_TRUE(std::isnan(h)) << p.transpose();
        nodata += std::isnan(h);
      } else if (depth < 8.5) {
        ++near_edge;
        ASSERT_FALSE(std::isnan(h)) << p.transpose();
        ++filled;
        max_fill_error = std::max(max_fill_error, std::abs(h - s.truth.grid_height_m[g.Index(c, r)]));
      }
    }
  }
  std::printf("gap: %zu cells filled (max error %.3f m), %zu core cells no data\n", filled, max_fill_error,
              nodata);
  EXPECT_GT(near_edge, 1500u);
  EXPECT_GT(nodata, 1000u);  // the 37 x 37 m core
  EXPECT_LT(max_fill_error, 0.6);
  EXPECT_GT(report.grid.cells_nodata, nodata);
}

// Same input, same output, whatever the number of threads.
TEST(SimulatedFlightTest, DeterministicAcrossThreadCounts) {
  const sim::SimulatedFlight s = SimulateScene(sim::SceneKind::kHill, 30);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const Terrain one = BuildWithTruth(s, *s.flight.radar);
  omp_set_num_threads(std::max(2, threads));
  const Terrain two = BuildWithTruth(s, *s.flight.radar);
  omp_set_num_threads(threads);
  ASSERT_EQ(one.heights().size(), two.heights().size());
  ASSERT_GT(one.NumValidCells(), 1000u);
  size_t differ = 0;
  for (size_t i = 0; i < one.heights().size(); ++i) {
    const float a = one.heights()[i], b = two.heights()[i];
    differ += !((std::isnan(a) && std::isnan(b)) || a == b);
  }
  EXPECT_EQ(differ, 0u);
}

}  // namespace
}  // namespace terrain
}  // namespace orthofuse
