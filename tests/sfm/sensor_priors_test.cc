#include "orthofuse/sfm/sensor_priors.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace sfm {
namespace {

constexpr int64_t kMs = 1000000;

// GNSS at 10 Hz moving east at 10 m/s from the origin, RTK fixed, with a
// gap (fix 0) from 1.0 s to 2.0 s and a single-point fix at 3.0 s.
Flight MakeFlight(const LocalFrame& frame) {
  Flight f;
  f.name = "priors";
  f.cam.model = {1920, 1080, 1430, 1430, 960, 540, 0, 0, 0, 0};
  f.gnss.lever_arm_m = Eigen::Vector3d(0.1, 0, 0.2);
  for (int i = 0; i <= 40; ++i) {
    GnssSample s;
    s.t_ns = i * 100 * kMs;
    s.position = frame.ToGeodetic(Eigen::Vector3d(i * 1.0, 0, 50));
    s.sigma_enu_m = Eigen::Vector3d(0.01, 0.02, 0.03) * (1 + i * 0.1);
    s.fix = GnssFix::kRtkFixed;
    if (i > 10 && i < 20) s.fix = GnssFix::kNone;
    if (i == 30) s.fix = GnssFix::kSingle;
    f.gnss.samples.push_back(s);
  }
  for (int64_t t : {250 * kMs, 1500 * kMs, 2000 * kMs, 2950 * kMs}) f.cam.frames.push_back({t, "f.jpg"});
  return f;
}

TEST(MakeImagePriors, InterpolatesTheAntennaAndFlagsTheGap) {
  const LocalFrame frame(GeodeticPoint{45.0, 7.6, 300.0});
  const Flight f = MakeFlight(frame);
  const std::vector<ImagePrior> p = MakeImagePriors(f, frame, {}, {});
  ASSERT_EQ(p.size(), 4u);
  // 0.25 s: halfway between the fixes at 0.2 s and 0.3 s.
  ASSERT_TRUE(p[0].has_gnss);
  EXPECT_NEAR((p[0].antenna_in_world - Eigen::Vector3d(2.5, 0, 50)).norm(), 0.0, 1e-6);
  const Eigen::Vector3d sigma0 = Eigen::Vector3d(0.01, 0.02, 0.03) * 1.25;  // (1 + 2.5 * 0.1)
  EXPECT_NEAR(p[0].antenna_covariance(0, 0), sigma0.x() * sigma0.x(), 1e-12);
  EXPECT_NEAR(p[0].antenna_covariance(2, 2), sigma0.z() * sigma0.z(), 1e-12);
  EXPECT_EQ(p[0].antenna_covariance(0, 1), 0.0);
  EXPECT_EQ(p[0].fix, GnssFix::kRtkFixed);
  EXPECT_FALSE(p[0].has_pose);
  // 1.5 s: the nearest fixes are at 1.0 s and 2.0 s, 1 s apart (> 0.5 s): a gap.
  EXPECT_FALSE(p[1].has_gnss);
  // 2.0 s exactly on a fix.
  ASSERT_TRUE(p[2].has_gnss);
  EXPECT_NEAR((p[2].antenna_in_world - Eigen::Vector3d(20, 0, 50)).norm(), 0.0, 1e-6);
  // 2.95 s: between 2.9 s (RTK) and 3.0 s (single): the worse fix is reported.
  ASSERT_TRUE(p[3].has_gnss);
  EXPECT_EQ(p[3].fix, GnssFix::kSingle);
  EXPECT_NEAR((p[3].antenna_in_world - Eigen::Vector3d(29.5, 0, 50)).norm(), 0.0, 1e-6);

  // Without single fixes the 2.95 s frame falls back to 2.9 s and 3.1 s.
  GnssPriorOptions no_single;
  no_single.use_single = false;
  const std::vector<ImagePrior> q = MakeImagePriors(f, frame, {}, no_single);
  ASSERT_TRUE(q[3].has_gnss);
  EXPECT_EQ(q[3].fix, GnssFix::kRtkFixed);
  EXPECT_NEAR((q[3].antenna_in_world - Eigen::Vector3d(29.5, 0, 50)).norm(), 0.0, 1e-6);
  // A wider gap tolerance bridges the outage.
  GnssPriorOptions wide;
  wide.max_interpolation_gap_s = 1.5;
  EXPECT_TRUE(MakeImagePriors(f, frame, {}, wide)[1].has_gnss);
  // The floor applies to tiny sigmas.
  GnssPriorOptions floor;
  floor.min_sigma_m = 0.05;
  EXPECT_NEAR(MakeImagePriors(f, frame, {}, floor)[0].antenna_covariance(0, 0), 0.05 * 0.05, 1e-12);
}

TEST(MakeImagePriors, TakesTheFusedPosesAndChecksThem) {
  const LocalFrame frame(GeodeticPoint{45.0, 7.6, 300.0});
  const Flight f = MakeFlight(frame);
  std::vector<fusion::PoseWithCovariance> cams(4);
  for (size_t i = 0; i < 4; ++i) {
    cams[i].t_ns = f.cam.frames[i].t_ns;
    cams[i].world_from_x.translation = Eigen::Vector3d(i, 1, 2);
    cams[i].covariance *= 1e-4;
  }
  const std::vector<ImagePrior> p = MakeImagePriors(f, frame, cams, {});
  EXPECT_TRUE(p[2].has_pose);
  EXPECT_EQ(p[2].world_from_cam.translation, Eigen::Vector3d(2, 1, 2));
  EXPECT_DOUBLE_EQ(p[2].covariance(0, 0), 1e-4);

  cams[1].t_ns += 1;
  EXPECT_THROW(MakeImagePriors(f, frame, cams, {}), InputError);
  cams.pop_back();
  EXPECT_THROW(MakeImagePriors(f, frame, cams, {}), InputError);
  GnssPriorOptions bad;
  bad.sigma_scale = 0;
  EXPECT_THAT(bad.Validate(), ::testing::HasSubstr("sigma_scale"));
  EXPECT_THROW(MakeImagePriors(f, frame, {}, bad), OptionsError);
}

TEST(MakeReconstruction, OneImagePerFrameAtItsPrior) {
  const LocalFrame frame(GeodeticPoint{45.0, 7.6, 300.0});
  const Flight f = MakeFlight(frame);
  std::vector<ImagePrior> priors = MakeImagePriors(f, frame, {}, {});
  priors[0].has_pose = true;
  priors[0].world_from_cam = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 2, 3));
  std::vector<feature::FeatureSet> features(4);
  features[0].keypoints.resize(3);
  features[0].keypoints[2].x = 100.5f;
  features[0].keypoints[2].y = 7.25f;
  const Reconstruction rec = MakeReconstruction(f, features, priors);
  ASSERT_EQ(rec.NumImages(), 4u);
  EXPECT_EQ(rec.NumRegisteredImages(), 0u);
  EXPECT_EQ(rec.image(0).points2D.size(), 3u);
  EXPECT_EQ(rec.image(0).points2D[2].xy, Eigen::Vector2d(100.5, 7.25));
  EXPECT_EQ(rec.image(0).ProjectionCenter(), Eigen::Vector3d(1, 2, 3));
  EXPECT_TRUE(rec.image(1).flags & kFlagNoGnssPrior);
  EXPECT_TRUE(rec.image(1).flags & kFlagNoPosePrior);
  EXPECT_FALSE(rec.image(0).flags & kFlagNoPosePrior);
  EXPECT_EQ(rec.gnss_lever_arm_in_body(), Eigen::Vector3d(0.1, 0, 0.2));
  features[3].keypoints.resize(1);
  features[3].keypoints[0].x = std::nanf("");
  EXPECT_THROW(MakeReconstruction(f, features, priors), InputError);
  features.pop_back();
  EXPECT_THROW(MakeReconstruction(f, features, priors), InputError);
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
