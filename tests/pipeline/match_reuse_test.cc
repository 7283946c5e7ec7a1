// Reuse of pair matches across the streaming API's provisional passes and
// Finish (pipeline::PairMatchCache, ReusablePair, Survey::matched_pairs), on
// the bundled 24-frame sample flight.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "orthofuse/pipeline/pipeline.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

pipeline::PipelineOptions TestOptions() {
  pipeline::PipelineOptions o;
  o.threads = 2;
  return o;
}

// The sample's survey with its features extracted (as the stream has them).
struct SampleSurvey {
  pipeline::Survey survey;
  pipeline::Observations plain;  // ExtractAndMatch without any reuse
};

const SampleSurvey& Sample() {
  static const SampleSurvey* s = [] {
    auto* x = new SampleSurvey;
    const pipeline::PipelineOptions o = TestOptions();
    x->survey = pipeline::FlightSurvey(ReadFlight(testing::SourceDir() + "/data_samples/road24/flight"), o);
    x->plain = pipeline::ExtractAndMatch(x->survey, o);
    x->survey.precomputed_features = x->plain.features;
    return x;
  }();
  return *s;
}

void ExpectSameMatches(const matching::PairMatches& a, const matching::PairMatches& b) {
  EXPECT_EQ(a.frame_a, b.frame_a);
  EXPECT_EQ(a.frame_b, b.frame_b);
  EXPECT_EQ(a.verified, b.verified);
  EXPECT_EQ(a.num_candidates, b.num_candidates);
  EXPECT_EQ(a.num_putative, b.num_putative);
  ASSERT_EQ(a.matches.size(), b.matches.size()) << a.frame_a << "-" << a.frame_b;
  for (size_t i = 0; i < a.matches.size(); ++i) {
    EXPECT_EQ(a.matches[i].a, b.matches[i].a);
    EXPECT_EQ(a.matches[i].b, b.matches[i].b);
  }
  EXPECT_EQ(a.b_from_a_rotation, b.b_from_a_rotation);
  EXPECT_EQ(a.b_from_a_direction, b.b_from_a_direction);
}

// FramesToHoldFixed: known, older than the latest `recent`, no verified
// pair with one of them, and tied across strips (a verified pair more than
// the sequential window apart) or older than 8 x recent.
TEST(FramesToHoldFixed, KnownOldTiedFramesWithoutAVerifiedPairToTheLatest) {
  const size_t n = 40;
  const int recent = 3, sequential = 2;  // latest: 37, 38, 39; free while younger than 40 - 24 = 16
  std::vector<std::optional<Rigid3d>> known(36, Rigid3d());
  known[20].reset();  // not warm-started: never held
  auto pair = [](uint32_t a, uint32_t b, bool verified) {
    matching::PairMatches m;
    m.frame_a = a;
    m.frame_b = b;
    m.verified = verified;
    return m;
  };
  const std::vector<matching::PairMatches> matches = {
      pair(0, 1, true),    // old: held
      pair(17, 30, true),  // tied across strips: held
      pair(18, 19, true),  // sequential only, young: free
      pair(20, 33, true),  // 33 tied (20 unknown)
      pair(21, 38, true),  // paired with a latest frame: free
      pair(22, 39, false), // unverified: neither tied nor paired
      pair(5, 36, true),   // 36 has no known pose
  };
  const std::vector<bool> held = pipeline::FramesToHoldFixed(n, known, matches, recent, sequential);
  std::vector<bool> expected(n, false);
  for (int i = 0; i < 16; ++i) expected[i] = true;
  expected[17] = expected[30] = expected[33] = true;
  EXPECT_EQ(held, expected);
  EXPECT_EQ(pipeline::FramesToHoldFixed(n, known, matches, 0, sequential), std::vector<bool>(n, false));
  // A sequential window of 13: 17-30 and 20-33 (13 apart) are no ties.
  std::vector<bool> wide = expected;
  wide[17] = wide[30] = wide[33] = false;
  EXPECT_EQ(pipeline::FramesToHoldFixed(n, known, matches, recent, 13), wide);
  // recent >= the frames: none held.
  EXPECT_EQ(pipeline::FramesToHoldFixed(n, known, matches, 40, sequential), std::vector<bool>(n, false));
}

