#include "orthofuse/api/preview.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <mutex>
#include <unordered_map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <stdexcept>
#include <vector>

#include "orthofuse/fusion/fusion.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/opencv_frames.h"
#include "orthofuse/ortho/orthophoto.h"
#include "orthofuse/ortho/tile_cache.h"
#include "orthofuse/terrain/point_filters.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/text.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace api {

// What an IncrementalPreview keeps between builds.
struct IncrementalPreview::State {
  // What the kept state is valid for (another origin, camera or GSD: reset).
  GeodeticPoint origin;
  int camera_width = 0, camera_height = 0;
  double gsd_m = 0;
  int reduction = 0;  // fixed at the first build (a change would re-render every tile)

  ortho::OrthoTileCache tiles;

  // Decoded (reduced) frames, by file path, least recently used evicted
  // beyond kDecodedBytes: a re-rendered tile needs every frame that touches
  // it, mostly the recent ones, and on repeated coverage old ones too.
  struct Decoded {
    ortho::FrameImage image;
    uint64_t last_use = 0;
  };
  std::mutex decoded_mu;
  std::unordered_map<std::string, Decoded> decoded;
  size_t decoded_bytes = 0;
  uint64_t decoded_clock = 0;
  size_t decoded_hits = 0;  // loads served from `decoded` in the current build
  static constexpr size_t kDecodedBytes = size_t{32} << 20;

  ortho::FrameImage Load(const std::string& path, const std::function<ortho::FrameImage()>& decode) {
    {
      std::lock_guard<std::mutex> lock(decoded_mu);
      auto it = decoded.find(path);
      if (it != decoded.end()) {
        it->second.last_use = ++decoded_clock;
        ++decoded_hits;
        return it->second.image;
      }
    }
    ortho::FrameImage img = decode();
    const size_t bytes = img.stride_bytes * img.height;
    std::lock_guard<std::mutex> lock(decoded_mu);
    while (!decoded.empty() && decoded_bytes + bytes > kDecodedBytes) {
      auto oldest = decoded.begin();
      for (auto it = decoded.begin(); it != decoded.end(); ++it) {
        if (it->second.last_use < oldest->second.last_use) oldest = it;
      }
      decoded_bytes -= oldest->second.image.stride_bytes * oldest->second.image.height;
      decoded.erase(oldest);
    }
    if (bytes <= kDecodedBytes && decoded.emplace(path, Decoded{img, ++decoded_clock}).second) decoded_bytes += bytes;
    return img;
  }

  // Kept radar DTM: heights on the radar grid's lattice (cell centres on
  // multiples of cell_m), and per cell whether scans whose returns fall in it
  // were gridded with their neighbourhood (measured) or it was only filled.
  terrain::GridGeometry geometry;
  std::vector<float> heights;
  std::vector<uint16_t> measured;  // per cell the gated returns of the scans that measured it (0 = filled only)
  size_t scans_done = 0;  // scans [0, scans_done) are in the kept grid
  size_t window_returns = 0;  // gated returns of the last window gridded
  terrain::Bounds2d point_bounds;  // extent of the filtered returns gridded so far
  // Body poses the gridded scans were transformed with, every kPoseSampleScans-th
  // scan (and each window's last): where the fusion of a later snapshot moves
  // them (the smoother after a GNSS outage, a turn), the kept cells are stale
  // and those scans are gridded again.
  struct PoseSample {
    size_t scan = 0;
    Rigid3d world_from_body;
  };
  std::vector<PoseSample> pose_samples;
  static constexpr size_t kPoseSampleScans = 8;
  static constexpr double kPoseMovedM = 0.1;      // a return kSlantRangeM away moves this much: stale
  static constexpr double kSlantRangeM = 60.0;   // m (50 m AGL, 35 deg off nadir)
};

