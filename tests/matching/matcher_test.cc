// The matchers on synthetic keypoints and descriptors (no images): a nadir
// pair over known ground, so every expected match is known exactly.
#include "orthofuse/matching/matcher.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>
#include <set>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace matching {
namespace {

using MatchSet = std::set<std::pair<uint32_t, uint32_t>>;

CameraModel TestCamera() {
  CameraModel c;
  c.width = 640;
  c.height = 360;
  c.fx = 480;
  c.fy = 480.5;
  c.cx = 321.2;
  c.cy = 178.4;
  c.k1 = -0.06;
  c.k2 = 0.015;
  c.p1 = 2e-4;
  c.p2 = -1e-4;
  return c;
}

// Nadir camera at (x, y, z) world ENU, image top towards north rotated by yaw.
Rigid3d Nadir(double x, double y, double z, double yaw_deg = 0) {
  const Eigen::Matrix3d down = Eigen::Vector3d(1, -1, -1).asDiagonal();  // x_c = E, y_c = -N, z_c = -U
  const Eigen::Quaterniond yaw(Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()));
  return Rigid3d(yaw * Eigen::Quaterniond(down), Eigen::Vector3d(x, y, z));
}

CameraPrior Prior(const Rigid3d& world_from_cam, double sigma_rot_rad = 1e-4, double sigma_pos_m = 0.01) {
  CameraPrior p;
  p.world_from_cam = world_from_cam;
  p.covariance.setZero();
  p.covariance.topLeftCorner<3, 3>().setIdentity();
  p.covariance.topLeftCorner<3, 3>() *= sigma_rot_rad * sigma_rot_rad;
  p.covariance.bottomRightCorner<3, 3>().setIdentity();
  p.covariance.bottomRightCorner<3, 3>() *= sigma_pos_m * sigma_pos_m;
  return p;
}

// Ground z = h(x, y) = 5 + 0.04 x + 0.5 sin(0.1 y) on a 1 m DTM.
double GroundHeight(double x, double y) { return 5 + 0.04 * x + 0.5 * std::sin(0.1 * y); }

terrain::Terrain TestDtm() {
  terrain::GridGeometry g;
  g.x0_m = -150;
  g.y0_m = -150;
  g.cell_m = 1;
  g.cols = g.rows = 301;
  std::vector<float> h(g.NumCells());
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) h[g.Index(c, r)] = static_cast<float>(GroundHeight(g.CellX(c), g.CellY(r)));
  }
  return terrain::Terrain(g, h);
}

// A scene of ground points seen by cameras A and B. Point k has a random
// 32-byte descriptor; points k and k + n_unique (40 m apart, ~390 px) are
// "twins" with identical descriptors in both images (repetitive texture).
// Each image's copy of a descriptor has 6 random bits flipped (twins flipped
// alike, so they stay identical).
struct Scene {
  CameraModel camera = TestCamera();
  terrain::Terrain dtm = TestDtm();
  Rigid3d world_from_a, world_from_b;
  feature::FeatureSet fa, fb;
  std::vector<int> point_of_a, point_of_b;  // keypoint -> scene point
  std::vector<int> b_of_point;              // scene point -> keypoint of B (-1 if unseen)
  int num_twins = 0;
  MatchSet truth;           // every point seen by both
  // What an unguided matcher must return: for a descriptor seen twice in B
  // nothing (ratio test: two equal distances); seen once in B, the lowest A
  // keypoint with it (mutual check, ties to the lower index), which is a
  // wrong match when that A keypoint is the twin.
  MatchSet unguided;
};