TEST(PriorShiftPx, PositionOverThePixelFootprintPlusRotationTimesFocal) {
  const Rigid3d a;
  Rigid3d b = a;
  EXPECT_EQ(pipeline::PriorShiftPx(a, b, 1000, 50), 0);
  EXPECT_EQ(pipeline::PriorShiftPx(a, b, 1000, -1), 0);  // unchanged: no height needed
  b.translation = Eigen::Vector3d(0.03, 0, 0.04);         // 5 cm at a 5 cm footprint: 1 px
  EXPECT_NEAR(pipeline::PriorShiftPx(a, b, 1000, 50), 1.0, 1e-12);
  b.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.002, Eigen::Vector3d::UnitX()));  // + 2 px
  EXPECT_NEAR(pipeline::PriorShiftPx(a, b, 1000, 50), 3.0, 1e-9);
  EXPECT_TRUE(std::isinf(pipeline::PriorShiftPx(a, b, 1000, 0)));
  EXPECT_TRUE(std::isinf(pipeline::PriorShiftPx(a, b, 1000, std::nan(""))));
}

TEST(MatchReuse, APassMatchesEveryPairOnceAndFinishTakesThemAsTheyWere) {
  const SampleSurvey& s = Sample();
  const pipeline::PipelineOptions o = TestOptions();
  ASSERT_GT(s.plain.matches.size(), 40u);

  // A matching-only pass with an empty cache matches every selected pair,
  // exactly as the batch does (same priors, per-pair seeds).
  const pipeline::PairMatchCache empty;
  const pipeline::ProvisionalPass pass = pipeline::RunProvisionalPass(s.survey, o, empty, nullptr, false);
  EXPECT_EQ(pass.pairs_matched, s.plain.matches.size());
  EXPECT_EQ(pass.pairs_reused, 0u);
  EXPECT_TRUE(pass.world_from_cam.empty());  // no SfM
  ASSERT_EQ(pass.new_pairs.size(), s.plain.matches.size());
  for (const matching::PairMatches& m : s.plain.matches) {
    const pipeline::CachedPairMatches* e = pass.new_pairs.Find(m.frame_a, m.frame_b);
    ASSERT_NE(e, nullptr);
    ASSERT_TRUE(e->matches);
    ExpectSameMatches(*e->matches, m);
    EXPECT_EQ(e->num_matches, m.matches.size());
    EXPECT_EQ(e->prior_a.translation, s.survey.camera_priors[m.frame_a].world_from_x.translation);
  }

  // A second pass over the same data takes every pair from the cache.
  const pipeline::ProvisionalPass again = pipeline::RunProvisionalPass(s.survey, o, pass.new_pairs, nullptr, false);
  EXPECT_EQ(again.pairs_matched, 0u);
  EXPECT_EQ(again.pairs_reused, s.plain.matches.size());

  // Finish with the cache (tolerance 0: exactly unchanged priors): the same
  // observations as the batch, every pair reused.
  pipeline::Survey finish = s.survey;
  finish.matched_pairs = &pass.new_pairs;
  pipeline::PipelineReport report;
  const pipeline::Observations obs = pipeline::ExtractAndMatch(finish, o, &report);
  ASSERT_EQ(obs.matches.size(), s.plain.matches.size());
  for (size_t i = 0; i < obs.matches.size(); ++i) ExpectSameMatches(obs.matches[i], s.plain.matches[i]);
  EXPECT_EQ(report.num_pairs_reused, s.plain.matches.size());
  EXPECT_EQ(report.num_pairs, s.plain.matches.size());
}

TEST(MatchReuse, PairsWhosePriorsMovedBeyondTheToleranceAreMatchedAgain) {
  const SampleSurvey& s = Sample();
  const pipeline::PipelineOptions o = TestOptions();
  const pipeline::PairMatchCache matched =
      pipeline::RunProvisionalPass(s.survey, o, {}, nullptr, false).new_pairs;

  // Frame 5's prior, as the cache remembers it, 0.5 m off (several px at
  // the sample's pixel footprint); every other entry's content is replaced by
  // a marker (no matches), so that a reused entry is recognisable.
  const uint32_t moved = 5;
  size_t with_moved = 0;
  pipeline::PairMatchCache cache;
  for (const auto& [key, entry] : matched.pairs()) {
    Rigid3d prior_a = entry.prior_a, prior_b = entry.prior_b;
    matching::PairMatches m = *entry.matches;
    if (key.first == moved) prior_a.translation.x() += 0.5;
    if (key.second == moved) prior_b.translation.x() += 0.5;
    if (key.first == moved || key.second == moved) {
      ++with_moved;
    } else {
      m.matches.clear();
      m.verified = false;
    }
    cache.Put(std::move(m), prior_a, prior_b);
  }
  ASSERT_GT(with_moved, 2u);

  pipeline::Survey finish = s.survey;
  finish.matched_pairs = &cache;
  finish.match_reuse_tolerance_px = 0.25;
  pipeline::PipelineReport report;
  const pipeline::Observations obs = pipeline::ExtractAndMatch(finish, o, &report);
  ASSERT_EQ(obs.matches.size(), s.plain.matches.size());
  EXPECT_EQ(report.num_pairs_reused, s.plain.matches.size() - with_moved);
  for (size_t i = 0; i < obs.matches.size(); ++i) {
    const matching::PairMatches& m = obs.matches[i];
    if (m.frame_a == moved || m.frame_b == moved) {
      ExpectSameMatches(m, s.plain.matches[i]);  // matched again with the survey's priors
    } else {
      EXPECT_TRUE(m.matches.empty());  // the (marked) cache entry, taken as it was
    }
  }

  // A tolerance above the shift takes the moved pairs from the cache too.
  finish.match_reuse_tolerance_px = 1000;
  pipeline::PipelineReport loose;
  pipeline::ExtractAndMatch(finish, o, &loose);
  EXPECT_EQ(loose.num_pairs_reused, s.plain.matches.size());
}

