// Mapper + bundle adjustment speed on synthetic observations: for each flight
// length (frames), simulates the road flight (sim::Simulate, RTK unless
// --gnss single), fuses the priors (fusion::FuseFlight), synthesises FEATURES
// keypoints per frame with matches (sfm/synthetic.h) and runs the
// incremental mapper. Prints the wall time of each stage and the process CPU
// time of the whole run (less sensitive to other load on a shared machine),
// the sequential step per frame (registration + triangulation + local BA,
// MapperSummary::frame_seconds) as the mean over all frames, the first 84 and
// the last 84 (it must stay flat as the flight grows), and the accuracy
// against the truth. Input preparation is not timed.
//   sfm_bench [--frames 84,250,500] [--features 2000] [--threads 2] [--seed 1] [--repeat 1]
//             [--local-interval N] [--local-window N] [--local-iterations N] [--local-constant N]
//             [--global-iterations N] [--global-rounds N] [--local-obs N] [--global-obs N]
//             [--global-ftol X] [--local-ftol X]
//             [--linear-solver auto|dense_schur|sparse_schur|iterative_schur] [--dense-schur-max N]
//             [--ceres-progress 1] (Ceres' per-iteration log of every BA)
//             [--local-radius X] [--global-radius X] (Levenberg-Marquardt's first trust region radius)
//             [--local-stop X] [--global-stop X] (local_ba / global_ba.stop_relative_decrease)
//             [--attitude-scale X] [--no-attitude 1] [--gnss-scale X] [--gnss rtk|single]
//   (mapper options; defaults otherwise). SFM_BENCH_DEBUG=1 prints every BA.
//
// Real matches (--flight): reads a flight written by `orthofuse simulate`
// (FLIGHT, and its truth folder TRUTH), fuses the priors, builds the radar
// DTM from the fused trajectory, extracts FEATURES ORB keypoints per frame
// and matches the selected pairs with the prior-guided matcher and
// verification (the chain of `orthofuse match`; these stages are timed and
// printed but are not the subject), then runs the mapper --repeat times on
// the same matches and prints per run: wall and process CPU time of the
// mapper + BA (and the best of the runs), the stages, the accuracy of the
// priors and of the model against the truth, and the sequential step per
// frame (registration + triangulation + local BA) in bins of frames, to show
// that it stays flat as the flight grows.
//   sfm_bench --flight /tmp/ofm_road84/flight --truth /tmp/ofm_road84/truth [--features 2000]
//             [--repeat 3] [--threads 2] [--seed 1] [--bin 12] (and the mapper options above)
#include <time.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/matching/match_flight.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sfm/incremental_mapper.h"
#include "orthofuse/sfm/sensor_priors.h"
#include "orthofuse/sfm/synthetic.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

using namespace orthofuse;

namespace {

double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

std::vector<int> ParseList(const char* s) {
  std::vector<int> v;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) v.push_back(std::atoi(item.c_str()));
  return v;
}


struct PoseErrorStats {
  double position_rmse_m = 0, rotation_rmse_deg = 0, max_position_m = 0, max_rotation_deg = 0;
  double aligned_rmse_m = 0;  // after a best-fit similarity
};

