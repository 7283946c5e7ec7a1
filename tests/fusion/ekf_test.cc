#include "orthofuse/fusion/ekf.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

namespace orthofuse {
namespace fusion {
namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

Matrix3d RandomMatrix(std::mt19937_64* rng, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  Matrix3d m;
  for (int i = 0; i < 9; ++i) m.data()[i] = u(*rng);
  return m;
}

Transition RandomTransition(std::mt19937_64* rng) {
  Transition t;
  t.theta_bg = RandomMatrix(rng, 0.1);
  t.p_theta = RandomMatrix(rng, 0.5);
  t.p_v = 0.37;
  t.p_bg = RandomMatrix(rng, 0.05);
  t.p_ba = RandomMatrix(rng, 0.2);
  t.v_theta = RandomMatrix(rng, 1.0);
  t.v_bg = RandomMatrix(rng, 0.1);
  t.v_ba = RandomMatrix(rng, 0.3);
  return t;
}

ErrorCovariance RandomCovariance(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  ErrorCovariance a;
  for (int i = 0; i < kErrorDim * kErrorDim; ++i) a.data()[i] = u(*rng);
  const ErrorCovariance p = a * a.transpose() + 0.1 * ErrorCovariance::Identity();
  return 0.5 * (p + p.transpose());
}

NavState SomeState() {
  NavState x;
  x.world_from_body = Quaterniond(Eigen::AngleAxisd(0.7, Vector3d(0.2, -0.3, 1).normalized()));
  x.p_in_world = {10, -4, 52};
  x.v_in_world = {6, 7.5, -0.4};
  x.gyro_bias_radps = {0.001, -0.002, 0.0005};
  x.accel_bias_mps2 = {0.05, 0.02, -0.03};
  return x;
}

TEST(TransitionTest, SparseOperationsMatchDenseAlgebra) {
  std::mt19937_64 rng(11);
  const Transition a = RandomTransition(&rng);
  const Transition b = RandomTransition(&rng);
  const ErrorCovariance da = a.Dense(), db = b.Dense();
  EXPECT_LT((a.After(b).Dense() - da * db).cwiseAbs().maxCoeff(), 1e-14);

  const ErrorCovariance p = RandomCovariance(&rng);
  ASSERT_EQ(p, p.transpose());
  ErrorCovariance q = p;
  a.PropagateCovariance(&q);
  EXPECT_LT((q - da * p * da.transpose()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(q, q.transpose());

  ErrorCovariance g = p;
  a.LeftMultiply(&g);
  EXPECT_LT((g - da * p).cwiseAbs().maxCoeff(), 1e-13);

  std::uniform_real_distribution<double> u(-1, 1);
  ErrorVector v;
  for (int i = 0; i < kErrorDim; ++i) v(i) = u(rng);
  EXPECT_LT((a.Apply(v) - da * v).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_LT((a.ApplyTransposed(v) - da.transpose() * v).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(StepNoiseTest, MatchesItsDenseForm) {
  const StepNoise q = StepNoise::FromDensities(2e-4, 3e-3, 1e-5, 2e-4, 0.005);
  EXPECT_DOUBLE_EQ(q.theta, 4e-8 * 0.005);
  EXPECT_DOUBLE_EQ(q.vv, 9e-6 * 0.005);
  EXPECT_DOUBLE_EQ(q.pv, 0.5 * 9e-6 * 0.005 * 0.005);
  EXPECT_DOUBLE_EQ(q.pp, 9e-6 * 0.005 * 0.005 * 0.005 / 3.0);
  ErrorCovariance dense = ErrorCovariance::Zero();
  q.AddTo(&dense);
  ErrorVector v = ErrorVector::LinSpaced(1, 15);
  EXPECT_LT((q.Apply(v) - dense * v).cwiseAbs().maxCoeff(), 1e-20);
}

TEST(SO3Test, ExpLogRoundTripAndSmallAngles) {
  for (const Vector3d& w : {Vector3d(0.3, -1.2, 2.0), Vector3d(1e-9, 2e-9, -1e-9), Vector3d(0, 0, 3.0)}) {
    EXPECT_LT((LogQuat(ExpQuat(w)) - w).norm(), 1e-12) << w.transpose();
    const Quaterniond ref(Eigen::AngleAxisd(w.norm(), w.norm() > 0 ? w.normalized() : Vector3d::UnitX()));
    EXPECT_LT(ref.angularDistance(ExpQuat(w)), 1e-12);
  }
  EXPECT_NEAR(WrapAngle(3 * M_PI / 2), -M_PI / 2, 1e-15);
  EXPECT_NEAR(WrapAngle(-M_PI), M_PI, 1e-15);
}

TEST(ErrorStateTest, InjectAndDifferenceAreInverse) {
  const NavState x = SomeState();
  ErrorVector dx;
  dx << 0.01, -0.02, 0.03, 1, 2, 3, -0.5, 0.4, 0.3, 1e-4, 2e-4, -3e-4, 0.01, 0.02, -0.01;
  NavState y = x;
  InjectError(dx, &y);
  EXPECT_LT((StateDifference(y, x) - dx).cwiseAbs().maxCoeff(), 1e-14);
  // Global (world-frame) perturbation: q_y = Exp(dtheta) q_x.
  EXPECT_LT((ExpQuat(dx.head<3>()) * x.world_from_body).angularDistance(y.world_from_body), 1e-14);
}

TEST(MechanisationTest, StationaryLevelImuStaysPut) {
  NavState x;
  x.p_in_world = {1, 2, 3};
  const Vector3d g(0, 0, -9.8);
  ImuSample a, b;
  a.accel_mps2 = b.accel_mps2 = {0, 0, 9.8};
  for (int i = 0; i < 2000; ++i) {  // 10 s at 200 Hz
    a.t_ns = i * 5000000LL;
    b.t_ns = a.t_ns + 5000000LL;
    PropagateImu(a, b, g, &x, nullptr);
  }
  EXPECT_LT((x.p_in_world - Vector3d(1, 2, 3)).norm(), 1e-12);
  EXPECT_LT(x.v_in_world.norm(), 1e-12);
  EXPECT_LT(x.world_from_body.angularDistance(Quaterniond::Identity()), 1e-15);
}

TEST(MechanisationTest, ConstantRateAndAccelerationIntegrateExactly) {
  // Constant body rate about z and a world-frame acceleration that is
  // constant: specific force f_b(t) = R(t)^T (a - g). Trapezoid + mean-rate
  // rotation are exact for the rotation; position errors stay far below a mm.
  const Vector3d w(0, 0, 0.5), acc_w(0.3, -0.2, 0.1), g(0, 0, -9.81);
  NavState x;
  const double dt = 0.005;
  for (int i = 0; i < 2000; ++i) {
    ImuSample a, b;
    a.t_ns = static_cast<int64_t>(i) * 5000000LL;
    b.t_ns = a.t_ns + 5000000LL;
    const Quaterniond ra = ExpQuat(w * (i * dt)), rb = ExpQuat(w * ((i + 1) * dt));
    a.gyro_radps = b.gyro_radps = w;
    a.accel_mps2 = ra.conjugate() * (acc_w - g);
    b.accel_mps2 = rb.conjugate() * (acc_w - g);
    PropagateImu(a, b, g, &x, nullptr);
  }
  const double t = 10.0;
  EXPECT_LT(x.world_from_body.angularDistance(ExpQuat(w * t)), 1e-12);
  EXPECT_LT((x.v_in_world - acc_w * t).norm(), 1e-9);
  EXPECT_LT((x.p_in_world - 0.5 * acc_w * t * t).norm(), 1e-8);
}

TEST(MechanisationTest, TransitionMatchesFiniteDifferences) {
  const NavState x0 = SomeState();
  ImuSample a, b;
  a.t_ns = 0;
  b.t_ns = 5000000;
  a.gyro_radps = {0.3, -0.2, 0.6};
  b.gyro_radps = {0.32, -0.18, 0.55};
  a.accel_mps2 = {0.5, -0.3, 9.9};
  b.accel_mps2 = {0.6, -0.25, 9.7};
  const Vector3d g(0, 0, -9.81);
  NavState x1 = x0;
  Transition phi;
  PropagateImu(a, b, g, &x1, &phi);
  const ErrorCovariance dense = phi.Dense();
  const double eps = 1e-6;
  for (int i = 0; i < kErrorDim; ++i) {
    ErrorVector d = ErrorVector::Zero();
    d(i) = eps;
    NavState xp = x0, xm = x0;
    InjectError(d, &xp);
    InjectError(-d, &xm);
    PropagateImu(a, b, g, &xp, nullptr);
    PropagateImu(a, b, g, &xm, nullptr);
    const ErrorVector col = (StateDifference(xp, x1) - StateDifference(xm, x1)) / (2 * eps);
    // The analytic transition is evaluated at the interval midpoint; the
    // trapezoid differs from it by O(|w| dt) relative = ~0.3 %.
    EXPECT_LT((col - dense.col(i)).norm(), 2e-3 * std::max(1.0, dense.col(i).norm())) << "column " << i;
  }
}

TEST(MeasurementTest, AntennaAndYawJacobiansMatchFiniteDifferences) {
  const NavState x = SomeState();
  const Vector3d lever(0.1, -0.05, 0.3), w(0.2, 0.1, -0.4);
  const double dt = 0.002;
  Eigen::Matrix<double, 3, kErrorDim> h;
  const Vector3d z = PredictAntenna(x, lever, w, dt, &h);
  EXPECT_LT((z - (x.p_in_world + dt * x.v_in_world + x.world_from_body * ExpQuat(w * dt) * lever)).norm(),
            1e-12);
  double yaw;
  Eigen::Matrix<double, 1, kErrorDim> hy;
  ASSERT_TRUE(PredictYaw(x, w, dt, &yaw, &hy));
  const double eps = 1e-7;
  for (int i = 0; i < 9; ++i) {
    ErrorVector d = ErrorVector::Zero();
    d(i) = eps;
    NavState xp = x, xm = x;
    InjectError(d, &xp);
    InjectError(-d, &xm);
    const Vector3d col =
        (PredictAntenna(xp, lever, w, dt, nullptr) - PredictAntenna(xm, lever, w, dt, nullptr)) / (2 * eps);
    EXPECT_LT((col - h.col(i)).norm(), 1e-7) << i;
    double yp, ym;
    ASSERT_TRUE(PredictYaw(xp, w, dt, &yp, nullptr));
    ASSERT_TRUE(PredictYaw(xm, w, dt, &ym, nullptr));
    EXPECT_NEAR(WrapAngle(yp - ym) / (2 * eps), hy(0, i), 1e-7) << i;
  }
  // Yaw of the body x axis: the test state's x axis is along its yaw.
  const Vector3d ax = (x.world_from_body * ExpQuat(w * dt)) * Vector3d::UnitX();
  EXPECT_NEAR(yaw, std::atan2(ax.y(), ax.x()), 1e-15);
}

TEST(KalmanUpdateTest, ScalarPositionUpdateHasClosedForm) {
  ErrorCovariance p = 4.0 * ErrorCovariance::Identity();
  Eigen::Matrix<double, 1, kErrorDim> h = Eigen::Matrix<double, 1, kErrorDim>::Zero();
  h(0, kPos) = 1;
  const Eigen::Matrix<double, 1, 1> y(2.0), r(1.0);
  ErrorVector dx;
  double nis;
  ASSERT_TRUE(KalmanUpdate<1>(y, h, r, 0.0, &p, &dx, &nis));
  EXPECT_DOUBLE_EQ(nis, 4.0 / 5.0);               // y^2 / (P + R)
  EXPECT_NEAR(dx(kPos), 2.0 * 4.0 / 5.0, 1e-15);  // K y
  EXPECT_NEAR(p(kPos, kPos), 4.0 * 1.0 / 5.0, 1e-14);
  EXPECT_NEAR(p(kPos + 1, kPos + 1), 4.0, 1e-15);
  EXPECT_EQ(dx.norm(), std::abs(dx(kPos)));

  // A gated update leaves the covariance untouched and reports its NIS.
  const ErrorCovariance before = p;
  const Eigen::Matrix<double, 1, 1> outlier(20.0);
  EXPECT_FALSE(KalmanUpdate<1>(outlier, h, r, 10.83, &p, &dx, &nis));
  EXPECT_NEAR(nis, 400.0 / (0.8 + 1.0), 1e-9);
  EXPECT_EQ(p, before);
}

TEST(GravityTest, NormalGravityMatchesWgs84) {
  EXPECT_NEAR(NormalGravity(0, 0), 9.7803253359, 1e-10);
  EXPECT_NEAR(NormalGravity(90, 0), 9.8321849378, 1e-9);
  EXPECT_NEAR(NormalGravity(45, 0), 9.8061977694, 1e-9);
  // Free-air gradient ~3.086e-6 s^-2 per metre.
  EXPECT_NEAR(NormalGravity(45, 0) - NormalGravity(45, 1000), 3.086e-3, 2e-5);
}

}  // namespace
}  // namespace fusion
}  // namespace orthofuse
