#include "orthofuse/sfm/terrain_prior.h"

#include <algorithm>
#include <cmath>

namespace orthofuse {
namespace sfm {

bool TerrainPlaneAt(const TerrainHeightFn& terrain, double x_m, double y_m, double step_m, double* height_m,
                    Eigen::Vector2d* gradient) {
  if (!terrain) return false;
  const double h = terrain(x_m, y_m);
  const double hx0 = terrain(x_m - step_m, y_m), hx1 = terrain(x_m + step_m, y_m);
  const double hy0 = terrain(x_m, y_m - step_m), hy1 = terrain(x_m, y_m + step_m);
  if (!std::isfinite(h) || !std::isfinite(hx0) || !std::isfinite(hx1) || !std::isfinite(hy0) ||
      !std::isfinite(hy1)) {
    return false;
  }
  *height_m = h;
  *gradient = Eigen::Vector2d(hx1 - hx0, hy1 - hy0) / (2.0 * step_m);
  return true;
}

bool IntersectTerrain(const TerrainHeightFn& terrain, const Eigen::Vector3d& origin_in_world,
                      const Eigen::Vector3d& direction_in_world, double max_range_m,
                      Eigen::Vector3d* hit_in_world) {
  if (!terrain) return false;
  const double norm = direction_in_world.norm();
  if (!(norm > 0)) return false;
  const Eigen::Vector3d d = direction_in_world / norm;
  if (!(d.z() < -1e-3)) return false;
  auto f = [&](double t) {
    const Eigen::Vector3d p = origin_in_world + t * d;
    return p.z() - terrain(p.x(), p.y());
  };
  double t_lo = 0, f_lo = f(0);
  if (!std::isfinite(f_lo) || f_lo <= 0) return false;
  // Bracket with flat-terrain steps.
  double t_hi = 0, f_hi = f_lo;
  for (int it = 0; it < 64; ++it) {
    t_hi += std::max(f_hi / -d.z(), 1e-3);
    if (t_hi > max_range_m) return false;
    f_hi = f(t_hi);
    if (!std::isfinite(f_hi)) return false;
    if (f_hi <= 0) break;
    t_lo = t_hi;
    f_lo = f_hi;
  }
  if (f_hi > 0) return false;
  // Illinois regula falsi; t_best is the last evaluated point.
  int side = 0;
  double t_best = t_hi, f_best = f_hi;
  for (int it = 0; it < 100 && std::abs(f_best) > 1e-6 && t_hi - t_lo > 1e-9; ++it) {
    const double t = (t_lo * f_hi - t_hi * f_lo) / (f_hi - f_lo);
    const double ft = f(t);
    if (!std::isfinite(ft)) return false;
    t_best = t;
    f_best = ft;
    if (ft < 0) {
      t_hi = t;
      f_hi = ft;
      if (side == -1) f_lo *= 0.5;
      side = -1;
    } else {
      t_lo = t;
      f_lo = ft;
      if (side == 1) f_hi *= 0.5;
      side = 1;
    }
  }
  *hit_in_world = origin_in_world + t_best * d;
  return true;
}

}  // namespace sfm
}  // namespace orthofuse