// Registered (or all, when `registered` is empty) poses against the truth.
PoseErrorStats PoseErrorsOf(const std::vector<Rigid3d>& world_from_cam, const std::vector<bool>& registered,
                            const std::vector<Rigid3d>& truth) {
  PoseErrorStats e;
  std::vector<size_t> ids;
  for (size_t i = 0; i < world_from_cam.size(); ++i)
    if (registered.empty() || registered[i]) ids.push_back(i);
  if (ids.empty()) return e;
  Eigen::Matrix3Xd src(3, ids.size()), dst(3, ids.size());
  double sp = 0, sr = 0;
  for (size_t k = 0; k < ids.size(); ++k) {
    const Rigid3d& est = world_from_cam[ids[k]];
    const double dp = (est.translation - truth[ids[k]].translation).norm();
    const double dr = RotationDistanceRad(est.rotation, truth[ids[k]].rotation) * 180 / M_PI;
    sp += dp * dp;
    sr += dr * dr;
    e.max_position_m = std::max(e.max_position_m, dp);
    e.max_rotation_deg = std::max(e.max_rotation_deg, dr);
    src.col(k) = est.translation;
    dst.col(k) = truth[ids[k]].translation;
  }
  e.position_rmse_m = std::sqrt(sp / ids.size());
  e.rotation_rmse_deg = std::sqrt(sr / ids.size());
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, true);
  e.aligned_rmse_m = std::sqrt(
      ((T.topLeftCorner<3, 3>() * src).colwise() + T.topRightCorner<3, 1>() - dst).colwise().squaredNorm().mean());
  return e;
}

