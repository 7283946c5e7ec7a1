// GNSS/IMU fusion speed: simulates the flight (road scene, RTK with
// heading, 200 Hz IMU; 66 frames = ~70 s = ~14k IMU samples) and times
// FuseFlight: the first call in the process (cold: its buffers are fresh
// pages) and the median / best of the following calls, offline (forward +
// RTS smoother) and online (forward only). Prints milliseconds.
//   fusion_bench [FRAMES [REPEATS]]
#include <algorithm>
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
  return 0;
}
