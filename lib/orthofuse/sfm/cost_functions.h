// Ceres cost functors of the bundle adjustment (internal: includes Ceres).
//
// Parameter blocks:
//   cam_from_world_rotation[4]     Eigen quaternion coefficients (x, y, z, w),
//                                  on ceres::EigenQuaternionManifold
//   cam_from_world_translation[3]  m
//   point_in_world[3]              m
//   intrinsics[8]                  [fx, fy / fx, cx, cy, k1, k2, p1, p2]
//                                  (pixels; OpenCV radial-tangential); fy is
//                                  stored as the aspect ratio so that "same
//                                  focal" self-calibration keeps index 1 constant.
//
// Priors are whitened by the square-root information U (upper Cholesky
// factor of the information, information = U' U, U = LLT(Sigma^-1).matrixU())
// so that |r|^2 is the Mahalanobis distance, as the pose-graph error term of
// Ceres (examples/slam/pose_graph_3d/pose_graph_3d_error_term.h; note that
// the upper factor, not the lower one, satisfies r' r = e' Sigma^-1 e for a
// full covariance).
//
// Each functor has a templated operator() and a static Create returning a
// ceres::AutoDiffCostFunction; the caller owns it (or passes it to a Problem).
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/rotation.h>
#include <ceres/sized_cost_function.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "orthofuse/sensor/camera.h"

namespace orthofuse {
namespace sfm {

// Upper-triangular U with U' U = covariance^-1.
template <int N>
Eigen::Matrix<double, N, N> SqrtInformation(const Eigen::Matrix<double, N, N>& covariance) {
  const Eigen::Matrix<double, N, N> information = covariance.inverse();
  return information.llt().matrixU();
}

// Pinhole + OpenCV radial-tangential projection of a camera-frame point:
// x = X/Z, y = Y/Z, r2 = x^2 + y^2, radial = 1 + k1 r2 + k2 r2^2,
// xd = x radial + 2 p1 x y + p2 (r2 + 2 x^2), yd = y radial + p1 (r2 + 2 y^2) + 2 p2 x y,
// u = fx xd + cx, v = fy yd + cy.
template <typename T>
inline void ProjectOpenCv(const T& fx, const T& fy, const T& cx, const T& cy, const T& k1, const T& k2,
                          const T& p1, const T& p2, const T* p_in_cam, T* uv) {
  const T x = p_in_cam[0] / p_in_cam[2];
  const T y = p_in_cam[1] / p_in_cam[2];
  const T r2 = x * x + y * y;
  const T radial = T(1) + r2 * (k1 + k2 * r2);
  const T xy2 = T(2) * x * y;
  const T xd = x * radial + p1 * xy2 + p2 * (r2 + T(2) * x * x);
  const T yd = y * radial + p1 * (r2 + T(2) * y * y) + p2 * xy2;
  uv[0] = fx * xd + cx;
  uv[1] = fy * yd + cy;
}

// Intrinsic parameter block layout (see the file comment).
constexpr int kNumIntrinsics = 8;
inline void IntrinsicsToParams(const CameraModel& c, double* params) {
  params[0] = c.fx;
  params[1] = c.fy / c.fx;
  params[2] = c.cx;
  params[3] = c.cy;
  params[4] = c.k1;
  params[5] = c.k2;
  params[6] = c.p1;
  params[7] = c.p2;
}
inline void ParamsToIntrinsics(const double* params, CameraModel* c) {
  c->fx = params[0];
  c->fy = params[0] * params[1];
  c->cx = params[2];
  c->cy = params[3];
  c->k1 = params[4];
  c->k2 = params[5];
  c->p1 = params[6];
  c->p2 = params[7];
}

// Reprojection error with fixed intrinsics, whitened by the keypoint sigma:
// r = (pi(K, R_cw X + t_cw) - observed) / sigma_px. Residual 2, blocks 4, 3, 3.
class ReprojectionErrorCostFunctor {
 public:
  ReprojectionErrorCostFunctor(const CameraModel& camera, const Eigen::Vector2d& observed_px, double sigma_px)
      : camera_(camera), observed_px_(observed_px), inv_sigma_(1.0 / sigma_px) {}

