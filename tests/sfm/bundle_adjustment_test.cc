#include "orthofuse/sfm/bundle_adjustment.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "orthofuse/sfm/incremental_mapper.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace sfm {
namespace {

constexpr double kDeg = M_PI / 180.0;

CameraModel SurveyCamera() {
  CameraModel c;
  c.width = 1920;
  c.height = 1080;
  c.fx = 1430;
  c.fy = 1430.4;
  c.cx = 962.5;
  c.cy = 538.0;
  c.k1 = -0.08;
  c.k2 = 0.02;
  c.p1 = 1e-4;
  c.p2 = -2e-4;
  return c;
}

double Ground(double x, double y) { return 10.0 + 3.0 * std::sin(0.05 * x) * std::cos(0.07 * y); }

// A small survey block with known truth: `strips` strips of `per_strip`
// nadir frames 8 m apart at 50 m above ground, strips 25 m apart, ground
// points seen with `noise_px` pixel noise. Images registered, priors exact.
struct Block {
  Reconstruction rec;
  std::vector<Rigid3d> truth_cam_from_world;
  std::vector<Eigen::Vector3d> truth_points;  // by point id - 1
};

Block MakeBlock(int strips, int per_strip, double baseline_m, int num_points, double noise_px,
                uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0, noise_px);
  std::uniform_real_distribution<double> u(0, 1);
  Block b;
  Camera cam;
  cam.model = SurveyCamera();
  // Mounting: camera x = -body y, camera y = -body x, camera z = -body z, 8 cm off.
  Eigen::Matrix3d R;
  R << 0, -1, 0, -1, 0, 0, 0, 0, -1;
  cam.body_from_cam = Rigid3d(Eigen::Quaterniond(R), Eigen::Vector3d(0.08, -0.01, -0.06));
  const camera_t cid = b.rec.AddCamera(cam);
  const Eigen::Vector3d lever(-0.05, 0.0, 0.15);
  b.rec.set_gnss_lever_arm_in_body(lever);
  // Frames.
  for (int s = 0; s < strips; ++s) {
    for (int k = 0; k < per_strip; ++k) {
      const double x = baseline_m * k, y = 25.0 * s;
      const double yaw = (s % 2 ? M_PI : 0.0) + 0.02 * (u(rng) - 0.5);
      const Eigen::Quaterniond world_from_body(
          Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(0.03 * (u(rng) - 0.5), Eigen::Vector3d::UnitX()));
      const Rigid3d world_from_body_pose(world_from_body, Eigen::Vector3d(x, y, Ground(x, y) + 50.0));
      const Rigid3d world_from_cam = world_from_body_pose * cam.body_from_cam;
      Image im;
      im.image_id = static_cast<image_t>(b.rec.NumImages());
      im.camera_id = cid;
      im.name = "f" + std::to_string(im.image_id);
      im.cam_from_world = world_from_cam.Inverse();
      im.prior.has_pose = true;
      im.prior.world_from_cam = world_from_cam;
      im.prior.covariance.setZero();
      im.prior.covariance.topLeftCorner<3, 3>() = Eigen::Matrix3d::Identity() * std::pow(0.02 * kDeg, 2);
      im.prior.covariance.bottomRightCorner<3, 3>() = Eigen::Matrix3d::Identity() * 1e-4;
      im.prior.has_gnss = true;
      im.prior.antenna_in_world = world_from_body_pose * lever;
      im.prior.antenna_covariance = Eigen::Matrix3d::Identity() * 1e-4;  // 1 cm
      b.truth_cam_from_world.push_back(im.cam_from_world);
      b.rec.AddImage(im);
      b.rec.RegisterImage(im.image_id);
    }
  }
  // Points: observed in every image that sees them.
  const double x_max = baseline_m * (per_strip - 1), y_max = 25.0 * (strips - 1);
  while (static_cast<int>(b.truth_points.size()) < num_points) {
    const double x = -10 + (x_max + 20) * u(rng), y = -12 + (y_max + 24) * u(rng);
    const Eigen::Vector3d X(x, y, Ground(x, y));
    std::vector<TrackElement> track;
    std::vector<Eigen::Vector2d> pixels;
    for (image_t i = 0; i < b.rec.NumImages(); ++i) {
      Eigen::Vector2d px;
      if (!ProjectToImage(cam.model, b.truth_cam_from_world[i], X, &px) || !cam.model.InImage(px, 2))
        continue;
      Image& im = b.rec.image(i);
      Point2D p;
      p.xy = px + Eigen::Vector2d(noise(rng), noise(rng));
      im.points2D.push_back(p);
      track.push_back({i, static_cast<point2D_t>(im.points2D.size() - 1)});
    }
    if (track.size() < 2) continue;
    b.rec.AddPoint3D(X, track);
    b.truth_points.push_back(X);
  }
  return b;
}