namespace {

// The camera model of frames decoded at 1/f of their size (pixel centres at
// integers: x_small = (x + 0.5) / f - 0.5).
CameraModel Reduced(const CameraModel& m, int f) {
  CameraModel r = m;
  r.width = m.width / f;
  r.height = m.height / f;
  r.fx = m.fx / f;
  r.fy = m.fy / f;
  r.cx = (m.cx + 0.5) / f - 0.5;
  r.cy = (m.cy + 0.5) / f - 0.5;
  return r;
}

int ImreadFlag(int f) {
  switch (f) {
    case 2:
      return cv::IMREAD_REDUCED_COLOR_2;
    case 4:
      return cv::IMREAD_REDUCED_COLOR_4;
    case 8:
      return cv::IMREAD_REDUCED_COLOR_8;
    default:
      return cv::IMREAD_COLOR;
  }
}

// The scans [begin, end) of `radar` as a sensor of their own (points copied).
RadarSensor ScanRange(const RadarSensor& radar, size_t begin, size_t end) {
  RadarSensor s;
  s.body_from_radar = radar.body_from_radar;
  s.rate_hz = radar.rate_hz;
  s.fov_azimuth_deg = radar.fov_azimuth_deg;
  s.fov_elevation_deg = radar.fov_elevation_deg;
  s.min_range_m = radar.min_range_m;
  s.max_range_m = radar.max_range_m;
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

// Lattice index of a grid's first cell centre (cell centres on multiples of cell_m).
int64_t LatticeX(const terrain::GridGeometry& g) { return std::llround(g.x0_m / g.cell_m); }
int64_t LatticeY(const terrain::GridGeometry& g) { return std::llround(g.y0_m / g.cell_m); }

// Merges the window DTM `w` (new_measured: cells the new scans' returns fall
// in) into the kept grid of `st` (see preview.h).
void MergeIntoKept(const terrain::Terrain& w, const std::vector<uint16_t>& new_measured,
                   IncrementalPreview::State* st) {
  const terrain::GridGeometry& g = w.geometry();
  if (st->heights.empty()) {
    st->geometry = g;
    st->heights = w.heights();
    st->measured.assign(g.NumCells(), 0);
    for (size_t i = 0; i < g.NumCells(); ++i) st->measured[i] = std::isfinite(st->heights[i]) ? new_measured[i] : 0;
    return;
  }
  terrain::GridGeometry& k = st->geometry;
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
      std::copy_n(st->heights.begin() + k.Index(0, r), k.cols, h.begin() + u.Index(dc, r + dr));
      std::copy_n(st->measured.begin() + k.Index(0, r), k.cols, m.begin() + u.Index(dc, r + dr));
    }
    k = u;
    st->heights = std::move(h);
    st->measured = std::move(m);
  }
  const int dc = static_cast<int>(wx0 - LatticeX(k)), dr = static_cast<int>(wy0 - LatticeY(k));
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      const float v = w.CellHeight(c, r);
      if (!std::isfinite(v)) continue;
      const size_t wi = g.Index(c, r), ki = k.Index(c + dc, r + dr);
      const uint32_t n_new = new_measured[wi], n_kept = st->measured[ki];
      if (n_kept == 0) {
        st->heights[ki] = v;  // the window's value (measured or filled) where the kept grid has none or a fill
      } else if (n_new > 0) {
        st->heights[ki] = v;  // measured by the new scans, with their neighbourhood in the window
      }
      st->measured[ki] = static_cast<uint16_t>(std::min<uint32_t>(65535, n_kept + n_new));
    }
  }
}

