// GNSS/IMU fusion speed: simulates the flight (road scene, RTK with
// heading, 200 Hz IMU; 66 frames = ~70 s = ~14k IMU samples) and times
// FuseFlight: the first call in the process (cold: its buffers are fresh
// pages) and the median / best of the following calls, offline (forward +
// RTS smoother) and online (forward only). Prints milliseconds. Then prints
// the accuracy against the simulator's truth on the 84-frame road flight
// (seed 7) with RTK, single-point GNSS and without heading.
//   fusion_bench [FRAMES [REPEATS]]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "orthofuse/fusion/fusion.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

using namespace orthofuse;

namespace {

struct Figures {
  double cold_ms = 0, median_ms = 0, best_ms = 0, forward_ms = 0, smoother_ms = 0;
};

Figures Time(const Flight& flight, const LocalFrame& frame, const fusion::FusionOptions& options,
             int repeats) {
  Figures f;
  fusion::FusionReport report;
  std::vector<double> ms;
  for (int i = 0; i <= repeats; ++i) {
    Timer t;
    const fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, options, &report);
    const double elapsed = 1e3 * t.ElapsedSeconds();
    if (traj.empty()) std::abort();
    if (i == 0) {
      f.cold_ms = elapsed;
    } else {
      ms.push_back(elapsed);
    }
  }
  std::sort(ms.begin(), ms.end());
  f.median_ms = ms[ms.size() / 2];
  f.best_ms = ms.front();
  f.forward_ms = 1e3 * report.forward_seconds;
  f.smoother_ms = 1e3 * report.smoother_seconds;
  return f;
}

// Camera prior errors and the worst body position error in the dropout.
void PrintAccuracy(const char* label, sim::GnssMode gnss, bool heading) {
  sim::SimOptions so;
  so.seed = 7;
  so.gnss = gnss;
  so.heading = heading;
  so.radar = false;
  const sim::SimulatedFlight s = sim::Simulate(so);
  fusion::FusionReport report;
  const fusion::FusedTrajectory traj =
      fusion::FuseFlight(s.flight, LocalFrame(s.flight.Origin()), fusion::FusionOptions(), &report);
  const std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(s.flight, traj);
  double p2 = 0, r2 = 0;
  for (size_t i = 0; i < cams.size(); ++i) {
    p2 += (cams[i].world_from_x.translation - s.truth.world_from_cam[i].translation).squaredNorm();
    r2 += std::pow(
        RotationDistanceRad(cams[i].world_from_x.rotation, s.truth.world_from_cam[i].rotation) * 180.0 / M_PI,
        2);
  }
  double drop = 0;
  for (size_t i = 0; i < s.truth.body_t_ns.size(); ++i) {
    const int64_t t = s.truth.body_t_ns[i];
    if (t < s.truth.gnss_dropout_begin_ns || t >= s.truth.gnss_dropout_end_ns || !traj.Covers(t)) continue;
    drop =
        std::max(drop, (traj.WorldFromBody(t).translation - s.truth.world_from_body[i].translation).norm());
  }
  std::printf(
      "%-22s camera RMSE %.4f m, %.3f deg; max error in the %.1f s dropout %.4f m; GNSS rejected %d\n", label,
      std::sqrt(p2 / cams.size()), std::sqrt(r2 / cams.size()),
      1e-9 * static_cast<double>(s.truth.gnss_dropout_end_ns - s.truth.gnss_dropout_begin_ns), drop,
      report.gnss_rejected);
}

}  // namespace

int main(int argc, char** argv) {
  SetLogLevel(LogLevel::kError);
  sim::SimOptions so;
  so.scene = sim::SceneKind::kRoad;
  so.seed = 1;
  so.num_frames = argc > 1 ? std::atoi(argv[1]) : 66;
  so.radar = false;
  const int repeats = std::max(1, argc > 2 ? std::atoi(argv[2]) : 20);
  const sim::SimulatedFlight s = sim::Simulate(so);
  const Flight& flight = s.flight;
  const LocalFrame frame(flight.Origin());
  const double span_s =
      1e-9 * static_cast<double>(flight.imu.samples.back().t_ns - flight.imu.samples.front().t_ns);
  std::printf("flight: %.1f s, %zu IMU samples, %zu GNSS rows, %zu frames\n", span_s,
              flight.imu.samples.size(), flight.gnss.samples.size(), flight.cam.frames.size());

  fusion::FusionOptions offline;
  const Figures a = Time(flight, frame, offline, repeats);
  fusion::FusionOptions online;
  online.online = true;
  const Figures b = Time(flight, frame, online, repeats);
  std::printf(
      "offline (forward + RTS): cold %.2f ms, median %.2f ms, best %.2f ms (forward %.2f + smoother %.2f)\n",
      a.cold_ms, a.median_ms, a.best_ms, a.forward_ms, a.smoother_ms);
  std::printf("online (forward only):   cold %.2f ms, median %.2f ms, best %.2f ms\n", b.cold_ms, b.median_ms,
              b.best_ms);
  std::printf("per IMU sample (offline median): %.3f us\n", 1e3 * a.median_ms / flight.imu.samples.size());

  std::printf("accuracy vs truth, road seed 7, 84 frames, offline:\n");
  PrintAccuracy("RTK + heading:", sim::GnssMode::kRtk, true);
  PrintAccuracy("RTK, no heading:", sim::GnssMode::kRtk, false);
  PrintAccuracy("single point + heading:", sim::GnssMode::kSingle, true);
  return 0;
}