void PerturbAll(Block* b, double metres, double degrees, double point_metres, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, 1);
  for (image_t i = 0; i < b->rec.NumImages(); ++i) {
    Rigid3d w = b->rec.image(i).world_from_cam();
    w.translation += metres * Eigen::Vector3d(n(rng), n(rng), n(rng));
    const Eigen::Vector3d axis(n(rng), n(rng), n(rng));
    w.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(degrees * kDeg, axis.normalized())) * w.rotation;
    b->rec.image(i).cam_from_world = w.Inverse();
  }
  for (point3D_t id : b->rec.Point3DIds()) {
    b->rec.point3D(id).xyz += point_metres * Eigen::Vector3d(n(rng), n(rng), n(rng));
  }
}

BundleAdjustmentConfig AllImages(const Reconstruction& rec) {
  BundleAdjustmentConfig config;
  for (image_t id : rec.RegisteredImageIds()) config.AddImage(id);
  return config;
}

TEST(BundleAdjust, ConvergesToTheTruthFromPerturbedPosesAndPoints) {
  Block b = MakeBlock(2, 8, 8.0, 500, 0.3, 1);
  PerturbAll(&b, 0.3, 0.3, 0.5, 2);
  BundleAdjustmentOptions options;
  options.gnss.sigma_scale = 1.0;  // these priors are exact and independent
  const BundleAdjustmentSummary s = BundleAdjust(AllImages(b.rec), options, TerrainHeightFn(), &b.rec);
  EXPECT_TRUE(s.usable) << s.termination;
  EXPECT_EQ(s.num_variable_images, 16u);
  EXPECT_EQ(s.num_constant_images, 0u);
  EXPECT_EQ(s.num_variable_points, 500u);
  EXPECT_EQ(s.num_gnss_priors, 16u);
  EXPECT_EQ(s.num_attitude_priors, 16u);
  EXPECT_EQ(s.num_reprojection_residuals, b.rec.ComputeNumObservations());
  EXPECT_EQ(s.gauge, "priors");
  EXPECT_LT(s.final_cost, 0.01 * s.initial_cost);
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    EXPECT_THAT(b.rec.image(i).world_from_cam(),
                orthofuse::testing::PoseNear(b.truth_cam_from_world[i].Inverse(), 0.01, 0.01));
  }
  double sq = 0;
  for (point3D_t id : b.rec.Point3DIds())
    sq += (b.rec.point3D(id).xyz - b.truth_points[id - 1]).squaredNorm();
  EXPECT_LT(std::sqrt(sq / b.rec.NumPoints3D()), 0.03);
  // 0.3 px per axis: RMSE of the 2D residual ~0.42 px less the fitted dof.
  EXPECT_GT(s.reprojection_rmse_px, 0.2);
  EXPECT_LT(s.reprojection_rmse_px, 0.5);
  EXPECT_LT(s.gnss_residual_rms_m, 0.02);
  EXPECT_LT(s.attitude_residual_rms_deg, 0.03);
  EXPECT_THAT(s.Summary(), ::testing::HasSubstr("16 images"));
}

