// The simulator's truth height grid as a terrain::Terrain (tests that match,
// reconstruct or render over the exact ground).
#pragma once

#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace testing {

inline terrain::Terrain TruthTerrain(const sim::Truth& t) {
  terrain::GridGeometry g;
  g.x0_m = t.grid_x0_m;
  g.y0_m = t.grid_y0_m;
  g.cell_m = t.grid_cell_m;
  g.cols = t.grid_cols;
  g.rows = t.grid_rows;
  return terrain::Terrain(g, t.grid_height_m);
}

}  // namespace testing
}  // namespace orthofuse
