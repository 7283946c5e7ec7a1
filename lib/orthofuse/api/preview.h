// Internal: the streaming preview ortho (a quick look at the frames so far).
//
// Two ways to build it:
//  - BuildPreview: from scratch (fusion, radar DTM of every scan, every frame
//    decoded, the whole grid rendered): its cost grows with the flight.
//  - IncrementalPreview::Build (what the stream's preview worker uses): the
//    same steps, but the state of the previous previews is kept so that a
//    preview costs what changed since the last one, not the flight length:
//     * ortho: an ortho tile cache (tile_cache.h) on a fine lattice of 64 px
//       processing tiles (32 m at the default 0.5 m GSD; 32 px TIFF tiles),
//       pose tolerance 0.25 output px; only tiles whose frames / poses /
//       terrain changed are rendered, and only the frames they need are
//       decoded (the new frames and their neighbours on those tiles);
//     * terrain: a kept radar DTM (kept_radar_grid.h): the grid so far
//       merged with the DTM of a window of scans (the new ones and the last
//       80 m of path before them), bounded by path length, not by the
//       flight; scans whose poses the fusion moved are gridded again. The
//       returns come from a ScanReader (the stream's RadarStore: only the
//       latest scans are in memory) or from the flight's points.
//     * frames: the latest decoded (reduced) frames are kept, 32 MB by file
//       path, least recently used evicted: a tile rendered again needs all
//       its frames, and on repeated coverage those are not only the new ones.
//     * fusion: a window of samples (fusion::WindowedFusion, restarted from
//       a kept forward state at least StreamConfig::resident_imu_seconds / 2
//       before the last sample; the frames before it keep the priors of the
//       last fusion that had them; all samples when it is 0);
//     * the ortho's frame footprints are still computed for every frame each
//       time (orthophoto.cc, ~0.1 s at 400 frames): the part that still
//       grows with the flight.
//    The first Build of an instance (or after a change of origin / camera /
//    GSD) is a from-scratch build on the same grid: the reference the later,
//    incremental builds are compared with (preview_test.cc).
#pragma once

#include <atomic>
#include <cstdint>
#include <cstddef>
#include <memory>
#include <stdexcept>
#include <string>

#include "orthofuse/api/kept_radar_grid.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace api {

struct PreviewReport {
  int frames_used = 0;        // frames with a fused prior pose
  int reduction = 1;          // frames decoded at 1/reduction of their size
  std::string terrain;        // "radar (N returns)" or "plane ..."
  int width = 0, height = 0;  // px
  double wall_s = 0;
  // Steps (wall s): fusion + camera priors, terrain, ortho (geometry, decode,
  // render, write).
  double fuse_s = 0, terrain_s = 0, ortho_s = 0;
  // Of ortho_s (OrthoReport): frame footprints and grid; frame decodes and
  // rendering (+ the cached tiles' checks); the GeoTIFF write.
  double ortho_geometry_s = 0, ortho_tiles_s = 0, ortho_write_s = 0;
  size_t frame_loads = 0;     // frames the ortho loaded
  // Of those, decoded from their files (IncrementalPreview keeps the latest
  // decoded frames, up to 32 MB; BuildPreview decodes every load).
  size_t frames_decoded = 0;
  size_t tiles = 0;           // processing tiles in the grid
  size_t tiles_processed = 0;  // of those, tiles some frame touches
  // IncrementalPreview: of the tiles processed, rendered now and copied from
  // the cache (BuildPreview: every processed tile rendered, none reused).
  size_t tiles_rendered = 0, tiles_reused = 0;
  // Why the rendered tiles were not reused (OrthoReport::cache_miss_*): not
  // cached yet, another set of frames (a new frame touches them), a pose or
  // the terrain moved beyond the tolerance.
  size_t miss_absent = 0, miss_frames = 0, miss_pose = 0, miss_terrain = 0, miss_other = 0;
  size_t scans_gridded = 0;   // radar scans whose returns were gridded for this preview
  // IncrementalPreview: of those, scans gridded before whose poses the
  // fusion has since moved (their kept cells were stale), 0 if none.
  size_t scans_regridded = 0;
  bool incremental = false;   // built on a previous preview's state

  // One line: "WxH px, tiles R rendered U reused of T (new, frames, pose,
  // terrain misses), L frames loaded (D decoded), terrain ..., S s (steps)".
  std::string Summary() const;
};

// Fuses the samples of `flight` (frames after the last IMU sample left out),
// builds the radar DTM of the scans so far (a plane preview_agl_m below the
// cameras without one), and writes a coarse ortho (config.preview_gsd_m, no
// illumination solve, frames decoded reduced) to out_tif atomically, on one
// thread. Throws (std::exception) when there is not yet enough data to fuse.
// `cancel` (may be null) is polled between the steps and before every frame
// load; once it is true the build stops within one frame decode by throwing
// PreviewCancelled (out_tif is then left as it was).
struct PreviewCancelled : std::runtime_error {
  PreviewCancelled() : std::runtime_error("preview cancelled") {}
};
PreviewReport BuildPreview(Flight flight, const StreamConfig& config, const std::string& out_tif,
                           const std::atomic<bool>* cancel = nullptr);

// Previews of one growing flight (see the top of this file). Build takes the
// flight so far (each call's flight must extend the previous one: the same
// origin, frames and scans appended) and behaves as BuildPreview otherwise
// (same errors, same cancellation; a failed or cancelled build leaves the
// kept state usable). Deterministic: the same sequence of flights gives the
// same files. Not thread-safe (one Build at a time).
// Brings `snapshot` up to `grown` (the same flight with more samples, frames
// and scans appended) by appending what it lacks: O(new data), where a copy
// of the flight (~20 B per radar return) is O(flight). The sensors' settings
// are taken at the first call (a stream's are fixed at Start); anything that
// is not an extension (a shorter vector) is copied whole.
void ExtendFlight(const Flight& grown, Flight* snapshot);

class IncrementalPreview {
 public:
  IncrementalPreview();
  ~IncrementalPreview();
  IncrementalPreview(const IncrementalPreview&) = delete;
  IncrementalPreview& operator=(const IncrementalPreview&) = delete;

  // `read`: the returns of the flight's radar scans (flight.radar then
  // needs only its settings and scan records); empty: flight.radar->points.
  PreviewReport Build(const Flight& flight, const StreamConfig& config, const std::string& out_tif,
                      const std::atomic<bool>* cancel = nullptr, const ScanReader& read = nullptr);

  // The kept radar DTM (empty before the first radar grid): what the last
  // Build draped the frames over (tests compare it with the batch DTM).
  terrain::Terrain KeptTerrain() const;
  // Tiles in the kept ortho tile cache.
  size_t CachedTiles() const;
  // The next Build's fusion reads the IMU samples from this time on (earlier
  // ones may be left out of its flight; min(): all).
  int64_t ImuNeededFrom() const;

  static constexpr int kTilePx = 64;             // processing tile side (TIFF tiles 32 px)
  static constexpr double kToleranceGsd = 0.25;  // tile cache pose / terrain tolerance, output px

  struct State;

 private:
  std::unique_ptr<State> state_;
};

}  // namespace api
}  // namespace orthofuse
