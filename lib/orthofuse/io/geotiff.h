// GeoTIFF raster output (and a reader for what we write): north-up rasters in
// a projected CRS given by its EPSG code (WGS84 / UTM for every orthofuse
// output).
//
// Layout written: tiled (default 256 x 256), deflate-compressed (floating
// point predictor for float32, horizontal differencing for uint8), pixel
// interleaved, optional internal overviews (reduced-resolution IFDs after the
// full-resolution one, 2x mean each, nodata / alpha aware) as in a
// cloud-optimised GeoTIFF. Georeferencing: ModelPixelScaleTag +
// ModelTiepointTag (upper-left corner of the upper-left pixel),
// GTModelTypeGeoKey = projected, GTRasterTypeGeoKey = PixelIsArea,
// ProjectedCSTypeGeoKey = EPSG code; nodata as the GDAL_NODATA ASCII tag
// (42113) that GDAL, QGIS and rasterio read. Files are written atomically.
//
//   io::GeoTransform geo{32632, 395000.0, 4990000.0, 1.0};
//   io::RasterView r = io::RasterView::Float32(width, height, heights.data());
//   io::WriteGeoTiff("dtm.tif", r, geo, -9999.0);            // float32 DTM
//   io::WriteGeoTiff("ortho.tif", io::RasterView::Uint8(w, h, 4, rgba.data()), geo);
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace orthofuse {
namespace io {

// Position of a north-up raster with square pixels in a projected CRS.
// Pixel (col, row) covers easting [x_min_m + col * p, x_min_m + (col + 1) * p]
// and northing [y_max_m - (row + 1) * p, y_max_m - row * p] (PixelIsArea).
struct GeoTransform {
  int epsg = 0;             // projected CRS, e.g. 32632 = WGS84 / UTM zone 32N
  double x_min_m = 0;       // easting of the west edge of column 0
  double y_max_m = 0;       // northing of the north edge of row 0
  double pixel_size_m = 1;  // pixel side, m (> 0)

  // Easting / northing of the centre of pixel (col, row).
  double CenterX(double col) const { return x_min_m + (col + 0.5) * pixel_size_m; }
  double CenterY(double row) const { return y_max_m - (row + 0.5) * pixel_size_m; }
};

enum class SampleType { kFloat32, kUint8 };

// Pixels in memory: row-major, top (north) row first, bands interleaved per
// pixel (RGBARGBA...). Not owning. Band meaning:
//   float32: any number of bands, each a quantity (min-is-black);
//   uint8:   1 = grey, 3 = RGB, 4 = RGB + unassociated alpha (0 = no data).
struct RasterView {
  int width = 0;
  int height = 0;
  int bands = 1;
  SampleType type = SampleType::kFloat32;
  const void* pixels = nullptr;

  static RasterView Float32(int width, int height, const float* pixels, int bands = 1) {
    return {width, height, bands, SampleType::kFloat32, pixels};
  }
  static RasterView Uint8(int width, int height, int bands, const uint8_t* pixels) {
    return {width, height, bands, SampleType::kUint8, pixels};
  }
  // Empty if usable, else what is wrong.
  std::string Validate() const;
};

struct GeoTiffOptions {
  int tile_size_px = 256;  // tile width = height, multiple of 16
  int deflate_level = 6;   // zlib level 1 (fast) .. 9 (small)
  bool predictor = true;   // float predictor (float32) / horizontal differencing (uint8)
  // Internal overview levels, each half the previous size. 0 = none; -1 =
  // as many as needed for the smallest to fit in one tile.
  int overview_levels = 0;

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// Writes `raster` to `path` atomically. `nodata` (float32 rasters) is
// recorded in the GDAL_NODATA tag; NaN pixels are valid "no data" too and
// are written as `nodata` when it is set. Throws OptionsError for bad
// options / raster / transform, std::runtime_error when the file cannot be
// written.
void WriteGeoTiff(const std::string& path, const RasterView& raster, const GeoTransform& geo,
                  std::optional<double> nodata = std::nullopt, const GeoTiffOptions& options = {});

// One uint8 TIFF tile encoded exactly as WriteGeoTiff / GeoTiffStreamWriter
// store it (zlib stream at options.deflate_level, horizontal differencing per
// tile row when options.predictor), and decoded back: for callers that keep
// encoded tiles and hand them to GeoTiffStreamWriter::AppendEncodedRows (the
// ortho tile cache). Not thread-safe: one codec per thread.
class TiffTileCodec {
 public:
  TiffTileCodec(int bands, const GeoTiffOptions& options);
  ~TiffTileCodec();
  TiffTileCodec(const TiffTileCodec&) = delete;
  TiffTileCodec& operator=(const TiffTileCodec&) = delete;

  int tile_size_px() const { return tile_; }
  // The tile whose top-left pixel is column x0 of the first of `rows` (<=
  // tile) rows of a raster `width` px wide, `stride` bytes per row; pixels
  // past the raster's right edge or below `rows` are zero. *out = its
  // encoding, empty for an all-zero tile.
  void Encode(const uint8_t* pixels, int width, int rows, size_t stride, int x0, std::vector<uint8_t>* out);
  // An encoding (size 0 = the all-zero tile) into tile x tile pixels, `stride`
  // bytes per output row. Throws std::runtime_error on corrupt data.
  void Decode(const uint8_t* data, size_t size, uint8_t* out, size_t stride);

 private:
  int tile_, bands_;
  bool predictor_;
  void* compressor_ = nullptr;
  void* decompressor_ = nullptr;
  std::vector<uint8_t> work_, deflated_;
};

// The overviews' 2x2 mean of `rows` rows of a uint8 raster `width` px wide
// into (rows + 1) / 2 rows of (width + 1) / 2 px (strides in bytes): with
// alpha (4 bands) colour averaged over the pixels with alpha > 0, alpha
// averaged; the same bytes as the writers' overviews.
void DownsampleUint8(const uint8_t* in, size_t in_stride, int width, int rows, int bands, uint8_t* out,
                     size_t out_stride, int threads = 1);

// Streaming writer for 8-bit rasters (the orthophoto) that never holds the
// full image: rows are appended top to bottom in bands of any height; every
// completed row of tiles is compressed on all threads and written at once,
// and feeds the overview pyramid (each level keeps one row of tiles of
// pixels, its compressed tiles are held until the full-resolution IFD is
// done). Memory: ~ 2 x tile_size_px rows of the full width plus the
// compressed overviews (a third of the file at most). The file is the same
// as WriteGeoTiff's for the same pixels (same tags, IFD order, tile bytes),
// written to a temporary name and renamed by Finish(); a writer destroyed
// without Finish() removes it.
//
//   io::GeoTiffStreamWriter w("ortho.tif", width, height, 4, geo, options);
//   for (...) w.AppendRows(band.data(), band_rows);   // width * 4 bytes per row
//   w.Finish();
class GeoTiffStreamWriter {
 public:
  // bands: 1 (grey), 3 (RGB) or 4 (RGB + unassociated alpha); threads:
  // OpenMP threads compressing and downsampling (0 = all; 1 when the writer
  // runs beside other work, e.g. behind the ortho's rendering). Throws
  // OptionsError for bad options / size / transform, std::runtime_error when
  // the file cannot be created.
  GeoTiffStreamWriter(const std::string& path, int width, int height, int bands, const GeoTransform& geo,
                      const GeoTiffOptions& options = {}, int threads = 0);
  ~GeoTiffStreamWriter();
  GeoTiffStreamWriter(const GeoTiffStreamWriter&) = delete;
  GeoTiffStreamWriter& operator=(const GeoTiffStreamWriter&) = delete;

  // The next `rows` rows (row-major, width * bands bytes each). Throws
  // OptionsError past the image height or after Finish().
  void AppendRows(const uint8_t* pixels, int rows);
  // A pre-encoded encoding of one tile (TiffTileCodec); size 0 = all zero.
  struct EncodedTile {
    const uint8_t* data = nullptr;
    size_t size = 0;
  };
  // The next rows = min(2 x tile, height left) rows given as encoded tiles
  // instead of pixels (an ortho tile cache): `level0` the full-resolution
  // tiles of those rows, row-major (1 or 2 rows of tiles x tiles across);
  // `level1` the first overview's row of tiles that they make (the writer
  // would compute the same from the pixels) and `level1_pixels` its (rows +
  // 1) / 2 rows of pixels (overview width x bands bytes each), from which
  // level 2 and coarser are computed. Without overviews, level1 must be empty
  // and level1_pixels is ignored. Requires the rows appended so far to be a
  // multiple of 2 x tile (mixing with AppendRows at such boundaries is fine).
  // Throws OptionsError otherwise or on wrong counts.
  void AppendEncodedRows(int rows, const std::vector<EncodedTile>& level0,
                         const std::vector<EncodedTile>& level1, const uint8_t* level1_pixels);
  int num_overview_levels() const;

  // Writes the overviews and moves the file into place. Throws OptionsError
  // when fewer than `height` rows were appended.
  void Finish();

  int rows_appended() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A raster read back from a GeoTIFF (full resolution only).
struct GeoTiffRaster {
  int width = 0;
  int height = 0;
  int bands = 0;
  SampleType type = SampleType::kFloat32;
  GeoTransform geo;
  std::optional<double> nodata;
  int num_overviews = 0;                // reduced-resolution IFDs found after the first
  int overview = 0;                     // which was read: 0 = the full image, k = the k-th overview
  int full_width = 0, full_height = 0;  // size of the full image (= width, height when overview == 0)
  double full_pixel_size_m = 0;         // pixel size of the full image
  std::vector<float> float_pixels;      // type == kFloat32, width * height * bands
  std::vector<uint8_t> uint8_pixels;    // type == kUint8

  float FloatAt(int col, int row, int band = 0) const {
    return float_pixels[(static_cast<size_t>(row) * width + col) * bands + band];
  }
};

// Reads a north-up projected GeoTIFF of the kind WriteGeoTiff writes (tiled
// or stripped, float32 or uint8, pixel interleaved, ModelPixelScale +
// ModelTiepoint georeferencing with an EPSG ProjectedCSTypeGeoKey). Throws
// InputError(path, 0, problem) for anything else.
// min_side_px > 0: reads the smallest internal overview whose longer side is
// still >= min_side_px (the full image when none is), with the
// geotransform's pixel size scaled to it (thumbnails of big orthophotos
// without decoding them whole).
GeoTiffRaster ReadGeoTiff(const std::string& path, int min_side_px = 0);

}  // namespace io
}  // namespace orthofuse