Scene MakeScene(const Rigid3d& world_from_a, const Rigid3d& world_from_b, uint64_t seed = 3) {
  Scene s;
  s.world_from_a = world_from_a;
  s.world_from_b = world_from_b;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(-45, 45), uy(-20, 20);
  const int n_unique = 500, n_twins = 150;
  s.num_twins = n_twins;
  std::vector<Eigen::Vector3d> pts;
  std::vector<std::array<uint8_t, 32>> desc;
  for (int k = 0; k < n_unique; ++k) {
    const double x = ux(rng), y = uy(rng);
    pts.push_back({x, y, GroundHeight(x, y)});
    std::array<uint8_t, 32> d;
    for (uint8_t& v : d) v = static_cast<uint8_t>(rng() & 0xFF);
    desc.push_back(d);
  }
  for (int k = 0; k < n_twins; ++k) {  // twin of point k, 40 m east
    const double x = pts[k].x() + 40, y = pts[k].y();
    pts.push_back({x, y, GroundHeight(x, y)});
    desc.push_back(desc[k]);
  }
  auto make = [&](const Rigid3d& world_from_cam, feature::FeatureSet* f, std::vector<int>* point_of) {
    f->descriptors.kind = feature::DescriptorKind::kBinary;
    f->descriptors.dim = 32;
    const Rigid3d cam_from_world = world_from_cam.Inverse();
    std::vector<std::array<uint8_t, 32>> noisy = desc;
    for (size_t k = 0; k < noisy.size(); ++k) {
      if (k >= static_cast<size_t>(n_unique)) {
        noisy[k] = noisy[k - n_unique];  // twins stay identical
        continue;
      }
      for (int flip = 0; flip < 6; ++flip) {
        const int bit = static_cast<int>(rng() % 256);
        noisy[k][bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
      }
    }
    for (size_t k = 0; k < pts.size(); ++k) {
      Eigen::Vector2d q;
      if (!s.camera.Project(cam_from_world * pts[k], &q) || !s.camera.InImage(q)) continue;
      feature::Keypoint kp;
      kp.x = static_cast<float>(q.x());
      kp.y = static_cast<float>(q.y());
      f->keypoints.push_back(kp);
      f->descriptors.data.insert(f->descriptors.data.end(), noisy[k].begin(), noisy[k].end());
      point_of->push_back(static_cast<int>(k));
    }
  };
  make(world_from_a, &s.fa, &s.point_of_a);
  make(world_from_b, &s.fb, &s.point_of_b);
  s.b_of_point.assign(pts.size(), -1);
  for (size_t j = 0; j < s.point_of_b.size(); ++j) s.b_of_point[s.point_of_b[j]] = static_cast<int>(j);
  std::vector<int> a_of_point(pts.size(), -1);
  for (size_t i = 0; i < s.point_of_a.size(); ++i) a_of_point[s.point_of_a[i]] = static_cast<int>(i);
  for (size_t i = 0; i < s.point_of_a.size(); ++i) {
    const int k = s.point_of_a[i];
    if (s.b_of_point[k] >= 0) s.truth.insert({static_cast<uint32_t>(i), static_cast<uint32_t>(s.b_of_point[k])});
  }
  for (int k = 0; k < n_unique; ++k) {
    if (k >= n_twins) {
      if (a_of_point[k] >= 0 && s.b_of_point[k] >= 0) {
        s.unguided.insert({static_cast<uint32_t>(a_of_point[k]), static_cast<uint32_t>(s.b_of_point[k])});
      }
      continue;
    }
    const int t = k + n_unique;
    const int nb = (s.b_of_point[k] >= 0) + (s.b_of_point[t] >= 0);
    std::vector<int> as;
    for (int q : {k, t}) {
      if (a_of_point[q] >= 0) as.push_back(a_of_point[q]);
    }
    if (nb != 1 || as.empty()) continue;
    const int b = s.b_of_point[k] >= 0 ? s.b_of_point[k] : s.b_of_point[t];
    s.unguided.insert({static_cast<uint32_t>(*std::min_element(as.begin(), as.end())), static_cast<uint32_t>(b)});
  }
  return s;
}

MatchSet ToSet(const std::vector<FeatureMatch>& m) {
  MatchSet out;
  for (const FeatureMatch& x : m) out.insert({x.a, x.b});
  return out;
}

PutativeMatches RunMatcher(const Scene& s, MatcherKind kind, const CameraPrior& pa, const CameraPrior& pb,
                    const Ground& ground, MatcherOptions o = {}) {
  o.kind = kind;
  o.guided.homogenize_per_block = 0;
  return MatchPair(s.fa, pa, s.fb, pb, s.camera, ground, o);
}

class MatcherTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scene_ = MakeScene(Nadir(0, 0, 55), Nadir(12, 3, 55, 4));
    ground_ = Ground{&scene_.dtm, 6.0};
    ASSERT_GT(scene_.truth.size(), 250u) << "too few points seen by both cameras";
    // Plenty of twins in the overlap, some of them mismatched without the prior.
    MatchSet lost;
    for (const auto& m : scene_.truth) {
      if (!scene_.unguided.count(m)) lost.insert(m);
    }
    ASSERT_GT(lost.size(), 30u);
    size_t wrong = 0;
    for (const auto& m : scene_.unguided) wrong += !scene_.truth.count(m);
    ASSERT_GT(wrong, 3u);
  }
  Scene scene_;
  Ground ground_;
};