// The priors, not a frozen frame, hold the gauge: moving every GNSS prior
// moves the whole solution by the same amount.
TEST(BundleAdjust, TheGaugeIsFixedByThePriors) {
  Block a = MakeBlock(2, 6, 8.0, 300, 0.3, 3);
  Block b = MakeBlock(2, 6, 8.0, 300, 0.3, 3);
  const Eigen::Vector3d shift(1.0, -0.5, 0.2);
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    b.rec.image(i).prior.antenna_in_world += shift;
    b.rec.image(i).prior.world_from_cam.translation += shift;
  }
  BundleAdjustmentOptions options;
  options.solver.function_tolerance = 1e-12;
  options.solver.parameter_tolerance = 1e-12;
  const BundleAdjustmentSummary sa = BundleAdjust(AllImages(a.rec), options, TerrainHeightFn(), &a.rec);
  const BundleAdjustmentSummary sb = BundleAdjust(AllImages(b.rec), options, TerrainHeightFn(), &b.rec);
  EXPECT_EQ(sb.gauge, "priors");
  EXPECT_EQ(sb.num_constant_images, 0u);
  for (image_t i = 0; i < a.rec.NumImages(); ++i) {
    const Eigen::Vector3d d = b.rec.image(i).ProjectionCenter() - a.rec.image(i).ProjectionCenter();
    EXPECT_LT((d - shift).norm(), 1e-4) << i;
  }
  for (point3D_t id : a.rec.Point3DIds()) {
    EXPECT_LT((b.rec.point3D(id).xyz - a.rec.point3D(id).xyz - shift).norm(), 1e-4);
  }
}

TEST(BundleAdjust, RefusesAFreeGaugeAndHonoursConstantPoses) {
  Block b = MakeBlock(1, 5, 8.0, 200, 0.3, 4);
  BundleAdjustmentOptions no_priors;
  no_priors.gnss.enabled = false;
  no_priors.attitude.enabled = false;
  EXPECT_THROW(BundleAdjust(AllImages(b.rec), no_priors, TerrainHeightFn(), &b.rec), OptionsError);

  PerturbAll(&b, 0.1, 0.1, 0.2, 5);
  BundleAdjustmentConfig config = AllImages(b.rec);
  config.SetConstantPose(0);
  config.SetConstantPose(4);
  const Rigid3d before0 = b.rec.image(0).cam_from_world;
  const Rigid3d before2 = b.rec.image(2).cam_from_world;
  const BundleAdjustmentSummary s = BundleAdjust(config, no_priors, TerrainHeightFn(), &b.rec);
  EXPECT_EQ(s.gauge, "constant poses");
  EXPECT_EQ(s.num_constant_images, 2u);
  EXPECT_EQ(s.num_gnss_priors, 0u);
  EXPECT_EQ(b.rec.image(0).cam_from_world.translation, before0.translation);
  EXPECT_EQ(b.rec.image(0).cam_from_world.rotation.coeffs(), before0.rotation.coeffs());
  EXPECT_NE(b.rec.image(2).cam_from_world.translation, before2.translation);

  BundleAdjustmentConfig bad;
  bad.AddImage(99);
  EXPECT_THROW(BundleAdjust(bad, {}, TerrainHeightFn(), &b.rec), OptionsError);
  BundleAdjustmentConfig stray = AllImages(b.rec);
  stray.SetConstantPose(77);
  EXPECT_THAT(stray.Validate(b.rec), ::testing::HasSubstr("constant pose of image 77"));
  BundleAdjustmentOptions bad_options;
  bad_options.terrain.max_triangulation_angle_deg = 0;
  EXPECT_THAT(bad_options.Validate(), ::testing::HasSubstr("terrain.max_triangulation_angle_deg"));
  bad_options = BundleAdjustmentOptions();
  bad_options.solver.num_threads = 0;
  EXPECT_THAT(bad_options.Validate(), ::testing::HasSubstr("solver.num_threads"));
}

