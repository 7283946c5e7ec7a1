#include "orthofuse/matching/pair_selection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace matching {
namespace {

CameraModel Pinhole() {
  CameraModel c;
  c.width = 800;
  c.height = 600;
  c.fx = c.fy = 400;
  c.cx = 399.5;
  c.cy = 299.5;
  return c;
}

CameraPrior NadirAt(double x, double y, double z) {
  CameraPrior p;
  p.world_from_cam = Rigid3d(Eigen::Quaterniond(Eigen::Matrix3d(Eigen::Vector3d(1, -1, -1).asDiagonal())), {x, y, z});
  return p;
}

TEST(FootprintTest, NadirPinholeFootprintIsTheExpectedRectangle) {
  const Ground ground{nullptr, 0.0};
  const std::vector<Eigen::Vector2d> fp = Footprint(NadirAt(10, 20, 40), Pinhole(), ground, 4);
  ASSERT_GE(fp.size(), 4u);
  // Pixel centres -0.5 .. 799.5 are not the border; the corners used are the
  // outermost pixel centres: (799 / 400) * 40 m by (599 / 400) * 40 m.
  double xmin = 1e9, xmax = -1e9, ymin = 1e9, ymax = -1e9;
  for (const Eigen::Vector2d& v : fp) {
    xmin = std::min(xmin, v.x());
    xmax = std::max(xmax, v.x());
    ymin = std::min(ymin, v.y());
    ymax = std::max(ymax, v.y());
  }
  EXPECT_NEAR(xmax - xmin, 799.0 / 400 * 40, 1e-9);
  EXPECT_NEAR(ymax - ymin, 599.0 / 400 * 40, 1e-9);
  EXPECT_NEAR(0.5 * (xmin + xmax), 10.0, 1e-9);
  EXPECT_NEAR(0.5 * (ymin + ymax), 20.0, 1e-9);
  // The same camera looking up sees no ground.
  CameraPrior up = NadirAt(0, 0, 40);
  up.world_from_cam.rotation = Eigen::Quaterniond::Identity();
  EXPECT_TRUE(Footprint(up, Pinhole(), ground).empty());
}

TEST(FootprintTest, OverlapOfSquares) {
  const std::vector<Eigen::Vector2d> a{{0, 0}, {10, 0}, {10, 10}, {0, 10}};
  const std::vector<Eigen::Vector2d> b{{5, 2}, {15, 2}, {15, 12}, {5, 12}};
  const std::vector<Eigen::Vector2d> small{{1, 1}, {3, 1}, {3, 3}, {1, 3}};
  const std::vector<Eigen::Vector2d> far{{20, 0}, {30, 0}, {30, 10}, {20, 10}};
  EXPECT_NEAR(FootprintOverlap(a, b), 5.0 * 8.0 / 100.0, 1e-12);
  EXPECT_NEAR(FootprintOverlap(b, a), 0.4, 1e-12);
  EXPECT_NEAR(FootprintOverlap(a, small), 1.0, 1e-12);  // relative to the smaller one
  EXPECT_EQ(FootprintOverlap(a, far), 0.0);
  EXPECT_EQ(FootprintOverlap(a, {}), 0.0);
}

// A lawnmower flight of the simulator (3 strips of 10 frames, no pixels),
// priors = truth.
class SelectPairsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    sim::SimOptions o;
    o.num_frames = 30;
    o.frames_per_strip = 10;
    o.width = 640;
    o.height = 360;
    o.radar = false;
    sim_ = new sim::SimulatedFlight(sim::Simulate(o));
  }
  static void TearDownTestSuite() {
    delete sim_;
    sim_ = nullptr;
  }
  static std::vector<CameraPrior> Priors() {
    std::vector<CameraPrior> p(sim_->truth.world_from_cam.size());
    for (size_t i = 0; i < p.size(); ++i) p[i].world_from_cam = sim_->truth.world_from_cam[i];
    return p;
  }
  static Ground GroundOf() {
    const sim::Truth& t = sim_->truth;
    return Ground{nullptr, t.GridHeightAt(0, 0)};
  }
  static sim::SimulatedFlight* sim_;
};
sim::SimulatedFlight* SelectPairsTest::sim_ = nullptr;

TEST_F(SelectPairsTest, SequentialWindowPlusCrossStripNeighbours) {
  const std::vector<CameraPrior> priors = Priors();
  const CameraModel& cam = sim_->flight.cam.model;
  PairSelectionOptions o;
  o.sequential_window = 3;
  o.max_overlap_neighbors = 6;
  const std::vector<ImagePair> pairs = SelectPairs(priors, cam, GroundOf(), o);
  std::set<std::pair<uint32_t, uint32_t>> set;
  int cross = 0;
  for (const ImagePair& p : pairs) {
    ASSERT_LT(p.a, p.b);
    EXPECT_TRUE(set.insert({p.a, p.b}).second) << "duplicate pair";
    const bool seq = p.b - p.a <= 3;
    EXPECT_EQ(p.sequential, seq);
    if (!seq) {
      EXPECT_GE(p.overlap, o.min_overlap);
    }
    EXPECT_GT(p.overlap, 0.0);
    cross += sim_->truth.frame_strip[p.a] != sim_->truth.frame_strip[p.b];
  }
  // Every sequential pair inside a strip is there (8 m spacing: frames 3 apart overlap ~35 %).
  for (uint32_t i = 0; i + 1 < priors.size(); ++i) {
    for (uint32_t d = 1; d <= 3 && i + d < priors.size(); ++d) {
      if (sim_->truth.frame_strip[i] == sim_->truth.frame_strip[i + d]) {
        EXPECT_TRUE(set.count({i, i + d})) << i << "+" << d;
      }
    }
  }
  // Adjacent strips (65 % side overlap) give each frame neighbours in the next strip.
  EXPECT_GE(cross, 20 * 3);
  for (uint32_t i = 0; i < 10; ++i) {
    bool has = false;
    for (const ImagePair& p : pairs) has |= (p.a == i && sim_->truth.frame_strip[p.b] == 1);
    EXPECT_TRUE(has) << "frame " << i << " of strip 0 has no partner in strip 1";
  }
  // Strips 0 and 2 share 30 % of the footprint width (65 % side overlap):
  // their pairs come in too, but only with the overlap required.
  for (const ImagePair& p : pairs) {
    if (sim_->truth.frame_strip[p.a] == 0 && sim_->truth.frame_strip[p.b] == 2) {
      EXPECT_GE(p.overlap, o.min_overlap);
      EXPECT_LE(p.overlap, 0.45);
    }
  }
  // Sequential pairing alone misses every cross-strip pair but the turns.
  o.max_overlap_neighbors = 0;
  int seq_cross = 0;
  for (const ImagePair& p : SelectPairs(priors, cam, GroundOf(), o)) {
    seq_cross += sim_->truth.frame_strip[p.a] != sim_->truth.frame_strip[p.b];
  }
  EXPECT_LE(seq_cross, 2 * 3 * 2);
}

TEST_F(SelectPairsTest, BadOptionsAreRejected) {
  PairSelectionOptions o;
  o.min_overlap = 0;
  EXPECT_NE(o.Validate().find("min_overlap"), std::string::npos);
  EXPECT_THROW(SelectPairs(Priors(), sim_->flight.cam.model, GroundOf(), o), OptionsError);
  o = PairSelectionOptions();
  o.sequential_window = -1;
  EXPECT_NE(o.Validate().find("sequential_window"), std::string::npos);
}

}  // namespace
}  // namespace matching
}  // namespace orthofuse
