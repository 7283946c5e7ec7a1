// Error-state EKF building blocks for an IMU-driven navigation state in a
// local ENU world frame: strapdown mechanisation, the error-state
// transition, and the GNSS position / dual-antenna heading measurement
// models. FuseFlight (fusion.h) drives these; they are exposed for tests.
//
// Nominal state x: world_from_body attitude q, position p and velocity v of
// the body (IMU) origin in W, gyro bias b_g (rad/s) and accelerometer bias
// b_a (m/s^2), both in the body frame. IMU model: w_meas = w + b_g + n_g,
// f_meas = R^T (a - g) + b_a + n_a, with g = (0, 0, -|g|) in ENU. The Earth
// rotation and transport rate are not modelled (below the gyro noise over a
// survey flight; a constant residual is absorbed by b_g).
//
// 15-dim error state (Sola, "Quaternion kinematics for the error-state
// Kalman filter", 2017, sec. 7 with the global-frame angular error of
// sec. 7.2), order [dtheta, dp, dv, db_g, db_a]:
//   q_true = Exp(dtheta) * q      (dtheta in W, rad)
//   p_true = p + dp, v_true = v + dv, b_true = b + db.
// Continuous error dynamics (R = world_from_body, f = f_meas - b_a):
//   dtheta' = -R db_g - R n_g
//   dp'     = dv
//   dv'     = -[R f]x dtheta - R db_a - R n_a
//   db_g'   = n_wg,  db_a' = n_wa
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace fusion {

constexpr int kErrorDim = 15;
// Offsets of the blocks in the error state.
constexpr int kTheta = 0, kPos = 3, kVel = 6, kGyroBias = 9, kAccelBias = 12;

using ErrorVector = Eigen::Matrix<double, kErrorDim, 1>;
using ErrorCovariance = Eigen::Matrix<double, kErrorDim, kErrorDim>;

struct NavState {
  Eigen::Quaterniond world_from_body = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p_in_world = Eigen::Vector3d::Zero();  // m
  Eigen::Vector3d v_in_world = Eigen::Vector3d::Zero();  // m/s
  Eigen::Vector3d gyro_bias_radps = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_bias_mps2 = Eigen::Vector3d::Zero();
};

Eigen::Matrix3d Skew(const Eigen::Vector3d& w);
// SO(3) exponential / logarithm on rotation vectors (rad).
Eigen::Quaterniond ExpQuat(const Eigen::Vector3d& rotation_vector);
Eigen::Vector3d LogQuat(const Eigen::Quaterniond& q);

// x <- x [+] dx (error injection, see the header comment).
void InjectError(const ErrorVector& dx, NavState* x);
// a [-] b: the error dx with b [+] dx == a.
ErrorVector StateDifference(const NavState& a, const NavState& b);

// Transition matrix of the error state over one or more IMU steps. Every
// such product has the sparsity
//   [ I    0   0     Tg   0  ]   rows dtheta
//   [ Pt   I   pv*I  Pg   Pa ]   rows dp
//   [ Vt   0   I     Vg   Va ]   rows dv
//   [ 0    0   0     I    0  ]   rows db_g
//   [ 0    0   0     0    I  ]   rows db_a
// so it is kept as its 3x3 blocks; products and P <- Phi P Phi^T use only
// the non-trivial blocks (about a quarter of a dense 15x15 product).
struct Transition {
  Eigen::Matrix3d theta_bg = Eigen::Matrix3d::Zero();  // Tg
  Eigen::Matrix3d p_theta = Eigen::Matrix3d::Zero();   // Pt
  double p_v = 0;                                      // pv, s
  Eigen::Matrix3d p_bg = Eigen::Matrix3d::Zero();      // Pg
  Eigen::Matrix3d p_ba = Eigen::Matrix3d::Zero();      // Pa
  Eigen::Matrix3d v_theta = Eigen::Matrix3d::Zero();   // Vt
  Eigen::Matrix3d v_bg = Eigen::Matrix3d::Zero();      // Vg
  Eigen::Matrix3d v_ba = Eigen::Matrix3d::Zero();      // Va

  static Transition Identity() { return Transition(); }
  // Returns this * earlier (apply `earlier` first, then this).
  Transition After(const Transition& earlier) const;
  ErrorVector Apply(const ErrorVector& dx) const;            // Phi dx
  ErrorVector ApplyTransposed(const ErrorVector& dx) const;  // Phi^T dx
  // *p <- Phi * (*p) * Phi^T (p symmetric; the result is exactly symmetric).
  void PropagateCovariance(ErrorCovariance* p) const;
  // a <- Phi * a for a general (not symmetric) matrix.
  void LeftMultiply(ErrorCovariance* a) const;
  ErrorCovariance Dense() const;
};

// Discrete process noise of one IMU step of dt seconds: isotropic blocks
// from the continuous densities (sigma^2 per Hz):
//   Q_tt = sg^2 dt, Q_vv = sa^2 dt, Q_pv = sa^2 dt^2 / 2, Q_pp = sa^2 dt^3 / 3,
//   Q_bg = swg^2 dt, Q_ba = swa^2 dt   (each times I_3).
struct StepNoise {
  double theta = 0, pp = 0, pv = 0, vv = 0, bg = 0, ba = 0;

  // Continuous densities: gyro (rad/s/sqrt(Hz)), accel (m/s^2/sqrt(Hz)),
  // gyro random walk (rad/s^2/sqrt(Hz)), accel random walk (m/s^3/sqrt(Hz)).
  static StepNoise FromDensities(double gyro, double accel, double gyro_rw, double accel_rw, double dt_s);
  void AddTo(ErrorCovariance* p) const;
  ErrorVector Apply(const ErrorVector& dx) const;  // Q dx
};

// The nominal state at the end of one IMU interval [a.t_ns, b.t_ns] and the
// error transition over it. Mechanisation: rotation by the mean bias-free
// rate over the interval (exact for a constant rate), trapezoidal rule on
// the world-frame acceleration R f + g, p += v dt + a dt^2 / 2.
// `transition` (may be null) is evaluated at the interval midpoint (see
// ImuTransition).
void PropagateImu(const ImuSample& a, const ImuSample& b, const Eigen::Vector3d& gravity_in_world,
                  NavState* x, Transition* transition);

// The error transition of PropagateImu over [a.t_ns, b.t_ns] from the state
// x at a, without propagating x: the mean bias-free rate and specific force
// over the interval, the attitude at the midpoint to first order in w dt.
void ImuTransition(const ImuSample& a, const ImuSample& b, const NavState& x, Transition* transition);

// GNSS antenna position model, predicted for a fix dt_s after the state's
// time (|dt_s| is at most half an IMU interval):
//   z = p + v dt + R Exp(w_body dt) l,   l = lever arm (antenna in body, m)
// with its 3x15 Jacobian (non-zero in the dtheta, dp, dv columns).
Eigen::Vector3d PredictAntenna(const NavState& x, const Eigen::Vector3d& lever_arm_m,
                               const Eigen::Vector3d& gyro_unbiased_radps, double dt_s,
                               Eigen::Matrix<double, 3, kErrorDim>* jacobian);

// Dual-antenna heading model: ENU yaw (rad, counter-clockwise from east) of
// the body x axis projected on the horizontal plane, dt_s after the state's
// time, and its 1x15 Jacobian (non-zero in the dtheta columns). Degenerate
// (returns false) when the body x axis is within ~0.6 deg of vertical.
bool PredictYaw(const NavState& x, const Eigen::Vector3d& gyro_unbiased_radps, double dt_s, double* yaw_rad,
                Eigen::Matrix<double, 1, kErrorDim>* jacobian);

// Wraps an angle to (-pi, pi].
double WrapAngle(double rad);

// One EKF update with a measurement whose Jacobian is non-zero only in the
// first nine error columns (dtheta, dp, dv):
//   S = H P H' + R, K = P H' S^-1, dx = K y,
//   P <- P - K H P - P H' K' + K S K'  (the Joseph form, expanded).
// Returns the normalised innovation squared y' S^-1 y in *nis. If `gate`
// > 0 and nis > gate the state is not touched and false is returned.
template <int M>
bool KalmanUpdate(const Eigen::Matrix<double, M, 1>& innovation, const Eigen::Matrix<double, M, kErrorDim>& h,
                  const Eigen::Matrix<double, M, M>& r, double gate, ErrorCovariance* p, ErrorVector* dx,
                  double* nis);
extern template bool KalmanUpdate<1>(const Eigen::Matrix<double, 1, 1>&,
                                     const Eigen::Matrix<double, 1, kErrorDim>&,
                                     const Eigen::Matrix<double, 1, 1>&, double, ErrorCovariance*,
                                     ErrorVector*, double*);
extern template bool KalmanUpdate<3>(const Eigen::Matrix<double, 3, 1>&,
                                     const Eigen::Matrix<double, 3, kErrorDim>&,
                                     const Eigen::Matrix<double, 3, 3>&, double, ErrorCovariance*,
                                     ErrorVector*, double*);

// Normal gravity (m/s^2) on the WGS84 ellipsoid at a latitude (Somigliana),
// reduced to an ellipsoidal height by the free-air gradient.
double NormalGravity(double lat_deg, double height_m);

}  // namespace fusion
}  // namespace orthofuse
