#include "orthofuse/sensor/camera.h"

#include <Eigen/LU>
#include <cmath>

namespace orthofuse {

std::string CameraModel::Validate() const {
  if (width <= 0 || height <= 0) return "resolution must be positive";
  if (!(fx > 0 && fy > 0)) return "focal lengths fx, fy must be positive";
  if (!std::isfinite(cx) || !std::isfinite(cy)) return "principal point must be finite";
  if (!std::isfinite(k1) || !std::isfinite(k2) || !std::isfinite(p1) || !std::isfinite(p2)) {
    return "distortion coefficients must be finite";
  }
  return "";
}

Eigen::Vector2d CameraModel::Distort(const Eigen::Vector2d& xy) const {
  const double x = xy.x(), y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k1 + k2 * r2);
  return {x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
          y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y};
}

Eigen::Vector2d CameraModel::Undistort(const Eigen::Vector2d& xy_distorted) const {
  // Newton iterations on f(u) = Distort(u) - d, Jacobian by central differences.
  Eigen::Vector2d u = xy_distorted;
  for (int it = 0; it < 20; ++it) {
    const Eigen::Vector2d f = Distort(u) - xy_distorted;
    if (f.squaredNorm() < 1e-26) break;
    const double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) = (Distort(u + Eigen::Vector2d(h, 0)) - Distort(u - Eigen::Vector2d(h, 0))) / (2 * h);
    J.col(1) = (Distort(u + Eigen::Vector2d(0, h)) - Distort(u - Eigen::Vector2d(0, h))) / (2 * h);
    u -= J.inverse() * f;
  }
  return u;
}

bool CameraModel::Project(const Eigen::Vector3d& p_in_cam, Eigen::Vector2d* pixel) const {
  if (p_in_cam.z() <= 1e-9) return false;
  const Eigen::Vector2d d = Distort(p_in_cam.head<2>() / p_in_cam.z());
  *pixel = {fx * d.x() + cx, fy * d.y() + cy};
  return true;
}

Eigen::Vector2d CameraModel::PixelToNormalized(const Eigen::Vector2d& pixel) const {
  return Undistort({(pixel.x() - cx) / fx, (pixel.y() - cy) / fy});
}

}  // namespace orthofuse