// Local window: the images outside observe the window's points with their
// poses held constant.
TEST(BundleAdjust, LocalWindowHoldsTheOutsideImagesConstant) {
  Block b = MakeBlock(1, 10, 8.0, 400, 0.3, 6);
  PerturbAll(&b, 0.05, 0.05, 0.1, 7);
  // The older frames are already adjusted (here: the truth).
  for (image_t id = 0; id < 6; ++id) b.rec.image(id).cam_from_world = b.truth_cam_from_world[id];
  BundleAdjustmentConfig config;
  for (image_t id = 6; id < 10; ++id) config.AddImage(id);
  config.include_outside_observations = true;
  std::vector<Rigid3d> before;
  for (image_t id = 0; id < 10; ++id) before.push_back(b.rec.image(id).cam_from_world);
  const BundleAdjustmentSummary s = BundleAdjust(config, {}, TerrainHeightFn(), &b.rec);
  EXPECT_EQ(s.num_variable_images, 4u);
  EXPECT_GT(s.num_constant_images, 0u);  // the frames 2-5 that share points with 6-9
  EXPECT_LE(s.num_constant_images, 6u);
  for (image_t id = 0; id < 6; ++id)
    EXPECT_EQ(b.rec.image(id).cam_from_world.translation, before[id].translation);
  for (image_t id = 6; id < 10; ++id) {
    EXPECT_THAT(b.rec.image(id).world_from_cam(),
                orthofuse::testing::PoseNear(b.truth_cam_from_world[id].Inverse(), 0.03, 0.03));
  }
  // Restricting to a subset of points: only their observations enter.
  BundleAdjustmentConfig subset = config;
  const std::vector<point3D_t> ids = SelectPointsForBundleAdjustment(b.rec, {6, 7, 8, 9}, 30);
  subset.RestrictToPoints(ids);
  const BundleAdjustmentSummary ss = BundleAdjust(subset, {}, TerrainHeightFn(), &b.rec);
  EXPECT_EQ(ss.num_variable_points, ids.size());
  EXPECT_LT(ss.num_reprojection_residuals, s.num_reprojection_residuals);
}

TEST(SelectPointsForBundleAdjustment, GivesEveryImageItsObservations) {
  Block b = MakeBlock(2, 6, 8.0, 800, 0.3, 8);
  std::vector<image_t> images = b.rec.RegisteredImageIds();
  const std::vector<point3D_t> ids = SelectPointsForBundleAdjustment(b.rec, images, 60);
  EXPECT_LT(ids.size(), 800u);
  EXPECT_TRUE(std::is_sorted(ids.begin(), ids.end()));
  std::vector<int> count(b.rec.NumImages(), 0);
  for (point3D_t id : ids) {
    for (const TrackElement& e : b.rec.point3D(id).track) ++count[e.image_id];
  }
  for (image_t i : images) EXPECT_GE(count[i], std::min<int>(60, b.rec.image(i).num_points3D())) << i;
  // The longest tracks come first.
  size_t longest = 0;
  for (point3D_t id : b.rec.Point3DIds()) longest = std::max(longest, b.rec.point3D(id).track.size());
  EXPECT_EQ(b.rec.point3D(ids.front()).track.size() <= longest, true);
  size_t selected_mean = 0, all_mean = 0;
  for (point3D_t id : ids) selected_mean += b.rec.point3D(id).track.size();
  for (point3D_t id : b.rec.Point3DIds()) all_mean += b.rec.point3D(id).track.size();
  EXPECT_GT(static_cast<double>(selected_mean) / ids.size(), static_cast<double>(all_mean) / 800);
}

TEST(RefinePoints, MovesPointsToTheAdjustedPoses) {
  Block b = MakeBlock(1, 6, 8.0, 300, 0.0, 9);
  std::mt19937_64 rng(10);
  std::normal_distribution<double> n(0, 0.5);
  for (point3D_t id : b.rec.Point3DIds()) b.rec.point3D(id).xyz += Eigen::Vector3d(n(rng), n(rng), n(rng));
  EXPECT_EQ(RefinePoints(b.rec.Point3DIds(), {}, TerrainHeightFn(), 6, 2, &b.rec), 300u);
  double worst = 0;
  for (point3D_t id : b.rec.Point3DIds()) {
    worst = std::max(worst, (b.rec.point3D(id).xyz - b.truth_points[id - 1]).norm());
  }
  EXPECT_LT(worst, 1e-4);
  // Poses untouched.
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    EXPECT_EQ(b.rec.image(i).cam_from_world.translation, b.truth_cam_from_world[i].translation);
  }
}

