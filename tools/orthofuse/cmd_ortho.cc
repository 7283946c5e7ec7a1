// orthofuse ortho FLIGHT OUT: orthophoto GeoTIFF from camera poses and a terrain.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "orthofuse/ortho/ortho_terrain.h"
#include "orthofuse/ortho/orthophoto.h"
#include "orthofuse/ortho/tum.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace cli {
namespace {

bool Exists(const std::string& path) {
  std::error_code ec;
  return std::filesystem::exists(path, ec);
}

// A horizontal plane at world height z under the registered cameras, wide
// enough for their footprints.
terrain::Terrain PlaneUnderCameras(const std::vector<Rigid3d>& poses, double z) {
  terrain::Bounds2d b{1e300, 1e300, -1e300, -1e300};
  double top = z;
  for (const Rigid3d& p : poses) {
    if (!p.translation.allFinite()) continue;
    b = {std::min(b.x_min_m, p.translation.x()), std::min(b.y_min_m, p.translation.y()),
         std::max(b.x_max_m, p.translation.x()), std::max(b.y_max_m, p.translation.y())};
    top = std::max(top, p.translation.z());
  }
  if (!b.Valid()) throw std::runtime_error("no frame has a pose");
  const double margin = std::max(50.0, 2.0 * (top - z));
  return terrain::Terrain::Plane(
      z, {b.x_min_m - margin, b.y_min_m - margin, b.x_max_m + margin, b.y_max_m + margin}, 5.0);
}

}  // namespace

