// Ortho tile cache: the processing tiles of an orthophoto kept in their final
// encoded form (exactly the bytes the GeoTIFF writer stores), with a
// fingerprint of what each was rendered from, so that a later run on the
// same grid re-renders only the tiles whose inputs moved by more than a
// tolerance and copies the others into the file. A streamed flight fills it
// during the flight (UpdateOrthoTileCache, for frames whose poses have
// settled); the final BuildOrthophoto then renders few tiles.
//
// Grid: the cache is only meaningful because the output grid is stable
// (orthophoto.h, step 2): the raster's north-west corner lies on a global
// lattice of processing tiles (multiples of tile_px * GSD in map
// coordinates) and the native GSD is quantised (1/16 octave), so a flight
// that grows keeps the tiles of its first part, and a tile is keyed by its
// lattice position (EPSG, GSD, column, row), not by its place in one raster.
// The last row / column of tiles may be partial: its extent is in the
// fingerprint (it grows with the flight, then it is rendered again).
//
// Per processing tile (tile_px = 2 x the TIFF tile side, 512 / 256 by
// default; required with a cache) the entry holds the 2 x 2 encoded
// full-resolution TIFF tiles it covers and its one encoded level-1 overview
// tile (the 2x2 mean of the processing tile: exactly the writer's level-1
// tile, because the lattice aligns them); level 2 and coarser are rebuilt by
// the writer from the level-1 pixels, decoded from that tile (a quarter of
// the pixels, cheap). Encoded bytes only, no raw raster: ~5/4 of the file's
// share of that tile, ~360 KB for an imaged 512 px tile at deflate level 1
// (84-frame 1080p flight: 51 MB for 143 tiles), ~400 B for its fingerprint
// (+ 80 B per frame). Kept in memory (no spill to disk).
//
// Fingerprint (what the pixels depend on) and when a cached tile is valid:
//  - grid and options: EPSG, GSD, lattice position, and a hash of every
//    option and camera parameter that changes pixels (feather, margins,
//    pre-blur, view cone, fast paths, illumination on/off, TIFF encoding,
//    intrinsics, mask): must be equal;
//  - the frames that touch the tile: the same set;
//  - each frame's pose: the tile's sample points (5 x 5 on the terrain)
//    projected through the old and the new pose land less than
//    tile_cache_tolerance_gsd apart on the ground (image displacement times
//    the ground size of a pixel there), and its pre-blur sigma within 0.05 px;
//  - each frame's illumination gain within tile_cache_gain_tolerance
//    (relative) and the vignetting correction within the same relative
//    tolerance over the image; the gains are compared after re-gauging (below);
//  - the terrain: 9 x 9 heights over the tile within tolerance_gsd * GSD /
//    tan(steepest view of a frame of the tile) (the ground shift that a height
//    change causes in the image).
// Gain gauge: the solve fixes sum log g = 0 over the frames it sees, so a
// flight that grows shifts every old gain by a common factor (the new frames'
// mean exposure) and would invalidate every tile. With a non-empty cache the
// solved gains are therefore multiplied by one factor c that makes the
// geometric mean of new / cached gains of the frames already in the cache
// equal to 1: the mosaic keeps the exposure of the cached tiles. A warm
// output differs from a cold one (gauge of all frames) by that global factor
// (reported as OrthoReport::cache_gain_gauge; c = 1 exactly with unchanged
// inputs) plus what the tolerances allow.
//
// Illumination inputs: the reduced frames the solve loads (1/8 size, ~100 KB
// per 1080p frame) are cached too, so each frame's reduced load happens once
// per flight.
//
// Not thread-safe across calls: one BuildOrthophoto / UpdateOrthoTileCache at
// a time on a cache (inside a call it is used from several threads safely).
//
//   ortho::OrthoTileCache cache;
//   ortho::OrthoOptions opt;
//   opt.tile_cache = &cache;
//   ortho::UpdateOrthoTileCache(frames, cam, poses, dtm, frame, opt, settled, &cache);  // in flight
//   ortho::OrthoReport r = ortho::BuildOrthophoto(frames, cam, poses, dtm, frame, opt, "ortho.tif");
//   // r.tiles_reused, r.tiles_rendered
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <mutex>
#include <tuple>
#include <unordered_map>
#include <vector>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/orthophoto.h"

