// orthofuse sfm FLIGHT OUT: fused priors + radar DTM + keypoints and matches
// -> incremental SfM with bundle adjustment -> trajectory, COLMAP model,
// points, summary.
//
// Stages: ReadFlight; FuseFlight + CameraPriors (GNSS/IMU EKF); the radar DTM
// (terrain::BuildRadarTerrain on the fused trajectory) unless --no-terrain or
// no radar0; keypoints and verified matches; sfm::MakeImagePriors +
// MakeReconstruction; sfm::IncrementalMapper; the writers of
// sfm/reconstruction_io.h and summary.json.
//
// Keypoints and matches: feature extraction and prior-guided matching are not
// in this tree yet (branch `match`); until they are wired into
// ObtainObservations below, the command needs --synthetic-observations TRUTH,
// the truth folder `orthofuse simulate` writes next to the flight, from which
// it synthesises keypoints and matches (sfm/synthetic.h) on the true camera
// poses. Everything else (priors, DTM, mapper, outputs) is the real pipeline.
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sfm/incremental_mapper.h"
#include "orthofuse/sfm/reconstruction_io.h"
#include "orthofuse/sfm/sensor_priors.h"
#include "orthofuse/sfm/synthetic.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace cli {
namespace {

struct Observations {
  std::vector<feature::FeatureSet> features;
  std::vector<matching::PairMatches> matches;
  std::string source;  // for the log
};

// The keypoints and verified matches of the flight's frames.
Observations ObtainObservations(const Flight& flight, const std::string& synthetic_truth_dir, int features,
                                uint64_t seed) {
  Observations obs;
  if (synthetic_truth_dir.empty()) {
    // TODO(lead): wire feature extraction + prior-guided matching (branch
    // `match`: feature::Extract..., matching::SelectPairs, MatchFlight) here.
    throw std::runtime_error(
        "feature extraction and matching are not built in this version; pass --synthetic-observations TRUTH "
        "(the truth folder of 'orthofuse simulate') to reconstruct a simulated flight");
  }
  const sim::LoadedTruth truth = sim::LoadTruth(synthetic_truth_dir);
  if (truth.truth.world_from_cam.size() != flight.cam.frames.size()) {
    throw InputError(synthetic_truth_dir + "/camera_poses.txt", 0,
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
  obs.features = std::move(s.features);
  obs.matches = std::move(s.matches);
  obs.source = "synthetic keypoints and matches from " + synthetic_truth_dir + " (" +
               std::to_string(obs.matches.size()) + " pairs, " + std::to_string(s.num_outlier_matches) +
               " wrong matches)";
  return obs;
}

}  // namespace

int RunSfm(int argc, char** argv) {
  ArgParser p(
      "orthofuse sfm FLIGHT OUT [options]",
      "Reconstructs the flight by sequential incremental SfM: every frame starts from its fused\n"
      "GNSS/IMU pose, is refined by PnP-RANSAC on the points of the frames before it, new points are\n"
      "triangulated (weak ones on the radar DTM), local bundle adjustment runs over a sliding window\n"
      "and a global one at the end, with GNSS antenna and attitude priors (the result is in the\n"
      "flight's ENU world frame, no alignment needed). Writes OUT/trajectory.txt (TUM, camera to\n"
      "world, every frame: unregistered ones keep their prior), OUT/sparse/{cameras,images,points3D}.txt\n"
      "(COLMAP text), OUT/points.ply and OUT/summary.json.");
  p.Positional("FLIGHT", "flight folder (docs: flight_format.md)");
  p.Positional("OUT", "output folder (created if missing)");
  p.Option("--synthetic-observations", "TRUTH",
           "synthesise keypoints and matches from the truth folder of 'orthofuse simulate' (no extraction)");
  p.Option("--features", "N", "with --synthetic-observations: keypoints per frame", "2000");
  p.Option("--seed", "N", "random seed (RANSAC, synthetic observations)", "1");
  p.Option("--threads", "N", "threads", "2");
  p.Flag("--no-terrain", "do not use the radar DTM (weak points, height residuals)");
  p.Flag("--self-calibrate", "refine focal length, principal point and distortion in the global BA");
  p.Flag("--verbose", "also print the debug log (every BA, every failed PnP)");
  p.Flag("--quiet", "print errors only");
  if (!p.Parse(argc, argv)) return p.exit_code();
  if (p.Has("--verbose")) SetLogLevel(LogLevel::kDebug);
  if (p.Has("--quiet")) SetLogLevel(LogLevel::kError);

  sfm::IncrementalMapperOptions options;
  options.seed = static_cast<uint64_t>(p.GetInt("--seed", 0, INT64_MAX));
  options.num_threads = static_cast<int>(p.GetInt("--threads", 1, 64));
  if (p.Has("--self-calibrate")) {
    options.global_ba.self_calibration.focal_length = true;
    options.global_ba.self_calibration.principal_point = true;
    options.global_ba.self_calibration.distortion = true;
  }
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("IncrementalMapperOptions: " + e);
  const std::string synthetic = p.Has("--synthetic-observations") ? p.Get("--synthetic-observations") : "";
  const int features = static_cast<int>(p.GetInt("--features", 10, 100000));

  const Timer timer;
  FlightReadOptions read_options;
  read_options.check_frames = synthetic.empty();  // synthetic observations need no pixels
  const Flight flight = ReadFlight(p.Get("FLIGHT"), read_options);
  const LocalFrame frame(flight.Origin());
  // First, as it is the stage that may be missing.
  Observations obs = ObtainObservations(flight, synthetic, features, options.seed);
  ORTHOFUSE_LOG(kInfo, obs.source);

  // Priors.
  fusion::FusionReport fusion_report;
  const fusion::FusedTrajectory trajectory =
      fusion::FuseFlight(flight, frame, fusion::FusionOptions(), &fusion_report);
  const std::vector<fusion::PoseWithCovariance> camera_priors = fusion::CameraPriors(flight, trajectory);
  ORTHOFUSE_LOG(kInfo, fusion_report.Summary());

  // Terrain.
  sfm::TerrainHeightFn terrain_fn;
  terrain::Terrain dtm;
  if (flight.radar && !p.Has("--no-terrain")) {
    terrain::RadarTerrainReport report;
    dtm = terrain::BuildRadarTerrain(
        *flight.radar,
        [&](int64_t t_ns) -> std::optional<Rigid3d> {
          if (!trajectory.Covers(t_ns)) return std::nullopt;
          return trajectory.WorldFromBody(t_ns);
        },
        terrain::RadarTerrainOptions(), &report);
    ORTHOFUSE_LOG(kInfo, "terrain: " << report.Summary());
    if (dtm.NumValidCells() > 0) terrain_fn = [&dtm](double x, double y) { return dtm.Height(x, y); };
  } else {
    ORTHOFUSE_LOG(kInfo, "terrain: not used (" << (flight.radar ? "--no-terrain" : "no radar0") << ")");
  }

  // Model.
  const std::vector<sfm::ImagePrior> priors = sfm::MakeImagePriors(flight, frame, camera_priors, {});
  sfm::Reconstruction rec = sfm::MakeReconstruction(flight, obs.features, priors);
  sfm::IncrementalMapper mapper(options, terrain_fn);
  const sfm::MapperSummary summary = mapper.Run(obs.matches, &rec);

  // Outputs.
  const std::string out = p.Get("OUT");
  MakeDirectories(out);
  sfm::WriteTumTrajectory(rec, frame, out + "/trajectory.txt");
  sfm::WriteColmapText(rec, out + "/sparse");
  sfm::WritePointsPly(rec, frame, out + "/points.ply");
  WriteTextFileAtomically(out + "/summary.json", summary.ToJson());
  if (!p.Has("--quiet")) {
    std::printf("%s", summary.Summary().c_str());
    std::printf("wrote %s/{trajectory.txt, sparse/, points.ply, summary.json} (%.3f s total)\n", out.c_str(),
                timer.ElapsedSeconds());
  }
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