  static ceres::CostFunction* Create(const CameraModel& camera, const Eigen::Vector2d& observed_px,
                                     double sigma_px) {
    return new ceres::AutoDiffCostFunction<ReprojectionErrorCostFunctor, 2, 4, 3, 3>(
        new ReprojectionErrorCostFunctor(camera, observed_px, sigma_px));
  }

  template <typename T>
  bool operator()(const T* cam_from_world_rotation, const T* cam_from_world_translation,
                  const T* point_in_world, T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(cam_from_world_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> t(cam_from_world_translation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p(point_in_world);
    const Eigen::Matrix<T, 3, 1> p_in_cam = q * p + t;
    T uv[2];
    ProjectOpenCv(T(camera_.fx), T(camera_.fy), T(camera_.cx), T(camera_.cy), T(camera_.k1), T(camera_.k2),
                  T(camera_.p1), T(camera_.p2), p_in_cam.data(), uv);
    residuals[0] = (uv[0] - T(observed_px_.x())) * T(inv_sigma_);
    residuals[1] = (uv[1] - T(observed_px_.y())) * T(inv_sigma_);
    return true;
  }

 private:
  const CameraModel camera_;
  const Eigen::Vector2d observed_px_;
  const double inv_sigma_;
};

// The fixed intrinsics of the analytic reprojection errors below, pixels.
struct PinholeOpenCv {
  double fx = 0, fy = 0, cx = 0, cy = 0, k1 = 0, k2 = 0, p1 = 0, p2 = 0;
  static PinholeOpenCv Of(const CameraModel& c) { return {c.fx, c.fy, c.cx, c.cy, c.k1, c.k2, c.p1, c.p2}; }
};

// The same residual as ReprojectionErrorCostFunctor with analytic
// Jacobians (what the bundle adjustment uses: ~3x faster than the dual
// numbers). For the Eigen quaternion q = (v, w) Eigen evaluates
// R(q) X = X + 2 w (v x X) + 2 v x (v x X), so
//   d(RX)/dw = 2 (v x X),
//   d(RX)/dv = -2 w [X]x + 2 ((v . X) I + v X' - 2 X v');
// with p = RX + t, x = p_x / p_z, y = p_y / p_z and the radial-tangential
// Jacobian D = d(xd, yd)/d(x, y), d(u, v)/dp = diag(fx, fy) D
// [[1/p_z, 0, -x/p_z], [0, 1/p_z, -y/p_z]]. Tested against the functor.
// The Jacobians J_q (2 x 4), J_t (2 x 3) and J_X (2 x 3) are row-major with
// row strides q_stride, t_stride and 3; each may be null.
inline void EvaluateReprojectionError(const PinholeOpenCv& k, const Eigen::Vector2d& observed_px,
                                      double inv_sigma, const double* rotation, const double* translation,
                                      const double* point, double* residuals, double* J_q_out, int q_stride,
                                      double* J_t_out, int t_stride, double* J_X_out) {
  const Eigen::Map<const Eigen::Quaterniond> q(rotation);
  const Eigen::Map<const Eigen::Vector3d> t(translation);
  const Eigen::Map<const Eigen::Vector3d> X(point);
  const Eigen::Vector3d v = q.vec();
  const double w = q.w();
  const Eigen::Vector3d vxX = v.cross(X);
  const Eigen::Vector3d RX = X + 2.0 * w * vxX + 2.0 * v.cross(vxX);
  const Eigen::Vector3d p = RX + t;
  const double iz = 1.0 / p.z();
  const double x = p.x() * iz, y = p.y() * iz;
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k.k1 + k.k2 * r2);
  const double xd = x * radial + 2.0 * k.p1 * x * y + k.p2 * (r2 + 2.0 * x * x);
  const double yd = y * radial + k.p1 * (r2 + 2.0 * y * y) + 2.0 * k.p2 * x * y;
  residuals[0] = (k.fx * xd + k.cx - observed_px.x()) * inv_sigma;
  residuals[1] = (k.fy * yd + k.cy - observed_px.y()) * inv_sigma;
  if (J_q_out == nullptr && J_t_out == nullptr && J_X_out == nullptr) return;

  const double dradial = 2.0 * (k.k1 + 2.0 * k.k2 * r2);  // d radial / d(x or y), divided by x or y
  Eigen::Matrix2d D;
  D(0, 0) = radial + x * x * dradial + 2.0 * k.p1 * y + 6.0 * k.p2 * x;
  D(0, 1) = x * y * dradial + 2.0 * k.p1 * x + 2.0 * k.p2 * y;
  D(1, 0) = x * y * dradial + 2.0 * k.p1 * x + 2.0 * k.p2 * y;
  D(1, 1) = radial + y * y * dradial + 6.0 * k.p1 * y + 2.0 * k.p2 * x;
  Eigen::Matrix<double, 2, 3> dxy_dp;
  dxy_dp << iz, 0, -x * iz, 0, iz, -y * iz;
  Eigen::Matrix<double, 2, 3> J = D * dxy_dp;
  J.row(0) *= k.fx * inv_sigma;
  J.row(1) *= k.fy * inv_sigma;

  using Stride = Eigen::OuterStride<>;
  if (J_q_out != nullptr) {
    Eigen::Matrix<double, 3, 4> dRX_dq;
    Eigen::Matrix3d skew_X;
    skew_X << 0, -X.z(), X.y(), X.z(), 0, -X.x(), -X.y(), X.x(), 0;
    dRX_dq.leftCols<3>() = -2.0 * w * skew_X + 2.0 * (v.dot(X) * Eigen::Matrix3d::Identity() +
                                                      v * X.transpose() - 2.0 * X * v.transpose());
    dRX_dq.col(3) = 2.0 * vxX;
    Eigen::Map<Eigen::Matrix<double, 2, 4, Eigen::RowMajor>, 0, Stride> J_q(J_q_out, Stride(q_stride));
    J_q = J * dRX_dq;
  }
  if (J_t_out != nullptr) {
    Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>, 0, Stride> J_t(J_t_out, Stride(t_stride));
    J_t = J;
  }
  if (J_X_out != nullptr) {
    // d(RX)/dX = I + 2 w [v]x + 2 [v]x^2 (the rotation matrix for a unit q).
    Eigen::Matrix3d skew_v;
    skew_v << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
    const Eigen::Matrix3d R = Eigen::Matrix3d::Identity() + 2.0 * w * skew_v + 2.0 * skew_v * skew_v;
    Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> J_X(J_X_out);
    J_X = J * R;
  }
}

// EvaluateReprojectionError on the three blocks q, t, X. Residual 2, blocks 4, 3, 3.
class ReprojectionErrorCostFunction : public ceres::SizedCostFunction<2, 4, 3, 3> {
 public:
  ReprojectionErrorCostFunction(const CameraModel& camera, const Eigen::Vector2d& observed_px,
                                double sigma_px)
      : camera_(PinholeOpenCv::Of(camera)), observed_px_(observed_px), inv_sigma_(1.0 / sigma_px) {}