namespace orthofuse {
namespace ortho {

// What one cached processing tile was rendered from.
struct TileFingerprint {
  uint64_t options_hash = 0;  // options and camera parameters that change pixels
  int cols = 0, rows = 0;     // the tile's extent (the grid's last column / row of tiles may be partial)
  struct Frame {
    int index = 0;  // frame index (the order of the poses)
    Rigid3d world_from_cam;
    double gain = 1;       // illumination gain used (after the gauge)
    float blur_sigma = 0;  // pre-blur sigma used, px
  };
  std::vector<Frame> frames;           // sorted by index
  std::vector<double> vignetting;      // c_1..c_K used
  std::vector<float> terrain_heights;  // kTerrainSamples^2 heights over the tile (NaN = none)
  static constexpr int kTerrainSamples = 9;
};

// A cached processing tile: encodings as io::GeoTiffStreamWriter stores them
// (empty = the all-zero tile).
struct CachedOrthoTile {
  TileFingerprint fingerprint;
  std::vector<uint8_t> level0[4];  // TIFF tiles (0,0), (1,0), (0,1), (1,1) of the processing tile (x, y)
  std::vector<uint8_t> level1;     // the level-1 overview tile (2x2 mean of the processing tile)
  size_t cells_covered = 0;        // cells with data (OrthoReport::cells_covered)
  size_t bytes() const;
};

// Lattice position of a processing tile: EPSG, GSD (in 1e-7 m, exact for the
// quantised GSDs), column (east) and row (south) of the global lattice.
struct TileKey {
  int epsg = 0;
  int64_t gsd_1e7 = 0;
  int64_t col = 0, row = 0;
  bool operator<(const TileKey& o) const {
    return std::tie(epsg, gsd_1e7, col, row) < std::tie(o.epsg, o.gsd_1e7, o.col, o.row);
  }
};

class OrthoTileCache {
 public:
  OrthoTileCache() = default;
  OrthoTileCache(const OrthoTileCache&) = delete;
  OrthoTileCache& operator=(const OrthoTileCache&) = delete;

  size_t num_tiles() const;
  size_t TilesTouchedBy(int frame) const;                // cached tiles whose fingerprint lists the frame
  std::vector<std::vector<int>> TileFrameLists() const;  // per cached tile its frames (sorted)
  size_t bytes() const;  // encoded tiles + fingerprints + cached reduced frames
  void Clear();

  // GSD (m) of the latest run's grid, 0 if none: a native GSD whose median
  // is within 3/4 of a quantum step of it is taken as it (hysteresis, so
  // that the quantised GSD does not flip between runs of a growing flight).
  double grid_gsd_m() const;
  void SetGridGsd(double gsd_m);

  // Used by BuildOrthophoto / UpdateOrthoTileCache (orthophoto.cc).
  const CachedOrthoTile* Find(const TileKey& key) const;  // nullptr if absent
  void Store(const TileKey& key, CachedOrthoTile tile);
  // The gain frame i was last rendered with (a tile stored), 0 if none.
  std::unordered_map<int, double> RenderedGains() const;
  // The vignetting the cache keeps (tile_cache.h) and how many frames the
  // solve that estimated it used; false if none.
  bool Vignetting(std::vector<double>* vignetting, size_t* frames) const;
  void SetVignetting(const std::vector<double>& vignetting, size_t frames);
  // Reduced frames of the illumination solve, by frame index.
  FrameImage FindReduced(size_t frame) const;
  void StoreReduced(size_t frame, const FrameImage& reduced);

 private:
  mutable std::mutex mutex_;
  std::map<TileKey, CachedOrthoTile> tiles_;
  std::unordered_map<size_t, FrameImage> reduced_;
  std::unordered_map<int, double> rendered_gain_;
  std::vector<double> vignetting_;
  size_t vignetting_frames_ = 0;
  bool has_vignetting_ = false;
  size_t tile_bytes_ = 0, reduced_bytes_ = 0;
  double grid_gsd_m_ = 0;
};

// Fills `cache` (required; options.tile_cache is ignored) without writing a
// file: renders and
// stores the tiles that are missing or invalid and that only settled frames
// (settled[i], one flag per pose) touch; tiles touched by any unsettled frame
// are skipped, and frames needed only by skipped or valid tiles are not
// decoded (neither full nor reduced: the illumination solve uses the settled
// frames). Returns the ortho report with tiles_rendered / tiles_reused /
// tiles_skipped and cache_bytes (no write stage). Throws as
// ComputeOrthophoto, and OptionsError when settled.size() != poses.
OrthoReport UpdateOrthoTileCache(const FrameSource& frames, const CameraModel& camera,
                                 const std::vector<Rigid3d>& world_from_cam, const terrain::Terrain& terrain,
                                 const LocalFrame& frame, const OrthoOptions& options,
                                 const std::vector<bool>& settled, OrthoTileCache* cache);

}  // namespace ortho
}  // namespace orthofuse
