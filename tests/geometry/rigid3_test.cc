#include "orthofuse/geometry/rigid3.h"

#include <gtest/gtest.h>

#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using testing::PoseNear;

TEST(Rigid3d, ComposeInverseAndMatrix) {
  const Rigid3d b_from_a(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized())),
                         Eigen::Vector3d(1, -2, 0.5));
  const Eigen::Vector3d p(0.2, 4, -1);
  EXPECT_LT((b_from_a.Inverse() * (b_from_a * p) - p).norm(), 1e-12);
  EXPECT_THAT(b_from_a * b_from_a.Inverse(), PoseNear(Rigid3d(), 1e-12, 1e-9));
  const Eigen::Vector4d ph = b_from_a.ToMatrix() * p.homogeneous();
  EXPECT_LT((ph.head<3>() - b_from_a * p).norm(), 1e-12);
  Rigid3d back;
  ASSERT_TRUE(Rigid3dFromMatrix(b_from_a.ToMatrix(), &back));
  EXPECT_THAT(back, PoseNear(b_from_a, 1e-12, 1e-9));
}

TEST(Rigid3d, RejectsNonRigidMatrices) {
  Rigid3d t;
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m(0, 0) = 1.1;  // scale
  EXPECT_FALSE(Rigid3dFromMatrix(m, &t));
  m = Eigen::Matrix4d::Identity();
  m(2, 2) = -1;  // reflection
  EXPECT_FALSE(Rigid3dFromMatrix(m, &t));
  m = Eigen::Matrix4d::Identity();
  m(3, 0) = 0.5;  // not homogeneous
  EXPECT_FALSE(Rigid3dFromMatrix(m, &t));
  m = Eigen::Matrix4d::Identity();
  m(1, 3) = NAN;
  EXPECT_FALSE(Rigid3dFromMatrix(m, &t));
}

TEST(Rigid3d, InterpolateHalfway) {
  const Rigid3d a;
  const Rigid3d b(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ())), Eigen::Vector3d(2, 0, 0));
  const Rigid3d m = Interpolate(a, b, 0.5);
  EXPECT_NEAR(m.translation.x(), 1.0, 1e-12);
  EXPECT_NEAR(RotationDistanceRad(a.rotation, m.rotation), 0.2, 1e-12);
}

}  // namespace
}  // namespace orthofuse
