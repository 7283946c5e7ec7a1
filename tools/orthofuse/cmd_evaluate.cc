// orthofuse evaluate --truth DIR/truth OUT: an output folder against a simulated flight's truth.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <sstream>
#include <string>

#include "args.h"
#include "commands.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/evaluate.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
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

// JSON number (null for NaN / inf).
std::string Num(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

std::string Quote(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') o += '\\';
    if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      o += buf;
      continue;
    }
    o += c;
  }
  return o + "\"";
}

std::string AteJson(const std::string& file, const ortho::AteResult& a) {
  std::ostringstream j;
  j << "{\"file\": " << Quote(file) << ", \"matched\": " << a.matched << ", \"rms_m\": " << Num(a.rms_m)
    << ", \"rms_horizontal_m\": " << Num(a.rms_horizontal_m)
    << ", \"rms_vertical_m\": " << Num(a.rms_vertical_m) << ", \"max_m\": " << Num(a.max_m)
    << ", \"rms_rotation_deg\": " << Num(a.rms_rotation_deg) << "}";
  return j.str();
}

}  // namespace

int RunEvaluate(int argc, char** argv) {
  ArgParser p(
      "orthofuse evaluate --truth DIR/truth OUT [--flight DIR] [--patch PX] [--search PX]",
      "Compares an output folder with a simulated flight's truth (orthofuse simulate) and writes\n"
      "OUT/evaluation.json:\n"
      "  ortho.tif: geolocation error (NCC of 64x64 patches against the truth texture rendered on the\n"
      "             same map grid, sub-pixel peak; RMS and p95 in GSD and metres; low-texture and\n"
      "             ambiguous patches skipped) and coverage of the flown footprint;\n"
      "  dtm.tif: height error against the bare earth;\n"
      "  trajectory.txt / prior_trajectory.txt: camera position and rotation error (ATE, no alignment).\n"
      "Files that are absent are skipped; at least one must be present.");
  p.Positional("OUT", "output folder to evaluate");
  p.Option("--truth", "DIR", "truth folder of the simulated flight (DIR/truth from orthofuse simulate)");
  p.Option("--flight", "DIR", "the simulated flight folder, for the camera model (default: TRUTH/../flight)");
  p.Option("--patch", "PX", "geolocation patch side, px", "64");
  p.Option("--search", "PX", "geolocation search radius, px", "8");
  if (!p.Parse(argc, argv)) return p.exit_code();
  if (!p.Has("--truth") || p.Get("--truth").empty()) throw UsageError{"--truth DIR is required"};

  Timer timer;
  const std::string out_dir = p.Get("OUT");
  const std::string truth_dir = p.Get("--truth");
  const sim::LoadedTruth truth = sim::LoadTruth(truth_dir);
  const LocalFrame frame(truth.options.origin);
  std::ostringstream json;
  json << "{\n  \"truth\": " << Quote(truth_dir) << ",\n  \"output\": " << Quote(out_dir);
  int evaluated = 0;

  const std::string ortho_path = out_dir + "/ortho.tif";
  if (Exists(ortho_path)) {
    ++evaluated;
    const ortho::OrthoImage ortho = ortho::OrthoFromGeoTiff(io::ReadGeoTiff(ortho_path), ortho_path);
    const ortho::MapProjection proj(frame, ortho.geo.epsg);
    ortho::GeolocationOptions go;
    go.patch_px = static_cast<int>(p.GetInt("--patch", 8, 1024));
    go.search_px = static_cast<int>(p.GetInt("--search", 2, 256));
    const ortho::GeolocationResult g = ortho::EvaluateGeolocation(ortho, proj, *truth.scene, go);
    const double gsd = ortho.geo.pixel_size_m;
    std::printf("ortho %s: %d x %d px, GSD %.4f m, EPSG:%d\n", ortho_path.c_str(), ortho.width, ortho.height,
                gsd, ortho.geo.epsg);
    std::printf(
        "  geolocation: rms %.3f GSD (%.4f m), p95 %.3f GSD (%.4f m), max %.3f GSD, bias E %.4f N %.4f m, "
        "%zu of %zu patches\n",
        g.rms_px, g.rms_m, g.p95_px, g.p95_m, g.max_px, g.mean_east_m, g.mean_north_m, g.patches_used,
        g.patches_tried);
    json << ",\n  \"ortho\": {\"file\": " << Quote(ortho_path) << ", \"width\": " << ortho.width
         << ", \"height\": " << ortho.height << ", \"gsd_m\": " << Num(gsd)
         << ", \"epsg\": " << ortho.geo.epsg
         << ",\n    \"geolocation\": {\"patches_tried\": " << g.patches_tried
         << ", \"patches_used\": " << g.patches_used << ", \"rms_gsd\": " << Num(g.rms_px)
         << ", \"p95_gsd\": " << Num(g.p95_px) << ", \"max_gsd\": " << Num(g.max_px)
         << ", \"rms_m\": " << Num(g.rms_m) << ", \"p95_m\": " << Num(g.p95_m)
         << ", \"bias_east_m\": " << Num(g.mean_east_m) << ", \"bias_north_m\": " << Num(g.mean_north_m)
         << "}";
    // Coverage needs the camera model of the simulated flight.
    const std::string flight_dir =
        p.Has("--flight") ? p.Get("--flight") : (std::filesystem::path(truth_dir) / ".." / "flight").string();
    if (Exists(flight_dir)) {
      FlightReadOptions ro;
      ro.check_frames = false;
      const Flight flight = ReadFlight(flight_dir, ro);
      const ortho::CoverageResult c =
          ortho::EvaluateCoverage(ortho, proj, *truth.scene, flight.cam.model, truth.truth.world_from_cam, 4);
      std::printf("  coverage: %.2f %% of the flown footprint (%.0f m^2)\n", 100.0 * c.fraction,
                  c.footprint_area_m2);
      json << ",\n    \"coverage\": {\"fraction\": " << Num(c.fraction)
           << ", \"footprint_area_m2\": " << Num(c.footprint_area_m2) << "}";
    } else {
      std::printf("  coverage: skipped (no flight folder %s for the camera model; pass --flight)\n",
                  flight_dir.c_str());
      json << ",\n    \"coverage\": null";
    }
    json << "}";
  }

  const std::string dtm_path = out_dir + "/dtm.tif";
  if (Exists(dtm_path)) {
    ++evaluated;
    const io::GeoTiffRaster dtm = io::ReadGeoTiff(dtm_path);
    const ortho::MapProjection proj(frame, dtm.geo.epsg);
    const ortho::DtmErrorResult d = ortho::EvaluateDtm(dtm, proj, *truth.scene);
    std::printf("dtm %s: %zu cells, error mean %.3f m, rms %.3f m, p95 |e| %.3f m, max |e| %.3f m\n",
                dtm_path.c_str(), d.cells, d.mean_m, d.rms_m, d.p95_abs_m, d.max_abs_m);
    json << ",\n  \"dtm\": {\"file\": " << Quote(dtm_path) << ", \"cells\": " << d.cells
         << ", \"mean_m\": " << Num(d.mean_m) << ", \"rms_m\": " << Num(d.rms_m)
         << ", \"p95_abs_m\": " << Num(d.p95_abs_m) << ", \"max_abs_m\": " << Num(d.max_abs_m) << "}";
  }

  for (const char* name : {"trajectory", "prior_trajectory"}) {
    const std::string path = out_dir + "/" + name + ".txt";
    if (!Exists(path)) continue;
    ++evaluated;
    const ortho::TumTrajectory tum = ortho::ReadTumTrajectory(path);
    const ortho::AteResult a = ortho::EvaluateTrajectory(tum, truth.truth, frame);
    std::printf(
        "%s %s: %zu poses matched, ATE rms %.4f m (horizontal %.4f, vertical %.4f), max %.4f m, "
        "rotation rms %.4f deg\n",
        name, path.c_str(), a.matched, a.rms_m, a.rms_horizontal_m, a.rms_vertical_m, a.max_m,
        a.rms_rotation_deg);
    json << ",\n  \"" << name << "\": " << AteJson(path, a);
  }
  if (evaluated == 0) {
    throw InputError(out_dir, 0,
                     "nothing to evaluate (no ortho.tif, dtm.tif, trajectory.txt or prior_trajectory.txt)");
  }
  json << "\n}\n";
  WriteTextFileAtomically(out_dir + "/evaluation.json", json.str());
  std::printf("wrote %s/evaluation.json (%.1f s)\n", out_dir.c_str(), timer.ElapsedSeconds());
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
