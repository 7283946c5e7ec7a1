// IncrementalMapper::RunWarmStarted: a flight reconstructed again with the
// poses of an earlier pass over its first frames (what the streaming API's
// provisional passes and Finish do) gives the cold run's model.
#include <gtest/gtest.h>

#include <optional>

#include "orthofuse/sfm/incremental_mapper.h"
#include "orthofuse/util/error.h"
#include "sfm/sfm_test_scene.h"

namespace orthofuse {
namespace sfm {
namespace {

using testing::ComputePoseErrors;
using testing::PoseErrors;

testing::SfmScene RtkRoad(int frames) {
  testing::SfmSceneOptions so;
  so.sim.scene = sim::SceneKind::kRoad;
  so.sim.gnss = sim::GnssMode::kRtk;
  so.sim.seed = 7;
  so.sim.num_frames = frames;
  so.observations.seed = 7;
  so.observations.features_per_frame = 600;
  return testing::MakeSfmScene(so);
}

// The matches between frames < n (what a pass after n frames has).
std::vector<matching::PairMatches> MatchesBefore(const std::vector<matching::PairMatches>& all, image_t n) {
  std::vector<matching::PairMatches> out;
  for (const matching::PairMatches& p : all) {
    if (p.frame_a < n && p.frame_b < n) out.push_back(p);
  }
  return out;
}

// The poses a provisional pass over frames [0, prefix) gives its settled
// frames (all but its last `settle`, as the streaming API takes them); the
// unregistered ones unset.
std::vector<std::optional<Rigid3d>> PassPoses(const testing::SfmScene& scene, IncrementalMapper& mapper,
                                              int prefix, int settle) {
  Reconstruction pass = scene.MakeReconstruction();
  mapper.Run(MatchesBefore(scene.obs.matches, prefix), &pass);
  std::vector<std::optional<Rigid3d>> known(prefix - settle);
  for (image_t id = 0; id < static_cast<image_t>(prefix - settle); ++id) {
    if (pass.image(id).registered) known[id] = pass.image(id).world_from_cam();
  }
  return known;
}

// A provisional pass over the first 2/3 of the flight, then the whole flight
// warm-started from that pass's poses of its settled frames (all but its
// last 6, as the streaming API does): same registration, every camera within
// 1 cm / 0.015 deg of the cold run and the same accuracy against the truth
// (~2.4 cm / 0.04 deg RMS for both, within 1 mm / 0.002 deg), with the warm
// frames registered without PnP or local BA. The difference is the global
// BA's convergence (it stops at a relative cost change, from two different
// starts), spread over the flight, not a bias of the warm frames.
TEST(IncrementalMapperWarmStart, EqualsTheColdRunAndSkipsTheKnownFrames) {
  const int n = 48, prefix = 32, settle = 6;
  const testing::SfmScene scene = RtkRoad(n);
  IncrementalMapper mapper(IncrementalMapperOptions{}, scene.terrain);

  Reconstruction cold = scene.MakeReconstruction();
  const MapperSummary cs = mapper.Run(scene.obs.matches, &cold);

  const std::vector<std::optional<Rigid3d>> known = PassPoses(scene, mapper, prefix, settle);
  Reconstruction warm = scene.MakeReconstruction();
  const MapperSummary ws = mapper.RunWarmStarted(scene.obs.matches, known, &warm);

  EXPECT_EQ(ws.num_registered, static_cast<size_t>(n));
  EXPECT_EQ(ws.num_registered, cs.num_registered);
  EXPECT_EQ(ws.num_warm_started, static_cast<size_t>(prefix - settle));
  EXPECT_EQ(ws.num_registered_pnp + ws.num_seeded_at_prior, static_cast<size_t>(n - prefix + settle));
  EXPECT_LT(ws.num_local_ba, cs.num_local_ba);  // only the new frames trigger local BAs
  EXPECT_GT(ws.num_points3D, cs.num_points3D * 9 / 10);

  double max_dp = 0, max_dr = 0;
  for (image_t id = 0; id < static_cast<image_t>(n); ++id) {
    const Rigid3d a = cold.image(id).world_from_cam(), b = warm.image(id).world_from_cam();
    max_dp = std::max(max_dp, (a.translation - b.translation).norm());
    max_dr = std::max(max_dr, a.rotation.angularDistance(b.rotation) * 180 / M_PI);
  }
  RecordProperty("max_position_difference_m", std::to_string(max_dp));
  RecordProperty("max_rotation_difference_deg", std::to_string(max_dr));
  EXPECT_LE(max_dp, 0.01);
  EXPECT_LE(max_dr, 0.015);

  const PoseErrors ce = ComputePoseErrors(cold, scene.sim.truth.world_from_cam);
  const PoseErrors we = ComputePoseErrors(warm, scene.sim.truth.world_from_cam);
  EXPECT_LE(we.position_rmse_m, 0.03);
  EXPECT_LE(we.rotation_rmse_deg, 0.05);
  EXPECT_NEAR(we.position_rmse_m, ce.position_rmse_m, 0.001);
  EXPECT_NEAR(we.rotation_rmse_deg, ce.rotation_rmse_deg, 0.002);
}

// A known pose is a start, not a constraint, but a wrong one is only partly
// corrected: a frame warm-started 5 cm / 0.1 deg off the cold solution ends
// 1.8 cm / 0.03 deg from it (the points it triangulated carry its error and
// the global BA stops at a relative cost change). Hence the streaming API
// warm-starts only frames whose poses have settled (docs/api.md).
TEST(IncrementalMapperWarmStart, AWrongKnownPoseIsOnlyPartlyCorrected) {
  const int n = 24;
  const testing::SfmScene scene = RtkRoad(n);
  IncrementalMapper mapper(IncrementalMapperOptions{}, scene.terrain);
  Reconstruction cold = scene.MakeReconstruction();
  mapper.Run(scene.obs.matches, &cold);
  std::vector<std::optional<Rigid3d>> known(n);
  for (image_t id = 0; id < static_cast<image_t>(n); ++id) known[id] = cold.image(id).world_from_cam();
  const image_t moved = 10;
  known[moved]->translation += Eigen::Vector3d(0.05, 0, 0);
  known[moved]->rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * M_PI / 180, Eigen::Vector3d::UnitX())) *
                           known[moved]->rotation;
  Reconstruction warm = scene.MakeReconstruction();
  const MapperSummary ws = mapper.RunWarmStarted(scene.obs.matches, known, &warm);
  EXPECT_EQ(ws.num_warm_started, static_cast<size_t>(n));
  EXPECT_EQ(ws.num_local_ba, 0);
  const Rigid3d a = cold.image(moved).world_from_cam(), b = warm.image(moved).world_from_cam();
  const double dp = (a.translation - b.translation).norm();
  const double dr = a.rotation.angularDistance(b.rotation) * 180 / M_PI;
  EXPECT_LE(dp, 0.025);
  EXPECT_GT(dp, 0.005);  // the documented limit: not back to the cold solution
  EXPECT_LE(dr, 0.05);
}

// held_fixed (the streaming API's bounded Finish): the first 16 of 26
// warm-started frames keep their known poses bit for bit, the global BA
// adjusts the other 32 (with the held ones that see their points as
// constants, so no alignment to the priors), and the free frames come out as
// accurate as in the cold run. On this 48-frame strip the held frames are
// the pass's, whose errors they keep: within 3 cm / 0.05 deg of the truth.
TEST(IncrementalMapperWarmStart, HeldFramesKeepTheirPosesAndTheBaAdjustsTheOthers) {
  const int n = 48, prefix = 32, settle = 6, held_n = 16;
  const testing::SfmScene scene = RtkRoad(n);
  IncrementalMapper mapper(IncrementalMapperOptions{}, scene.terrain);
  Reconstruction cold = scene.MakeReconstruction();
  const MapperSummary cs = mapper.Run(scene.obs.matches, &cold);
  const std::vector<std::optional<Rigid3d>> known = PassPoses(scene, mapper, prefix, settle);
  for (const std::optional<Rigid3d>& k : known) ASSERT_TRUE(k.has_value());
  std::vector<bool> held(held_n, true);
  Reconstruction warm = scene.MakeReconstruction();
  const MapperSummary ws = mapper.RunWarmStarted(scene.obs.matches, known, &warm, held);

  EXPECT_EQ(ws.num_registered, static_cast<size_t>(n));
  EXPECT_EQ(ws.num_warm_started, static_cast<size_t>(prefix - settle));
  EXPECT_EQ(ws.num_held_fixed, static_cast<size_t>(held_n));
  for (image_t id = 0; id < static_cast<image_t>(held_n); ++id) {
    // (The model stores cam_from_world: the known pose inverted, bit for bit.)
    const Rigid3d c = warm.image(id).cam_from_world, k = known[id]->Inverse();
    EXPECT_EQ(c.translation, k.translation) << id;
    EXPECT_EQ(c.rotation.coeffs(), k.rotation.coeffs()) << id;
  }
  // The free warm-started frames were adjusted (not left at the pass's poses).
  double moved = 0;
  for (image_t id = held_n; id < static_cast<image_t>(prefix - settle); ++id) {
    moved = std::max(moved, (warm.image(id).world_from_cam().translation - known[id]->translation).norm());
  }
  EXPECT_GT(moved, 1e-5);
  const BundleAdjustmentSummary& ba = ws.last_global_ba;
  EXPECT_EQ(ba.num_variable_images, static_cast<size_t>(n - held_n));
  EXPECT_GT(ba.num_constant_images, 0u);
  EXPECT_LE(ba.num_constant_images, static_cast<size_t>(held_n));
  EXPECT_EQ(ba.gauge, "constant poses");
  EXPECT_LT(ba.num_reprojection_residuals, cs.last_global_ba.num_reprojection_residuals);

  std::vector<image_t> free_ids;
  for (image_t id = held_n; id < static_cast<image_t>(n); ++id) free_ids.push_back(id);
  const PoseErrors we = ComputePoseErrors(warm, scene.sim.truth.world_from_cam);
  const PoseErrors ce = ComputePoseErrors(cold, scene.sim.truth.world_from_cam);
  EXPECT_LE(we.position_rmse_m, 0.03);
  EXPECT_LE(we.rotation_rmse_deg, 0.05);
  EXPECT_NEAR(we.position_rmse_m, ce.position_rmse_m, 0.005);
  RecordProperty("warm_position_rmse_m", std::to_string(we.position_rmse_m));
  RecordProperty("cold_position_rmse_m", std::to_string(ce.position_rmse_m));
}

TEST(IncrementalMapperWarmStart, RejectsANonFiniteKnownPose) {
  const testing::SfmScene scene = RtkRoad(8);
  Reconstruction rec = scene.MakeReconstruction();
  std::vector<std::optional<Rigid3d>> known(2);
  known[1] = Rigid3d();
  known[1]->translation.x() = std::nan("");
  EXPECT_THROW(IncrementalMapper(IncrementalMapperOptions{}, scene.terrain)
                   .RunWarmStarted(scene.obs.matches, known, &rec),
               InputError);
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
