#include "orthofuse/io/geotiff.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <tiffio.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "io/gdal_cli.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace io {
namespace {

using testing::GdalInfo;
using testing::GdalValueAt;
using ::testing::HasSubstr;
using testing::HaveGdalTools;
using testing::ParseGdalPair;

constexpr float kNan = std::numeric_limits<float>::quiet_NaN();

// A 300 x 200 float raster (not a multiple of the tile size) with a NaN hole.
std::vector<float> TestHeights(int width, int height) {
  std::vector<float> v(static_cast<size_t>(width) * height);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) v[r * width + c] = 250.0f + 0.25f * c - 0.125f * r;
  }
  for (int r = 50; r < 60; ++r) {
    for (int c = 100; c < 120; ++c) v[r * width + c] = kNan;
  }
  return v;
}

const GeoTransform kGeo{32632, 395000.5, 4990000.0, 0.5};

TEST(GeoTiffTest, Float32RoundTripKeepsValuesGeoreferencingAndNodata) {
  const std::string dir = testing::MakeTempDir("geotiff");
  const std::string path = dir + "/dtm.tif";
  const int w = 300, h = 200;
  const std::vector<float> heights = TestHeights(w, h);
  WriteGeoTiff(path, RasterView::Float32(w, h, heights.data()), kGeo, -9999.0);

  const GeoTiffRaster r = ReadGeoTiff(path);
  EXPECT_EQ(r.width, w);
  EXPECT_EQ(r.height, h);
  EXPECT_EQ(r.bands, 1);
  EXPECT_EQ(r.type, SampleType::kFloat32);
  EXPECT_EQ(r.geo.epsg, 32632);
  EXPECT_DOUBLE_EQ(r.geo.x_min_m, 395000.5);
  EXPECT_DOUBLE_EQ(r.geo.y_max_m, 4990000.0);
  EXPECT_DOUBLE_EQ(r.geo.pixel_size_m, 0.5);
  ASSERT_TRUE(r.nodata.has_value());
  EXPECT_EQ(*r.nodata, -9999.0);
  EXPECT_EQ(r.num_overviews, 0);
  int mismatches = 0;
  for (int row = 0; row < h; ++row) {
    for (int col = 0; col < w; ++col) {
      const float expected = std::isnan(heights[row * w + col]) ? -9999.0f : heights[row * w + col];
      if (r.FloatAt(col, row) != expected) ++mismatches;
    }
  }
  EXPECT_EQ(mismatches, 0);
  // No temporary file is left next to the output.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

TEST(GeoTiffTest, GdalReadsCrsGeotransformNodataLayoutAndValues) {
  if (!HaveGdalTools()) GTEST_SKIP() << "gdalinfo / gdallocationinfo not on PATH";
  const std::string path = testing::MakeTempDir("geotiff") + "/dtm.tif";
  const int w = 300, h = 200;
  const std::vector<float> heights = TestHeights(w, h);
  WriteGeoTiff(path, RasterView::Float32(w, h, heights.data()), kGeo, -9999.0);

  const std::string info = GdalInfo(path);
  EXPECT_THAT(info, HasSubstr("Size is 300, 200"));
  EXPECT_THAT(info, HasSubstr("WGS 84 / UTM zone 32N"));
  EXPECT_THAT(info, HasSubstr("ID[\"EPSG\",32632]]"));
  EXPECT_THAT(info, HasSubstr("AREA_OR_POINT=Area"));
  EXPECT_THAT(info, HasSubstr("COMPRESSION=DEFLATE"));
  EXPECT_THAT(info, HasSubstr("Block=256x256 Type=Float32"));
  EXPECT_THAT(info, HasSubstr("NoData Value=-9999"));
  double ox, oy, px, py;
  ASSERT_TRUE(ParseGdalPair(info, "Origin", &ox, &oy)) << info;
  ASSERT_TRUE(ParseGdalPair(info, "Pixel Size", &px, &py)) << info;
  EXPECT_DOUBLE_EQ(ox, 395000.5);
  EXPECT_DOUBLE_EQ(oy, 4990000.0);
  EXPECT_DOUBLE_EQ(px, 0.5);
  EXPECT_DOUBLE_EQ(py, -0.5);

  // Pixel (col 37, row 151) has its centre at E = x_min + 37.5 p, N = y_max - 151.5 p.
  EXPECT_FLOAT_EQ(GdalValueAt(path, kGeo.CenterX(37), kGeo.CenterY(151)), heights[151 * w + 37]);
  // Last column / row (inside the padded edge tiles).
  EXPECT_FLOAT_EQ(GdalValueAt(path, kGeo.CenterX(299), kGeo.CenterY(199)), heights[199 * w + 299]);
  // A NaN pixel reads as nodata.
  EXPECT_FLOAT_EQ(GdalValueAt(path, kGeo.CenterX(105), kGeo.CenterY(55)), -9999.0);
}

TEST(GeoTiffTest, OverviewsAreNodataAwareMeans) {
  const std::string path = testing::MakeTempDir("geotiff") + "/ov.tif";
  const int w = 600, h = 400;
  std::vector<float> v(static_cast<size_t>(w) * h);
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) v[r * w + c] = static_cast<float>(c % 7 + 10 * (r % 3));
  }
  v[0] = kNan;  // block (0, 0) of overview 1 averages the three others
  GeoTiffOptions opt;
  opt.overview_levels = -1;  // 600x400 -> 300x200 -> 150x100 (fits one tile)
  WriteGeoTiff(path, RasterView::Float32(w, h, v.data()), kGeo, -9999.0, opt);
  const GeoTiffRaster r = ReadGeoTiff(path);
  EXPECT_EQ(r.num_overviews, 2);
  EXPECT_EQ(r.FloatAt(1, 0), v[1]);
  EXPECT_EQ(r.overview, 0);
  // Reading an overview directly: the smallest level with a side >= the
  // request, pixel size scaled, corner unchanged, full size recorded.
  for (const auto& [min_side, level, width] : {std::tuple{250, 1, 300}, {300, 1, 300}, {100, 2, 150},
                                               {301, 0, 600}, {5000, 0, 600}}) {
    const GeoTiffRaster l = ReadGeoTiff(path, min_side);
    EXPECT_EQ(l.overview, level) << min_side;
    EXPECT_EQ(l.width, width) << min_side;
    EXPECT_EQ(l.full_width, w);
    EXPECT_EQ(l.full_height, h);
    EXPECT_EQ(l.num_overviews, 2);
    EXPECT_DOUBLE_EQ(l.geo.pixel_size_m, kGeo.pixel_size_m * w / width);
    EXPECT_DOUBLE_EQ(l.full_pixel_size_m, kGeo.pixel_size_m);
    EXPECT_DOUBLE_EQ(l.geo.x_min_m, kGeo.x_min_m);
    ASSERT_EQ(l.float_pixels.size(), static_cast<size_t>(l.width) * l.height);
  }
  // Pixel (5, 3) of overview 1 is the mean of the 2x2 block at (10, 6).
  const GeoTiffRaster l1 = ReadGeoTiff(path, 300);
  EXPECT_NEAR(l1.FloatAt(5, 3), (v[6 * w + 10] + v[6 * w + 11] + v[7 * w + 10] + v[7 * w + 11]) / 4.0, 1e-5);

  if (!HaveGdalTools()) GTEST_SKIP() << "gdalinfo / gdallocationinfo not on PATH";
  const std::string info = GdalInfo(path);
  EXPECT_THAT(info, HasSubstr("Overviews: 300x200, 150x100"));
  // GDAL extracts overview 1 to a plain (stripped) GeoTIFF that we read back:
  // pixel (0, 0) = mean of v[1], v[w], v[w + 1] (v[0] is nodata); pixel
  // (5, 3) = mean of the 2x2 block at (10, 6); the pixel size doubles.
  int status = 0;
  const std::string ov1 = path + ".ov1.tif";
  const std::string out =
      testing::RunCommand("gdal_translate -q -ovr 0 '" + path + "' '" + ov1 + "'", &status);
  ASSERT_EQ(status, 0) << out;
  const GeoTiffRaster o = ReadGeoTiff(ov1);
  ASSERT_EQ(o.width, 300);
  ASSERT_EQ(o.height, 200);
  EXPECT_DOUBLE_EQ(o.geo.pixel_size_m, 2 * kGeo.pixel_size_m);
  EXPECT_DOUBLE_EQ(o.geo.x_min_m, kGeo.x_min_m);
  EXPECT_DOUBLE_EQ(o.geo.y_max_m, kGeo.y_max_m);
  EXPECT_NEAR(o.FloatAt(0, 0), (v[1] + v[w] + v[w + 1]) / 3.0, 1e-5);
  EXPECT_NEAR(o.FloatAt(5, 3), (v[6 * w + 10] + v[6 * w + 11] + v[7 * w + 10] + v[7 * w + 11]) / 4.0, 1e-5);
}

