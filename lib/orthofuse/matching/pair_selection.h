// Which image pairs to match.
//
// Two sources, merged (each pair once, a < b):
//  1. sequential: every frame with the next `sequential_window` frames in
//     capture order (along-track overlap of a strip);
//  2. footprint overlap: the ground footprint of each frame (the image border
//     lifted onto the ground with the prior pose: Ground::Intersect) is a
//     convex polygon in the world x-y plane; a pair whose footprints overlap
//     by at least min_overlap (intersection area / smaller footprint area) is
//     added, keeping per frame the max_overlap_neighbors best-overlapping
//     non-sequential partners. This finds the pairs across adjacent strips
//     of a lawnmower flight, which sequential pairing misses.
// Sequential pairs whose footprints do not overlap at all (e.g. across a
// turn to a distant strip) are dropped when drop_disjoint_sequential is set.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "orthofuse/matching/matcher.h"
#include "orthofuse/sensor/camera.h"

namespace orthofuse {
namespace matching {

struct PairSelectionOptions {
  int sequential_window = 4;           // pair frame i with i+1 .. i+N, frames (>= 0)
  double min_overlap = 0.25;           // footprint overlap for a non-sequential pair, fraction in (0, 1]
  int max_overlap_neighbors = 6;       // per frame, best non-sequential partners kept (>= 0; 0 = none)
  bool drop_disjoint_sequential = true;  // drop sequential pairs whose footprints are disjoint
  int border_samples = 4;              // points per image edge lifted for the footprint (>= 1)

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct ImagePair {
  uint32_t a = 0, b = 0;     // frame indices, a < b
  bool sequential = false;   // from the sequential window (else from footprint overlap)
  double overlap = 0;        // footprint overlap fraction (0 if a footprint is unknown)
};

// Ground footprint of a camera: convex polygon (counter-clockwise) in the
// world x-y plane, m. Empty if fewer than 3 border rays hit the ground.
std::vector<Eigen::Vector2d> Footprint(const CameraPrior& prior, const CameraModel& camera, const Ground& ground,
                                       int border_samples = 4);

// Area of intersection / area of the smaller of two convex CCW polygons.
double FootprintOverlap(const std::vector<Eigen::Vector2d>& p, const std::vector<Eigen::Vector2d>& q);

// Pairs for frames 0 .. priors.size()-1, sorted by (a, b). Throws
// OptionsError on bad options.
std::vector<ImagePair> SelectPairs(const std::vector<CameraPrior>& priors, const CameraModel& camera,
                                   const Ground& ground, const PairSelectionOptions& options);

}  // namespace matching
}  // namespace orthofuse
