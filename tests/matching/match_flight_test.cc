// Extraction + pair selection + guided matching + verification on a small
// rendered flight of the simulator (2 strips of 8 frames, 640 x 360), judged
// against the simulator's truth.
#include "orthofuse/matching/match_flight.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <array>
#include <cmath>
#include <cstring>
#include <random>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/error.h"
#include "testing/truth_terrain.h"

namespace orthofuse {
namespace matching {
namespace {

struct Flight16 {
  sim::SimulatedFlight sim;
  terrain::Terrain dtm;
  std::vector<feature::FeatureSet> features;
  std::vector<CameraPrior> priors;
  std::vector<ImagePair> pairs;
};

// Priors: truth + seeded noise (5 cm, 0.08 deg), with that covariance.
std::vector<CameraPrior> NoisyPriors(const sim::Truth& t, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, 1);
  const double sigma_pos = 0.05, sigma_rot = 0.08 * M_PI / 180;
  std::vector<CameraPrior> out(t.world_from_cam.size());
  for (size_t i = 0; i < out.size(); ++i) {
    const Eigen::Vector3d dr(n(rng) * sigma_rot, n(rng) * sigma_rot, n(rng) * sigma_rot);
    const Eigen::Vector3d dp(n(rng) * sigma_pos, n(rng) * sigma_pos, n(rng) * sigma_pos);
    out[i].world_from_cam = t.world_from_cam[i];
    out[i].world_from_cam.rotation =
        Eigen::Quaterniond(Eigen::AngleAxisd(dr.norm(), dr.normalized())) * out[i].world_from_cam.rotation;
    out[i].world_from_cam.translation += dp;
    out[i].covariance.setZero();
    out[i].covariance.topLeftCorner<3, 3>().diagonal().setConstant(sigma_rot * sigma_rot);
    out[i].covariance.bottomRightCorner<3, 3>().diagonal().setConstant(sigma_pos * sigma_pos);
  }
  return out;
}

// Fraction of matches whose A keypoint, lifted with A's TRUE pose onto the
// true ground and projected with B's TRUE pose, lands within max_px of B's.
double TrueFraction(const Flight16& f, const std::vector<PairMatches>& result, double max_px, size_t* checked) {
  const CameraModel& cam = f.sim.flight.cam.model;
  size_t good = 0, n = 0;
  for (const PairMatches& pm : result) {
    const Rigid3d& wa = f.sim.truth.world_from_cam[pm.frame_a];
    const Rigid3d bw = f.sim.truth.world_from_cam[pm.frame_b].Inverse();
    for (const FeatureMatch& m : pm.matches) {
      const feature::Keypoint& ka = f.features[pm.frame_a].keypoints[m.a];
      const feature::Keypoint& kb = f.features[pm.frame_b].keypoints[m.b];
      const Eigen::Vector3d ray = wa.rotation * cam.Unproject({ka.x, ka.y});
      double t = 0;
      ++n;
      Eigen::Vector2d q;
      if (f.sim.scene->IntersectGround(wa.translation, ray, 1e4, &t) && cam.Project(bw * (wa.translation + t * ray), &q) &&
          (q - Eigen::Vector2d(kb.x, kb.y)).norm() <= max_px) {
        ++good;
      }
    }
  }
  *checked = n;
  return n ? static_cast<double>(good) / n : 0.0;
}

class MatchFlightTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    f_ = new Flight16;
    sim::SimOptions o;
    o.num_frames = 16;
    o.frames_per_strip = 8;
    o.width = 640;
    o.height = 360;
    o.radar = false;
    o.seed = 5;
    f_->sim = sim::Simulate(o);
    const sim::Truth& t = f_->sim.truth;
    f_->dtm = testing::TruthTerrain(t);
    feature::ExtractorOptions eo;
    eo.max_features = 1000;
    f_->features = feature::ExtractFeaturesBatch(
        t.world_from_cam.size(), o.width, o.height, [&](size_t i) { return sim::RenderFrame(f_->sim, i); }, {}, eo);
    f_->priors = NoisyPriors(t, 17);
    f_->pairs = SelectPairs(f_->priors, f_->sim.flight.cam.model, Ground{&f_->dtm, 0.0}, {});
  }
  static void TearDownTestSuite() {
    delete f_;
    f_ = nullptr;
  }
  static Ground GroundOf() { return Ground{&f_->dtm, 0.5 * (f_->dtm.min_height_m() + f_->dtm.max_height_m())}; }
  static std::vector<PairMatches> Match(const MatchFlightOptions& o, MatchFlightStats* stats = nullptr) {
    return MatchFlight(f_->features, f_->priors, f_->sim.flight.cam.model, GroundOf(), f_->pairs, o, stats);
  }
  static bool CrossStrip(const PairMatches& p) {
    return f_->sim.truth.frame_strip[p.frame_a] != f_->sim.truth.frame_strip[p.frame_b];
  }
  static Flight16* f_;
};
Flight16* MatchFlightTest::f_ = nullptr;

