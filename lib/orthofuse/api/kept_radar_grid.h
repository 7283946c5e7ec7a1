// Internal: a radar DTM of a growing flight that costs a window of scans per
// update, not the flight: the streaming preview's terrain and the
// provisional passes' (matching) terrain.
//
// A kept grid (same lattice and gridding as the batch DTM,
// terrain::BuildRadarTerrain) merged with the DTM of a window of scans: the
// scans since the last update plus the scans of the last kOverlapPathM
// metres of path before them (context for the gridding's neighbourhood
// filters and fill at the window's trailing edge). Cells the new scans
// measured take the window's value; cells only the overlap scans measured
// keep the kept value (gridded earlier with their full neighbourhood); cells
// the kept grid has not measured take the window's value (also its fill).
// The window is bounded by path length, not by the flight. Scans whose body
// pose (sampled every kPoseSampleScans-th scan) the current pose source
// moved by more than pose_moved_m at a return kSlantRangeM away (the
// smoother after a GNSS outage or a turn; early in a flight, the smoothed
// tilt of the first minutes moves by ~0.1 deg from one update to the next
// as the accelerometer biases settle) are gridded again: each run of such scans
// as a window of its own (with its overlap before it), the scans around it
// keeping their cells.
//
// The scans' returns come from a ScanReader (the stream's RadarStore, which
// keeps only the latest scans in memory), so the grid needs the returns of
// the window only, and of older scans only when the poses moved.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace api {

// The returns of scans [begin, end) of a flight's radar as a sensor of
// their own (RadarStore::Range, or ScanRange over a RadarSensor's points).
using ScanReader = std::function<RadarSensor(size_t begin, size_t end)>;

// The scans [begin, end) of `radar` as a sensor of their own (points
// copied). Throws InputError when a scan indexes points outside the returns.
RadarSensor ScanRange(const RadarSensor& radar, size_t begin, size_t end);

class KeptRadarGrid {
 public:
  // pose_moved_m: how far a return kSlantRangeM away may move (pose change
  // since it was gridded) before its scan is gridded again; 0.1 m is ~0.1
  // deg of tilt, a height change of < 0.06 m at 35 deg off nadir.
  explicit KeptRadarGrid(double pose_moved_m = kPoseMovedM) : pose_moved_m_(pose_moved_m) {}

  struct UpdateReport {
    size_t scans_gridded = 0;    // scans whose returns this update gridded (windows + overlaps)
    size_t scans_regridded = 0;  // scans gridded before whose poses moved (gridded again)
    size_t window_returns = 0;   // gated returns of the window gridded now
  };

  // Grids the scans of `radar` (settings and scan records; its points are
  // not read: `read` supplies them) that follow the ones gridded so far and
  // that `pose` covers up to pose_end_t_ns, and returns the kept DTM (empty
  // before the first window with enough returns). `radar.scans` must extend
  // the scans of the previous update (else the grid starts again).
  // Deterministic: the same sequence of calls gives the same grids.
  terrain::Terrain Update(const RadarSensor& radar, const ScanReader& read, const terrain::BodyPoseAt& pose,
                          int64_t pose_end_t_ns, const terrain::RadarTerrainOptions& options,
                          UpdateReport* report = nullptr);

  terrain::Terrain Current() const;  // the kept DTM (empty before the first grid)
  bool empty() const { return heights_.empty(); }
  void Reset();

  static constexpr double kOverlapPathM = 80.0;   // window's overlap before the new scans, m of path
  static constexpr size_t kPoseSampleScans = 8;   // every this many scans' pose is kept
  static constexpr double kPoseMovedM = 0.1;      // default pose_moved_m (the preview's), m
  static constexpr double kSlantRangeM = 60.0;    // m (50 m AGL, 35 deg off nadir)

 private:
  void Merge(const terrain::Terrain& w, const std::vector<uint16_t>& new_measured);
  size_t GridWindow(const RadarSensor& radar, const ScanReader& read, const terrain::BodyPoseAt& pose, size_t first,
                    size_t end, const terrain::RadarTerrainOptions& options, size_t* window_returns);
  void SamplePoses(const RadarSensor& radar, const terrain::BodyPoseAt& pose, size_t first, size_t end);

  double pose_moved_m_;
  // Heights on the radar grid's lattice (cell centres on multiples of
  // cell_m), and per cell the gated returns of the scans that measured it
  // (0 = filled only).
  terrain::GridGeometry geometry_;
  std::vector<float> heights_;
  std::vector<uint16_t> measured_;
  size_t scans_done_ = 0;          // scans [0, scans_done_) are in the kept grid
  terrain::Bounds2d point_bounds_;  // extent of the filtered returns gridded so far
  // Body poses the gridded scans were transformed with, every
  // kPoseSampleScans-th scan (and each window's last).
  struct PoseSample {
    size_t scan = 0;
    Rigid3d world_from_body;
  };
  std::vector<PoseSample> pose_samples_;
};

}  // namespace api
}  // namespace orthofuse