// A short baseline (hover): the images barely constrain the depth; the
// terrain residual does, for the weak points only.
TEST(BundleAdjust, TerrainConstrainsWeaklyTriangulatedPoints) {
  Block b = MakeBlock(1, 3, 0.4, 200, 0.3, 11);
  std::mt19937_64 rng(12);
  std::normal_distribution<double> n(0, 1.0);
  for (point3D_t id : b.rec.Point3DIds()) {
    Point3D& p = b.rec.point3D(id);
    // Move along the ray from the first camera: invisible to the images.
    const Eigen::Vector3d c = b.rec.image(0).ProjectionCenter();
    p.xyz = c + (p.xyz - c) * (1.0 + 0.03 * n(rng));
  }
  const TerrainHeightFn terrain = [](double x, double y) { return Ground(x, y); };
  BundleAdjustmentOptions options;
  options.gnss.enabled = false;
  options.attitude.enabled = false;
  options.terrain.sigma_m = 0.05;  // the test terrain is exact
  BundleAdjustmentConfig config = AllImages(b.rec);
  for (image_t id : b.rec.RegisteredImageIds()) config.SetConstantPose(id);
  const BundleAdjustmentSummary s = BundleAdjust(config, options, terrain, &b.rec);
  EXPECT_EQ(s.num_terrain_residuals, b.rec.NumPoints3D());  // all are weak (< 1 deg)
  double sq = 0;
  for (point3D_t id : b.rec.Point3DIds())
    sq += std::pow(b.rec.point3D(id).xyz.z() - b.truth_points[id - 1].z(), 2);
  EXPECT_LT(std::sqrt(sq / b.rec.NumPoints3D()), 0.03);
  EXPECT_LT(s.terrain_residual_rms_m, 0.03);
  EXPECT_LT(MaxTriangulationAngleDeg(b.rec, b.rec.point3D(1)), 2.0);

  // A strong block gets no terrain residual (default angle threshold).
  Block strong = MakeBlock(1, 5, 8.0, 100, 0.3, 13);
  const BundleAdjustmentSummary ss = BundleAdjust(AllImages(strong.rec), {}, terrain, &strong.rec);
  EXPECT_EQ(ss.num_terrain_residuals, 0u);
}

// Self-calibration: a 0.5 % focal error and wrong distortion are recovered.
TEST(BundleAdjust, SelfCalibrationRecoversTheIntrinsics) {
  Block b = MakeBlock(3, 8, 8.0, 1500, 0.3, 14);
  const CameraModel truth = b.rec.camera(1).model;
  CameraModel& cam = b.rec.camera(1).model;
  cam.fx *= 1.005;
  cam.fy *= 1.005;
  cam.k1 += 0.01;
  cam.cx += 3;
  BundleAdjustmentConfig config = AllImages(b.rec);
  config.intrinsics.focal_length = true;
  config.intrinsics.principal_point = true;
  config.intrinsics.distortion = true;
  BundleAdjustmentOptions options;
  options.solver.max_num_iterations = 100;
  const BundleAdjustmentSummary s = BundleAdjust(config, options, TerrainHeightFn(), &b.rec);
  EXPECT_TRUE(s.intrinsics_refined);
  EXPECT_NEAR(cam.fx, truth.fx, 0.1 * 0.005 * truth.fx);
  EXPECT_NEAR(cam.fy / cam.fx, truth.fy / truth.fx, 1e-9);  // same focal: the ratio is kept
  EXPECT_NEAR(cam.k1, truth.k1, 0.002);
  EXPECT_NEAR(cam.cx, truth.cx, 0.5);
  EXPECT_LT(s.reprojection_rmse_px, 0.5);
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    EXPECT_THAT(b.rec.image(i).world_from_cam(),
                orthofuse::testing::PoseNear(b.truth_cam_from_world[i].Inverse(), 0.02, 0.02));
  }
}

// A plain-GPS photo block (issue 8, seneca_subset): GPS metres off (3 m
// horizontal, 5 m vertical sigma), the heading prior biased by a crabbing
// fixed-wing's 12 deg, and the model handed to the global BA tilted as a
// whole (the incremental chains carry a tilt the reprojection errors do not
// see). The mapper's global BA (10 iterations) must level it: camera heights
// vs the truth within a fraction of the GPS sigma. Before AlignModelToPriors
// Levenberg-Marquardt crept along the tilt: after 10 iterations the heights
// were still 3.7 m RMS off (4.6 m at the start), as seneca's 8 m.
struct PlainGpsBlock {
  Block block;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
};

