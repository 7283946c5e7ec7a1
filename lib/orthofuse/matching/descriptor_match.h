// Brute-force descriptor matching between two subsets of keypoints: the
// inner loop of every matcher (guided per block, unguided over everything),
// so the guided/unguided comparison measures only how many descriptors are
// compared.
//
// Distances: binary descriptors by Hamming distance (popcount on 64-bit
// words), float descriptors by Euclidean (L2) distance; FeatureMatch.distance
// is that distance (bits, or L2 of the descriptors as stored, e.g. unit-norm
// SIFT/RootSIFT in [0, 2]).
//
// Rules, the same for every matcher:
//  - ratio test (Lowe, IJCV 2004, sec. 7.1): a's best b is kept only if
//    d1 < ratio * d2, d2 the second-best distance among the candidates (a
//    single candidate passes: there is no competitor);
//  - mutual check: a's best b must also have a as its best among the
//    candidate a's (ties: the lower index wins);
//  - max_distance > 0: d1 <= max_distance.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "orthofuse/feature/types.h"
#include "orthofuse/matching/types.h"

namespace orthofuse {
namespace matching {

struct DescriptorMatchRules {
  double ratio = 0.8;         // Lowe ratio on distances (not squared), (0, 1]; >= 1 = off
  bool mutual = true;         // keep only mutual nearest neighbours
  double max_distance = 0;    // absolute cap (bits or L2); 0 = none
};

// Scratch space reused across calls (one per thread), so that per-block
// matching does not allocate.
struct MatchScratch {
  struct RowBest {
    uint32_t b = 0;  // position in the b subset
    float d1 = std::numeric_limits<float>::infinity();
    float d2 = std::numeric_limits<float>::infinity();
  };
  std::vector<RowBest> row_best;
  std::vector<float> row_dist;
  std::vector<float> col_best;
  std::vector<uint32_t> col_arg;
  std::vector<uint8_t> gathered_b;  // descriptors of the b subset, contiguous
  std::vector<uint32_t> keys, col_key;  // binary path: distance << 16 | index
};

// `count` contiguous descriptor rows (of the layout of the a descriptors)
// whose keypoint ids are ids[0 .. count) (ids == nullptr: first_id + k).
struct DescriptorRun {
  const uint8_t* rows = nullptr;
  size_t count = 0;
  const uint32_t* ids = nullptr;
  uint32_t first_id = 0;
};

// Matches every a in `a_idx` (indices into the rows of `a`) against the b
// rows given as contiguous runs (the candidates are all rows of all runs).
// Appends the matches to *out in a_idx order. Exact (no approximation). This
// is the kernel of every brute-force matcher: binary rows are read in place.
void MatchRunsBruteForce(const feature::Descriptors& a, const uint32_t* a_idx, size_t num_a, const DescriptorRun* b_runs,
                         size_t num_runs, const DescriptorMatchRules& rules, MatchScratch* scratch,
                         std::vector<FeatureMatch>* out);

// Matches every a in `a_idx` against the b's in `b_idx` (indices into the
// descriptor rows of `a` / `b`, which must have the same kind and dim).
// Appends the matches to *out in a_idx order. Exact (no approximation).
void MatchSubsetsBruteForce(const feature::Descriptors& a, const uint32_t* a_idx, size_t num_a,
                            const feature::Descriptors& b, const uint32_t* b_idx, size_t num_b,
                            const DescriptorMatchRules& rules, MatchScratch* scratch, std::vector<FeatureMatch>* out);

// One descriptor distance (Hamming bits or L2), for tests and checks.
float DescriptorDistance(const feature::Descriptors& a, size_t i, const feature::Descriptors& b, size_t j);

}  // namespace matching
}  // namespace orthofuse
