#include "orthofuse/api/kept_radar_grid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <string>

#include "orthofuse/terrain/point_filters.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace api {

namespace {

// Lattice index of a grid's first cell centre (cell centres on multiples of cell_m).
int64_t LatticeX(const terrain::GridGeometry& g) { return std::llround(g.x0_m / g.cell_m); }
int64_t LatticeY(const terrain::GridGeometry& g) { return std::llround(g.y0_m / g.cell_m); }

}  // namespace

RadarSensor ScanRange(const RadarSensor& radar, size_t begin, size_t end) {
  RadarSensor s = RadarSettings(radar);
  for (size_t i = begin; i < end; ++i) {
    const RadarScan& sc = radar.scans[i];
    if (sc.begin > sc.end || sc.end > radar.points.size())
      throw InputError("radar0", 0, "scan " + std::to_string(i) + " indexes points outside the returns");
    RadarScan out{sc.t_ns, static_cast<uint32_t>(s.points.size()), 0};
    s.points.insert(s.points.end(), radar.points.begin() + sc.begin, radar.points.begin() + sc.end);
    out.end = static_cast<uint32_t>(s.points.size());
    s.scans.push_back(out);
  }
  return s;
}

void KeptRadarGrid::Reset() {
  geometry_ = terrain::GridGeometry();
  heights_.clear();
  measured_.clear();
  scans_done_ = 0;
  point_bounds_ = terrain::Bounds2d();
  pose_samples_.clear();
}

terrain::Terrain KeptRadarGrid::Current() const {
  if (heights_.empty()) return terrain::Terrain();
  return terrain::Terrain(geometry_, heights_);
}

// Merges the window DTM `w` (new_measured: cells the new scans' returns fall
// in) into the kept grid (see the top of kept_radar_grid.h).
void KeptRadarGrid::Merge(const terrain::Terrain& w, const std::vector<uint16_t>& new_measured) {
  const terrain::GridGeometry& g = w.geometry();
  if (heights_.empty()) {
    geometry_ = g;
    heights_ = w.heights();
    measured_.assign(g.NumCells(), 0);
    for (size_t i = 0; i < g.NumCells(); ++i) measured_[i] = std::isfinite(heights_[i]) ? new_measured[i] : 0;
    return;
  }
  terrain::GridGeometry& k = geometry_;
  const int64_t kx0 = LatticeX(k), ky0 = LatticeY(k), wx0 = LatticeX(g), wy0 = LatticeY(g);
  const int64_t ux0 = std::min(kx0, wx0), uy0 = std::min(ky0, wy0);
  const int64_t ux1 = std::max(kx0 + k.cols, wx0 + g.cols), uy1 = std::max(ky0 + k.rows, wy0 + g.rows);
  if (ux0 != kx0 || uy0 != ky0 || ux1 != kx0 + k.cols || uy1 != ky0 + k.rows) {
    // Grow the kept grid to the union of both extents.
    terrain::GridGeometry u = k;
    u.x0_m = ux0 * k.cell_m;
    u.y0_m = uy0 * k.cell_m;
    u.cols = static_cast<int>(ux1 - ux0);
    u.rows = static_cast<int>(uy1 - uy0);
    std::vector<float> h(u.NumCells(), std::numeric_limits<float>::quiet_NaN());
    std::vector<uint16_t> m(u.NumCells(), 0);
    const int dc = static_cast<int>(kx0 - ux0), dr = static_cast<int>(ky0 - uy0);
    for (int r = 0; r < k.rows; ++r) {
      std::copy_n(heights_.begin() + k.Index(0, r), k.cols, h.begin() + u.Index(dc, r + dr));
      std::copy_n(measured_.begin() + k.Index(0, r), k.cols, m.begin() + u.Index(dc, r + dr));
    }
    k = u;
    heights_ = std::move(h);
    measured_ = std::move(m);
  }
  const int dc = static_cast<int>(wx0 - LatticeX(k)), dr = static_cast<int>(wy0 - LatticeY(k));
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      const float v = w.CellHeight(c, r);
      if (!std::isfinite(v)) continue;
      const size_t wi = g.Index(c, r), ki = k.Index(c + dc, r + dr);
      const uint32_t n_new = new_measured[wi], n_kept = measured_[ki];
      if (n_kept == 0) {
        heights_[ki] = v;  // the window's value (measured or filled) where the kept grid has none or a fill
      } else if (n_new > 0) {
        heights_[ki] = v;  // measured by the new scans, with their neighbourhood in the window
      }
      measured_[ki] = static_cast<uint16_t>(std::min<uint32_t>(65535, n_kept + n_new));
    }
  }
}