// The --flight mode: real features and matches of a flight on disk.
int RunOnFlight(const std::string& flight_dir, const std::string& truth_dir, int features, int threads,
                int repeat, uint64_t seed, int bin, sfm::IncrementalMapperOptions mo) {
  Timer t;
  const Flight flight = ReadFlight(flight_dir);
  const sim::LoadedTruth truth = sim::LoadTruth(truth_dir);
  const LocalFrame frame(flight.Origin());
  fusion::FusionReport fusion_report;
  const fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, fusion::FusionOptions{}, &fusion_report);
  const std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(flight, traj);
  terrain::Terrain dtm;
  if (flight.radar) {
    terrain::RadarTerrainOptions topt;
    topt.grid.ground_max_window_m = 24.0;  // as `orthofuse match`
    terrain::RadarTerrainReport treport;
    dtm = terrain::BuildRadarTerrain(
        *flight.radar,
        [&](int64_t tn) -> std::optional<Rigid3d> {
          if (!traj.Covers(tn)) return std::nullopt;
          return traj.WorldFromBody(tn);
        },
        topt, &treport);
  }
  if (dtm.empty() || dtm.NumValidCells() == 0) {
    std::fprintf(stderr, "sfm_bench: %s has no usable radar0 (the radar DTM is empty)\n", flight_dir.c_str());
    return 1;
  }
  const matching::Ground ground{&dtm, 0.5 * (dtm.min_height_m() + dtm.max_height_m())};
  std::vector<matching::CameraPrior> match_priors(cams.size());
  for (size_t i = 0; i < cams.size(); ++i) {
    match_priors[i].world_from_cam = cams[i].world_from_x;
    match_priors[i].covariance = cams[i].covariance;
  }
  const double prep_s = t.ElapsedSeconds();
  t.Restart();
  feature::ExtractorOptions eo;
  eo.max_features = features;
  feature::ExtractionStats es;
  const std::vector<feature::FeatureSet> fs = feature::ExtractFlightFeatures(flight, eo, &es);
  const double extract_s = t.ElapsedSeconds();
  t.Restart();
  const std::vector<matching::ImagePair> pairs = matching::SelectPairs(match_priors, flight.cam.model, ground, {});
  matching::MatchFlightOptions mfo;
  mfo.seed = seed;
  matching::MatchFlightStats ms;
  const std::vector<matching::PairMatches> matches =
      matching::MatchFlight(fs, match_priors, flight.cam.model, ground, pairs, mfo, &ms);
  const double match_s = t.ElapsedSeconds();
  size_t num_keypoints = 0;
  for (const auto& f : fs) num_keypoints += f.keypoints.size();
  std::printf("sfm_bench: %s, %zu frames %dx%d, %d threads; real ORB features (%.0f / frame) and guided matches\n",
              flight_dir.c_str(), fs.size(), flight.cam.model.width, flight.cam.model.height, threads,
              static_cast<double>(num_keypoints) / std::max<size_t>(1, fs.size()));
  std::printf("inputs (not timed below): read + fuse + radar DTM %.2f s, extract %.2f s, match %.2f s; %s\n",
              prep_s, extract_s, match_s, ms.Summary().c_str());
  const std::vector<sfm::ImagePrior> priors = sfm::MakeImagePriors(flight, frame, cams, {});
  const auto& truth_poses = truth.truth.world_from_cam;
  if (truth_poses.size() != fs.size()) {
    std::fprintf(stderr, "sfm_bench: the truth has %zu frames, the flight %zu\n", truth_poses.size(), fs.size());
    return 1;
  }
  std::vector<Rigid3d> prior_poses;
  for (const auto& c : cams) prior_poses.push_back(c.world_from_x);
  const PoseErrorStats pe = PoseErrorsOf(prior_poses, {}, truth_poses);
  std::printf("fused priors vs truth: %.2f cm / %.4f deg RMSE (max %.2f cm / %.4f deg), sim3-aligned %.2f cm\n",
              100 * pe.position_rmse_m, pe.rotation_rmse_deg, 100 * pe.max_position_m, pe.max_rotation_deg,
              100 * pe.aligned_rmse_m);
  const sfm::TerrainHeightFn terrain = [&dtm](double x, double y) { return dtm.Height(x, y); };
  mo.num_threads = threads;
  mo.seed = seed;
  double best_wall = 1e30, best_cpu = 1e30;
  sfm::MapperSummary last;
  std::vector<std::optional<Rigid3d>> known;  // the last run's registered poses
  for (int r = 0; r < repeat; ++r) {
    sfm::Reconstruction rec = sfm::MakeReconstruction(flight, fs, priors);
    sfm::IncrementalMapper mapper(mo, terrain);
    const double cpu0 = CpuSeconds();
    Timer wall;
    const sfm::MapperSummary m = mapper.Run(matches, &rec);
    const double wall_s = wall.ElapsedSeconds(), cpu_s = CpuSeconds() - cpu0;
    best_wall = std::min(best_wall, wall_s);
    best_cpu = std::min(best_cpu, cpu_s);
    std::vector<Rigid3d> poses;
    std::vector<bool> reg;
    known.clear();
    for (const sfm::Image& im : rec.images()) {
      poses.push_back(im.world_from_cam());
      reg.push_back(im.registered);
      known.push_back(im.registered ? std::optional<Rigid3d>(im.world_from_cam()) : std::nullopt);
    }
    const PoseErrorStats e = PoseErrorsOf(poses, reg, truth_poses);
    std::printf(
        "run %d: mapper + BA %.3f s wall, %.3f s CPU | tracks %.3f, register %.3f, triangulate %.3f, "
        "local BA %.3f (%d), global BA %.3f (%d rounds, %d it) | %zu/%zu registered (%zu PnP), %zu points, "
        "%zu obs, track %.2f, reproj %.3f px | %.2f cm / %.4f deg RMSE (max %.2f cm / %.4f deg), sim3 %.2f cm\n",
        r, wall_s, cpu_s, m.tracks_seconds, m.registration_seconds, m.triangulation_seconds,
        m.local_ba_seconds, m.num_local_ba, m.global_ba_seconds, m.num_global_ba_rounds,
        m.global_ba_iterations, m.num_registered, m.num_images, m.num_registered_pnp, m.num_points3D,
        m.num_observations, m.mean_track_length, m.reprojection_rmse_px, 100 * e.position_rmse_m,
        e.rotation_rmse_deg, 100 * e.max_position_m, e.max_rotation_deg, 100 * e.aligned_rmse_m);
    std::printf("  last global %s\n", m.last_global_ba.Summary().c_str());
    std::fflush(stdout);
    last = m;
  }
  std::printf("best of %d: mapper + BA %.3f s wall, %.3f s CPU\n", repeat, best_wall, best_cpu);
  // Warm start: every frame at the last run's pose (RunWarmStarted, as the
  // streaming Finish after a provisional pass over the whole flight): the
  // global BA starts at its optimum and should stop after few iterations.
  if (!known.empty()) {
    sfm::Reconstruction rec = sfm::MakeReconstruction(flight, fs, priors);
    sfm::IncrementalMapper mapper(mo, terrain);
    const double cpu0 = CpuSeconds();
    Timer wall;
    const sfm::MapperSummary m = mapper.RunWarmStarted(matches, known, &rec);
    const double wall_s = wall.ElapsedSeconds(), cpu_s = CpuSeconds() - cpu0;
    std::vector<Rigid3d> poses;
    std::vector<bool> reg;
    for (const sfm::Image& im : rec.images()) {
      poses.push_back(im.world_from_cam());
      reg.push_back(im.registered);
    }
    const PoseErrorStats e = PoseErrorsOf(poses, reg, truth_poses);
    const sfm::BundleAdjustmentSummary& g = m.last_global_ba;
    std::printf(
        "warm start (all %zu frames at the last run's poses): mapper + BA %.3f s wall, %.3f s CPU | global "
        "BA "
        "%.3f s, %d rounds, %d iterations (last: %s) | %zu/%zu registered, reproj %.3f px | %.2f cm / %.4f "
        "deg RMSE\n",
        m.num_warm_started, wall_s, cpu_s, m.global_ba_seconds, m.num_global_ba_rounds,
        m.global_ba_iterations, g.termination.c_str(), m.num_registered, m.num_images, m.reprojection_rmse_px,
        100 * e.position_rmse_m, e.rotation_rmse_deg);
  }
  std::printf("sequential step per frame (last run), mean ms per bin of %d frames:\n ", bin);
  for (size_t b = 0; b < last.frame_seconds.size(); b += bin) {
    const size_t e = std::min(last.frame_seconds.size(), b + bin);
    double s = 0;
    for (size_t i = b; i < e; ++i) s += last.frame_seconds[i];
    std::printf(" [%zu-%zu] %.1f", b, e - 1, 1e3 * s / (e - b));
  }
  std::printf("\n");
  double load[3] = {0, 0, 0};
  if (FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3) load[0] = -1;
    std::fclose(f);
  }
  std::printf("load average %.2f %.2f %.2f\n", load[0], load[1], load[2]);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> frames = {84, 250, 500};
  int features = 2000, threads = 2, repeat = 1;
  uint64_t seed = 1;
  bool gnss_single = false;
  sfm::IncrementalMapperOptions mo;
  std::string flight_dir, truth_dir;
  int bin = 12;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--frames"))
      frames = ParseList(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--features"))
      features = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--threads"))
      threads = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--seed"))
      seed = std::strtoull(argv[i + 1], nullptr, 10);
    else if (!std::strcmp(argv[i], "--repeat"))
      repeat = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--local-interval"))
      mo.local_ba.interval_images = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--local-window"))
      mo.local_ba.window_images = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--local-iterations"))
      mo.local_ba.max_num_iterations = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--global-iterations"))
      mo.global_ba.max_num_iterations = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--global-ftol"))
      mo.global_ba.function_tolerance = std::atof(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--local-ftol"))
      mo.ba.solver.function_tolerance = std::atof(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--global-rounds"))
      mo.global_ba.rounds = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--local-constant"))
      mo.local_ba.max_constant_images = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--local-obs"))
      mo.local_ba.observations_per_image = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--global-obs"))
      mo.global_ba.observations_per_image = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--attitude-scale"))
      mo.ba.attitude.sigma_scale = std::atof(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--no-attitude"))
      mo.ba.attitude.enabled = std::atoi(argv[i + 1]) == 0;
    else if (!std::strcmp(argv[i], "--gnss-scale"))
      mo.ba.gnss.sigma_scale = std::atof(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--local-radius"))
      mo.local_ba.initial_trust_region_radius = std::atof(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--global-radius"))
      mo.global_ba.initial_trust_region_radius = std::atof(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--local-stop"))
      mo.local_ba.stop_relative_decrease = std::atof(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--global-stop"))
      mo.global_ba.stop_relative_decrease = std::atof(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--ceres-progress"))
      mo.ba.solver.print_progress = std::atoi(argv[i + 1]) != 0;
    else if (!std::strcmp(argv[i], "--dense-schur-max"))
      mo.ba.solver.dense_schur_max_images = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--linear-solver")) {
      using L = sfm::CeresSolverOptions::LinearSolver;
      const std::string v = argv[i + 1];
      if (v == "auto") mo.ba.solver.linear_solver = L::kAuto;
      else if (v == "dense_schur") mo.ba.solver.linear_solver = L::kDenseSchur;
      else if (v == "sparse_schur") mo.ba.solver.linear_solver = L::kSparseSchur;
      else if (v == "iterative_schur") mo.ba.solver.linear_solver = L::kIterativeSchur;
      else {
        std::fprintf(stderr, "sfm_bench: --linear-solver must be auto, dense_schur, sparse_schur or iterative_schur (got %s)\n", v.c_str());
        return 2;
      }
    } else if (!std::strcmp(argv[i], "--flight"))
      flight_dir = argv[i + 1];
    else if (!std::strcmp(argv[i], "--truth"))
      truth_dir = argv[i + 1];
    else if (!std::strcmp(argv[i], "--bin"))
      bin = std::max(1, std::atoi(argv[i + 1]));
    else if (!std::strcmp(argv[i], "--gnss"))
      gnss_single = !std::strcmp(argv[i + 1], "single");
    else {
      std::fprintf(
          stderr,
          "usage: sfm_bench [--frames 84,250,500] [--features N] [--threads N] [--seed N] [--repeat N]\n"
          "                 [--local-interval N] [--local-window N] [--local-iterations N] [--local-constant N]\n"
          "                 [--global-iterations N] [--global-rounds N] [--local-obs N] [--global-obs N]\n"
          "                 [--global-ftol X] [--local-ftol X] [--linear-solver auto|dense_schur|sparse_schur|iterative_schur]\n"
          "                 [--dense-schur-max N] [--ceres-progress 1]\n"
          "                 [--local-radius X] [--global-radius X] [--local-stop X] [--global-stop X]\n"
          "                 [--attitude-scale X] [--no-attitude 1] [--gnss-scale X] [--gnss rtk|single]\n"
          "       sfm_bench --flight DIR --truth DIR [--features N] [--repeat N] [--bin N] (mapper options)\n");
      return 2;
    }
  }
  SetLogLevel(std::getenv("SFM_BENCH_DEBUG") ? LogLevel::kDebug : LogLevel::kWarning);
  if (!flight_dir.empty()) {
    if (truth_dir.empty()) {
      std::fprintf(stderr, "sfm_bench: --flight needs --truth (the simulator's truth folder)\n");
      return 2;
    }
    return RunOnFlight(flight_dir, truth_dir, features, threads, repeat, seed, bin, mo);
  }
  std::printf("sfm_bench: road scene, %s, %d features/frame, %d threads\n",
              gnss_single ? "single GNSS" : "RTK", features, threads);
  std::printf("(seconds; per frame: the sequential step of a frame in ms, mean over all frames, the first 84\n"
              " and the last 84; pos/rot: RMSE against the truth, sim3: after a best-fit similarity)\n");
  std::printf("%6s %7s %7s %6s | %6s %6s %6s %7s %6s | %6s %6s | %6s %6s %6s | %7s %7s %7s %6s\n", "frames",
              "points", "obs", "reg", "tracks", "regist", "triang", "localBA", "globBA", "total", "cpu", "frame",
              "f84", "l84", "pos_cm", "rot_deg", "sim3_cm", "rmse");
  for (int n : frames) {
    sim::SimOptions so;
    so.num_frames = n;
    so.seed = seed;
    so.radar = false;
    if (gnss_single) so.gnss = sim::GnssMode::kSingle;
    const sim::SimulatedFlight s = sim::Simulate(so);
    const LocalFrame frame(s.flight.Origin());
    fusion::FusionReport report;
    const fusion::FusedTrajectory traj =
        fusion::FuseFlight(s.flight, frame, fusion::FusionOptions{}, &report);
    const std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(s.flight, traj);
    sfm::SyntheticObservationOptions oo;
    oo.seed = seed;
    oo.features_per_frame = features;
    const sim::Scene* scene = s.scene.get();
    const sfm::SyntheticObservations obs = sfm::SynthesizeObservations(
        s.flight.cam.model, s.truth.world_from_cam,
        [scene](double x, double y) { return scene->GroundHeight(x, y); }, oo);
    const std::vector<sfm::ImagePrior> priors = sfm::MakeImagePriors(s.flight, frame, cams, {});
    const sim::Truth* truth = &s.truth;
    const sfm::TerrainHeightFn terrain = [truth](double x, double y) { return truth->GridHeightAt(x, y); };
    for (int r = 0; r < repeat; ++r) {
      sfm::Reconstruction rec = sfm::MakeReconstruction(s.flight, obs.features, priors);
      mo.num_threads = threads;
      mo.seed = seed;
      sfm::IncrementalMapper mapper(mo, terrain);
      const double cpu0 = CpuSeconds();
      const sfm::MapperSummary m = mapper.Run(obs.matches, &rec);
      const double cpu = CpuSeconds() - cpu0;
      double sp = 0, sr = 0;
      size_t k = 0;
      Eigen::Matrix3Xd src(3, rec.NumRegisteredImages()), dst(3, rec.NumRegisteredImages());
      for (const sfm::Image& im : rec.images()) {
        if (!im.registered) continue;
        const Rigid3d e = im.world_from_cam();
        sp += (e.translation - s.truth.world_from_cam[im.image_id].translation).squaredNorm();
        const double dr =
            RotationDistanceRad(e.rotation, s.truth.world_from_cam[im.image_id].rotation) * 180 / M_PI;
        sr += dr * dr;
        src.col(k) = e.translation;
        dst.col(k) = s.truth.world_from_cam[im.image_id].translation;
        ++k;
      }
      const Eigen::Matrix4d T = Eigen::umeyama(src, dst, true);
      const double aligned =
          std::sqrt(((T.topLeftCorner<3, 3>() * src).colwise() + T.topRightCorner<3, 1>() - dst)
                        .colwise()
                        .squaredNorm()
                        .mean());
      const double seq = m.registration_seconds + m.triangulation_seconds + m.local_ba_seconds;
      auto mean_ms = [&](size_t begin, size_t end) {
        double t = 0;
        for (size_t i = begin; i < end; ++i) t += m.frame_seconds[i];
        return 1e3 * t / std::max<size_t>(1, end - begin);
      };
      const size_t nf = m.frame_seconds.size(), w = std::min<size_t>(84, nf);
      std::printf(
          "%6d %7zu %7zu %6zu | %6.3f %6.3f %6.3f %7.3f %6.3f | %6.3f %6.3f | %6.1f %6.1f %6.1f | %7.2f %7.4f "
          "%7.2f %6.3f\n",
          n, m.num_points3D, m.num_observations, m.num_registered, m.tracks_seconds, m.registration_seconds,
          m.triangulation_seconds, m.local_ba_seconds, m.global_ba_seconds, m.total_seconds, cpu, 1e3 * seq / n,
          mean_ms(0, w), mean_ms(nf - w, nf), 100 * std::sqrt(sp / std::max<size_t>(k, 1)),
          std::sqrt(sr / std::max<size_t>(k, 1)), 100 * aligned, m.reprojection_rmse_px);
      std::fflush(stdout);
    }
  }
  return 0;
}