TEST_F(MatchFlightTest, GuidedMatchesAreTrueCorrespondencesAndCrossStripPairsVerify) {
  size_t cross_pairs = 0, overlapping = 0;
  for (const ImagePair& p : f_->pairs) {
    cross_pairs += f_->sim.truth.frame_strip[p.a] != f_->sim.truth.frame_strip[p.b];
    overlapping += p.overlap >= 0.3;
  }
  ASSERT_GE(cross_pairs, 20u);
  // Homogenisation off, and at 16 per block (the 18 blocks of a 640 x 360
  // frame then allow 288 matches, about the density of the default 4 on the
  // 144 blocks of a 1920 x 1080 frame).
  for (int homogenize : {0, 16}) {
    SCOPED_TRACE(homogenize);
    MatchFlightOptions o;
    o.matcher.guided.homogenize_per_block = homogenize;
    MatchFlightStats stats;
    const std::vector<PairMatches> result = Match(o, &stats);
    ASSERT_EQ(result.size(), f_->pairs.size());
    size_t checked = 0;
    const double fraction = TrueFraction(*f_, result, 2.0, &checked);
    EXPECT_GE(fraction, 0.95) << "of " << checked;
    EXPECT_GT(checked, homogenize ? 4000u : 5000u);
    size_t cross_verified = 0, overlapping_verified = 0;
    for (size_t k = 0; k < result.size(); ++k) {
      EXPECT_EQ(result[k].frame_a, f_->pairs[k].a);
      EXPECT_EQ(result[k].frame_b, f_->pairs[k].b);
      EXPECT_LE(result[k].matches.size(), result[k].num_putative);
      EXPECT_LE(result[k].num_putative, result[k].num_candidates);
      if (homogenize) {
        EXPECT_LE(result[k].num_putative, 6u * 3u * homogenize);
      }
      EXPECT_EQ(result[k].verified, result[k].matches.size() >= static_cast<size_t>(o.verify.min_inliers));
      if (CrossStrip(result[k]) && result[k].verified) ++cross_verified;
      if (f_->pairs[k].overlap >= 0.3 && result[k].verified) ++overlapping_verified;
    }
    // Cross-strip pairs (opposite headings: features rotated by ~180 deg) verify too.
    EXPECT_GE(cross_verified, cross_pairs * 9 / 10) << "of " << cross_pairs;
    EXPECT_GE(overlapping_verified, overlapping * 19 / 20) << "of " << overlapping;
    EXPECT_EQ(stats.num_pairs, result.size());
  }
}

TEST_F(MatchFlightTest, SameSeedSameOutputOnAnyNumberOfThreads) {
  for (MatcherKind kind : {MatcherKind::kGuidedBruteForce, MatcherKind::kGuidedFlann}) {
    SCOPED_TRACE(MatcherKindName(kind));
    MatchFlightOptions o;
    o.matcher.kind = kind;
    o.seed = 3;
    const int threads = omp_get_max_threads();
    omp_set_num_threads(1);
    const std::vector<PairMatches> one = Match(o);
    omp_set_num_threads(std::max(2, threads));
    const std::vector<PairMatches> two = Match(o);
    omp_set_num_threads(threads);
    ASSERT_EQ(one.size(), two.size());
    for (size_t k = 0; k < one.size(); ++k) {
      ASSERT_EQ(one[k].verified, two[k].verified);
      ASSERT_EQ(one[k].num_putative, two[k].num_putative);
      ASSERT_EQ(one[k].matches.size(), two[k].matches.size());
      for (size_t m = 0; m < one[k].matches.size(); ++m) {
        ASSERT_EQ(one[k].matches[m].a, two[k].matches[m].a);
        ASSERT_EQ(one[k].matches[m].b, two[k].matches[m].b);
      }
      ASSERT_EQ(one[k].b_from_a_rotation, two[k].b_from_a_rotation);
    }
  }
}

