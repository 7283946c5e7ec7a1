#include "orthofuse/io/geotiff.h"

#include <geotiff.h>
#include <geotiffio.h>
#include <geovalues.h>
#include <tiffio.h>
#include <xtiffio.h>
#include <libdeflate.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>

#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"

namespace orthofuse {
namespace io {
namespace {

// ---------------------------------------------------------------------------
// Tag registration: libgeotiff registers the GeoTIFF tags through libtiff's
// tag extender chain (XTIFFInitialize); we chain GDAL_NODATA after it, once.

TIFFExtendProc g_parent_extender = nullptr;

void GdalTagExtender(TIFF* tif) {
  static const TIFFFieldInfo kFields[] = {
      {TIFFTAG_GDAL_NODATA, -1, -1, TIFF_ASCII, FIELD_CUSTOM, 1, 0, const_cast<char*>("GDALNoDataValue")},
  };
  TIFFMergeFieldInfo(tif, kFields, sizeof(kFields) / sizeof(kFields[0]));
  if (g_parent_extender) g_parent_extender(tif);
}

void RegisterTags() {
  static std::once_flag once;
  std::call_once(once, [] {
    XTIFFInitialize();
    g_parent_extender = TIFFSetTagExtender(GdalTagExtender);
  });
}

struct TiffCloser {
  void operator()(TIFF* tif) const { TIFFClose(tif); }
};
using TiffPtr = std::unique_ptr<TIFF, TiffCloser>;

struct GtifFreer {
  void operator()(GTIF* g) const { GTIFFree(g); }
};
using GtifPtr = std::unique_ptr<GTIF, GtifFreer>;

size_t SampleBytes(SampleType type) { return type == SampleType::kFloat32 ? 4 : 1; }

// Shortest decimal text that reads back as the same double (GDAL parses it with strtod).
std::string NodataText(double v) {
  if (std::isnan(v)) return "nan";
  char buf[64];
  for (int precision = 6; precision <= 17; ++precision) {
    std::snprintf(buf, sizeof(buf), "%.*g", precision, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

// One level of the image pyramid, owning its pixels (level 0 may alias the caller's).
struct Level {
  int width = 0, height = 0;
  std::vector<uint8_t> storage;  // empty for level 0
  const uint8_t* pixels = nullptr;
};

// 2x2 mean of `src`. float32: NaN and `nodata` samples are skipped (all
// skipped -> nodata, or NaN when there is none); uint8 with alpha (4 bands):
// colour averaged over pixels with alpha > 0, alpha averaged.
Level Downsample(const Level& src, const RasterView& r, std::optional<double> nodata) {
  Level dst;
  dst.width = (src.width + 1) / 2;
  dst.height = (src.height + 1) / 2;
  const int bands = r.bands;
  dst.storage.resize(static_cast<size_t>(dst.width) * dst.height * bands * SampleBytes(r.type));
  dst.pixels = dst.storage.data();
#pragma omp parallel for schedule(static)
  for (int y = 0; y < dst.height; ++y) {
    for (int x = 0; x < dst.width; ++x) {
      const int x1 = std::min(2 * x + 1, src.width - 1), y1 = std::min(2 * y + 1, src.height - 1);
      const size_t out = (static_cast<size_t>(y) * dst.width + x) * bands;
      if (r.type == SampleType::kFloat32) {
        const float* in = reinterpret_cast<const float*>(src.pixels);
        float* o = reinterpret_cast<float*>(dst.storage.data());
        for (int b = 0; b < bands; ++b) {
          double sum = 0;
          int n = 0;
          for (int yy = 2 * y; yy <= y1; ++yy) {
            for (int xx = 2 * x; xx <= x1; ++xx) {
              const float v = in[(static_cast<size_t>(yy) * src.width + xx) * bands + b];
              if (std::isnan(v) || (nodata && v == static_cast<float>(*nodata))) continue;
              sum += v;
              ++n;
            }
          }
          o[out + b] = n > 0
                           ? static_cast<float>(sum / n)
                           : (nodata ? static_cast<float>(*nodata) : std::numeric_limits<float>::quiet_NaN());
        }
      } else {
        const uint8_t* in = src.pixels;
        uint8_t* o = dst.storage.data();
        const bool alpha = bands == 4;
        int sum[4] = {0, 0, 0, 0};
        int n_all = 0, n_opaque = 0;
        for (int yy = 2 * y; yy <= y1; ++yy) {
          for (int xx = 2 * x; xx <= x1; ++xx) {
            const uint8_t* p = in + (static_cast<size_t>(yy) * src.width + xx) * bands;
            ++n_all;
            if (alpha) {
              sum[3] += p[3];
              if (p[3] == 0) continue;
            }
            ++n_opaque;
            for (int b = 0; b < (alpha ? 3 : bands); ++b) sum[b] += p[b];
          }
        }
        for (int b = 0; b < (alpha ? 3 : bands); ++b) {
          o[out + b] = n_opaque > 0 ? static_cast<uint8_t>((sum[b] + n_opaque / 2) / n_opaque) : 0;
        }
        if (alpha) o[out + 3] = static_cast<uint8_t>((sum[3] + n_all / 2) / n_all);
      }
    }
  }
  return dst;
}

// Writes one IFD (full image or overview) of tiles.
void WriteLevel(TIFF* tif, const Level& level, const RasterView& r, std::optional<double> nodata,
                const GeoTiffOptions& options, bool overview) {
  const int tile = options.tile_size_px;
  const int bands = r.bands;
  if (overview) TIFFSetField(tif, TIFFTAG_SUBFILETYPE, FILETYPE_REDUCEDIMAGE);
  TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, static_cast<uint32_t>(level.width));
  TIFFSetField(tif, TIFFTAG_IMAGELENGTH, static_cast<uint32_t>(level.height));
  TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, static_cast<uint16_t>(bands));
  TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, static_cast<uint16_t>(8 * SampleBytes(r.type)));
  TIFFSetField(
      tif, TIFFTAG_SAMPLEFORMAT,
      static_cast<uint16_t>(r.type == SampleType::kFloat32 ? SAMPLEFORMAT_IEEEFP : SAMPLEFORMAT_UINT));
  TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  const bool rgb = r.type == SampleType::kUint8 && bands >= 3;
  TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, rgb ? PHOTOMETRIC_RGB : PHOTOMETRIC_MINISBLACK);
  const int extra = rgb ? bands - 3 : bands - 1;
  if (extra > 0) {
    std::vector<uint16_t> kinds(extra, EXTRASAMPLE_UNSPECIFIED);
    if (rgb && bands == 4) kinds[0] = EXTRASAMPLE_UNASSALPHA;
    TIFFSetField(tif, TIFFTAG_EXTRASAMPLES, static_cast<uint16_t>(extra), kinds.data());
  }
  TIFFSetField(tif, TIFFTAG_TILEWIDTH, static_cast<uint32_t>(tile));
  TIFFSetField(tif, TIFFTAG_TILELENGTH, static_cast<uint32_t>(tile));
  TIFFSetField(tif, TIFFTAG_COMPRESSION, COMPRESSION_ADOBE_DEFLATE);
  TIFFSetField(tif, TIFFTAG_ZIPQUALITY, options.deflate_level);
  if (options.predictor) {
    TIFFSetField(tif, TIFFTAG_PREDICTOR,
                 r.type == SampleType::kFloat32 ? PREDICTOR_FLOATINGPOINT : PREDICTOR_HORIZONTAL);
  }
  if (nodata) TIFFSetField(tif, TIFFTAG_GDAL_NODATA, NodataText(*nodata).c_str());

