// Feature extraction and matching benchmark: the paper's Table 2 on a
// simulated road flight.
//
// 1. Simulates the flight (sim::Simulate, default: road scene, 84 frames of
//    1920x1080) and writes it once as a flight folder with JPEG frames
//    (sim::WriteSimulation) into a cache directory; later runs reuse it.
// 2. Reads it back like any flight (ReadFlight), fuses GNSS/IMU into camera
//    priors (fusion::FuseFlight + CameraPriors), builds the radar DTM
//    (terrain::BuildRadarTerrain), selects pairs (matching::SelectPairs).
// 3. For each feature kind (ORB, SIFT): extracts every frame from disk
//    (ExtractFlightFeatures, both cores), then runs every matcher over the
//    same pairs (MatchFlight: matching, then verification), and prints
//    extraction s, matching s, putative, verified inliers, inlier ratio,
//    speed-up of the matching vs the unguided baseline of the same backend,
//    and the fraction of verified matches that are true correspondences
//    (A's keypoint lifted with the TRUE pose onto the TRUE ground and
//    projected with B's TRUE pose lands within 2 px of B's keypoint).
//
// 4. Checks that the unguided baselines are not slower than what a user gets
//    from OpenCV over all features: on the first pairs (binary features),
//    cv::BFMatcher(NORM_HAMMING) and cv::FlannBasedMatcher (LSH, the same
//    parameters) knnMatch k = 2 A->B plus k = 1 B->A (ratio + mutual), timed
//    beside bf-noprior / flann-noprior on the same pairs, one thread.
//
//   match_bench [--cache DIR] [--frames N] [--width W --height H] [--features
//   orb,sift]
//               [--matchers bf,flann,bf-noprior,flann-noprior] [--seed S]
//               [--repeat N] [--batch-frames N] (MatchFlightOptions::batch_frames, 0 = all frames at once)
//               [--work-width PX] [--max-features N] [--grid PX] [--orb-levels
//               N] [--fast T]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <omp.h>

#include <opencv2/features2d.hpp>
#include <opencv2/flann.hpp>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/matching/match_flight.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/timer.h"

using namespace orthofuse;

namespace {

struct Args {
  std::string cache;
  int frames = 84;
  int width = 1920, height = 1080;
  uint64_t seed = 1;
  std::vector<std::string> features{"orb", "sift"};
  std::vector<std::string> matchers{"bf", "flann", "bf-noprior", "flann-noprior"};
  double true_px = 2.0;
  // Matching runs per matcher: one full run (matching + verification) gives
  // the counts; the matching time reported is the best of `repeat` runs
  // (the machine is shared: the minimum is the least disturbed).
  int repeat = 3;
  int batch_frames = -1;  // MatchFlightOptions::batch_frames; -1: its default
  feature::ExtractorOptions extractor;  // kind set per run from `features`
};

std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

Args Parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "match_bench: %s needs a value\n", k.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (k == "--cache") a.cache = next();
    else if (k == "--frames") a.frames = std::atoi(next().c_str());
    else if (k == "--width") a.width = std::atoi(next().c_str());
    else if (k == "--height") a.height = std::atoi(next().c_str());
    else if (k == "--seed") a.seed = std::strtoull(next().c_str(), nullptr, 10);
    else if (k == "--features") a.features = SplitList(next());
    else if (k == "--matchers") a.matchers = SplitList(next());
    else if (k == "--repeat") a.repeat = std::max(1, std::atoi(next().c_str()));
    else if (k == "--batch-frames") a.batch_frames = std::atoi(next().c_str());
    else if (k == "--work-width") a.extractor.orb.max_working_width_px = a.extractor.sift.max_working_width_px = std::atoi(next().c_str());
    else if (k == "--max-features") a.extractor.max_features = std::atoi(next().c_str());
    else if (k == "--grid") a.extractor.grid_cell_px = std::atoi(next().c_str());
    else if (k == "--orb-levels") a.extractor.orb.num_levels = std::atoi(next().c_str());
    else if (k == "--orb-scale") a.extractor.orb.scale_factor = std::atof(next().c_str());
    else if (k == "--fast") a.extractor.orb.fast_threshold = std::atoi(next().c_str());
    else if (k == "--sift-contrast") a.extractor.sift.contrast_threshold = std::atof(next().c_str());
    else {
      std::fprintf(stderr,
                   "usage: match_bench [--cache DIR] [--frames N] [--width W] [--height H] [--seed S]\n"
                   "                   [--features orb,sift] [--matchers bf,flann,bf-noprior,flann-noprior]\n");
      std::exit(k == "--help" ? 0 : 2);
    }
  }
  if (a.cache.empty()) {
    a.cache = (std::filesystem::temp_directory_path() /
               ("orthofuse_match_bench_road_s" + std::to_string(a.seed) + "_" + std::to_string(a.frames) + "_" +
                std::to_string(a.width) + "x" + std::to_string(a.height)))
                  .string();
  }
  return a;
}

