// Internal to the ortho module (orthophoto.cc, and its tests): the
// projection of a ground point into a frame, and its bilinear interpolation
// over a block of output cells with a measured error bound.
//
// The ortho's per-cell work is, for most cells, "project the cell's ground
// point (x, y, z = terrain) into frame A and sample there". The full
// projection (rotation, division, radial + tangential distortion) is smooth
// in the cell position, so over a block of 8 x 8 cells (~0.3 m) the corners
// are projected exactly and the cells in between interpolated bilinearly.
// What can make that wrong: the terrain (bilinear per DTM cell) has kinks on
// the DTM cell edges, and a ridge inside a block seen obliquely moves the
// true image position off the interpolated one by (height error) x tan(view
// angle) / GSD; strong distortion near the image border bends the map. So
// the interpolation is checked, not assumed: BlockInterpolationError
// projects five more points exactly (the block centre and its edge
// midpoints, where a bilinear interpolant of a smooth map errs most), and
// TerrainKinkError bounds the terrain's departure from a bilinear surface
// over the block (its kinks may lie between the check points) which, times
// the image motion per metre of height, bounds the terrain's part of the
// error. The caller interpolates only if both are within
// kMaxInterpolationErrorPx; else every cell of the block is projected exactly.
//
//   internal::PointProjector proj(camera, margin_px);
//   internal::PixelPos corners[4];  // (c0,r0) (c1,r0) (c0,r1) (c1,r1), exact
//   internal::BlockInterpolant b(c0, r0, c1, r1, corners);
//   if (internal::BlockInterpolationError(b, exact) <= internal::kMaxInterpolationErrorPx) ... b.At(col, row)
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>

#include "orthofuse/sensor/camera.h"

namespace orthofuse {
namespace ortho {
namespace internal {

// Largest image-position error (px, along u or v) of an interpolated block
// at its check points; above it the block is projected cell by cell.
constexpr double kMaxInterpolationErrorPx = 0.02;

// A frame's pose flattened for the per-cell loop: cam_from_world rotation
// (row-major) and the camera centre in the world.
struct FramePose {
  double r[9];
  double cx = 0, cy = 0, cz = 0;
};

// Image position of a ground point: pixel (u, v), squared undistorted
// normalised radius (vignetting), distance from the camera centre (m).
struct PixelPos {
  double u = 0, v = 0, r2 = 0, range = 0;
};

// World point -> pixel with the camera's distortion, and whether the pixel
// is usable: in front of the camera, within the radius where the distortion
// polynomial is trusted (1.2 x the image corners' radius), and inside the
// image less margin_px.
class PointProjector {
 public:
  PointProjector(const CameraModel& camera, int margin_px) : cam_(camera) {
    u_min_ = margin_px;
    v_min_ = margin_px;
    u_max_ = camera.width - 1.0 - margin_px;
    v_max_ = camera.height - 1.0 - margin_px;
    // Largest undistorted radius in the image (corners), with some room: beyond
    // it the distortion polynomial is not trusted (it may fold back).
    double r2 = 0;
    for (const Eigen::Vector2d& p : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(camera.width - 0.5, -0.5),
                                     Eigen::Vector2d(-0.5, camera.height - 0.5),
                                     Eigen::Vector2d(camera.width - 0.5, camera.height - 0.5)}) {
      r2 = std::max(r2, camera.PixelToNormalized(p).squaredNorm());
    }
    r2_limit_ = 1.44 * r2;
  }

  bool Project(const FramePose& c, double x, double y, double z, PixelPos* out) const {
    const double dx = x - c.cx, dy = y - c.cy, dz = z - c.cz;
    const double pz = c.r[6] * dx + c.r[7] * dy + c.r[8] * dz;
    if (pz <= 1e-6) return false;
    const double inv = 1.0 / pz;
    const double xn = (c.r[0] * dx + c.r[1] * dy + c.r[2] * dz) * inv;
    const double yn = (c.r[3] * dx + c.r[4] * dy + c.r[5] * dz) * inv;
    const double r2 = xn * xn + yn * yn;
    if (r2 > r2_limit_) return false;
    const double radial = 1.0 + r2 * (cam_.k1 + cam_.k2 * r2);
    const double xd = xn * radial + 2.0 * cam_.p1 * xn * yn + cam_.p2 * (r2 + 2.0 * xn * xn);
    const double yd = yn * radial + cam_.p1 * (r2 + 2.0 * yn * yn) + 2.0 * cam_.p2 * xn * yn;
    const double u = cam_.fx * xd + cam_.cx, v = cam_.fy * yd + cam_.cy;
    if (!(u >= u_min_ && u <= u_max_ && v >= v_min_ && v <= v_max_)) return false;
    out->u = u;
    out->v = v;
    out->r2 = r2;
    out->range = std::sqrt(dx * dx + dy * dy + dz * dz);
    return true;
  }

