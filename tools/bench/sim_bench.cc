// Simulator benchmark: Simulate() (sensors + truth) and RenderFrame() times.
//
//   sim_bench [--frames N] [--render K]
// prints the time to simulate the default road (84 frames) and hill (222
// frames) flights, and the wall and CPU time per rendered 1920x1080 and
// 480x270 frame (median of K frames, all cores) plus the single-core cost of
// one Scene::Albedo call. CPU time does not depend on the machine's load.
#include <omp.h>

#include <algorithm>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/timer.h"

using namespace orthofuse;

namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  int render = 5;
  for (int i = 1; i + 1 < argc; ++i) {
    if (!std::strcmp(argv[i], "--render")) render = std::max(1, std::atoi(argv[i + 1]));
  }
  std::printf("threads: %d\n", omp_get_max_threads());
  for (sim::SceneKind kind : {sim::SceneKind::kRoad, sim::SceneKind::kHill}) {
    sim::SimOptions o;
    o.scene = kind;
    o.num_frames = kind == sim::SceneKind::kRoad ? 84 : 222;
    Timer t;
    const std::clock_t c0 = std::clock();
    const sim::SimulatedFlight s = sim::Simulate(o);
    const double t_sim = t.ElapsedSeconds(), cpu_sim = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    std::printf("simulate %s %d frames: %.2f s wall, %.2f s CPU (%.0f s of flight, %zu radar points)\n",
                sim::SceneKindName(kind), o.num_frames, t_sim, cpu_sim, (s.truth.body_t_ns.back() - s.truth.body_t_ns.front()) * 1e-9,
                s.flight.radar ? s.flight.radar->points.size() : size_t{0});
    if (kind != sim::SceneKind::kRoad) continue;
    for (const auto& size : std::vector<std::pair<int, int>>{{1920, 1080}, {480, 270}}) {
      sim::SimOptions ro = o;
      ro.width = size.first;
      ro.height = size.second;
      ro.radar = false;
      const sim::SimulatedFlight rs = sim::Simulate(ro);
      std::vector<double> times, cpu;
      for (int k = 0; k < render; ++k) {
        Timer tr;
        const std::clock_t c0 = std::clock();
        const cv::Mat img = sim::RenderFrame(rs, static_cast<size_t>(k * 7) % rs.truth.world_from_cam.size());
        cpu.push_back(static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
        times.push_back(tr.ElapsedSeconds());
      }
      std::printf("render %dx%d: %.3f s wall, %.3f s CPU (all threads) per frame (median of %d)\n", size.first,
                  size.second, Median(times), Median(cpu), render);
    }
    // Single-core Albedo (point evaluation, the evaluation API).
    Timer ta;
    double acc = 0;
    const int n = 200000;
    for (int i = 0; i < n; ++i) acc += s.scene->Albedo(-50 + 0.035 * (i % 1000), 0.035 * (i / 1000), 0.035).x();
    std::printf("Scene::Albedo single call: %.0f ns (checksum %.3f)\n", ta.ElapsedSeconds() / n * 1e9, acc);
  }
  return 0;
}
