#include "orthofuse/sfm/triangulation.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace orthofuse {
namespace sfm {

bool TriangulateMultiView(const std::vector<Rigid3d>& cams, const std::vector<Eigen::Vector2d>& xs,
                          int refine_iterations, Eigen::Vector3d* p_in_world) {
  const size_t n = cams.size();
  if (n < 2 || xs.size() != n) return false;
  // The normal matrix A'A (4x4) of the DLT system accumulates row by row; its
  // smallest eigenvector is the smallest right singular vector of A. The
  // rows are expressed relative to the first centre to keep it well scaled.
  const Eigen::Vector3d origin = cams[0].rotation.conjugate() * -cams[0].translation;
  Eigen::Matrix4d AtA = Eigen::Matrix4d::Zero();
  for (size_t i = 0; i < n; ++i) {
    Eigen::Matrix<double, 3, 4> P;
    const Eigen::Matrix3d R = cams[i].rotation.toRotationMatrix();
    P.leftCols<3>() = R;
    P.col(3) = cams[i].translation + R * origin;  // camera applied to (X - origin)
    const Eigen::Matrix<double, 1, 4> r0 = xs[i].x() * P.row(2) - P.row(0);
    const Eigen::Matrix<double, 1, 4> r1 = xs[i].y() * P.row(2) - P.row(1);
    AtA.noalias() += r0.transpose() * r0 + r1.transpose() * r1;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(AtA);
  const Eigen::Vector4d h = eig.eigenvectors().col(0);
  if (!(std::abs(h(3)) > 1e-12)) return false;
  Eigen::Vector3d X = h.head<3>() / h(3) + origin;

  // Gauss-Newton on the normalised-plane residuals.
  for (int it = 0; it < refine_iterations; ++it) {
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d pc = cams[i] * X;
      if (pc.z() <= 1e-9) return false;
      const double iz = 1.0 / pc.z();
      const Eigen::Vector2d r(pc.x() * iz - xs[i].x(), pc.y() * iz - xs[i].y());
      Eigen::Matrix<double, 2, 3> dproj;
      dproj << iz, 0, -pc.x() * iz * iz, 0, iz, -pc.y() * iz * iz;
      const Eigen::Matrix<double, 2, 3> J = dproj * cams[i].rotation.toRotationMatrix();
      H.noalias() += J.transpose() * J;
      g.noalias() += J.transpose() * r;
    }
    Eigen::LDLT<Eigen::Matrix3d> ldlt(H);
    if (ldlt.info() != Eigen::Success) break;
    const Eigen::Vector3d delta = -ldlt.solve(g);
    if (!delta.allFinite()) break;
    X += delta;
    if (delta.squaredNorm() < 1e-16 * (1.0 + X.squaredNorm())) break;
  }
  for (size_t i = 0; i < n; ++i) {
    if ((cams[i] * X).z() <= 1e-9) return false;
  }
  if (!X.allFinite()) return false;
  *p_in_world = X;
  return true;
}

double TriangulationAngleDeg(const Eigen::Vector3d& center_a, const Eigen::Vector3d& center_b,
                             const Eigen::Vector3d& p_in_world) {
  const Eigen::Vector3d a = center_a - p_in_world, b = center_b - p_in_world;
  const double na = a.norm(), nb = b.norm();
  if (!(na > 0 && nb > 0)) return 0.0;
  return std::acos(std::clamp(a.dot(b) / (na * nb), -1.0, 1.0)) * 180.0 / M_PI;
}

}  // namespace sfm
}  // namespace orthofuse
