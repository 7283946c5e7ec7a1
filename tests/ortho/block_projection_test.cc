// The ortho's block interpolation of frame positions (block_projection.h):
// on a tilted camera with strong distortion over uneven terrain, every cell
// of a block that passes the checks is within 1.25 x the bound of its
// exact projection; a block over a terrain step (a kerb seen
// obliquely) fails the check, and plain interpolation there would be off by
// far more than the bound.
#include "orthofuse/ortho/block_projection.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <vector>

#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace {

using ortho::internal::BlockInterpolant;
using ortho::internal::BlockInterpolationError;
using ortho::internal::FramePose;
using ortho::internal::kMaxInterpolationErrorPx;
using ortho::internal::PixelPos;
using ortho::internal::PointProjector;
using ortho::internal::TerrainKinkError;

CameraModel DistortedCamera() {
  CameraModel c;
  c.width = 1920;
  c.height = 1080;
  c.fx = c.fy = 1400;
  c.cx = 955;
  c.cy = 548;
  c.k1 = -0.15;  // strong barrel distortion: ~40 px at the corners
  c.k2 = 0.05;
  c.p1 = 0.002;
  c.p2 = -0.0015;
  return c;
}

// A camera `agl` m above the origin, looking down, tilted by roll / pitch (deg).
FramePose TiltedPose(double agl, double roll_deg, double pitch_deg) {
  // Nadir: camera x = world x, camera y = -world y, camera z = -world z.
  Eigen::Matrix3d nadir;
  nadir << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  const Eigen::Matrix3d tilt = (Eigen::AngleAxisd(roll_deg * M_PI / 180, Eigen::Vector3d::UnitX()) *
                                Eigen::AngleAxisd(pitch_deg * M_PI / 180, Eigen::Vector3d::UnitY()))
                                   .toRotationMatrix();
  const Eigen::Matrix3d cam_from_world = tilt * nadir;
  FramePose p;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) p.r[3 * a + b] = cam_from_world(a, b);
  }
  p.cx = 0;
  p.cy = 0;
  p.cz = agl;
  return p;
}

// 1 m DTM cells over [-80, 80]^2 m with heights from f(x, y).
template <typename F>
terrain::Terrain MakeTerrain(F f) {
  terrain::GridGeometry g;
  g.x0_m = -80;
  g.y0_m = -80;
  g.cell_m = 1;
  g.cols = g.rows = 161;
  std::vector<float> h(g.NumCells());
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) h[g.Index(c, r)] = static_cast<float>(f(g.CellX(c), g.CellY(r)));
  }
  return terrain::Terrain(g, h);
}

// A north-up grid of cells of `gsd` m whose cell (0, 0) is at (x0, y0).
struct Grid {
  double x0, y0, gsd;
  void At(double col, double row, double* x, double* y) const {
    *x = x0 + col * gsd;
    *y = y0 - row * gsd;
  }
};

struct BlockStats {
  int blocks_seen = 0, blocks_interpolated = 0;
  double worst_accepted = 0;  // largest cell error in blocks that passed the check, px
  double worst_plain = 0;     // largest cell error of plain interpolation over all blocks, px
};

// Every 8 x 8 block of a `cells` x `cells` grid that the frame sees at its
// corners: the check, and every cell's interpolated vs exact position.
BlockStats RunBlocks(const CameraModel& cam, const FramePose& pose, const terrain::Terrain& t, const Grid& grid,
                     int cells) {
  const PointProjector proj(cam, 0);
  auto exact = [&](double col, double row, PixelPos* p) {
    double x, y;
    grid.At(col, row, &x, &y);
    const double z = t.Height(x, y);
    return std::isfinite(z) && proj.Project(pose, x, y, z, p);
  };
  BlockStats s;
  for (int r0 = 0; r0 + 7 < cells; r0 += 8) {
    for (int c0 = 0; c0 + 7 < cells; c0 += 8) {
      const int c1 = c0 + 7, r1 = r0 + 7;
      PixelPos corners[4];
      const int cc[4] = {c0, c1, c0, c1}, rr[4] = {r0, r0, r1, r1};
      bool ok = true;
      for (int q = 0; q < 4 && ok; ++q) ok = exact(cc[q], rr[q], &corners[q]);
      if (!ok) continue;
      ++s.blocks_seen;
      const BlockInterpolant b(c0, r0, c1, r1, corners);
      // As the ortho: the five-point check, then the terrain's kinks times
      // the image motion per metre of height.
      bool accepted = BlockInterpolationError(b, exact) <= kMaxInterpolationErrorPx;
      if (accepted) {
        double x[4], y[4], z[4];
        for (int q = 0; q < 4; ++q) {
          grid.At(cc[q], rr[q], &x[q], &y[q]);
          z[q] = t.Height(x[q], y[q]);
        }
        const terrain::GridGeometry& g = t.geometry();
        const double dz =
            TerrainKinkError(x, y, z, g.x0_m, g.y0_m, g.cell_m, [&](double wx, double wy) { return t.Height(wx, wy); });
        PixelPos up;
        accepted = dz == 0 || (proj.Project(pose, x[0], y[0], z[0] + 0.5, &up) &&
                               dz * std::hypot(up.u - corners[0].u, up.v - corners[0].v) / 0.5 <=
                                   kMaxInterpolationErrorPx);
      }
      s.blocks_interpolated += accepted;
      for (int r = r0; r <= r1; ++r) {
        PixelPos start, step;
        b.Row(r, &start, &step);
        for (int c = c0; c <= c1; ++c) {
          PixelPos e;
          if (!exact(c, r, &e)) continue;
          const PixelPos i = b.At(c, r);
          // Row() + step is what the ortho uses: the same as At() to rounding.
          EXPECT_NEAR(start.u + (c - c0) * step.u, i.u, 1e-9);
          EXPECT_NEAR(start.v + (c - c0) * step.v, i.v, 1e-9);
          const double err = std::max(std::abs(i.u - e.u), std::abs(i.v - e.v));
          s.worst_plain = std::max(s.worst_plain, err);
          if (accepted) s.worst_accepted = std::max(s.worst_accepted, err);
        }
      }
    }
  }
  return s;
}

