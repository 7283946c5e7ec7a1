// Reuse of pair matches across the streaming API's provisional passes and
// Finish (pipeline::PairMatchCache, ReusablePair, Survey::matched_pairs), on
// the bundled 24-frame sample flight.
#include <gtest/gtest.h>

#include <cmath>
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
    const auto it = pass.new_pairs.find({m.frame_a, m.frame_b});
    ASSERT_NE(it, pass.new_pairs.end());
    ExpectSameMatches(it->second.matches, m);
    EXPECT_EQ(it->second.prior_a.translation, s.survey.camera_priors[m.frame_a].world_from_x.translation);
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
  pipeline::PairMatchCache cache = pipeline::RunProvisionalPass(s.survey, o, {}, nullptr, false).new_pairs;

  // Frame 5's prior, as the cache remembers it, 0.5 m off (several px at
  // the sample's pixel footprint); every other entry's content is replaced by
  // a marker (no matches), so that a reused entry is recognisable.
  const uint32_t moved = 5;
  size_t with_moved = 0;
  for (auto& [key, entry] : cache) {
    if (key.first == moved) entry.prior_a.translation.x() += 0.5;
    if (key.second == moved) entry.prior_b.translation.x() += 0.5;
    if (key.first == moved || key.second == moved) {
      ++with_moved;
    } else {
      entry.matches.matches.clear();
      entry.matches.verified = false;
    }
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
