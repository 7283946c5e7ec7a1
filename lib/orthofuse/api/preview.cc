#include "orthofuse/api/preview.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <stdexcept>
#include <vector>

#include "orthofuse/fusion/fusion.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/opencv_frames.h"
#include "orthofuse/ortho/orthophoto.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace api {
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

}  // namespace

PreviewReport BuildPreview(Flight flight, const StreamConfig& config, const std::string& out_tif,
                           const std::atomic<bool>* cancel) {
  Timer timer;
  const auto check_cancel = [cancel] {
    if (cancel != nullptr && cancel->load(std::memory_order_relaxed)) throw PreviewCancelled();
  };
  PreviewReport report;
  if (flight.imu.samples.size() < 2) throw std::runtime_error("preview: fewer than 2 IMU samples so far");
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

  check_cancel();
  // Terrain: the radar so far, else a plane below the cameras.
  terrain::Terrain dtm;
  if (flight.radar && !flight.radar->scans.empty()) {
    try {
      terrain::RadarTerrainReport rr;
      dtm = terrain::BuildRadarTerrain(
          *flight.radar,
          [&](int64_t t) -> std::optional<Rigid3d> {
            if (!traj.Covers(t)) return std::nullopt;
            return traj.WorldFromBody(t);
          },
          terrain::RadarTerrainOptions{}, &rr);
      report.terrain = "radar (" + std::to_string(rr.points_gated) + " returns)";
    } catch (const std::exception&) {
      dtm = terrain::Terrain();  // too few returns so far: the plane below
    }
  }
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

  // Decode frames reduced so that a reduced pixel is still finer than the
  // preview GSD (by 1.5x), in steps the JPEG decoder does for free.
  check_cancel();
  const CameraModel& full = flight.cam.model;
  const double native_gsd_m = ortho::EstimateGsd(full, world_from_cam, dtm);
  int f = 1;
  if (std::isfinite(native_gsd_m) && native_gsd_m > 0) {
    for (int c : {2, 4, 8}) {
      if (c * native_gsd_m * 1.5 <= config.preview_gsd_m && full.width % c == 0 && full.height % c == 0)
        f = c;
    }
  }
  report.reduction = f;
  const CameraModel camera = Reduced(full, f);
  ortho::FrameSource source;
  source.num_frames = frames.size();
  std::vector<std::string> paths;
  for (size_t i = 0; i < frames.size(); ++i) paths.push_back(flight.cam.FramePath(i));
  source.load = [paths, f, camera, check_cancel](size_t i) {
    check_cancel();
    cv::Mat m = cv::imread(paths[i], ImreadFlag(f));
    if (m.empty()) throw InputError(paths[i], 0, "unreadable frame");
    if (m.cols != camera.width || m.rows != camera.height) {
      cv::resize(m, m, cv::Size(camera.width, camera.height), 0, 0, cv::INTER_AREA);
    }
    return ortho::FrameImageFromMat(m);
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
  const ortho::OrthoReport r = ortho::BuildOrthophoto(source, camera, world_from_cam, dtm, frame, o, out_tif);
  report.width = r.width;
  report.height = r.height;
  report.wall_s = timer.ElapsedSeconds();
  return report;
}

}  // namespace api
}  // namespace orthofuse
