#include "orthofuse/terrain/dtm_geotiff.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "io/gdal_cli.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace terrain {
namespace {

using ::testing::HasSubstr;

const GeodeticPoint kOrigin{45.05, 7.6, 260.0};  // UTM zone 32N, 1.4 deg west of its central meridian

// Exact ellipsoidal height of the terrain on the vertical of UTM (e, n):
// solves p(h) = UtmToEnu(e, n, h), p.z = Height(p.x, p.y) by iteration with
// exact geodesy at every step (no lattice, no linearisation).
double ExactHeight(const Terrain& t, const LocalFrame& frame, double e, double n) {
  double h = frame.origin().height_m;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d p = frame.UtmToEnu({e, n, h});
    const double z = t.Height(p.x(), p.y());
    if (std::isnan(z)) return z;
    h += z - p.z();
  }
  return h;
}

template <typename F>
Terrain Sampled(const GridGeometry& g, F f) {
  std::vector<float> h(g.NumCells());
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) h[g.Index(c, r)] = static_cast<float>(f(g.CellX(c), g.CellY(r)));
  }
  return Terrain(g, std::move(h));
}

TEST(ResampleToUtmTest, TangentPlaneBecomesEllipsoidalHeightsThatRiseWithDistance) {
  const LocalFrame frame(kOrigin);
  const Terrain plane = Terrain::Plane(0.0, {-600, -600, 600, 600}, 1.0);
  const UtmDtm dtm = ResampleToUtm(plane, frame, 2.0);
  EXPECT_EQ(dtm.geo.epsg, 32632);
  EXPECT_DOUBLE_EQ(dtm.geo.pixel_size_m, 2.0);
  EXPECT_DOUBLE_EQ(std::fmod(dtm.geo.x_min_m, 2.0), 0.0);  // aligned to the pixel size
  // The rotated square (meridian convergence ~1 deg) fits in a slightly larger box.
  EXPECT_GT(dtm.width, 600);
  EXPECT_LT(dtm.width, 640);
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<int> col(0, dtm.width - 1), row(0, dtm.height - 1);
  int checked = 0;
  for (int i = 0; i < 2000; ++i) {
    const int c = col(rng), r = row(rng);
    const double exact = ExactHeight(plane, frame, dtm.geo.CenterX(c), dtm.geo.CenterY(r));
    const float v = dtm.At(c, r);
    if (std::isnan(exact)) {
      EXPECT_TRUE(std::isnan(v)) << c << "," << r;  // outside the ENU square
      continue;
    }
    ASSERT_FALSE(std::isnan(v)) << c << "," << r;
    EXPECT_NEAR(v, exact, 1e-3);
    ++checked;
  }
  EXPECT_GT(checked, 1500);
  // Near the ENU corner (566 m x 566 m, 800 m out) the plane is d^2 / 2R =
  // 5 cm above the origin's ellipsoidal height: a writer that only added the
  // origin height would be wrong by that much.
  const Eigen::Vector3d corner = frame.EnuToUtm({560, 560, 0});
  const int c = static_cast<int>((corner.x() - dtm.geo.x_min_m) / dtm.geo.pixel_size_m);
  const int r = static_cast<int>((dtm.geo.y_max_m - corner.y()) / dtm.geo.pixel_size_m);
  EXPECT_NEAR(dtm.At(c, r) - kOrigin.height_m, 0.05, 0.005);
  // At the origin it is the origin's height.
  const Eigen::Vector3d o = frame.EnuToUtm({0, 0, 0});
  const int c0 = static_cast<int>((o.x() - dtm.geo.x_min_m) / dtm.geo.pixel_size_m);
  const int r0 = static_cast<int>((dtm.geo.y_max_m - o.y()) / dtm.geo.pixel_size_m);
  EXPECT_NEAR(dtm.At(c0, r0), kOrigin.height_m, 1e-3);
}

TEST(ResampleToUtmTest, SlopedTerrainIsSampledAtTheRotatedPosition) {
  const LocalFrame frame(kOrigin);
  // A steep slope along x makes the sampling position visible: the UTM grid
  // is rotated by ~1 deg against ENU, a 10 m error in x would be 1.5 m here.
  const GridGeometry g{-300, -200, 1.0, 601, 401};
  const Terrain t =
      Sampled(g, [](double x, double y) { return 20 + 0.15 * x - 0.05 * y + 2 * std::sin(y / 30); });
  const UtmDtm dtm = ResampleToUtm(t, frame, 1.0);
  std::mt19937_64 rng(4);
  std::uniform_int_distribution<int> col(0, dtm.width - 1), row(0, dtm.height - 1);
  int checked = 0;
  double max_error = 0;
  for (int i = 0; i < 3000; ++i) {
    const int c = col(rng), r = row(rng);
    const double exact = ExactHeight(t, frame, dtm.geo.CenterX(c), dtm.geo.CenterY(r));
    if (std::isnan(exact)) continue;
    max_error = std::max(max_error, std::abs(dtm.At(c, r) - exact));
    ++checked;
  }
  EXPECT_GT(checked, 2000);
  EXPECT_LT(max_error, 2e-3);
}