TEST_F(MatcherTest, GuidedBruteForceFindsExactlyTheTrueMatchesEvenOnRepeatedTexture) {
  const PutativeMatches m = RunMatcher(scene_, MatcherKind::kGuidedBruteForce, Prior(scene_.world_from_a),
                                Prior(scene_.world_from_b), ground_);
  EXPECT_EQ(ToSet(m.matches), scene_.truth);
  EXPECT_GT(m.num_comparisons, 0u);
  EXPECT_DOUBLE_EQ(m.padding_px, 30.0);  // block_px / 4: the priors are tight
  // Candidates: every A keypoint whose ground point projects into B grown by
  // the padding (here the prediction is exact).
  uint32_t expected_candidates = 0;
  const Rigid3d b_from_world = scene_.world_from_b.Inverse();
  for (size_t i = 0; i < scene_.fa.size(); ++i) {
    const Eigen::Vector3d ray = scene_.world_from_a.rotation *
                                scene_.camera.Unproject({scene_.fa.keypoints[i].x, scene_.fa.keypoints[i].y});
    Eigen::Vector3d hit;
    ASSERT_TRUE(scene_.dtm.IntersectRay(scene_.world_from_a.translation, ray, &hit));
    Eigen::Vector2d q;
    ASSERT_TRUE(scene_.camera.Project(b_from_world * hit, &q));
    expected_candidates += scene_.camera.InImage(q, -30.0);
  }
  EXPECT_NEAR(m.num_candidates, expected_candidates, 1);  // a keypoint right on the border may go either way
  // Sorted by A index, one match per A and per B keypoint.
  std::set<uint32_t> bs;
  for (size_t k = 0; k < m.matches.size(); ++k) {
    if (k) {
      EXPECT_LT(m.matches[k - 1].a, m.matches[k].a);
    }
    EXPECT_TRUE(bs.insert(m.matches[k].b).second);
  }
}

TEST_F(MatcherTest, UnguidedBaselinesLoseTheRepeatedTexture) {
  const PutativeMatches bf =
      RunMatcher(scene_, MatcherKind::kBruteForce, Prior(scene_.world_from_a), Prior(scene_.world_from_b), ground_);
  EXPECT_EQ(ToSet(bf.matches), scene_.unguided);
  EXPECT_EQ(bf.num_candidates, scene_.fa.size());
  EXPECT_EQ(bf.num_comparisons, static_cast<uint64_t>(scene_.fa.size()) * scene_.fb.size());
  // FLANN (multi-probe LSH) is approximate: most of what brute force finds.
  const PutativeMatches fl =
      RunMatcher(scene_, MatcherKind::kFlann, Prior(scene_.world_from_a), Prior(scene_.world_from_b), ground_);
  size_t common = 0;
  for (const auto& m : ToSet(fl.matches)) common += scene_.unguided.count(m);
  EXPECT_GE(common, 0.8 * scene_.unguided.size());
  EXPECT_LE(fl.matches.size(), common + 0.02 * scene_.unguided.size());
}

