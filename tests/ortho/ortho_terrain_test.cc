#include "orthofuse/ortho/ortho_terrain.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "orthofuse/io/geotiff.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/dtm_geotiff.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

double Ground(double x, double y) {
  return 12.0 + 0.02 * x - 0.01 * y + 0.8 * std::sin(x / 25.0) * std::cos(y / 30.0);
}

// A radar-like DTM: the ground + a 0.4 m bias + a smooth 0.2 m error, on 1 m cells.
terrain::Terrain BiasedDtm() {
  terrain::GridGeometry g;
  g.x0_m = -100;
  g.y0_m = -60;
  g.cell_m = 1;
  g.cols = 201;
  g.rows = 121;
  std::vector<float> h(g.NumCells());
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      const double x = g.CellX(c), y = g.CellY(r);
      h[g.Index(c, r)] = static_cast<float>(Ground(x, y) + 0.4 + 0.2 * std::sin(x / 9.0 + y / 13.0));
    }
  }
  return terrain::Terrain(g, h);
}

// SfM points (2 per m^2) on the true ground in x < 20, with 6 % off-ground
// points (tree crowns 4-12 m up) and 1 % gross outliers below.
std::vector<Eigen::Vector3d> SfmPoints(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> x(-95, 20), y(-55, 55), u(0, 1), tree(4, 12);
  std::normal_distribution<double> noise(0, 0.02);
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < 2 * 115 * 110; ++i) {
    const double px = x(rng), py = y(rng), k = u(rng);
    double z = Ground(px, py) + noise(rng);
    if (k < 0.06)
      z += tree(rng);
    else if (k < 0.07)
      z -= 3.0;
    p.emplace_back(px, py, z);
  }
  return p;
}

TEST(OrthoTerrain, FusionTakesTheLevelFromThePointsAndKeepsTheDtmElsewhere) {
  const terrain::Terrain dtm = BiasedDtm();
  ortho::TerrainFusionReport report;
  const terrain::Terrain fused = ortho::FuseTerrainWithPoints(dtm, SfmPoints(1), {}, &report);
  EXPECT_EQ(report.points_in, 2u * 115 * 110);
  EXPECT_NEAR(report.global_offset_m, -0.4, 0.1);
  EXPECT_LT(report.points_kept, report.points_in * 95 / 100);  // trees and outliers gated out
  EXPECT_GT(report.points_kept, report.points_in * 90 / 100);
  EXPECT_LT(report.rms_residual_after_m, 0.25 * report.rms_residual_before_m);
  // Inside the point cloud (away from its edge): centimetre level.
  double e2 = 0;
  int n = 0;
  for (double x = -85; x <= 10; x += 2.5) {
    for (double y = -45; y <= 45; y += 2.5) {
      const double e = fused.Height(x, y) - Ground(x, y);
      e2 += e * e;
      ++n;
    }
  }
  EXPECT_LT(std::sqrt(e2 / n), 0.05);
  // Far from the points: the DTM plus the global offset (its shape kept).
  for (double x : {70.0, 90.0}) {
    for (double y : {-40.0, 0.0, 40.0}) {
      EXPECT_NEAR(fused.Height(x, y), dtm.Height(x, y) + report.global_offset_m, 0.02) << x << " " << y;
    }
  }
  EXPECT_EQ(fused.NumValidCells(), dtm.NumValidCells());
}

TEST(OrthoTerrain, FusionWithoutPointsIsTheDtm) {
  const terrain::Terrain dtm = BiasedDtm();
  const terrain::Terrain same = ortho::FuseTerrainWithPoints(dtm, {}, {});
  EXPECT_EQ(same.heights(), dtm.heights());
  ortho::TerrainFusionOptions half;
  half.cell_m = 0.5;
  const terrain::Terrain finer = ortho::FuseTerrainWithPoints(dtm, {}, half);
  EXPECT_EQ(finer.geometry().cell_m, 0.5);
  EXPECT_NEAR(finer.Height(3.25, -7.75), dtm.Height(3.25, -7.75), 1e-4);
  ortho::TerrainFusionOptions bad;
  bad.smoothing_sigma_m = 0;
  EXPECT_THROW(ortho::FuseTerrainWithPoints(dtm, {}, bad), OptionsError);
  EXPECT_THROW(ortho::FuseTerrainWithPoints(terrain::Terrain(), {}, {}), OptionsError);
}