TEST(GeoTiffTest, RgbaRoundTripWithAlphaBand) {
  const std::string path = testing::MakeTempDir("geotiff") + "/ortho.tif";
  const int w = 270, h = 130;
  std::vector<uint8_t> rgba(static_cast<size_t>(w) * h * 4);
  std::mt19937_64 rng(11);
  for (uint8_t& b : rgba) b = static_cast<uint8_t>(rng() & 0xff);
  for (size_t i = 3; i < rgba.size(); i += 4) rgba[i] = (i / 4) % 5 == 0 ? 0 : 255;
  GeoTiffOptions opt;
  opt.overview_levels = 1;
  WriteGeoTiff(path, RasterView::Uint8(w, h, 4, rgba.data()), kGeo, std::nullopt, opt);
  const GeoTiffRaster r = ReadGeoTiff(path);
  EXPECT_EQ(r.type, SampleType::kUint8);
  EXPECT_EQ(r.bands, 4);
  EXPECT_EQ(r.num_overviews, 1);
  EXPECT_FALSE(r.nodata.has_value());
  EXPECT_TRUE(r.uint8_pixels == rgba);

  if (!HaveGdalTools()) GTEST_SKIP() << "gdalinfo not on PATH";
  const std::string info = GdalInfo(path);
  EXPECT_THAT(info, HasSubstr("ColorInterp=Red"));
  EXPECT_THAT(info, HasSubstr("ColorInterp=Alpha"));
  EXPECT_THAT(info, HasSubstr("Type=Byte"));
}

