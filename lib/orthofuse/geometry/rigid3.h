// Rigid transform in 3D. Naming: `b_from_a` maps points in frame a to frame b:
// p_in_b = b_from_a * p_in_a. Composition: c_from_a = c_from_b * b_from_a.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace orthofuse {

struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& q, const Eigen::Vector3d& t) : rotation(q.normalized()), translation(t) {}

  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return rotation * p + translation; }
  Rigid3d operator*(const Rigid3d& other) const {
    return Rigid3d(rotation * other.rotation, rotation * other.translation + translation);
  }
  Rigid3d Inverse() const {
    const Eigen::Quaterniond qi = rotation.conjugate();
    return Rigid3d(qi, -(qi * translation));
  }
  Eigen::Matrix4d ToMatrix() const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = rotation.toRotationMatrix();
    m.topRightCorner<3, 1>() = translation;
    return m;
  }
};

// Builds a Rigid3d from a homogeneous 4x4 matrix. Returns false (and leaves
// *out untouched) if the matrix is not rigid: last row != [0 0 0 1], or the
// rotation block is not orthonormal with det +1 within `tolerance`.
bool Rigid3dFromMatrix(const Eigen::Matrix4d& m, Rigid3d* out, double tolerance = 1e-6);

// Angle of the relative rotation between two orientations, radians.
double RotationDistanceRad(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

// Interpolation between two poses: linear in translation, slerp in rotation.
Rigid3d Interpolate(const Rigid3d& a, const Rigid3d& b, double alpha);

}  // namespace orthofuse
