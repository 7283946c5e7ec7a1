#include "orthofuse/fusion/ekf.h"

#include <Eigen/Cholesky>
#include <cmath>
#include <limits>

namespace orthofuse {
namespace fusion {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

Matrix3d Skew(const Vector3d& w) {
  Matrix3d s;
  s << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return s;
}

Quaterniond ExpQuat(const Vector3d& v) {
  const double theta2 = v.squaredNorm();
  if (theta2 < 1e-16) {
    // Second-order series; exact to double precision at this size.
    return Quaterniond(1.0 - theta2 / 8.0, 0.5 * v.x(), 0.5 * v.y(), 0.5 * v.z()).normalized();
  }
  const double theta = std::sqrt(theta2);
  const double s = std::sin(0.5 * theta) / theta;
  return Quaterniond(std::cos(0.5 * theta), s * v.x(), s * v.y(), s * v.z());
}

Vector3d LogQuat(const Quaterniond& q_in) {
  Quaterniond q = q_in;
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const double n = q.vec().norm();
  if (n < 1e-12) return 2.0 * q.vec() / q.w();
  return (2.0 * std::atan2(n, q.w()) / n) * q.vec();
}

void InjectError(const ErrorVector& dx, NavState* x) {
  x->world_from_body = (ExpQuat(dx.segment<3>(kTheta)) * x->world_from_body).normalized();
  x->p_in_world += dx.segment<3>(kPos);
  x->v_in_world += dx.segment<3>(kVel);
  x->gyro_bias_radps += dx.segment<3>(kGyroBias);
  x->accel_bias_mps2 += dx.segment<3>(kAccelBias);
}

ErrorVector StateDifference(const NavState& a, const NavState& b) {
  ErrorVector d;
  d.segment<3>(kTheta) = LogQuat(a.world_from_body * b.world_from_body.conjugate());
  d.segment<3>(kPos) = a.p_in_world - b.p_in_world;
  d.segment<3>(kVel) = a.v_in_world - b.v_in_world;
  d.segment<3>(kGyroBias) = a.gyro_bias_radps - b.gyro_bias_radps;
  d.segment<3>(kAccelBias) = a.accel_bias_mps2 - b.accel_bias_mps2;
  return d;
}

// ---------------------------------------------------------------- Transition

Transition Transition::After(const Transition& e) const {
  // this = A (later), e = B (earlier); C = A * B, block formulas from the
  // sparsity pattern in the header.
  Transition c;
  c.theta_bg = e.theta_bg + theta_bg;
  c.p_theta = p_theta + e.p_theta + p_v * e.v_theta;
  c.p_v = e.p_v + p_v;
  c.p_bg = p_theta * e.theta_bg + e.p_bg + p_v * e.v_bg + p_bg;
  c.p_ba = e.p_ba + p_v * e.v_ba + p_ba;
  c.v_theta = v_theta + e.v_theta;
  c.v_bg = v_theta * e.theta_bg + e.v_bg + v_bg;
  c.v_ba = e.v_ba + v_ba;
  return c;
}

ErrorVector Transition::Apply(const ErrorVector& dx) const {
  const auto th = dx.segment<3>(kTheta);
  const auto bg = dx.segment<3>(kGyroBias);
  const auto ba = dx.segment<3>(kAccelBias);
  ErrorVector y = dx;
  y.segment<3>(kTheta) += theta_bg * bg;
  y.segment<3>(kPos) += p_theta * th + p_v * dx.segment<3>(kVel) + p_bg * bg + p_ba * ba;
  y.segment<3>(kVel) += v_theta * th + v_bg * bg + v_ba * ba;
  return y;
}

ErrorVector Transition::ApplyTransposed(const ErrorVector& dx) const {
  const auto th = dx.segment<3>(kTheta);
  const auto p = dx.segment<3>(kPos);
  const auto v = dx.segment<3>(kVel);
  ErrorVector y = dx;
  y.segment<3>(kTheta) += p_theta.transpose() * p + v_theta.transpose() * v;
  y.segment<3>(kVel) += p_v * p;
  y.segment<3>(kGyroBias) += theta_bg.transpose() * th + p_bg.transpose() * p + v_bg.transpose() * v;
  y.segment<3>(kAccelBias) += p_ba.transpose() * p + v_ba.transpose() * v;
  return y;
}

void Transition::LeftMultiply(ErrorCovariance* a_ptr) const {
  ErrorCovariance& a = *a_ptr;
  // Rows of the bias blocks are unchanged; rows dtheta, dp, dv mix.
  const Eigen::Matrix<double, 3, kErrorDim> rt = a.middleRows<3>(kTheta);
  const Eigen::Matrix<double, 3, kErrorDim> rv = a.middleRows<3>(kVel);
  const auto rg = a.middleRows<3>(kGyroBias);
  const auto ra = a.middleRows<3>(kAccelBias);
  a.middleRows<3>(kTheta).noalias() += theta_bg.lazyProduct(rg);
  a.middleRows<3>(kPos).noalias() +=
      p_theta.lazyProduct(rt) + p_v * rv + p_bg.lazyProduct(rg) + p_ba.lazyProduct(ra);
  a.middleRows<3>(kVel).noalias() += v_theta.lazyProduct(rt) + v_bg.lazyProduct(rg) + v_ba.lazyProduct(ra);
}

void Transition::PropagateCovariance(ErrorCovariance* p_ptr) const {
  ErrorCovariance& p = *p_ptr;
  // Work on contiguous 3x3 blocks (block index 0..4 = dtheta, dp, dv, db_g,
  // db_a): the strided 3x15 views of the 15x15 matrix cost ~4x more.
  Matrix3d b[5][5];
  for (int j = 0; j < 5; ++j) {
    for (int i = 0; i < 5; ++i) b[i][j] = p.block<3, 3>(3 * i, 3 * j);
  }
  // M = Phi P, rows dtheta, dp, dv (bias rows are those of P).
  Matrix3d m[3][5];
  for (int j = 0; j < 5; ++j) {
    m[0][j] = b[0][j];
    m[0][j].noalias() += theta_bg * b[3][j];
    m[1][j] = b[1][j] + p_v * b[2][j];
    m[1][j].noalias() += p_theta * b[0][j];
    m[1][j].noalias() += p_bg * b[3][j];
    m[1][j].noalias() += p_ba * b[4][j];
    m[2][j] = b[2][j];
    m[2][j].noalias() += v_theta * b[0][j];
    m[2][j].noalias() += v_bg * b[3][j];
    m[2][j].noalias() += v_ba * b[4][j];
  }
  // P' = M Phi^T: the upper blocks of the first nine rows/columns, the
  // cross blocks with the biases are M's bias columns.
  for (int i = 0; i < 3; ++i) {
    const Matrix3d& mt = m[i][0];
    const Matrix3d& mg = m[i][3];
    const Matrix3d& ma = m[i][4];
    if (i == 0) {
      Matrix3d out = mt;
      out.noalias() += mg * theta_bg.transpose();
      p.block<3, 3>(0, 0) = 0.5 * (out + out.transpose());
    }
    if (i <= 1) {
      Matrix3d out = m[i][1] + p_v * m[i][2];
      out.noalias() += mt * p_theta.transpose();
      out.noalias() += mg * p_bg.transpose();
      out.noalias() += ma * p_ba.transpose();
      if (i == 1) {
        p.block<3, 3>(3, 3) = 0.5 * (out + out.transpose());
      } else {
        p.block<3, 3>(0, 3) = out;
        p.block<3, 3>(3, 0) = out.transpose();
      }
    }
    Matrix3d out = m[i][2];
    out.noalias() += mt * v_theta.transpose();
    out.noalias() += mg * v_bg.transpose();
    out.noalias() += ma * v_ba.transpose();
    if (i == 2) {
      p.block<3, 3>(6, 6) = 0.5 * (out + out.transpose());
    } else {
      p.block<3, 3>(3 * i, 6) = out;
      p.block<3, 3>(6, 3 * i) = out.transpose();
    }
    for (int j = 3; j < 5; ++j) {
      p.block<3, 3>(3 * i, 3 * j) = m[i][j];
      p.block<3, 3>(3 * j, 3 * i) = m[i][j].transpose();
    }
  }
}

ErrorCovariance Transition::Dense() const {
  ErrorCovariance f = ErrorCovariance::Identity();
  f.block<3, 3>(kTheta, kGyroBias) = theta_bg;
  f.block<3, 3>(kPos, kTheta) = p_theta;
  f.block<3, 3>(kPos, kVel) = p_v * Matrix3d::Identity();
  f.block<3, 3>(kPos, kGyroBias) = p_bg;
  f.block<3, 3>(kPos, kAccelBias) = p_ba;
  f.block<3, 3>(kVel, kTheta) = v_theta;
  f.block<3, 3>(kVel, kGyroBias) = v_bg;
  f.block<3, 3>(kVel, kAccelBias) = v_ba;
  return f;
}

// ---------------------------------------------------------------- StepNoise

StepNoise StepNoise::FromDensities(double gyro, double accel, double gyro_rw, double accel_rw, double dt) {
  StepNoise q;
  const double a2 = accel * accel;
  q.theta = gyro * gyro * dt;
  q.vv = a2 * dt;
  q.pv = 0.5 * a2 * dt * dt;
  q.pp = a2 * dt * dt * dt / 3.0;
  q.bg = gyro_rw * gyro_rw * dt;
  q.ba = accel_rw * accel_rw * dt;
  return q;
}

void StepNoise::AddTo(ErrorCovariance* p_ptr) const {
  ErrorCovariance& p = *p_ptr;
  for (int i = 0; i < 3; ++i) {
    p(kTheta + i, kTheta + i) += theta;
    p(kPos + i, kPos + i) += pp;
    p(kPos + i, kVel + i) += pv;
    p(kVel + i, kPos + i) += pv;
    p(kVel + i, kVel + i) += vv;
    p(kGyroBias + i, kGyroBias + i) += bg;
    p(kAccelBias + i, kAccelBias + i) += ba;
  }
}

ErrorVector StepNoise::Apply(const ErrorVector& dx) const {
  ErrorVector y;
  y.segment<3>(kTheta) = theta * dx.segment<3>(kTheta);
  y.segment<3>(kPos) = pp * dx.segment<3>(kPos) + pv * dx.segment<3>(kVel);
  y.segment<3>(kVel) = pv * dx.segment<3>(kPos) + vv * dx.segment<3>(kVel);
  y.segment<3>(kGyroBias) = bg * dx.segment<3>(kGyroBias);
  y.segment<3>(kAccelBias) = ba * dx.segment<3>(kAccelBias);
  return y;
}

// ---------------------------------------------------------------- Mechanisation

namespace {

// The transition with r0 = x.world_from_body as a matrix. The attitude at
// the interval midpoint is taken to first order, r0 (I + [w]x dt / 2): it
// only enters the Jacobian, where the O((|w| dt)^2) difference is far below
// the linearisation error, and it saves a sine and a cosine per step.
void Linearize(const ImuSample& a, const ImuSample& b, const NavState& x, const Matrix3d& r0, Transition* t) {
  const double dt = 1e-9 * static_cast<double>(b.t_ns - a.t_ns);
  const Vector3d w = 0.5 * (a.gyro_radps + b.gyro_radps) - x.gyro_bias_radps;
  const Vector3d f = 0.5 * (a.accel_mps2 + b.accel_mps2) - x.accel_bias_mps2;
  Matrix3d rm = r0;
  rm.noalias() += r0 * Skew((0.5 * dt) * w);
  const Matrix3d af = Skew(rm * f);
  const Matrix3d af_rm = af * rm;
  const double dt2 = dt * dt;
  t->theta_bg = -dt * rm;
  t->p_theta = (-0.5 * dt2) * af;
  t->p_v = dt;
  t->p_bg = (dt2 * dt / 6.0) * af_rm;
  t->p_ba = (-0.5 * dt2) * rm;
  t->v_theta = -dt * af;
  t->v_bg = (0.5 * dt2) * af_rm;
  t->v_ba = -dt * rm;
}

}  // namespace

void ImuTransition(const ImuSample& a, const ImuSample& b, const NavState& x, Transition* transition) {
  Linearize(a, b, x, x.world_from_body.toRotationMatrix(), transition);
}

void PropagateImu(const ImuSample& a, const ImuSample& b, const Vector3d& gravity_in_world, NavState* x,
                  Transition* transition) {
  const double dt = 1e-9 * static_cast<double>(b.t_ns - a.t_ns);
  const Vector3d w = 0.5 * (a.gyro_radps + b.gyro_radps) - x->gyro_bias_radps;
  const Matrix3d r0 = x->world_from_body.toRotationMatrix();
  if (transition) Linearize(a, b, *x, r0, transition);
  const Quaterniond q1 = (x->world_from_body * ExpQuat(w * dt)).normalized();
  const Matrix3d r1 = q1.toRotationMatrix();
  const Vector3d acc =
      0.5 * (r0 * (a.accel_mps2 - x->accel_bias_mps2) + r1 * (b.accel_mps2 - x->accel_bias_mps2)) +
      gravity_in_world;
  x->p_in_world += dt * x->v_in_world + (0.5 * dt * dt) * acc;
  x->v_in_world += dt * acc;
  x->world_from_body = q1;
}

// ---------------------------------------------------------------- Measurements

Vector3d PredictAntenna(const NavState& x, const Vector3d& lever_arm_m, const Vector3d& gyro_unbiased_radps,
                        double dt_s, Eigen::Matrix<double, 3, kErrorDim>* jacobian) {
  const Quaterniond q_at = x.world_from_body * ExpQuat(gyro_unbiased_radps * dt_s);
  const Vector3d lever_in_world = q_at * lever_arm_m;
  if (jacobian) {
    jacobian->setZero();
    jacobian->block<3, 3>(0, kTheta) = -Skew(lever_in_world);
    jacobian->block<3, 3>(0, kPos).setIdentity();
    jacobian->block<3, 3>(0, kVel) = dt_s * Matrix3d::Identity();
  }
  return x.p_in_world + dt_s * x.v_in_world + lever_in_world;
}

bool PredictYaw(const NavState& x, const Vector3d& gyro_unbiased_radps, double dt_s, double* yaw_rad,
                Eigen::Matrix<double, 1, kErrorDim>* jacobian) {
  const Quaterniond q_at = x.world_from_body * ExpQuat(gyro_unbiased_radps * dt_s);
  const Vector3d ax = q_at * Vector3d::UnitX();
  const double r2 = ax.x() * ax.x() + ax.y() * ax.y();
  if (r2 < 1e-4) return false;
  *yaw_rad = std::atan2(ax.y(), ax.x());
  if (jacobian) {
    // d yaw / d ax = (-y, x, 0) / r2; d ax / d dtheta = -[ax]x.
    const Eigen::RowVector3d g(-ax.y() / r2, ax.x() / r2, 0.0);
    jacobian->setZero();
    jacobian->block<1, 3>(0, kTheta) = -g * Skew(ax);
  }
  return true;
}

double WrapAngle(double rad) {
  double a = std::remainder(rad, 2.0 * M_PI);
  if (a <= -M_PI) a += 2.0 * M_PI;
  return a;
}

template <int M>
bool KalmanUpdate(const Eigen::Matrix<double, M, 1>& innovation, const Eigen::Matrix<double, M, kErrorDim>& h,
                  const Eigen::Matrix<double, M, M>& r, double gate, ErrorCovariance* p_ptr, ErrorVector* dx,
                  double* nis) {
  ErrorCovariance& p = *p_ptr;
  const Eigen::Matrix<double, M, 9> h9 = h.template leftCols<9>();
  Eigen::Matrix<double, kErrorDim, M> pht;
  pht.noalias() = p.template leftCols<9>().lazyProduct(h9.transpose());
  Eigen::Matrix<double, M, M> s = r;
  s.noalias() += h9 * pht.template topRows<9>();
  s = 0.5 * (s + s.transpose()).eval();
  const Eigen::LLT<Eigen::Matrix<double, M, M>> llt(s);
  if (llt.info() != Eigen::Success) {
    *nis = std::numeric_limits<double>::infinity();
    return false;
  }
  const Eigen::Matrix<double, M, 1> s_inv_y = llt.solve(innovation);
  *nis = innovation.dot(s_inv_y);
  if (gate > 0 && !(*nis <= gate)) return false;
  // K = P H' S^-1 (S symmetric: K' = S^-1 H P).
  const Eigen::Matrix<double, kErrorDim, M> k = llt.solve(pht.transpose()).transpose();
  *dx = pht * s_inv_y;
  // Joseph form: (I - K H) P (I - K H)' + K R K'.
  // (Small fixed-size products: coefficient-based, not Eigen's GEMM path.)
  ErrorCovariance a = p;
  a.noalias() -= k.lazyProduct(pht.transpose());  // (I - K H) P
  Eigen::Matrix<double, kErrorDim, M> ah;
  ah.noalias() = a.template leftCols<9>().lazyProduct(h9.transpose());  // (I - K H) P H'
  a.noalias() -= ah.lazyProduct(k.transpose());                         // ... (I - K H)'
  const Eigen::Matrix<double, kErrorDim, M> kr = k.lazyProduct(r);
  a.noalias() += kr.lazyProduct(k.transpose());
  p = 0.5 * (a + a.transpose());
  return true;
}

template bool KalmanUpdate<1>(const Eigen::Matrix<double, 1, 1>&, const Eigen::Matrix<double, 1, kErrorDim>&,
                              const Eigen::Matrix<double, 1, 1>&, double, ErrorCovariance*, ErrorVector*,
                              double*);
template bool KalmanUpdate<3>(const Eigen::Matrix<double, 3, 1>&, const Eigen::Matrix<double, 3, kErrorDim>&,
                              const Eigen::Matrix<double, 3, 3>&, double, ErrorCovariance*, ErrorVector*,
                              double*);

double NormalGravity(double lat_deg, double height_m) {
  // WGS84 constants (NIMA TR8350.2, eqs. 4-1 and 4-3).
  constexpr double kGammaE = 9.7803253359;  // m/s^2 at the equator
  constexpr double kK = 0.00193185265241;
  constexpr double kE2 = 0.00669437999013;
  constexpr double kA = 6378137.0;
  constexpr double kF = 1.0 / 298.257223563;
  constexpr double kM = 0.00344978650684;
  const double s2 = std::pow(std::sin(lat_deg * M_PI / 180.0), 2);
  const double gamma = kGammaE * (1 + kK * s2) / std::sqrt(1 - kE2 * s2);
  return gamma *
         (1 - 2.0 / kA * (1 + kF + kM - 2 * kF * s2) * height_m + 3.0 * height_m * height_m / (kA * kA));
}

}  // namespace fusion
}  // namespace orthofuse
