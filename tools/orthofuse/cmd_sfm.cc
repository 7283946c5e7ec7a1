// orthofuse sfm FLIGHT OUT: fused priors + radar DTM + keypoints and matches
// -> incremental SfM with bundle adjustment -> trajectory, COLMAP model,
// points, summary.
//
// The stages are the pipeline's (pipeline/pipeline.h): LoadFlightSurvey
// (read, GNSS/IMU fusion, radar DTM or a plane), ExtractAndMatch (features,
// pair selection, prior-guided matching) and Reconstruct (priors, mapper),
// then the writers of sfm/reconstruction_io.h and summary.json.
//
// --synthetic-observations TRUTH replaces extraction and matching by
// keypoints and matches synthesised (sfm/synthetic.h) on the true camera
// poses of the truth folder `orthofuse simulate` writes: the mapper alone,
// on observations with known noise.
#include <cstdio>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "orthofuse/pipeline/pipeline.h"
#include "orthofuse/sfm/reconstruction_io.h"
#include "orthofuse/sfm/synthetic.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace cli {
namespace {

// Keypoints and matches synthesised on the truth poses (no extraction).
pipeline::Observations SyntheticObservations(const Flight& flight, const std::string& truth_dir, int features,
                                             uint64_t seed, std::string* what) {
  const sim::LoadedTruth truth = sim::LoadTruth(truth_dir);
  if (truth.truth.world_from_cam.size() != flight.cam.frames.size()) {
    throw InputError(truth_dir + "/camera_poses.txt", 0,
                     "has " + std::to_string(truth.truth.world_from_cam.size()) + " poses, the flight " +
                         std::to_string(flight.cam.frames.size()) + " frames");
  }
  sfm::SyntheticObservationOptions options;
  options.seed = seed;
  options.features_per_frame = features;
  const sim::Scene* scene = truth.scene.get();
  sfm::SyntheticObservations s = sfm::SynthesizeObservations(
      flight.cam.model, truth.truth.world_from_cam,
      [scene](double x, double y) { return scene->GroundHeight(x, y); }, options);
  pipeline::Observations obs;
  obs.features = std::move(s.features);
  obs.matches = std::move(s.matches);
  *what = "synthetic keypoints and matches from " + truth_dir + " (" + std::to_string(obs.matches.size()) +
          " pairs, " + std::to_string(s.num_outlier_matches) + " wrong matches)";
  return obs;
}

}  // namespace

int RunSfm(int argc, char** argv) {
  ArgParser p(
      "orthofuse sfm FLIGHT OUT [options]",
      "Reconstructs the flight: fuses GNSS/IMU into prior poses, builds the radar DTM (a plane without\n"
      "radar), extracts features, selects and matches the image pairs guided by the priors, then runs\n"
      "sequential incremental SfM: every frame starts from its fused pose, is refined by PnP-RANSAC on\n"
      "the points of the frames before it, new points are triangulated (weak ones on the radar DTM),\n"
      "local bundle adjustment runs over a sliding window and a global one at the end, with GNSS\n"
      "antenna and attitude priors (the result is in the flight's ENU world frame, no alignment\n"
      "needed). Writes OUT/trajectory.txt (TUM, camera to world, every frame: unregistered ones keep\n"
      "their prior), OUT/sparse/{cameras,images,points3D}.txt (COLMAP text), OUT/points.ply and\n"
      "OUT/summary.json (registered frames, points, track length, reprojection RMSE, prior residuals).");
  p.Positional("FLIGHT", "flight folder (docs: flight_format.md)");
  p.Positional("OUT", "output folder (created if missing)");
  p.Option("--features", "F", "orb | sift", "orb");
  p.Option("--max-features", "N", "keypoints per frame", "2000");
  p.Option("--synthetic-observations", "TRUTH",
           "synthesise keypoints and matches from the truth folder of 'orthofuse simulate' (no extraction)");
  p.Option("--synthetic-features", "N", "with --synthetic-observations: keypoints per frame", "2000");
  p.Option("--seed", "N", "random seed (RANSAC, synthetic observations)", "1");
  p.Option("--threads", "N", "threads", "2");
  p.Option("--plane-agl", "M", "without radar: ground plane M below the median camera height", "50");
  p.Flag("--no-terrain",
         "do not use the radar DTM in SfM (weak points, height residuals); matching still does");
  p.Flag("--self-calibrate", "refine focal length, principal point and distortion in the global BA");
  p.Flag("--verbose", "also print the debug log (every BA, every failed PnP)");
  p.Flag("--quiet", "print errors only");
  if (!p.Parse(argc, argv)) return p.exit_code();
  if (p.Has("--verbose")) SetLogLevel(LogLevel::kDebug);
  if (p.Has("--quiet")) SetLogLevel(LogLevel::kError);
  const bool quiet = p.Has("--quiet");

  pipeline::PipelineOptions options;
  options.seed = static_cast<uint64_t>(p.GetInt("--seed", 0, INT64_MAX));
  options.threads = static_cast<int>(p.GetInt("--threads", 1, 64));
  if (!feature::ParseFeatureKind(p.Get("--features"), &options.features.kind)) {
    throw UsageError{"option --features: '" + p.Get("--features") + "' is not orb or sift"};
  }
  options.features.max_features = static_cast<int>(p.GetInt("--max-features", 1, 1000000));
  options.plane_agl_m = p.GetDouble("--plane-agl", 0.1, 1e4);
  if (!quiet) options.progress = pipeline::PlainProgressPrinter(stderr);
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("PipelineOptions: " + e);
  const std::string synthetic = p.Has("--synthetic-observations") ? p.Get("--synthetic-observations") : "";
  const int synthetic_features = static_cast<int>(p.GetInt("--synthetic-features", 10, 100000));

  const Timer timer;
  pipeline::PipelineReport report;
  pipeline::Survey survey = pipeline::LoadFlightSurvey(p.Get("FLIGHT"), options, &report);
  survey.self_calibrate = p.Has("--self-calibrate");
  for (const std::string& w : survey.warnings) ORTHOFUSE_LOG(kWarning, w);
  pipeline::Observations obs;
  if (synthetic.empty()) {
    obs = pipeline::ExtractAndMatch(survey, options, &report);
  } else {
    std::string what;
    obs = SyntheticObservations(survey.flight, synthetic, synthetic_features, options.seed, &what);
    ORTHOFUSE_LOG(kInfo, what);
  }
  // The mapper takes the terrain prior only from a radar DTM.
  if (p.Has("--no-terrain")) survey.terrain_source = pipeline::TerrainSource::kNone;
  const pipeline::SparseModel model = pipeline::Reconstruct(survey, std::move(obs), options, &report);

  // Outputs.
  const std::string out = p.Get("OUT");
  MakeDirectories(out);
  sfm::WriteTumTrajectory(model.reconstruction, survey.frame, out + "/trajectory.txt");
  sfm::WriteColmapText(model.reconstruction, out + "/sparse");
  sfm::WritePointsPly(model.reconstruction, survey.frame, out + "/points.ply");
  WriteTextFileAtomically(out + "/summary.json", model.summary.ToJson());
  if (!quiet) {
    std::printf("%s", model.summary.Summary().c_str());
    std::printf("wrote %s/{trajectory.txt, sparse/, points.ply, summary.json} (%.3f s total)\n", out.c_str(),
                timer.ElapsedSeconds());
  }
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