int RunOrtho(int argc, char** argv) {
  ArgParser p(
      "orthofuse ortho FLIGHT OUT [--trajectory TUM] [--dtm DTM.tif | --plane Z | --plane-agl M] [--gsd M]\n"
      "                       [--epsg N] [options]",
      "Builds the orthophoto of a flight: every frame draped over the terrain with its pose, best view\n"
      "per cell (the most vertical line of sight), exposure and vignetting normalised across frames,\n"
      "seams feathered, resampled on a north-up grid in WGS84 / UTM of the flight origin (or --epsg)\n"
      "at the native GSD (or --gsd). Writes OUT/ortho.tif: RGBA (alpha = coverage), tiled, deflate,\n"
      "internal overviews.\n"
      "Poses: --trajectory, else OUT/trajectory.txt (orthofuse sfm), else OUT/prior_trajectory.txt\n"
      "(orthofuse fuse): TUM camera-to-world; frames without a pose are left out.\n"
      "Terrain: --dtm (a DTM GeoTIFF with ellipsoidal heights, as orthofuse terrain writes), --plane\n"
      "(world height z, m) or --plane-agl (m below the median camera height), else OUT/dtm.tif, else\n"
      "the flight's radar with poses interpolated between frames.");
  p.Positional("FLIGHT", "flight folder (docs/flight_format.md)");
  p.Positional("OUT", "output folder (created); ortho.tif is written there");
  p.Option("--trajectory", "TUM", "camera poses (t tx ty tz qx qy qz qw, world_from_cam)");
  p.Option("--dtm", "FILE", "terrain GeoTIFF (float32, ellipsoidal heights)");
  p.Option("--plane", "Z", "flat terrain at world height Z (m, ENU up from the origin)");
  p.Option("--plane-agl", "M", "flat terrain M metres below the median camera height");
  p.Option("--gsd", "M", "output pixel size in metres (default: median ground footprint of a pixel)", "0");
  p.Option("--epsg", "N", "output CRS (default: WGS84 / UTM zone of the origin)", "0");
  p.Option("--feather", "PX", "seam cross-fade width, output pixels (0 = hard seams)", "16");
  p.Flag("--no-illumination", "do not normalise exposure and vignetting");
  p.Flag("--no-pre-blur", "no anti-aliasing blur when the GSD is coarser than the frames");
  p.Option("--deflate", "LEVEL", "deflate level 1 (fast) .. 9 (small)", "1");
  p.Flag("--no-overviews", "no internal overviews");
  p.Option("--cache-frames", "N", "decoded frames kept in memory",
           std::to_string(ortho::OrthoOptions().max_cached_frames));
  p.Option("--threads", "N", "worker threads (0 = all cores)", "0");
  if (!p.Parse(argc, argv)) return p.exit_code();

  Timer timer;
  const std::string out_dir = p.Get("OUT");
  ortho::OrthoOptions opt;
  opt.gsd_m = p.GetDouble("--gsd", 0, 100);
  opt.epsg = static_cast<int>(p.GetInt("--epsg", 0, 32767));
  opt.feather_px = p.GetDouble("--feather", 0, 1000);
  opt.illumination.enabled = !p.Has("--no-illumination");
  opt.pre_blur = !p.Has("--no-pre-blur");
  opt.tiff.deflate_level = static_cast<int>(p.GetInt("--deflate", 1, 9));
  opt.tiff.overview_levels = p.Has("--no-overviews") ? 0 : -1;
  opt.max_cached_frames = static_cast<int>(p.GetInt("--cache-frames", 1, 100000));
  opt.threads = static_cast<int>(p.GetInt("--threads", 0, 1024));
  const int terrain_sources = p.Has("--dtm") + p.Has("--plane") + p.Has("--plane-agl");
  if (terrain_sources > 1) throw UsageError{"give at most one of --dtm, --plane, --plane-agl"};
  if (std::string e = opt.Validate(); !e.empty()) throw OptionsError(e);

  const Flight flight = ReadFlight(p.Get("FLIGHT"));
  for (const std::string& w : flight.warnings)
    std::fprintf(stderr, "orthofuse ortho: warning: %s\n", w.c_str());

  // Poses.
  std::string tum_path = p.Get("--trajectory");
  if (tum_path.empty()) {
    for (const char* name : {"trajectory.txt", "prior_trajectory.txt"}) {
      if (Exists(out_dir + "/" + name)) {
        tum_path = out_dir + "/" + name;
        break;
      }
    }
  }
  if (tum_path.empty()) {
    throw UsageError{
        "no camera poses: pass --trajectory TUM (orthofuse fuse / sfm write OUT/prior_trajectory.txt"
        " / OUT/trajectory.txt)"};
  }
  const ortho::TumTrajectory tum = ortho::ReadTumTrajectory(tum_path);
  // World frame: the one the trajectory names, else the flight's.
  const LocalFrame frame(tum.origin ? *tum.origin : flight.Origin());
  std::vector<int64_t> t_ns;
  for (const CameraFrame& f : flight.cam.frames) t_ns.push_back(f.t_ns);
  const std::vector<Rigid3d> poses = ortho::PosesAtTimes(tum, t_ns);
  const size_t with_pose =
      std::count_if(poses.begin(), poses.end(), [](const Rigid3d& r) { return r.translation.allFinite(); });
  if (with_pose == 0) {
    throw InputError(tum_path, 0, "no pose matches a frame time of the flight (within 1 ms)");
  }

  // Terrain.
  terrain::Terrain terrain;
  std::string terrain_what;
  if (p.Has("--dtm")) {
    terrain = ortho::TerrainFromDtmGeoTiff(p.Get("--dtm"), frame);
    terrain_what = p.Get("--dtm");
  } else if (p.Has("--plane")) {
    terrain = PlaneUnderCameras(poses, p.GetDouble("--plane", -1e4, 1e4));
    terrain_what = "plane z = " + p.Get("--plane") + " m";
  } else if (p.Has("--plane-agl")) {
    std::vector<double> z;
    for (const Rigid3d& r : poses) {
      if (r.translation.allFinite()) z.push_back(r.translation.z());
    }
    std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
    const double agl = p.GetDouble("--plane-agl", 0.1, 1e4);
    terrain = PlaneUnderCameras(poses, z[z.size() / 2] - agl);
    terrain_what = "plane " + p.Get("--plane-agl") + " m below the cameras";
  } else if (Exists(out_dir + "/dtm.tif")) {
    terrain = ortho::TerrainFromDtmGeoTiff(out_dir + "/dtm.tif", frame);
    terrain_what = out_dir + "/dtm.tif";
  } else if (flight.radar) {
    terrain::RadarTerrainReport rr;
    terrain = ortho::RadarTerrainFromCameraPoses(flight, poses, {}, 3.0, &rr);
    terrain_what = "radar (" + std::to_string(rr.points_gated) + " returns)";
  } else {
    throw UsageError{"no terrain: the flight has no radar; pass --dtm, --plane or --plane-agl"};
  }

  MakeDirectories(out_dir);
  const std::string out_tif = out_dir + "/ortho.tif";
  const ortho::OrthoReport report = ortho::BuildOrthophoto(
      ortho::FramesFromFlight(flight.cam), flight.cam.model, poses, terrain, frame, opt, out_tif);
  std::printf("ortho: %s: %zu of %zu frames with a pose (%s), terrain %s\n", flight.name.c_str(), with_pose,
              poses.size(), tum_path.c_str(), terrain_what.c_str());
  std::printf("%s\n", report.Summary().c_str());
  std::printf("wrote %s (%.1f s in all)\n", out_tif.c_str(), timer.ElapsedSeconds());
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