// The radar DTM for the preview: all scans (st == nullptr), else the kept
// grid updated with the window of new scans. Empty terrain when there is no
// radar or too few returns so far.
terrain::Terrain PreviewRadarTerrain(const Flight& flight, const fusion::FusedTrajectory& traj,
                                     IncrementalPreview::State* st, PreviewReport* report) {
  if (!flight.radar || flight.radar->scans.empty()) return terrain::Terrain();
  const RadarSensor& radar = *flight.radar;
  const terrain::BodyPoseAt pose = [&](int64_t t) -> std::optional<Rigid3d> {
    if (!traj.Covers(t)) return std::nullopt;
    return traj.WorldFromBody(t);
  };
  const terrain::RadarTerrainOptions options;
  if (st == nullptr) {
    try {
      terrain::RadarTerrainReport rr;
      terrain::Terrain dtm = terrain::BuildRadarTerrain(radar, pose, options, &rr);
      report->terrain = "radar (" + std::to_string(rr.points_gated) + " returns)";
      report->scans_gridded = rr.scans - rr.scans_without_pose;
      return dtm;
    } catch (const std::exception&) {
      return terrain::Terrain();  // too few returns so far: the plane below
    }
  }

  // Window: the new scans the trajectory covers (scans are in time order;
  // the ones after its end wait for the next preview), and before them the
  // scans of the last kOverlapPathM metres of path (bounded in count too, for
  // a hovering aircraft).
  const size_t n = radar.scans.size();
  if (st->scans_done > n) {  // not an extension of the flight the grid was built from
    st->geometry = terrain::GridGeometry();
    st->heights.clear();
    st->measured.clear();
    st->scans_done = 0;
    st->window_returns = 0;
    st->pose_samples.clear();
  }
  // Rewind to the first sampled scan whose pose the current fusion moved.
  for (size_t i = 0; i < st->pose_samples.size(); ++i) {
    const IncrementalPreview::State::PoseSample& ps = st->pose_samples[i];
    const std::optional<Rigid3d> now = pose(radar.scans[ps.scan].t_ns);
    const double moved =
        now ? (now->translation - ps.world_from_body.translation).norm() +
                  now->rotation.angularDistance(ps.world_from_body.rotation) * IncrementalPreview::State::kSlantRangeM
            : std::numeric_limits<double>::infinity();
    if (moved > IncrementalPreview::State::kPoseMovedM) {
      const size_t rewound = i > 0 ? st->pose_samples[i - 1].scan + 1 : 0;
      report->scans_regridded = st->scans_done - rewound;
      st->scans_done = rewound;
      st->pose_samples.resize(i > 0 ? i : 0);
      break;
    }
  }
  size_t end = st->scans_done;
  while (end < n && radar.scans[end].t_ns <= traj.end_t_ns()) ++end;
  if (end > st->scans_done) {
    size_t begin = st->scans_done;
    double path_m = 0;
    std::optional<Eigen::Vector3d> last;
    const size_t max_overlap = std::max<size_t>(64, 2 * (end - st->scans_done));
    while (begin > 0 && st->scans_done - begin < max_overlap) {
      const std::optional<Rigid3d> p = pose(radar.scans[begin - 1].t_ns);
      if (!p) break;
      if (last) path_m += (p->translation - *last).norm();
      if (path_m > IncrementalPreview::kOverlapPathM) break;
      last = p->translation;
      --begin;
    }
    try {
      terrain::RadarTerrainReport rr_old, rr_new;
      std::vector<Eigen::Vector3d> points =
          terrain::RadarPointsInWorld(ScanRange(radar, begin, st->scans_done), pose, options.gating, &rr_old);
      const std::vector<Eigen::Vector3d> fresh =
          terrain::RadarPointsInWorld(ScanRange(radar, st->scans_done, end), pose, options.gating, &rr_new);
      points.insert(points.end(), fresh.begin(), fresh.end());
      // As BuildRadarTerrain (radar_terrain.cc) from here on.
      points = terrain::VoxelDownsample(points, options.voxel_m);
      if (options.remove_outliers && points.size() > static_cast<size_t>(options.outliers.neighbors)) {
        const std::vector<bool> keep = terrain::StatisticalInliers(points, options.outliers);
        size_t k = 0;
        for (size_t i = 0; i < points.size(); ++i) {
          if (keep[i]) points[k++] = points[i];
        }
        points.resize(k);
      }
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
        terrain::Bounds2d& all = st->point_bounds;
        all = st->heights.empty() ? b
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
      if (!w.empty() && w.NumValidCells() > 0) {
        std::vector<uint16_t> new_measured(w.geometry().NumCells(), 0);
        for (const Eigen::Vector3d& p : fresh) {
          int c, r;
          if (w.geometry().CellOf(p.x(), p.y(), &c, &r)) {
            uint16_t& m = new_measured[w.geometry().Index(c, r)];
            m = static_cast<uint16_t>(std::min(65535, m + 1));
          }
        }
        MergeIntoKept(w, new_measured, st);
        st->window_returns = rr_old.points_gated + rr_new.points_gated;
        report->scans_gridded = end - begin;
        for (size_t i = st->scans_done; i < end; ++i) {
          if ((i % IncrementalPreview::State::kPoseSampleScans == 0 || i + 1 == end) && pose(radar.scans[i].t_ns))
            st->pose_samples.push_back({i, *pose(radar.scans[i].t_ns)});
        }
        st->scans_done = end;
      } else if (!st->heights.empty()) {
        st->scans_done = end;  // nothing usable in the window: keep the grid as it is
      }
    } catch (const std::exception&) {
      // Too few returns in the window: with a kept grid, skip these scans;
      // without one, wait for more (the plane below meanwhile).
      if (!st->heights.empty()) st->scans_done = end;
    }
  }
  if (st->heights.empty()) return terrain::Terrain();
  report->terrain = "radar, kept grid (" + std::to_string(report->scans_gridded) + " scans, " +
                    std::to_string(report->scans_gridded ? st->window_returns : 0) + " returns gridded now)";
  return terrain::Terrain(st->geometry, st->heights);
}

