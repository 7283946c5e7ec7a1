#include "orthofuse/io/geotiff.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <tiffio.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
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
  for (const auto& [min_side, level, width] :
       {std::tuple{250, 1, 300}, {300, 1, 300}, {100, 2, 150}, {301, 0, 600}, {5000, 0, 600}}) {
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

// An RGBA raster like an orthophoto: empty corners (alpha 0), an opaque
// middle and a ragged coverage edge, random colours.
std::vector<uint8_t> TestRgba(int w, int h, uint64_t seed) {
  std::vector<uint8_t> rgba(static_cast<size_t>(w) * h * 4);
  std::mt19937_64 rng(seed);
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      uint8_t* p = &rgba[(static_cast<size_t>(r) * w + c) * 4];
      const double d = std::hypot(c - 0.5 * w, r - 0.5 * h) / (0.45 * std::min(w, h));
      const bool covered = d < 1.0 + 0.1 * static_cast<double>(rng() % 100) / 100.0;
      for (int b = 0; b < 3; ++b) p[b] = covered ? static_cast<uint8_t>(rng() & 0xff) : 0;
      p[3] = covered ? 255 : 0;
    }
  }
  return rgba;
}

// The reference 2x2 mean (alpha-aware: colour over covered pixels, alpha
// averaged, odd edges pair with themselves), written out independently.
std::vector<uint8_t> ReferenceHalf(const std::vector<uint8_t>& in, int w, int h, int* ow, int* oh) {
  *ow = (w + 1) / 2;
  *oh = (h + 1) / 2;
  std::vector<uint8_t> out(static_cast<size_t>(*ow) * *oh * 4);
  for (int y = 0; y < *oh; ++y) {
    for (int x = 0; x < *ow; ++x) {
      int sum[4] = {0, 0, 0, 0}, n = 0, opaque = 0;
      for (int yy : {2 * y, std::min(2 * y + 1, h - 1)}) {
        for (int xx : {2 * x, std::min(2 * x + 1, w - 1)}) {
          if ((yy == 2 * y + 1 && 2 * y + 1 > h - 1) || (xx == 2 * x + 1 && 2 * x + 1 > w - 1)) continue;
          const uint8_t* p = &in[(static_cast<size_t>(yy) * w + xx) * 4];
          ++n;
          sum[3] += p[3];
          if (p[3] == 0) continue;
          ++opaque;
          for (int b = 0; b < 3; ++b) sum[b] += p[b];
        }
      }
      uint8_t* o = &out[(static_cast<size_t>(y) * *ow + x) * 4];
      for (int b = 0; b < 3; ++b) o[b] = opaque ? static_cast<uint8_t>((sum[b] + opaque / 2) / opaque) : 0;
      o[3] = static_cast<uint8_t>((sum[3] + n / 2) / n);
    }
  }
  return out;
}

