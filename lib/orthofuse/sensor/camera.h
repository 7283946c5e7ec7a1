// Pinhole camera with radial-tangential (OpenCV k1, k2, p1, p2) distortion.
// Camera frame: OpenCV (x right, y down, z along the optical axis).
#pragma once

#include <Eigen/Core>
#include <string>

namespace orthofuse {

struct CameraModel {
  int width = 0;   // pixels
  int height = 0;  // pixels
  double fx = 0, fy = 0, cx = 0, cy = 0;   // pixels
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0;   // OpenCV radial-tangential

  // Empty string if valid, else the problem.
  std::string Validate() const;

  // Normalized undistorted (x/z, y/z) -> normalized distorted.
  Eigen::Vector2d Distort(const Eigen::Vector2d& xy) const;
  // Inverse of Distort by fixed-point/Newton iteration (converges for the
  // moderate distortion of survey lenses; ~1e-12 residual).
  Eigen::Vector2d Undistort(const Eigen::Vector2d& xy_distorted) const;

  // Point in the camera frame -> pixel, distortion applied. False if the
  // point is behind the camera (z <= 1e-9).
  bool Project(const Eigen::Vector3d& p_in_cam, Eigen::Vector2d* pixel) const;
  // Pixel -> undistorted normalized coordinates.
  Eigen::Vector2d PixelToNormalized(const Eigen::Vector2d& pixel) const;
  // Pixel -> viewing ray in the camera frame, z = 1.
  Eigen::Vector3d Unproject(const Eigen::Vector2d& pixel) const {
    const Eigen::Vector2d n = PixelToNormalized(pixel);
    return {n.x(), n.y(), 1.0};
  }
  bool InImage(const Eigen::Vector2d& pixel, double margin_px = 0) const {
    return pixel.x() >= -0.5 + margin_px && pixel.y() >= -0.5 + margin_px &&
           pixel.x() <= width - 0.5 - margin_px && pixel.y() <= height - 0.5 - margin_px;
  }
};

}  // namespace orthofuse
