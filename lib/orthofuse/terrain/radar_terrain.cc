#include "orthofuse/terrain/radar_terrain.h"

#include <cmath>
#include <sstream>

#include "orthofuse/util/error.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace terrain {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

enum class Gate : uint8_t { kAccepted, kRange, kFov, kSnr };

}  // namespace

std::string RadarGatingOptions::Validate() const {
  if (!(min_range_m >= 0)) return "gating.min_range_m must be >= 0";
  if (!(max_range_m > min_range_m)) return "gating.max_range_m must be > gating.min_range_m";
  if (!(fov_margin_deg >= 0 && fov_margin_deg < 90)) return "gating.fov_margin_deg must be in [0, 90)";
  if (std::isnan(min_snr_db)) return "gating.min_snr_db must be a number";
  return "";
}

std::string RadarTerrainOptions::Validate() const {
  if (std::string e = gating.Validate(); !e.empty()) return e;
  if (!(voxel_m >= 0) || !std::isfinite(voxel_m)) return "voxel_m must be >= 0";
  if (std::string e = outliers.Validate(); !e.empty()) return "outliers." + e;
  if (std::string e = grid.Validate(); !e.empty()) return "grid." + e;
  return "";
}

std::string RadarTerrainReport::Summary() const {
  std::ostringstream s;
  s << "radar terrain: " << points_in << " returns in " << scans << " scans; gated out " << points_out_of_range
    << " range, " << points_out_of_fov << " fov, " << points_low_snr << " snr; " << points_after_voxel
    << " voxels, " << outliers_removed << " outliers; " << grid.cells << " cells: " << grid.cells_measured
    << " measured, " << grid.cells_rejected << " rejected, " << grid.cells_filled << " filled, "
    << grid.cells_nodata << " nodata; " << total_s << " s";
  return s.str();
}

