// Feature tracks from the verified pairwise matches.
//
// Every keypoint of every image is a node; every verified match an edge.
// Tracks are the connected components (union-find with path halving and
// union by size, Tarjan 1975). A component holding two keypoints of the
// same image is "conflicting" (a wrong match, or a repeated texture, joined
// two physical points): it is split by re-running the union over its own
// edges in order of increasing descriptor distance and skipping every edge
// that would put two keypoints of one image into one set (Kruskal-style
// greedy, so the most reliable matches decide). Components shorter than
// min_track_length are dropped.
//
//   sfm::TrackSet tracks = sfm::BuildTracks(num_keypoints, pair_matches, {});
//   for (const sfm::Track& t : tracks.tracks) { t.elements ... }
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "orthofuse/matching/types.h"
#include "orthofuse/sfm/types.h"

namespace orthofuse {
namespace sfm {

struct TrackBuilderOptions {
  int min_track_length = 2;     // observations, >= 2
  bool split_conflicts = true;  // false: drop conflicting components whole

  std::string Validate() const;
};

struct Track {
  std::vector<TrackElement> elements;  // sorted by image id, one per image
};

struct TrackSet {
  std::vector<Track> tracks;              // ordered by their first element
  size_t num_matches = 0;                 // edges read (duplicates included)
  size_t num_components = 0;              // components of >= 2 keypoints before splitting
  size_t num_conflicting_components = 0;  // components with two keypoints in one image
  size_t num_split_tracks = 0;            // tracks produced by splitting them
  size_t num_dropped_edges = 0;           // edges skipped while splitting
  double MeanTrackLength() const;
};

// num_keypoints[i] is the keypoint count of frame i. Throws InputError
// (file "<pair matches>", naming the pair and match) when a match indexes a
// frame or keypoint out of range, or a pair has frame_a >= frame_b; throws
// OptionsError on bad options. Only pairs with `verified` set are used.
TrackSet BuildTracks(const std::vector<size_t>& num_keypoints,
                     const std::vector<matching::PairMatches>& pairs, const TrackBuilderOptions& options);

}  // namespace sfm
}  // namespace orthofuse