PlainGpsBlock MakeTiltedPlainGpsBlock(double tilt_deg, double heading_bias_deg, uint64_t seed) {
  PlainGpsBlock out;
  out.block = MakeBlock(6, 16, 10.0, 2500, 0.3, seed);
  Block& b = out.block;
  std::mt19937_64 rng(seed + 1);
  std::normal_distribution<double> n(0, 1);
  const Eigen::Vector3d gps_sigma(3.0, 3.0, 5.0);
  const double tilt_sigma = 10 * kDeg, yaw_sigma = 5 * kDeg;
  const Eigen::Quaterniond heading_bias(Eigen::AngleAxisd(heading_bias_deg * kDeg, Eigen::Vector3d::UnitZ()));
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    ImagePrior& p = b.rec.image(i).prior;
    p.antenna_in_world += gps_sigma.cwiseProduct(Eigen::Vector3d(n(rng), n(rng), n(rng)));
    p.antenna_covariance = gps_sigma.cwiseProduct(gps_sigma).asDiagonal();
    p.world_from_cam.translation = p.antenna_in_world;
    p.world_from_cam.rotation = heading_bias * p.world_from_cam.rotation;
    p.covariance.setZero();
    p.covariance.diagonal() << tilt_sigma * tilt_sigma, tilt_sigma * tilt_sigma, yaw_sigma * yaw_sigma,
        gps_sigma.cwiseProduct(gps_sigma);
    out.centre += b.rec.image(i).ProjectionCenter();
  }
  out.centre /= b.rec.NumImages();
  // The whole model (cameras and points) tilted about a horizontal axis
  // through the block centre, plus small independent errors.
  const Eigen::Quaterniond tilt(Eigen::AngleAxisd(tilt_deg * kDeg, Eigen::Vector3d(1, 1, 0).normalized()));
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    const Rigid3d w = b.rec.image(i).world_from_cam();
    b.rec.image(i).cam_from_world =
        Rigid3d(tilt * w.rotation, tilt * (w.translation - out.centre) + out.centre).Inverse();
  }
  for (point3D_t id : b.rec.Point3DIds()) {
    Eigen::Vector3d& x = b.rec.point3D(id).xyz;
    x = tilt * (x - out.centre) + out.centre;
  }
  PerturbAll(&b, 0.05, 0.05, 0.05, seed + 2);
  return out;
}

double HeightRmsVsTruth(const Block& b) {
  double sq = 0;
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    sq += std::pow(
        b.rec.image(i).ProjectionCenter().z() - b.truth_cam_from_world[i].Inverse().translation.z(), 2);
  }
  return std::sqrt(sq / b.rec.NumImages());
}

TEST(BundleAdjust, LevelsATiltedPlainGpsBlockInTheMappersIterations) {
  PlainGpsBlock t = MakeTiltedPlainGpsBlock(6.0, 12.0, 21);
  EXPECT_GT(HeightRmsVsTruth(t.block), 4.0);  // the start: 4.6 m RMS
  BundleAdjustmentOptions options;
  options.solver.max_num_iterations = IncrementalMapperOptions().global_ba.max_num_iterations;
  const BundleAdjustmentSummary s =
      BundleAdjust(AllImages(t.block.rec), options, TerrainHeightFn(), &t.block.rec);
  ASSERT_TRUE(s.usable) << s.termination;
  EXPECT_LT(s.reprojection_rmse_px, 0.5);
  // GPS noise of 5 m over 96 frames fixes the block's height and tilt to
  // well under a metre; the positions are 3 m (horizontal) priors.
  EXPECT_LT(HeightRmsVsTruth(t.block), 1.0) << s.Summary();
  double sq = 0;
  for (image_t i = 0; i < t.block.rec.NumImages(); ++i) {
    const Eigen::Vector3d c = t.block.rec.image(i).ProjectionCenter();
    sq += (c - t.block.truth_cam_from_world[i].Inverse().translation).head<2>().squaredNorm();
  }
  // The 12 deg heading bias at 10 deg (5 x 2) against 6 m (3 x 2) GPS pulls
  // the block's yaw by a few degrees: 2.7 m here, within the GPS's 3 m.
  EXPECT_LT(std::sqrt(sq / t.block.rec.NumImages()), 3.0);
}

