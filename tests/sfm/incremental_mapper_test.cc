#include "orthofuse/sfm/incremental_mapper.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <iostream>
#include <random>

#include "orthofuse/sfm/sensor_priors.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/log.h"
#include "sfm/sfm_test_scene.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace sfm {
namespace {

using testing::ComputePoseErrors;
using testing::PoseErrors;

testing::SfmSceneOptions RoadScene(sim::GnssMode gnss, uint64_t seed) {
  testing::SfmSceneOptions so;
  so.sim.scene = sim::SceneKind::kRoad;
  so.sim.gnss = gnss;
  so.sim.seed = seed;
  so.observations.seed = seed;
  so.observations.features_per_frame = 1000;
  return so;
}

std::vector<Rigid3d> PriorPoses(const testing::SfmScene& scene) {
  std::vector<Rigid3d> poses;
  for (const auto& p : scene.camera_priors) poses.push_back(p.world_from_x);
  return poses;
}

// The prior poses of the images of rec.
std::vector<Rigid3d> PriorPoses(const Reconstruction& rec) {
  std::vector<Rigid3d> poses;
  for (image_t id = 0; id < rec.NumImages(); ++id) poses.push_back(rec.image(id).prior.world_from_cam);
  return poses;
}

// The acceptance test: RTK road flight (with its RTK-float stretch
// and GNSS dropout), 84 frames.
TEST(IncrementalMapper, RtkRoadFlightBeatsThePriors) {
  const testing::SfmScene scene = testing::MakeSfmScene(RoadScene(sim::GnssMode::kRtk, 7));
  Reconstruction rec = scene.MakeReconstruction();
  const PoseErrors prior = ComputePoseErrors(PriorPoses(scene), scene.sim.truth.world_from_cam);

  IncrementalMapper mapper(IncrementalMapperOptions{}, scene.terrain);
  const MapperSummary summary = mapper.Run(scene.obs.matches, &rec);
  const PoseErrors sfm = ComputePoseErrors(rec, scene.sim.truth.world_from_cam);
  RecordProperty("position_rmse_m", std::to_string(sfm.position_rmse_m));
  RecordProperty("rotation_rmse_deg", std::to_string(sfm.rotation_rmse_deg));

  EXPECT_EQ(summary.num_registered, rec.NumImages());
  EXPECT_TRUE(summary.unregistered.empty());
  EXPECT_EQ(sfm.n, rec.NumImages());
  EXPECT_LE(sfm.position_rmse_m, 0.03) << "prior " << prior.position_rmse_m;
  EXPECT_LE(sfm.rotation_rmse_deg, 0.05) << "prior " << prior.rotation_rmse_deg;
  // Better than the fused priors it started from. The position of both is
  // bounded by the slowly varying RTK error that no frame-to-frame
  // constraint removes (the EKF integrates the same fixes); the attitude is
  // where the images help most.
  EXPECT_LT(sfm.position_rmse_m, prior.position_rmse_m);
  EXPECT_LT(sfm.rotation_rmse_deg, 0.5 * prior.rotation_rmse_deg);
  EXPECT_LT(summary.reprojection_rmse_px, 1.0);
  EXPECT_GT(summary.reprojection_rmse_px, 0.3);  // the synthetic noise is 0.5 px per axis
  // The frames of the 3 s GNSS dropout have no GNSS prior, yet are registered.
  EXPECT_GE(summary.no_gnss_prior.size(), 2u);
  for (image_t id : summary.no_gnss_prior) {
    EXPECT_TRUE(rec.image(id).registered);
    EXPECT_TRUE(rec.image(id).flags & kFlagNoGnssPrior);
    EXPECT_THAT(rec.image(id).world_from_cam(),
                orthofuse::testing::PoseNear(scene.sim.truth.world_from_cam[id], 0.05, 0.1));
  }
  EXPECT_GT(summary.num_points3D, 5000u);
  EXPECT_GT(summary.mean_track_length, 3.0);
  EXPECT_GT(summary.num_local_ba, 5);
  // The gauge of the global BA is held by the priors, not by a frozen frame.
  EXPECT_EQ(summary.last_global_ba.gauge, "priors");
  EXPECT_EQ(summary.last_global_ba.num_constant_images, 0u);
  EXPECT_EQ(summary.last_global_ba.num_variable_images, rec.NumImages());
  EXPECT_GT(summary.last_global_ba.num_gnss_priors, 70u);
  EXPECT_LT(summary.gnss_residual_rms_m, 0.2);
}

// Single-point GNSS (1.5 m, correlated): the absolute position follows the
// GNSS, but the images fix the shape of the block.
TEST(IncrementalMapper, SingleGnssImagesFixTheRelativeGeometry) {
  const testing::SfmScene scene = testing::MakeSfmScene(RoadScene(sim::GnssMode::kSingle, 3));
  Reconstruction rec = scene.MakeReconstruction();
  IncrementalMapper mapper(IncrementalMapperOptions{}, TerrainHeightFn());
  const MapperSummary summary = mapper.Run(scene.obs.matches, &rec);
  EXPECT_EQ(summary.num_registered, rec.NumImages());

  const double aligned = testing::AlignedPositionRmse(rec, scene.sim.truth.world_from_cam);
  const PoseErrors absolute = ComputePoseErrors(rec, scene.sim.truth.world_from_cam);
  // The priors after the same alignment, for comparison.
  Reconstruction prior_rec = scene.MakeReconstruction();
  for (image_t id = 0; id < prior_rec.NumImages(); ++id) prior_rec.RegisterImage(id);
  const double prior_aligned = testing::AlignedPositionRmse(prior_rec, scene.sim.truth.world_from_cam);
  RecordProperty("aligned_rmse_m", std::to_string(aligned));
  EXPECT_GT(absolute.position_rmse_m, 0.3);  // the GNSS error is really there
  EXPECT_LE(aligned, 0.10) << "priors aligned " << prior_aligned << ", absolute " << absolute.position_rmse_m;
  EXPECT_LT(aligned, 0.5 * prior_aligned);
  EXPECT_LT(summary.reprojection_rmse_px, 1.0);
}

// A frame whose matches are all lost (e.g. a blurred image) keeps its prior
// pose, is flagged, and the rest of the flight is reconstructed.
TEST(IncrementalMapper, UnmatchedFrameKeepsItsPriorAndIsFlagged) {
  testing::SfmSceneOptions so = RoadScene(sim::GnssMode::kRtk, 11);
  so.sim.num_frames = 24;
  so.sim.frames_per_strip = 24;
  testing::SfmScene scene = testing::MakeSfmScene(so);
  const uint32_t lost = 12;
  auto& m = scene.obs.matches;
  m.erase(
      std::remove_if(m.begin(), m.end(),
                     [&](const matching::PairMatches& p) { return p.frame_a == lost || p.frame_b == lost; }),
      m.end());
  Reconstruction rec = scene.MakeReconstruction();
  IncrementalMapperOptions options;
  options.local_ba.interval_images = 4;
  IncrementalMapper mapper(options, scene.terrain);
  const MapperSummary summary = mapper.Run(scene.obs.matches, &rec);
  ASSERT_EQ(summary.unregistered.size(), 1u);
  EXPECT_EQ(summary.unregistered[0], lost);
  EXPECT_EQ(summary.kind[lost], RegistrationKind::kNotRegistered);
  EXPECT_EQ(summary.num_registered, rec.NumImages() - 1);
  const Image& im = rec.image(lost);
  EXPECT_FALSE(im.registered);
  EXPECT_TRUE(im.flags & kFlagNotRegistered);
  EXPECT_THAT(im.world_from_cam(),
              orthofuse::testing::PoseNear(scene.camera_priors[lost].world_from_x, 1e-9, 1e-9));
  EXPECT_EQ(im.num_points3D(), 0u);
  // The frames after it are registered by PnP (through the frames around the gap).
  EXPECT_EQ(summary.kind[lost + 1], RegistrationKind::kPnp);
  const PoseErrors err = ComputePoseErrors(rec, scene.sim.truth.world_from_cam);
  EXPECT_LE(err.position_rmse_m, 0.04);
}

// A short baseline (frames 1 m apart at 50 m: 1.1 deg between neighbours):
// the first pair cannot triangulate; with the terrain its points start at the
// radar depth, so the third frame already registers by PnP.
TEST(IncrementalMapper, TerrainDepthStartsWeakPoints) {
  testing::SfmSceneOptions so = RoadScene(sim::GnssMode::kRtk, 9);
  so.sim.num_frames = 12;
  so.sim.frames_per_strip = 12;
  so.sim.trigger_distance_m = 1.0;
  so.sim.rtk_float_s = 0;
  so.sim.gnss_dropout_s = 0;
  so.observations.features_per_frame = 600;
  const testing::SfmScene scene = testing::MakeSfmScene(so);
  IncrementalMapperOptions options;
  options.local_ba.enabled = false;

  Reconstruction with = scene.MakeReconstruction();
  const MapperSummary s = IncrementalMapper(options, scene.terrain).Run(scene.obs.matches, &with);
  EXPECT_GT(s.num_terrain_initialised, 200u);
  EXPECT_EQ(s.kind[0], RegistrationKind::kSeededAtPrior);
  EXPECT_EQ(s.kind[1], RegistrationKind::kSeededAtPrior);
  EXPECT_EQ(s.kind[2], RegistrationKind::kPnp);
  EXPECT_EQ(s.num_registered, 12u);
  EXPECT_GT(s.last_global_ba.num_terrain_residuals, 0u);
  // With the terrain residuals (padded to 2 rows) among the reprojection
  // errors and each pose one 6-dof block, Ceres keeps its fixed-size Schur
  // eliminator: 2 rows, 3 point dofs, 6 pose dofs. A 1-row terrain residual
  // gives "d,d,d", split rotation / translation blocks "2,3,3".
  EXPECT_EQ(s.last_global_ba.schur_structure, "2,3,6") << s.last_global_ba.Summary();

  Reconstruction without = scene.MakeReconstruction();
  const MapperSummary n = IncrementalMapper(options, TerrainHeightFn()).Run(scene.obs.matches, &without);
  EXPECT_EQ(n.num_terrain_initialised, 0u);
  EXPECT_EQ(n.kind[2], RegistrationKind::kSeededAtPrior);  // nothing to do PnP on yet
  // The terrain pins the weak points: their heights are closer to the ground.
  auto height_rmse = [&](const Reconstruction& rec) {
    double sq = 0;
    for (point3D_t id : rec.Point3DIds()) {
      const Eigen::Vector3d& x = rec.point3D(id).xyz;
      sq += std::pow(x.z() - scene.sim.scene->GroundHeight(x.x(), x.y()), 2);
    }
    return std::sqrt(sq / rec.NumPoints3D());
  };
  EXPECT_LT(height_rmse(with), 0.7 * height_rmse(without))
      << height_rmse(with) << " vs " << height_rmse(without);
  EXPECT_LT(height_rmse(with), 0.2);
}

// The global BA repeats after the outlier removal only when it removed more
// than global_ba.min_removed_fraction_for_next_round of the observations
// (or any, after a round that did not converge). A 1 px reprojection filter
// (the keypoint noise is of that order) makes every removal take some.
TEST(IncrementalMapper, GlobalBaRepeatsOnlyWhenTheRemovalTookEnough) {
  testing::SfmSceneOptions so = RoadScene(sim::GnssMode::kRtk, 9);
  so.sim.num_frames = 12;
  so.sim.frames_per_strip = 12;
  so.sim.rtk_float_s = 0;
  so.sim.gnss_dropout_s = 0;
  so.observations.features_per_frame = 600;
  const testing::SfmScene scene = testing::MakeSfmScene(so);
  IncrementalMapperOptions options;
  options.filter.max_reprojection_error_px = 1.0;
  options.global_ba.rounds = 3;
  options.global_ba.min_removed_fraction_for_next_round = 0;  // any removal
  Reconstruction every = scene.MakeReconstruction();
  const MapperSummary a = IncrementalMapper(options, scene.terrain).Run(scene.obs.matches, &every);
  EXPECT_GE(a.num_global_ba_rounds, 2);
  EXPECT_LE(a.num_global_ba_rounds, 3);
  EXPECT_GT(a.global_ba_iterations, a.last_global_ba.iterations);

  options.global_ba.min_removed_fraction_for_next_round = 0.5;  // far more than the filter takes
  Reconstruction once = scene.MakeReconstruction();
  const MapperSummary b = IncrementalMapper(options, scene.terrain).Run(scene.obs.matches, &once);
  EXPECT_EQ(b.num_global_ba_rounds, 1);
  EXPECT_TRUE(b.last_global_ba.converged) << b.last_global_ba.termination;
  EXPECT_EQ(b.global_ba_iterations, b.last_global_ba.iterations);
  EXPECT_GT(b.global_ba_iterations, 0);
  EXPECT_EQ(b.num_registered, a.num_registered);

  // A round stopped at its iteration cap is followed by another.
  options.global_ba.max_num_iterations = 1;
  Reconstruction capped = scene.MakeReconstruction();
  const MapperSummary c = IncrementalMapper(options, scene.terrain).Run(scene.obs.matches, &capped);
  EXPECT_EQ(c.num_global_ba_rounds, 3);
  EXPECT_FALSE(c.last_global_ba.converged);
}

// A wrong calibration (0.2 % focal, radial distortion, principal point):
// with self-calibration the global BA recovers it and the poses, which the
// wrong model otherwise biases (a focal error trades against height).
TEST(IncrementalMapper, SelfCalibrationFixesAWrongCalibration) {
  const testing::SfmScene scene = testing::MakeSfmScene(RoadScene(sim::GnssMode::kRtk, 21));
  Flight flight = scene.sim.flight;
  const CameraModel truth = flight.cam.model;
  flight.cam.model.fx *= 1.002;
  flight.cam.model.fy *= 1.002;
  flight.cam.model.k1 += 0.003;
  flight.cam.model.cx += 2.0;
  const std::vector<ImagePrior> priors = MakeImagePriors(flight, *scene.frame, scene.camera_priors, {});

  Reconstruction plain = MakeReconstruction(flight, scene.obs.features, priors);
  IncrementalMapper(IncrementalMapperOptions{}, scene.terrain).Run(scene.obs.matches, &plain);
  IncrementalMapperOptions options;
  options.global_ba.self_calibration.focal_length = true;
  options.global_ba.self_calibration.principal_point = true;
  options.global_ba.self_calibration.distortion = true;
  Reconstruction calibrated = MakeReconstruction(flight, scene.obs.features, priors);
  const MapperSummary s = IncrementalMapper(options, scene.terrain).Run(scene.obs.matches, &calibrated);
  ASSERT_TRUE(s.self_calibrated) << s.self_calibration_note;
  EXPECT_TRUE(s.last_global_ba.intrinsics_refined);
  const CameraModel& est = calibrated.camera(1).model;
  EXPECT_NEAR(est.fx, truth.fx, 0.25 * 0.002 * truth.fx);
  EXPECT_NEAR(est.k1, truth.k1, 0.001);
  EXPECT_NEAR(est.cx, truth.cx, 1.0);
  const PoseErrors e_plain = ComputePoseErrors(plain, scene.sim.truth.world_from_cam);
  const PoseErrors e_cal = ComputePoseErrors(calibrated, scene.sim.truth.world_from_cam);
  EXPECT_LT(e_cal.position_rmse_m, 0.03);
  EXPECT_LT(e_cal.rotation_rmse_deg, 0.05);
  EXPECT_LT(e_cal.position_rmse_m, 0.5 * e_plain.position_rmse_m);
  EXPECT_LT(e_cal.rotation_rmse_deg, 0.5 * e_plain.rotation_rmse_deg);
  EXPECT_LT(s.reprojection_rmse_px, 1.0);

  // Without a terrain the focal length is not refined (and the summary says why).
  Reconstruction no_terrain = MakeReconstruction(flight, scene.obs.features, priors);
  const MapperSummary n = IncrementalMapper(options, TerrainHeightFn()).Run(scene.obs.matches, &no_terrain);
  EXPECT_THAT(n.self_calibration_note, ::testing::HasSubstr("focal length kept"));
  EXPECT_EQ(no_terrain.camera(1).model.fx, flight.cam.model.fx);
  EXPECT_NE(no_terrain.camera(1).model.k1, flight.cam.model.k1);
}

// Same input and seed: the same model, bit for bit with one thread (with two,
// Ceres' parallel Schur complement sums in a varying order: equal to rounding).
TEST(IncrementalMapper, SameSeedSameResult) {
  testing::SfmSceneOptions so = RoadScene(sim::GnssMode::kRtk, 5);
  so.sim.num_frames = 16;
  so.sim.frames_per_strip = 16;
  so.observations.features_per_frame = 400;
  const testing::SfmScene scene = testing::MakeSfmScene(so);
  for (int threads : {1, 2}) {
    Reconstruction a = scene.MakeReconstruction(), b = scene.MakeReconstruction();
    IncrementalMapperOptions options;
    options.num_threads = threads;
    IncrementalMapper(options, scene.terrain).Run(scene.obs.matches, &a);
    IncrementalMapper(options, scene.terrain).Run(scene.obs.matches, &b);
    const double tol = threads == 1 ? 0.0 : 1e-7;
    ASSERT_EQ(a.NumPoints3D(), b.NumPoints3D());
    ASSERT_GT(a.NumPoints3D(), 1000u);
    for (image_t id = 0; id < a.NumImages(); ++id) {
      EXPECT_LE((a.image(id).cam_from_world.translation - b.image(id).cam_from_world.translation).norm(),
                tol);
      EXPECT_LE((a.image(id).cam_from_world.rotation.coeffs() - b.image(id).cam_from_world.rotation.coeffs())
                    .norm(),
                tol);
    }
    double max_diff = 0;
    for (point3D_t id : a.Point3DIds())
      max_diff = std::max(max_diff, (a.point3D(id).xyz - b.point3D(id).xyz).norm());
    EXPECT_LE(max_diff, tol) << threads << " threads";
  }
}

// Plain-GPS-like priors (photo folders without RTK): every prior pose is
// moved by an independent ~1.5 m / 3 deg error, the stated sigmas are 3 m / 10
// deg. Seeded at these priors, tracks fail the 3 px triangulation check; the
// two-view relative pose of the verified matches (here from the truth plus
// noise, as the matcher's 5-point RANSAC returns it) predicts them well.
Reconstruction PlainGpsReconstruction(testing::SfmScene* scene) {
  std::mt19937_64 rng(21);
  std::normal_distribution<double> unit(0.0, 1.0);
  for (matching::PairMatches& p : scene->obs.matches) {
    const Rigid3d b_from_a =
        scene->sim.truth.world_from_cam[p.frame_b].Inverse() * scene->sim.truth.world_from_cam[p.frame_a];
    const Eigen::Vector3d rot_noise = Eigen::Vector3d(unit(rng), unit(rng), unit(rng)) * (0.05 * M_PI / 180);
    p.b_from_a_rotation =
        (Eigen::AngleAxisd(rot_noise.norm(), rot_noise.normalized()) * b_from_a.rotation).toRotationMatrix();
    p.b_from_a_direction =
        (b_from_a.translation.normalized() + 0.01 * Eigen::Vector3d(unit(rng), unit(rng), unit(rng)))
            .normalized();
  }
  Reconstruction rec = scene->MakeReconstruction();
  for (image_t id = 0; id < rec.NumImages(); ++id) {
    Image& im = rec.image(id);
    const Eigen::Vector3d dp(1.5 * unit(rng), 1.5 * unit(rng), 2.0 * unit(rng));
    const Eigen::Vector3d dr = Eigen::Vector3d(unit(rng), unit(rng), unit(rng)) * (3.0 * M_PI / 180);
    im.prior.world_from_cam.translation += dp;
    im.prior.world_from_cam.rotation =
        Eigen::Quaterniond(Eigen::AngleAxisd(dr.norm(), dr.normalized())) * im.prior.world_from_cam.rotation;
    im.prior.antenna_in_world += dp;
    im.prior.antenna_covariance = Eigen::Vector3d(9.0, 9.0, 25.0).asDiagonal();
    im.prior.covariance.setZero();
    const double att = 10.0 * M_PI / 180;
    im.prior.covariance.diagonal() << att * att, att * att, att * att, 9.0, 9.0, 25.0;
    im.prior.fix = GnssFix::kSingle;
    im.cam_from_world = im.prior.world_from_cam.Inverse();
  }
  return rec;
}

TEST(IncrementalMapper, RelativePoseSeedingRegistersPlainGpsPriors) {
  testing::SfmSceneOptions so = RoadScene(sim::GnssMode::kRtk, 13);
  so.sim.num_frames = 20;
  so.sim.frames_per_strip = 20;
  so.observations.features_per_frame = 600;
  testing::SfmScene scene = testing::MakeSfmScene(so);
  const Reconstruction start = PlainGpsReconstruction(&scene);

  // Seeded at the plain-GPS priors (the flight-folder path).
  Reconstruction at_prior = start;
  const MapperSummary old_summary =
      IncrementalMapper(IncrementalMapperOptions{}, TerrainHeightFn()).Run(scene.obs.matches, &at_prior);
  // Predicted from the relative poses.
  IncrementalMapperOptions options;
  options.registration.relative_pose_seeding = true;
  Reconstruction rec = start;
  if (std::getenv("FUS_DEBUG")) SetLogLevel(LogLevel::kDebug);
  const MapperSummary summary = IncrementalMapper(options, TerrainHeightFn()).Run(scene.obs.matches, &rec);
  const double aligned = testing::AlignedPositionRmse(rec, scene.sim.truth.world_from_cam);
  const PoseErrors absolute = ComputePoseErrors(rec, scene.sim.truth.world_from_cam);
  std::cout << "at the priors: " << old_summary.Summary() << "relative seeding: " << summary.Summary()
            << "aligned " << aligned << " m, absolute " << absolute.position_rmse_m << " m, "
            << absolute.rotation_rmse_deg << " deg\n";
  EXPECT_EQ(summary.num_registered, rec.NumImages());
  EXPECT_GE(summary.num_relative_predicted, rec.NumImages() - 2);
  EXPECT_EQ(summary.num_chains, 1u);
  EXPECT_LT(summary.reprojection_rmse_px, 1.0);
  EXPECT_GT(summary.num_points3D, 2000u);
  // The shape from the images: far better than the 1.5-2 m prior errors.
  // (The absolute attitude of a single straight strip is only as good as the
  // mean of the 3 deg attitude priors: its roll about the strip is free.)
  EXPECT_LE(aligned, 0.15);
  const PoseErrors prior = ComputePoseErrors(PriorPoses(start), scene.sim.truth.world_from_cam);
  EXPECT_LT(absolute.position_rmse_m, prior.position_rmse_m);
  EXPECT_LT(absolute.rotation_rmse_deg, prior.rotation_rmse_deg);
  // Seeded at the priors, no frame registers by PnP and most tracks fail the
  // triangulation check (20 frames: 15 registered, 566 points).
  EXPECT_LT(old_summary.num_registered, rec.NumImages());
  EXPECT_EQ(old_summary.num_registered_pnp, 0u);
  EXPECT_LT(old_summary.num_points3D, summary.num_points3D / 2);
}

// A break in the matches (no pair across frames 9 / 10): the second half
// starts a new chain at its prior, the BAs tie both to the GNSS priors.
TEST(IncrementalMapper, RelativePoseSeedingStartsANewChainAtABreak) {
  testing::SfmSceneOptions so = RoadScene(sim::GnssMode::kRtk, 17);
  so.sim.num_frames = 20;
  so.sim.frames_per_strip = 20;
  so.observations.features_per_frame = 600;
  testing::SfmScene scene = testing::MakeSfmScene(so);
  auto& m = scene.obs.matches;
  m.erase(std::remove_if(m.begin(), m.end(),
                         [](const matching::PairMatches& p) { return p.frame_a < 10 && p.frame_b >= 10; }),
          m.end());
  const Reconstruction start = PlainGpsReconstruction(&scene);
  IncrementalMapperOptions options;
  options.registration.relative_pose_seeding = true;
  Reconstruction rec = start;
  if (std::getenv("FUS_DEBUG")) SetLogLevel(LogLevel::kDebug);
  const MapperSummary summary = IncrementalMapper(options, TerrainHeightFn()).Run(scene.obs.matches, &rec);
  std::cout << summary.Summary();
  EXPECT_EQ(summary.num_chains, 2u);
  EXPECT_EQ(summary.num_registered, rec.NumImages());
  EXPECT_LT(summary.reprojection_rmse_px, 1.0);
  // Each chain's shape is exact; between them only the GNSS (1.5-2 m noise,
  // 10 frames each) places them.
  const PoseErrors absolute = ComputePoseErrors(rec, scene.sim.truth.world_from_cam);
  const PoseErrors prior = ComputePoseErrors(PriorPoses(start), scene.sim.truth.world_from_cam);
  // The roll of each straight 10-frame chain about itself is only as good as
  // its attitude priors (10 deg stated): bounded by the stated sigma.
  EXPECT_LT(absolute.rotation_rmse_deg, 10.0);
  EXPECT_LT(absolute.position_rmse_m, prior.position_rmse_m);
  // Within each chain the shape is exact.
  for (int half = 0; half < 2; ++half) {
    Reconstruction part = rec;
    for (image_t id = 0; id < part.NumImages(); ++id) {
      if ((id < 10) != (half == 0) && part.image(id).registered) part.DeRegisterImage(id);
    }
    EXPECT_LE(testing::AlignedPositionRmse(part, scene.sim.truth.world_from_cam), 0.15) << "chain " << half;
  }
}

TEST(IncrementalMapper, RejectsBadOptionsAndAUsedReconstruction) {
  IncrementalMapperOptions bad;
  bad.local_ba.window_images = 0;
  EXPECT_THAT(bad.Validate(), ::testing::HasSubstr("local_ba.window_images"));
  Reconstruction rec;
  EXPECT_THROW(IncrementalMapper(bad, TerrainHeightFn()).Run({}, &rec), OptionsError);
  bad = IncrementalMapperOptions();
  bad.ba.reprojection.keypoint_sigma_px = -1;
  EXPECT_THAT(bad.Validate(), ::testing::HasSubstr("ba.reprojection.keypoint_sigma_px"));
  bad = IncrementalMapperOptions();
  bad.registration.min_relative_pose_matches = 2;
  EXPECT_THAT(bad.Validate(), ::testing::HasSubstr("registration.min_relative_pose_matches"));
  bad = IncrementalMapperOptions();
  bad.registration.pnp.confidence = 1.5;
  EXPECT_THAT(bad.Validate(), ::testing::HasSubstr("registration.pnp.confidence"));
  bad = IncrementalMapperOptions();
  bad.global_ba.function_tolerance = 0;
  EXPECT_THAT(bad.Validate(), ::testing::HasSubstr("global_ba.function_tolerance"));
  bad = IncrementalMapperOptions();
  bad.global_ba.min_removed_fraction_for_next_round = 1;
  EXPECT_THAT(bad.Validate(), ::testing::HasSubstr("global_ba.min_removed_fraction_for_next_round"));
  bad.global_ba.min_removed_fraction_for_next_round = -0.1;
  EXPECT_THAT(bad.Validate(), ::testing::HasSubstr("global_ba.min_removed_fraction_for_next_round"));
  EXPECT_EQ(IncrementalMapperOptions().Validate(), "");
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