std::vector<char> FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Rows streamed in uneven bands give the very file WriteGeoTiff writes from
// the whole raster, whose full image is the input and whose overviews are
// the alpha-aware 2x2 means of the level above, at every level.
TEST(GeoTiffTest, StreamWriterInUnevenBandsMatchesTheWholeRasterAndReferenceOverviews) {
  const std::string dir = testing::MakeTempDir("geotiff");
  const int w = 333, h = 301;  // odd: overview edges pair with themselves
  const std::vector<uint8_t> rgba = TestRgba(w, h, 3);
  GeoTiffOptions opt;
  opt.tile_size_px = 32;
  opt.overview_levels = -1;  // 333 -> 167 -> 84 -> 42 -> 21: 4 levels
  WriteGeoTiff(dir + "/whole.tif", RasterView::Uint8(w, h, 4, rgba.data()), kGeo, std::nullopt, opt);
  {
    GeoTiffStreamWriter stream(dir + "/stream.tif", w, h, 4, kGeo, opt, 2);
    int row = 0;
    for (int k = 0; row < h; ++k) {
      const int rows = std::min(h - row, (k * 37 + 5) % 71);  // 5, 42, 8, 45, ..., some 0
      stream.AppendRows(rgba.data() + static_cast<size_t>(row) * w * 4, rows);
      row += rows;
      EXPECT_EQ(stream.rows_appended(), row);
    }
    stream.Finish();
  }
  const std::vector<char> whole = FileBytes(dir + "/whole.tif"), streamed = FileBytes(dir + "/stream.tif");
  ASSERT_GT(whole.size(), 1000u);
  EXPECT_TRUE(whole == streamed) << whole.size() << " vs " << streamed.size() << " bytes";

  const GeoTiffRaster full = ReadGeoTiff(dir + "/stream.tif");
  EXPECT_EQ(full.num_overviews, 4);
  EXPECT_TRUE(full.uint8_pixels == rgba);
  EXPECT_DOUBLE_EQ(full.geo.x_min_m, kGeo.x_min_m);
  std::vector<uint8_t> level = rgba;
  int lw = w, lh = h;
  for (int k = 1; k <= 4; ++k) {
    int nw = 0, nh = 0;
    level = ReferenceHalf(level, lw, lh, &nw, &nh);
    lw = nw;
    lh = nh;
    const GeoTiffRaster ov = ReadGeoTiff(dir + "/stream.tif", lw);
    ASSERT_EQ(ov.overview, k);
    ASSERT_EQ(ov.width, lw);
    ASSERT_EQ(ov.height, lh);
    size_t differ = 0;
    for (size_t i = 0; i < level.size(); ++i) differ += level[i] != ov.uint8_pixels[i];
    EXPECT_EQ(differ, 0u) << "overview " << k;
  }
  if (!HaveGdalTools()) GTEST_SKIP() << "gdalinfo not on PATH";
  EXPECT_THAT(GdalInfo(dir + "/stream.tif"), HasSubstr("Overviews: 167x151, 84x76, 42x38, 21x19"));
}

// Pre-encoded rows (the ortho tile cache's path): tiles encoded with
// TiffTileCodec and the level-1 pixels from DownsampleUint8, appended
// every other row pair beside plain AppendRows, give the same file bytes;
// the codec decodes its encodings back to the pixels.
TEST(GeoTiffTest, EncodedRowsGiveTheSameFileAsPixelRows) {
  const std::string dir = testing::MakeTempDir("geotiff");
  const int w = 256, h = 192;  // multiples of 2 tiles (the ortho lattice)
  std::vector<uint8_t> rgba = TestRgba(w, h, 5);
  for (int r = 0; r < 64; ++r)
    std::fill_n(rgba.begin() + static_cast<size_t>(r) * w * 4, 4 * 64, 0);  // a zero tile
  GeoTiffOptions opt;
  opt.tile_size_px = 32;
  opt.deflate_level = 1;
  opt.overview_levels = -1;
  WriteGeoTiff(dir + "/whole.tif", RasterView::Uint8(w, h, 4, rgba.data()), kGeo, std::nullopt, opt);
  TiffTileCodec codec(4, opt);
  const int t = opt.tile_size_px, tiles_x = w / t;
  {
    GeoTiffStreamWriter stream(dir + "/encoded.tif", w, h, 4, kGeo, opt, 1);
    ASSERT_EQ(stream.num_overview_levels(), 3);
    std::vector<std::vector<uint8_t>> e0(2 * tiles_x), e1(tiles_x / 2);
    std::vector<uint8_t> l1(static_cast<size_t>(w / 2) * t * 4), back(static_cast<size_t>(t) * t * 4);
    for (int row = 0, pair = 0; row < h; row += 2 * t, ++pair) {
      const uint8_t* p = rgba.data() + static_cast<size_t>(row) * w * 4;
      if (pair % 2 == 1) {
        stream.AppendRows(p, 2 * t);
        continue;
      }
      std::vector<GeoTiffStreamWriter::EncodedTile> r0, r1;
      for (int y = 0; y < 2; ++y) {
        for (int x = 0; x < tiles_x; ++x) {
          std::vector<uint8_t>& e = e0[y * tiles_x + x];
          codec.Encode(p + static_cast<size_t>(y) * t * w * 4, w, t, static_cast<size_t>(w) * 4, x * t, &e);
          r0.push_back({e.data(), e.size()});
          codec.Decode(e.data(), e.size(), back.data(), static_cast<size_t>(t) * 4);
          for (int yy = 0; yy < t; ++yy) {
            ASSERT_TRUE(std::equal(back.begin() + yy * t * 4, back.begin() + (yy + 1) * t * 4,
                                   p + (static_cast<size_t>(y * t + yy) * w + x * t) * 4));
          }
        }
      }
      DownsampleUint8(p, static_cast<size_t>(w) * 4, w, 2 * t, 4, l1.data(), static_cast<size_t>(w / 2) * 4);
      for (int x = 0; x < tiles_x / 2; ++x) {
        codec.Encode(l1.data(), w / 2, t, static_cast<size_t>(w / 2) * 4, x * t, &e1[x]);
        r1.push_back({e1[x].data(), e1[x].size()});
      }
      EXPECT_THROW(stream.AppendEncodedRows(2 * t, r0, {}, l1.data()), OptionsError);  // level 1 missing
      stream.AppendEncodedRows(2 * t, r0, r1, l1.data());
    }
    EXPECT_EQ(stream.rows_appended(), h);
    stream.Finish();
  }
  const std::vector<char> whole = FileBytes(dir + "/whole.tif"), encoded = FileBytes(dir + "/encoded.tif");
  ASSERT_GT(whole.size(), 1000u);
  EXPECT_TRUE(whole == encoded) << whole.size() << " vs " << encoded.size() << " bytes";
  GeoTiffStreamWriter odd(dir + "/odd.tif", w, h, 4, kGeo, opt, 1);
  odd.AppendRows(rgba.data(), t);  // not at a 2-tile boundary
  EXPECT_THROW(odd.AppendEncodedRows(2 * t, {}, {}, nullptr), OptionsError);
}