  const size_t sample_bytes = SampleBytes(r.type);
  const size_t pixel_bytes = sample_bytes * bands;
  std::vector<uint8_t> buffer(static_cast<size_t>(tile) * tile * pixel_bytes);
  // Padding beyond the image edge: nodata for float rasters, 0 otherwise.
  std::vector<uint8_t> pad(pixel_bytes, 0);
  if (r.type == SampleType::kFloat32 && nodata) {
    const float v = static_cast<float>(*nodata);
    for (int b = 0; b < bands; ++b) std::memcpy(pad.data() + b * 4, &v, 4);
  }
  const bool replace_nan = r.type == SampleType::kFloat32 && nodata.has_value();
  const float nan_replacement = replace_nan ? static_cast<float>(*nodata) : 0.0f;
  // The tile of (tx, ty) into `out` (tile x tile pixels, padded beyond the edge).
  auto fill_tile = [&](int tx, int ty, uint8_t* out) {
      for (int y = 0; y < tile; ++y) {
        uint8_t* row_out = out + static_cast<size_t>(y) * tile * pixel_bytes;
        const int src_y = ty + y;
        const int n_in = src_y < level.height ? std::min(tile, level.width - tx) : 0;
        if (n_in > 0) {
          const uint8_t* row_in =
              level.pixels + (static_cast<size_t>(src_y) * level.width + tx) * pixel_bytes;
          std::memcpy(row_out, row_in, n_in * pixel_bytes);
          if (replace_nan) {
            float* f = reinterpret_cast<float*>(row_out);
            for (size_t i = 0; i < static_cast<size_t>(n_in) * bands; ++i) {
              if (std::isnan(f[i])) f[i] = nan_replacement;
            }
          }
        }
        for (int x = n_in; x < tile; ++x) std::memcpy(row_out + x * pixel_bytes, pad.data(), pixel_bytes);
      }
  };
  const int tiles_x = (level.width + tile - 1) / tile, tiles_y = (level.height + tile - 1) / tile;
  const int num_tiles = tiles_x * tiles_y;

