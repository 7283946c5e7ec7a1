// orthofuse terrain FLIGHT OUT: radar DTM -> OUT/dtm.tif.
#include <algorithm>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/terrain/dtm_geotiff.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace cli {
namespace {

constexpr char kDtmFile[] = "dtm.tif";

// Without radar: a horizontal plane `agl_m` below the median body height
// over the camera frames, covering the frames' positions plus `margin_m`.
terrain::Terrain GroundPlane(const Flight& flight, const fusion::FusedTrajectory& trajectory, double agl_m,
                             double margin_m) {
  std::vector<double> z;
  terrain::Bounds2d b{1e300, 1e300, -1e300, -1e300};
  for (const CameraFrame& f : flight.cam.frames) {
    if (!trajectory.Covers(f.t_ns)) continue;
    const Eigen::Vector3d p = trajectory.WorldFromBody(f.t_ns).translation;
    z.push_back(p.z());
    b = {std::min(b.x_min_m, p.x()), std::min(b.y_min_m, p.y()), std::max(b.x_max_m, p.x()),
         std::max(b.y_max_m, p.y())};
  }
  if (z.empty()) throw std::runtime_error("the fused trajectory covers no camera frame");
  std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
  b = {b.x_min_m - margin_m, b.y_min_m - margin_m, b.x_max_m + margin_m, b.y_max_m + margin_m};
  return terrain::Terrain::Plane(z[z.size() / 2] - agl_m, b, 10.0);
}

}  // namespace

int RunTerrain(int argc, char** argv) {
  ArgParser p(
      "orthofuse terrain FLIGHT OUT [options]",
      "Builds the terrain model (DTM) of a flight from its downward radar: every return to the world\n"
      "frame with the fused GNSS/IMU pose of its scan, gating, voxel downsampling, outlier removal,\n"
      "a low-percentile grid with ground filtering and IDW fill. Writes OUT/dtm.tif: float32 GeoTIFF,\n"
      "WGS84 / UTM (zone of the flight origin), WGS84 ellipsoidal heights, nodata -9999 where the\n"
      "radar saw nothing within reach. Without radar0 it fails unless --plane-agl gives the flight\n"
      "height above ground for a flat fallback.");
  p.Positional("FLIGHT", "flight folder (docs: flight_format.md)");
  p.Positional("OUT", "output folder (created if missing)");
  p.Option("--cell", "M", "DTM cell size, m", "1.0");
  p.Option("--percentile", "P", "height percentile taken per cell (ground, not canopy), %", "30");
  p.Option("--max-fill", "M", "fill empty cells up to M from data; farther cells are nodata", "10");
  p.Option("--max-off-nadir", "DEG", "drop radar returns farther than DEG from the vertical", "40");
  p.Option("--min-snr", "DB", "drop radar returns weaker than DB (default: keep all)");
  p.Option("--plane-agl", "M", "without radar: write a flat DTM M below the median flight height");
  p.Flag("--quiet", "print errors only");
  if (!p.Parse(argc, argv)) return p.exit_code();
  if (p.Has("--quiet")) SetLogLevel(LogLevel::kError);

  terrain::RadarTerrainOptions options;
  options.grid.cell_m = p.GetDouble("--cell", 0.05, 100);
  options.grid.ground_percentile = p.GetDouble("--percentile", 0, 100);
  options.grid.max_fill_distance_m = p.GetDouble("--max-fill", 0, 10000);
  options.gating.max_off_nadir_deg = p.GetDouble("--max-off-nadir", 1, 90);
  if (p.Has("--min-snr")) options.gating.min_snr_db = p.GetDouble("--min-snr", -1000, 1000);
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("RadarTerrainOptions: " + e);

  const Timer timer;
  FlightReadOptions read_options;
  read_options.check_frames = false;  // the terrain does not need the pixels
  const Flight flight = ReadFlight(p.Get("FLIGHT"), read_options);
  const LocalFrame frame(flight.Origin());
  fusion::FusionReport fusion_report;
  const fusion::FusedTrajectory trajectory =
      fusion::FuseFlight(flight, frame, fusion::FusionOptions(), &fusion_report);

  terrain::Terrain dtm;
  std::string what;
  if (flight.radar) {
    terrain::RadarTerrainReport report;
    dtm = terrain::BuildRadarTerrain(
        *flight.radar,
        [&](int64_t t_ns) -> std::optional<Rigid3d> {
          if (!trajectory.Covers(t_ns)) return std::nullopt;
          return trajectory.WorldFromBody(t_ns);
        },
        options, &report);
    what = report.Summary();
    if (dtm.NumValidCells() == 0) {
      throw InputError(flight.root + "/radar0/data.csv", 0,
                       "no radar return survived gating and filtering (" + what + ")");
    }
  } else if (p.Has("--plane-agl")) {
    const double agl_m = p.GetDouble("--plane-agl", 0, 10000);
    dtm = GroundPlane(flight, trajectory, agl_m, 100.0);
    what = "no radar0: flat DTM " + std::to_string(agl_m) + " m below the median flight height";
    ORTHOFUSE_LOG(kWarning, what);
  } else {
    throw InputError(flight.root + "/radar0", 0,
                     "missing: the terrain comes from the radar (pass --plane-agl M for a flat DTM instead)");
  }

  const std::string out = p.Get("OUT");
  MakeDirectories(out);
  terrain::DtmExportOptions export_options;
  const std::string path = out + "/" + kDtmFile;
  terrain::WriteDtmGeoTiff(path, dtm, frame, export_options);
  if (!p.Has("--quiet")) {
    const terrain::GridGeometry& g = dtm.geometry();
    std::printf("%s\n%s\n", fusion_report.Summary().c_str(), what.c_str());
    std::printf(
        "wrote %s: %d x %d cells of %.2f m (world), EPSG:%d, heights %.2f..%.2f m above the origin "
        "(%.3f s total)\n",
        path.c_str(), g.cols, g.rows, g.cell_m, frame.utm_zone().Epsg(), dtm.min_height_m(),
        dtm.max_height_m(), timer.ElapsedSeconds());
  }
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