// The mechanism: the similarity alone, on the prior terms.
TEST(AlignModelToPriors, UndoesATiltAndKeepsTheShape) {
  PlainGpsBlock t = MakeTiltedPlainGpsBlock(6.0, 0.0, 22);
  Reconstruction& rec = t.block.rec;
  const double rmse_before = rec.UpdateReprojectionErrors();
  const Eigen::Vector3d d01 = rec.point3D(1).xyz - rec.point3D(2).xyz;
  const PriorAlignment a = AlignModelToPriors({}, TerrainHeightFn(), &rec);
  ASSERT_TRUE(a.applied);
  EXPECT_NEAR(a.rotation_deg, 6.0, 0.5);
  EXPECT_NEAR(a.scale, 1.0, 0.01);
  EXPECT_LT(a.final_cost, a.initial_cost);
  EXPECT_LT(HeightRmsVsTruth(t.block), 1.0);
  // A similarity: the reprojection errors and the distances do not change.
  EXPECT_NEAR(rec.UpdateReprojectionErrors(), rmse_before, 1e-6);
  EXPECT_NEAR((rec.point3D(1).xyz - rec.point3D(2).xyz).norm(), d01.norm() * a.scale, 1e-6);

  // Too few priors: nothing moves.
  PlainGpsBlock u = MakeTiltedPlainGpsBlock(6.0, 0.0, 23);
  for (image_t i = 1; i < u.block.rec.NumImages(); ++i) {
    u.block.rec.image(i).prior.has_gnss = false;
    u.block.rec.image(i).prior.has_pose = false;
  }
  const Eigen::Vector3d c0 = u.block.rec.image(0).ProjectionCenter();
  EXPECT_FALSE(AlignModelToPriors({}, TerrainHeightFn(), &u.block.rec).applied);
  EXPECT_EQ(u.block.rec.image(0).ProjectionCenter(), c0);
}

// CeresSolverOptions::stop_relative_decrease ends the solve after the step
// (from the second on) that lowered the cost by less than that fraction of
// it, keeping that step: fewer iterations than Ceres' function tolerance,
// the same solution within a fraction of a millimetre.
TEST(BundleAdjust, StopsOnceAStepBarelyLowersTheCost) {
  Block b = MakeBlock(2, 8, 8.0, 500, 0.3, 31);
  PerturbAll(&b, 0.3, 0.3, 0.5, 32);
  BundleAdjustmentOptions options;
  options.solver.function_tolerance = 1e-12;
  options.solver.parameter_tolerance = 1e-14;
  Reconstruction full = b.rec;
  const BundleAdjustmentSummary f = BundleAdjust(AllImages(full), options, TerrainHeightFn(), &full);
  options.solver.stop_relative_decrease = 1e-4;
  Reconstruction stopped = b.rec;
  const BundleAdjustmentSummary s = BundleAdjust(AllImages(stopped), options, TerrainHeightFn(), &stopped);
  EXPECT_TRUE(s.usable);
  EXPECT_TRUE(s.converged) << s.termination;
  EXPECT_THAT(s.termination, ::testing::HasSubstr("User callback"));
  EXPECT_GE(s.iterations, 3);  // iteration 0 and at least two steps
  EXPECT_LT(s.iterations, f.iterations) << f.termination;
  EXPECT_LT(s.final_cost, f.final_cost * (1 + 1e-4));
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    EXPECT_THAT(stopped.image(i).world_from_cam(),
                orthofuse::testing::PoseNear(full.image(i).world_from_cam(), 1e-3, 1e-3));
  }
  // Off (0), the same start gives the full solve's bits.
  options.solver.stop_relative_decrease = 0;
  Reconstruction again = b.rec;
  const BundleAdjustmentSummary a = BundleAdjust(AllImages(again), options, TerrainHeightFn(), &again);
  EXPECT_EQ(a.iterations, f.iterations);
  EXPECT_EQ(again.image(3).cam_from_world.translation, full.image(3).cam_from_world.translation);
}

