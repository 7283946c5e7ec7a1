// DTM accuracy against a reference grid (the simulator's bare-earth truth,
// or a survey DTM): error statistics over a mask of cells, e.g. the cells
// under the flight (within the camera footprint of the track).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace terrain {

// |DTM - reference| over the evaluated cells (m). A cell where the DTM has
// no data counts in `cells` but not in the statistics: coverage says how
// many had a value.
struct DtmErrorStats {
  size_t cells = 0;  // reference cells evaluated (in the mask, reference valid)
  size_t cells_with_value = 0;
  double coverage = 0;  // cells_with_value / cells
  double median_abs_m = 0;
  double p95_abs_m = 0;
  double max_abs_m = 0;
  double mean_m = 0;  // signed mean (DTM - reference): bias

  std::string Summary() const;
};

// Mask over `grid`: cells whose centre is within radius_m of any of the
// polylines (world x-y, m), e.g. one per survey strip.
std::vector<uint8_t> CellsNearTracks(const GridGeometry& grid,
                                     const std::vector<std::vector<Eigen::Vector2d>>& tracks_xy,
                                     double radius_m);

// Compares dtm.Height() at every reference cell centre with mask[i] != 0
// (empty mask = every cell) and a finite reference height.
DtmErrorStats CompareToReference(const Terrain& dtm, const GridGeometry& reference_grid,
                                 const std::vector<float>& reference_heights_m,
                                 const std::vector<uint8_t>& mask = {});

}  // namespace terrain
}  // namespace orthofuse
