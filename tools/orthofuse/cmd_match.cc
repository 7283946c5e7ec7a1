// orthofuse match FLIGHT OUT: prior-guided feature matching of a flight's
// image pairs (or the unguided baselines), written for inspection.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "orthofuse/feature/extractor.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/matching/match_flight.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace cli {
namespace {

constexpr const char* kPairsFile = "pairs.csv";
constexpr const char* kMatchesFile = "matches.csv";
constexpr const char* kSummaryFile = "summary.txt";

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace

int RunMatch(int argc, char** argv) {
  ArgParser p(
      "orthofuse match FLIGHT OUT [options]",
      "Extracts features from every frame, fuses GNSS/IMU into prior camera poses, builds the radar\n"
      "DTM (or a ground plane), selects the image pairs (sequential window + footprint overlap across\n"
      "strips), matches them (prior-guided, or the unguided baselines) and verifies each pair with an\n"
      "essential-matrix RANSAC. Writes OUT/pairs.csv (one row per pair: counts, timing, relative pose),\n"
      "OUT/matches.csv (every verified match with its pixel coordinates) and OUT/summary.txt.");
  p.Positional("FLIGHT", "flight folder (docs: flight_format.md)");
  p.Positional("OUT", "output folder (created if missing)");
  p.Option("--matcher", "M", "bf | flann (prior-guided) | bf-noprior | flann-noprior (baselines)", "bf");
  p.Option("--homogenize", "N", "keep at most N best matches per block, 0 = off (guided only)", "4");
  p.Option("--features", "F", "orb | sift", "orb");
  p.Option("--max-features", "N", "keypoints per frame", "2000");
  p.Option("--block", "PX", "guided block side, pixels", "120");
  p.Option("--padding", "PX", "guided block padding, pixels (0 = block / 4)", "0");
  p.Option("--ratio", "R", "Lowe ratio test threshold", "0.8");
  p.Option("--window", "N", "sequential pairing window, frames", "4");
  p.Option("--seed", "S", "random seed (RANSAC, FLANN)", "1");
  p.Option("--ground-height", "M", "without radar0: world height of a flat ground plane, m", "");
  p.Option("--agl", "M", "without radar0: flight height above ground, m (plane = median camera height - M)", "");
  p.Flag("--quiet", "print errors only");
  if (!p.Parse(argc, argv)) return p.exit_code();
  if (p.Has("--quiet")) SetLogLevel(LogLevel::kError);
  const bool quiet = p.Has("--quiet");

  matching::MatchFlightOptions mopt;
  if (!matching::ParseMatcherKind(p.Get("--matcher"), &mopt.matcher.kind)) {
    throw UsageError{"option --matcher: '" + p.Get("--matcher") + "' is not bf, flann, bf-noprior or flann-noprior"};
  }
  mopt.matcher.guided.homogenize_per_block = static_cast<int>(p.GetInt("--homogenize", 0, 1000000));
  mopt.matcher.guided.block_px = static_cast<int>(p.GetInt("--block", 8, 4096));
  mopt.matcher.guided.padding_px = static_cast<int>(p.GetInt("--padding", 0, 4096));
  mopt.matcher.rules.ratio = p.GetDouble("--ratio", 1e-3, 1.0);
  mopt.seed = static_cast<uint64_t>(p.GetInt("--seed", 0, INT64_MAX));
  feature::ExtractorOptions eopt;
  if (!feature::ParseFeatureKind(p.Get("--features"), &eopt.kind)) {
    throw UsageError{"option --features: '" + p.Get("--features") + "' is not orb or sift"};
  }
  eopt.max_features = static_cast<int>(p.GetInt("--max-features", 1, 1000000));
  matching::PairSelectionOptions popt;
  popt.sequential_window = static_cast<int>(p.GetInt("--window", 0, 1000));
  const std::string out = p.Get("OUT");

  // Sensors -> priors -> ground.
  Timer total, t;
  FlightReadOptions read_options;
  read_options.check_frames = true;
  const Flight flight = ReadFlight(p.Get("FLIGHT"), read_options);
  const double read_s = t.ElapsedSeconds();
  t.Restart();
  const LocalFrame frame(flight.Origin());
  fusion::FusionReport fusion_report;
  const fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, fusion::FusionOptions(), &fusion_report);
  const std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(flight, traj);
  std::vector<matching::CameraPrior> priors(cams.size());
  std::vector<double> cam_z;
  for (size_t i = 0; i < cams.size(); ++i) {
    priors[i].world_from_cam = cams[i].world_from_x;
    priors[i].covariance = cams[i].covariance;
    cam_z.push_back(cams[i].world_from_x.translation.z());
  }
  const double fuse_s = t.ElapsedSeconds();
  t.Restart();
  terrain::Terrain dtm;
  std::string ground_note;
  double fallback_h = std::nan("");
  if (p.Has("--ground-height")) {
    fallback_h = p.GetDouble("--ground-height", -1e4, 1e4);
    ground_note = "flat plane at --ground-height " + std::to_string(fallback_h) + " m";
  } else if (flight.radar) {
    terrain::RadarTerrainOptions topt;
    topt.grid.ground_max_window_m = 24.0;  // removes tree crowns and roofs up to ~24 m across
    terrain::RadarTerrainReport treport;
    dtm = terrain::BuildRadarTerrain(*flight.radar, [&](int64_t tn) { return traj.WorldFromBody(tn); }, topt, &treport);
    if (!dtm.empty() && dtm.NumValidCells() > 0) {
      fallback_h = 0.5 * (dtm.min_height_m() + dtm.max_height_m());
      ground_note = "radar DTM (" + treport.Summary() + "); outside it a plane at " + std::to_string(fallback_h) + " m";
    }
  }
  if (!std::isfinite(fallback_h)) {
    if (!p.Has("--agl")) {
      throw InputError(flight.root, 0,
                       flight.radar ? "the radar DTM is empty: give --ground-height or --agl for a ground plane"
                                    : "no radar0: give --ground-height or --agl for a ground plane");
    }
    fallback_h = Median(cam_z) - p.GetDouble("--agl", 1.0, 1e4);
    ground_note = "flat plane at median camera height - --agl = " + std::to_string(fallback_h) + " m";
  }
  const matching::Ground ground{dtm.empty() ? nullptr : &dtm, fallback_h};
  const double terrain_s = t.ElapsedSeconds();
  t.Restart();
  const std::vector<matching::ImagePair> pairs = matching::SelectPairs(priors, flight.cam.model, ground, popt);
  const double pairs_s = t.ElapsedSeconds();
  if (!quiet) {
    std::printf("flight %s: %zu frames; %s\nground: %s\n", flight.name.c_str(), flight.cam.frames.size(),
                fusion_report.Summary().c_str(), ground_note.c_str());
  }

