// Grid-adaptive keypoint selection: spreads a capped number of keypoints
// over the image instead of letting the few textured areas (a road edge, a
// farm yard) take them all, which is what low-texture farmland needs for a
// well-conditioned reconstruction.
//
// The image is cut into square cells; each cell's candidates are ranked by
// detector response; then the selection takes rank 0 of every cell, then
// rank 1 of every cell, ... (within one rank, strongest first) until `cap`
// keypoints are taken. A cell with few candidates gives all it has and the
// others fill the quota, so the cap is reached whenever there are enough
// candidates, and the result is deterministic (ties broken by index).
#pragma once

#include <cstddef>
#include <vector>

namespace orthofuse {
namespace feature {

struct GridCandidate {
  float x = 0, y = 0;   // pixels
  float response = 0;   // larger = stronger
};

// Indices into `candidates` of the selected keypoints, in selection order.
// cell_px <= 0 disables the grid (the `cap` strongest are taken). Candidates
// outside [0, width) x [0, height) go to the nearest border cell.
std::vector<size_t> SelectGridAdaptive(const std::vector<GridCandidate>& candidates, int width, int height,
                                       int cell_px, size_t cap);

}  // namespace feature
}  // namespace orthofuse
