// orthofuse run INPUT OUT: the whole pipeline (pipeline/pipeline.h) from a
// flight folder to the orthophoto, with one progress line per stage.
//
// Output streams: progress lines and warnings on stderr (none with --quiet);
// on stdout the summary, or with --json the report.json document alone (so
// that `orthofuse run ... --json | jq` works).
#include <cstdio>
#include <string>

#include "args.h"
#include "commands.h"
#include "orthofuse/pipeline/pipeline.h"
#include "progress.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/log.h"

namespace orthofuse {
namespace cli {

int RunRun(int argc, char** argv) {
  ArgParser p(
      "orthofuse run INPUT OUT [options]",
      "Runs the whole pipeline on a flight folder: reads it, fuses GNSS/IMU into prior poses (EKF +\n"
      "smoother), builds the radar DTM (a plane without radar), extracts features, selects and matches\n"
      "the image pairs guided by the priors, reconstructs by incremental SfM with GNSS/attitude/terrain\n"
      "priors, fuses the SfM points into the DTM and builds the orthophoto. Writes into OUT (each file\n"
      "atomically; a failed run leaves the previous outputs in place):\n"
      "  ortho.tif, dtm.tif, trajectory.txt, prior_trajectory.txt, prior_sigmas.csv, sparse/,\n"
      "  points.ply, report.json (stage timings, counts, accuracy summaries, warnings).\n"
      "A folder of geotagged photos (no cam0/: DJI / senseFly / EXIF GPS JPEGs) is read by the photo\n"
      "front end instead (docs/photos.md): priors from EXIF/XMP, a ground plane, self-calibration.");
  p.Positional("INPUT", "flight folder (docs/flight_format.md) or folder of geotagged photos");
  p.Positional("OUT", "output folder (created if missing)");
  p.Option("--threads", "N", "worker threads for every stage (0 = all cores)", "0");
  p.Option("--seed", "N", "random seed of every randomised stage (RANSAC)", "1");
  p.Option("--features", "F", "orb | sift", "orb");
  p.Option("--max-features", "N", "keypoints per frame", "2000");
  p.Option("--fallback-below", "F",
           "redo extraction, matching and SfM with SIFT 4000 when fewer than this fraction of the frames "
           "register with ORB (0 = never)",
           "0.95");
  p.Option("--gsd", "M", "ortho pixel size, m (0 = native: median ground footprint of a pixel)", "0");
  p.Option("--epsg", "N", "ortho CRS (0 = WGS84 / UTM zone of the origin)", "0");
  p.Option("--plane-agl", "M", "without radar: ground plane M below the median camera height", "50");
  p.Flag("--self-calibrate", "refine focal length, principal point and distortion in the global BA");
  p.Flag("--no-ortho", "stop after the DTM (no ortho.tif)");
  p.Flag("--no-html", "do not write report.html");
  p.Flag("--json", "print report.json to stdout instead of the summary");
  p.Flag("--quiet", "no progress lines, no summary (errors only; --json still prints)");
  p.Flag("--verbose", "also print the debug log");
  if (!p.Parse(argc, argv)) return p.exit_code();
  const bool quiet = p.Has("--quiet"), json = p.Has("--json");
  SetLogLevel(p.Has("--verbose") ? LogLevel::kDebug : LogLevel::kWarning);
  if (quiet) SetLogLevel(LogLevel::kError);

  pipeline::PipelineOptions options;
  options.threads = static_cast<int>(p.GetInt("--threads", 0, 1024));
  options.seed = static_cast<uint64_t>(p.GetInt("--seed", 0, INT64_MAX));
  if (!feature::ParseFeatureKind(p.Get("--features"), &options.features.kind)) {
    throw UsageError{"option --features: '" + p.Get("--features") + "' is not orb or sift"};
  }
  options.features.max_features = static_cast<int>(p.GetInt("--max-features", 1, 1000000));
  options.feature_fallback_below_registered = p.GetDouble("--fallback-below", 0, 1);
  options.ortho.gsd_m = p.GetDouble("--gsd", 0, 100);
  options.ortho.epsg = static_cast<int>(p.GetInt("--epsg", 0, 32767));
  options.plane_agl_m = p.GetDouble("--plane-agl", 0.1, 1e4);
  options.write_ortho = !p.Has("--no-ortho");
  if (p.Has("--self-calibrate")) {
    options.sfm.global_ba.self_calibration.focal_length = true;
    options.sfm.global_ba.self_calibration.principal_point = true;
    options.sfm.global_ba.self_calibration.distortion = true;
  }
  options.write_html_report = !p.Has("--no-html");
  // A bar with ETA on a terminal, plain lines otherwise, nothing with --quiet.
  ProgressPrinter printer(ProgressPrinter::ModeFor(stderr, quiet));
  options.progress = [&printer](const pipeline::Progress& e) { printer.Update(e); };
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError(e);

  const pipeline::PipelineReport report = pipeline::Run(p.Get("INPUT"), p.Get("OUT"), options);
  printer.Finish();
  if (json) {
    std::fputs(report.ToJson().c_str(), stdout);
  } else if (!quiet) {
    std::fputs(report.Summary().c_str(), stdout);
    std::printf("wrote %s/{", p.Get("OUT").c_str());
    for (size_t i = 0; i < report.outputs.size(); ++i) {
      std::printf("%s%s", i ? ", " : "", report.outputs[i].c_str());
    }
    std::printf("}\n");
  }
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
