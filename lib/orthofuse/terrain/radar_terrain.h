// Terrain from the downward 4D radar: the paper's DTM, robust in low texture,
// fog and dust, and cheap (no dense reconstruction).
//
// Steps (each timed in the report):
//  1. gating in the radar frame: range within the sensor's [min, max] (and
//     the options'), azimuth atan2(x, z) and elevation atan2(y, z) within the
//     sensor's fields of view (less a margin), SNR above a floor;
//  2. every accepted return to the world frame with the radar pose at its
//     scan time, world_from_radar = world_from_body(t) * body_from_radar;
//  3. voxel downsampling (centroids), statistical outlier removal (mean kNN
//     distance; clutter, isolated multipath);
//  4. gridding (Terrain::FromPoints): low-percentile control values, spike
//     check, morphological ground filter, IDW fill, no data beyond reach.
//
// The pose source is any function of time: sim truth in tests
// (Truth::WorldFromBodyAt), the fused trajectory in the pipeline
// (fusion::FusedTrajectory::WorldFromBody). It is called once per scan, from
// one thread.
//
//   terrain::RadarTerrainReport report;
//   terrain::Terrain dtm = terrain::BuildRadarTerrain(
//       *flight.radar, [&](int64_t t) { return traj.WorldFromBody(t); }, {}, &report);
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"
#include "orthofuse/terrain/point_filters.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace terrain {

// world_from_body at a time on the common clock (ns).
using BodyPoseAt = std::function<Rigid3d(int64_t t_ns)>;

struct RadarGatingOptions {
  // Range gate: the sensor's [min_range_m, max_range_m] intersected with these.
  double min_range_m = 0.0;       // m
  double max_range_m = 1.0e9;     // m
  // Field-of-view gate: each edge of the sensor's azimuth / elevation field
  // of view moved inward by this (angle accuracy degrades at the edges).
  double fov_margin_deg = 0.0;    // deg, >= 0
  double min_snr_db = -1.0e9;     // returns weaker than this are dropped, dB

  std::string Validate() const;
};

struct RadarTerrainOptions {
  RadarGatingOptions gating;
  double voxel_m = 0.2;           // voxel side for downsampling, m; 0 disables
  bool remove_outliers = true;    // statistical outlier removal
  OutlierOptions outliers;
  GridOptions grid;

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct RadarTerrainReport {
  size_t scans = 0;
  size_t points_in = 0;              // radar returns in the sensor
  size_t points_out_of_range = 0;    // range gate (incl. non-finite returns)
  size_t points_out_of_fov = 0;      // field-of-view gate
  size_t points_low_snr = 0;         // SNR gate
  size_t points_gated = 0;           // returns that passed every gate
  size_t points_after_voxel = 0;     // voxel centroids
  size_t outliers_removed = 0;       // statistical outliers among the centroids
  GridReport grid;                   // cells measured / rejected / filled / nodata
  double transform_s = 0, voxel_s = 0, outliers_s = 0, grid_s = 0, total_s = 0;  // wall-clock time, s

  std::string Summary() const;  // one line for the log
};

// Steps 1-2: the accepted returns in the world frame, scan by scan in input
// order. Throws InputError if the scans do not index the points correctly.
std::vector<Eigen::Vector3d> RadarPointsInWorld(const RadarSensor& radar, const BodyPoseAt& world_from_body,
                                                const RadarGatingOptions& gating,
                                                RadarTerrainReport* report = nullptr);

// All steps. Throws OptionsError on bad options. Deterministic.
Terrain BuildRadarTerrain(const RadarSensor& radar, const BodyPoseAt& world_from_body,
                          const RadarTerrainOptions& options, RadarTerrainReport* report = nullptr);

}  // namespace terrain
}  // namespace orthofuse
