// Mapper + bundle adjustment speed on synthetic observations: for each flight
// length (frames), simulates the road flight (sim::Simulate, RTK), fuses the
// priors (fusion::FuseFlight), synthesises FEATURES keypoints per frame with
// matches (sfm/synthetic.h) and runs the incremental mapper. Prints the
// time of each stage (wall and process CPU), the sequential part per frame
// (registration + triangulation + local BA, which must stay flat as the
// flight grows) and the accuracy against the truth. Input preparation is
// not timed.
//   sfm_bench [--frames 84,250,500] [--features 2000] [--threads 2] [--seed 1] [--repeat 1]
//             [--local-interval N] [--local-window N] [--local-iterations N]
//             [--global-iterations N] [--global-rounds N] [--local-obs N] [--global-obs N]
//             [--attitude-scale X] [--no-attitude 1] [--gnss rtk|single]   (mapper options, defaults
//             otherwise)
#include <time.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

#include "orthofuse/fusion/fusion.h"
#include "orthofuse/sfm/incremental_mapper.h"
#include "orthofuse/sfm/sensor_priors.h"
#include "orthofuse/sfm/synthetic.h"
#include "orthofuse/sim/simulator.h"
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

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> frames = {84, 250, 500};
  int features = 2000, threads = 2, repeat = 1;
  uint64_t seed = 1;
  bool gnss_single = false;
  sfm::IncrementalMapperOptions mo;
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
    else if (!std::strcmp(argv[i], "--global-rounds"))
      mo.global_ba.rounds = std::atoi(argv[i + 1]);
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
    else if (!std::strcmp(argv[i], "--gnss"))
      gnss_single = !std::strcmp(argv[i + 1], "single");
    else {
      std::fprintf(
          stderr,
          "usage: sfm_bench [--frames 84,250,500] [--features N] [--threads N] [--seed N] [--repeat N]\n"
          "                 [--local-interval N] [--local-window N] [--local-iterations N]\n"
          "                 [--global-iterations N] [--global-rounds N] [--local-obs N] [--global-obs N]\n"
          "                 [--attitude-scale X] [--no-attitude 1] [--gnss rtk|single]\n");
      return 2;
    }
  }
  SetLogLevel(std::getenv("SFM_BENCH_DEBUG") ? LogLevel::kDebug : LogLevel::kWarning);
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