// terrain::WriteDtmGeoTiff (UTM, ellipsoidal heights) and back into the
// world frame: the same surface within a few millimetres.
TEST(OrthoTerrain, DtmGeoTiffRoundTrip) {
  const LocalFrame frame(GeodeticPoint{45.05, 7.6, 260.0});
  const terrain::Terrain dtm = BiasedDtm();
  const std::string path = testing::MakeTempDir("terrain") + "/dtm.tif";
  terrain::WriteDtmGeoTiff(path, dtm, frame);
  const terrain::Terrain back = ortho::TerrainFromDtmGeoTiff(path, frame);
  EXPECT_NEAR(back.geometry().cell_m, 1.0, 1e-9);
  double worst = 0;
  for (double x = -80; x <= 80; x += 3.7) {
    for (double y = -45; y <= 45; y += 3.1)
      worst = std::max(worst, std::abs(back.Height(x, y) - dtm.Height(x, y)));
  }
  // Two bilinear resamplings of a surface with ~1e-3 /m curvature: mm level.
  EXPECT_LT(worst, 0.01);
}

TEST(OrthoTerrain, DtmGeoTiffRejectsNonDtmRasters) {
  const LocalFrame frame(GeodeticPoint{45.05, 7.6, 260.0});
  const std::string path = testing::MakeTempDir("terrain") + "/rgb.tif";
  const std::vector<uint8_t> px(16 * 16 * 3, 7);
  io::WriteGeoTiff(path, io::RasterView::Uint8(16, 16, 3, px.data()), {32632, 395000, 4990000, 1.0});
  try {
    ortho::TerrainFromDtmGeoTiff(path, frame);
    ADD_FAILURE() << "accepted an RGB raster";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr(path + ": a DTM must be a single-band float32 raster"));
  }
  EXPECT_THROW(ortho::TerrainFromDtmGeoTiff("/nonexistent/dtm.tif", frame), InputError);
}

// With only camera poses (a TUM trajectory), the radar DTM from poses
// interpolated between frames matches the truth ground under the strips
// about as well as with the true body trajectory.
TEST(OrthoTerrain, RadarTerrainFromCameraPoses) {
  sim::SimOptions o;
  o.width = 160;  // frames are not rendered
  o.height = 90;
  o.num_frames = 16;
  o.frames_per_strip = 8;
  o.seed = 4;
  const sim::SimulatedFlight s = sim::Simulate(o);
  terrain::RadarTerrainReport report;
  const terrain::Terrain t =
      ortho::RadarTerrainFromCameraPoses(s.flight, s.truth.world_from_cam, {}, 3.0, &report);
  EXPECT_GT(report.points_gated, 10000u);
  const terrain::Terrain ref = terrain::BuildRadarTerrain(
      *s.flight.radar, [&](int64_t ns) { return s.truth.WorldFromBodyAt(ns); }, {});
  std::vector<double> e_ours, e_ref;
  for (const Rigid3d& p : s.truth.world_from_cam) {
    for (double dx : {-15.0, 0.0, 15.0}) {
      for (double dy : {-15.0, 0.0, 15.0}) {
        const double x = p.translation.x() + dx, y = p.translation.y() + dy, g = s.scene->GroundHeight(x, y);
        e_ours.push_back(std::abs(t.Height(x, y) - g));
        e_ref.push_back(std::abs(ref.Height(x, y) - g));
      }
    }
  }
  std::nth_element(e_ours.begin(), e_ours.begin() + e_ours.size() / 2, e_ours.end());
  std::nth_element(e_ref.begin(), e_ref.begin() + e_ref.size() / 2, e_ref.end());
  const double med_ours = e_ours[e_ours.size() / 2], med_ref = e_ref[e_ref.size() / 2];
  EXPECT_LT(med_ours, 0.3);
  EXPECT_LT(med_ours, med_ref + 0.05);

  Flight no_radar = s.flight;
  no_radar.radar.reset();
  EXPECT_THROW(ortho::RadarTerrainFromCameraPoses(no_radar, s.truth.world_from_cam, {}), OptionsError);
  std::vector<Rigid3d> none(s.truth.world_from_cam.size());
  for (Rigid3d& p : none) p.translation = Eigen::Vector3d::Constant(std::nan(""));
  EXPECT_THROW(ortho::RadarTerrainFromCameraPoses(s.flight, none, {}), OptionsError);
}

}  // namespace
}  // namespace orthofuse