TEST(GeoTiffTest, RejectsBadOptionsRasterAndGeoreferencing) {
  const std::string path = testing::MakeTempDir("geotiff") + "/bad.tif";
  std::vector<float> v(16, 1.0f);
  GeoTiffOptions bad_tile;
  bad_tile.tile_size_px = 100;
  EXPECT_THROW(WriteGeoTiff(path, RasterView::Float32(4, 4, v.data()), kGeo, {}, bad_tile), OptionsError);
  GeoTiffOptions bad_level;
  bad_level.deflate_level = 0;
  EXPECT_THROW(WriteGeoTiff(path, RasterView::Float32(4, 4, v.data()), kGeo, {}, bad_level), OptionsError);
  EXPECT_THROW(WriteGeoTiff(path, RasterView::Float32(0, 4, v.data()), kGeo), OptionsError);
  EXPECT_THROW(WriteGeoTiff(path, RasterView::Float32(4, 4, nullptr), kGeo), OptionsError);
  std::vector<uint8_t> two_band(32);
  EXPECT_THROW(WriteGeoTiff(path, RasterView::Uint8(4, 4, 2, two_band.data()), kGeo), OptionsError);
  GeoTransform no_epsg = kGeo;
  no_epsg.epsg = 0;
  EXPECT_THROW(WriteGeoTiff(path, RasterView::Float32(4, 4, v.data()), no_epsg), OptionsError);
  GeoTransform bad_pixel = kGeo;
  bad_pixel.pixel_size_m = -1;
  EXPECT_THROW(WriteGeoTiff(path, RasterView::Float32(4, 4, v.data()), bad_pixel), OptionsError);
  EXPECT_FALSE(std::filesystem::exists(path));
  // An unwritable destination is a runtime error, and leaves nothing behind.
  EXPECT_THROW(WriteGeoTiff("/nonexistent-dir/x.tif", RasterView::Float32(4, 4, v.data()), kGeo),
               std::runtime_error);
}

TEST(GeoTiffTest, ReadRejectsNonTiffAndTiffWithoutGeoreferencing) {
  const std::string dir = testing::MakeTempDir("geotiff");
  const std::string text = dir + "/not.tif";
  std::ofstream(text) << "hello\n";
  try {
    ReadGeoTiff(text);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), text);
    EXPECT_THAT(e.problem(), HasSubstr("cannot open"));
  }
  // A valid TIFF with no GeoTIFF tags.
  const std::string plain = dir + "/plain.tif";
  TIFF* tif = TIFFOpen(plain.c_str(), "w");
  ASSERT_NE(tif, nullptr);
  TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, 4u);
  TIFFSetField(tif, TIFFTAG_IMAGELENGTH, 1u);
  TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, 1);
  TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, 8);
  TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
  uint8_t row[4] = {1, 2, 3, 4};
  ASSERT_EQ(TIFFWriteScanline(tif, row, 0, 0), 1);
  TIFFClose(tif);
  try {
    ReadGeoTiff(plain);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), plain);
    EXPECT_THAT(e.problem(), HasSubstr("ModelPixelScaleTag"));
  }
}

}  // namespace
}  // namespace io
}  // namespace orthofuse
