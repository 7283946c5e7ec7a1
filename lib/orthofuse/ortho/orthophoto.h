// The orthophoto: the frames draped over the terrain and resampled on a
// north-up map grid (WGS84 / UTM of the flight origin by default), written as
// a tiled, compressed RGBA GeoTIFF with internal overviews.
//
// Algorithm (the paper's Algorithm 1, with blending and normalisation):
//  1. Frame geometry: per registered frame the ground footprint (border rays
//     intersected with the terrain), its map bounding box and the median
//     ground footprint of its pixels.
//  2. Output grid: GSD = options.gsd_m, or the median pixel footprint over
//     all frames ("native" GSD) quantised to 1/16 octave (2^(k/16) m: within
//     2.2 % of the median, so that a flight that grows or a part of it
//     usually gets the same GSD; with a tile cache the cached GSD is kept
//     while the median stays within 3/4 of a step of it); extent = the union
//     of the footprints within the terrain, its north-west corner moved out
//     to the global lattice of processing tiles (multiples of tile_px * GSD
//     in map coordinates; the far edges at GSD multiples): the same tiles for
//     a batch run, a stream and any part of the flight (the tile cache's key,
//     tile_cache.h). The empty margin costs little (all-zero tiles share one
//     encoding).
//  3. Illumination normalisation (illumination.h): per-frame exposure gains
//     and the lens vignetting from the overlaps of reduced frames.
//  4. Tiles of tile_px^2 cells, rendered a band (one row of tiles) at a
//     time, top to bottom, into a reused band buffer; the tiles of a band in
//     parallel, cut into chunks of 64 rows (work items much finer than a
//     band's tiles, so no core idles at the band's end; the same pixels as
//     whole tiles). BuildOrthophoto streams each finished band into the GeoTIFF
//     (io::GeoTiffStreamWriter: compression and overviews on another thread,
//     one band behind), so the full-resolution raster never exists in
//     memory. Per tile only the frames whose footprint touches it; a frame
//     is decoded when a tile first needs it and released after the last
//     band it touches (frame cache, max_cached_frames; when full it drops
//     the frame needed furthest ahead, known from the tiles' frame lists).
//     The frames the next band needs first are decoded while the band's
//     last chunks finish (when the cache holds both), so frames alive at
//     once = the frames of one band + the next band's new ones
//     (OrthoReport::frames_alive_max). When the cache cannot hold a band's
//     frames (strips across the bands), bands may be rendered in groups,
//     column by column (OrthoReport::band_group), with the group's extra
//     band buffers taken off the cache's capacity. Per
//     frame, once, at load: Gaussian pre-blur when the output GSD is coarser
//     than the frame's pixel footprint (anti-aliasing, sigma = 0.5 sqrt(
//     ratio^2 - 1) px, the blur that brings a pixel-sized footprint to the
//     output's).
//  5. Per cell: map position -> world x, y (map_projection.h: exact at tile
//     corners, bilinear inside); z = terrain height; for each candidate frame
//     the view score (cosine of the angle between the line of sight and the
//     vertical; ranked by tan^2 = horizontal^2 / vertical^2, no square root);
//     best-first, project into the frame (distortion included) until a frame
//     that sees the cell is found (A), and the next one (B) when the cell is
//     near a seam. Seam blending (feathering): the signed distance s (m) of
//     the cell from the seam between A and B, i.e. the zero of
//     tan_B - tan_A, to first order s = (tan_B - tan_A) / |grad tan_B - grad
//     tan_A|, and the distance e (m) of the cell from A's image border give
//     A's weight lambda = smoothstep(1/2 + s / f) * smoothstep(e / f) over a
//     feather width f; colour = lambda A + (1 - lambda) B in linear light,
//     each sample bilinear, sRGB-decoded and divided by its frame's gain
//     and vignetting. Across the A/B bisector lambda is continuous (1/2 on
//     it), at A's border it reaches 0, so no seam shows as a step.
//     Blocks of 8 x 8 cells whose four corners prove that one frame wins
//     everywhere in the block without blending (score and border margins
//     larger than the feather plus the block diagonal), or that only the
//     pair A, B matters everywhere in it (the two best-scored at the
//     corners, every other seam farther than the diagonal, both borders
//     farther than the diagonal; within the feather of a border A's edge
//     weight per cell), skip the ranking: the same result with exact
//     projections. Inside them the pixel positions
//     (and a pair's seam distance) are interpolated from the corners when a
//     per-block check bounds the error by 0.02 px (block_projection.h),
//     else projected per cell.
//  6. Output: RGB + alpha (255 where a frame covers the cell, 0 elsewhere).
//
//   ortho::OrthoOptions opt;                         // opt.Validate() == "" when usable
//   ortho::OrthoReport report = ortho::BuildOrthophoto(
//       ortho::FramesFromFlight(flight.cam), flight.cam.model, world_from_cam, dtm, frame, opt,
//       out_dir + "/ortho.tif");
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/illumination.h"
#include "orthofuse/sensor/camera.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace ortho {

