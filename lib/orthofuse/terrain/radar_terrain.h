// Terrain from the downward 4D radar: the paper's DTM, robust in low texture,
// fog and dust, and cheap (no dense reconstruction).
//
// Steps (each timed in the report):
//  1. gating in the radar frame: range within the sensor's [min, max] (and
//     the options'), azimuth atan2(x, z) and elevation atan2(y, z) within the
//     sensor's fields of view (less a margin), SNR above a floor;
//  2. every accepted return to the world frame with the radar pose at its
//     scan time, world_from_radar = world_from_body(t) * body_from_radar,
//     and an incidence gate there (ray angle from the vertical);
//  3. voxel downsampling (centroids), statistical outlier removal (mean kNN
//     distance; clutter, isolated multipath);
//  4. gridding (Terrain::FromPoints): low-percentile control values, spike
//     check, morphological ground filter, IDW fill, no data beyond reach.
//
// The pose source is any function of time: sim truth in tests
// (Truth::WorldFromBodyAt), the fused trajectory in the pipeline
// (fusion::FusedTrajectory::WorldFromBody where it Covers the time). It is
// called once per scan, from one thread.
//
//   terrain::RadarTerrainReport report;
//   terrain::Terrain dtm = terrain::BuildRadarTerrain(
//       *flight.radar,
//       [&](int64_t t) -> std::optional<Rigid3d> {
//         if (!traj.Covers(t)) return std::nullopt;
//         return traj.WorldFromBody(t);
//       },
//       {}, &report);
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"
#include "orthofuse/terrain/point_filters.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace terrain {

// world_from_body at a time on the common clock (ns); std::nullopt where the
// source has no pose (outside the fused trajectory): those scans are
// skipped. A callable returning Rigid3d converts.
using BodyPoseAt = std::function<std::optional<Rigid3d>(int64_t t_ns)>;

struct RadarGatingOptions {
  // Range gate: the sensor's [min_range_m, max_range_m] intersected with these.
  double min_range_m = 0.0;    // m
  double max_range_m = 1.0e9;  // m
  // Field-of-view gate: each edge of the sensor's azimuth / elevation field
  // of view moved inward by this (angle accuracy degrades at the edges).
  double fov_margin_deg = 0.0;  // deg, >= 0
  // Incidence gate: returns whose ray is more than this from the world
  // vertical are dropped. The height error of a return grows as
  // range * angle_noise * sin(off-nadir) (0.5 deg angle noise at 50 m AGL:
  // 0.1 m at 10 deg, 0.4 m at 45 deg, 0.8 m at 60 deg), and a low
  // percentile of noisy heights is biased low; the swath stays wide.
  double max_off_nadir_deg = 40.0;  // deg, (0, 90]
  double min_snr_db = -1.0e9;       // returns weaker than this are dropped, dB

  std::string Validate() const;
};

struct RadarTerrainOptions {
  RadarGatingOptions gating;
  double voxel_m = 0.2;         // voxel side for downsampling, m; 0 disables
  bool remove_outliers = true;  // statistical outlier removal
  OutlierOptions outliers;
  GridOptions grid;

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct RadarTerrainReport {
  size_t scans = 0;
  size_t scans_without_pose = 0;   // the pose source had no pose at their time
  size_t points_in = 0;            // radar returns in the sensor
  size_t points_without_pose = 0;  // in scans without pose, or in no scan
  size_t points_out_of_range = 0;  // range gate (incl. non-finite returns)
  size_t points_out_of_fov = 0;    // field-of-view gate
  size_t points_off_nadir = 0;     // incidence gate
  size_t points_low_snr = 0;       // SNR gate
  size_t points_gated = 0;         // returns that passed every gate
  size_t points_after_voxel = 0;   // voxel centroids
  size_t outliers_removed = 0;     // statistical outliers among the centroids
  GridReport grid;                 // cells measured / rejected / filled / nodata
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