// Levenberg-Marquardt's damping diag(J'J) / radius: a block shifted as a
// whole is held by the GNSS priors alone (1 m sigma here: information ~1
// per camera against ~1e5 of reprojection on the diagonal), so from Ceres'
// 1e4 the steps along that direction are damped ~10-fold and the solve
// crawls; from 1e6 (the global BA's radius) it converges in fewer steps, to
// the same solution (measured: 9 iterations against 5).
TEST(BundleAdjust, ALargerFirstTrustRegionConvergesInFewerSteps) {
  Block b = MakeBlock(2, 8, 8.0, 500, 0.3, 33);
  const Eigen::Vector3d shift(0.6, -0.4, 0.5);
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    Image& im = b.rec.image(i);
    im.prior.antenna_covariance = Eigen::Matrix3d::Identity();
    Rigid3d w = im.world_from_cam();
    w.translation += shift;
    im.cam_from_world = w.Inverse();
  }
  for (point3D_t id : b.rec.Point3DIds()) b.rec.point3D(id).xyz += shift;
  BundleAdjustmentOptions options;
  options.gauge.align_to_priors = false;  // LM moves the block itself
  options.gnss.sigma_scale = 1.0;
  options.solver.function_tolerance = 1e-10;
  Reconstruction small = b.rec, large = b.rec;
  options.solver.initial_trust_region_radius = 1e4;
  const BundleAdjustmentSummary s = BundleAdjust(AllImages(small), options, TerrainHeightFn(), &small);
  options.solver.initial_trust_region_radius = 1e6;
  const BundleAdjustmentSummary l = BundleAdjust(AllImages(large), options, TerrainHeightFn(), &large);
  EXPECT_TRUE(s.converged && l.converged) << s.termination << " / " << l.termination;
  EXPECT_LT(l.iterations + 2, s.iterations);
  EXPECT_NEAR(l.final_cost, s.final_cost, 1e-6 * s.final_cost);
  for (image_t i = 0; i < b.rec.NumImages(); ++i) {
    EXPECT_THAT(large.image(i).world_from_cam(),
                orthofuse::testing::PoseNear(small.image(i).world_from_cam(), 1e-3, 1e-3));
  }
}

TEST(BundleAdjust, RejectsBadTrustRegionAndStopOptions) {
  Block b = MakeBlock(1, 4, 8.0, 100, 0.3, 35);
  BundleAdjustmentOptions options;
  options.solver.initial_trust_region_radius = 0;
  EXPECT_THAT([&] { BundleAdjust(AllImages(b.rec), options, TerrainHeightFn(), &b.rec); },
              ::testing::ThrowsMessage<OptionsError>(::testing::HasSubstr("initial_trust_region_radius must be > 0")));
  options.solver.initial_trust_region_radius = 1e4;
  options.solver.stop_relative_decrease = 1.0;
  EXPECT_THAT([&] { BundleAdjust(AllImages(b.rec), options, TerrainHeightFn(), &b.rec); },
              ::testing::ThrowsMessage<OptionsError>(::testing::HasSubstr("stop_relative_decrease must be in [0, 1)")));
  IncrementalMapperOptions mo;
  mo.global_ba.stop_relative_decrease = -1;
  EXPECT_THAT(mo.Validate(), ::testing::HasSubstr("global_ba.stop_relative_decrease"));
  mo = IncrementalMapperOptions();
  mo.local_ba.initial_trust_region_radius = 0;
  EXPECT_THAT(mo.Validate(), ::testing::HasSubstr("local_ba.initial_trust_region_radius"));
}

// From 8192 points RefinePoints takes a second thread; the points are
// independent, so 1 and 2 threads give the same bits.
TEST(RefinePoints, TheSameBitsOnOneAndTwoThreads) {
  Block b = MakeBlock(2, 8, 8.0, 9000, 0.3, 36);
  std::mt19937_64 rng(37);
  std::normal_distribution<double> n(0, 0.3);
  for (point3D_t id : b.rec.Point3DIds()) b.rec.point3D(id).xyz += Eigen::Vector3d(n(rng), n(rng), n(rng));
  Reconstruction one = b.rec, two = b.rec;
  EXPECT_EQ(RefinePoints(one.Point3DIds(), {}, TerrainHeightFn(), 4, 1, &one), 9000u);
  EXPECT_EQ(RefinePoints(two.Point3DIds(), {}, TerrainHeightFn(), 4, 2, &two), 9000u);
  double sq = 0;
  for (point3D_t id : one.Point3DIds()) {
    ASSERT_EQ(one.point3D(id).xyz, two.point3D(id).xyz) << id;
    sq += (one.point3D(id).xyz - b.truth_points[id - 1]).squaredNorm();
  }
  const double rms = std::sqrt(sq / one.NumPoints3D());
  EXPECT_LT(rms, 0.05);  // 0.3 px noise at 50 m: centimetres, not the 0.5 m start
  EXPECT_GT(rms, 1e-4);
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