// PairMatchCache::SpillBefore moves the matches of the pairs whose later
// frame is before a given frame out of memory (here into a vector standing
// for the stream's spill file), keeping their priors and match counts: a
// matching-only pass decides reuse without reading them back; Finish()'s
// match stage and an SfM pass read them through the cache's reader and give
// what the resident cache gives.
TEST(MatchReuse, SpilledPairsAreReadBackOnlyWhenTheirMatchesAreNeeded) {
  const SampleSurvey& s = Sample();
  const pipeline::PipelineOptions o = TestOptions();
  const pipeline::PairMatchCache resident = pipeline::RunProvisionalPass(s.survey, o, {}, nullptr, false).new_pairs;
  pipeline::PairMatchCache cache;
  for (const auto& [key, e] : resident.pairs()) cache.Put(*e.matches, e.prior_a, e.prior_b);
  ASSERT_EQ(cache.size(), resident.size());
  std::vector<matching::PairMatches> store;
  std::vector<pipeline::PairMatchCache::Key> reads;
  cache.set_reader([&](const pipeline::PairMatchCache::Key& key, const pipeline::PairMatchCache::Place& place) {
    reads.push_back(key);
    EXPECT_EQ(place.bytes, 7u);
    return store.at(place.offset);
  });
  const pipeline::PairMatchCache::Writer write = [&](const matching::PairMatches& m) {
    store.push_back(m);
    return pipeline::PairMatchCache::Place{store.size() - 1, 7};
  };
  const size_t bytes0 = cache.ResidentBytes();
  EXPECT_EQ(cache.num_spilled(), 0u);
  EXPECT_GE(bytes0, cache.AllResidentBytes());  // capacity >= size
  const uint32_t cut = 12;
  size_t expected = 0, freed = 0;
  for (const auto& [key, e] : cache.pairs()) {
    if (key.second < cut) {
      ++expected;
      freed += sizeof(matching::PairMatches) + e.matches->matches.capacity() * sizeof(matching::FeatureMatch);
    }
  }
  ASSERT_GT(expected, 10u);
  ASSERT_LT(expected, cache.size());
  EXPECT_EQ(cache.SpillBefore(cut, write), expected);
  EXPECT_EQ(store.size(), expected);
  EXPECT_EQ(cache.num_spilled(), expected);
  EXPECT_EQ(cache.ResidentBytes(), bytes0 - freed);
  EXPECT_EQ(cache.SpillBefore(cut, write), 0u);  // nothing more before that frame
  for (const auto& [key, e] : cache.pairs()) {
    const pipeline::CachedPairMatches& r = *resident.Find(key.first, key.second);
    EXPECT_EQ(static_cast<bool>(e.matches), key.second >= cut);
    EXPECT_EQ(e.num_matches, r.matches->matches.size());
    EXPECT_EQ(e.prior_a.translation, r.prior_a.translation);
    EXPECT_EQ(e.prior_b.rotation.coeffs(), r.prior_b.rotation.coeffs());
  }
  EXPECT_TRUE(reads.empty());

  // A matching-only pass takes every pair without reading any back.
  const pipeline::ProvisionalPass again = pipeline::RunProvisionalPass(s.survey, o, cache, nullptr, false);
  EXPECT_EQ(again.pairs_reused, resident.size());
  EXPECT_TRUE(reads.empty());

  // Finish()'s match stage: the observations of the resident cache; the
  // spilled pairs read back once each.
  pipeline::Survey with_resident = s.survey, with_spilled = s.survey;
  with_resident.matched_pairs = &resident;
  with_spilled.matched_pairs = &cache;
  const pipeline::Observations a = pipeline::ExtractAndMatch(with_resident, o);
  const pipeline::Observations b = pipeline::ExtractAndMatch(with_spilled, o);
  ASSERT_EQ(a.matches.size(), b.matches.size());
  for (size_t i = 0; i < a.matches.size(); ++i) ExpectSameMatches(a.matches[i], b.matches[i]);
  EXPECT_EQ(reads.size(), expected);
  // An SfM pass: the same poses.
  reads.clear();
  const pipeline::ProvisionalPass sfm_a = pipeline::RunProvisionalPass(s.survey, o, resident, nullptr, true);
  const pipeline::ProvisionalPass sfm_b = pipeline::RunProvisionalPass(s.survey, o, cache, nullptr, true);
  EXPECT_EQ(reads.size(), expected);
  ASSERT_EQ(sfm_a.world_from_cam.size(), s.survey.camera_priors.size());
  ASSERT_EQ(sfm_b.world_from_cam.size(), sfm_a.world_from_cam.size());
  EXPECT_GE(sfm_a.sfm.num_registered, 20u);
  for (size_t i = 0; i < sfm_a.world_from_cam.size(); ++i) {
    EXPECT_EQ(sfm_a.world_from_cam[i].translation, sfm_b.world_from_cam[i].translation) << i;
    EXPECT_EQ(sfm_a.world_from_cam[i].rotation.coeffs(), sfm_b.world_from_cam[i].rotation.coeffs()) << i;
  }

  // A spilled pair matched again is resident again.
  const pipeline::PairMatchCache::Key first = cache.pairs().begin()->first;
  ASSERT_LT(first.second, cut);
  const pipeline::CachedPairMatches& r = *resident.Find(first.first, first.second);
  cache.Put(*r.matches, r.prior_a, r.prior_b);
  EXPECT_EQ(cache.num_spilled(), expected - 1);
  EXPECT_TRUE(cache.Find(first.first, first.second)->matches);

  // A writer that fails on its third pair: the two before stay spilled, that
  // one and the later ones resident; a later call spills them.
  const size_t rest = cache.size() - cache.num_spilled();
  int calls = 0;
  EXPECT_THROW(cache.SpillBefore(1000,
                                 [&](const matching::PairMatches& m) {
                                   if (++calls == 3) throw std::runtime_error("disk full");
                                   return write(m);
                                 }),
               std::runtime_error);
  EXPECT_EQ(cache.num_spilled(), expected - 1 + 2);
  EXPECT_EQ(cache.SpillBefore(1000, write), rest - 2);
  EXPECT_EQ(cache.num_spilled(), cache.size());
  EXPECT_EQ(cache.ResidentBytes(),
            cache.size() * (sizeof(pipeline::PairMatchCache::Key) + sizeof(pipeline::CachedPairMatches)));
  for (const auto& [key, e] : resident.pairs()) ExpectSameMatches(cache.Matches(key.first, key.second), *e.matches);
}