  static ceres::CostFunction* Create(const CameraModel& camera, const Eigen::Vector2d& observed_px,
                                     double sigma_px) {
    return new ReprojectionErrorCostFunction(camera, observed_px, sigma_px);
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    double* J_q = jacobians ? jacobians[0] : nullptr;
    double* J_t = jacobians ? jacobians[1] : nullptr;
    double* J_X = jacobians ? jacobians[2] : nullptr;
    EvaluateReprojectionError(camera_, observed_px_, inv_sigma_, parameters[0], parameters[1], parameters[2],
                              residuals, J_q, 4, J_t, 3, J_X);
    return true;
  }

 private:
  const PinholeOpenCv camera_;
  const Eigen::Vector2d observed_px_;
  const double inv_sigma_;
};

// The same residual with the pose as one block of 7, [q (x, y, z, w), t]
// (on the product of the quaternion and Euclidean manifolds, tangent 6):
// what the bundle adjustment uses. Ceres' Schur eliminator then handles one
// 6-dof camera block per observation (the fixed-size 2 x 3 x 6 kernels)
// instead of two 3-dof ones, each pair of which is a separate block of the
// reduced camera matrix. Residual 2, blocks 7, 3; values and Jacobians are
// ReprojectionErrorCostFunction's. It refers to `camera` (which must outlive
// it: the bundle adjustment holds one per camera) instead of holding a copy,
// so that the tens of thousands of them of a global BA take 72 bytes each.
class PoseReprojectionErrorCostFunction : public ceres::SizedCostFunction<2, 7, 3> {
 public:
  PoseReprojectionErrorCostFunction(const PinholeOpenCv& camera, const Eigen::Vector2d& observed_px,
                                    double sigma_px)
      : camera_(&camera), observed_px_(observed_px), inv_sigma_(1.0 / sigma_px) {}
  PoseReprojectionErrorCostFunction(PinholeOpenCv&&, const Eigen::Vector2d&, double) = delete;

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    double* J_pose = jacobians ? jacobians[0] : nullptr;
    double* J_X = jacobians ? jacobians[1] : nullptr;
    EvaluateReprojectionError(*camera_, observed_px_, inv_sigma_, parameters[0], parameters[0] + 4,
                              parameters[1], residuals, J_pose, 7, J_pose ? J_pose + 4 : nullptr, 7, J_X);
    return true;
  }