TEST_F(MatcherTest, GuidedFlannFindsTrueMatchesAndIsReproducible) {
  MatcherOptions o;
  o.seed = 11;
  const PutativeMatches a = RunMatcher(scene_, MatcherKind::kGuidedFlann, Prior(scene_.world_from_a),
                                Prior(scene_.world_from_b), ground_, o);
  const MatchSet found = ToSet(a.matches);
  size_t correct = 0;
  for (const auto& m : found) correct += scene_.truth.count(m);
  EXPECT_GE(correct, 0.9 * scene_.truth.size());
  EXPECT_LE(found.size(), correct + 0.02 * scene_.truth.size());
  const PutativeMatches b = RunMatcher(scene_, MatcherKind::kGuidedFlann, Prior(scene_.world_from_a),
                                Prior(scene_.world_from_b), ground_, o);
  EXPECT_EQ(ToSet(b.matches), found);
}

// The per-frame windows serve paddings of 1 cell (brute force: its own
// level; FLANN: the 2-cell index, candidates filtered to the 1-cell window)
// and 2 cells; 3 cells gather per pair. Every path must find the true
// matches, and a wider padding only adds candidates: the 1-cell matches are
// (nearly all) found again with 2 cells.
TEST_F(MatcherTest, EveryWindowPathFindsTheTrueMatches) {
  for (MatcherKind kind :
       {MatcherKind::kGuidedBruteForce, MatcherKind::kGuidedFlann}) {
    MatchSet narrow;
    for (int padding_px : {30, 60, 90}) {
      SCOPED_TRACE(std::string(MatcherKindName(kind)) + " padding " +
                   std::to_string(padding_px));
      MatcherOptions o;
      o.guided.padding_px =
          padding_px; // cells of 30 px: windows of 1, 2, 3 cells
      const PutativeMatches pm =
          RunMatcher(scene_, kind, Prior(scene_.world_from_a),
                     Prior(scene_.world_from_b), ground_, o);
      EXPECT_DOUBLE_EQ(pm.padding_px, padding_px);
      const MatchSet found = ToSet(pm.matches);
      size_t correct = 0;
      for (const auto &m : found)
        correct += scene_.truth.count(m);
      EXPECT_GE(correct, 0.9 * scene_.truth.size());
      EXPECT_LE(found.size(), correct + 0.02 * scene_.truth.size());
      if (padding_px == 30) {
        narrow = found;
      } else if (padding_px == 60) {
        size_t again = 0;
        for (const auto &m : narrow)
          again += found.count(m);
        EXPECT_GE(again, 0.95 * narrow.size());
      }
    }
  }
}

TEST_F(MatcherTest, HomogenisationKeepsTheBestMatchesOfEachBlock) {
  MatcherOptions o;
  o.kind = MatcherKind::kGuidedBruteForce;
  o.guided.homogenize_per_block = 0;
  const PutativeMatches all = MatchPair(scene_.fa, Prior(scene_.world_from_a), scene_.fb, Prior(scene_.world_from_b),
                                        scene_.camera, ground_, o);
  o.guided.homogenize_per_block = 2;
  const PutativeMatches two = MatchPair(scene_.fa, Prior(scene_.world_from_a), scene_.fb, Prior(scene_.world_from_b),
                                        scene_.camera, ground_, o);
  // The block of a match is that of B's keypoint (the prediction is exact).
  auto block_of = [&](const FeatureMatch& m) {
    const feature::Keypoint& k = scene_.fb.keypoints[m.b];
    return static_cast<int>((k.y + 0.5) / 120) * 100 + static_cast<int>((k.x + 0.5) / 120);
  };
  std::map<int, std::vector<float>> per_block;
  for (const FeatureMatch& m : all.matches) per_block[block_of(m)].push_back(m.distance);
  size_t expected = 0;
  for (auto& [block, d] : per_block) expected += std::min<size_t>(2, d.size());
  EXPECT_EQ(two.matches.size(), expected);
  std::map<int, int> count;
  for (const FeatureMatch& m : two.matches) {
    EXPECT_TRUE(ToSet(all.matches).count({m.a, m.b}));
    std::vector<float>& d = per_block[block_of(m)];
    std::sort(d.begin(), d.end());
    EXPECT_LE(m.distance, d[std::min<size_t>(1, d.size() - 1)]);
    EXPECT_LE(++count[block_of(m)], 2);
  }
}