  // Distance (px) of a projection from the usable image border.
  double EdgeDistancePx(const PixelPos& p) const {
    return std::min(std::min(p.u - u_min_, u_max_ - p.u), std::min(p.v - v_min_, v_max_ - p.v));
  }

  double r2_limit() const { return r2_limit_; }

 private:
  const CameraModel& cam_;
  double u_min_, v_min_, u_max_, v_max_;
  double r2_limit_;
};

// Bilinear interpolation of exact corner projections over the cells
// [c0, c1] x [r0, r1] (inclusive; corners in the order (c0,r0), (c1,r0),
// (c0,r1), (c1,r1)). A block one cell wide or high is linear along the other axis.
class BlockInterpolant {
 public:
  BlockInterpolant() = default;
  BlockInterpolant(int c0, int r0, int c1, int r1, const PixelPos corners[4])
      : c0_(c0), r0_(r0), c1_(c1), r1_(r1) {
    for (int q = 0; q < 4; ++q) p_[q] = corners[q];
    inv_w_ = c1 > c0 ? 1.0 / (c1 - c0) : 0.0;
    inv_h_ = r1 > r0 ? 1.0 / (r1 - r0) : 0.0;
  }

  int c0() const { return c0_; }
  int r0() const { return r0_; }
  int c1() const { return c1_; }
  int r1() const { return r1_; }
  const PixelPos& corner(int q) const { return p_[q]; }

  // The interpolated position at (col, row) (fractional cells allowed).
  PixelPos At(double col, double row) const {
    const double fx = (col - c0_) * inv_w_, fy = (row - r0_) * inv_h_;
    const double a = (1 - fx) * (1 - fy), b = fx * (1 - fy), c = (1 - fx) * fy, d = fx * fy;
    PixelPos o;
    o.u = a * p_[0].u + b * p_[1].u + c * p_[2].u + d * p_[3].u;
    o.v = a * p_[0].v + b * p_[1].v + c * p_[2].v + d * p_[3].v;
    o.r2 = a * p_[0].r2 + b * p_[1].r2 + c * p_[2].r2 + d * p_[3].r2;
    o.range = a * p_[0].range + b * p_[1].range + c * p_[2].range + d * p_[3].range;
    return o;
  }

  // Row `row` as a start and a per-column step (exactly At(c0 + k, row) =
  // start + k step up to rounding: the interpolant is linear along a row).
  void Row(int row, PixelPos* start, PixelPos* step) const {
    const double fy = (row - r0_) * inv_h_;
    const PixelPos l = Lerp(p_[0], p_[2], fy), r = Lerp(p_[1], p_[3], fy);
    *start = l;
    step->u = (r.u - l.u) * inv_w_;
    step->v = (r.v - l.v) * inv_w_;
    step->r2 = (r.r2 - l.r2) * inv_w_;
    step->range = (r.range - l.range) * inv_w_;
  }

 private:
  static PixelPos Lerp(const PixelPos& a, const PixelPos& b, double t) {
    PixelPos o;
    o.u = a.u + t * (b.u - a.u);
    o.v = a.v + t * (b.v - a.v);
    o.r2 = a.r2 + t * (b.r2 - a.r2);
    o.range = a.range + t * (b.range - a.range);
    return o;
  }