// Fraction of matches that are true correspondences, from the simulator's
// truth: exact ray/ground intersection (the renderer paints every texture on
// the bare earth, so the ground IS the imaged surface).
struct TruthCheck {
  size_t checked = 0, correct = 0;
  size_t hist[5] = {0, 0, 0, 0, 0};  // error <= 1, 2, 4, 8, > 8 px (or no ground hit)
};

void CheckTruth(const sim::SimulatedFlight& s, const std::vector<feature::FeatureSet>& features,
                const matching::PairMatches& pm, double max_px, TruthCheck* tc) {
  const CameraModel& cam = s.flight.cam.model;
  const Rigid3d& wa = s.truth.world_from_cam[pm.frame_a];
  const Rigid3d cb = s.truth.world_from_cam[pm.frame_b].Inverse();
  for (const matching::FeatureMatch& m : pm.matches) {
    const feature::Keypoint& ka = features[pm.frame_a].keypoints[m.a];
    const feature::Keypoint& kb = features[pm.frame_b].keypoints[m.b];
    const Eigen::Vector3d ray = wa.rotation * cam.Unproject({ka.x, ka.y});
    double t = 0;
    ++tc->checked;
    if (!s.scene->IntersectGround(wa.translation, ray, 1e4, &t)) continue;
    Eigen::Vector2d q;
    if (!cam.Project(cb * (wa.translation + t * ray), &q)) continue;
    const double e = (q - Eigen::Vector2d(kb.x, kb.y)).norm();
    if (e <= max_px) ++tc->correct;
    ++tc->hist[e <= 1 ? 0 : e <= 2 ? 1 : e <= 4 ? 2 : e <= 8 ? 3 : 4];
  }
}

struct Row {
  std::string feature, matcher;
  int homogenize = 0;
  double extract_s = 0, extract_cpu_s = 0, match_s = 0, match_cpu_s = 0, verify_s = 0;
  size_t candidates = 0, putative = 0, inliers = 0, verified_pairs = 0, pairs = 0;
  uint64_t comparisons = 0;
  double true_fraction = 0;
  size_t cross_strip_verified = 0;
};