  if (r.type == SampleType::kUint8) {
    // 8-bit rasters (the orthophoto: the big ones): tiles are filled,
    // predicted and deflated on all threads, in batches (bounded memory), and
    // written in order as raw tiles; the bytes are what libtiff's own codec
    // would store (zlib stream, horizontal differencing per tile row).
    const int threads = std::max(1, omp_get_max_threads());
    const int batch = 16 * threads;
    const size_t raw_bytes = buffer.size();
    std::vector<std::vector<uint8_t>> encoded(batch);
    std::vector<size_t> encoded_bytes(batch, 0);
    // An orthophoto's bounding grid is mostly empty (alpha 0): tiles whose
    // pixels are all zero share one encoding, made once.
    auto all_zero = [&](int tx, int ty) {
      const int n_in = std::min(tile, level.width - tx);
      const size_t bytes = static_cast<size_t>(n_in) * pixel_bytes;
      for (int y = ty; y < std::min(level.height, ty + tile); ++y) {
        const uint8_t* row = level.pixels + (static_cast<size_t>(y) * level.width + tx) * pixel_bytes;
        if (row[0] != 0 || std::memcmp(row, row + 1, bytes - 1) != 0) return false;
      }
      return true;
    };
    std::vector<uint8_t> zero_tile;
    {
      std::vector<uint8_t> zeros(raw_bytes, 0);
      libdeflate_compressor* c = libdeflate_alloc_compressor(options.deflate_level);
      if (!c) throw std::runtime_error("cannot allocate a deflate compressor");
      zero_tile.resize(libdeflate_zlib_compress_bound(c, raw_bytes));
      zero_tile.resize(libdeflate_zlib_compress(c, zeros.data(), raw_bytes, zero_tile.data(), zero_tile.size()));
      libdeflate_free_compressor(c);
      if (zero_tile.empty()) throw std::runtime_error("cannot compress a tile");
    }
    for (int first = 0; first < num_tiles; first += batch) {
      const int count = std::min(batch, num_tiles - first);
      int failed = 0;
#pragma omp parallel num_threads(threads) reduction(+ : failed)
      {
        std::vector<uint8_t> work(raw_bytes);
        libdeflate_compressor* c = libdeflate_alloc_compressor(options.deflate_level);
        if (!c) {
          ++failed;
        } else {
#pragma omp for schedule(dynamic, 1)
          for (int k = 0; k < count; ++k) {
            const int t = first + k;
            if (all_zero((t % tiles_x) * tile, (t / tiles_x) * tile)) {
              encoded_bytes[k] = 0;  // zero_tile
              continue;
            }
            fill_tile((t % tiles_x) * tile, (t / tiles_x) * tile, work.data());
            if (options.predictor) {
              const size_t row_bytes = static_cast<size_t>(tile) * pixel_bytes;
              for (int y = 0; y < tile; ++y) {
                uint8_t* row = work.data() + y * row_bytes;
                for (size_t i = row_bytes - 1; i >= pixel_bytes; --i) row[i] -= row[i - pixel_bytes];
              }
            }
            std::vector<uint8_t>& e = encoded[k];
            e.resize(libdeflate_zlib_compress_bound(c, raw_bytes));
            encoded_bytes[k] = libdeflate_zlib_compress(c, work.data(), raw_bytes, e.data(), e.size());
            if (encoded_bytes[k] == 0) ++failed;  // cannot happen with the bound
          }
          libdeflate_free_compressor(c);
        }
      }
      if (failed) throw std::runtime_error("cannot compress a tile");
      for (int k = 0; k < count; ++k) {
        const bool zero = encoded_bytes[k] == 0;
        uint8_t* data = zero ? zero_tile.data() : encoded[k].data();
        const size_t bytes = zero ? zero_tile.size() : encoded_bytes[k];
        if (TIFFWriteRawTile(tif, first + k, data, static_cast<tmsize_t>(bytes)) < 0) {
          throw std::runtime_error("cannot write a tile");
        }
      }
    }
    return;
  }
  for (int t = 0; t < num_tiles; ++t) {
    const int tx = (t % tiles_x) * tile, ty = (t / tiles_x) * tile;
    fill_tile(tx, ty, buffer.data());
    const ttile_t index = TIFFComputeTile(tif, tx, ty, 0, 0);
    if (TIFFWriteEncodedTile(tif, index, buffer.data(), static_cast<tmsize_t>(buffer.size())) < 0) {
      throw std::runtime_error("cannot write a tile");
    }
  }
}

void SetGeoreferencing(TIFF* tif, const GeoTransform& geo) {
  const double scale[3] = {geo.pixel_size_m, geo.pixel_size_m, 0.0};
  TIFFSetField(tif, TIFFTAG_GEOPIXELSCALE, 3, scale);
  const double tiepoint[6] = {0.0, 0.0, 0.0, geo.x_min_m, geo.y_max_m, 0.0};
  TIFFSetField(tif, TIFFTAG_GEOTIEPOINTS, 6, tiepoint);
  GtifPtr gtif(GTIFNew(tif));
  if (!gtif) throw std::runtime_error("libgeotiff: cannot create the GeoTIFF key directory");
  GTIFKeySet(gtif.get(), GTModelTypeGeoKey, TYPE_SHORT, 1, ModelTypeProjected);
  GTIFKeySet(gtif.get(), GTRasterTypeGeoKey, TYPE_SHORT, 1, RasterPixelIsArea);
  GTIFKeySet(gtif.get(), ProjectedCSTypeGeoKey, TYPE_SHORT, 1, geo.epsg);
  GTIFKeySet(gtif.get(), ProjLinearUnitsGeoKey, TYPE_SHORT, 1, Linear_Meter);
  if (!GTIFWriteKeys(gtif.get())) throw std::runtime_error("libgeotiff: cannot write the GeoTIFF keys");
}

int NumOverviewLevels(const RasterView& r, const GeoTiffOptions& options) {
  if (options.overview_levels >= 0) return options.overview_levels;
  int n = 0;
  for (int w = r.width, h = r.height; w > options.tile_size_px || h > options.tile_size_px; ++n) {
    w = (w + 1) / 2;
    h = (h + 1) / 2;
  }
  return n;
}

}  // namespace

std::string RasterView::Validate() const {
  if (width <= 0 || height <= 0) return "raster size must be positive";
  if (!pixels) return "raster has no pixels";
  if (type == SampleType::kFloat32 && bands < 1) return "float32 raster needs at least one band";
  if (type == SampleType::kUint8 && bands != 1 && bands != 3 && bands != 4) {
    return "uint8 raster must have 1 (grey), 3 (RGB) or 4 (RGBA) bands";
  }
  return "";
}

std::string GeoTiffOptions::Validate() const {
  if (tile_size_px < 16 || tile_size_px > 4096 || tile_size_px % 16 != 0) {
    return "tile_size_px must be a multiple of 16 in [16, 4096]";
  }
  if (deflate_level < 1 || deflate_level > 9) return "deflate_level must be in [1, 9]";
  if (overview_levels < -1 || overview_levels > 20) return "overview_levels must be in [-1, 20]";
  return "";
}

void WriteGeoTiff(const std::string& path, const RasterView& raster, const GeoTransform& geo,
                  std::optional<double> nodata, const GeoTiffOptions& options) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("GeoTiffOptions: " + e);
  if (std::string e = raster.Validate(); !e.empty()) throw OptionsError("WriteGeoTiff(" + path + "): " + e);
  if (geo.epsg <= 0 || geo.epsg > 32767) throw OptionsError("WriteGeoTiff(" + path + "): invalid EPSG code");
  if (!(geo.pixel_size_m > 0) || !std::isfinite(geo.x_min_m) || !std::isfinite(geo.y_max_m)) {
    throw OptionsError("WriteGeoTiff(" + path + "): geotransform must be finite with a positive pixel size");
  }
  if (nodata && raster.type == SampleType::kUint8) {
    throw OptionsError("WriteGeoTiff(" + path +
                       "): uint8 rasters mark no data with an alpha band, not nodata");
  }
  RegisterTags();