class OrthoTileCache;  // tile_cache.h

struct OrthoOptions {
  double gsd_m = 0.0;         // output pixel side, m; 0 = median ground footprint of a frame pixel
  int epsg = 0;               // output CRS; 0 = WGS84 / UTM zone of the origin (map_projection.h)
  int tile_px = 512;          // processing tile side, px (memory and parallel grain)
  double feather_px = 16.0;   // cross-fade width across seams and frame borders, output px; 0 = hard seams
  bool pre_blur = true;       // anti-aliasing blur of frames whose pixels are finer than the GSD
  double min_view_cos = 0.5;  // cells seen more obliquely (cos of the angle to the vertical) are not used
  int image_margin_px = 0;    // frame border left unused (lens defects), px
  IlluminationOptions illumination;  // exposure gains and vignetting (enabled by default)
  // Decoded frames kept in memory (~6 MB each at 1080p): at least the frames
  // touching one band of tiles (OrthoReport::band_frames_max, ~40 on a
  // 1080p flight at native GSD), else frames are decoded more than once;
  // the next band's first frames are decoded ahead only if they fit too
  // (OrthoReport::frames_alive_max, 45 on the 84-frame 1080p flight).
  // With fewer, the frame needed furthest ahead goes first (a diagonal
  // 8-strip 300-frame flight: 143 frames per band, 702 decodes with 48; see
  // docs/ortho.md, "Frame decodes when strips cross the bands").
  int max_cached_frames = 48;
  int threads = 0;                         // worker threads; 0 = all OpenMP threads
  int64_t max_output_pixels = 1000000000;  // refuse larger grids (4 bytes per pixel in memory)
  bool keep_source_map = false;            // fill OrthoImage::source_frame (4 bytes per pixel, tests / QA)
  bool block_fast_path = true;  // single- and two-frame 8x8 blocks (same result; false for tests)
  // In those blocks, pixel positions (and seam distances) interpolated
  // between exact values at the block corners where a check at five points
  // and the terrain's kinks bound the error by 0.02 px (block_projection.h;
  // false: every cell exact).
  bool interpolate_blocks = true;
  // GeoTIFF layout: tiled 256 px, deflate level 1 (3x faster than 6 for ~10 % more bytes),
  // predictor, all internal overviews down to one tile.
  io::GeoTiffOptions tiff{256, 1, true, -1};
  // Tile cache (tile_cache.h; not owned): nullptr = render every tile. With a
  // cache, BuildOrthophoto renders only the tiles that are missing from it or
  // whose inputs moved beyond the tolerances below, stores them, and writes
  // the file from the cached encodings (tile_px must be 2 x tiff.tile_size_px
  // and tiff.overview_levels != 0). With unchanged inputs the file is the
  // same bytes as without a cache.
  OrthoTileCache* tile_cache = nullptr;
  double tile_cache_tolerance_gsd = 0.2;     // largest ground shift of a cached tile's content, output px
  double tile_cache_gain_tolerance = 0.005;  // largest relative change of a gain / the vignetting

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// What the ortho stage did. Times are wall-clock seconds.
struct OrthoReport {
  double gsd_m = 0;            // output pixel side, m
  io::GeoTransform geo;        // grid position (EPSG, corner, pixel size)
  int width = 0, height = 0;   // px
  std::string crs_name;        // e.g. "WGS 84 / UTM zone 32N"
  size_t frames_in = 0;        // poses given
  size_t frames_skipped = 0;   // not registered (non-finite pose) or not looking down
  size_t frames_used = 0;      // frames that gave at least one output cell
  size_t frame_loads = 0;      // full-resolution decodes (> frames_used when the cache re-loads)
  size_t frames_blurred = 0;   // frames pre-blurred for anti-aliasing
  size_t band_frames_max = 0;  // most frames touching one band (row of tiles)
  // Most decoded frames alive at once: a band's frames plus the frames the
  // next band needs first, decoded ahead while the band's last tiles finish
  // (only when both fit in max_cached_frames). With band_group > 1: the
  // frames of a group of bands (more than the cache, which then re-decodes).
  size_t frames_alive_max = 0;
  // Smallest max_cached_frames that decodes every frame once (one thread)
  // in the render order used: most frames needed both at or before and at
  // or after one tile of it (the cache keeps the frames needed soonest).
  size_t frames_live_max = 0;
  // Bands rendered together (1: one band at a time; more when the frame
  // cache cannot hold a band's frames and a simulation of it decodes fewer
  // frames so) and the frame cache's capacity then (max_cached_frames less
  // the extra band buffers' bytes in frames).
  int band_group = 1;
  size_t cache_frames = 0;
  // Simulated decodes (one thread, tile by tile): one band at a time, and
  // with band_group.
  size_t frame_loads_simulated_band = 0, frame_loads_simulated = 0;
  size_t tiles = 0;            // tiles in the grid
  size_t tiles_processed = 0;  // tiles that some frame touches (rendered or reused)
  // With a tile cache (OrthoOptions::tile_cache): of the tiles some frame
  // touches, those copied from the cache, those rendered (and stored), and
  // (UpdateOrthoTileCache) those skipped because an unsettled frame touches
  // them; the cache's size after the call; the gain gauge factor applied to
  // the solved gains (tile_cache.h; 1 without a cache or an empty one).
  size_t tiles_reused = 0, tiles_rendered = 0, tiles_skipped = 0;
  size_t cache_bytes = 0;
  // Why the rendered tiles were not taken from the cache: not in it, other
  // options, another set of frames, a pose (or pre-blur) moved, a gain or the
  // vignetting moved, the terrain moved (the first reason found per tile).
  size_t cache_miss_absent = 0, cache_miss_options = 0, cache_miss_frames = 0, cache_miss_pose = 0,
         cache_miss_gain = 0, cache_miss_terrain = 0;
  double cache_gain_gauge = 1;
  size_t cells_covered = 0;        // cells with data (alpha 255)
  size_t cells_fast_path = 0;      // of those, resampled by the single-frame block fast path
  size_t cells_pair_path = 0;      // by the two-frame (seam) blocks
  size_t cells_pair_faded = 0;     // of those, in blocks near a border (edge weight per cell)
  // Cells whose frame positions were interpolated inside a block (both
  // paths), and blocks whose interpolation check failed (projected per cell).
  size_t cells_interpolated = 0, blocks_exact_fallback = 0;
  double coverage = 0;             // cells_covered / cells of the grid
  IlluminationModel illumination;  // solved gains and vignetting
  double geometry_s = 0;           // frame footprints, GSD, grid, tile order
  double illumination_s = 0;       // reduced frame loads + solve
  double tiles_s = 0;              // frame loads, pre-blur and resampling of all tiles (+ overlapped output)
  double write_s = 0;              // GeoTIFF (overviews + compression) not overlapped with the tiles
  double total_s = 0;
  // Process CPU time (all threads) of the same stages: on an idle machine
  // wall ~ cpu / threads for the parallel stages; on a shared one the CPU
  // time still says what the stage costs.
  double geometry_cpu_s = 0, illumination_cpu_s = 0, tiles_cpu_s = 0, write_cpu_s = 0, total_cpu_s = 0;