 private:
  const PinholeOpenCv* camera_;
  const Eigen::Vector2d observed_px_;
  const double inv_sigma_;
};

// Reprojection error with the intrinsics as a parameter block (self-
// calibration). Residual 2, blocks 4, 3, 3, 8.
class ReprojectionErrorWithIntrinsicsCostFunctor {
 public:
  ReprojectionErrorWithIntrinsicsCostFunctor(const Eigen::Vector2d& observed_px, double sigma_px)
      : observed_px_(observed_px), inv_sigma_(1.0 / sigma_px) {}

  static ceres::CostFunction* Create(const Eigen::Vector2d& observed_px, double sigma_px) {
    return new ceres::AutoDiffCostFunction<ReprojectionErrorWithIntrinsicsCostFunctor, 2, 4, 3, 3,
                                           kNumIntrinsics>(
        new ReprojectionErrorWithIntrinsicsCostFunctor(observed_px, sigma_px));
  }

  template <typename T>
  bool operator()(const T* cam_from_world_rotation, const T* cam_from_world_translation,
                  const T* point_in_world, const T* intrinsics, T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(cam_from_world_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> t(cam_from_world_translation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p(point_in_world);
    const Eigen::Matrix<T, 3, 1> p_in_cam = q * p + t;
    T uv[2];
    ProjectOpenCv(intrinsics[0], intrinsics[0] * intrinsics[1], intrinsics[2], intrinsics[3], intrinsics[4],
                  intrinsics[5], intrinsics[6], intrinsics[7], p_in_cam.data(), uv);
    residuals[0] = (uv[0] - T(observed_px_.x())) * T(inv_sigma_);
    residuals[1] = (uv[1] - T(observed_px_.y())) * T(inv_sigma_);
    return true;
  }

 private:
  const Eigen::Vector2d observed_px_;
  const double inv_sigma_;
};

// GNSS antenna position prior of one image. The body pose is
// world_from_body = world_from_cam * cam_from_body, so the antenna is at
//   p_antenna = world_from_cam * (cam_from_body * lever_arm_in_body)
//             = R_cw' (lever_arm_in_cam - t_cw),
// and r = U (p_antenna - p_antenna_measured), U' U = Sigma_antenna^-1.
// Residual 3, blocks 4, 3.
class GnssPositionPriorCostFunctor {
 public:
  GnssPositionPriorCostFunctor(const Eigen::Vector3d& lever_arm_in_cam,
                               const Eigen::Vector3d& antenna_in_world, const Eigen::Matrix3d& covariance)
      : lever_arm_in_cam_(lever_arm_in_cam),
        antenna_in_world_(antenna_in_world),
        sqrt_information_(SqrtInformation<3>(covariance)) {}

  static ceres::CostFunction* Create(const Eigen::Vector3d& lever_arm_in_cam,
                                     const Eigen::Vector3d& antenna_in_world,
                                     const Eigen::Matrix3d& covariance) {
    return new ceres::AutoDiffCostFunction<GnssPositionPriorCostFunctor, 3, 4, 3>(
        new GnssPositionPriorCostFunctor(lever_arm_in_cam, antenna_in_world, covariance));
  }

  template <typename T>
  bool operator()(const T* cam_from_world_rotation, const T* cam_from_world_translation, T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(cam_from_world_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> t(cam_from_world_translation);
    const Eigen::Matrix<T, 3, 1> antenna = q.conjugate() * (lever_arm_in_cam_.cast<T>() - t);
    Eigen::Map<Eigen::Matrix<T, 3, 1>> r(residuals);
    r = sqrt_information_.cast<T>() * (antenna - antenna_in_world_.cast<T>());
    return true;
  }

 private:
  const Eigen::Vector3d lever_arm_in_cam_;
  const Eigen::Vector3d antenna_in_world_;
  const Eigen::Matrix3d sqrt_information_;
};

// Attitude prior of one image from the fused GNSS/IMU pose. With the
// world-frame (left) error convention of fusion::PoseWithCovariance, the
// deviation of the estimate from the prior is the rotation vector dtheta with
// Exp(dtheta) = R_wc * R_wc_prior' = (R_wc_prior * R_cw)', and
// r = U dtheta, U' U = Sigma_rotation^-1 (3x3, rad^2). Residual 3, block 4.
class AttitudePriorCostFunctor {
 public:
  AttitudePriorCostFunctor(const Eigen::Quaterniond& world_from_cam_prior, const Eigen::Matrix3d& covariance)
      : world_from_cam_prior_(world_from_cam_prior.normalized()),
        sqrt_information_(SqrtInformation<3>(covariance)) {}

  static ceres::CostFunction* Create(const Eigen::Quaterniond& world_from_cam_prior,
                                     const Eigen::Matrix3d& covariance) {
    return new ceres::AutoDiffCostFunction<AttitudePriorCostFunctor, 3, 4>(
        new AttitudePriorCostFunctor(world_from_cam_prior, covariance));
  }

  template <typename T>
  bool operator()(const T* cam_from_world_rotation, T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q_cw(cam_from_world_rotation);
    // (R_wc_prior R_cw)' as a quaternion: conjugate of the product.
    const Eigen::Quaternion<T> q = (world_from_cam_prior_.cast<T>() * q_cw).conjugate();
    const T wxyz[4] = {q.w(), q.x(), q.y(), q.z()};
    T dtheta[3];
    ceres::QuaternionToAngleAxis(wxyz, dtheta);
    Eigen::Map<Eigen::Matrix<T, 3, 1>> r(residuals);
    r = sqrt_information_.cast<T>() * Eigen::Map<const Eigen::Matrix<T, 3, 1>>(dtheta);
    return true;
  }

 private:
  const Eigen::Quaterniond world_from_cam_prior_;
  const Eigen::Matrix3d sqrt_information_;
};

// Height of a point above the terrain (radar DTM), which ground points should
// have near 0: r = (z - h(x, y)) / sigma_m, with the terrain linearised at an
// anchor (x0, y0) close to the point (the point's position when the problem
// is built): h(x, y) ~ h0 + g_x (x - x0) + g_y (y - y0). Residual 1, block 3.
class HeightAboveTerrainCostFunctor {
 public:
  HeightAboveTerrainCostFunctor(const Eigen::Vector2d& anchor_xy, double height_at_anchor_m,
                                const Eigen::Vector2d& gradient, double sigma_m)
      : anchor_xy_(anchor_xy),
        height_m_(height_at_anchor_m),
        gradient_(gradient),
        inv_sigma_(1.0 / sigma_m) {}

  static ceres::CostFunction* Create(const Eigen::Vector2d& anchor_xy, double height_at_anchor_m,
                                     const Eigen::Vector2d& gradient, double sigma_m) {
    return new ceres::AutoDiffCostFunction<HeightAboveTerrainCostFunctor, 1, 3>(
        new HeightAboveTerrainCostFunctor(anchor_xy, height_at_anchor_m, gradient, sigma_m));
  }

  template <typename T>
  bool operator()(const T* point_in_world, T* residuals) const {
    const T terrain = T(height_m_) + T(gradient_.x()) * (point_in_world[0] - T(anchor_xy_.x())) +
                      T(gradient_.y()) * (point_in_world[1] - T(anchor_xy_.y()));
    residuals[0] = (point_in_world[2] - terrain) * T(inv_sigma_);
    return true;
  }

 private:
  const Eigen::Vector2d anchor_xy_;
  const double height_m_;
  const Eigen::Vector2d gradient_;
  const double inv_sigma_;
};

}  // namespace sfm
}  // namespace orthofuse