std::string LoadAverage() {
  std::ifstream f("/proc/loadavg");
  std::string a, b, c;
  f >> a >> b >> c;
  return a + " " + b + " " + c;
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = Parse(argc, argv);
  std::printf("match_bench: road scene, %d frames %dx%d, seed %llu, %d threads; load average %s\n", args.frames,
              args.width, args.height, static_cast<unsigned long long>(args.seed), omp_get_max_threads(),
              LoadAverage().c_str());

  sim::SimOptions so;
  so.scene = sim::SceneKind::kRoad;
  so.num_frames = args.frames;
  so.width = args.width;
  so.height = args.height;
  so.seed = args.seed;
  Timer timer;
  const sim::SimulatedFlight s = sim::Simulate(so);
  std::printf("simulate: %.2f s\n", timer.ElapsedSeconds());

  const std::string flight_dir = args.cache + "/flight";
  const std::string last_frame = flight_dir + "/cam0/data/" + s.flight.cam.frames.back().filename;
  if (!std::filesystem::exists(last_frame)) {
    timer.Restart();
    std::filesystem::remove_all(args.cache);
    sim::WriteSimulation(s, args.cache);
    std::printf("render + write %zu frames to %s: %.1f s\n", s.flight.cam.frames.size(), args.cache.c_str(),
                timer.ElapsedSeconds());
  } else {
    std::printf("reusing the rendered frames in %s\n", args.cache.c_str());
  }

  timer.Restart();
  const Flight flight = ReadFlight(flight_dir);
  const LocalFrame frame(flight.Origin());
  fusion::FusionReport fusion_report;
  const fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, fusion::FusionOptions(), &fusion_report);
  const std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(flight, traj);
  std::vector<matching::CameraPrior> priors(cams.size());
  double pos_err = 0, rot_err = 0;
  for (size_t i = 0; i < cams.size(); ++i) {
    priors[i].world_from_cam = cams[i].world_from_x;
    priors[i].covariance = cams[i].covariance;
    pos_err = std::max(pos_err, (cams[i].world_from_x.translation - s.truth.world_from_cam[i].translation).norm());
    rot_err = std::max(rot_err, RotationDistanceRad(cams[i].world_from_x.rotation, s.truth.world_from_cam[i].rotation));
  }
  terrain::RadarTerrainOptions topt;
  topt.grid.ground_max_window_m = 24.0;
  terrain::RadarTerrainReport treport;
  const terrain::Terrain dtm =
      terrain::BuildRadarTerrain(*flight.radar, [&](int64_t t) { return traj.WorldFromBody(t); }, topt, &treport);
  const double fallback_h = 0.5 * (dtm.min_height_m() + dtm.max_height_m());
  const matching::Ground ground{&dtm, fallback_h};
  std::printf("read + fuse + radar DTM: %.2f s; prior error max %.3f m, %.3f deg; DTM %d x %d cells, %zu valid\n",
              timer.ElapsedSeconds(), pos_err, rot_err * 180 / M_PI, dtm.geometry().cols, dtm.geometry().rows,
              dtm.NumValidCells());

  timer.Restart();
  const std::vector<matching::ImagePair> pairs = matching::SelectPairs(priors, flight.cam.model, ground, {});
  size_t cross = 0;
  for (const matching::ImagePair& p : pairs) cross += s.truth.frame_strip[p.a] != s.truth.frame_strip[p.b];
  std::printf("pairs: %zu (%zu across strips), selected in %.3f s\n\n", pairs.size(), cross, timer.ElapsedSeconds());

  std::vector<Row> rows;
  for (const std::string& fname : args.features) {
    feature::ExtractorOptions eopt = args.extractor;
    if (!feature::ParseFeatureKind(fname, &eopt.kind)) {
      std::fprintf(stderr, "unknown feature kind '%s'\n", fname.c_str());
      return 2;
    }
    feature::ExtractionStats es;
    const std::vector<feature::FeatureSet> features = feature::ExtractFlightFeatures(flight, eopt, &es);
    std::printf("%s: %zu features in %zu frames (%.0f per frame); wall %.2f s = %.4f s per frame (load %.3f s, "
                "extract %.3f s per frame per thread); CPU %.4f s per frame\n",
                fname.c_str(), es.num_features, es.num_frames, static_cast<double>(es.num_features) / es.num_frames,
                es.wall_seconds, es.wall_seconds / es.num_frames, es.load_seconds / es.num_frames,
                es.extract_seconds / es.num_frames, es.cpu_seconds / es.num_frames);
    if (!features.empty() &&
        features[0].descriptors.kind == feature::DescriptorKind::kBinary) {
      // The baselines against OpenCV's matchers, single thread, same pairs.
      const size_t n = std::min<size_t>(pairs.size(), 40);
      auto as_mat = [](const feature::FeatureSet &f) {
        return cv::Mat(static_cast<int>(f.size()), f.descriptors.dim, CV_8U,
                       const_cast<uint8_t *>(f.descriptors.data.data()));
      };
      matching::MatcherOptions mo;
      mo.seed = args.seed;
      double ours[2] = {0, 0}, cv_s[2] = {0, 0};
      size_t ours_n[2] = {0, 0}, cv_n[2] = {0, 0};
      const int threads = omp_get_max_threads(),
                cv_threads = cv::getNumThreads();
      omp_set_num_threads(1);
      cv::setNumThreads(1);
      for (int flann = 0; flann < 2; ++flann) {
        mo.kind = flann ? matching::MatcherKind::kFlann
                        : matching::MatcherKind::kBruteForce;
        const std::unique_ptr<matching::Matcher> m =
            matching::CreateMatcher(mo, flight.cam.model);
        const matching::MatcherOptions::Flann &fo = mo.flann;
        cv::Ptr<cv::DescriptorMatcher> cvm =
            flann ? cv::Ptr<cv::DescriptorMatcher>(
                        cv::makePtr<cv::FlannBasedMatcher>(
                            cv::makePtr<cv::flann::LshIndexParams>(
                                fo.lsh_tables, fo.lsh_key_bits,
                                fo.lsh_multi_probe),
                            cv::makePtr<cv::flann::SearchParams>(fo.checks)))
                  : cv::Ptr<cv::DescriptorMatcher>(
                        cv::makePtr<cv::BFMatcher>(cv::NORM_HAMMING));
        for (size_t k = 0; k < n; ++k) {
          const feature::FeatureSet &fa = features[pairs[k].a];
          const feature::FeatureSet &fb = features[pairs[k].b];
          const matching::PreparedFrame pa = matching::PrepareFrame(
              pairs[k].a, fa, priors[pairs[k].a], flight.cam.model, ground, mo);
          const matching::PreparedFrame pb = matching::PrepareFrame(
              pairs[k].b, fb, priors[pairs[k].b], flight.cam.model, ground, mo);
          Timer t;
          ours_n[flann] += m->Match(pa, pb).matches.size();
          ours[flann] += t.ElapsedSeconds();
          t.Restart();
          std::vector<std::vector<cv::DMatch>> ab, ba;
          cvm->knnMatch(as_mat(fa), as_mat(fb), ab, 2);
          cvm->knnMatch(as_mat(fb), as_mat(fa), ba, 1);
          for (const auto &v : ab) {
            if (v.empty())
              continue;
            if (v.size() > 1 &&
                !(v[0].distance < mo.rules.ratio * v[1].distance))
              continue;
            const auto &back = ba[v[0].trainIdx];
            if (!back.empty() && back[0].trainIdx == v[0].queryIdx)
              ++cv_n[flann];
          }
          cv_s[flann] += t.ElapsedSeconds();
        }
      }
      omp_set_num_threads(threads);
      cv::setNumThreads(cv_threads);
      std::printf("baseline check (%zu pairs, 1 thread, matching only): "
                  "bf-noprior %.3f s (%zu matches) vs "
                  "cv::BFMatcher NORM_HAMMING %.3f s (%zu); flann-noprior %.3f "
                  "s (%zu) vs cv::FlannBasedMatcher "
                  "LSH %.3f s (%zu)\n",
                  n, ours[0], ours_n[0], cv_s[0], cv_n[0], ours[1], ours_n[1],
                  cv_s[1], cv_n[1]);
    }
    for (const std::string& mname : args.matchers) {
      matching::MatchFlightOptions mopt;
      mopt.seed = args.seed;
      if (args.batch_frames >= 0) mopt.batch_frames = args.batch_frames;
      if (!matching::ParseMatcherKind(mname, &mopt.matcher.kind)) {
        std::fprintf(stderr, "unknown matcher '%s'\n", mname.c_str());
        return 2;
      }
      const std::vector<int> homs = matching::IsGuided(mopt.matcher.kind) ? std::vector<int>{0, 4} : std::vector<int>{0};
      for (int h : homs) {
        mopt.matcher.guided.homogenize_per_block = h;
        matching::MatchFlightStats ms;
        const std::vector<matching::PairMatches> result =
            matching::MatchFlight(features, priors, flight.cam.model, ground, pairs, mopt, &ms);
        double best_match_s = ms.prepare_seconds + ms.match_seconds;
        double best_match_cpu = ms.prepare_cpu_seconds + ms.match_cpu_seconds;
        matching::MatchFlightOptions again = mopt;
        again.verify_pairs = false;
        for (int rep = 1; rep < args.repeat; ++rep) {
          matching::MatchFlightStats rs;
          matching::MatchFlight(features, priors, flight.cam.model, ground, pairs, again, &rs);
          best_match_s = std::min(best_match_s, rs.prepare_seconds + rs.match_seconds);
          best_match_cpu = std::min(best_match_cpu, rs.prepare_cpu_seconds + rs.match_cpu_seconds);
        }
        Row r;
        r.feature = fname;
        r.matcher = mname;
        r.homogenize = h;
        r.extract_s = es.wall_seconds;
        r.extract_cpu_s = es.cpu_seconds;
        r.match_s = best_match_s;
        r.match_cpu_s = best_match_cpu;
        r.verify_s = ms.verify_seconds;
        r.candidates = ms.num_candidates;
        r.comparisons = ms.num_comparisons;
        r.putative = ms.num_putative;
        r.inliers = ms.num_inliers;
        r.verified_pairs = ms.num_verified;
        r.pairs = ms.num_pairs;
        TruthCheck tc;
        for (const matching::PairMatches& pm : result) {
          CheckTruth(s, features, pm, args.true_px, &tc);
          if (pm.verified && s.truth.frame_strip[pm.frame_a] != s.truth.frame_strip[pm.frame_b]) {
            ++r.cross_strip_verified;
          }
        }
        r.true_fraction = tc.checked ? static_cast<double>(tc.correct) / tc.checked : 0.0;
        rows.push_back(r);
        std::printf("  %-14s hom %d: %s\n", mname.c_str(), h, ms.Summary().c_str());
        std::printf("    truth error of verified matches: <=1 px %zu, 1-2 %zu, 2-4 %zu, 4-8 %zu, >8 %zu\n", tc.hist[0],
                    tc.hist[1], tc.hist[2], tc.hist[3], tc.hist[4]);
        std::fflush(stdout);
      }
    }
    std::printf("\n");
  }

  // The table. Speed-up: matching time (best of `repeat`, wall clock, both
  // cores; per-frame preparation included) of the unguided baseline of the
  // same backend (bf-noprior for bf, flann-noprior for flann) over this row's.
  std::printf("load average at the end: %s\n", LoadAverage().c_str());
  std::printf("| features | matcher | homog. | extraction s | matching s (CPU s) | speed-up | verification s | putative "
              "| verified inliers | inlier ratio | verified pairs | cross-strip verified | true (%.0f px) |\n",
              args.true_px);
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : rows) {
    const std::string base = r.matcher == "bf" ? "bf-noprior" : r.matcher == "flann" ? "flann-noprior" : r.matcher;
    double speedup = 0;
    for (const Row& b : rows) {
      if (b.feature == r.feature && b.matcher == base && b.match_s > 0) speedup = b.match_s / r.match_s;
    }
    char sp[32];
    if (speedup > 0) std::snprintf(sp, sizeof(sp), "%.1fx", speedup);
    else std::snprintf(sp, sizeof(sp), "-");
    std::printf("| %s | %s | %s | %.2f | %.3f (%.3f) | %s | %.3f | %zu | %zu | %.3f | %zu/%zu | %zu | %.4f |\n",
                r.feature.c_str(), r.matcher.c_str(), r.homogenize ? std::to_string(r.homogenize).c_str() : "off",
                r.extract_s, r.match_s, r.match_cpu_s, sp, r.verify_s, r.putative, r.inliers,
                r.putative ? static_cast<double>(r.inliers) / r.putative : 0.0, r.verified_pairs, r.pairs,
                r.cross_strip_verified, r.true_fraction);
  }
  std::printf("\ndescriptor comparisons (brute force):");
  for (const Row& r : rows) {
    if (r.comparisons) {
      std::printf(" %s %s hom %d: %.4g;", r.feature.c_str(), r.matcher.c_str(), r.homogenize,
                  static_cast<double>(r.comparisons));
    }
  }
  std::printf("\n");
  return 0;
}