PreviewReport Build(const Flight& in, const StreamConfig& config, const std::string& out_tif,
                    const std::atomic<bool>* cancel, IncrementalPreview::State* st) {
  Timer timer;
  const auto check_cancel = [cancel] {
    if (cancel != nullptr && cancel->load(std::memory_order_relaxed)) throw PreviewCancelled();
  };
  PreviewReport report;
  report.incremental = st != nullptr && st->gsd_m > 0;
  if (in.imu.samples.size() < 2) throw std::runtime_error("preview: fewer than 2 IMU samples so far");
  // What the fusion and the camera priors read, without the radar returns
  // (the bulk of a long flight; the terrain reads them from `in`).
  Flight flight;
  flight.name = in.name;
  flight.root = in.root;
  flight.origin_hint = in.origin_hint;
  flight.cam = in.cam;
  flight.imu = in.imu;
  flight.gnss = in.gnss;
  // Frames the IMU does not cover yet cannot be fused.
  const int64_t imu_begin = flight.imu.samples.front().t_ns, imu_end = flight.imu.samples.back().t_ns;
  auto& frames = flight.cam.frames;
  frames.erase(std::remove_if(frames.begin(), frames.end(),
                              [&](const CameraFrame& f) { return f.t_ns <= imu_begin || f.t_ns > imu_end; }),
               frames.end());
  if (frames.empty()) throw std::runtime_error("preview: no frame within the IMU samples so far");

  check_cancel();
  const LocalFrame frame(flight.Origin());
  const fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, fusion::FusionOptions{}, nullptr);
  frames.erase(std::remove_if(frames.begin(), frames.end(),
                              [&](const CameraFrame& f) { return !traj.Covers(f.t_ns); }),
               frames.end());
  if (frames.empty()) throw std::runtime_error("preview: no frame within the fused trajectory yet");
  std::vector<Rigid3d> world_from_cam;
  for (const fusion::PoseWithCovariance& p : fusion::CameraPriors(flight, traj))
    world_from_cam.push_back(p.world_from_x);
  report.frames_used = static_cast<int>(world_from_cam.size());
  report.fuse_s = timer.ElapsedSeconds();

  const CameraModel& full = flight.cam.model;
  if (st != nullptr) {
    const GeodeticPoint& o = frame.origin();
    if (st->gsd_m != config.preview_gsd_m || st->camera_width != full.width || st->camera_height != full.height ||
        st->origin.lat_deg != o.lat_deg || st->origin.lon_deg != o.lon_deg || st->origin.height_m != o.height_m) {
      // A different flight or preview grid: start again.
      st->tiles.Clear();
      {
        std::lock_guard<std::mutex> lock(st->decoded_mu);
        st->decoded.clear();
        st->decoded_bytes = 0;
      }
      st->geometry = terrain::GridGeometry();
      st->heights.clear();
      st->measured.clear();
      st->scans_done = 0;
      st->window_returns = 0;
      st->pose_samples.clear();
      st->reduction = 0;
      st->origin = o;
      st->camera_width = full.width;
      st->camera_height = full.height;
      st->gsd_m = config.preview_gsd_m;
      report.incremental = false;
    }
  }

  check_cancel();
  const Timer terrain_timer;
  // Terrain: the radar so far, else a plane below the cameras.
  terrain::Terrain dtm = PreviewRadarTerrain(in, traj, st, &report);
  if (dtm.empty() || dtm.NumValidCells() == 0) {
    std::vector<double> z;
    terrain::Bounds2d b{1e300, 1e300, -1e300, -1e300};
    for (const Rigid3d& p : world_from_cam) {
      z.push_back(p.translation.z());
      b = {std::min(b.x_min_m, p.translation.x()), std::min(b.y_min_m, p.translation.y()),
           std::max(b.x_max_m, p.translation.x()), std::max(b.y_max_m, p.translation.y())};
    }
    std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
    const double margin = std::max(50.0, 3.0 * config.preview_agl_m);
    dtm = terrain::Terrain::Plane(
        z[z.size() / 2] - config.preview_agl_m,
        {b.x_min_m - margin, b.y_min_m - margin, b.x_max_m + margin, b.y_max_m + margin}, 5.0);
    report.terrain = "plane " + std::to_string(config.preview_agl_m) + " m below the cameras";
  }
  report.terrain_s = terrain_timer.ElapsedSeconds();

  // Decode frames reduced so that a reduced pixel is still finer than the
  // preview GSD (by 1.5x), in steps the JPEG decoder does for free.
  check_cancel();
  int f = 1;
  if (st != nullptr && st->reduction > 0) {
    f = st->reduction;
  } else {
    const double native_gsd_m = ortho::EstimateGsd(full, world_from_cam, dtm);
    if (std::isfinite(native_gsd_m) && native_gsd_m > 0) {
      for (int c : {2, 4, 8}) {
        if (c * native_gsd_m * 1.5 <= config.preview_gsd_m && full.width % c == 0 && full.height % c == 0)
          f = c;
      }
    }
  }
  report.reduction = f;
  const CameraModel camera = Reduced(full, f);
  ortho::FrameSource source;
  source.num_frames = frames.size();
  std::vector<std::string> paths;
  for (size_t i = 0; i < frames.size(); ++i) paths.push_back(flight.cam.FramePath(i));
  const auto decode = [f, camera](const std::string& path) {
    cv::Mat m = cv::imread(path, ImreadFlag(f));
    if (m.empty()) throw InputError(path, 0, "unreadable frame");
    if (m.cols != camera.width || m.rows != camera.height) {
      cv::resize(m, m, cv::Size(camera.width, camera.height), 0, 0, cv::INTER_AREA);
    }
    return ortho::FrameImageFromMat(m);
  };
  if (st != nullptr) st->decoded_hits = 0;
  source.load = [paths, decode, check_cancel, st](size_t i) {
    check_cancel();
    if (st == nullptr) return decode(paths[i]);
    return st->Load(paths[i], [&] { return decode(paths[i]); });
  };
  if (!flight.cam.mask_path.empty()) {
    cv::Mat mask = cv::imread(flight.cam.mask_path, cv::IMREAD_GRAYSCALE);
    if (mask.empty()) throw InputError(flight.cam.mask_path, 0, "unreadable mask");
    cv::resize(mask, mask, cv::Size(camera.width, camera.height), 0, 0, cv::INTER_NEAREST);
    source.mask = ortho::FrameImageFromMat(mask);
  }

  ortho::OrthoOptions o;
  o.gsd_m = config.preview_gsd_m;
  o.threads = 1;  // leave the other core to the caller's acquisition
  o.illumination.enabled = false;
  o.max_output_pixels = 50000000;  // a quick look; refuse absurd grids
  if (st != nullptr) {
    o.tile_px = IncrementalPreview::kTilePx;
    o.tiff.tile_size_px = IncrementalPreview::kTilePx / 2;
    o.tile_cache = &st->tiles;
    o.tile_cache_tolerance_gsd = IncrementalPreview::kToleranceGsd;
  }
  const Timer ortho_timer;
  const ortho::OrthoReport r = ortho::BuildOrthophoto(source, camera, world_from_cam, dtm, frame, o, out_tif);
  if (st != nullptr) st->reduction = f;
  report.ortho_s = ortho_timer.ElapsedSeconds();
  report.width = r.width;
  report.height = r.height;
  report.frame_loads = r.frame_loads;
  if (st != nullptr) report.frames_decoded = r.frame_loads - st->decoded_hits;
  else report.frames_decoded = r.frame_loads;
  report.ortho_geometry_s = r.geometry_s;
  report.ortho_tiles_s = r.tiles_s;
  report.ortho_write_s = r.write_s;
  report.tiles = r.tiles;
  report.tiles_processed = r.tiles_processed;
  report.tiles_rendered = st != nullptr ? r.tiles_rendered : r.tiles_processed;
  report.tiles_reused = r.tiles_reused;
  report.miss_absent = r.cache_miss_absent;
  report.miss_frames = r.cache_miss_frames;
  report.miss_pose = r.cache_miss_pose;
  report.miss_terrain = r.cache_miss_terrain;
  report.miss_other = r.cache_miss_options + r.cache_miss_gain;
  report.wall_s = timer.ElapsedSeconds();
  return report;
}

}  // namespace

