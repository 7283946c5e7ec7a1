#include "orthofuse/sensor/camera.h"

#include <gtest/gtest.h>

#include <random>

namespace orthofuse {
namespace {

CameraModel SurveyCamera() {
  CameraModel c;
  c.width = 1920;
  c.height = 1080;
  c.fx = 1430;
  c.fy = 1431;
  c.cx = 962.5;
  c.cy = 538.0;
  c.k1 = -0.08;
  c.k2 = 0.02;
  c.p1 = 1e-4;
  c.p2 = -2e-4;
  return c;
}

TEST(CameraModel, ProjectsAKnownPoint) {
  const CameraModel c = SurveyCamera();
  Eigen::Vector2d px;
  // x = 0.2, y = -0.1: r2 = 0.05, radial = 1 - 0.08*0.05 + 0.02*0.0025 = 0.996050
  // xd = 0.2*0.99605 + 2*1e-4*0.2*(-0.1) + (-2e-4)*(0.05 + 0.08) = 0.1991800
  // yd = -0.1*0.99605 + 1e-4*(0.05 + 0.02) + 2*(-2e-4)*0.2*(-0.1) = -0.0995900
  ASSERT_TRUE(c.Project({0.2 * 50, -0.1 * 50, 50}, &px));
  EXPECT_NEAR(px.x(), 1430 * 0.1991800 + 962.5, 1e-6);
  EXPECT_NEAR(px.y(), 1431 * -0.0995900 + 538.0, 1e-6);
  EXPECT_FALSE(c.Project({1, 1, -5}, &px));
}

TEST(CameraModel, UnprojectInvertsProjectOverTheImage) {
  const CameraModel c = SurveyCamera();
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector2d px(u(rng) * c.width, u(rng) * c.height);
    const Eigen::Vector3d ray = c.Unproject(px);
    Eigen::Vector2d back;
    ASSERT_TRUE(c.Project(ray * 37.0, &back));
    EXPECT_LT((back - px).norm(), 1e-7) << px.transpose();
  }
  EXPECT_TRUE(c.Validate().empty());
  CameraModel bad = c;
  bad.fx = 0;
  EXPECT_FALSE(bad.Validate().empty());
}

}  // namespace
}  // namespace orthofuse