TEST_F(MatchFlightTest, GuidedFindsAtLeastAsManyVerifiedInliersAsUnguided) {
  MatchFlightOptions o;
  o.matcher.guided.homogenize_per_block = 0;
  MatchFlightStats guided, unguided;
  Match(o, &guided);
  o.matcher.kind = MatcherKind::kBruteForce;
  const std::vector<PairMatches> u = Match(o, &unguided);
  EXPECT_GE(guided.num_inliers, unguided.num_inliers);
  EXPECT_LT(guided.num_comparisons * 10, unguided.num_comparisons);
  EXPECT_LT(guided.num_candidates, unguided.num_candidates);
}

// Exact equality of two match outputs, field by field.
void ExpectSameMatches(const std::vector<PairMatches>& x, const std::vector<PairMatches>& y) {
  ASSERT_EQ(x.size(), y.size());
  for (size_t k = 0; k < x.size(); ++k) {
    SCOPED_TRACE(k);
    ASSERT_EQ(x[k].frame_a, y[k].frame_a);
    ASSERT_EQ(x[k].frame_b, y[k].frame_b);
    ASSERT_EQ(x[k].num_candidates, y[k].num_candidates);
    ASSERT_EQ(x[k].num_putative, y[k].num_putative);
    ASSERT_EQ(x[k].verified, y[k].verified);
    ASSERT_EQ(x[k].matches.size(), y[k].matches.size());
    for (size_t m = 0; m < x[k].matches.size(); ++m) {
      ASSERT_EQ(x[k].matches[m].a, y[k].matches[m].a);
      ASSERT_EQ(x[k].matches[m].b, y[k].matches[m].b);
      ASSERT_EQ(x[k].matches[m].distance, y[k].matches[m].distance);
    }
    ASSERT_EQ(x[k].b_from_a_rotation, y[k].b_from_a_rotation);
    ASSERT_EQ(x[k].b_from_a_direction, y[k].b_from_a_direction);
  }
}

// The rendered two-strip flight: frames prepared batch by batch (1, 3 frames)
// give exactly the matches of all frames prepared at once (batch_frames 0,
// the schedule before batching), for guided BF and guided FLANN (whose
// per-frame window indices are seeded by frame, not by schedule).
TEST_F(MatchFlightTest, BatchedPreparationGivesTheMatchesOfAllFramesAtOnce) {
  for (MatcherKind kind : {MatcherKind::kGuidedBruteForce, MatcherKind::kGuidedFlann}) {
    SCOPED_TRACE(MatcherKindName(kind));
    MatchFlightOptions o;
    o.matcher.kind = kind;
    o.batch_frames = 0;
    MatchFlightStats all_stats;
    const std::vector<PairMatches> all = Match(o, &all_stats);
    EXPECT_EQ(all_stats.num_batches, 1u);
    EXPECT_EQ(all_stats.peak_prepared_frames, f_->features.size());
    EXPECT_GT(all_stats.num_inliers, 2000u);
    for (int batch : {1, 3}) {
      SCOPED_TRACE(batch);
      o.batch_frames = batch;
      MatchFlightStats stats;
      const std::vector<PairMatches> batched = Match(o, &stats);
      ExpectSameMatches(all, batched);
      EXPECT_EQ(stats.num_inliers, all_stats.num_inliers);
      EXPECT_EQ(stats.num_comparisons, all_stats.num_comparisons);
      EXPECT_GT(stats.num_batches, 1u);
      EXPECT_LT(stats.peak_prepared_frames, f_->features.size());
      EXPECT_LT(stats.peak_prepared_bytes, all_stats.peak_prepared_bytes);
      EXPECT_LT(stats.peak_putative_matches, all_stats.peak_putative_matches);
    }
  }
}