std::string PreviewReport::Summary() const {
  return StrPrintf(
      "%dx%d px, tiles %zu rendered %zu reused of %zu (misses: new %zu, frames %zu, pose %zu, terrain %zu), "
      "%zu frames loaded (%zu decoded), terrain %s, %.3f s (fuse %.3f, terrain %.3f, ortho %.3f: geometry %.3f, "
      "tiles %.3f, write %.3f)",
      width, height, tiles_rendered, tiles_reused, tiles, miss_absent, miss_frames, miss_pose, miss_terrain,
      frame_loads, frames_decoded, terrain.c_str(), wall_s, fuse_s, terrain_s, ortho_s, ortho_geometry_s,
      ortho_tiles_s, ortho_write_s);
}

PreviewReport BuildPreview(Flight flight, const StreamConfig& config, const std::string& out_tif,
                           const std::atomic<bool>* cancel) {
  return Build(flight, config, out_tif, cancel, nullptr);
}

IncrementalPreview::IncrementalPreview() : state_(std::make_unique<State>()) {}
IncrementalPreview::~IncrementalPreview() = default;

PreviewReport IncrementalPreview::Build(const Flight& flight, const StreamConfig& config,
                                        const std::string& out_tif, const std::atomic<bool>* cancel) {
  return api::Build(flight, config, out_tif, cancel, state_.get());
}