// A tilted camera with strong distortion over uneven terrain (bilinear 1 m
// DTM cells: kinks on every cell edge), at the image centre and towards two
// corners where the distortion bends the map most. The DTM's kinks seen
// obliquely are what bends the map: plain interpolation is off by up to
// 0.06-0.17 px on 4 m hills, 0.3-0.8 px on rough ground (0.6 m bumps every
// 3.7 m). The checks (five points for the smooth part, the terrain's kinks
// at the DTM nodes and grid-line crossings) send those blocks to the exact
// path (most blocks still interpolate), and no interpolated cell is off by
// more than 1.25 x the bound (measured 0.015-0.023 px; without the kink
// bound, the five points alone let 0.03-0.038 px through).
TEST(BlockProjection, InterpolatedBlocksStayWithinTheBoundOnATiltedDistortedCamera) {
  const CameraModel cam = DistortedCamera();
  const FramePose pose = TiltedPose(55.0, 12.0, -9.0);
  const terrain::Terrain hills = MakeTerrain([](double x, double y) {
    return 4.0 * std::sin(x / 9.0) * std::cos(y / 6.0) + 0.3 * std::sin(0.9 * x + 0.4 * y);
  });
  const terrain::Terrain rough = MakeTerrain([](double x, double y) {
    return 4.0 * std::sin(x / 9.0) * std::cos(y / 6.0) + 0.6 * std::sin(1.7 * x + 0.4 * y);
  });
  // GSD 3.5 cm (the road flight's): 384 x 384 cells = 13.4 m squares.
  for (const Grid& grid : {Grid{-6.0, 6.0, 0.035}, Grid{-30.0, 2.0, 0.035}, Grid{14.0, -8.0, 0.035}}) {
    const BlockStats h = RunBlocks(cam, pose, hills, grid, 384);
    const BlockStats r = RunBlocks(cam, pose, rough, grid, 384);
    std::printf(
        "grid at (%.0f, %.0f): hills %d of %d blocks interpolated, worst cell %.4f px (plain %.4f px); "
        "rough %d of %d, worst %.4f px (plain %.4f px)\n",
        grid.x0, grid.y0, h.blocks_interpolated, h.blocks_seen, h.worst_accepted, h.worst_plain,
        r.blocks_interpolated, r.blocks_seen, r.worst_accepted, r.worst_plain);
    ASSERT_GT(h.blocks_seen, 1500);  // the frame sees the area
    EXPECT_GT(h.blocks_interpolated, 0.6 * h.blocks_seen);
    EXPECT_LE(h.worst_accepted, 1.25 * kMaxInterpolationErrorPx);
    EXPECT_GT(h.worst_plain, 2 * kMaxInterpolationErrorPx);
    EXPECT_GT(r.worst_plain, 10 * kMaxInterpolationErrorPx);
    EXPECT_GT(r.blocks_interpolated, 0.5 * r.blocks_seen);
    EXPECT_LT(r.blocks_interpolated, r.blocks_seen);
    EXPECT_LE(r.worst_accepted, 1.25 * kMaxInterpolationErrorPx);
  }
}

// A 1.5 m kerb (a height step across one DTM cell) seen 30 deg off nadir:
// inside the blocks that straddle it the image position is far from linear;
// their check fails (they are projected per cell), the other blocks pass,
// and plain interpolation would be off by many times the bound.
TEST(BlockProjection, ATerrainStepForcesTheExactFallback) {
  const CameraModel cam = DistortedCamera();
  const FramePose pose = TiltedPose(50.0, 0.0, 0.0);
  const terrain::Terrain kerb = MakeTerrain([](double x, double) { return x > 27.5 ? 1.5 : 0.0; });
  // 192 x 192 cells (6.7 m) around the kerb at x = 27..28 m, ~29 deg off nadir.
  const Grid grid{24.0, 3.0, 0.035};
  const BlockStats s = RunBlocks(cam, pose, kerb, grid, 192);
  std::printf("kerb: %d of %d blocks interpolated, worst cell %.4f px, plain interpolation %.3f px\n",
              s.blocks_interpolated, s.blocks_seen, s.worst_accepted, s.worst_plain);
  ASSERT_GT(s.blocks_seen, 500);
  EXPECT_LT(s.blocks_interpolated, s.blocks_seen);    // the step's blocks fall back
  EXPECT_GT(s.blocks_interpolated, 0.8 * s.blocks_seen);  // only those
  EXPECT_GT(s.worst_plain, 10 * kMaxInterpolationErrorPx);
  EXPECT_LE(s.worst_accepted, 1.25 * kMaxInterpolationErrorPx);

  // A check point the frame does not see (beyond the image) forbids interpolation.
  const PointProjector proj(cam, 0);
  PixelPos corners[4];
  for (PixelPos& p : corners) p.u = p.v = 100;
  const BlockInterpolant b(0, 0, 7, 7, corners);
  EXPECT_TRUE(std::isinf(BlockInterpolationError(b, [](double, double, PixelPos*) { return false; })));
}

}  // namespace
}  // namespace orthofuse