// A lawnmower flight of strips of 10 frames with synthetic features (ground
// points of the scene with random binary descriptors, projected with the true
// poses: no rendering, so 3 and 6 strips stay fast). The prepared frames alive
// are bounded by two strips plus a batch whatever the flight length, the
// output does not depend on the batch size, and the cross-strip pairs verify.
struct SyntheticFlight {
  sim::SimulatedFlight sim;
  terrain::Terrain dtm;
  std::vector<feature::FeatureSet> features;
  std::vector<CameraPrior> priors;
  std::vector<ImagePair> pairs;
};

SyntheticFlight MakeSyntheticFlight(int strips, int frames_per_strip) {
  SyntheticFlight f;
  sim::SimOptions o;
  o.num_frames = strips * frames_per_strip;
  o.frames_per_strip = frames_per_strip;
  o.width = 320;
  o.height = 180;
  o.radar = false;
  o.seed = 9;
  f.sim = sim::Simulate(o);
  const sim::Truth& t = f.sim.truth;
  f.dtm = testing::TruthTerrain(t);
  // Ground points on a jittered lattice (~500 in a frame), each with a random
  // descriptor, both derived from the lattice index; a frame sees those of
  // the lattice around its footprint.
  const CameraModel& cam = f.sim.flight.cam.model;
  const double agl = o.agl_m;
  const double spacing = agl * std::sqrt(cam.width / cam.fx * cam.height / cam.fy / 500.0);
  const double radius = 1.5 * agl * std::hypot(0.5 * cam.width / cam.fx, 0.5 * cam.height / cam.fy);
  f.features.resize(t.world_from_cam.size());
  for (size_t i = 0; i < f.features.size(); ++i) {
    const Rigid3d cw = t.world_from_cam[i].Inverse();
    const Eigen::Vector3d c = t.world_from_cam[i].translation;
    feature::FeatureSet& fs = f.features[i];
    fs.descriptors.kind = feature::DescriptorKind::kBinary;
    fs.descriptors.dim = 32;
    const long ix0 = std::lround((c.x() - radius) / spacing), ix1 = std::lround((c.x() + radius) / spacing);
    const long iy0 = std::lround((c.y() - radius) / spacing), iy1 = std::lround((c.y() + radius) / spacing);
    for (long iy = iy0; iy <= iy1; ++iy) {
      for (long ix = ix0; ix <= ix1; ++ix) {
        std::mt19937_64 rng(static_cast<uint64_t>(ix) * 0x9E3779B97F4A7C15ull ^ static_cast<uint64_t>(iy));
        const double px = (ix + (rng() % 1000) / 1000.0 - 0.5) * spacing;
        const double py = (iy + (rng() % 1000) / 1000.0 - 0.5) * spacing;
        const Eigen::Vector3d pc = cw * Eigen::Vector3d(px, py, f.sim.scene->GroundHeight(px, py));
        Eigen::Vector2d q;
        if (pc.z() <= 0 || !cam.Project(pc, &q) || q.x() < 0 || q.y() < 0 || q.x() > cam.width - 1 ||
            q.y() > cam.height - 1) {
          continue;
        }
        feature::Keypoint kp;
        kp.x = static_cast<float>(q.x());
        kp.y = static_cast<float>(q.y());
        kp.size = 7;
        fs.keypoints.push_back(kp);
        std::array<uint8_t, 32> d;
        for (size_t b = 0; b < d.size(); b += 8) {
          const uint64_t r = rng();
          std::memcpy(d.data() + b, &r, 8);
        }
        d[i % 32] ^= 1;  // not exactly the same bits in every frame
        fs.descriptors.data.insert(fs.descriptors.data.end(), d.begin(), d.end());
      }
    }
  }
  f.priors = NoisyPriors(t, 23);
  f.pairs = SelectPairs(f.priors, cam, Ground{&f.dtm, 0.0}, {});
  return f;
}

