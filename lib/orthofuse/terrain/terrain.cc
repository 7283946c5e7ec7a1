#include "orthofuse/terrain/terrain.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace terrain {

GridGeometry GridGeometry::Covering(const Bounds2d& bounds, double cell_m) {
  ORTHOFUSE_CHECK(bounds.Valid() && cell_m > 0, "GridGeometry::Covering needs valid bounds and cell");
  // Cell k (centre k * cell_m) covers [(k - 0.5) cell, (k + 0.5) cell).
  const double kx0 = std::floor(bounds.x_min_m / cell_m + 0.5),
               kx1 = std::floor(bounds.x_max_m / cell_m + 0.5);
  const double ky0 = std::floor(bounds.y_min_m / cell_m + 0.5),
               ky1 = std::floor(bounds.y_max_m / cell_m + 0.5);
  GridGeometry g;
  g.cell_m = cell_m;
  g.x0_m = kx0 * cell_m;
  g.y0_m = ky0 * cell_m;
  g.cols = static_cast<int>(kx1 - kx0) + 1;
  g.rows = static_cast<int>(ky1 - ky0) + 1;
  return g;
}

bool GridGeometry::CellOf(double x, double y, int* col, int* row) const {
  const double u = std::floor((x - x0_m) / cell_m + 0.5), v = std::floor((y - y0_m) / cell_m + 0.5);
  if (!(u >= 0 && u < cols && v >= 0 && v < rows)) return false;
  *col = static_cast<int>(u);
  *row = static_cast<int>(v);
  return true;
}

Bounds2d GridGeometry::Extent() const {
  return {x0_m - 0.5 * cell_m, y0_m - 0.5 * cell_m, x0_m + (cols - 0.5) * cell_m,
          y0_m + (rows - 0.5) * cell_m};
}

Terrain::Terrain(const GridGeometry& geometry, std::vector<float> heights_m)
    : geometry_(geometry), heights_m_(std::move(heights_m)) {
  if (!(geometry_.cell_m > 0) || geometry_.cols < 0 || geometry_.rows < 0 || !std::isfinite(geometry_.x0_m) ||
      !std::isfinite(geometry_.y0_m)) {
    throw OptionsError("Terrain: grid geometry must be finite with a positive cell size");
  }
  if (heights_m_.size() != geometry_.NumCells()) {
    throw OptionsError("Terrain: " + std::to_string(heights_m_.size()) + " heights for a grid of " +
                       std::to_string(geometry_.NumCells()) + " cells");
  }
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (float h : heights_m_) {
    if (std::isnan(h)) continue;
    ++num_valid_;
    lo = std::min(lo, static_cast<double>(h));
    hi = std::max(hi, static_cast<double>(h));
  }
  if (num_valid_ > 0) {
    min_height_m_ = lo;
    max_height_m_ = hi;
  }
}

Terrain Terrain::Plane(double height_m, const Bounds2d& bounds, double cell_m) {
  if (!std::isfinite(height_m)) throw OptionsError("Terrain::Plane: height_m must be finite");
  if (!bounds.Valid() || !std::isfinite(bounds.x_min_m + bounds.x_max_m + bounds.y_min_m + bounds.y_max_m)) {
    throw OptionsError("Terrain::Plane: bounds must be finite with min <= max");
  }
  if (!(cell_m > 0)) throw OptionsError("Terrain::Plane: cell_m must be > 0");
  const GridGeometry g = GridGeometry::Covering(bounds, cell_m);
  return Terrain(g, std::vector<float>(g.NumCells(), static_cast<float>(height_m)));
}

