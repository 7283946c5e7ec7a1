// Radar DTM speed and accuracy on simulated flights: simulates each scene
// (road and hill by default; 84 frames give the issue's ~350k radar
// returns), builds the DTM with the truth poses (best of N runs; threads as
// OMP_NUM_THREADS says), and prints wall seconds per stage, the CPU time of
// all threads, and |DTM - truth| over the cells under the flight (within the
// camera footprint of the strips).
//   terrain_bench [--scene road|hill|flat|all] [--seed N] [--frames N] [--runs N]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/dtm_evaluation.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/timer.h"

using namespace orthofuse;

namespace {

// One polyline per strip through the true camera positions.
std::vector<std::vector<Eigen::Vector2d>> StripTracks(const sim::Truth& truth) {
  std::vector<std::vector<Eigen::Vector2d>> tracks;
  for (size_t i = 0; i < truth.world_from_cam.size(); ++i) {
    if (i == 0 || truth.frame_strip[i] != truth.frame_strip[i - 1]) tracks.emplace_back();
    tracks.back().push_back(truth.world_from_cam[i].translation.head<2>());
  }
  return tracks;
}

int Usage() {
  std::fprintf(stderr,
               "usage: terrain_bench [--scene road|hill|flat|all] [--seed N] [--frames N] [--runs N]\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene = "all";
  uint64_t seed = 1;
  int frames = 84, runs = 3;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) return Usage();
    if (a == "--scene") {
      scene = argv[++i];
    } else if (a == "--seed") {
      seed = std::strtoull(argv[++i], nullptr, 10);
    } else if (a == "--frames") {
      frames = std::atoi(argv[++i]);
    } else if (a == "--runs") {
      runs = std::max(1, std::atoi(argv[++i]));
    } else {
      return Usage();
    }
  }
  std::vector<sim::SceneKind> kinds;
  if (scene == "all") {
    kinds = {sim::SceneKind::kRoad, sim::SceneKind::kHill};
  } else {
    sim::SceneKind k;
    if (!sim::ParseSceneKind(scene, &k)) return Usage();
    kinds = {k};
  }

  for (sim::SceneKind kind : kinds) {
    sim::SimOptions opt;
    opt.scene = kind;
    opt.seed = seed;
    opt.num_frames = frames;
    opt.width = 480;  // pixels are not rendered; the footprint does not depend on it
    opt.height = 270;
    const Timer sim_timer;
    const sim::SimulatedFlight s = sim::Simulate(opt);
    const double sim_s = sim_timer.ElapsedSeconds();
    const RadarSensor& radar = *s.flight.radar;
    std::printf("scene %s, seed %llu, %d frames: %zu radar returns in %zu scans (simulated in %.2f s)\n",
                sim::SceneKindName(kind), static_cast<unsigned long long>(seed), frames, radar.points.size(),
                radar.scans.size(), sim_s);

    terrain::RadarTerrainOptions options;
    terrain::RadarTerrainReport best;
    best.total_s = 1e30;
    double best_cpu_s = 1e30;
    terrain::Terrain dtm;
    for (int r = 0; r < runs; ++r) {
      terrain::RadarTerrainReport report;
      const std::clock_t c0 = std::clock();
      dtm = terrain::BuildRadarTerrain(
          radar, [&](int64_t t) { return s.truth.WorldFromBodyAt(t); }, options, &report);
      best_cpu_s = std::min(best_cpu_s, static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
      if (report.total_s < best.total_s) best = report;
    }
    std::printf("  %s\n", best.Summary().c_str());
    std::printf(
        "  seconds (best of %d): transform+gate %.4f, voxel %.4f, outliers %.4f, grid %.4f, total %.4f wall;"
        " %.4f CPU of all threads (load-independent)\n",
        runs, best.transform_s, best.voxel_s, best.outliers_s, best.grid_s, best.total_s, best_cpu_s);

    terrain::GridGeometry truth_grid{s.truth.grid_x0_m, s.truth.grid_y0_m, s.truth.grid_cell_m,
                                     s.truth.grid_cols, s.truth.grid_rows};
    const double half_width_m = 0.5 * opt.agl_m * s.flight.cam.model.width / s.flight.cam.model.fx;
    const std::vector<uint8_t> under =
        terrain::CellsNearTracks(truth_grid, StripTracks(s.truth), half_width_m);
    const terrain::DtmErrorStats stats =
        terrain::CompareToReference(dtm, truth_grid, s.truth.grid_height_m, under);
    std::printf("  under the flight (footprint half-width %.1f m): %s\n", half_width_m,
                stats.Summary().c_str());
    const terrain::DtmErrorStats all = terrain::CompareToReference(dtm, truth_grid, s.truth.grid_height_m);
    std::printf("  whole truth grid (%d x %d): %s\n", truth_grid.cols, truth_grid.rows,
                all.Summary().c_str());
  }
  return 0;
}