std::vector<Eigen::Vector3d> RadarPointsInWorld(const RadarSensor& radar, const BodyPoseAt& world_from_body,
                                                const RadarGatingOptions& gating, RadarTerrainReport* report_out) {
  if (std::string e = gating.Validate(); !e.empty()) throw OptionsError("RadarGatingOptions: " + e);
  RadarTerrainReport local;
  RadarTerrainReport* report = report_out ? report_out : &local;
  report->scans = radar.scans.size();
  report->points_in = radar.points.size();
  for (size_t s = 0; s < radar.scans.size(); ++s) {
    const RadarScan& scan = radar.scans[s];
    if (scan.begin > scan.end || scan.end > radar.points.size() || (s > 0 && scan.begin < radar.scans[s - 1].end)) {
      throw InputError("radar0/data.csv", 0,
                       "scan " + std::to_string(s) + " indexes points [" + std::to_string(scan.begin) + ", " +
                           std::to_string(scan.end) + ") of " + std::to_string(radar.points.size()));
    }
  }

  // Poses first, serially: the pose source need not be thread-safe.
  std::vector<Rigid3d> world_from_radar(radar.scans.size());
  for (size_t s = 0; s < radar.scans.size(); ++s) {
    world_from_radar[s] = world_from_body(radar.scans[s].t_ns) * radar.body_from_radar;
  }

  const double min_range = std::max(radar.min_range_m, gating.min_range_m);
  const double max_range = std::min(radar.max_range_m, gating.max_range_m);
  const double max_az = std::max(0.0, 0.5 * radar.fov_azimuth_deg - gating.fov_margin_deg) * kDegToRad;
  const double max_el = std::max(0.0, 0.5 * radar.fov_elevation_deg - gating.fov_margin_deg) * kDegToRad;
  std::vector<Gate> gate(radar.points.size(), Gate::kRange);
#pragma omp parallel for schedule(static)
  for (size_t i = 0; i < radar.points.size(); ++i) {
    const RadarPoint& p = radar.points[i];
    const double range = std::sqrt(double(p.x) * p.x + double(p.y) * p.y + double(p.z) * p.z);
    if (!(range >= min_range && range <= max_range)) {  // also rejects NaN
      gate[i] = Gate::kRange;
    } else if (!(std::abs(std::atan2(p.x, p.z)) <= max_az && std::abs(std::atan2(p.y, p.z)) <= max_el)) {
      gate[i] = Gate::kFov;
    } else if (!(p.snr_db >= gating.min_snr_db)) {
      gate[i] = Gate::kSnr;
    } else {
      gate[i] = Gate::kAccepted;
    }
  }
  report->points_out_of_range = report->points_out_of_fov = report->points_low_snr = report->points_gated = 0;
  std::vector<uint32_t> out_index(radar.points.size() + 1, 0);  // exclusive prefix count of accepted points
  for (size_t i = 0; i < radar.points.size(); ++i) {
    switch (gate[i]) {
      case Gate::kRange: ++report->points_out_of_range; break;
      case Gate::kFov: ++report->points_out_of_fov; break;
      case Gate::kSnr: ++report->points_low_snr; break;
      case Gate::kAccepted: ++report->points_gated; break;
    }
    out_index[i + 1] = out_index[i] + (gate[i] == Gate::kAccepted);
  }
  std::vector<Eigen::Vector3d> out(report->points_gated);
#pragma omp parallel for schedule(dynamic, 16)
  for (size_t s = 0; s < radar.scans.size(); ++s) {
    const Rigid3d& pose = world_from_radar[s];
    const Eigen::Matrix3d rotation = pose.rotation.toRotationMatrix();
    for (uint32_t i = radar.scans[s].begin; i < radar.scans[s].end; ++i) {
      if (gate[i] != Gate::kAccepted) continue;
      const RadarPoint& p = radar.points[i];
      out[out_index[i]] = rotation * Eigen::Vector3d(p.x, p.y, p.z) + pose.translation;
    }
  }
  // Points not in any scan have no time, hence no pose: drop them.
  size_t in_scans = 0;
  for (const RadarScan& scan : radar.scans) in_scans += scan.end - scan.begin;
  if (in_scans != radar.points.size()) {
    std::vector<Eigen::Vector3d> kept;
    kept.reserve(out.size());
    for (const RadarScan& scan : radar.scans) {
      for (uint32_t i = scan.begin; i < scan.end; ++i) {
        if (gate[i] == Gate::kAccepted) kept.push_back(out[out_index[i]]);
      }
    }
    report->points_gated = kept.size();
    out.swap(kept);
  }
  return out;
}

Terrain BuildRadarTerrain(const RadarSensor& radar, const BodyPoseAt& world_from_body,
                          const RadarTerrainOptions& options, RadarTerrainReport* report_out) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("RadarTerrainOptions: " + e);
  RadarTerrainReport report;
  const Timer total;
  Timer stage;
  std::vector<Eigen::Vector3d> points = RadarPointsInWorld(radar, world_from_body, options.gating, &report);
  report.transform_s = stage.ElapsedSeconds();

  stage.Restart();
  points = VoxelDownsample(points, options.voxel_m);
  report.points_after_voxel = points.size();
  report.voxel_s = stage.ElapsedSeconds();

  stage.Restart();
  if (options.remove_outliers && points.size() > static_cast<size_t>(options.outliers.neighbors)) {
    const std::vector<bool> keep = StatisticalInliers(points, options.outliers);
    size_t n = 0;
    for (size_t i = 0; i < points.size(); ++i) {
      if (keep[i]) points[n++] = points[i];
    }
    report.outliers_removed = points.size() - n;
    points.resize(n);
  }
  report.outliers_s = stage.ElapsedSeconds();

  stage.Restart();
  Terrain terrain = Terrain::FromPoints(points, options.grid, &report.grid);
  report.grid_s = stage.ElapsedSeconds();
  report.total_s = total.ElapsedSeconds();
  if (report_out) *report_out = report;
  return terrain;
}

}  // namespace terrain
}  // namespace orthofuse
