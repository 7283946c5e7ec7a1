// Test helpers for DTMs of simulated flights: the truth grid and the cells
// under the flight (within the camera footprint half-width of the strips).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/dtm_evaluation.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace testing {

inline terrain::GridGeometry TruthGrid(const sim::Truth& truth) {
  return {truth.grid_x0_m, truth.grid_y0_m, truth.grid_cell_m, truth.grid_cols, truth.grid_rows};
}

// Mask over TruthGrid: cells within the camera footprint half-width of the
// polylines through the true camera positions of each strip.
inline std::vector<uint8_t> UnderTheFlight(const sim::SimulatedFlight& s) {
  std::vector<std::vector<Eigen::Vector2d>> tracks;
  for (size_t i = 0; i < s.truth.world_from_cam.size(); ++i) {
    if (i == 0 || s.truth.frame_strip[i] != s.truth.frame_strip[i - 1]) tracks.emplace_back();
    tracks.back().push_back(s.truth.world_from_cam[i].translation.head<2>());
  }
  const double half_width_m = 0.5 * s.options.agl_m * s.flight.cam.model.width / s.flight.cam.model.fx;
  return terrain::CellsNearTracks(TruthGrid(s.truth), tracks, half_width_m);
}

// A flight of `kind` without rendering (480 x 270: the footprint does not
// depend on the resolution).
inline sim::SimulatedFlight SimulateScene(sim::SceneKind kind, int frames, uint64_t seed = 1,
                                          bool radar = true) {
  sim::SimOptions o;
  o.scene = kind;
  o.seed = seed;
  o.num_frames = frames;
  o.width = 480;
  o.height = 270;
  o.radar = radar;
  return sim::Simulate(o);
}

}  // namespace testing
}  // namespace orthofuse
