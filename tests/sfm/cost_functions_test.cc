#include "orthofuse/sfm/cost_functions.h"

#include <ceres/gradient_checker.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <memory>
#include <random>
#include <vector>

#include "orthofuse/geometry/rigid3.h"

namespace orthofuse {
namespace sfm {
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

Eigen::Quaterniond RandomRotation(std::mt19937_64* rng) {
  std::normal_distribution<double> n(0, 1);
  return Eigen::Quaterniond(n(*rng), n(*rng), n(*rng), n(*rng)).normalized();
}

// A camera looking down at a point 30-60 m below, at a random heading.
struct Geometry {
  Rigid3d cam_from_world;
  Eigen::Vector3d point;
};
Geometry RandomGeometry(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  Geometry s;
  const Eigen::Quaterniond nadir(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  const Eigen::Quaterniond yaw(Eigen::AngleAxisd(M_PI * u(*rng), Eigen::Vector3d::UnitZ()));
  const Eigen::Quaterniond tilt(
      Eigen::AngleAxisd(0.05 * u(*rng), Eigen::Vector3d(u(*rng), u(*rng), 0).normalized()));
  const Eigen::Vector3d center(100 * u(*rng), 100 * u(*rng), 60 + 5 * u(*rng));
  const Rigid3d world_from_cam((yaw * tilt * nadir).normalized(), center);
  s.cam_from_world = world_from_cam.Inverse();
  // A point inside the field of view.
  const Eigen::Vector3d ray(0.6 * u(*rng), 0.35 * u(*rng), 1.0);
  s.point = world_from_cam * (ray * (45 + 10 * u(*rng)));
  return s;
}

// Runs ceres::GradientChecker; quaternion blocks on EigenQuaternionManifold.
void ExpectGradientsMatch(const ceres::CostFunction& cost, const std::vector<double*>& blocks,
                          const std::vector<bool>& is_quaternion, double precision = 1e-6) {
  ceres::EigenQuaternionManifold quaternion;
  std::vector<const ceres::Manifold*> manifolds;
  for (bool q : is_quaternion) manifolds.push_back(q ? &quaternion : nullptr);
  ceres::NumericDiffOptions numeric;
  // The checker differentiates in the ambient space (Ridders); its default
  // first step (1e-2 relative) moves a quaternion too far off the unit
  // sphere for the extrapolation, so start smaller.
  numeric.ridders_relative_initial_step_size = 1e-4;
  ceres::GradientChecker checker(&cost, &manifolds, numeric);
  ceres::GradientChecker::ProbeResults results;
  EXPECT_TRUE(checker.Probe(blocks.data(), precision, &results)) << results.error_log;
}

TEST(ReprojectionErrorCostFunctor, ExactValue) {
  const CameraModel cam = SurveyCamera();
  ReprojectionErrorCostFunctor f(cam, Eigen::Vector2d(1247.0, 396.0), 0.5);
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d t(0, 0, 0), X(10, -5, 50);  // x = 0.2, y = -0.1
  double r[2];
  ASSERT_TRUE(f(q.coeffs().data(), t.data(), X.data(), r));
  // u = 1430 * 0.1991800 + 962.5 = 1247.32740, v = 1431 * -0.0995900 + 538 = 395.486710
  // (the distorted coordinates of camera_test's known point).
  EXPECT_NEAR(r[0], (1247.32740 - 1247.0) / 0.5, 1e-9);
  EXPECT_NEAR(r[1], (395.486710 - 396.0) / 0.5, 1e-9);
}

TEST(ReprojectionErrorCostFunctor, EqualsTheCameraModelAndGradientsCheck) {
  const CameraModel cam = SurveyCamera();
  std::mt19937_64 rng(11);
  for (int i = 0; i < 20; ++i) {
    Geometry s = RandomGeometry(&rng);
    Eigen::Vector2d px;
    ASSERT_TRUE(cam.Project(s.cam_from_world * s.point, &px));
    const Eigen::Vector2d observed = px + Eigen::Vector2d(0.7, -1.3);
    ReprojectionErrorCostFunctor f(cam, observed, 2.0);
    double r[2];
    f(s.cam_from_world.rotation.coeffs().data(), s.cam_from_world.translation.data(), s.point.data(), r);
    EXPECT_NEAR(r[0], -0.7 / 2.0, 1e-7);
    EXPECT_NEAR(r[1], 1.3 / 2.0, 1e-7);
    std::unique_ptr<ceres::CostFunction> cost(ReprojectionErrorCostFunctor::Create(cam, observed, 2.0));
    ExpectGradientsMatch(
        *cost,
        {s.cam_from_world.rotation.coeffs().data(), s.cam_from_world.translation.data(), s.point.data()},
        {true, false, false});
  }
}

// The analytic cost function used by BA equals the auto-differentiated
// functor in value and Jacobians, and passes the gradient checker.
TEST(ReprojectionErrorCostFunction, MatchesTheAutodiffFunctor) {
  const CameraModel cam = SurveyCamera();
  std::mt19937_64 rng(12);
  for (int i = 0; i < 50; ++i) {
    Geometry s = RandomGeometry(&rng);
    const Eigen::Vector2d observed(900 + i, 500 - i);
    std::unique_ptr<ceres::CostFunction> analytic(ReprojectionErrorCostFunction::Create(cam, observed, 0.8));
    std::unique_ptr<ceres::CostFunction> autodiff(ReprojectionErrorCostFunctor::Create(cam, observed, 0.8));
    const double* params[3] = {s.cam_from_world.rotation.coeffs().data(), s.cam_from_world.translation.data(),
                               s.point.data()};
    double ra[2], rb[2], Ja[3][12], Jb[3][12];
    double* ja[3] = {Ja[0], Ja[1], Ja[2]};
    double* jb[3] = {Jb[0], Jb[1], Jb[2]};
    ASSERT_TRUE(analytic->Evaluate(params, ra, ja));
    ASSERT_TRUE(autodiff->Evaluate(params, rb, jb));
    EXPECT_NEAR(ra[0], rb[0], 1e-9);
    EXPECT_NEAR(ra[1], rb[1], 1e-9);
    const int sizes[3] = {8, 6, 6};
    for (int b = 0; b < 3; ++b) {
      for (int k = 0; k < sizes[b]; ++k)
        EXPECT_NEAR(Ja[b][k], Jb[b][k], 1e-7 * (1 + std::abs(Jb[b][k]))) << b << " " << k;
    }
    ExpectGradientsMatch(
        *analytic,
        {s.cam_from_world.rotation.coeffs().data(), s.cam_from_world.translation.data(), s.point.data()},
        {true, false, false});
    // Jacobians may be requested for some blocks only.
    double* partial[3] = {nullptr, nullptr, Ja[2]};
    ASSERT_TRUE(analytic->Evaluate(params, ra, partial));
    for (int k = 0; k < 6; ++k) EXPECT_NEAR(Ja[2][k], Jb[2][k], 1e-7 * (1 + std::abs(Jb[2][k])));
  }
}

// The pose-block version (what BA adds) equals the three-block one: the same
// residual, its 2 x 7 pose Jacobian the quaternion and translation
// Jacobians side by side; and it passes the gradient checker.
TEST(PoseReprojectionErrorCostFunction, EqualsTheThreeBlockCostFunction) {
  const CameraModel cam = SurveyCamera();
  std::mt19937_64 rng(13);
  for (int i = 0; i < 20; ++i) {
    Geometry s = RandomGeometry(&rng);
    const Eigen::Vector2d observed(800 + 3 * i, 450 + i);
    const PinholeOpenCv pinhole = PinholeOpenCv::Of(cam);
    const PoseReprojectionErrorCostFunction pose_cost(pinhole, observed, 0.7);
    const ReprojectionErrorCostFunction three(cam, observed, 0.7);
    double pose[7];
    std::copy(s.cam_from_world.rotation.coeffs().data(), s.cam_from_world.rotation.coeffs().data() + 4, pose);
    std::copy(s.cam_from_world.translation.data(), s.cam_from_world.translation.data() + 3, pose + 4);
    const double* p2[2] = {pose, s.point.data()};
    const double* p3[3] = {pose, pose + 4, s.point.data()};
    double ra[2], rb[2], J_pose[14], J_point_a[6], J_q[8], J_t[6], J_point_b[6];
    double* ja[2] = {J_pose, J_point_a};
    double* jb[3] = {J_q, J_t, J_point_b};
    ASSERT_TRUE(pose_cost.Evaluate(p2, ra, ja));
    ASSERT_TRUE(three.Evaluate(p3, rb, jb));
    EXPECT_EQ(ra[0], rb[0]);
    EXPECT_EQ(ra[1], rb[1]);
    for (int r = 0; r < 2; ++r) {
      for (int k = 0; k < 4; ++k) EXPECT_EQ(J_pose[7 * r + k], J_q[4 * r + k]) << r << " " << k;
      for (int k = 0; k < 3; ++k) EXPECT_EQ(J_pose[7 * r + 4 + k], J_t[3 * r + k]) << r << " " << k;
      for (int k = 0; k < 3; ++k) EXPECT_EQ(J_point_a[3 * r + k], J_point_b[3 * r + k]);
    }
    // Residuals only, and the point Jacobian alone.
    double rc[2];
    ASSERT_TRUE(pose_cost.Evaluate(p2, rc, nullptr));
    EXPECT_EQ(rc[0], ra[0]);
    EXPECT_EQ(rc[1], ra[1]);
    double J_point_c[6];
    double* partial[2] = {nullptr, J_point_c};
    ASSERT_TRUE(pose_cost.Evaluate(p2, rc, partial));
    for (int k = 0; k < 6; ++k) EXPECT_EQ(J_point_c[k], J_point_b[k]);
    ceres::ProductManifold<ceres::EigenQuaternionManifold, ceres::EuclideanManifold<3>> pose_manifold;
    std::vector<const ceres::Manifold*> manifolds = {&pose_manifold, nullptr};
    ceres::NumericDiffOptions numeric;
    numeric.ridders_relative_initial_step_size = 1e-4;  // as ExpectGradientsMatch
    ceres::GradientChecker checker(&pose_cost, &manifolds, numeric);
    ceres::GradientChecker::ProbeResults results;
    EXPECT_TRUE(checker.Probe(p2, 1e-6, &results)) << results.error_log;
  }
}

TEST(ReprojectionErrorWithIntrinsicsCostFunctor, ExactValueAndGradients) {
  const CameraModel cam = SurveyCamera();
  double intrinsics[kNumIntrinsics];
  IntrinsicsToParams(cam, intrinsics);
  EXPECT_DOUBLE_EQ(intrinsics[0], 1430);
  EXPECT_DOUBLE_EQ(intrinsics[1], 1431.0 / 1430.0);
  CameraModel back;
  ParamsToIntrinsics(intrinsics, &back);
  EXPECT_DOUBLE_EQ(back.fy, 1431);
  EXPECT_DOUBLE_EQ(back.p2, -2e-4);

  ReprojectionErrorWithIntrinsicsCostFunctor f(Eigen::Vector2d(1247.0, 396.0), 0.5);
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d t(0, 0, 0), X(10, -5, 50);
  double r[2];
  ASSERT_TRUE(f(q.coeffs().data(), t.data(), X.data(), intrinsics, r));
  EXPECT_NEAR(r[0], (1247.32740 - 1247.0) / 0.5, 1e-9);
  EXPECT_NEAR(r[1], (395.486710 - 396.0) / 0.5, 1e-9);

  std::mt19937_64 rng(13);
  for (int i = 0; i < 10; ++i) {
    Geometry s = RandomGeometry(&rng);
    std::unique_ptr<ceres::CostFunction> cost(
        ReprojectionErrorWithIntrinsicsCostFunctor::Create(Eigen::Vector2d(960, 540), 1.0));
    ExpectGradientsMatch(*cost,
                         {s.cam_from_world.rotation.coeffs().data(), s.cam_from_world.translation.data(),
                          s.point.data(), intrinsics},
                         {true, false, false, false});
  }
}

TEST(GnssPositionPriorCostFunctor, ExactValue) {
  // Camera at C, rotated 90 deg about world z; the antenna 0.1, 0.2, 0.3 m
  // from the camera in the camera frame: antenna = C + R_wc * lever.
  const Eigen::Quaterniond R_wc(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  const Eigen::Vector3d C(10, 20, 30), lever(0.1, 0.2, 0.3);
  const Rigid3d cam_from_world = Rigid3d(R_wc, C).Inverse();
  const Eigen::Vector3d antenna = C + R_wc * lever;  // (10 - 0.2, 20 + 0.1, 30.3)
  EXPECT_NEAR(antenna.x(), 9.8, 1e-12);
  EXPECT_NEAR(antenna.y(), 20.1, 1e-12);
  const Eigen::Vector3d measured = antenna + Eigen::Vector3d(0.01, -0.02, 0.03);
  const Eigen::Matrix3d cov = Eigen::Vector3d(0.01 * 0.01, 0.02 * 0.02, 0.03 * 0.03).asDiagonal();
  GnssPositionPriorCostFunctor f(lever, measured, cov);
  double r[3];
  ASSERT_TRUE(f(cam_from_world.rotation.coeffs().data(), cam_from_world.translation.data(), r));
  EXPECT_NEAR(r[0], -1.0, 1e-9);
  EXPECT_NEAR(r[1], 1.0, 1e-9);
  EXPECT_NEAR(r[2], -1.0, 1e-9);

  // A full covariance: |r|^2 is the Mahalanobis distance e' Sigma^-1 e.
  Eigen::Matrix3d full;
  full << 4e-4, 1e-4, -5e-5, 1e-4, 9e-4, 2e-4, -5e-5, 2e-4, 2.5e-3;
  GnssPositionPriorCostFunctor g(lever, measured, full);
  ASSERT_TRUE(g(cam_from_world.rotation.coeffs().data(), cam_from_world.translation.data(), r));
  const Eigen::Vector3d e = antenna - measured;
  EXPECT_NEAR(Eigen::Map<Eigen::Vector3d>(r).squaredNorm(), e.dot(full.inverse() * e), 1e-9);
  const Eigen::Matrix3d U = SqrtInformation<3>(full);
  EXPECT_NEAR((U.transpose() * U - full.inverse()).norm(), 0.0, 1e-6);
  EXPECT_NEAR(U(1, 0), 0.0, 0.0);  // upper triangular
}

TEST(GnssPositionPriorCostFunctor, Gradients) {
  std::mt19937_64 rng(14);
  Eigen::Matrix3d cov;
  cov << 4e-4, 1e-4, -5e-5, 1e-4, 9e-4, 2e-4, -5e-5, 2e-4, 2.5e-3;
  for (int i = 0; i < 10; ++i) {
    Geometry s = RandomGeometry(&rng);
    std::unique_ptr<ceres::CostFunction> cost(
        GnssPositionPriorCostFunctor::Create(Eigen::Vector3d(0.1, -0.05, 0.2), s.point, cov));
    ExpectGradientsMatch(*cost,
                         {s.cam_from_world.rotation.coeffs().data(), s.cam_from_world.translation.data()},
                         {true, false});
  }
}

TEST(AttitudePriorCostFunctor, ExactValue) {
  std::mt19937_64 rng(15);
  const Eigen::Quaterniond prior = RandomRotation(&rng);
  // The estimate is the prior perturbed on the left by dtheta (world frame).
  const Eigen::Vector3d dtheta(0.01, -0.02, 0.005);
  const Eigen::Quaterniond world_from_cam =
      Eigen::Quaterniond(Eigen::AngleAxisd(dtheta.norm(), dtheta.normalized())) * prior;
  const Eigen::Quaterniond cam_from_world = world_from_cam.conjugate();
  const Eigen::Vector3d sigma(0.001, 0.002, 0.004);
  AttitudePriorCostFunctor f(prior, sigma.array().square().matrix().asDiagonal());
  double r[3];
  ASSERT_TRUE(f(cam_from_world.coeffs().data(), r));
  EXPECT_NEAR(r[0], 10.0, 1e-7);
  EXPECT_NEAR(r[1], -10.0, 1e-7);
  EXPECT_NEAR(r[2], 1.25, 1e-7);
  // At the prior the residual is zero.
  const Eigen::Quaterniond at_prior = prior.conjugate();
  ASSERT_TRUE(f(at_prior.coeffs().data(), r));
  EXPECT_NEAR(Eigen::Map<Eigen::Vector3d>(r).norm(), 0.0, 1e-9);
}

TEST(AttitudePriorCostFunctor, Gradients) {
  std::mt19937_64 rng(16);
  Eigen::Matrix3d cov;
  cov << 1e-6, 2e-7, 0, 2e-7, 2e-6, -1e-7, 0, -1e-7, 1e-5;
  for (int i = 0; i < 10; ++i) {
    const Eigen::Quaterniond prior = RandomRotation(&rng);
    Eigen::Quaterniond estimate =
        (Eigen::Quaterniond(Eigen::AngleAxisd(0.03, Eigen::Vector3d(1, 2, 3).normalized())) * prior)
            .conjugate();
    std::unique_ptr<ceres::CostFunction> cost(AttitudePriorCostFunctor::Create(prior, cov));
    ExpectGradientsMatch(*cost, {estimate.coeffs().data()}, {true});
  }
}

TEST(HeightAboveTerrainCostFunctor, ExactValueAndGradients) {
  // Terrain plane through h0 = 5 at (10.5, 19) with gradient (0.1, -0.2):
  // at (10, 20) it is 5 - 0.05 - 0.2 = 4.75; the point is 0.55 m above.
  HeightAboveTerrainCostFunctor f(Eigen::Vector2d(10.5, 19), 5.0, Eigen::Vector2d(0.1, -0.2), 0.1);
  Eigen::Vector3d X(10, 20, 5.3);
  double r[1];
  ASSERT_TRUE(f(X.data(), r));
  EXPECT_NEAR(r[0], 5.5, 1e-9);
  std::unique_ptr<ceres::CostFunction> cost(
      HeightAboveTerrainCostFunctor::Create(Eigen::Vector2d(10.5, 19), 5.0, Eigen::Vector2d(0.1, -0.2), 0.1));
  ExpectGradientsMatch(*cost, {X.data()}, {false});
  // The Jacobian is the plane's normal over sigma.
  const double* params[1] = {X.data()};
  double J[3];
  double* jac[1] = {J};
  cost->Evaluate(params, r, jac);
  EXPECT_NEAR(J[0], -1.0, 1e-9);
  EXPECT_NEAR(J[1], 2.0, 1e-9);
  EXPECT_NEAR(J[2], 10.0, 1e-9);
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