  // Pyramid: level 0 aliases the caller's pixels.
  std::vector<Level> levels(1);
  levels[0].width = raster.width;
  levels[0].height = raster.height;
  levels[0].pixels = static_cast<const uint8_t*>(raster.pixels);
  const int num_overviews = NumOverviewLevels(raster, options);
  for (int i = 0; i < num_overviews && (levels.back().width > 1 || levels.back().height > 1); ++i) {
    levels.push_back(Downsample(levels.back(), raster, nodata));
  }

  WriteFileAtomically(path, [&](const std::string& tmp) {
    // BigTIFF ("w8") only when the classic 4 GiB offset limit could be reached.
    const double bytes =
        static_cast<double>(raster.width) * raster.height * raster.bands * SampleBytes(raster.type);
    TiffPtr tif(TIFFOpen(tmp.c_str(), bytes > 3.5e9 ? "w8" : "w"));
    if (!tif) throw std::runtime_error("cannot create " + tmp);
    for (size_t i = 0; i < levels.size(); ++i) {
      WriteLevel(tif.get(), levels[i], raster, nodata, options, i > 0);
      if (i == 0) SetGeoreferencing(tif.get(), geo);
      if (!TIFFWriteDirectory(tif.get())) throw std::runtime_error("cannot write a TIFF directory to " + tmp);
    }
    TIFF* raw = tif.release();
    TIFFClose(raw);
  });
}