TEST_F(MatcherTest, WeakPriorsWidenTheSearchWindow) {
  // B's prior is 6 m east of the truth (~58 px in the image) and 0.4 deg off.
  Rigid3d wrong = scene_.world_from_b;
  wrong.translation += Eigen::Vector3d(6.0, 0.0, 0.0);
  wrong.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.4 * M_PI / 180, Eigen::Vector3d::UnitX())) * wrong.rotation;
  const CameraPrior pa = Prior(scene_.world_from_a);
  const CameraPrior tight_b = Prior(wrong);
  const CameraPrior wide_b = Prior(wrong, 0.4 * M_PI / 180, 2.5);
  MatcherOptions o;
  o.guided.homogenize_per_block = 0;
  const std::unique_ptr<Matcher> m = CreateMatcher(o, scene_.camera);
  const PreparedFrame a = PrepareFrame(0, scene_.fa, pa, scene_.camera, ground_, o);
  const PutativeMatches tight = m->Match(a, PrepareFrame(1, scene_.fb, tight_b, scene_.camera, ground_, o));
  const PutativeMatches wide = m->Match(a, PrepareFrame(1, scene_.fb, wide_b, scene_.camera, ground_, o));
  // Padding = max(block / 4, 3 sigma_px), sigma_px from the covariances.
  const double sigma = SearchSigmaPx(pa, wide_b, scene_.camera, a.median_depth_m, o.guided.dtm_sigma_m);
  EXPECT_NEAR(wide.sigma_px, sigma, 1e-9);
  EXPECT_NEAR(wide.padding_px, 3 * sigma, 1e-9);
  EXPECT_GT(wide.padding_px, 65.0);
  EXPECT_DOUBLE_EQ(tight.padding_px, 30.0);
  // Every true match found with the wide window (the twins stay 40 m away,
  // outside it); the tight one loses those whose B keypoint left the window.
  EXPECT_EQ(ToSet(wide.matches), scene_.truth);
  EXPECT_LT(ToSet(tight.matches).size(), scene_.truth.size() - 30);
  for (const auto& t : ToSet(tight.matches)) EXPECT_TRUE(scene_.truth.count(t));
}

TEST(SearchSigmaPxTest, MatchesTheFormula) {
  const CameraModel cam = TestCamera();
  const CameraPrior a = Prior(Nadir(0, 0, 50), 1e-3, 0.1);
  const CameraPrior b = Prior(Nadir(30, 40, 50), 2e-3, 0.2);  // baseline 50 m
  const double depth = 40, sigma_h = 0.5;
  const double f = 480.5;
  const double s_pos = f * std::sqrt(0.01 + 0.04) / depth;
  const double s_rot = f * std::sqrt(1e-6 + 4e-6);
  const double s_h = f * 50 * sigma_h / (depth * depth);
  EXPECT_NEAR(SearchSigmaPx(a, b, cam, depth, sigma_h), std::sqrt(s_pos * s_pos + s_rot * s_rot + s_h * s_h), 1e-9);
  // A non-diagonal covariance: its largest eigenvalue counts.
  CameraPrior c = a;
  c.covariance.bottomRightCorner<3, 3>() << 0.02, 0.01, 0, 0.01, 0.02, 0, 0, 0, 0.001;  // eigenvalues 0.03, 0.01, 0.001
  const double s_pos_c = f * std::sqrt(0.03 + 0.04) / depth;
  EXPECT_NEAR(SearchSigmaPx(c, b, cam, depth, sigma_h), std::sqrt(s_pos_c * s_pos_c + s_rot * s_rot + s_h * s_h), 1e-9);
}

