// `orthofuse terrain FLIGHT OUT` end to end: a simulated flight written to
// disk, fused GNSS/IMU poses (not the truth), dtm.tif compared with the
// simulator's bare earth in UTM / ellipsoidal heights.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "io/gdal_cli.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/dtm_evaluation.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

struct Result {
  int exit_code;
  std::string output;
};

Result RunTerrain(const std::string& args) {
  int status = 0;
  const std::string out = testing::RunCommand(std::string(ORTHOFUSE_BIN) + " terrain " + args, &status);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

sim::SimulatedFlight SimulateRoad(bool radar) {
  sim::SimOptions o;
  o.scene = sim::SceneKind::kRoad;
  o.seed = 3;
  o.num_frames = 42;  // one strip and a half: seconds to simulate and fuse
  o.width = 480;
  o.height = 270;
  o.radar = radar;
  return sim::Simulate(o);
}

TEST(TerrainCliTest, WritesAGeoreferencedDtmThatMatchesTheTruth) {
  const sim::SimulatedFlight s = SimulateRoad(true);
  const std::string dir = testing::MakeTempDir("terrain_cli");
  WriteFlight(s.flight, dir + "/flight");
  const Result r = RunTerrain(dir + "/flight " + dir + "/out");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("radar terrain:"));
  EXPECT_THAT(r.output, HasSubstr("EPSG:32632"));

  const io::GeoTiffRaster dtm = io::ReadGeoTiff(dir + "/out/dtm.tif");
  EXPECT_EQ(dtm.geo.epsg, 32632);
  EXPECT_DOUBLE_EQ(dtm.geo.pixel_size_m, 1.0);
  ASSERT_TRUE(dtm.nodata.has_value());

  // Truth cells under the strips, each as (easting, northing, ellipsoidal
  // height) of its bare-earth point.
  const LocalFrame frame(s.flight.Origin());
  std::vector<std::vector<Eigen::Vector2d>> tracks(1);
  for (size_t i = 0; i < s.truth.world_from_cam.size(); ++i) {
    if (i > 0 && s.truth.frame_strip[i] != s.truth.frame_strip[i - 1]) tracks.emplace_back();
    tracks.back().push_back(s.truth.world_from_cam[i].translation.head<2>());
  }
  const terrain::GridGeometry g{s.truth.grid_x0_m, s.truth.grid_y0_m, s.truth.grid_cell_m, s.truth.grid_cols,
                                s.truth.grid_rows};
  const double half_width_m = 0.5 * s.options.agl_m * s.flight.cam.model.width / s.flight.cam.model.fx;
  const std::vector<uint8_t> under = terrain::CellsNearTracks(g, tracks, half_width_m);
  std::vector<double> errors;
  size_t cells = 0;
  Eigen::Vector3d probe = Eigen::Vector3d::Zero();
  for (int row = 0; row < g.rows; ++row) {
    for (int col = 0; col < g.cols; ++col) {
      if (!under[g.Index(col, row)]) continue;
      const Eigen::Vector3d utm =
          frame.EnuToUtm({g.CellX(col), g.CellY(row), s.truth.grid_height_m[g.Index(col, row)]});
      const int c = static_cast<int>(std::floor((utm.x() - dtm.geo.x_min_m) / dtm.geo.pixel_size_m));
      const int rr = static_cast<int>(std::floor((dtm.geo.y_max_m - utm.y()) / dtm.geo.pixel_size_m));
      ++cells;
      if (c < 0 || rr < 0 || c >= dtm.width || rr >= dtm.height) continue;
      const float v = dtm.FloatAt(c, rr);
      if (v == *dtm.nodata) continue;
      // The pixel centre is up to 0.71 m from the truth point: compare with
      // the truth at the pixel centre.
      const Eigen::Vector3d centre_enu = frame.UtmToEnu({dtm.geo.CenterX(c), dtm.geo.CenterY(rr), utm.z()});
      const double truth_z = s.truth.GridHeightAt(centre_enu.x(), centre_enu.y());
      if (std::isnan(truth_z)) continue;
      const double truth_h = frame.ToGeodetic({centre_enu.x(), centre_enu.y(), truth_z}).height_m;
      errors.push_back(std::abs(v - truth_h));
      if (errors.size() == 1000) probe = utm;
    }
  }
  ASSERT_GT(cells, 5000u);
  EXPECT_GE(static_cast<double>(errors.size()) / cells, 0.99);  // covered
  std::sort(errors.begin(), errors.end());
  const double median = errors[errors.size() / 2], p95 = errors[errors.size() * 95 / 100];
  std::printf("dtm.tif vs truth over %zu cells under the flight: median %.3f m, p95 %.3f m\n", errors.size(),
              median, p95);
  EXPECT_LE(median, 0.25);
  EXPECT_LE(p95, 0.6);

  if (!testing::HaveGdalTools()) GTEST_SKIP() << "gdalinfo / gdallocationinfo not on PATH";
  EXPECT_THAT(testing::GdalInfo(dir + "/out/dtm.tif"), HasSubstr("WGS 84 / UTM zone 32N"));
  // GDAL at a truth point: within the DTM's accuracy of its ellipsoidal height.
  EXPECT_NEAR(testing::GdalValueAt(dir + "/out/dtm.tif", probe.x(), probe.y()), probe.z(), 0.6);
}

TEST(TerrainCliTest, WithoutRadarFailsUnlessAFlatFallbackIsAskedFor) {
  const sim::SimulatedFlight s = SimulateRoad(false);
  const std::string dir = testing::MakeTempDir("terrain_cli");
  WriteFlight(s.flight, dir + "/flight");
  const Result r = RunTerrain(dir + "/flight " + dir + "/out");
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output, HasSubstr("/radar0: missing"));
  EXPECT_THAT(r.output, HasSubstr("--plane-agl"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/out/dtm.tif"));

  const Result flat = RunTerrain(dir + "/flight " + dir + "/out --plane-agl 50 --quiet");
  ASSERT_EQ(flat.exit_code, 0) << flat.output;
  const io::GeoTiffRaster dtm = io::ReadGeoTiff(dir + "/out/dtm.tif");
  // The sim flies 50 m above a road scene 10-18 m above the origin height:
  // the plane sits within a few metres of the true ground everywhere.
  float lo = 1e30f, hi = -1e30f;
  for (float v : dtm.float_pixels) {
    if (v == *dtm.nodata) continue;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  const double origin_h = s.flight.Origin().height_m;
  EXPECT_GT(lo, origin_h + 5);
  EXPECT_LT(hi, origin_h + 22);
  EXPECT_LT(hi - lo, 0.2);  // flat (the ellipsoid curvature over the area only)
}

TEST(TerrainCliTest, RejectsBadOptionsAndMissingFlights) {
  const std::string dir = testing::MakeTempDir("terrain_cli");
  Result r = RunTerrain(dir + "/none " + dir + "/out");
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output, HasSubstr(dir + "/none"));
  r = RunTerrain(dir + "/none " + dir + "/out --cell 0");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = RunTerrain(dir + "/none " + dir + "/out --percentile 120");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = RunTerrain("--help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("usage: orthofuse terrain FLIGHT OUT"));
}

}  // namespace
}  // namespace orthofuse