// Misuse is an OptionsError naming the file; a writer dropped before Finish
// (an error upstream) leaves no file behind, neither the target nor its
// temporary, and an existing target is untouched.
TEST(GeoTiffTest, StreamWriterRejectsMisuseAndLeavesNoPartialFile) {
  const std::string dir = testing::MakeTempDir("geotiff");
  const std::string path = dir + "/ortho.tif";
  const std::vector<uint8_t> rgba = TestRgba(64, 40, 4);
  EXPECT_THROW(GeoTiffStreamWriter(path, 64, 40, 2, kGeo), OptionsError);
  EXPECT_THROW(GeoTiffStreamWriter(path, 0, 40, 4, kGeo), OptionsError);
  EXPECT_THROW(GeoTiffStreamWriter(path, 64, 40, 4, GeoTransform{0, 0, 0, 1}), OptionsError);
  EXPECT_THROW(GeoTiffStreamWriter(path, 64, 40, 4, kGeo, {}, -1), OptionsError);
  {
    std::ofstream(path) << "old";
    GeoTiffStreamWriter w(path, 64, 40, 4, kGeo);
    w.AppendRows(rgba.data(), 30);
    try {
      w.AppendRows(rgba.data(), 11);
      ADD_FAILURE() << "rows past the height accepted";
    } catch (const OptionsError& e) {
      EXPECT_THAT(e.what(), HasSubstr(path));
      EXPECT_THAT(e.what(), HasSubstr("exceed the height 40"));
    }
    EXPECT_THROW(w.Finish(), OptionsError);  // 30 of 40 rows
  }
  EXPECT_EQ(std::filesystem::directory_iterator(dir)->path().filename(), "ortho.tif");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), std::filesystem::directory_iterator()),
            1);
  EXPECT_EQ(FileBytes(path).size(), 3u);  // the old file, untouched
  GeoTiffStreamWriter w(path, 64, 40, 4, kGeo);
  w.AppendRows(rgba.data(), 40);
  w.Finish();
  EXPECT_THROW(w.AppendRows(rgba.data(), 1), OptionsError);
  EXPECT_TRUE(ReadGeoTiff(path).uint8_pixels == rgba);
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