TEST(PrepareFrameTest, LiftsOntoTheDtmOrThePlaneAndUndistortsExactly) {
  Scene s = MakeScene(Nadir(0, 0, 55), Nadir(12, 3, 55, 4));
  MatcherOptions o;
  const Ground with_dtm{&s.dtm, 6.0};
  const PreparedFrame p = PrepareFrame(7, s.fa, Prior(s.world_from_a), s.camera, with_dtm, o);
  ASSERT_EQ(p.points_in_world.size(), s.fa.size());
  for (size_t i = 0; i < s.fa.size(); ++i) {
    const Eigen::Vector2d n = s.camera.PixelToNormalized({s.fa.keypoints[i].x, s.fa.keypoints[i].y});
    ASSERT_NEAR((p.normalized[i] - n).norm(), 0.0, 1e-10);
    const Eigen::Vector3d& q = p.points_in_world[i];
    ASSERT_TRUE(p.on_dtm[i]);
    ASSERT_NEAR(q.z(), s.dtm.Height(q.x(), q.y()), 2.5e-3);
    // The same point as the DTM's own ray marching.
    Eigen::Vector3d hit;
    const Eigen::Vector3d ray = s.world_from_a.rotation * Eigen::Vector3d(n.x(), n.y(), 1.0);
    ASSERT_TRUE(s.dtm.IntersectRay(s.world_from_a.translation, ray, &hit));
    ASSERT_NEAR((hit - q).norm(), 0.0, 0.01);
  }
  EXPECT_NEAR(p.median_depth_m, 55 - 5, 2.0);
  const Ground flat{nullptr, 6.0};
  const PreparedFrame f = PrepareFrame(7, s.fa, Prior(s.world_from_a), s.camera, flat, o);
  for (size_t i = 0; i < s.fa.size(); ++i) {
    ASSERT_FALSE(f.on_dtm[i]);
    ASSERT_NEAR(f.points_in_world[i].z(), 6.0, 1e-9);
  }
  // No DTM and no fallback height: nothing can be lifted, nothing is a candidate.
  const Ground none{nullptr, std::numeric_limits<double>::quiet_NaN()};
  const PreparedFrame g = PrepareFrame(7, s.fa, Prior(s.world_from_a), s.camera, none, o);
  for (const Eigen::Vector3d& q : g.points_in_world) ASSERT_TRUE(std::isnan(q.x()));
  EXPECT_EQ(MatchPair(s.fa, Prior(s.world_from_a), s.fb, Prior(s.world_from_b), s.camera, none, o).num_candidates, 0u);
}

TEST(GroundTest, IntersectAgreesWithRayMarchingOnBumpyTerrain) {
  const terrain::Terrain dtm = TestDtm();
  const Ground g{&dtm, 5.0};
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-0.7, 0.7);
  int hits = 0;
  for (int k = 0; k < 500; ++k) {
    const Eigen::Vector3d origin(u(rng) * 50, u(rng) * 50, 60);
    const Eigen::Vector3d dir(u(rng), u(rng), -1);
    Eigen::Vector3d a, b;
    bool on_dtm = false;
    ASSERT_TRUE(g.Intersect(origin, dir, &a, &on_dtm));
    ASSERT_TRUE(dtm.IntersectRay(origin, dir, &b));
    ASSERT_TRUE(on_dtm);
    ASSERT_NEAR((a - b).norm(), 0.0, 0.01);
    ++hits;
  }
  EXPECT_EQ(hits, 500);
  // Outside the DTM the plane takes over; an upward ray hits nothing.
  Eigen::Vector3d hit;
  bool on_dtm = true;
  ASSERT_TRUE(g.Intersect({1000, 0, 60}, {0, 0, -1}, &hit, &on_dtm));
  EXPECT_FALSE(on_dtm);
  EXPECT_NEAR(hit.z(), 5.0, 1e-12);
  EXPECT_FALSE(g.Intersect({1000, 0, 60}, {0, 0, 1}, &hit));
}