double Terrain::Height(double x_m, double y_m) const {
  constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
  if (num_valid_ == 0) return kNan;
  const GridGeometry& g = geometry_;
  const double u = (x_m - g.x0_m) / g.cell_m, v = (y_m - g.y0_m) / g.cell_m;
  if (!(u >= -0.5 && u <= g.cols - 0.5 && v >= -0.5 && v <= g.rows - 0.5)) return kNan;
  // Lower-left corner of the interpolation cell, clamped to the outer centres.
  int c0 = static_cast<int>(std::floor(u)), r0 = static_cast<int>(std::floor(v));
  double fx = u - c0, fy = v - r0;
  if (c0 < 0) {
    c0 = 0;
    fx = 0;
  } else if (c0 >= g.cols - 1) {
    c0 = g.cols - 1;
    fx = 0;
  }
  if (r0 < 0) {
    r0 = 0;
    fy = 0;
  } else if (r0 >= g.rows - 1) {
    r0 = g.rows - 1;
    fy = 0;
  }
  const int c1 = std::min(c0 + 1, g.cols - 1), r1 = std::min(r0 + 1, g.rows - 1);
  const float h[4] = {heights_m_[g.Index(c0, r0)], heights_m_[g.Index(c1, r0)], heights_m_[g.Index(c0, r1)],
                      heights_m_[g.Index(c1, r1)]};
  const double w[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
  double sum = 0, weight = 0;
  for (int i = 0; i < 4; ++i) {
    if (std::isnan(h[i]) || w[i] <= 0) continue;
    sum += w[i] * h[i];
    weight += w[i];
  }
  return weight > 1e-12 ? sum / weight : kNan;
}

bool Terrain::IntersectRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                           Eigen::Vector3d* hit) const {
  if (num_valid_ == 0 || !origin.allFinite() || !dir.allFinite() || dir.squaredNorm() == 0) return false;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  // Parameter interval where the ray is inside the grid's x-y extent and
  // between the lowest and highest terrain heights (slab clipping).
  double t_lo = 0, t_hi = kInf;
  const Bounds2d e = geometry_.Extent();
  // The height slab gets a small margin so that a flat terrain still has a
  // non-empty interval with the sign change inside it.
  const double margin_m =
      1e-3 * geometry_.cell_m + 1e-6 * std::max(std::abs(min_height_m_), std::abs(max_height_m_));
  const double lo[3] = {e.x_min_m, e.y_min_m, min_height_m_ - margin_m};
  const double hi[3] = {e.x_max_m, e.y_max_m, max_height_m_ + margin_m};
  for (int a = 0; a < 3; ++a) {
    if (dir[a] == 0) {
      if (origin[a] < lo[a] || origin[a] > hi[a]) return false;
      continue;
    }
    double t0 = (lo[a] - origin[a]) / dir[a], t1 = (hi[a] - origin[a]) / dir[a];
    if (t0 > t1) std::swap(t0, t1);
    t_lo = std::max(t_lo, t0);
    t_hi = std::min(t_hi, t1);
  }
  if (!(t_lo <= t_hi)) return false;

  // f(t) = ray height - terrain height; march in steps of half a cell
  // horizontally and bisect the first sign change.
  auto f = [&](double t) {
    const Eigen::Vector3d p = origin + t * dir;
    return p.z() - Height(p.x(), p.y());
  };
  const double horizontal = dir.head<2>().norm();
  const double span = t_hi - t_lo;
  const int steps =
      horizontal > 0 ? std::max(1, static_cast<int>(std::ceil(span * horizontal / (0.5 * geometry_.cell_m))))
                     : 1;
  const double dt = span / steps;
  double t_prev = t_lo, f_prev = f(t_lo);
  if (f_prev == 0) {
    *hit = origin + t_lo * dir;
    return true;
  }
  for (int i = 1; i <= steps; ++i) {
    const double t = i == steps ? t_hi : t_lo + i * dt;
    const double ft = f(t);
    if (std::isnan(ft)) {
      f_prev = ft;
      t_prev = t;
      continue;
    }
    if (!std::isnan(f_prev) && (ft == 0 || (ft < 0) != (f_prev < 0))) {
      double a = t_prev, b = t, fa = f_prev;
      const double tolerance_t = 1e-5 * geometry_.cell_m / dir.norm();
      for (int it = 0; it < 60 && b - a > tolerance_t; ++it) {
        const double m = 0.5 * (a + b);
        const double fm = f(m);
        if (std::isnan(fm)) break;
        if ((fm < 0) == (fa < 0) && fm != 0) {
          a = m;
          fa = fm;
        } else {
          b = m;
        }
      }
      *hit = origin + 0.5 * (a + b) * dir;
      return true;
    }
    f_prev = ft;
    t_prev = t;
  }
  return false;
}

}  // namespace terrain
}  // namespace orthofuse
