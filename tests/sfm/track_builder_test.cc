#include "orthofuse/sfm/track_builder.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace sfm {
namespace {

matching::PairMatches Pair(uint32_t a, uint32_t b, std::vector<matching::FeatureMatch> m) {
  matching::PairMatches p;
  p.frame_a = a;
  p.frame_b = b;
  p.matches = std::move(m);
  p.verified = true;
  return p;
}

std::vector<TrackElement> Elements(std::initializer_list<std::pair<image_t, point2D_t>> e) {
  std::vector<TrackElement> v;
  for (const auto& [i, k] : e) v.push_back({i, k});
  return v;
}

TEST(BuildTracks, ChainsMatchesAcrossFrames) {
  // Keypoint 0 of frame 0 -> 3 of frame 1 -> 7 of frame 2, and 0-2 directly;
  // a second track 1 (frame 0) - 1 (frame 2); a lone match in an unverified pair.
  std::vector<matching::PairMatches> pairs = {Pair(0, 1, {{0, 3, 10}}), Pair(1, 2, {{3, 7, 10}}),
                                              Pair(0, 2, {{0, 7, 10}, {1, 1, 20}})};
  matching::PairMatches unverified = Pair(1, 2, {{4, 5, 1}});
  unverified.verified = false;
  pairs.push_back(unverified);
  const TrackSet t = BuildTracks({2, 5, 8}, pairs, {});
  ASSERT_EQ(t.tracks.size(), 2u);
  EXPECT_EQ(t.tracks[0].elements, Elements({{0, 0}, {1, 3}, {2, 7}}));
  EXPECT_EQ(t.tracks[1].elements, Elements({{0, 1}, {2, 1}}));
  EXPECT_EQ(t.num_matches, 4u);
  EXPECT_EQ(t.num_conflicting_components, 0u);
  EXPECT_DOUBLE_EQ(t.MeanTrackLength(), 2.5);

  TrackBuilderOptions three;
  three.min_track_length = 3;
  EXPECT_EQ(BuildTracks({2, 5, 8}, pairs, three).tracks.size(), 1u);
}

TEST(BuildTracks, SplitsAConflictingTrackByMatchDistance) {
  // Frame 1 keypoints 3 and 4 both end up with frame 0 keypoint 0: the wrong
  // match 0-4 (distance 90) loses to the good chain (distances 10-20).
  std::vector<matching::PairMatches> pairs = {
      Pair(0, 1, {{0, 3, 10}, {0, 4, 90}}),  // 0-4 is wrong
      Pair(1, 2, {{3, 6, 12}, {4, 5, 15}}),  // 4 and 5 form their own physical point
      Pair(0, 2, {{0, 6, 20}}),
  };
  const TrackSet t = BuildTracks({1, 5, 7}, pairs, {});
  EXPECT_EQ(t.num_components, 1u);
  EXPECT_EQ(t.num_conflicting_components, 1u);
  EXPECT_EQ(t.num_dropped_edges, 1u);  // the 0-4 edge
  ASSERT_EQ(t.tracks.size(), 2u);
  EXPECT_EQ(t.tracks[0].elements, Elements({{0, 0}, {1, 3}, {2, 6}}));
  EXPECT_EQ(t.tracks[1].elements, Elements({{1, 4}, {2, 5}}));
  EXPECT_EQ(t.num_split_tracks, 2u);
  // Every image appears at most once per track.
  for (const Track& track : t.tracks) {
    for (size_t i = 1; i < track.elements.size(); ++i) {
      EXPECT_LT(track.elements[i - 1].image_id, track.elements[i].image_id);
    }
  }
  TrackBuilderOptions drop;
  drop.split_conflicts = false;
  EXPECT_TRUE(BuildTracks({1, 5, 7}, pairs, drop).tracks.empty());
}

TEST(BuildTracks, RejectsBadMatchesNamingThePair) {
  try {
    BuildTracks({2, 2}, {Pair(0, 1, {{0, 1, 1}, {5, 0, 1}})}, {});
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("pair 0 (frames 0, 1): match 1 keypoint index out of range"));
  }
  EXPECT_THROW(BuildTracks({2, 2}, {Pair(1, 0, {{0, 0, 1}})}, {}), InputError);
  EXPECT_THROW(BuildTracks({2, 2}, {Pair(0, 2, {{0, 0, 1}})}, {}), InputError);
  TrackBuilderOptions bad;
  bad.min_track_length = 1;
  EXPECT_THROW(BuildTracks({2, 2}, {}, bad), OptionsError);
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