TEST(ResampleToUtmTest, NoDataStaysNoData) {
  const LocalFrame frame(kOrigin);
  const GridGeometry g{-100, -100, 1.0, 201, 201};
  const Terrain t = Sampled(g, [](double x, double) { return x < 0 ? std::nan("") : 5.0; });
  const UtmDtm dtm = ResampleToUtm(t, frame, 1.0);
  const Eigen::Vector3d west = frame.EnuToUtm({-50, 0, 5}), east = frame.EnuToUtm({50, 0, 5});
  auto at = [&](const Eigen::Vector3d& u) {
    return dtm.At(static_cast<int>((u.x() - dtm.geo.x_min_m) / dtm.geo.pixel_size_m),
                  static_cast<int>((dtm.geo.y_max_m - u.y()) / dtm.geo.pixel_size_m));
  };
  EXPECT_TRUE(std::isnan(at(west)));
  EXPECT_NEAR(at(east), east.z(), 1e-3);
}

TEST(ResampleToUtmTest, RejectsEmptyTerrainAndBadPixelSize) {
  const LocalFrame frame(kOrigin);
  EXPECT_THROW(ResampleToUtm(Terrain(), frame, 1.0), OptionsError);
  EXPECT_THROW(ResampleToUtm(Terrain::Plane(0, {0, 0, 10, 10}), frame, 0.0), OptionsError);
  DtmExportOptions o;
  o.pixel_m = -1;
  EXPECT_THROW(WriteDtmGeoTiff("/tmp/never.tif", Terrain::Plane(0, {0, 0, 10, 10}), frame, o), OptionsError);
}

TEST(WriteDtmGeoTiffTest, GdalReadsCrsGeotransformNodataAndAKnownPoint) {
  const LocalFrame frame(kOrigin);
  const GridGeometry g{-150, -120, 1.0, 301, 241};
  const Terrain t = Sampled(g, [](double x, double y) {
    return (x > 100 && y > 80) ? std::nan("") : 15 + 0.1 * x + 3 * std::cos(y / 25);
  });
  const std::string path = testing::MakeTempDir("dtm") + "/dtm.tif";
  WriteDtmGeoTiff(path, t, frame);
  const UtmDtm dtm = ResampleToUtm(t, frame, 1.0);

  // Read back with our reader (libtiff / libgeotiff).
  const io::GeoTiffRaster r = io::ReadGeoTiff(path);
  EXPECT_EQ(r.geo.epsg, 32632);
  EXPECT_EQ(r.width, dtm.width);
  EXPECT_EQ(r.height, dtm.height);
  EXPECT_DOUBLE_EQ(r.geo.x_min_m, dtm.geo.x_min_m);
  EXPECT_DOUBLE_EQ(r.geo.y_max_m, dtm.geo.y_max_m);
  ASSERT_TRUE(r.nodata.has_value());
  EXPECT_EQ(*r.nodata, -9999.0);

  // A known point: the world point (40, -30) on the terrain.
  const double z = t.Height(40, -30);
  const Eigen::Vector3d utm = frame.EnuToUtm({40, -30, z});  // easting, northing, ellipsoidal height
  const int c = static_cast<int>((utm.x() - dtm.geo.x_min_m) / dtm.geo.pixel_size_m);
  const int rr = static_cast<int>((dtm.geo.y_max_m - utm.y()) / dtm.geo.pixel_size_m);
  const double exact_centre = ExactHeight(t, frame, dtm.geo.CenterX(c), dtm.geo.CenterY(rr));
  EXPECT_NEAR(r.FloatAt(c, rr), exact_centre, 1e-3);
  // The pixel centre is within 0.71 m of the point on a 0.1 slope (+ the cos term).
  EXPECT_NEAR(r.FloatAt(c, rr), utm.z(), 0.1);

  if (!testing::HaveGdalTools()) GTEST_SKIP() << "gdalinfo / gdallocationinfo not on PATH";
  const std::string info = testing::GdalInfo(path);
  EXPECT_THAT(info, HasSubstr("WGS 84 / UTM zone 32N"));
  EXPECT_THAT(info, HasSubstr("ID[\"EPSG\",32632]]"));
  EXPECT_THAT(info, HasSubstr("Type=Float32"));
  EXPECT_THAT(info, HasSubstr("NoData Value=-9999"));
  double ox, oy, px, py;
  ASSERT_TRUE(testing::ParseGdalPair(info, "Origin", &ox, &oy)) << info;
  ASSERT_TRUE(testing::ParseGdalPair(info, "Pixel Size", &px, &py)) << info;
  EXPECT_DOUBLE_EQ(ox, dtm.geo.x_min_m);
  EXPECT_DOUBLE_EQ(oy, dtm.geo.y_max_m);
  EXPECT_DOUBLE_EQ(px, 1.0);
  EXPECT_DOUBLE_EQ(py, -1.0);
  // GDAL finds the same value at the known point's UTM coordinates.
  EXPECT_NEAR(testing::GdalValueAt(path, utm.x(), utm.y()), exact_centre, 1e-3);
  // And nodata in the NaN corner (world (140, 110)).
  const Eigen::Vector3d hole = frame.EnuToUtm({140, 110, 20});
  EXPECT_EQ(testing::GdalValueAt(path, hole.x(), hole.y()), -9999.0);
}

}  // namespace
}  // namespace terrain
}  // namespace orthofuse
