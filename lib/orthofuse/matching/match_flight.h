// Matching of all selected pairs of a flight, on all cores.
//
// Stages, each one OpenMP-parallel and timed separately (wall clock):
//  1. prepare: per frame undistortion, lifting onto the ground, bucketing
//     (PrepareFrame), once per frame whatever its number of pairs;
//  2. match: the matcher on every pair (putative matches);
//  3. verify: essential-matrix RANSAC on every pair (VerifyPair), seeded by
//     PairSeed(options.seed, a, b).
// Memory is bounded by a window of frames, not by the flight length: pair
// (a, b) belongs to step max(a, b); the steps are run in batches of
// batch_frames consecutive steps, each batch going through the three stages
// above. A frame is prepared in the batch of its first step and freed after
// the batch of its last one, so the PreparedFrames alive are those of the
// frames with a pair still to come (along a lawnmower flight: about two
// strips, the cross-strip partners) plus one batch, and the putative matches
// are those of one batch. A pair's result depends only on its two prepared
// frames and its seed, so the output is the same for any batch size
// (batch_frames = 0: one batch, every frame prepared at once).
// Output: one PairMatches per input pair, in the input order, whatever the
// thread schedule (deterministic for the same inputs and seed).
//
//   matching::MatchFlightOptions opt;    // guided BF, homogenisation 4
//   matching::MatchFlightStats stats;
//   std::vector<matching::ImagePair> pairs = matching::SelectPairs(priors, camera, ground, {});
//   std::vector<matching::PairMatches> m = matching::MatchFlight(features, priors, camera, ground, pairs, opt, &stats);
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "orthofuse/feature/types.h"
#include "orthofuse/matching/matcher.h"
#include "orthofuse/matching/pair_selection.h"
#include "orthofuse/matching/types.h"
#include "orthofuse/matching/verify.h"

namespace orthofuse {
namespace matching {

struct MatchFlightOptions {
  MatcherOptions matcher;
  VerifyOptions verify;
  uint64_t seed = 1;            // RANSAC and FLANN seeds derive from it per pair
  // false: skip stage 3; PairMatches then hold the putative matches
  // (verified = false), for inspection and benchmarking of the matching alone.
  bool verify_pairs = true;
  // Steps (frames) per batch (see above), >= 0; 0 = all frames in one batch.
  // Larger batches keep the cores busier (fewer barriers) and more frames alive.
  int batch_frames = 16;

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct MatchFlightStats {
  size_t num_pairs = 0;
  size_t num_verified = 0;
  size_t num_candidates = 0;   // summed over pairs
  size_t num_putative = 0;
  size_t num_inliers = 0;
  uint64_t num_comparisons = 0;  // descriptor pairs compared (brute force), summed over pairs
  double prepare_seconds = 0;  // wall clock of each stage, s
  double match_seconds = 0;
  double verify_seconds = 0;
  double total_seconds = 0;
  // CPU time of the process in each stage (all threads), s: what the stage
  // costs independently of other load on the machine.
  double prepare_cpu_seconds = 0;
  double match_cpu_seconds = 0;
  double verify_cpu_seconds = 0;
  // Memory of the stages (the window): most PreparedFrames alive at once,
  // their bytes (PreparedFrameBytes) at that moment, and the most putative
  // matches held at once (one batch's).
  size_t num_batches = 0;
  size_t peak_prepared_frames = 0;
  size_t peak_prepared_bytes = 0;
  size_t peak_putative_matches = 0;

  double InlierRatio() const { return num_putative ? static_cast<double>(num_inliers) / num_putative : 0.0; }
  std::string Summary() const;  // one line for the log
};

// features[i] and priors[i] belong to frame i; pairs index them. Throws
// OptionsError on bad options, std::invalid_argument if a pair indexes a
// missing frame or features and priors differ in size.
std::vector<PairMatches> MatchFlight(const std::vector<feature::FeatureSet>& features,
                                     const std::vector<CameraPrior>& priors, const CameraModel& camera,
                                     const Ground& ground, const std::vector<ImagePair>& pairs,
                                     const MatchFlightOptions& options, MatchFlightStats* stats = nullptr);

}  // namespace matching
}  // namespace orthofuse