// Grids the scans [first, end) ("fresh") with the scans of the last
// kOverlapPathM metres of path before them as context, and merges the
// window's DTM into the kept grid: cells the fresh scans measured take the
// window's value. Returns the scans gridded (0: too few returns; the kept
// grid is left as it was).
size_t KeptRadarGrid::GridWindow(const RadarSensor& radar, const ScanReader& read, const terrain::BodyPoseAt& pose,
                                 size_t first, size_t end, const terrain::RadarTerrainOptions& options,
                                 size_t* window_returns) {
  // Before the fresh scans: the last kOverlapPathM metres of path (bounded
  // in count too, for a hovering aircraft).
  size_t begin = first;
  double path_m = 0;
  std::optional<Eigen::Vector3d> last;
  const size_t max_overlap = std::max<size_t>(64, 2 * (end - first));
  while (begin > 0 && first - begin < max_overlap) {
    const std::optional<Rigid3d> p = pose(radar.scans[begin - 1].t_ns);
    if (!p) break;
    if (last) path_m += (p->translation - *last).norm();
    if (path_m > kOverlapPathM) break;
    last = p->translation;
    --begin;
  }
  // Read outside the gridding's try: an I/O error is the caller's to report.
  const RadarSensor overlap_scans = read(begin, first), new_scans = read(first, end);
  try {
    terrain::RadarTerrainReport rr_old, rr_new;
    std::vector<Eigen::Vector3d> points = terrain::RadarPointsInWorld(overlap_scans, pose, options.gating, &rr_old);
    const std::vector<Eigen::Vector3d> fresh = terrain::RadarPointsInWorld(new_scans, pose, options.gating, &rr_new);
    points.insert(points.end(), fresh.begin(), fresh.end());
    // As BuildRadarTerrain (radar_terrain.cc) from here on.
    points = terrain::VoxelDownsample(points, options.voxel_m);
    if (options.remove_outliers) terrain::RemoveStatisticalOutliers(&points, options.outliers);
    // The window's grid: its points' extent grown by the fill reach (cells
    // within reach of the window's points that the window would otherwise
    // leave out and a later window may not reach), within the extent of all
    // points so far (as the DTM of all scans: no fill beyond it).
    terrain::GridOptions grid = options.grid;
    terrain::Bounds2d b{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                        -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
    for (const Eigen::Vector3d& p : points) {
      if (!p.allFinite()) continue;
      b = {std::min(b.x_min_m, p.x()), std::min(b.y_min_m, p.y()), std::max(b.x_max_m, p.x()),
           std::max(b.y_max_m, p.y())};
    }
    if (b.Valid()) {
      terrain::Bounds2d& all = point_bounds_;
      all = heights_.empty() ? b
                             : terrain::Bounds2d{std::min(all.x_min_m, b.x_min_m), std::min(all.y_min_m, b.y_min_m),
                                                 std::max(all.x_max_m, b.x_max_m), std::max(all.y_max_m, b.y_max_m)};
      const double m = grid.max_fill_distance_m;
      grid.bounds = {std::max(all.x_min_m, b.x_min_m - m), std::max(all.y_min_m, b.y_min_m - m),
                     std::min(all.x_max_m, b.x_max_m + m), std::min(all.y_max_m, b.y_max_m + m)};
      // FromPoints needs a non-degenerate rectangle; a single point keeps its own bounds.
      if (!(grid.bounds.x_min_m < grid.bounds.x_max_m && grid.bounds.y_min_m < grid.bounds.y_max_m))
        grid.bounds = terrain::Bounds2d{0, 0, -1, -1};
    }
    const terrain::Terrain w = terrain::Terrain::FromPoints(points, grid);
    if (w.empty() || w.NumValidCells() == 0) return 0;
    std::vector<uint16_t> new_measured(w.geometry().NumCells(), 0);
    for (const Eigen::Vector3d& p : fresh) {
      int c, r;
      if (w.geometry().CellOf(p.x(), p.y(), &c, &r)) {
        uint16_t& m = new_measured[w.geometry().Index(c, r)];
        m = static_cast<uint16_t>(std::min(65535, m + 1));
      }
    }
    Merge(w, new_measured);
    *window_returns += rr_old.points_gated + rr_new.points_gated;
    return end - begin;
  } catch (const std::exception&) {
    return 0;  // too few returns in the window
  }
}

// Pose samples for the scans [first, end) (every kPoseSampleScans-th and
// the last), inserted in scan order.
void KeptRadarGrid::SamplePoses(const RadarSensor& radar, const terrain::BodyPoseAt& pose, size_t first,
                                size_t end) {
  std::vector<PoseSample> add;
  for (size_t i = first; i < end; ++i) {
    if (i % kPoseSampleScans == 0 || i + 1 == end) {
      if (const std::optional<Rigid3d> p = pose(radar.scans[i].t_ns)) add.push_back({i, *p});
    }
  }
  const auto at = std::lower_bound(pose_samples_.begin(), pose_samples_.end(), first,
                                   [](const PoseSample& s, size_t scan) { return s.scan < scan; });
  pose_samples_.insert(at, add.begin(), add.end());
}

terrain::Terrain KeptRadarGrid::Update(const RadarSensor& radar, const ScanReader& read,
                                       const terrain::BodyPoseAt& pose, int64_t pose_end_t_ns,
                                       const terrain::RadarTerrainOptions& options, UpdateReport* report) {
  UpdateReport local;
  UpdateReport& rep = report ? *report : local;
  rep = UpdateReport();
  const size_t n = radar.scans.size();
  if (scans_done_ > n) Reset();  // not an extension of the flight the grid was built from

  // Stale scans: a pose sample the current source moved beyond pose_moved_m
  // makes the scans it stands for (those after the previous sample, up to
  // it) stale. Each run of stale scans is gridded again (with its overlap
  // before it), and its samples replaced by the current poses; the scans
  // around it keep their cells.
  std::vector<std::pair<size_t, size_t>> stale;  // [first, end) runs
  std::vector<PoseSample> kept_samples;
  for (size_t i = 0; i < pose_samples_.size(); ++i) {
    const PoseSample& ps = pose_samples_[i];
    const std::optional<Rigid3d> now = pose(radar.scans[ps.scan].t_ns);
    const double moved = now ? (now->translation - ps.world_from_body.translation).norm() +
                                   now->rotation.angularDistance(ps.world_from_body.rotation) * kSlantRangeM
                             : std::numeric_limits<double>::infinity();
    if (moved <= pose_moved_m_) {
      kept_samples.push_back(ps);
      continue;
    }
    const size_t first = i > 0 ? pose_samples_[i - 1].scan + 1 : 0;
    if (!stale.empty() && stale.back().second == first) {
      stale.back().second = ps.scan + 1;
    } else {
      stale.emplace_back(first, ps.scan + 1);
    }
  }
  if (!stale.empty()) {
    pose_samples_ = std::move(kept_samples);
    for (const auto& [first, end] : stale) {
      rep.scans_regridded += end - first;
      rep.scans_gridded += GridWindow(radar, read, pose, first, end, options, &rep.window_returns);
      SamplePoses(radar, pose, first, end);
    }
  }

  // The new scans the pose source covers (scans are in time order; the ones
  // after its end wait for the next update).
  size_t end = scans_done_;
  while (end < n && radar.scans[end].t_ns <= pose_end_t_ns) ++end;
  if (end > scans_done_) {
    const size_t gridded = GridWindow(radar, read, pose, scans_done_, end, options, &rep.window_returns);
    rep.scans_gridded += gridded;
    // Without a kept grid yet, too few returns: wait for more (the plane
    // meanwhile); with one, these scans are done either way.
    if (gridded > 0 || !heights_.empty()) {
      SamplePoses(radar, pose, scans_done_, end);
      scans_done_ = end;
    }
  }
  return Current();
}

}  // namespace api
}  // namespace orthofuse