TEST(MatchFlightWindowTest, PreparedFramesAreBoundedByTwoStripsNotTheFlightLength) {
  constexpr int kStrip = 10;
  size_t peak_by_length[2] = {0, 0};
  for (int strips : {3, 6}) {
    SCOPED_TRACE(strips);
    const SyntheticFlight f = MakeSyntheticFlight(strips, kStrip);
    const Ground ground{&f.dtm, 0.5 * (f.dtm.min_height_m() + f.dtm.max_height_m())};
    size_t cross = 0;
    for (const ImagePair& p : f.pairs) cross += f.sim.truth.frame_strip[p.a] != f.sim.truth.frame_strip[p.b];
    ASSERT_GE(cross, static_cast<size_t>(5 * (strips - 1)));
    ASSERT_GT(f.features[f.features.size() / 2].size(), 300u);
    MatchFlightOptions o;
    o.matcher.guided.homogenize_per_block = 0;  // 6 blocks of 4 would not reach verify.min_inliers
    o.batch_frames = 0;
    MatchFlightStats all_stats;
    const std::vector<PairMatches> all =
        MatchFlight(f.features, f.priors, f.sim.flight.cam.model, ground, f.pairs, o, &all_stats);
    EXPECT_EQ(all_stats.peak_prepared_frames, f.features.size());
    // Real correspondences: most pairs, across strips too, verify.
    size_t cross_verified = 0;
    for (const PairMatches& r : all) {
      cross_verified +=
          r.verified && f.sim.truth.frame_strip[r.frame_a] != f.sim.truth.frame_strip[r.frame_b];
    }
    EXPECT_GE(cross_verified, cross * 8 / 10) << "of " << cross;
    EXPECT_GE(all_stats.num_verified, f.pairs.size() * 8 / 10);
    for (int batch : {1, 4}) {
      if (strips == 6 && batch == 1) continue;
      SCOPED_TRACE(batch);
      o.batch_frames = batch;
      MatchFlightStats stats;
      const std::vector<PairMatches> batched =
          MatchFlight(f.features, f.priors, f.sim.flight.cam.model, ground, f.pairs, o, &stats);
      ExpectSameMatches(all, batched);
      // Alive: the frames with a partner in the next strip (at most two
      // strips, the turn included) plus one batch.
      EXPECT_LE(stats.peak_prepared_frames, static_cast<size_t>(2 * kStrip + batch + 2));
      EXPECT_GE(stats.peak_prepared_frames, static_cast<size_t>(kStrip));
      if (batch == 4) peak_by_length[strips == 6] = stats.peak_prepared_frames;
    }
  }
  // Twice the flight, the same window (give or take a frame of the turns).
  EXPECT_LE(peak_by_length[1], peak_by_length[0] + 2);
}

TEST_F(MatchFlightTest, BadInputsAreRejected) {
  MatchFlightOptions o;
  std::vector<ImagePair> bad = f_->pairs;
  bad.push_back({3, 99, false, 0});
  EXPECT_THROW(MatchFlight(f_->features, f_->priors, f_->sim.flight.cam.model, GroundOf(), bad, o),
               std::invalid_argument);
  bad.back() = {4, 4, false, 0};
  EXPECT_THROW(MatchFlight(f_->features, f_->priors, f_->sim.flight.cam.model, GroundOf(), bad, o),
               std::invalid_argument);
  std::vector<CameraPrior> fewer(f_->priors.begin(), f_->priors.end() - 1);
  EXPECT_THROW(MatchFlight(f_->features, fewer, f_->sim.flight.cam.model, GroundOf(), f_->pairs, o),
               std::invalid_argument);
  o.verify.min_inliers = 2;
  EXPECT_THROW(Match(o), OptionsError);
  o = MatchFlightOptions();
  o.batch_frames = -1;
  try {
    Match(o);
    FAIL() << "negative batch_frames accepted";
  } catch (const OptionsError& e) {
    EXPECT_NE(std::string(e.what()).find("batch_frames"), std::string::npos) << e.what();
  }
  o = MatchFlightOptions();
  o.matcher.rules.ratio = 2;
  try {
    Match(o);
    FAIL() << "bad options accepted";
  } catch (const OptionsError& e) {
    EXPECT_NE(std::string(e.what()).find("matcher.rules.ratio"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace matching
}  // namespace orthofuse