  int c0_ = 0, r0_ = 0, c1_ = 0, r1_ = 0;
  double inv_w_ = 0, inv_h_ = 0;
  PixelPos p_[4];
};

// Largest |interpolated - exact| (px, in u or v) over the block's check
// points: its centre and the midpoints of its four edges (those of a block
// one cell wide or high that are not corners). `exact(col, row, &pos)` is the
// exact projection of the (fractional) cell; +infinity if it fails at a
// check point (the frame does not see it: no interpolation there).
// The check points of the block [c0, c1] x [r0, r1] (fractional cells):
// its centre and edge midpoints, those that are not corners. Returns how many.
inline int BlockCheckPoints(int c0, int r0, int c1, int r1, double pts[5][2]) {
  const double cm = 0.5 * (c0 + c1), rm = 0.5 * (r0 + r1);
  const bool wide = c1 > c0, high = r1 > r0;
  int n = 0;
  if (wide && high) {
    pts[n][0] = cm, pts[n++][1] = rm;
    pts[n][0] = c0, pts[n++][1] = rm;
    pts[n][0] = c1, pts[n++][1] = rm;
  }
  if (wide) {
    pts[n][0] = cm, pts[n++][1] = r0;
    pts[n][0] = cm, pts[n++][1] = r1;
  } else if (high) {
    pts[n][0] = c0, pts[n++][1] = rm;
  }
  return n;
}

template <typename Exact>
double BlockInterpolationError(const BlockInterpolant& b, Exact&& exact) {
  double pts[5][2];
  const int n = BlockCheckPoints(b.c0(), b.r0(), b.c1(), b.r1(), pts);
  double worst = 0;
  for (int q = 0; q < n; ++q) {
    PixelPos e;
    if (!exact(pts[q][0], pts[q][1], &e)) return std::numeric_limits<double>::infinity();
    const PixelPos i = b.At(pts[q][0], pts[q][1]);
    worst = std::max(worst, std::max(std::abs(i.u - e.u), std::abs(i.v - e.v)));
  }
  return worst;
}

// Largest |terrain height - the bilinear interpolant of the corner heights|
// (m) over a block: the terrain (bilinear in DTM cells of `cell_m`, nodes at
// x0 + i cell_m, y0 + j cell_m) departs from a bilinear surface only
// through its kinks on the DTM grid lines, and the difference of two
// bilinear surfaces over a sub-rectangle peaks at its corners, so the
// largest departure is at the DTM nodes inside the block or where the grid
// lines cross its edges (evaluated over the block's world bounding box: the
// map is north-up, the world nearly so). corner_x/y/z: the corners' world
// position and height, in BlockInterpolant's order. 0 when no grid line
// crosses the block (one DTM cell: nothing between the check points).
// Times |d(u, v) / dz| it bounds the terrain's part of the interpolation
// error, wherever between the five check points the kinks lie.
template <typename HeightAt>
double TerrainKinkError(const double corner_x[4], const double corner_y[4], const double corner_z[4],
                        double x0, double y0, double cell_m, HeightAt&& height) {
  const double x_lo = std::min(std::min(corner_x[0], corner_x[1]), std::min(corner_x[2], corner_x[3]));
  const double x_hi = std::max(std::max(corner_x[0], corner_x[1]), std::max(corner_x[2], corner_x[3]));
  const double y_lo = std::min(std::min(corner_y[0], corner_y[1]), std::min(corner_y[2], corner_y[3]));
  const double y_hi = std::max(std::max(corner_y[0], corner_y[1]), std::max(corner_y[2], corner_y[3]));
  const int i0 = static_cast<int>(std::ceil((x_lo - x0) / cell_m)), i1 = static_cast<int>(std::floor((x_hi - x0) / cell_m));
  const int j0 = static_cast<int>(std::ceil((y_lo - y0) / cell_m)), j1 = static_cast<int>(std::floor((y_hi - y0) / cell_m));
  if (i0 > i1 && j0 > j1) return 0;  // inside one DTM cell
  // World -> block coordinates (fx, fy) in [0, 1]^2, affine from corners 0, 1, 2.
  const double ax = corner_x[1] - corner_x[0], ay = corner_y[1] - corner_y[0];
  const double bx = corner_x[2] - corner_x[0], by = corner_y[2] - corner_y[0];
  const double det = ax * by - ay * bx;
  auto departure = [&](double x, double y) {
    double fx = 0, fy = 0;
    if (std::abs(det) > 0) {
      const double dx = x - corner_x[0], dy = y - corner_y[0];
      fx = std::clamp((dx * by - dy * bx) / det, 0.0, 1.0);
      fy = std::clamp((ax * dy - ay * dx) / det, 0.0, 1.0);
    }
    const double zi = (1 - fy) * ((1 - fx) * corner_z[0] + fx * corner_z[1]) +
                      fy * ((1 - fx) * corner_z[2] + fx * corner_z[3]);
    const double z = height(x, y);
    return std::isfinite(z) ? std::abs(z - zi) : std::numeric_limits<double>::infinity();
  };
  double worst = 0;
  for (int i = i0; i <= i1; ++i) {  // vertical grid lines: their crossings of the box's edges, nodes
    const double x = x0 + i * cell_m;
    worst = std::max(worst, std::max(departure(x, y_lo), departure(x, y_hi)));
    for (int j = j0; j <= j1; ++j) worst = std::max(worst, departure(x, y0 + j * cell_m));
  }
  for (int j = j0; j <= j1; ++j) {  // horizontal grid lines
    const double y = y0 + j * cell_m;
    worst = std::max(worst, std::max(departure(x_lo, y), departure(x_hi, y)));
  }
  return worst;
}

}  // namespace internal
}  // namespace ortho
}  // namespace orthofuse