// RunSurvey on a survey given up (the stream's Finish()) moves its
// precomputed features into the matching and frees them after the SfM, with
// the same outputs as RunSurvey on a survey the caller keeps.
TEST(RunSurvey, AGivenUpSurveyYieldsItsFeaturesAndTheSameOutputs) {
  const SampleSurvey& s = Sample();
  pipeline::PipelineOptions o = TestOptions();
  o.write_html_report = false;
  const std::string dir = testing::MakeTempDir("runsurvey");
  const pipeline::Survey kept = s.survey;
  const pipeline::PipelineReport a = pipeline::RunSurvey(kept, dir + "/kept", o);
  pipeline::Survey given = s.survey;
  const pipeline::PipelineReport b = pipeline::RunSurvey(std::move(given), dir + "/given", o);
  EXPECT_EQ(kept.precomputed_features.size(), kept.flight.cam.frames.size());  // untouched
  EXPECT_TRUE(given.precomputed_features.empty());                             // moved out and freed
  EXPECT_EQ(given.camera_priors.size(), kept.camera_priors.size());            // the rest left as it was
  EXPECT_EQ(a.num_registered, b.num_registered);
  EXPECT_GT(b.num_features, 0u);
  EXPECT_EQ(a.num_features, b.num_features);
  for (const char* name : {"trajectory.txt", "ortho.tif", "dtm.tif"}) {
    EXPECT_TRUE(ReadTextFile(dir + "/kept/" + name) == ReadTextFile(dir + "/given/" + name)) << name;
  }
}

}  // namespace
}  // namespace orthofuse
