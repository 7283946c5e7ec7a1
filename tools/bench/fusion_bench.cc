// GNSS/IMU fusion speed: simulates the flight (road scene, RTK with
// heading, 200 Hz IMU; 66 frames = ~70 s = ~14k IMU samples) and times
// FuseFlight: the first call in the process (cold: its buffers are fresh
// pages) and the median / best of the following calls, offline (forward +
// RTS smoother) and online (forward only; timed after the offline calls, so
// never cold). Prints milliseconds. Then prints
// the accuracy against the simulator's truth on the 84-frame road flight
// (seed 7) with RTK, single-point GNSS and without heading. Times are wall
// clock and process CPU time (user + system, page faults included); on the
// shared machine the CPU time is the load-independent figure.
//   fusion_bench [FRAMES [REPEATS]]
#include <sys/resource.h>
#include <time.h>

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

long MinorFaults() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

double CpuMs() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

struct Figures {
  double cold_ms = 0, median_ms = 0, best_ms = 0, forward_ms = 0, smoother_ms = 0;
  double cold_cpu_ms = 0, median_cpu_ms = 0;
  long cold_faults = 0, last_faults = 0;  // minor page faults
};

Figures Time(const Flight& flight, const LocalFrame& frame, const fusion::FusionOptions& options,
             int repeats) {
  Figures f;
  fusion::FusionReport report;
  std::vector<double> ms, cpu;
  for (int i = 0; i <= repeats; ++i) {
    const long faults0 = MinorFaults();
    const double cpu0 = CpuMs();
    Timer t;
    const fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, options, &report);
    const double elapsed = 1e3 * t.ElapsedSeconds();
    const double elapsed_cpu = CpuMs() - cpu0;
    if (traj.empty()) std::abort();
    f.last_faults = MinorFaults() - faults0;
    if (i == 0) {
      f.cold_faults = f.last_faults;
      f.cold_ms = elapsed;
      f.cold_cpu_ms = elapsed_cpu;
    } else {
      ms.push_back(elapsed);
      cpu.push_back(elapsed_cpu);
    }
  }
  std::sort(ms.begin(), ms.end());
  std::sort(cpu.begin(), cpu.end());
  f.median_cpu_ms = cpu[cpu.size() / 2];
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
      "offline (forward + RTS): wall cold %.2f ms, median %.2f ms, best %.2f ms (last: forward %.2f + "
      "smoother %.2f); CPU cold %.2f ms, median %.2f ms; minor page faults cold %ld, last %ld\n",
      a.cold_ms, a.median_ms, a.best_ms, a.forward_ms, a.smoother_ms, a.cold_cpu_ms, a.median_cpu_ms,
      a.cold_faults, a.last_faults);
  std::printf("online (forward only):   wall median %.2f ms, best %.2f ms; CPU median %.2f ms\n", b.median_ms,
              b.best_ms, b.median_cpu_ms);
  std::printf("per IMU sample (offline, median CPU): %.3f us\n",
              1e3 * a.median_cpu_ms / flight.imu.samples.size());

  std::printf("accuracy vs truth, road seed 7, 84 frames, offline:\n");
  PrintAccuracy("RTK + heading:", sim::GnssMode::kRtk, true);
  PrintAccuracy("RTK, no heading:", sim::GnssMode::kRtk, false);
  PrintAccuracy("single point + heading:", sim::GnssMode::kSingle, true);
  return 0;
}
