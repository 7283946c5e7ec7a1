// Multi-view point triangulation.
//
// Linear (DLT) triangulation from N >= 2 views: each observation x = (u, v)
// in normalised coordinates of a view with P = [R | t] gives the rows
// u P3 - P1 and v P3 - P2; X is the right singular vector of the smallest
// singular value of the 2N x 4 system (Hartley & Zisserman, Multiple View
// Geometry, 2nd ed., sec. 12.2). It is then refined by Gauss-Newton on the
// sum of squared normalised-plane errors (the maximum-likelihood point for
// isotropic noise, up to the focal scale).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "orthofuse/geometry/rigid3.h"

namespace orthofuse {
namespace sfm {

// False if the system is degenerate or the point is not in front of every
// view. refine_iterations Gauss-Newton steps (0 = DLT only).
bool TriangulateMultiView(const std::vector<Rigid3d>& cams_from_world,
                          const std::vector<Eigen::Vector2d>& normalized, int refine_iterations,
                          Eigen::Vector3d* p_in_world);

// Angle at the point between the rays from two projection centres, degrees.
double TriangulationAngleDeg(const Eigen::Vector3d& center_a, const Eigen::Vector3d& center_b,
                             const Eigen::Vector3d& p_in_world);

}  // namespace sfm
}  // namespace orthofuse
