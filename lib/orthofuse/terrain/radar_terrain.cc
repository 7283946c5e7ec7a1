#include "orthofuse/terrain/radar_terrain.h"

#include <cmath>
#include <sstream>

#include "orthofuse/util/error.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace terrain {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

enum class Gate : uint8_t { kAccepted, kNoPose, kRange, kFov, kSnr, kOffNadir };

}  // namespace

std::string RadarGatingOptions::Validate() const {
  if (!(min_range_m >= 0)) return "gating.min_range_m must be >= 0";
  if (!(max_range_m > min_range_m)) return "gating.max_range_m must be > gating.min_range_m";
  if (!(fov_margin_deg >= 0 && fov_margin_deg < 90)) return "gating.fov_margin_deg must be in [0, 90)";
  if (!(max_off_nadir_deg > 0 && max_off_nadir_deg <= 90)) {
    return "gating.max_off_nadir_deg must be in (0, 90]";
  }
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
  s << "radar terrain: " << points_in << " returns in " << scans << " scans (" << scans_without_pose
    << " without pose); gated out " << points_out_of_range << " range, " << points_out_of_fov << " fov, "
    << points_off_nadir << " off-nadir, " << points_low_snr << " snr; " << points_after_voxel << " voxels, "
    << outliers_removed << " outliers, " << grid.points_below_ground << " below ground; " << grid.cells
    << " cells: " << grid.cells_measured << " measured, " << grid.cells_rejected << " rejected, "
    << grid.cells_filled << " filled, " << grid.cells_nodata << " nodata; " << total_s << " s";
  return s.str();
}

std::vector<Eigen::Vector3d> RadarPointsInWorld(const RadarSensor& radar, const BodyPoseAt& world_from_body,
                                                const RadarGatingOptions& gating,
                                                RadarTerrainReport* report_out) {
  if (std::string e = gating.Validate(); !e.empty()) throw OptionsError("RadarGatingOptions: " + e);
  RadarTerrainReport local;
  RadarTerrainReport* report = report_out ? report_out : &local;
  report->scans = radar.scans.size();
  report->points_in = radar.points.size();
  for (size_t s = 0; s < radar.scans.size(); ++s) {
    const RadarScan& scan = radar.scans[s];
    if (scan.begin > scan.end || scan.end > radar.points.size() ||
        (s > 0 && scan.begin < radar.scans[s - 1].end)) {
      throw InputError("radar0/data.csv", 0,
                       "scan " + std::to_string(s) + " indexes points [" + std::to_string(scan.begin) + ", " +
                           std::to_string(scan.end) + ") of " + std::to_string(radar.points.size()));
    }
  }

  // Poses first, serially: the pose source need not be thread-safe.
  std::vector<Rigid3d> world_from_radar(radar.scans.size());
  std::vector<uint8_t> has_pose(radar.scans.size(), 0);
  report->scans_without_pose = 0;
  for (size_t s = 0; s < radar.scans.size(); ++s) {
    const std::optional<Rigid3d> world_from_body_at = world_from_body(radar.scans[s].t_ns);
    has_pose[s] = world_from_body_at.has_value();
    if (has_pose[s]) {
      world_from_radar[s] = *world_from_body_at * radar.body_from_radar;
    } else {
      ++report->scans_without_pose;
    }
  }

  const double min_range = std::max(radar.min_range_m, gating.min_range_m);
  const double max_range = std::min(radar.max_range_m, gating.max_range_m);
  const double max_az = std::max(0.0, 0.5 * radar.fov_azimuth_deg - gating.fov_margin_deg) * kDegToRad;
  const double max_el = std::max(0.0, 0.5 * radar.fov_elevation_deg - gating.fov_margin_deg) * kDegToRad;
  // |atan2(x, z)| <= a  <=>  z > 0 and |x| <= z tan(a), for a < 90 deg.
  const bool tangent_test = max_az < 0.5 * M_PI && max_el < 0.5 * M_PI;
  const double tan_az = std::tan(max_az), tan_el = std::tan(max_el);
  const double min_cos_off_nadir = std::cos(gating.max_off_nadir_deg * kDegToRad);
  // Points outside every scan have no time, hence no pose.
  std::vector<Gate> gate(radar.points.size(), Gate::kNoPose);
#pragma omp parallel for schedule(dynamic, 16)
  for (size_t s = 0; s < radar.scans.size(); ++s) {
    if (!has_pose[s]) continue;
    const Eigen::Matrix3d rotation = world_from_radar[s].rotation.toRotationMatrix();
    for (uint32_t i = radar.scans[s].begin; i < radar.scans[s].end; ++i) {
      const RadarPoint& p = radar.points[i];
      const Eigen::Vector3d p_in_radar(p.x, p.y, p.z);
      const double range = p_in_radar.norm();
      const bool in_fov =
          tangent_test
              ? (p.z > 0 && std::abs(p.x) <= p.z * tan_az && std::abs(p.y) <= p.z * tan_el)
              : (std::abs(std::atan2(p.x, p.z)) <= max_az && std::abs(std::atan2(p.y, p.z)) <= max_el);
      if (!(range >= min_range && range <= max_range)) {  // also rejects NaN
        gate[i] = Gate::kRange;
      } else if (!in_fov) {
        gate[i] = Gate::kFov;
      } else if (!(p.snr_db >= gating.min_snr_db)) {
        gate[i] = Gate::kSnr;
      } else if (-(rotation.row(2).dot(p_in_radar)) < min_cos_off_nadir * range) {
        gate[i] = Gate::kOffNadir;  // the ray in world is more than max_off_nadir_deg from straight down
      } else {
        gate[i] = Gate::kAccepted;
      }
    }
  }
  report->points_out_of_range = report->points_out_of_fov = report->points_low_snr = 0;
  report->points_off_nadir = report->points_gated = report->points_without_pose = 0;
  std::vector<uint32_t> out_index(radar.points.size());  // index in the output of accepted points
  for (size_t i = 0; i < radar.points.size(); ++i) {
    switch (gate[i]) {
      case Gate::kNoPose:
        ++report->points_without_pose;
        break;
      case Gate::kRange:
        ++report->points_out_of_range;
        break;
      case Gate::kFov:
        ++report->points_out_of_fov;
        break;
      case Gate::kSnr:
        ++report->points_low_snr;
        break;
      case Gate::kOffNadir:
        ++report->points_off_nadir;
        break;
      case Gate::kAccepted:
        out_index[i] = static_cast<uint32_t>(report->points_gated++);
        break;
    }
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
  if (options.remove_outliers) report.outliers_removed = RemoveStatisticalOutliers(&points, options.outliers);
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
