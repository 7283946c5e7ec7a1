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

#include "orthofuse/api/kept_radar_grid.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/fusion/windowed_fusion.h"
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

  // The kept radar DTM (kept_radar_grid.h).
  KeptRadarGrid grid;
  // The fusion of a window of samples (null until the first build).
  std::unique_ptr<fusion::WindowedFusion> fusion;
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

// The radar DTM for the preview: all scans (st == nullptr), else the kept
// grid updated with the window of new scans, their returns from `read` (or,
// when it is empty, from flight.radar's points). Empty terrain when there is
// no radar or too few returns so far.
terrain::Terrain PreviewRadarTerrain(const Flight& flight, const terrain::BodyPoseAt& pose, int64_t pose_end_t_ns,
                                     IncrementalPreview::State* st, const ScanReader& read, PreviewReport* report) {
  if (!flight.radar || flight.radar->scans.empty()) return terrain::Terrain();
  const RadarSensor& radar = *flight.radar;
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

  KeptRadarGrid::UpdateReport ur;
  const ScanReader reader = read ? read : ScanReader([&radar](size_t b, size_t e) { return ScanRange(radar, b, e); });
  terrain::Terrain dtm = st->grid.Update(radar, reader, pose, pose_end_t_ns, options, &ur);
  report->scans_gridded = ur.scans_gridded;
  report->scans_regridded = ur.scans_regridded;
  if (dtm.empty()) return dtm;
  report->terrain = "radar, kept grid (" + std::to_string(ur.scans_gridded) + " scans, " +
                    std::to_string(ur.window_returns) + " returns gridded now)";
  return dtm;
}
PreviewReport Build(const Flight& in, const StreamConfig& config, const std::string& out_tif,
                    const std::atomic<bool>* cancel, IncrementalPreview::State* st, const ScanReader& read) {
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
  // Frames the IMU does not cover yet cannot be fused (a windowed fusion's
  // samples start at its kept state: the frames before have kept priors).
  const double window_s = config.resident_imu_seconds / 2;
  const GeodeticPoint origin = flight.Origin();
  const bool same_origin = st != nullptr && st->gsd_m > 0 && st->origin.lat_deg == origin.lat_deg &&
                           st->origin.lon_deg == origin.lon_deg && st->origin.height_m == origin.height_m;
  if (st != nullptr && (!st->fusion || st->fusion->window_s() != window_s || !same_origin))
    st->fusion = std::make_unique<fusion::WindowedFusion>(window_s);
  const bool windowed = st != nullptr && st->fusion->ImuNeededFrom() != std::numeric_limits<int64_t>::min();
  const int64_t imu_begin = flight.imu.samples.front().t_ns, imu_end = flight.imu.samples.back().t_ns;
  auto& frames = flight.cam.frames;
  frames.erase(std::remove_if(frames.begin(), frames.end(),
                              [&](const CameraFrame& f) {
                                return (!windowed && f.t_ns <= imu_begin) || f.t_ns > imu_end;
                              }),
               frames.end());
  if (frames.empty()) throw std::runtime_error("preview: no frame within the IMU samples so far");

  check_cancel();
  const LocalFrame frame(flight.Origin());
  fusion::FusedTrajectory full_traj;  // BuildPreview's
  std::vector<std::optional<fusion::PoseWithCovariance>> priors;
  if (st != nullptr) {
    priors = st->fusion->Fuse(flight, frame, fusion::FusionOptions{}, nullptr);
  } else {
    full_traj = fusion::FuseFlight(flight, frame, fusion::FusionOptions{}, nullptr);
    for (const CameraFrame& f : frames) {
      if (full_traj.Covers(f.t_ns)) priors.push_back(fusion::SensorPose(full_traj, f.t_ns, flight.cam.body_from_cam));
      else priors.emplace_back();
    }
  }
  const fusion::FusedTrajectory& traj = st != nullptr ? st->fusion->trajectory() : full_traj;
  const terrain::BodyPoseAt pose = [&](int64_t t) -> std::optional<Rigid3d> {
    if (st != nullptr) return st->fusion->BodyPose(t);
    if (!full_traj.Covers(t)) return std::nullopt;
    return full_traj.WorldFromBody(t);
  };
  std::vector<Rigid3d> world_from_cam;
  {
    std::vector<CameraFrame> with_prior;
    for (size_t i = 0; i < frames.size(); ++i) {
      if (!priors[i]) continue;
      with_prior.push_back(frames[i]);
      world_from_cam.push_back(priors[i]->world_from_x);
    }
    frames = std::move(with_prior);
  }
  if (frames.empty()) throw std::runtime_error("preview: no frame within the fused trajectory yet");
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
      st->grid.Reset();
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
  terrain::Terrain dtm = PreviewRadarTerrain(in, pose, traj.end_t_ns(), st, read, &report);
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
  return Build(flight, config, out_tif, cancel, nullptr, nullptr);
}

IncrementalPreview::IncrementalPreview() : state_(std::make_unique<State>()) {}
IncrementalPreview::~IncrementalPreview() = default;

PreviewReport IncrementalPreview::Build(const Flight& flight, const StreamConfig& config,
                                        const std::string& out_tif, const std::atomic<bool>* cancel,
                                        const ScanReader& read) {
  return api::Build(flight, config, out_tif, cancel, state_.get(), read);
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

terrain::Terrain IncrementalPreview::KeptTerrain() const { return state_->grid.Current(); }

size_t IncrementalPreview::CachedTiles() const { return state_->tiles.num_tiles(); }

int64_t IncrementalPreview::ImuNeededFrom() const {
  return state_->fusion ? state_->fusion->ImuNeededFrom() : std::numeric_limits<int64_t>::min();
}

}  // namespace api
}  // namespace orthofuse
