#include "orthofuse/io/geotiff.h"

#include <geotiff.h>
#include <geotiffio.h>
#include <geovalues.h>
#include <libdeflate.h>
#include <omp.h>
#include <sys/mman.h>
#include <tiffio.h>
#include <unistd.h>
#include <xtiffio.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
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

// Shortest decimal text that reads back as the same double (GDAL parses it with
// strtod).
std::string NodataText(double v) {
  if (std::isnan(v)) return "nan";
  char buf[64];
  for (int precision = 6; precision <= 17; ++precision) {
    std::snprintf(buf, sizeof(buf), "%.*g", precision, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

// One level of the image pyramid, owning its pixels (level 0 may alias the
// caller's).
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

// The tags of one IFD (full image or overview) of tiles.
void SetLevelTags(TIFF* tif, int width, int height, const RasterView& r, std::optional<double> nodata,
                  const GeoTiffOptions& options, bool overview) {
  const int tile = options.tile_size_px;
  const int bands = r.bands;
  if (overview) TIFFSetField(tif, TIFFTAG_SUBFILETYPE, FILETYPE_REDUCEDIMAGE);
  TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, static_cast<uint32_t>(width));
  TIFFSetField(tif, TIFFTAG_IMAGELENGTH, static_cast<uint32_t>(height));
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
}

// Writes one IFD (full image or overview) of tiles: float32 rasters (the
// uint8 ones go through GeoTiffStreamWriter).
void WriteLevel(TIFF* tif, const Level& level, const RasterView& r, std::optional<double> nodata,
                const GeoTiffOptions& options, bool overview) {
  SetLevelTags(tif, level.width, level.height, r, nodata, options, overview);
  const int tile = options.tile_size_px;
  const int bands = r.bands;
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
  // The tile of (tx, ty) into `out` (tile x tile pixels, padded beyond the
  // edge).
  auto fill_tile = [&](int tx, int ty, uint8_t* out) {
    for (int y = 0; y < tile; ++y) {
      uint8_t* row_out = out + static_cast<size_t>(y) * tile * pixel_bytes;
      const int src_y = ty + y;
      const int n_in = src_y < level.height ? std::min(tile, level.width - tx) : 0;
      if (n_in > 0) {
        const uint8_t* row_in = level.pixels + (static_cast<size_t>(src_y) * level.width + tx) * pixel_bytes;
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

  for (int t = 0; t < num_tiles; ++t) {
    const int tx = (t % tiles_x) * tile, ty = (t / tiles_x) * tile;
    fill_tile(tx, ty, buffer.data());
    const ttile_t index = TIFFComputeTile(tif, tx, ty, 0, 0);
    if (TIFFWriteEncodedTile(tif, index, buffer.data(), static_cast<tmsize_t>(buffer.size())) < 0) {
      throw std::runtime_error("cannot write a tile");
    }
  }
}

// 2x2 mean of `rows` rows of a uint8 raster into (rows + 1) / 2 rows of
// (width + 1) / 2 (the last row / column pairs with itself), as Downsample:
// with alpha (4 bands) colour averaged over pixels with alpha > 0, alpha
// averaged. Chunks of an even number of rows give the whole-image result.
void DownsampleUint8Strided(const uint8_t* in, size_t in_stride, int width, int rows, int bands, uint8_t* out,
                            size_t out_stride, int threads) {
  const int out_w = (width + 1) / 2, out_h = (rows + 1) / 2;
  const bool alpha = bands == 4;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int y = 0; y < out_h; ++y) {
    const int y1 = std::min(2 * y + 1, rows - 1);
    for (int x = 0; x < out_w; ++x) {
      const int x1 = std::min(2 * x + 1, width - 1);
      if (alpha && x1 == 2 * x + 1 && y1 == 2 * y + 1) {
        // A full RGBA 2x2 block all empty (most of an orthophoto's grid) or
        // all opaque: the general loop's result, the short way.
        const uint8_t* p = in + static_cast<size_t>(2 * y) * in_stride + static_cast<size_t>(2 * x) * 4;
        const uint8_t* q = p + in_stride;
        uint8_t* o = out + static_cast<size_t>(y) * out_stride + static_cast<size_t>(x) * 4;
        const int a = p[3] + p[7] + q[3] + q[7];
        if (a == 0) {
          std::memset(o, 0, 4);
          continue;
        }
        if (a == 4 * 255) {
          for (int b = 0; b < 3; ++b)
            o[b] = static_cast<uint8_t>((p[b] + p[4 + b] + q[b] + q[4 + b] + 2) / 4);
          o[3] = 255;
          continue;
        }
      }
      int sum[4] = {0, 0, 0, 0};
      int n_all = 0, n_opaque = 0;
      for (int yy = 2 * y; yy <= y1; ++yy) {
        for (int xx = 2 * x; xx <= x1; ++xx) {
          const uint8_t* p = in + static_cast<size_t>(yy) * in_stride + static_cast<size_t>(xx) * bands;
          ++n_all;
          if (alpha) {
            sum[3] += p[3];
            if (p[3] == 0) continue;
          }
          ++n_opaque;
          for (int b = 0; b < (alpha ? 3 : bands); ++b) sum[b] += p[b];
        }
      }
      uint8_t* o = out + static_cast<size_t>(y) * out_stride + static_cast<size_t>(x) * bands;
      for (int b = 0; b < (alpha ? 3 : bands); ++b) {
        o[b] = n_opaque > 0 ? static_cast<uint8_t>((sum[b] + n_opaque / 2) / n_opaque) : 0;
      }
      if (alpha) o[3] = static_cast<uint8_t>((sum[3] + n_all / 2) / n_all);
    }
  }
}

void DownsampleUint8Rows(const uint8_t* in, int width, int rows, int bands, uint8_t* out, int threads) {
  DownsampleUint8Strided(in, static_cast<size_t>(width) * bands, width, rows, bands, out,
                         static_cast<size_t>((width + 1) / 2) * bands, threads);
}

// 2 MB aligned anonymous memory with huge pages requested (size rounded up
// to 2 MB): a few page faults for a large buffer instead of one per 4 KB.
void* MapHuge(size_t bytes) {
  constexpr size_t kHuge = size_t{2} << 20;
  const size_t size = (bytes + kHuge - 1) / kHuge * kHuge;
  void* raw = mmap(nullptr, size + kHuge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) throw std::bad_alloc();
  const uintptr_t begin = reinterpret_cast<uintptr_t>(raw);
  const uintptr_t aligned = (begin + kHuge - 1) / kHuge * kHuge;
  if (aligned > begin) munmap(raw, aligned - begin);
  const uintptr_t end = begin + size + kHuge;
  if (end > aligned + size) munmap(reinterpret_cast<void*>(aligned + size), end - (aligned + size));
#ifdef MADV_HUGEPAGE
  madvise(reinterpret_cast<void*>(aligned), size, MADV_HUGEPAGE);  // a hint
#endif
  return reinterpret_cast<void*>(aligned);
}
void UnmapHuge(void* p, size_t bytes) {
  constexpr size_t kHuge = size_t{2} << 20;
  if (p) munmap(p, (bytes + kHuge - 1) / kHuge * kHuge);
}

// std::vector allocator on MapHuge, for the streaming writer's row buffers.
template <typename T>
struct HugeAllocator {
  using value_type = T;
  HugeAllocator() = default;
  template <typename U>
  HugeAllocator(const HugeAllocator<U>&) {}
  // Below 1 MB (the small overview levels) plain operator new: a huge page
  // would be 2 MB of memory for a few KB.
  static constexpr size_t kMinHugeBytes = size_t{1} << 20;
  T* allocate(size_t n) {
    if (n * sizeof(T) < kMinHugeBytes) return static_cast<T*>(::operator new(n * sizeof(T)));
    return static_cast<T*>(MapHuge(n * sizeof(T)));
  }
  void deallocate(T* p, size_t n) {
    if (n * sizeof(T) < kMinHugeBytes) {
      ::operator delete(p);
    } else {
      UnmapHuge(p, n * sizeof(T));
    }
  }
  template <typename U>
  bool operator==(const HugeAllocator<U>&) const {
    return true;
  }
  template <typename U>
  bool operator!=(const HugeAllocator<U>&) const {
    return false;
  }
};
using HugeBytes = std::vector<uint8_t, HugeAllocator<uint8_t>>;

// Append-only store of the overview tiles' encodings, held until Finish:
// blocks of anonymous memory, 2 MB aligned with huge pages requested, so the
// ~15 MB of a large ortho's overviews are a few page faults instead of one
// per 4 KB of fresh vector (first touch is what costs on virtual machines).
class ByteArena {
 public:
  ByteArena() = default;
  ByteArena(const ByteArena&) = delete;
  ByteArena& operator=(const ByteArena&) = delete;
  ~ByteArena() {
    for (const Block& b : blocks_) UnmapHuge(b.base, b.size);
  }
  // A stable copy of bytes [p, p + n).
  const uint8_t* Add(const uint8_t* p, size_t n) {
    if (n == 0) return nullptr;
    if (blocks_.empty() || blocks_.back().size - blocks_.back().used < n) NewBlock(n);
    Block& b = blocks_.back();
    uint8_t* out = b.base + b.used;
    std::memcpy(out, p, n);
    b.used += n;
    return out;
  }

 private:
  struct Block {
    uint8_t* base;
    size_t size, used;
  };
  static constexpr size_t kHuge = size_t{2} << 20;
  void NewBlock(size_t at_least) {
    const size_t size = std::max<size_t>(8 * kHuge, (at_least + kHuge - 1) / kHuge * kHuge);
    blocks_.push_back({static_cast<uint8_t*>(MapHuge(size)), size, 0});
  }
  std::vector<Block> blocks_;
};

// Encodes the tile at column tx of `rows` rows (stride bytes apart) of a
// uint8 raster `width` px wide: horizontal differencing (predictor) then a
// zlib stream; *out empty for an all-zero tile. `work`: tile^2 * pb bytes,
// `deflated`: compress_bound bytes (scratch).
bool EncodeUint8Tile(const uint8_t* pixels, int width, int rows, size_t stride, int tx, int tile,
                     size_t pixel_bytes, bool predictor, libdeflate_compressor* c, uint8_t* work,
                     std::vector<uint8_t>* deflated, std::vector<uint8_t>* out) {
  const size_t raw_bytes = static_cast<size_t>(tile) * tile * pixel_bytes;
  const int n_in = std::min(tile, width - tx);
  const size_t in_bytes = static_cast<size_t>(n_in) * pixel_bytes;
  bool zero = true;
  for (int y = 0; y < rows && zero; ++y) {
    const uint8_t* row = pixels + static_cast<size_t>(y) * stride + static_cast<size_t>(tx) * pixel_bytes;
    zero = row[0] == 0 && std::memcmp(row, row + 1, in_bytes - 1) == 0;
  }
  if (zero) {
    out->clear();
    return true;
  }
  const size_t row_bytes = static_cast<size_t>(tile) * pixel_bytes;
  const size_t pb = pixel_bytes;
  for (int y = 0; y < tile; ++y) {
    uint8_t* __restrict row_out = work + y * row_bytes;
    const size_t copied = y < rows ? in_bytes : 0;  // >= pb when not 0; the rest of the row is zero
    const uint8_t* __restrict in = pixels + static_cast<size_t>(y) * stride + static_cast<size_t>(tx) * pb;
    if (!predictor || copied == 0) {
      if (copied) std::memcpy(row_out, in, copied);
      std::memset(row_out + copied, 0, row_bytes - copied);
      continue;
    }
    // Horizontal differencing straight from the input (a forward loop over
    // two arrays, vectorised): out[i] = in[i] - in[i - pb], the padding
    // taken as zero.
    for (size_t i = 0; i < pb; ++i) row_out[i] = in[i];
    for (size_t i = pb; i < copied; ++i) row_out[i] = static_cast<uint8_t>(in[i] - in[i - pb]);
    std::memset(row_out + copied, 0, row_bytes - copied);
    for (size_t i = copied; i < std::min(copied + pb, row_bytes); ++i)
      row_out[i] = static_cast<uint8_t>(-in[i - pb]);
  }
  // Compressed into the thread's scratch, then copied at its size: a
  // compress_bound-sized output per tile would zero-fill ~256 KB of fresh
  // memory per tile and keep it (the overview tiles are held until Finish).
  const size_t bytes = libdeflate_zlib_compress(c, work, raw_bytes, deflated->data(), deflated->size());
  // Room for any tile at once (reserved, not touched): the caller's
  // vectors are reused row after row and never reallocate.
  if (out->capacity() < deflated->size()) out->reserve(deflated->size());
  out->assign(deflated->begin(), deflated->begin() + bytes);
  return bytes > 0;
}

// Deflate encoding of the uint8 tiles of one row of tiles, on all threads:
// the bytes libtiff's own codec would store (zlib stream, horizontal
// differencing per tile row). An orthophoto's bounding grid is mostly empty
// (alpha 0): all-zero tiles are reported as such and share one encoding.
class TileRowEncoder {
 public:
  TileRowEncoder(int tile, int bands, const GeoTiffOptions& options, int threads)
      : tile_(tile),
        pixel_bytes_(bands),
        predictor_(options.predictor),
        raw_bytes_(static_cast<size_t>(tile) * tile * bands),
        threads_(threads > 0 ? threads : std::max(1, omp_get_max_threads())) {
    for (int t = 0; t < threads_; ++t) {
      libdeflate_compressor* c = libdeflate_alloc_compressor(options.deflate_level);
      if (!c) throw std::runtime_error("cannot allocate a deflate compressor");
      compressors_.push_back(c);
      work_.emplace_back(raw_bytes_);
      deflated_.emplace_back(libdeflate_zlib_compress_bound(c, raw_bytes_));
    }
    std::vector<uint8_t> zeros(raw_bytes_, 0);
    zero_tile_.resize(libdeflate_zlib_compress_bound(compressors_[0], raw_bytes_));
    zero_tile_.resize(libdeflate_zlib_compress(compressors_[0], zeros.data(), raw_bytes_, zero_tile_.data(),
                                               zero_tile_.size()));
    if (zero_tile_.empty()) throw std::runtime_error("cannot compress a tile");
  }
  ~TileRowEncoder() {
    for (libdeflate_compressor* c : compressors_) libdeflate_free_compressor(c);
  }
  TileRowEncoder(const TileRowEncoder&) = delete;
  TileRowEncoder& operator=(const TileRowEncoder&) = delete;

  const std::vector<uint8_t>& zero_tile() const { return zero_tile_; }

  // Tiles of `rows` (<= tile) rows of `width` px; (*out)[k] = tile k's
  // encoding, empty for an all-zero tile.
  void Encode(const uint8_t* pixels, int width, int rows, std::vector<std::vector<uint8_t>>* out) {
    const int tiles_x = (width + tile_ - 1) / tile_;
    out->resize(tiles_x);
    int failed = 0;
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads_) reduction(+ : failed)
    for (int k = 0; k < tiles_x; ++k) {
      const int t = omp_get_thread_num();
      if (!EncodeTile(pixels, width, rows, k * tile_, compressors_[t], work_[t].data(), &deflated_[t],
                      &(*out)[k])) {
        ++failed;
      }
    }
    if (failed) throw std::runtime_error("cannot compress a tile");
  }

 private:
  bool EncodeTile(const uint8_t* pixels, int width, int rows, int tx, libdeflate_compressor* c, uint8_t* work,
                  std::vector<uint8_t>* deflated, std::vector<uint8_t>* out) const {
    return EncodeUint8Tile(pixels, width, rows, static_cast<size_t>(width) * pixel_bytes_, tx, tile_,
                           pixel_bytes_, predictor_, c, work, deflated, out);
  }

  int tile_;
  size_t pixel_bytes_;
  bool predictor_;
  size_t raw_bytes_;
  int threads_;
  std::vector<libdeflate_compressor*> compressors_;
  std::vector<std::vector<uint8_t>> work_;      // per thread: the tile's rows, predicted
  std::vector<std::vector<uint8_t>> deflated_;  // per thread: compress_bound bytes of output
  std::vector<uint8_t> zero_tile_;
};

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

int NumOverviewLevels(int width, int height, const GeoTiffOptions& options) {
  if (options.overview_levels >= 0) return options.overview_levels;
  int n = 0;
  for (int w = width, h = height; w > options.tile_size_px || h > options.tile_size_px; ++n) {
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
  if (raster.type == SampleType::kUint8) {
    GeoTiffStreamWriter writer(path, raster.width, raster.height, raster.bands, geo, options);
    writer.AppendRows(static_cast<const uint8_t*>(raster.pixels), raster.height);
    writer.Finish();
    return;
  }
  RegisterTags();

  // Pyramid (float32): level 0 aliases the caller's pixels.
  std::vector<Level> levels(1);
  levels[0].width = raster.width;
  levels[0].height = raster.height;
  levels[0].pixels = static_cast<const uint8_t*>(raster.pixels);
  const int num_overviews = NumOverviewLevels(raster.width, raster.height, options);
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

// ---------------------------------------------------------------------------
// TiffTileCodec

void DownsampleUint8(const uint8_t* in, size_t in_stride, int width, int rows, int bands, uint8_t* out,
                     size_t out_stride, int threads) {
  DownsampleUint8Strided(in, in_stride, width, rows, bands, out, out_stride,
                         threads > 0 ? threads : std::max(1, omp_get_max_threads()));
}

TiffTileCodec::TiffTileCodec(int bands, const GeoTiffOptions& options)
    : tile_(options.tile_size_px), bands_(bands), predictor_(options.predictor) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("GeoTiffOptions: " + e);
  if (bands != 1 && bands != 3 && bands != 4) throw OptionsError("TiffTileCodec: 1, 3 or 4 bands");
  libdeflate_compressor* c = libdeflate_alloc_compressor(options.deflate_level);
  libdeflate_decompressor* d = libdeflate_alloc_decompressor();
  if (!c || !d) {
    if (c) libdeflate_free_compressor(c);
    if (d) libdeflate_free_decompressor(d);
    throw std::runtime_error("cannot allocate a deflate (de)compressor");
  }
  compressor_ = c;
  decompressor_ = d;
  const size_t raw = static_cast<size_t>(tile_) * tile_ * bands_;
  work_.resize(raw);
  deflated_.resize(libdeflate_zlib_compress_bound(c, raw));
}

TiffTileCodec::~TiffTileCodec() {
  libdeflate_free_compressor(static_cast<libdeflate_compressor*>(compressor_));
  libdeflate_free_decompressor(static_cast<libdeflate_decompressor*>(decompressor_));
}

void TiffTileCodec::Encode(const uint8_t* pixels, int width, int rows, size_t stride, int x0,
                           std::vector<uint8_t>* out) {
  if (rows < 1 || rows > tile_ || x0 < 0 || x0 >= width)
    throw OptionsError("TiffTileCodec::Encode: tile outside the raster");
  if (!EncodeUint8Tile(pixels, width, rows, stride, x0, tile_, bands_, predictor_,
                       static_cast<libdeflate_compressor*>(compressor_), work_.data(), &deflated_, out)) {
    throw std::runtime_error("cannot compress a tile");
  }
}

void TiffTileCodec::Decode(const uint8_t* data, size_t size, uint8_t* out, size_t stride) {
  const size_t row_bytes = static_cast<size_t>(tile_) * bands_;
  if (size == 0) {
    for (int y = 0; y < tile_; ++y) std::memset(out + y * stride, 0, row_bytes);
    return;
  }
  size_t got = 0;
  if (libdeflate_zlib_decompress(static_cast<libdeflate_decompressor*>(decompressor_), data, size,
                                 work_.data(), work_.size(), &got) != LIBDEFLATE_SUCCESS ||
      got != work_.size()) {
    throw std::runtime_error("TiffTileCodec::Decode: corrupt tile encoding");
  }
  for (int y = 0; y < tile_; ++y) {
    const uint8_t* in = work_.data() + y * row_bytes;
    uint8_t* o = out + y * stride;
    if (!predictor_) {
      std::memcpy(o, in, row_bytes);
      continue;
    }
    for (size_t i = 0; i < static_cast<size_t>(bands_); ++i) o[i] = in[i];
    for (size_t i = bands_; i < row_bytes; ++i) o[i] = static_cast<uint8_t>(in[i] + o[i - bands_]);
  }
}

// ---------------------------------------------------------------------------
// GeoTiffStreamWriter

struct GeoTiffStreamWriter::Impl {
  // One pyramid level: the row of tiles being filled, and (overviews) the
  // compressed tiles kept until the full-resolution IFD is written.
  struct StreamLevel {
    int width = 0, height = 0;
    int rows_in = 0;    // rows received
    HugeBytes pending;  // up to `tile` rows, width * bands bytes each
    int pending_rows = 0;
    // Overviews: encodings, row-major, in `arena`; size 0 = the all-zero tile.
    std::vector<std::pair<const uint8_t*, size_t>> tiles;
    HugeBytes reduced;  // scratch: the next level's rows of one chunk
    // Scratch: one row of encoded tiles. Per level, so that the vectors keep
    // their capacity from row to row: no fresh memory per tile.
    std::vector<std::vector<uint8_t>> row_tiles;
  };

  std::string path, tmp;
  int bands = 0;
  GeoTiffOptions options;
  RasterView shape;  // type and bands (pixels unused) for SetLevelTags
  TiffPtr tif;
  std::unique_ptr<TileRowEncoder> encoder;
  std::vector<StreamLevel> levels;
  ByteArena arena;  // the overview levels' tile encodings
  int threads = 1;
  bool finished = false;

  size_t RowBytes(int level) const { return static_cast<size_t>(levels[level].width) * bands; }

  void Append(int k, const uint8_t* pixels, int rows) {
    StreamLevel& l = levels[k];
    const int tile = options.tile_size_px;
    while (rows > 0) {
      const int chunk = std::min(tile, l.height - (l.rows_in - l.pending_rows));  // rows of this tile row
      if (l.pending_rows == 0 && rows >= chunk) {
        // A whole row of tiles in the caller's memory: no copy.
        l.rows_in += chunk;
        Complete(k, pixels, chunk);
        pixels += chunk * RowBytes(k);
        rows -= chunk;
        continue;
      }
      const int n = std::min(rows, chunk - l.pending_rows);
      if (l.pending.empty()) l.pending.resize(static_cast<size_t>(tile) * RowBytes(k));
      std::memcpy(l.pending.data() + l.pending_rows * RowBytes(k), pixels, n * RowBytes(k));
      l.pending_rows += n;
      l.rows_in += n;
      pixels += n * RowBytes(k);
      rows -= n;
      if (l.pending_rows == chunk) {
        Complete(k, l.pending.data(), chunk);
        l.pending_rows = 0;
      }
    }
  }

  // A finished row of tiles of level k: encode, write (k = 0) or keep, and
  // feed its 2x2 mean to level k + 1.
  void Complete(int k, const uint8_t* pixels, int rows) {
    StreamLevel& l = levels[k];
    std::vector<std::vector<uint8_t>>& row_tiles = l.row_tiles;
    encoder->Encode(pixels, l.width, rows, &row_tiles);
    if (k == 0) {
      const int tiles_x = static_cast<int>(row_tiles.size());
      const int tile_row = (l.rows_in - 1) / options.tile_size_px;
      for (int x = 0; x < tiles_x; ++x) {
        const std::vector<uint8_t>& e = row_tiles[x].empty() ? encoder->zero_tile() : row_tiles[x];
        if (TIFFWriteRawTile(tif.get(), static_cast<uint32_t>(tile_row * tiles_x + x),
                             const_cast<uint8_t*>(e.data()), static_cast<tmsize_t>(e.size())) < 0) {
          throw std::runtime_error("cannot write a tile to " + tmp);
        }
      }
    } else {
      for (const std::vector<uint8_t>& e : row_tiles)
        l.tiles.emplace_back(arena.Add(e.data(), e.size()), e.size());
    }
    if (k + 1 < static_cast<int>(levels.size())) {
      const int out_rows = (rows + 1) / 2;
      l.reduced.resize(static_cast<size_t>(out_rows) * RowBytes(k + 1));
      DownsampleUint8Rows(pixels, l.width, rows, bands, l.reduced.data(), threads);
      Append(k + 1, l.reduced.data(), out_rows);
    }
  }
};

GeoTiffStreamWriter::GeoTiffStreamWriter(const std::string& path, int width, int height, int bands,
                                         const GeoTransform& geo, const GeoTiffOptions& options, int threads)
    : impl_(std::make_unique<Impl>()) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("GeoTiffOptions: " + e);
  if (width <= 0 || height <= 0)
    throw OptionsError("GeoTiffStreamWriter(" + path + "): size must be positive");
  if (bands != 1 && bands != 3 && bands != 4) {
    throw OptionsError("GeoTiffStreamWriter(" + path + "): uint8 raster must have 1, 3 or 4 bands");
  }
  if (threads < 0) throw OptionsError("GeoTiffStreamWriter(" + path + "): threads must be >= 0 (0 = all)");
  if (geo.epsg <= 0 || geo.epsg > 32767) throw OptionsError("WriteGeoTiff(" + path + "): invalid EPSG code");
  if (!(geo.pixel_size_m > 0) || !std::isfinite(geo.x_min_m) || !std::isfinite(geo.y_max_m)) {
    throw OptionsError("WriteGeoTiff(" + path + "): geotransform must be finite with a positive pixel size");
  }
  RegisterTags();
  Impl& m = *impl_;
  m.path = path;
  m.tmp = path + ".tmp." + std::to_string(::getpid());
  m.bands = bands;
  m.options = options;
  m.shape = RasterView::Uint8(width, height, bands, nullptr);
  m.threads = threads > 0 ? threads : std::max(1, omp_get_max_threads());
  m.encoder = std::make_unique<TileRowEncoder>(options.tile_size_px, bands, options, m.threads);
  m.levels.resize(1);
  m.levels[0].width = width;
  m.levels[0].height = height;
  const int num_overviews = NumOverviewLevels(width, height, options);
  for (int i = 0; i < num_overviews && (m.levels.back().width > 1 || m.levels.back().height > 1); ++i) {
    Impl::StreamLevel next;
    next.width = (m.levels.back().width + 1) / 2;
    next.height = (m.levels.back().height + 1) / 2;
    m.levels.push_back(std::move(next));
  }
  // BigTIFF ("w8") only when the classic 4 GiB offset limit could be reached.
  const double bytes = static_cast<double>(width) * height * bands;
  m.tif.reset(TIFFOpen(m.tmp.c_str(), bytes > 3.5e9 ? "w8" : "w"));
  if (!m.tif) throw std::runtime_error("cannot create " + m.tmp);
  SetLevelTags(m.tif.get(), width, height, m.shape, std::nullopt, options, false);
  SetGeoreferencing(m.tif.get(), geo);
}

GeoTiffStreamWriter::~GeoTiffStreamWriter() {
  if (impl_ && !impl_->finished && impl_->tif) {
    impl_->tif.reset();
    std::remove(impl_->tmp.c_str());
  }
}

int GeoTiffStreamWriter::rows_appended() const { return impl_->levels[0].rows_in; }

int GeoTiffStreamWriter::num_overview_levels() const { return static_cast<int>(impl_->levels.size()) - 1; }

void GeoTiffStreamWriter::AppendEncodedRows(int rows, const std::vector<EncodedTile>& level0,
                                            const std::vector<EncodedTile>& level1,
                                            const uint8_t* level1_pixels) {
  Impl& m = *impl_;
  const std::string name = "GeoTiffStreamWriter(" + m.path + ")::AppendEncodedRows: ";
  if (m.finished) throw OptionsError(name + "after Finish");
  const int tile = m.options.tile_size_px;
  Impl::StreamLevel& l0 = m.levels[0];
  if (l0.rows_in % (2 * tile) != 0 || l0.pending_rows != 0)
    throw OptionsError(name + "rows so far (" + std::to_string(l0.rows_in) + ") not a multiple of 2 tiles");
  if (rows != std::min(2 * tile, l0.height - l0.rows_in))
    throw OptionsError(name + std::to_string(rows) + " rows, expected min(2 tiles, rows left)");
  const int tiles_x0 = (l0.width + tile - 1) / tile;
  const int tile_rows0 = (rows + tile - 1) / tile;
  if (level0.size() != static_cast<size_t>(tiles_x0) * tile_rows0)
    throw OptionsError(name + "wrong number of full-resolution tiles");
  const bool overviews = m.levels.size() > 1;
  if (overviews) {
    const Impl::StreamLevel& l1 = m.levels[1];
    if (level1.size() != static_cast<size_t>((l1.width + tile - 1) / tile) || !level1_pixels)
      throw OptionsError(name + "wrong number of level-1 tiles or no level-1 pixels");
    if (l1.pending_rows != 0) throw OptionsError(name + "level 1 not at a tile row boundary");
  } else if (!level1.empty()) {
    throw OptionsError(name + "level-1 tiles given for a file without overviews");
  }
  const int first_tile_row = l0.rows_in / tile;
  for (int y = 0; y < tile_rows0; ++y) {
    for (int x = 0; x < tiles_x0; ++x) {
      const EncodedTile& t = level0[static_cast<size_t>(y) * tiles_x0 + x];
      const std::vector<uint8_t>& zero = m.encoder->zero_tile();
      const uint8_t* data = t.size ? t.data : zero.data();
      const size_t size = t.size ? t.size : zero.size();
      if (TIFFWriteRawTile(m.tif.get(), static_cast<uint32_t>((first_tile_row + y) * tiles_x0 + x),
                           const_cast<uint8_t*>(data), static_cast<tmsize_t>(size)) < 0) {
        throw std::runtime_error("cannot write a tile to " + m.tmp);
      }
    }
  }
  l0.rows_in += rows;
  if (!overviews) return;
  Impl::StreamLevel& l1 = m.levels[1];
  const int rows1 = (rows + 1) / 2;
  for (const EncodedTile& t : level1) l1.tiles.emplace_back(m.arena.Add(t.data, t.size), t.size);
  l1.rows_in += rows1;
  if (m.levels.size() > 2) {
    l1.reduced.resize(static_cast<size_t>((rows1 + 1) / 2) * m.RowBytes(2));
    DownsampleUint8Rows(level1_pixels, l1.width, rows1, m.bands, l1.reduced.data(), m.threads);
    m.Append(2, l1.reduced.data(), (rows1 + 1) / 2);
  }
}

void GeoTiffStreamWriter::AppendRows(const uint8_t* pixels, int rows) {
  Impl& m = *impl_;
  if (m.finished) throw OptionsError("GeoTiffStreamWriter(" + m.path + "): AppendRows after Finish");
  if (rows < 0 || rows > m.levels[0].height - m.levels[0].rows_in) {
    throw OptionsError("GeoTiffStreamWriter(" + m.path + "): " + std::to_string(rows) + " rows after " +
                       std::to_string(m.levels[0].rows_in) + " exceed the height " +
                       std::to_string(m.levels[0].height));
  }
  if (rows > 0 && !pixels) throw OptionsError("GeoTiffStreamWriter(" + m.path + "): no pixels");
  m.Append(0, pixels, rows);
}

void GeoTiffStreamWriter::Finish() {
  Impl& m = *impl_;
  if (m.finished) throw OptionsError("GeoTiffStreamWriter(" + m.path + "): Finish called twice");
  if (m.levels[0].rows_in != m.levels[0].height) {
    throw OptionsError("GeoTiffStreamWriter(" + m.path + "): " + std::to_string(m.levels[0].rows_in) +
                       " of " + std::to_string(m.levels[0].height) + " rows appended");
  }
  TIFF* tif = m.tif.get();
  if (!TIFFWriteDirectory(tif)) throw std::runtime_error("cannot write a TIFF directory to " + m.tmp);
  for (size_t k = 1; k < m.levels.size(); ++k) {
    Impl::StreamLevel& l = m.levels[k];
    SetLevelTags(tif, l.width, l.height, m.shape, std::nullopt, m.options, true);
    for (size_t t = 0; t < l.tiles.size(); ++t) {
      const std::vector<uint8_t>& zero = m.encoder->zero_tile();
      const bool empty = l.tiles[t].second == 0;
      const uint8_t* data = empty ? zero.data() : l.tiles[t].first;
      const size_t size = empty ? zero.size() : l.tiles[t].second;
      if (TIFFWriteRawTile(tif, static_cast<uint32_t>(t), const_cast<uint8_t*>(data),
                           static_cast<tmsize_t>(size)) < 0) {
        throw std::runtime_error("cannot write a tile to " + m.tmp);
      }
    }
    std::vector<std::pair<const uint8_t*, size_t>>().swap(l.tiles);
    if (!TIFFWriteDirectory(tif)) throw std::runtime_error("cannot write a TIFF directory to " + m.tmp);
  }
  TIFFClose(m.tif.release());
  std::error_code ec;
  std::filesystem::rename(m.tmp, m.path, ec);
  if (ec) {
    std::remove(m.tmp.c_str());
    throw std::runtime_error("cannot move " + m.tmp + " to " + m.path + ": " + ec.message());
  }
  m.finished = true;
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
      if (ospp != spp || obps != bps)
        throw fail("overview " + std::to_string(chosen) + " differs in samples");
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
