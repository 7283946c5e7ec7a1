#include "orthofuse/geometry/rigid3.h"

#include <cmath>

namespace orthofuse {

bool Rigid3dFromMatrix(const Eigen::Matrix4d& m, Rigid3d* out, double tolerance) {
  if (!m.allFinite()) return false;
  if (std::abs(m(3, 0)) > tolerance || std::abs(m(3, 1)) > tolerance || std::abs(m(3, 2)) > tolerance ||
      std::abs(m(3, 3) - 1.0) > tolerance) {
    return false;
  }
  const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
  if ((r * r.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > tolerance) return false;
  if (r.determinant() < 0) return false;
  *out = Rigid3d(Eigen::Quaterniond(r), m.topRightCorner<3, 1>());
  return true;
}

double RotationDistanceRad(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return Eigen::AngleAxisd(a.conjugate() * b).angle();
}

Rigid3d Interpolate(const Rigid3d& a, const Rigid3d& b, double alpha) {
  return Rigid3d(a.rotation.slerp(alpha, b.rotation), (1 - alpha) * a.translation + alpha * b.translation);
}

}  // namespace orthofuse