  std::string Summary() const;  // a few lines for the log
};

// Allocator for large pixel buffers: fresh zero pages from mmap (no memset:
// cells never written stay zero for free), transparent huge pages requested
// (a 300 MB raster is ~150 page faults instead of ~80000), and
// value-initialisation skipped (the pages are zero already).
template <typename T>
struct ZeroPageAllocator {
  using value_type = T;
  ZeroPageAllocator() = default;
  template <typename U>
  ZeroPageAllocator(const ZeroPageAllocator<U>&) {}
  T* allocate(size_t n) { return static_cast<T*>(AllocateZeroPages(n * sizeof(T))); }
  void deallocate(T* p, size_t n) { FreeZeroPages(p, n * sizeof(T)); }
  template <typename U>
  void construct(U*) noexcept {}  // default-init: the memory is zero already
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
  template <typename U>
  bool operator==(const ZeroPageAllocator<U>&) const {
    return true;
  }
  template <typename U>
  bool operator!=(const ZeroPageAllocator<U>&) const {
    return false;
  }
  static void* AllocateZeroPages(size_t bytes);
  static void FreeZeroPages(void* p, size_t bytes);
};
using PixelBuffer = std::vector<uint8_t, ZeroPageAllocator<uint8_t>>;

// The orthophoto in memory: RGBA, row-major, north row first.
struct OrthoImage {
  io::GeoTransform geo;
  int width = 0, height = 0;
  PixelBuffer rgba;
  // Per cell the frame with the largest blend weight, -1 where no data
  // (only with options.keep_source_map).
  std::vector<int32_t> source_frame;
};

// The median ground footprint (m) of a frame pixel over the registered frames
// (a 5 x 5 sample of pixels per frame, rays intersected with the terrain), the
// default GSD. NaN if no ray hits the terrain.
double EstimateGsd(const CameraModel& camera, const std::vector<Rigid3d>& world_from_cam,
                   const terrain::Terrain& terrain);

// Computes the orthophoto. world_from_cam[i] is frame i's pose in the world
// frame of `frame`; frames whose pose is not finite are skipped (not
// registered). Throws OptionsError on bad options or inconsistent inputs
// (pose count != frame count, invalid camera, empty terrain, a grid above
// max_output_pixels), and rethrows a frame loader's exception.
OrthoImage ComputeOrthophoto(const FrameSource& frames, const CameraModel& camera,
                             const std::vector<Rigid3d>& world_from_cam, const terrain::Terrain& terrain,
                             const LocalFrame& frame, const OrthoOptions& options,
                             OrthoReport* report = nullptr);

// ComputeOrthophoto's raster written as the GeoTIFF (atomically to out_tif),
// streamed band by band: memory ~ 2 bands of the full width + one band's
// frames + the compressed overviews, not the raster. In the report, tiles_s
// includes the compression that overlapped the rendering; write_s is what
// remained after the last band (its compression, the overview IFDs).
OrthoReport BuildOrthophoto(const FrameSource& frames, const CameraModel& camera,
                            const std::vector<Rigid3d>& world_from_cam, const terrain::Terrain& terrain,
                            const LocalFrame& frame, const OrthoOptions& options, const std::string& out_tif);

// Writes an OrthoImage as an RGBA GeoTIFF (atomic).
void WriteOrthoGeoTiff(const OrthoImage& image, const std::string& path, const io::GeoTiffOptions& tiff);

}  // namespace ortho
}  // namespace orthofuse