GeoTiffRaster ReadGeoTiff(const std::string& path, int min_side_px) {
  RegisterTags();
  auto fail = [&](const std::string& problem) -> InputError { return InputError(path, 0, problem); };
  TiffPtr tif(TIFFOpen(path.c_str(), "r"));
  if (!tif) throw fail("cannot open as a TIFF file");
  TIFF* t = tif.get();

  uint32_t width = 0, height = 0;
  uint16_t spp = 1, bps = 0, format = SAMPLEFORMAT_UINT, planar = PLANARCONFIG_CONTIG;
  TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &width);
  TIFFGetField(t, TIFFTAG_IMAGELENGTH, &height);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &spp);
  TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &bps);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &format);
  TIFFGetFieldDefaulted(t, TIFFTAG_PLANARCONFIG, &planar);
  if (width == 0 || height == 0) throw fail("image has no pixels");
  if (planar != PLANARCONFIG_CONTIG) throw fail("only pixel-interleaved (contiguous) images are supported");

  GeoTiffRaster out;
  out.width = static_cast<int>(width);
  out.height = static_cast<int>(height);
  out.bands = spp;
  if (format == SAMPLEFORMAT_IEEEFP && bps == 32) {
    out.type = SampleType::kFloat32;
  } else if (format == SAMPLEFORMAT_UINT && bps == 8) {
    out.type = SampleType::kUint8;
  } else {
    throw fail("unsupported sample type (" + std::to_string(bps) + " bits, format " + std::to_string(format) +
               "); only float32 and uint8 are read");
  }

  // Georeferencing.
  uint16_t count = 0;
  double* scale = nullptr;
  double* tie = nullptr;
  if (!TIFFGetField(t, TIFFTAG_GEOPIXELSCALE, &count, &scale) || count < 2) {
    throw fail("no ModelPixelScaleTag");
  }
  if (!TIFFGetField(t, TIFFTAG_GEOTIEPOINTS, &count, &tie) || count < 6) throw fail("no ModelTiepointTag");
  if (std::abs(scale[0] - scale[1]) > 1e-9 * std::abs(scale[0])) throw fail("pixels are not square");
  out.geo.pixel_size_m = scale[0];
  out.geo.x_min_m = tie[3] - tie[0] * scale[0];
  out.geo.y_max_m = tie[4] + tie[1] * scale[1];
  {
    GtifPtr gtif(GTIFNew(t));
    if (!gtif) throw fail("cannot read the GeoTIFF key directory");
    unsigned short epsg = 0, raster_type = RasterPixelIsArea;
    if (!GTIFKeyGetSHORT(gtif.get(), ProjectedCSTypeGeoKey, &epsg, 0, 1)) {
      throw fail("no ProjectedCSTypeGeoKey");
    }
    GTIFKeyGetSHORT(gtif.get(), GTRasterTypeGeoKey, &raster_type, 0, 1);
    if (raster_type == RasterPixelIsPoint) {
      // The tiepoint names the centre of the pixel: move it to the corner.
      out.geo.x_min_m -= 0.5 * scale[0];
      out.geo.y_max_m += 0.5 * scale[1];
    }
    out.geo.epsg = epsg;
  }
  char* nodata_text = nullptr;
  if (TIFFGetField(t, TIFFTAG_GDAL_NODATA, &nodata_text) && nodata_text) {
    out.nodata = std::strtod(nodata_text, nullptr);
  }

  out.full_width = out.width;
  out.full_height = out.height;
  out.full_pixel_size_m = out.geo.pixel_size_m;
  // Overview: the smallest level whose longer side is still >= min_side_px.
  int num_overviews = 0;
  {
    int chosen = 0;
    uint32_t chosen_w = width, chosen_h = height;
    for (int dir = 1; TIFFSetDirectory(t, static_cast<tdir_t>(dir)); ++dir) {
      ++num_overviews;
      uint32_t w = 0, h = 0;
      TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &w);
      TIFFGetField(t, TIFFTAG_IMAGELENGTH, &h);
      if (min_side_px > 0 && w > 0 && h > 0 && std::max(w, h) >= static_cast<uint32_t>(min_side_px) &&
          w < chosen_w) {
        chosen = dir;
        chosen_w = w;
        chosen_h = h;
      }
    }
    if (!TIFFSetDirectory(t, static_cast<tdir_t>(chosen))) throw fail("cannot re-read an image directory");
    if (chosen > 0) {
      uint16_t ospp = 0, obps = 0;
      TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &ospp);
      TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &obps);
      if (ospp != spp || obps != bps) throw fail("overview " + std::to_string(chosen) + " differs in samples");
      out.overview = chosen;
      out.geo.pixel_size_m *= static_cast<double>(width) / chosen_w;
      width = chosen_w;
      height = chosen_h;
      out.width = static_cast<int>(width);
      out.height = static_cast<int>(height);
    }
  }

  // Pixels.
  const size_t pixel_bytes = SampleBytes(out.type) * out.bands;
  std::vector<uint8_t> image(static_cast<size_t>(width) * height * pixel_bytes);
  if (TIFFIsTiled(t)) {
    uint32_t tw = 0, th = 0;
    TIFFGetField(t, TIFFTAG_TILEWIDTH, &tw);
    TIFFGetField(t, TIFFTAG_TILELENGTH, &th);
    std::vector<uint8_t> buf(TIFFTileSize(t));
    for (uint32_t ty = 0; ty < height; ty += th) {
      for (uint32_t tx = 0; tx < width; tx += tw) {
        if (TIFFReadEncodedTile(t, TIFFComputeTile(t, tx, ty, 0, 0), buf.data(), buf.size()) < 0) {
          throw fail("cannot decode tile at pixel (" + std::to_string(tx) + ", " + std::to_string(ty) + ")");
        }
        const uint32_t nx = std::min(tw, width - tx), ny = std::min(th, height - ty);
        for (uint32_t y = 0; y < ny; ++y) {
          std::memcpy(image.data() + ((static_cast<size_t>(ty) + y) * width + tx) * pixel_bytes,
                      buf.data() + static_cast<size_t>(y) * tw * pixel_bytes, nx * pixel_bytes);
        }
      }
    }
  } else {
    const tmsize_t row_bytes = TIFFScanlineSize(t);
    if (static_cast<size_t>(row_bytes) != width * pixel_bytes) throw fail("unexpected scanline size");
    for (uint32_t y = 0; y < height; ++y) {
      if (TIFFReadScanline(t, image.data() + static_cast<size_t>(y) * row_bytes, y, 0) < 0) {
        throw fail("cannot decode row " + std::to_string(y));
      }
    }
  }
  if (out.type == SampleType::kFloat32) {
    out.float_pixels.resize(static_cast<size_t>(width) * height * out.bands);
    std::memcpy(out.float_pixels.data(), image.data(), image.size());
  } else {
    out.uint8_pixels = std::move(image);
  }
  out.num_overviews = num_overviews;
  return out;
}

}  // namespace io
}  // namespace orthofuse