void ExtendFlight(const Flight& grown, Flight* snapshot) {
  const bool prefix = snapshot->cam.frames.size() <= grown.cam.frames.size() &&
                      snapshot->imu.samples.size() <= grown.imu.samples.size() &&
                      snapshot->gnss.samples.size() <= grown.gnss.samples.size() &&
                      snapshot->radar.has_value() <= grown.radar.has_value() &&
                      (!snapshot->radar || (snapshot->radar->points.size() <= grown.radar->points.size() &&
                                            snapshot->radar->scans.size() <= grown.radar->scans.size()));
  if (!prefix || (snapshot->cam.frames.empty() && snapshot->imu.samples.empty())) {
    *snapshot = grown;
    return;
  }
  const auto append = [](const auto& from, auto* to) { to->insert(to->end(), from.begin() + to->size(), from.end()); };
  // The sensors' settings are fixed for a stream (StreamConfig): only the samples grow.
  append(grown.cam.frames, &snapshot->cam.frames);
  append(grown.imu.samples, &snapshot->imu.samples);
  append(grown.gnss.samples, &snapshot->gnss.samples);
  if (grown.radar) {
    if (!snapshot->radar) {
      snapshot->radar = grown.radar;  // (once: its settings and its returns so far)
    } else {
      append(grown.radar->points, &snapshot->radar->points);
      append(grown.radar->scans, &snapshot->radar->scans);
    }
  }
}

terrain::Terrain IncrementalPreview::KeptTerrain() const {
  if (state_->heights.empty()) return terrain::Terrain();
  return terrain::Terrain(state_->geometry, state_->heights);
}

size_t IncrementalPreview::CachedTiles() const { return state_->tiles.num_tiles(); }

}  // namespace api
}  // namespace orthofuse