TEST(MatcherOptionsTest, BadOptionsAreRejectedNamingTheField) {
  EXPECT_EQ(MatcherOptions().Validate(), "");
  auto problem = [](auto mutate) {
    MatcherOptions o;
    mutate(o);
    return o.Validate();
  };
  EXPECT_THAT(problem([](MatcherOptions& o) { o.rules.ratio = 1.5; }), ::testing::HasSubstr("rules.ratio"));
  EXPECT_THAT(problem([](MatcherOptions& o) { o.rules.ratio = 0; }), ::testing::HasSubstr("rules.ratio"));
  EXPECT_THAT(problem([](MatcherOptions& o) { o.rules.max_distance = -1; }), ::testing::HasSubstr("rules.max_distance"));
  EXPECT_THAT(problem([](MatcherOptions& o) { o.guided.block_px = 4; }), ::testing::HasSubstr("guided.block_px"));
  EXPECT_THAT(problem([](MatcherOptions& o) { o.guided.padding_px = -2; }), ::testing::HasSubstr("guided.padding_px"));
  EXPECT_THAT(problem([](MatcherOptions& o) { o.guided.homogenize_per_block = -1; }),
              ::testing::HasSubstr("guided.homogenize_per_block"));
  EXPECT_THAT(problem([](MatcherOptions& o) { o.guided.sigma_multiplier = NAN; }),
              ::testing::HasSubstr("guided.sigma_multiplier"));
  EXPECT_THAT(problem([](MatcherOptions& o) { o.guided.max_padding_px = 10; }),
              ::testing::HasSubstr("guided.max_padding_px"));
  EXPECT_THAT(problem([](MatcherOptions& o) { o.flann.lsh_key_bits = 40; }), ::testing::HasSubstr("flann.lsh_key_bits"));
  EXPECT_THAT(problem([](MatcherOptions& o) { o.flann.kd_trees = 0; }), ::testing::HasSubstr("flann.kd_trees"));
  MatcherOptions bad;
  bad.guided.block_px = 0;
  const CameraModel cam = TestCamera();
  EXPECT_THROW(CreateMatcher(bad, cam), OptionsError);
  feature::FeatureSet empty;
  EXPECT_THROW(PrepareFrame(0, empty, CameraPrior(), cam, Ground{}, bad), OptionsError);
  CameraModel bad_cam = cam;
  bad_cam.fx = -1;
  EXPECT_THROW(CreateMatcher(MatcherOptions(), bad_cam), OptionsError);
}

TEST(MatcherTest2, MisuseIsRejected) {
  Scene s = MakeScene(Nadir(0, 0, 55), Nadir(12, 3, 55, 4));
  MatcherOptions unguided;
  unguided.kind = MatcherKind::kBruteForce;
  const Ground g{&s.dtm, 6.0};
  // Frames prepared for an unguided matcher have no lifted points.
  const PreparedFrame a = PrepareFrame(0, s.fa, Prior(s.world_from_a), s.camera, g, unguided);
  const PreparedFrame b = PrepareFrame(1, s.fb, Prior(s.world_from_b), s.camera, g, unguided);
  EXPECT_THROW(CreateMatcher(MatcherOptions(), s.camera)->Match(a, b), std::invalid_argument);
  // Descriptor kinds differ.
  feature::FeatureSet f = s.fb;
  f.descriptors.kind = feature::DescriptorKind::kFloat32;
  f.descriptors.dim = 8;
  const PreparedFrame c = PrepareFrame(1, f, Prior(s.world_from_b), s.camera, g, unguided);
  EXPECT_THROW(CreateMatcher(unguided, s.camera)->Match(a, c), std::invalid_argument);
  MatcherKind k;
  EXPECT_TRUE(ParseMatcherKind("flann-noprior", &k));
  EXPECT_EQ(k, MatcherKind::kFlann);
  EXPECT_FALSE(ParseMatcherKind("exhaustive", &k));
}

}  // namespace
}  // namespace matching
}  // namespace orthofuse