  // Features, matching, verification.
  feature::ExtractionStats es;
  const std::vector<feature::FeatureSet> features = feature::ExtractFlightFeatures(flight, eopt, &es);
  matching::MatchFlightStats ms;
  const std::vector<matching::PairMatches> result =
      matching::MatchFlight(features, priors, flight.cam.model, ground, pairs, mopt, &ms);

  // Outputs.
  t.Restart();
  MakeDirectories(out);
  std::ostringstream pc;
  pc << "#frame_a,frame_b,file_a,file_b,sequential,footprint_overlap,candidates,putative,inliers,verified,"
        "match_ms,verify_ms,r00,r01,r02,r10,r11,r12,r20,r21,r22,tx,ty,tz\n";
  std::ostringstream mc;
  mc << "#frame_a,frame_b,keypoint_a,keypoint_b,distance,xa [px],ya [px],xb [px],yb [px]\n";
  char buf[512];
  for (size_t k = 0; k < result.size(); ++k) {
    const matching::PairMatches& r = result[k];
    const Eigen::Matrix3d& R = r.b_from_a_rotation;
    const Eigen::Vector3d& d = r.b_from_a_direction;
    std::snprintf(buf, sizeof(buf),
                  "%u,%u,%s,%s,%d,%.4f,%u,%u,%zu,%d,%.4f,%.4f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,"
                  "%.9f\n",
                  r.frame_a, r.frame_b, flight.cam.frames[r.frame_a].filename.c_str(),
                  flight.cam.frames[r.frame_b].filename.c_str(), pairs[k].sequential ? 1 : 0, pairs[k].overlap,
                  r.num_candidates, r.num_putative, r.matches.size(), r.verified ? 1 : 0, 1e3 * r.match_seconds,
                  1e3 * r.verify_seconds, R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1),
                  R(2, 2), d.x(), d.y(), d.z());
    pc << buf;
    const feature::FeatureSet& fa = features[r.frame_a];
    const feature::FeatureSet& fb = features[r.frame_b];
    for (const matching::FeatureMatch& m : r.matches) {
      std::snprintf(buf, sizeof(buf), "%u,%u,%u,%u,%.3f,%.2f,%.2f,%.2f,%.2f\n", r.frame_a, r.frame_b, m.a, m.b,
                    m.distance, fa.keypoints[m.a].x, fa.keypoints[m.a].y, fb.keypoints[m.b].x, fb.keypoints[m.b].y);
      mc << buf;
    }
  }
  std::ostringstream sum;
  sum << "flight " << flight.root << " (" << flight.cam.frames.size() << " frames)\n"
      << "matcher " << matching::MatcherKindName(mopt.matcher.kind) << ", features "
      << feature::FeatureKindName(eopt.kind) << " (max " << eopt.max_features << "), homogenize "
      << mopt.matcher.guided.homogenize_per_block << ", block " << mopt.matcher.guided.block_px << " px, padding "
      << mopt.matcher.EffectivePadding() << " px, ratio " << mopt.matcher.rules.ratio << ", seed " << mopt.seed << "\n"
      << "ground: " << ground_note << "\n"
      << "pairs: " << pairs.size() << " (window " << popt.sequential_window << " + footprint overlap)\n"
      << "features: " << es.num_features << " in " << es.num_frames << " frames\n"
      << "matching: " << ms.Summary() << "\n";
  std::snprintf(buf, sizeof(buf),
                "time s: read %.3f, fuse %.3f, terrain %.3f, pairs %.3f, extract %.3f (CPU %.3f), prepare %.3f, "
                "match %.3f, verify %.3f\n",
                read_s, fuse_s, terrain_s, pairs_s, es.wall_seconds, es.cpu_seconds, ms.prepare_seconds,
                ms.match_seconds, ms.verify_seconds);
  sum << buf;
  WriteTextFileAtomically(out + "/" + kPairsFile, pc.str());
  WriteTextFileAtomically(out + "/" + kMatchesFile, mc.str());
  WriteTextFileAtomically(out + "/" + kSummaryFile, sum.str());
  if (!quiet) {
    std::printf("%s", sum.str().c_str());
    std::printf("wrote %s/{%s,%s,%s} in %.3f s; total %.3f s\n", out.c_str(), kPairsFile, kMatchesFile, kSummaryFile,
                t.ElapsedSeconds(), total.ElapsedSeconds());
  }
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
