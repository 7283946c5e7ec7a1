#include "orthofuse/ortho/orthophoto.h"

#include <omp.h>
#include <sys/mman.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <ctime>
#include <exception>
#include <functional>
#include <future>
#include <limits>
#include <memory>
#include <mutex>
#include <new>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <unordered_map>

#include "orthofuse/ortho/block_projection.h"
#include "orthofuse/ortho/frame_cache.h"
#include "orthofuse/ortho/huge_pages.h"
#include "orthofuse/ortho/map_projection.h"
#include "orthofuse/ortho/opencv_frames.h"
#include "orthofuse/ortho/parallel.h"
#include "orthofuse/ortho/tile_cache.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace ortho {
namespace {

double CpuSeconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr int kBorderRaysPerEdge = 32;
constexpr double kHullMarginPx = 4;  // footprint hulls are widened by this (output px) before the exact test
constexpr int kGsdGrid = 5;          // pixels per axis sampled for the pixel footprint
constexpr double kGsdStepPx = 4;     // finite-difference step for the pixel footprint, px
constexpr int kVignetteLut = 1024;
constexpr int kBlockPx = 8;     // cells per side of the blocks tried for the single-frame fast path
constexpr int kChunkRows = 64;  // rows of a tile per work item (a multiple of kBlockPx)
constexpr int kMaxBandGroup = 4;  // most bands rendered together (TileRenderOrder)
// Native GSD quantum: 1/16 octave (steps of 4.4 %), so that the median
// footprint of a flight that grows (or a batch of part of its frames, whose
// median differs by a percent or two) usually gives the same GSD, i.e. the
// same grid. The quantised GSD is within 2.2 % of the median (a relative
// step: the same at any GSD; 1.53 cm -> 1.5625 cm = 2^-6 m).
constexpr double kGsdStepsPerOctave = 16;
// With a tile cache, the cached grid's GSD is kept while the median stays
// within 3/4 of a step of it (the quantum does not flip back and forth).
constexpr double kGsdHysteresisSteps = 0.75;
static_assert(kChunkRows % kBlockPx == 0, "chunks must hold whole blocks");
// Largest error of the interpolated seam distance in two-frame blocks at the
// check points, output px (a blend weight error < 1.5 x this / feather_px).
constexpr double kMaxSeamErrorGsd = 0.02;
// In a faded pair block (a border within the feather) the blend is not
// symmetric across the seam (only the better-scored frame's edge weight
// counts), so which frame is first must be exact: cells whose interpolated
// seam distance is within this (GSD, twice the checked bound) of 0 take the
// full per-cell procedure.
constexpr double kFadedSeamSignMarginGsd = 2 * kMaxSeamErrorGsd;

bool FinitePose(const Rigid3d& p) {
  return p.translation.allFinite() && p.rotation.coeffs().allFinite() &&
         std::abs(p.rotation.squaredNorm() - 1.0) < 1e-6;
}

double Median(std::vector<double> v) {
  if (v.empty()) return kNan;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

double QuantiseGsd(double gsd) {
  return std::exp2(std::round(std::log2(gsd) * kGsdStepsPerOctave) / kGsdStepsPerOctave);
}

double SmoothStep(double t) {
  if (t <= 0) return 0;
  if (t >= 1) return 1;
  return t * t * (3 - 2 * t);
}

// Per frame: pose, footprint box (map and world), median pixel footprint.
struct FrameGeometry {
  bool usable = false;
  Eigen::Matrix3d cam_from_world = Eigen::Matrix3d::Identity();
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double map_x_min = 0, map_y_min = 0, map_x_max = 0, map_y_max = 0;
  terrain::Bounds2d world_box;
  double pixel_footprint_m = kNan;
  std::vector<double> footprint_samples;  // for the GSD
  std::vector<Eigen::Vector2d> hull_map;  // convex hull of the footprint, map coordinates (E, N)
  std::vector<Eigen::Vector2d> hull_px;   // the same in output cell coordinates (x = col, y = row)
};

// Andrew's monotone chain; counter-clockwise, no repeated end point.
std::vector<Eigen::Vector2d> ConvexHull(std::vector<Eigen::Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  if (p.size() < 3) return p;
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
  };
  std::vector<Eigen::Vector2d> h(2 * p.size());
  size_t k = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(h[k - 2], h[k - 1], p[i]) <= 0) --k;
    h[k++] = p[i];
  }
  for (size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}

// For every row r in [row0, row1): the columns [lo[r], hi[r]] that the
// convex polygon (cell coordinates: x = col, y = row) covers in the band of
// rows [r - m, r + m], widened by m (lo > hi: none). The extreme columns of
// a convex polygon in a band lie on its edges, so walking each edge over the
// rows it spans is exact and O(vertices + rows).
void TileRowIntervals(const std::vector<Eigen::Vector2d>& poly, int row0, int row1, double m,
                      std::vector<double>* lo, std::vector<double>* hi) {
  lo->assign(row1 - row0, std::numeric_limits<double>::max());
  hi->assign(row1 - row0, std::numeric_limits<double>::lowest());
  const size_t n = poly.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d& p = poly[i];
    const Eigen::Vector2d& q = poly[(i + 1) % n];
    const double ya = std::min(p.y(), q.y()), yb = std::max(p.y(), q.y());
    const int r_begin = std::max(row0, static_cast<int>(std::ceil(ya - m)));
    const int r_end = std::min(row1 - 1, static_cast<int>(std::floor(yb + m)));
    const double dy = q.y() - p.y();
    auto x_at = [&](double y) { return dy == 0 ? p.x() : p.x() + (y - p.y()) / dy * (q.x() - p.x()); };
    for (int r = r_begin; r <= r_end; ++r) {
      double xa, xb;
      if (dy == 0) {
        xa = p.x();
        xb = q.x();
      } else {
        xa = x_at(std::clamp(r - m, ya, yb));
        xb = x_at(std::clamp(r + m, ya, yb));
      }
      double& l = (*lo)[r - row0];
      double& h = (*hi)[r - row0];
      l = std::min(l, std::min(xa, xb) - m);
      h = std::max(h, std::max(xa, xb) + m);
    }
  }
}

// Terrain::Height with an inlined fast path for cells whose four corners
// have data (the same bilinear interpolation), for the per-cell loop.
class TerrainSampler {
 public:
  explicit TerrainSampler(const terrain::Terrain& t)
      : t_(t), g_(t.geometry()), h_(t.heights().data()), inv_cell_(1.0 / t.geometry().cell_m) {}
  double Height(double x, double y) const {
    const double u = (x - g_.x0_m) * inv_cell_, v = (y - g_.y0_m) * inv_cell_;
    if (u >= 0 && v >= 0 && u < g_.cols - 1 && v < g_.rows - 1) {
      const int c = static_cast<int>(u), r = static_cast<int>(v);
      const double fx = u - c, fy = v - r;
      const float* p = h_ + static_cast<size_t>(r) * g_.cols + c;
      const float a = p[0], b = p[1], cc = p[g_.cols], d = p[g_.cols + 1];
      if (!std::isnan(a + b + cc + d))
        return (1 - fy) * ((1 - fx) * a + fx * b) + fy * ((1 - fx) * cc + fx * d);
    }
    return t_.Height(x, y);
  }

 private:
  const terrain::Terrain& t_;
  const terrain::GridGeometry& g_;
  const float* h_;
  double inv_cell_;
};

// Ground point of the viewing ray through `pixel`.
bool GroundHit(const CameraModel& camera, const Rigid3d& world_from_cam, const terrain::Terrain& terrain,
               const Eigen::Vector2d& pixel, Eigen::Vector3d* hit) {
  const Eigen::Vector3d ray = world_from_cam.rotation * camera.Unproject(pixel);
  if (!(ray.z() < 0)) return false;
  return terrain.IntersectRay(world_from_cam.translation, ray, hit);
}

std::vector<double> PixelFootprints(const CameraModel& camera, const Rigid3d& world_from_cam,
                                    const terrain::Terrain& terrain) {
  std::vector<double> out;
  for (int j = 0; j < kGsdGrid; ++j) {
    for (int i = 0; i < kGsdGrid; ++i) {
      const Eigen::Vector2d p((0.1 + 0.8 * i / (kGsdGrid - 1)) * camera.width,
                              (0.1 + 0.8 * j / (kGsdGrid - 1)) * camera.height);
      Eigen::Vector3d x0, x1, x2;
      if (!GroundHit(camera, world_from_cam, terrain, p, &x0) ||
          !GroundHit(camera, world_from_cam, terrain, p + Eigen::Vector2d(kGsdStepPx, 0), &x1) ||
          !GroundHit(camera, world_from_cam, terrain, p + Eigen::Vector2d(0, kGsdStepPx), &x2)) {
        continue;
      }
      const Eigen::Vector3d a = x1 - x0, b = x2 - x0;
      const double area = std::abs(a.x() * b.y() - a.y() * b.x()) / (kGsdStepPx * kGsdStepPx);
      if (area > 0 && std::isfinite(area)) out.push_back(std::sqrt(area));
    }
  }
  return out;
}

FrameGeometry ComputeFrameGeometry(const CameraModel& camera, const Rigid3d& world_from_cam,
                                   const terrain::Terrain& terrain, const MapProjection& proj,
                                   double max_tan) {
  FrameGeometry g;
  if (!FinitePose(world_from_cam)) return g;
  const Eigen::Vector3d axis = world_from_cam.rotation * Eigen::Vector3d::UnitZ();
  if (!(axis.z() < -0.2)) return g;  // not looking down (more than ~78 deg off nadir)
  const Eigen::Vector3d c = world_from_cam.translation;
  const double z_floor = terrain.min_height_m();
  if (!(c.z() > z_floor)) return g;
  g.cam_from_world = world_from_cam.rotation.conjugate().toRotationMatrix();
  g.centre = c;

  // Border rays, limited to the view cone the ortho uses.
  std::vector<Eigen::Vector3d> ground;
  const int n = kBorderRaysPerEdge;
  for (int k = 0; k < 4 * n; ++k) {
    const int side = k / n, j = k % n;
    const double t = static_cast<double>(j) / n;
    const double w = camera.width - 1.0, h = camera.height - 1.0;
    Eigen::Vector2d px;
    switch (side) {
      case 0:
        px = {t * w, 0};
        break;
      case 1:
        px = {w, t * h};
        break;
      case 2:
        px = {w - t * w, h};
        break;
      default:
        px = {0, h - t * h};
        break;
    }
    Eigen::Vector3d ray = world_from_cam.rotation * camera.Unproject(px);
    const double horiz = std::hypot(ray.x(), ray.y());
    if (!(ray.z() < 0) || horiz > max_tan * -ray.z()) {
      const double s = horiz > 0 ? max_tan / horiz : 0;
      ray = Eigen::Vector3d(ray.x() * s, ray.y() * s, -1.0);
    }
    Eigen::Vector3d hit;
    if (!terrain.IntersectRay(c, ray, &hit)) {
      // Off the terrain: the lowest terrain height gives the farthest reach.
      const double t_plane = (c.z() - z_floor) / -ray.z();
      hit = c + t_plane * ray;
    }
    ground.push_back(hit);
  }
  g.world_box = {std::numeric_limits<double>::max(), std::numeric_limits<double>::max(),
                 std::numeric_limits<double>::lowest(), std::numeric_limits<double>::lowest()};
  g.map_x_min = g.map_y_min = std::numeric_limits<double>::max();
  g.map_x_max = g.map_y_max = std::numeric_limits<double>::lowest();
  std::vector<Eigen::Vector2d> ground_map;
  for (const Eigen::Vector3d& p : ground) {
    g.world_box.x_min_m = std::min(g.world_box.x_min_m, p.x());
    g.world_box.y_min_m = std::min(g.world_box.y_min_m, p.y());
    g.world_box.x_max_m = std::max(g.world_box.x_max_m, p.x());
    g.world_box.y_max_m = std::max(g.world_box.y_max_m, p.y());
    const Eigen::Vector2d en = proj.WorldToMap(p);
    ground_map.push_back(en);
    g.map_x_min = std::min(g.map_x_min, en.x());
    g.map_y_min = std::min(g.map_y_min, en.y());
    g.map_x_max = std::max(g.map_x_max, en.x());
    g.map_y_max = std::max(g.map_y_max, en.y());
  }
  g.hull_map = ConvexHull(ground_map);
  g.footprint_samples = PixelFootprints(camera, world_from_cam, terrain);
  g.pixel_footprint_m = Median(g.footprint_samples);
  g.usable = std::isfinite(g.map_x_min) && std::isfinite(g.map_x_max);
  return g;
}

// A decoded, pre-processed frame (BGR, 8-bit, the camera's size).
struct PreparedFrame {
  cv::Mat bgr;
  FrameImage source;  // keeps the loader's buffer alive when bgr aliases it
};

struct Tile {
  int col0 = 0, row0 = 0, col1 = 0,
      row1 = 0;                       // cells [col0, col1) x [row0, row1)
  double centre_x = 0, centre_y = 0;  // map coordinates
  std::vector<int> frames;            // candidate frames
};

// A candidate frame of a tile, flattened for the per-cell loop: its pose
// (cam_from_world rotation, centre), pixels and gain.
struct Candidate : internal::FramePose {
  int frame = 0;
  const uint8_t* pixels = nullptr;
  size_t stride = 0;
  float inv_gain = 1;
};

using Projection = internal::PixelPos;

class Resampler {
 public:
  Resampler(const CameraModel& camera, const FrameImage& mask, int margin_px, const IlluminationModel& light)
      : cam_(camera), mask_(mask), proj_(camera, margin_px) {
    const double r2_limit = proj_.r2_limit();
    vig_scale_ = (kVignetteLut - 1) / r2_limit;
    inv_vignetting_.resize(kVignetteLut + 1);
    for (int i = 0; i <= kVignetteLut; ++i) {
      inv_vignetting_[i] =
          static_cast<float>(1.0 / light.Vignetting(std::min(i, kVignetteLut - 1) / vig_scale_));
    }
    // Linear value of a fractional sRGB code (1/16 level steps).
    for (int i = 0; i <= 255 * 16; ++i) {
      const double s = i / (16.0 * 255.0);
      lin16_[i] = static_cast<float>(s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4));
    }
    to_srgb_ = LinearToSrgb8Table();
  }

  bool Project(const Candidate& c, double x, double y, double z, Projection* out) const {
    if (!proj_.Project(c, x, y, z, out)) return false;
    return mask_.empty() || Unmasked(out->u, out->v);
  }

  // All four bilinear taps of (u, v) are usable pixels of the mask.
  bool Unmasked(double u, double v) const {
    const int x0 = std::min(static_cast<int>(u), cam_.width - 2),
              y0 = std::min(static_cast<int>(v), cam_.height - 2);
    const uint8_t* r0 = mask_.Row(y0) + x0;
    const uint8_t* r1 = mask_.Row(y0 + 1) + x0;
    return r0[0] && r0[1] && r1[0] && r1[1];
  }

  // Distance (px) of a projection from the usable image border.
  double EdgeDistancePx(const Projection& p) const { return proj_.EdgeDistancePx(p); }

  // Bilinear BGR sample at (u, v) in fixed point: the position in 1/256 px
  // (the weights' error < 0.002 px), weights summing to 2^16, the result
  // per channel (B, G, R) as the sRGB code in 1/16 levels (rounded), the
  // index of lin16_. Positions at the last column / row take the last pixel.
  void Taps16(const Candidate& c, double u, double v, int s16[3]) const {
    const int ui = static_cast<int>(u * 256.0 + 0.5), vi = static_cast<int>(v * 256.0 + 0.5);
    int x0 = ui >> 8, y0 = vi >> 8, wx = ui & 255, wy = vi & 255;
    if (x0 > cam_.width - 2) {
      x0 = cam_.width - 2;
      wx = 256;
    }
    if (y0 > cam_.height - 2) {
      y0 = cam_.height - 2;
      wy = 256;
    }
    const uint8_t* q0 = c.pixels + static_cast<size_t>(y0) * c.stride + 3 * static_cast<size_t>(x0);
    const uint8_t* q1 = q0 + c.stride;
    const int w00 = (256 - wx) * (256 - wy), w10 = wx * (256 - wy), w01 = (256 - wx) * wy, w11 = wx * wy;
    for (int ch = 0; ch < 3; ++ch) {
      // 16 x sum / 2^16, rounded.
      s16[ch] = (w00 * q0[ch] + w10 * q0[3 + ch] + w01 * q1[ch] + w11 * q1[3 + ch] + 2048) >> 12;
    }
  }

  // Bilinear BGR sample -> linear RGB, normalised for gain and vignetting.
  void Sample(const Candidate& c, const Projection& p, float rgb[3]) const {
    int s16[3];
    Taps16(c, p.u, p.v, s16);
    const float k = c.inv_gain * inv_vignetting_[VignetteIndex(p.r2)];
    for (int ch = 0; ch < 3; ++ch) rgb[2 - ch] = lin16_[s16[ch]] * k;  // BGR -> RGB
  }

  // A row of n cells of frame c at positions start + k step (k = 0 .. n - 1),
  // sampled and encoded as Sample and ToSrgb do (the same arithmetic, the
  // same bytes), written as RGBA (alpha 255). r2 is linear along the row, so
  // when the vignetting table index is the same at both ends (almost always:
  // 1024 steps over the image) gain x vignetting is one factor for the row.
  void SampleRowToSrgb(const Candidate& c, const Projection& start, const Projection& step, int n,
                       uint8_t* o) const {
    const double r2_end = start.r2 + (n - 1) * step.r2;
    const double r2_lo = std::min(start.r2, r2_end), r2_hi = std::max(start.r2, r2_end);
    const int vi_lo = VignetteIndex(r2_lo * (1 - 1e-12) - 1e-300),
              vi_hi = VignetteIndex(r2_hi * (1 + 1e-12) + 1e-300);
    const float k_row = c.inv_gain * inv_vignetting_[VignetteIndex(start.r2)];
    const bool k_const = vi_lo == vi_hi;
    for (int i = 0; i < n; ++i, o += 4) {
      const double k = i;
      int s16[3];
      Taps16(c, start.u + k * step.u, start.v + k * step.v, s16);
      const float kv = k_const ? k_row : c.inv_gain * inv_vignetting_[VignetteIndex(start.r2 + k * step.r2)];
      o[0] = ToSrgb(lin16_[s16[2]] * kv);  // BGR -> RGB
      o[1] = ToSrgb(lin16_[s16[1]] * kv);
      o[2] = ToSrgb(lin16_[s16[0]] * kv);
      o[3] = 255;
    }
  }

  int VignetteIndex(double r2) const { return std::min(kVignetteLut, static_cast<int>(r2 * vig_scale_)); }

  // Linear -> sRGB code: 0 at or below 0 (and NaN), 255 at or above 1 (the
  // table's ends), without branches.
  uint8_t ToSrgb(float linear) const {
    float l = linear > 0.0f ? linear : 0.0f;
    l = l < 1.0f ? l : 1.0f;
    return to_srgb_[static_cast<int>(l * 65535.0f + 0.5f)];
  }

 private:
  const CameraModel& cam_;
  const FrameImage& mask_;
  internal::PointProjector proj_;
  double vig_scale_;
  std::vector<float> inv_vignetting_;
  float lin16_[255 * 16 + 1];
  const uint8_t* to_srgb_;
};

}  // namespace

template <typename T>
void* ZeroPageAllocator<T>::AllocateZeroPages(size_t bytes) {
  return internal::MapHugePages(bytes);
}

template <typename T>
void ZeroPageAllocator<T>::FreeZeroPages(void* p, size_t bytes) {
  internal::UnmapHugePages(p, bytes);
}

template struct ZeroPageAllocator<uint8_t>;

std::string OrthoOptions::Validate() const {
  std::ostringstream e;
  if (!(gsd_m >= 0) || !std::isfinite(gsd_m) || gsd_m > 100)
    e << "gsd_m must be in [0, 100] m (0 = auto)";
  else if (epsg < 0 || epsg > 32767)
    e << "epsg must be 0 (UTM of the origin) or an EPSG code";
  else if (tile_px < 16 || tile_px > 8192)
    e << "tile_px must be in [16, 8192]";
  else if (!(feather_px >= 0 && feather_px <= 1000))
    e << "feather_px must be in [0, 1000] px";
  else if (!(min_view_cos > 0 && min_view_cos <= 1))
    e << "min_view_cos must be in (0, 1]";
  else if (image_margin_px < 0 || image_margin_px > 1000)
    e << "image_margin_px must be in [0, 1000] px";
  else if (max_cached_frames < 1 || max_cached_frames > 100000)
    e << "max_cached_frames must be in [1, 100000]";
  else if (threads < 0 || threads > 1024)
    e << "threads must be in [0, 1024] (0 = all)";
  else if (max_output_pixels < 1)
    e << "max_output_pixels must be positive";
  else if (std::string t = tiff.Validate(); !t.empty())
    e << "tiff: " << t;
  else if (std::string i = illumination.Validate(); !i.empty())
    e << "illumination: " << i;
  else if (!(tile_cache_tolerance_gsd >= 0 && tile_cache_tolerance_gsd <= 100))
    e << "tile_cache_tolerance_gsd must be in [0, 100] px";
  else if (!(tile_cache_gain_tolerance >= 0 && tile_cache_gain_tolerance <= 1))
    e << "tile_cache_gain_tolerance must be in [0, 1]";
  else if (tile_cache && tile_px != 2 * tiff.tile_size_px)
    e << "tile_px must be 2 x tiff.tile_size_px with a tile_cache";
  return e.str();
}

std::string OrthoReport::Summary() const {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(4);
  s << "ortho: " << width << " x " << height << " px at " << gsd_m << " m, EPSG:" << geo.epsg << " ("
    << crs_name << ")\n";
  s.precision(3);
  s << "  frames: " << frames_in << " in, " << frames_skipped << " skipped, " << frames_used << " used, "
    << frame_loads << " loads, " << frames_blurred << " pre-blurred, at most " << band_frames_max
    << " per band, " << frames_alive_max << " alive at once, " << frames_live_max
    << " needed before and after a tile (the cache that decodes each once); bands rendered " << band_group
    << " at a time with a cache of " << cache_frames << ", simulated loads " << frame_loads_simulated
    << " (one band at a time " << frame_loads_simulated_band << ")\n";
  s << "  tiles: " << tiles_processed << " of " << tiles << "; coverage " << 100.0 * coverage
    << " % of the grid, " << (cells_covered ? 100.0 * cells_fast_path / cells_covered : 0.0)
    << " % of the cells by single-frame blocks, " << (cells_covered ? 100.0 * cells_pair_path / cells_covered : 0.0)
    << " % by two-frame blocks (" << (cells_covered ? 100.0 * cells_pair_faded / cells_covered : 0.0)
    << " % with an edge fade); " << (cells_covered ? 100.0 * cells_interpolated / cells_covered : 0.0)
    << " % interpolated, " << blocks_exact_fallback << " blocks projected per cell (check > "
    << internal::kMaxInterpolationErrorPx << " px)\n";
  s << "  illumination: " << illumination.samples << " samples, " << illumination.observations
    << " observations, log-intensity rms " << illumination.rms_log_before << " -> "
    << illumination.rms_log_after;
  if (!illumination.vignetting.empty()) {
    s << ", vignetting at the corner-ish r=0.7: " << illumination.Vignetting(0.49);
  }
  s << "\n  wall (cpu) s: geometry " << geometry_s << " (" << geometry_cpu_s << "), illumination "
    << illumination_s << " (" << illumination_cpu_s << "), tiles " << tiles_s << " (" << tiles_cpu_s
    << "), write " << write_s << " (" << write_cpu_s << "), total " << total_s << " (" << total_cpu_s << ")";
  return s.str();
}

double EstimateGsd(const CameraModel& camera, const std::vector<Rigid3d>& world_from_cam,
                   const terrain::Terrain& terrain) {
  std::vector<std::vector<double>> per_frame(world_from_cam.size());
  internal::ParallelFor(static_cast<long>(world_from_cam.size()), 0, 1, [&](long i) {
    if (FinitePose(world_from_cam[i])) per_frame[i] = PixelFootprints(camera, world_from_cam[i], terrain);
  });
  std::vector<double> all;
  for (const auto& v : per_frame) all.insert(all.end(), v.begin(), v.end());
  return Median(all);
}

namespace {

// Receives the output grid once it is known, then the rendered rows in
// bands, top to bottom: rows [row0, row0 + rows) of the full width, RGBA
// (and the source map when options.keep_source_map, else nullptr).
struct OrthoSink {
  std::function<void(const io::GeoTransform& geo, int width, int height)> grid;
  std::function<void(int row0, int rows, const uint8_t* rgba, const int32_t* source)> band;
  // With a tile cache (instead of band): the band's rows as encoded tiles
  // (GeoTiffStreamWriter::AppendEncodedRows); may be empty (nothing written).
  std::function<void(int row0, int rows, const std::vector<io::GeoTiffStreamWriter::EncodedTile>& level0,
                     const std::vector<io::GeoTiffStreamWriter::EncodedTile>& level1,
                     const uint8_t* level1_pixels)>
      encoded_band;
};

// Band buffers kept between the orthos of a process (a stream's previews
// and passes, then its final ortho; a bench's runs), all zero: a fresh
// buffer's pages are faulted in and zeroed by the kernel on first touch
// (two ~20 MB buffers on the 84-frame road flight), a pooled one was
// cleared by the last ortho where it wrote. The largest kMaxPooled are
// kept (one ortho's two bands).
class BandBufferPool {
 public:
  static BandBufferPool& Instance() {
    static BandBufferPool pool;
    return pool;
  }
  // An all-zero buffer of at least `bytes` (its size() may be larger).
  PixelBuffer Take(size_t bytes) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      int best = -1;  // the smallest pooled buffer that is large enough
      for (int i = 0; i < static_cast<int>(free_.size()); ++i) {
        if (free_[i].size() >= bytes && (best < 0 || free_[i].size() < free_[best].size())) best = i;
      }
      if (best >= 0) {
        PixelBuffer b = std::move(free_[best]);
        free_.erase(free_.begin() + best);
        return b;
      }
    }
    PixelBuffer b;
    b.resize(bytes);  // fresh zero pages
    return b;
  }
  // Takes back an all-zero buffer.
  void Give(PixelBuffer&& b) {
    std::lock_guard<std::mutex> lock(mu_);
    free_.push_back(std::move(b));
    std::sort(free_.begin(), free_.end(),
              [](const PixelBuffer& x, const PixelBuffer& y) { return x.size() > y.size(); });
    if (free_.size() > kMaxPooled) free_.resize(kMaxPooled);
  }

 private:
  static constexpr size_t kMaxPooled = 2;
  std::mutex mu_;
  std::vector<PixelBuffer> free_;
};

// ---------------------------------------------------------------------------
// Tile cache fingerprints (tile_cache.h).

// FNV-1a over the bytes of the values given.
class Fnv {
 public:
  template <typename T>
  Fnv& Add(const T& v) {
    const unsigned char* p = reinterpret_cast<const unsigned char*>(&v);
    for (size_t i = 0; i < sizeof(T); ++i) h_ = (h_ ^ p[i]) * 1099511628211ull;
    return *this;
  }
  uint64_t value() const { return h_; }

 private:
  uint64_t h_ = 1469598103934665603ull;
};

// The options and camera parameters that change a tile's pixels.
uint64_t OptionsHash(const OrthoOptions& o, const CameraModel& cam, const FrameImage& mask) {
  Fnv h;
  h.Add(o.tile_px).Add(o.feather_px).Add(o.pre_blur).Add(o.min_view_cos).Add(o.image_margin_px);
  h.Add(o.block_fast_path).Add(o.interpolate_blocks).Add(o.illumination.enabled);
  h.Add(o.tiff.tile_size_px).Add(o.tiff.deflate_level).Add(o.tiff.predictor);
  h.Add(cam.width).Add(cam.height).Add(cam.fx).Add(cam.fy).Add(cam.cx).Add(cam.cy);
  h.Add(cam.k1).Add(cam.k2).Add(cam.p1).Add(cam.p2);
  h.Add(mask.width).Add(mask.height);
  for (int y = 0; y < mask.height; ++y) {
    const uint8_t* r = mask.Row(y);
    for (int x = 0; x < mask.width; ++x) h.Add(r[x]);
  }
  return h.value();
}

struct FingerprintContext {
  const CameraModel& camera;
  const terrain::Terrain& terrain;
  const MapProjection& proj;
  const io::GeoTransform& geo;
  double gsd;
  int tile_px;
  double max_tan;
  double tolerance_gsd;
  double gain_tolerance;
};

// World points of the kTerrainSamples^2 sample grid of a tile (cell
// centres of a regular grid over it), at the given heights (NaN: none).
std::vector<Eigen::Vector3d> SamplePoints(const FingerprintContext& c, const Tile& t,
                                          const std::vector<float>& heights) {
  constexpr int ns = TileFingerprint::kTerrainSamples;
  std::vector<Eigen::Vector3d> out(ns * ns);
  const double mid = 0.5 * (c.terrain.min_height_m() + c.terrain.max_height_m());
  for (int j = 0; j < ns; ++j) {
    for (int i = 0; i < ns; ++i) {
      const double col = t.col0 + (i + 0.5) / ns * (t.col1 - t.col0);
      const double row = t.row0 + (j + 0.5) / ns * (t.row1 - t.row0);
      const Eigen::Vector2d en(c.geo.x_min_m + col * c.gsd, c.geo.y_max_m - row * c.gsd);
      Eigen::Vector3d w = c.proj.MapToWorld(en, mid);
      w.z() = heights.empty() ? c.terrain.Height(w.x(), w.y()) : heights[j * ns + i];
      out[j * ns + i] = w;
    }
  }
  return out;
}

TileFingerprint MakeFingerprint(const FingerprintContext& c, const Tile& t, uint64_t hash,
                                const std::vector<Rigid3d>& world_from_cam, const IlluminationModel& light,
                                const std::vector<float>& blur_sigma) {
  TileFingerprint fp;
  fp.options_hash = hash;
  fp.cols = t.col1 - t.col0;
  fp.rows = t.row1 - t.row0;
  for (int f : t.frames) {
    TileFingerprint::Frame fr;
    fr.index = f;
    fr.world_from_cam = world_from_cam[f];
    fr.gain = light.gain[f];
    fr.blur_sigma = blur_sigma[f];
    fp.frames.push_back(fr);
  }
  fp.vignetting = light.vignetting;
  for (const Eigen::Vector3d& p : SamplePoints(c, t, {}))
    fp.terrain_heights.push_back(static_cast<float>(p.z()));
  return fp;
}

// Whether a tile rendered with `old` may stand for one rendered with `now`
// (tile_cache.h): same options, frames, and poses / gains / vignetting /
// terrain within the tolerances.
// Why a cached tile cannot stand for a new render (kNone: it can).
enum class CacheMiss { kNone, kAbsent, kOptions, kFrames, kPose, kGain, kTerrain };

CacheMiss FingerprintMatches(const FingerprintContext& c, const Tile& t, const TileFingerprint& old,
                             const TileFingerprint& now, const std::vector<Rigid3d>& world_from_cam) {
  if (old.options_hash != now.options_hash) return CacheMiss::kOptions;
  if (old.frames.size() != now.frames.size() || old.cols != now.cols || old.rows != now.rows)
    return CacheMiss::kFrames;
  for (size_t q = 0; q < now.frames.size(); ++q) {
    const TileFingerprint::Frame &a = old.frames[q], &b = now.frames[q];
    if (a.index != b.index) return CacheMiss::kFrames;
    if (!(std::abs(b.gain / a.gain - 1.0) <= c.gain_tolerance)) return CacheMiss::kGain;
    if (!(std::abs(b.blur_sigma - a.blur_sigma) <= 0.05f)) return CacheMiss::kPose;
  }
  // Vignetting correction over the image (r^2 up to the corners, ~1).
  {
    IlluminationModel va, vb;
    va.vignetting = old.vignetting;
    vb.vignetting = now.vignetting;
    if (va.vignetting.size() != vb.vignetting.size()) return CacheMiss::kGain;
    double r2_corner = 0;
    for (const Eigen::Vector2d& px :
         {Eigen::Vector2d(0, 0), Eigen::Vector2d(c.camera.width, c.camera.height)}) {
      r2_corner = std::max(r2_corner, c.camera.PixelToNormalized(px).squaredNorm());
    }
    for (int k = 0; k <= 8; ++k) {
      const double r2 = r2_corner * k / 8.0;
      if (!(std::abs(vb.Vignetting(r2) / va.Vignetting(r2) - 1.0) <= c.gain_tolerance))
        return CacheMiss::kGain;
    }
  }
  const double tol_m = c.tolerance_gsd * c.gsd;
  const std::vector<Eigen::Vector3d> pts = SamplePoints(c, t, now.terrain_heights);
  // Normalised image radius^2 beyond which a point is outside the frame.
  double r2_max = 0;
  for (const Eigen::Vector2d& px :
       {Eigen::Vector2d(0, 0), Eigen::Vector2d(c.camera.width, c.camera.height)}) {
    r2_max = std::max(
        r2_max, Eigen::Vector2d((px.x() - c.camera.cx) / c.camera.fx, (px.y() - c.camera.cy) / c.camera.fy)
                    .squaredNorm());
  }
  r2_max *= 1.2;
  std::vector<double> tan_max(pts.size(), 0.0);
  for (size_t q = 0; q < now.frames.size(); ++q) {
    const Rigid3d& pa = old.frames[q].world_from_cam;
    const Rigid3d& pb = world_from_cam[now.frames[q].index];
    const Eigen::Matrix3d ra = pa.rotation.conjugate().toRotationMatrix();
    const Eigen::Matrix3d rb = pb.rotation.conjugate().toRotationMatrix();
    for (size_t s = 0; s < pts.size(); ++s) {
      if (!std::isfinite(pts[s].z())) continue;
      const Eigen::Vector3d xa = ra * (pts[s] - pa.translation), xb = rb * (pts[s] - pb.translation);
      if (!(xb.z() > 1e-6)) continue;
      const Eigen::Vector2d nb = xb.head<2>() / xb.z();
      if (nb.squaredNorm() > r2_max) continue;  // not seen by the frame (new pose)
      if (!(xa.z() > 1e-6)) return CacheMiss::kPose;
      const Eigen::Vector2d na = xa.head<2>() / xa.z();
      // Ground shift: image shift (normalised) times the depth.
      if (!((na - nb).norm() * xb.z() <= tol_m)) return CacheMiss::kPose;
      const Eigen::Vector3d d = pts[s] - pb.translation;
      const double vertical = std::max(1e-6, -d.z());
      tan_max[s] = std::min(c.max_tan, std::max(tan_max[s], std::hypot(d.x(), d.y()) / vertical));
    }
  }
  // Terrain: a height change dz moves a point's image by dz tan(view angle).
  for (size_t s = 0; s < pts.size(); ++s) {
    const float ha = old.terrain_heights[s], hb = now.terrain_heights[s];
    if (std::isnan(ha) != std::isnan(hb)) return CacheMiss::kTerrain;
    if (std::isnan(ha)) continue;
    if (!(std::abs(hb - ha) * std::max(tan_max[s], 0.02) <= tol_m)) return CacheMiss::kTerrain;
  }
  return CacheMiss::kNone;
}

// The render order of the tiles (indices band * tiles_x + column) in groups
// of `group` bands, top to bottom: within a group column by column (even
// groups west to east, odd ones back), down and up a column alternately.
// group 1: bands top to bottom, serpentine. A group's bands are rendered
// together (one work list), so a frame that spans several bands is used
// by all of them while it is cached.
std::vector<int> TileRenderOrder(int tiles_x, int num_bands, int group) {
  std::vector<int> order;
  order.reserve(static_cast<size_t>(tiles_x) * num_bands);
  for (int g = 0; g * group < num_bands; ++g) {
    const int band0 = g * group, bands = std::min(group, num_bands - band0);
    for (int step = 0; step < tiles_x; ++step) {
      const int k = g % 2 == 0 ? step : tiles_x - 1 - step;
      for (int h = 0; h < bands; ++h) {
        const int band = band0 + (step % 2 == 0 ? h : bands - 1 - h);
        order.push_back(band * tiles_x + k);
      }
    }
  }
  return order;
}

// Per frame the positions in `order` of the tiles that need it, increasing.
std::vector<std::vector<uint32_t>> FrameUses(const std::vector<Tile>& tiles, const std::vector<int>& order,
                                             size_t num_frames) {
  std::vector<std::vector<uint32_t>> uses(num_frames);
  for (size_t p = 0; p < order.size(); ++p) {
    for (int f : tiles[static_cast<size_t>(order[p])].frames) uses[f].push_back(static_cast<uint32_t>(p));
  }
  return uses;
}

// Decodes of a cache of `capacity` frames that evicts the frame needed
// furthest ahead (Belady) on one thread, tile by tile in `order`: the
// frames of the tile being rendered stay, frames not needed again go first.
size_t SimulatedLoads(const std::vector<Tile>& tiles, const std::vector<int>& order,
                      const std::vector<std::vector<uint32_t>>& uses, size_t capacity) {
  constexpr uint32_t kNever = std::numeric_limits<uint32_t>::max();
  std::vector<size_t> next(uses.size(), 0);  // per frame: index in uses of its next use
  std::vector<int> cached;
  std::vector<char> in_cache(uses.size(), 0);
  std::vector<size_t> tile_of(uses.size(), 0);  // per frame: 1 + the last tile position that needs it
  size_t loads = 0;
  for (size_t p = 0; p < order.size(); ++p) {
    const std::vector<int>& fr = tiles[static_cast<size_t>(order[p])].frames;
    for (int f : fr) {
      ++next[f];
      tile_of[f] = p + 1;
      if (!in_cache[f]) {
        in_cache[f] = 1;
        cached.push_back(f);
        ++loads;
      }
    }
    while (cached.size() > capacity) {
      // The frame needed furthest ahead, not one of this tile's.
      size_t victim = cached.size();
      uint32_t far = 0;
      for (size_t c = 0; c < cached.size(); ++c) {
        const int f = cached[c];
        const uint32_t u = next[f] < uses[f].size() ? uses[f][next[f]] : kNever;
        if (tile_of[f] == p + 1) continue;
        if (victim == cached.size() || u > far) {
          victim = c;
          far = u;
        }
      }
      if (victim == cached.size()) break;  // the tile alone exceeds the cache
      in_cache[cached[victim]] = 0;
      cached.erase(cached.begin() + static_cast<long>(victim));
    }
  }
  return loads;
}

// The ortho stage up to the pixels; sink.band runs on another thread, one
// band behind the rendering (bands in order). `sink_s` / `sink_cpu_s` get the
// wall and CPU time of the sink work left after the last band (the caller
// books it).
void RenderOrtho(const FrameSource& frames, const CameraModel& camera,
                 const std::vector<Rigid3d>& world_from_cam, const terrain::Terrain& terrain,
                 const LocalFrame& frame, const OrthoOptions& options, const OrthoSink& sink,
                 OrthoReport* report_out, double* sink_s, double* sink_cpu_s,
                 const std::vector<bool>* settled = nullptr) {
  Timer total_timer;
  const double cpu_start = CpuSeconds();
  double cpu_mark = cpu_start;
  auto cpu_lap = [&cpu_mark]() {
    const double now = CpuSeconds(), d = now - cpu_mark;
    cpu_mark = now;
    return d;
  };
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("OrthoOptions: " + e);
  if (std::string e = camera.Validate(); !e.empty()) throw OptionsError("ComputeOrthophoto: camera: " + e);
  if (camera.width < 2 || camera.height < 2)
    throw OptionsError("ComputeOrthophoto: camera smaller than 2x2 px");
  if (!frames.load) throw OptionsError("ComputeOrthophoto: the frame source has no loader");
  if (world_from_cam.size() != frames.num_frames) {
    throw OptionsError("ComputeOrthophoto: " + std::to_string(world_from_cam.size()) + " poses for " +
                       std::to_string(frames.num_frames) + " frames");
  }
  if (terrain.empty() || terrain.NumValidCells() == 0) throw OptionsError("ComputeOrthophoto: empty terrain");
  if (!frames.mask.empty() && (frames.mask.width != camera.width || frames.mask.height != camera.height ||
                               frames.mask.channels != 1)) {
    throw OptionsError(
        "ComputeOrthophoto: the camera mask must be 1 channel "
        "of the camera's size");
  }
  if (settled && settled->size() != world_from_cam.size()) {
    throw OptionsError("UpdateOrthoTileCache: " + std::to_string(settled->size()) + " settled flags for " +
                       std::to_string(world_from_cam.size()) + " poses");
  }
  OrthoTileCache* const tcache = options.tile_cache;
  const int threads = options.threads > 0 ? options.threads : omp_get_max_threads();
  const size_t n = world_from_cam.size();
  OrthoReport report;
  report.frames_in = n;
  const MapProjection proj(frame, options.epsg);
  report.crs_name = proj.name();

  // 1. Frame geometry.
  Timer timer;
  const double max_tan = std::sqrt(1.0 / (options.min_view_cos * options.min_view_cos) - 1.0);
  std::vector<FrameGeometry> geometry(n);
  internal::ParallelFor(static_cast<long>(n), threads, 1, [&](long i) {
    geometry[i] = ComputeFrameGeometry(camera, world_from_cam[i], terrain, proj, max_tan);
  });
  std::vector<double> footprints;
  for (const FrameGeometry& g : geometry) {
    if (!g.usable) {
      ++report.frames_skipped;
      continue;
    }
    footprints.insert(footprints.end(), g.footprint_samples.begin(), g.footprint_samples.end());
  }
  if (report.frames_skipped == n)
    throw OptionsError("ComputeOrthophoto: no frame has a usable pose over the terrain");

  // 2. Output grid.
  double gsd = options.gsd_m;
  if (gsd <= 0) {
    gsd = Median(footprints);
    if (!std::isfinite(gsd))
      throw OptionsError("ComputeOrthophoto: no frame ray hits the terrain (GSD unknown)");
    const double median = gsd;
    gsd = QuantiseGsd(median);
    // Hysteresis with a tile cache: the cached grid's GSD while the median
    // stays near it (a growing flight does not flip the quantum).
    const double cached = tcache ? tcache->grid_gsd_m() : 0.0;
    if (cached > 0 && std::abs(std::log2(median / cached)) * kGsdStepsPerOctave <= kGsdHysteresisSteps)
      gsd = cached;
  }
  if (tcache) tcache->SetGridGsd(gsd);
  double x_min = std::numeric_limits<double>::max(), y_min = x_min;
  double x_max = std::numeric_limits<double>::lowest(), y_max = x_max;
  for (const FrameGeometry& g : geometry) {
    if (!g.usable) continue;
    x_min = std::min(x_min, g.map_x_min);
    y_min = std::min(y_min, g.map_y_min);
    x_max = std::max(x_max, g.map_x_max);
    y_max = std::max(y_max, g.map_y_max);
  }
  {
    // Within the terrain's extent (its outline, mapped).
    const terrain::Bounds2d t = terrain.geometry().Extent();
    double tx_min = std::numeric_limits<double>::max(), ty_min = tx_min;
    double tx_max = std::numeric_limits<double>::lowest(), ty_max = tx_max;
    for (int k = 0; k <= 16; ++k) {
      const double f = k / 16.0;
      for (const Eigen::Vector3d& p :
           {Eigen::Vector3d(t.x_min_m + f * (t.x_max_m - t.x_min_m), t.y_min_m, 0),
            Eigen::Vector3d(t.x_min_m + f * (t.x_max_m - t.x_min_m), t.y_max_m, 0),
            Eigen::Vector3d(t.x_min_m, t.y_min_m + f * (t.y_max_m - t.y_min_m), 0),
            Eigen::Vector3d(t.x_max_m, t.y_min_m + f * (t.y_max_m - t.y_min_m), 0)}) {
        const Eigen::Vector2d en = proj.WorldToMap(p);
        tx_min = std::min(tx_min, en.x());
        ty_min = std::min(ty_min, en.y());
        tx_max = std::max(tx_max, en.x());
        ty_max = std::max(ty_max, en.y());
      }
    }
    x_min = std::max(x_min, tx_min);
    y_min = std::max(y_min, ty_min);
    x_max = std::min(x_max, tx_max);
    y_max = std::min(y_max, ty_max);
  }
  if (!(x_min < x_max && y_min < y_max))
    throw OptionsError("ComputeOrthophoto: the frames do not see the terrain");
  // Corners on the global lattice of processing tiles (multiples of tp *
  // gsd in map coordinates): a flight that grows, and a batch run of the
  // same data, keep the grid of its tiles (the tile cache's key).
  // With an explicit GSD and no cache (e.g. a coarse preview, whose
  // lattice would be hundreds of metres) the corner is on the GSD lattice
  // only, as before.
  const int tp = options.tile_px;
  const bool tile_lattice = options.gsd_m <= 0 || tcache;
  const double lattice = tile_lattice ? tp * gsd : gsd;
  const int64_t lat_x0 = static_cast<int64_t>(std::floor(x_min / lattice));
  const int64_t lat_y1 = static_cast<int64_t>(std::ceil(y_max / lattice));
  io::GeoTransform geo;
  geo.epsg = proj.epsg();
  geo.pixel_size_m = gsd;
  geo.x_min_m = static_cast<double>(lat_x0) * (tile_lattice ? tp : 1) * gsd;
  geo.y_max_m = static_cast<double>(lat_y1) * (tile_lattice ? tp : 1) * gsd;
  // The far edges at GSD multiples: the last column / row of tiles may be
  // partial (its extent is part of the cache's fingerprint).
  const double cols_d = std::max(1.0, std::ceil((x_max - geo.x_min_m) / gsd)),
               rows_d = std::max(1.0, std::ceil((geo.y_max_m - y_min) / gsd));
  if (cols_d * rows_d > static_cast<double>(options.max_output_pixels)) {
    std::ostringstream e;
    e << "ComputeOrthophoto: a " << cols_d << " x " << rows_d << " px grid at GSD " << gsd
      << " m exceeds max_output_pixels = " << options.max_output_pixels << " (choose a larger GSD)";
    throw OptionsError(e.str());
  }
  const int width = std::max(1, static_cast<int>(cols_d)), height = std::max(1, static_cast<int>(rows_d));

  // Footprint hulls in cell coordinates (x = col, y = row).
  for (FrameGeometry& g : geometry) {
    for (const Eigen::Vector2d& en : g.hull_map) {
      g.hull_px.emplace_back((en.x() - geo.x_min_m) / gsd - 0.5, (geo.y_max_m - en.y()) / gsd - 0.5);
    }
  }
  // Tiles and their candidate frames: footprint box overlap, then the hull's
  // row intervals within the tile.
  std::vector<Tile> tiles;
  for (int r0 = 0; r0 < height; r0 += tp) {
    for (int c0 = 0; c0 < width; c0 += tp) {
      Tile t;
      t.col0 = c0;
      t.row0 = r0;
      t.col1 = std::min(width, c0 + tp);
      t.row1 = std::min(height, r0 + tp);
      t.centre_x = geo.x_min_m + 0.5 * (t.col0 + t.col1) * gsd;
      t.centre_y = geo.y_max_m - 0.5 * (t.row0 + t.row1) * gsd;
      tiles.push_back(std::move(t));
    }
  }
  internal::ParallelFor(static_cast<long>(tiles.size()), threads, 1, [&](long k) {
    Tile& t = tiles[k];
    const double tx0 = geo.x_min_m + t.col0 * gsd, tx1 = geo.x_min_m + t.col1 * gsd;
    const double ty1 = geo.y_max_m - t.row0 * gsd, ty0 = geo.y_max_m - t.row1 * gsd;
    std::vector<double> lo, hi;
    for (size_t i = 0; i < n; ++i) {
      const FrameGeometry& g = geometry[i];
      if (!g.usable || g.map_x_max < tx0 || g.map_x_min > tx1 || g.map_y_max < ty0 || g.map_y_min > ty1)
        continue;
      TileRowIntervals(g.hull_px, t.row0, t.row1, kHullMarginPx, &lo, &hi);
      bool touches = false;
      for (size_t r = 0; r < lo.size() && !touches; ++r) touches = lo[r] <= t.col1 - 1 && hi[r] >= t.col0;
      if (touches) t.frames.push_back(static_cast<int>(i));
    }
  });
  const int tiles_x = (width + tp - 1) / tp, num_bands = (height + tp - 1) / tp;
  // Frames the illumination solve uses: those touching a tile (with a cache
  // in UpdateOrthoTileCache: a tile that only settled frames touch).
  std::vector<char> tile_settled(tiles.size(), 1);
  if (settled) {
    for (size_t k = 0; k < tiles.size(); ++k) {
      for (int f : tiles[k].frames) tile_settled[k] = tile_settled[k] && (*settled)[f];
    }
  }
  std::vector<char> touched(n, 0);
  for (size_t k = 0; k < tiles.size(); ++k) {
    if (!tile_settled[k]) continue;
    for (int f : tiles[k].frames) touched[f] = 1;
  }
  std::vector<float> blur_sigma(n, 0.0f);
  for (size_t i = 0; i < n; ++i) {
    const double ratio = gsd / geometry[i].pixel_footprint_m;
    if (options.pre_blur && std::isfinite(ratio) && ratio > 1.0) {
      const double sigma = 0.5 * std::sqrt(ratio * ratio - 1.0);
      if (sigma >= 0.3) blur_sigma[i] = static_cast<float>(std::min(sigma, 20.0));
    }
  }
  report.geometry_s = timer.ElapsedSeconds();
  report.geometry_cpu_s = cpu_lap();

  // 3. Illumination.
  timer.Restart();
  IlluminationModel light = IlluminationModel::Identity(n);
  if (options.illumination.enabled) {
    std::vector<IlluminationFrame> reduced(n);
    internal::ParallelFor(static_cast<long>(n), threads, 1, [&](long i) {
      if (!touched[i]) return;
      IlluminationFrame& f = reduced[i];
      FrameImage img = tcache ? tcache->FindReduced(i) : FrameImage();
      const bool from_cache = !img.empty();
      if (img.empty() && frames.load_reduced) img = frames.load_reduced(i);
      if (img.empty()) {
        const FrameImage full = frames.load(i);
        if (full.empty()) throw InputError("frame " + std::to_string(i), 0, "the loader returned no image");
        cv::Mat small;
        cv::resize(MatView(full), small, cv::Size((full.width + 7) / 8, (full.height + 7) / 8), 0, 0,
                   cv::INTER_AREA);
        img = FrameImageFromMat(small);
      }
      if (tcache && !from_cache) tcache->StoreReduced(i, img);
      f.usable = true;
      f.world_from_cam = world_from_cam[i];
      f.reduced = img;
      f.x_min_m = geometry[i].world_box.x_min_m;
      f.y_min_m = geometry[i].world_box.y_min_m;
      f.x_max_m = geometry[i].world_box.x_max_m;
      f.y_max_m = geometry[i].world_box.y_max_m;
    });
    terrain::Bounds2d area{std::numeric_limits<double>::max(), std::numeric_limits<double>::max(),
                           std::numeric_limits<double>::lowest(), std::numeric_limits<double>::lowest()};
    for (size_t i = 0; i < n; ++i) {
      if (!touched[i]) continue;
      area.x_min_m = std::min(area.x_min_m, geometry[i].world_box.x_min_m);
      area.y_min_m = std::min(area.y_min_m, geometry[i].world_box.y_min_m);
      area.x_max_m = std::max(area.x_max_m, geometry[i].world_box.x_max_m);
      area.y_max_m = std::max(area.y_max_m, geometry[i].world_box.y_max_m);
    }
    // With a tile cache the lens vignetting, once estimated, is kept (solved
    // afresh only when the solve has twice the frames it came from), so that
    // a growing flight does not move the vignetting of every cached tile.
    std::vector<double> kept_vignetting;
    size_t kept_frames = 0;
    const size_t solve_frames = static_cast<size_t>(std::count(touched.begin(), touched.end(), 1));
    const bool keep = tcache && tcache->Vignetting(&kept_vignetting, &kept_frames) &&
                      static_cast<int>(kept_vignetting.size()) == options.illumination.vignetting_terms &&
                      solve_frames < 2 * kept_frames;
    light = SolveIllumination(reduced, camera, terrain, area, options.illumination, frames.mask,
                              keep ? &kept_vignetting : nullptr);
    if (tcache && !keep && light.samples > 0) tcache->SetVignetting(light.vignetting, solve_frames);
    // Gauge of a cached mosaic (tile_cache.h): one factor that keeps the
    // geometric mean of the gains of the frames already rendered into the
    // cache, so that new frames do not shift every old gain.
    if (tcache) {
      const std::unordered_map<int, double> old_gain = tcache->RenderedGains();
      double sum = 0;
      int count = 0;
      for (size_t i = 0; i < n; ++i) {
        auto it = old_gain.find(static_cast<int>(i));
        if (!touched[i] || it == old_gain.end() || !(it->second > 0) || !(light.gain[i] > 0)) continue;
        sum += std::log(it->second / light.gain[i]);
        ++count;
      }
      const double log_c = count ? sum / count : 0.0;
      if (std::abs(log_c) > 1e-12) {
        report.cache_gain_gauge = std::exp(log_c);
        for (double& g : light.gain) g *= report.cache_gain_gauge;
      }
    }
  }
  report.illumination_s = timer.ElapsedSeconds();
  report.illumination_cpu_s = cpu_lap();

  // Tile cache: per tile with frames, its key and fingerprint; tiles valid
  // in the cache are not rendered (their frame lists are emptied, so their
  // frames are not decoded unless another tile needs them), nor tiles an
  // unsettled frame touches (UpdateOrthoTileCache).
  enum TileState : char { kEmpty, kRender, kReuse, kSkip };
  std::vector<char> state(tiles.size(), kEmpty);
  std::vector<TileKey> keys(tiles.size());
  std::vector<TileFingerprint> prints(tiles.size());
  std::vector<const CachedOrthoTile*> cached(tiles.size(), nullptr);
  std::vector<CacheMiss> miss(tiles.size(), CacheMiss::kNone);
  std::vector<std::vector<int>> all_frames(tiles.size());
  for (size_t k = 0; k < tiles.size(); ++k) {
    if (!tiles[k].frames.empty()) state[k] = kRender;
    all_frames[k] = tiles[k].frames;
  }
  if (tcache) {
    const uint64_t hash = OptionsHash(options, camera, frames.mask);
    const FingerprintContext ctx{camera,
                                 terrain,
                                 proj,
                                 geo,
                                 gsd,
                                 tp,
                                 max_tan,
                                 options.tile_cache_tolerance_gsd,
                                 options.tile_cache_gain_tolerance};
    internal::ParallelFor(static_cast<long>(tiles.size()), threads, 1, [&](long k) {
      if (state[k] == kEmpty) return;
      if (!tile_settled[k]) {
        state[k] = kSkip;
        return;
      }
      const Tile& t = tiles[k];
      keys[k] = {geo.epsg, std::llround(gsd * 1e7), lat_x0 + t.col0 / tp, lat_y1 - t.row0 / tp};
      prints[k] = MakeFingerprint(ctx, t, hash, world_from_cam, light, blur_sigma);
      const CachedOrthoTile* c = tcache->Find(keys[k]);
      miss[k] =
          c ? FingerprintMatches(ctx, t, c->fingerprint, prints[k], world_from_cam) : CacheMiss::kAbsent;
      if (miss[k] == CacheMiss::kNone) {
        state[k] = kReuse;
        cached[k] = c;
      }
    });
  }
  for (size_t k = 0; k < tiles.size(); ++k) {
    if (state[k] == kReuse) ++report.tiles_reused;
    if (state[k] == kSkip) ++report.tiles_skipped;
    if (state[k] == kRender && tcache) {
      switch (miss[k]) {
        case CacheMiss::kAbsent:
          ++report.cache_miss_absent;
          break;
        case CacheMiss::kOptions:
          ++report.cache_miss_options;
          break;
        case CacheMiss::kFrames:
          ++report.cache_miss_frames;
          break;
        case CacheMiss::kPose:
          ++report.cache_miss_pose;
          break;
        case CacheMiss::kGain:
          ++report.cache_miss_gain;
          break;
        case CacheMiss::kTerrain:
          ++report.cache_miss_terrain;
          break;
        case CacheMiss::kNone:
          break;
      }
    }
    if (state[k] != kRender) tiles[k].frames.clear();
  }
  // Bands of one row of tiles, streamed top to bottom into the GeoTIFF.
  // band_frames_max: the most frames touching one band.
  {
    std::vector<int> first_band(n, num_bands), last_band(n, -1);
    for (size_t k = 0; k < tiles.size(); ++k) {
      for (int f : tiles[k].frames) {
        first_band[f] = std::min(first_band[f], static_cast<int>(k) / tiles_x);
        last_band[f] = std::max(last_band[f], static_cast<int>(k) / tiles_x);
      }
    }
    for (int b = 0; b < num_bands; ++b) {
      size_t alive = 0;
      for (size_t i = 0; i < n; ++i) alive += first_band[i] <= b && b <= last_band[i];
      report.band_frames_max = std::max(report.band_frames_max, alive);
    }
  }
  // Render order and frame cache. The cache evicts the idle frame needed
  // furthest ahead (Belady, from the tiles' frame lists in render order),
  // not the least recently used one: on a flight whose strips cross the
  // bands (diagonal strips: a band meets every strip) a band's frames do not
  // fit the cache, and LRU evicted frames the next tiles need. Bands are
  // rendered in groups of band_group (TileRenderOrder: column by column
  // within a group, so a frame spanning several bands is used by all of
  // them while it is cached) when a simulation of the cache (one thread,
  // tile by tile) decodes fewer frames so. A group's bands need their own
  // buffers (two sets, as for single bands: one renders while the other
  // goes out), paid for by the frame cache: its capacity drops by the
  // extra buffers' bytes in frames, so the memory bound (max_cached_frames
  // frames + two bands) holds.
  const size_t frame_bytes = static_cast<size_t>(camera.width) * camera.height * 3;
  const size_t band_bytes =
      static_cast<size_t>(width) * std::min(tp, height) * (4 + (options.keep_source_map ? 4 : 0));
  size_t touched_frames = 0;
  {
    std::vector<char> t(n, 0);
    for (const Tile& tile : tiles) {
      for (int f : tile.frames) t[f] = 1;
    }
    touched_frames = static_cast<size_t>(std::count(t.begin(), t.end(), 1));
  }
  int band_group = 1;
  size_t cache_frames = static_cast<size_t>(options.max_cached_frames);
  std::vector<int> order = TileRenderOrder(tiles_x, num_bands, 1);
  std::vector<std::vector<uint32_t>> uses = FrameUses(tiles, order, n);
  {
    size_t best = SimulatedLoads(tiles, order, uses, cache_frames);
    report.frame_loads_simulated_band = best;
    for (int h = 2; h <= kMaxBandGroup && h <= num_bands && best > touched_frames; ++h) {
      const size_t extra = (2 * static_cast<size_t>(h) - 2) * band_bytes;
      const size_t extra_frames = (extra + frame_bytes - 1) / frame_bytes;
      if (extra_frames >= static_cast<size_t>(options.max_cached_frames)) break;
      const size_t cap = static_cast<size_t>(options.max_cached_frames) - extra_frames;
      std::vector<int> o = TileRenderOrder(tiles_x, num_bands, h);
      std::vector<std::vector<uint32_t>> u = FrameUses(tiles, o, n);
      const size_t loads = SimulatedLoads(tiles, o, u, cap);
      if (loads < best) {
        best = loads;
        band_group = h;
        cache_frames = cap;
        order = std::move(o);
        uses = std::move(u);
      }
    }
    report.frame_loads_simulated = best;
  }
  report.band_group = band_group;
  report.cache_frames = cache_frames;
  const int num_groups = (num_bands + band_group - 1) / band_group;
  // Per group, its first position in `order`; per tile, its position.
  std::vector<size_t> group_pos(num_groups + 1, order.size());
  std::vector<uint32_t> pos_of_tile(tiles.size(), 0);
  for (size_t p = order.size(); p-- > 0;) {
    pos_of_tile[order[p]] = static_cast<uint32_t>(p);
    group_pos[order[p] / tiles_x / band_group] = p;
  }
  // Smallest cache that decodes every frame once in this order on one
  // thread: most frames needed both at or before and at or after a tile
  // (Belady keeps them all; frames with no further use go first).
  {
    std::vector<int> delta(order.size() + 1, 0);
    for (size_t i = 0; i < n; ++i) {
      if (uses[i].empty()) continue;
      ++delta[uses[i].front()];
      --delta[uses[i].back() + 1];
    }
    int live = 0;
    for (size_t p = 0; p + 1 < delta.size(); ++p) {
      live += delta[p];
      report.frames_live_max = std::max(report.frames_live_max, static_cast<size_t>(live));
    }
  }
  // A frame is released after the last group it touches. Group g's chunks
  // are followed by the decodes of the frames group g + 1 needs first,
  // unless the cache could not hold them beside group g's (they would be
  // evicted before use and decoded twice).
  std::vector<int> first_group(n, num_groups), last_group(n, -1);
  for (size_t i = 0; i < n; ++i) {
    if (uses[i].empty()) continue;
    first_group[i] = order[uses[i].front()] / tiles_x / band_group;
    last_group[i] = order[uses[i].back()] / tiles_x / band_group;
  }
  std::vector<char> prefetch_next(num_groups, 0);
  for (int g = 0; g < num_groups; ++g) {
    size_t alive = 0, next = 0;
    for (size_t i = 0; i < n; ++i) {
      alive += first_group[i] <= g && g <= last_group[i];
      next += g + 1 < num_groups && first_group[i] == g + 1;  // (untouched frames: first_group = num_groups)
    }
    prefetch_next[g] = next > 0 && alive + next <= cache_frames;
    report.frames_alive_max = std::max(report.frames_alive_max, alive + (prefetch_next[g] ? next : 0));
  }

  // 4. Tiles, a band of them at a time into a reused buffer.
  timer.Restart();
  sink.grid(geo, width, height);
  const int band_rows_max = std::min(tp, height);
  // Two band buffers: band b is rendered while band b - 1 goes through the
  // sink (compression) on another thread, filling the cores' idle time at
  // the end of each band. All zero at first (from the process's pool, else
  // fresh pages); a tile column that held pixels is cleared before the
  // buffer is reused, and at the end before it goes back to the pool.
  // With groups of bands: two sets of band_group buffers; band b's is
  // slot b % slots.
  const int slots = 2 * band_group;
  std::vector<PixelBuffer> band_rgba_buf(slots);
  std::vector<std::vector<int32_t>> band_source_buf(slots);
  std::vector<std::vector<char>> column_dirty_buf(slots);
  std::vector<std::vector<int>> dirty_rows_buf(slots);
  for (int b = 0; b < slots; ++b) {
    dirty_rows_buf[b].assign(tiles_x, 0);
    band_rgba_buf[b] = BandBufferPool::Instance().Take(static_cast<size_t>(width) * band_rows_max * 4);
    if (options.keep_source_map) band_source_buf[b].assign(static_cast<size_t>(width) * band_rows_max, -1);
    column_dirty_buf[b].assign(tiles_x, 0);
  }
  std::future<void> sink_done;  // declared after the buffers: waited for before they go (and see WaitForSink)

  std::atomic<size_t> blurred{0};
  // The render position: the first tile of the band with chunks not yet
  // done (chunks_left per step of the current band). A frame's next use is
  // its first tile at or after it.
  std::atomic<uint32_t> render_pos{0};
  const size_t group_tiles_max = static_cast<size_t>(tiles_x) * band_group;
  std::unique_ptr<std::atomic<int>[]> chunks_left(new std::atomic<int>[group_tiles_max]);
  std::mutex render_pos_mu;
  auto next_use = [&](size_t i) -> size_t {
    const std::vector<uint32_t>& u = uses[i];
    const auto it = std::lower_bound(u.begin(), u.end(), render_pos.load(std::memory_order_relaxed));
    return it == u.end() ? internal::LruFrameCache<PreparedFrame>::kNever : *it;
  };
  internal::LruFrameCache<PreparedFrame> cache(
      cache_frames, [&](size_t i) -> std::shared_ptr<const PreparedFrame> {
        auto p = std::make_shared<PreparedFrame>();
        p->source = frames.load(i);
        const FrameImage& f = p->source;
        const std::string name = "frame " + std::to_string(i);
        if (f.empty()) throw InputError(name, 0, "the loader returned no image");
        if (f.width != camera.width || f.height != camera.height) {
          throw InputError(name, 0,
                           "image is " + std::to_string(f.width) + "x" + std::to_string(f.height) +
                               ", the camera model says " + std::to_string(camera.width) + "x" +
                               std::to_string(camera.height));
        }
        if (f.channels == 3) {
          p->bgr = MatView(f);
        } else if (f.channels == 1) {
          cv::cvtColor(MatView(f), p->bgr, cv::COLOR_GRAY2BGR);
        } else {
          throw InputError(name, 0, "image must have 1 or 3 channels");
        }
        if (blur_sigma[i] > 0) {
          cv::Mat out;
          cv::GaussianBlur(p->bgr, out, cv::Size(0, 0), blur_sigma[i], blur_sigma[i], cv::BORDER_REPLICATE);
          p->bgr = out;
          p->source = FrameImage();
          ++blurred;
        }
        return p;
      },
      next_use);

  const Resampler resampler(camera, frames.mask, options.image_margin_px, light);
  const TerrainSampler heights(terrain);
  const double feather_m = options.feather_px * gsd;
  const double inv_feather = feather_m > 0 ? 1.0 / feather_m : 0.0;
  const double inv_fx = 1.0 / camera.fx;
  const double mid_height = 0.5 * (terrain.min_height_m() + terrain.max_height_m());
  std::vector<std::vector<char>> used_by_thread(threads, std::vector<char>(n, 0));
  std::atomic<size_t> tiles_done{0};
  std::atomic<size_t> covered_cells{0};
  std::atomic<size_t> fast_cells{0};
  std::atomic<size_t> pair_cells{0};
  std::atomic<size_t> faded_cells{0};
  std::atomic<size_t> interp_cells{0};
  std::atomic<size_t> fallback_blocks{0};
  std::unique_ptr<std::atomic<size_t>[]> tile_cells(new std::atomic<size_t>[tiles.size()]);
  for (size_t k = 0; k < tiles.size(); ++k) tile_cells[k] = 0;

  // Encoding in the rendering's loop (a tile cache, or a GeoTIFF sink that
  // takes encoded tiles, when tile_px = 2 x the TIFF tile): band b's tiles
  // are encoded (2 x 2 full-resolution TIFF tiles and the level-1 tile of
  // their 2x2 mean, or taken from the cache with their level-1 pixels
  // decoded for the coarser overviews) by work items of band b + 1's loop,
  // one per tile column, beside its rendering chunks, on the same threads.
  // A separate compression thread one band behind (the sink's AppendRows)
  // was the bottleneck: deflate costs about what the rendering does (road84:
  // ~0.9 vs ~1.0 CPU-s), so the rendering threads waited for it at every
  // band. The sink thread then only hands the encodings over (the writer
  // computes level 2 and coarser from the level-1 pixels: 1/16 of the
  // work). Two sets of encodings, one per band parity: band b's are filled
  // while band b - 1's are written.
  using EncodedTile = io::GeoTiffStreamWriter::EncodedTile;
  const int tt = options.tiff.tile_size_px;
  const bool encode_tiles = (tcache || sink.encoded_band) && tp == 2 * tt;
  const bool encode_level1 = tcache || options.tiff.overview_levels != 0;
  struct EncodedBand {
    std::vector<CachedOrthoTile> tiles;  // per tile column: the rendered tiles' encodings
    PixelBuffer level1;                  // the band's level-1 pixels
  };
  std::vector<EncodedBand> encoded(slots);
  std::vector<std::unique_ptr<io::TiffTileCodec>> codecs;  // per thread
  std::vector<std::vector<uint8_t>> codec_scratch;         // per thread: one decoded tile
  std::vector<EncodedTile> enc0, enc1;                     // the sink thread's
  std::atomic<size_t> cache_reused_cells{0};
  if (encode_tiles) {
    for (int t = 0; t < threads; ++t) {
      codecs.push_back(std::make_unique<io::TiffTileCodec>(4, options.tiff));
      codec_scratch.emplace_back(static_cast<size_t>(tt) * tt * 4);
    }
    for (EncodedBand& e : encoded) e.level1.resize(static_cast<size_t>(tp / 2) * ((width + 1) / 2) * 4);
  }
  const int width1 = (width + 1) / 2;  // level 1
  const size_t stride0 = static_cast<size_t>(width) * 4, stride1 = static_cast<size_t>(width1) * 4;
  auto band_rows_of = [&](int band) { return std::min(height, band * tp + tp) - band * tp; };
  // Tile column k of band `band` (its pixels in band_rgba_buf[band % slots])
  // into encoded[band % slots], on the calling thread's codec.
  auto encode_tile = [&](int band, int k) {
    const int thread = omp_get_thread_num();
    io::TiffTileCodec& codec = *codecs[thread];
    EncodedBand& e = encoded[band % slots];
    const uint8_t* rgba = band_rgba_buf[band % slots].data();
    const int band_rows = band_rows_of(band), rows1 = (band_rows + 1) / 2;
    const size_t ti = static_cast<size_t>(band) * tiles_x + k;
    const Tile& t = tiles[ti];
    const int x1 = t.col0 / 2, w1 = std::min(tt, width1 - x1);  // the tile's level-1 columns
    uint8_t* l1 = e.level1.data() + static_cast<size_t>(x1) * 4;
    if (state[ti] == kRender) {
      CachedOrthoTile& c = e.tiles[k];
      for (int q = 0; q < 4; ++q) {
        const int sx = q % 2, sy = q / 2;
        if (t.col0 + sx * tt >= width || sy * tt >= band_rows) continue;  // past a partial tile's edge
        codec.Encode(rgba + static_cast<size_t>(sy) * tt * stride0, width, std::min(tt, band_rows - sy * tt),
                     stride0, t.col0 + sx * tt, &c.level0[q]);
      }
      if (encode_level1) {
        io::DownsampleUint8(rgba + static_cast<size_t>(t.col0) * 4, stride0, t.col1 - t.col0, band_rows, 4, l1,
                            stride1, 1);
        codec.Encode(e.level1.data(), width1, rows1, stride1, x1, &c.level1);
      }
      if (tcache) c.fingerprint = std::move(prints[ti]);
      c.cells_covered = tile_cells[ti];
    } else if (state[ti] == kReuse) {
      const CachedOrthoTile* src = cached[ti];
      uint8_t* scratch = codec_scratch[thread].data();
      codec.Decode(src->level1.data(), src->level1.size(), scratch, static_cast<size_t>(tt) * 4);
      for (int y = 0; y < rows1; ++y)
        std::memcpy(l1 + y * stride1, scratch + static_cast<size_t>(y) * tt * 4, static_cast<size_t>(w1) * 4);
      cache_reused_cells += src->cells_covered;
    } else if (encode_level1) {
      for (int y = 0; y < rows1; ++y) std::memset(l1 + y * stride1, 0, static_cast<size_t>(w1) * 4);
    }
  };
  // Band `band`'s encodings to the sink and the cache (on the sink thread).
  auto emit_band = [&](int band) {
    EncodedBand& e = encoded[band % slots];
    const int band_row0 = band * tp, band_rows = band_rows_of(band);
    const int tiles_x0 = (width + tt - 1) / tt, tile_rows0 = (band_rows + tt - 1) / tt;
    enc0.assign(static_cast<size_t>(tile_rows0) * tiles_x0, EncodedTile());
    enc1.assign(tiles_x, EncodedTile());
    for (int k = 0; k < tiles_x; ++k) {
      const size_t ti = static_cast<size_t>(band) * tiles_x + k;
      const Tile& t = tiles[ti];
      const CachedOrthoTile* src = state[ti] == kRender ? &e.tiles[k] : state[ti] == kReuse ? cached[ti] : nullptr;
      if (!src) continue;
      for (int q = 0; q < 4; ++q) {
        const int sx = q % 2, sy = q / 2;
        if (t.col0 + sx * tt >= width || sy * tt >= band_rows) continue;
        enc0[static_cast<size_t>(sy) * tiles_x0 + t.col0 / tt + sx] = {src->level0[q].data(), src->level0[q].size()};
      }
      enc1[k] = {src->level1.data(), src->level1.size()};
    }
    if (!encode_level1) enc1.clear();
    if (sink.encoded_band) sink.encoded_band(band_row0, band_rows, enc0, enc1, e.level1.data());
    for (int k = 0; k < tiles_x; ++k) {
      const size_t ti = static_cast<size_t>(band) * tiles_x + k;
      if (state[ti] == kRender && tcache) tcache->Store(keys[ti], std::move(e.tiles[k]));
    }
  };

  struct WorkItem {
    int frame;  // >= 0: decode this frame into the cache
    int tile;   // else render rows [row0, row1) of this tile column of the band
    int row0, row1;
    int band;
  };
  std::vector<WorkItem> items;
  std::vector<char> queued(n, 0);  // frame decode already queued

  constexpr int kEncodeItem = -2;  // WorkItem::frame of an encoding item
  const int loop_groups = num_groups + (encode_tiles ? 1 : 0);  // + the last group's encoding
  // An exception leaving the loop (a frame that cannot be loaded, a
  // cancelled preview) unwinds the locals declared after sink_done first;
  // the sink's task uses them (the encodings and their level-1 pixels, the
  // tile states, emit_band itself), so it is waited for here, before they
  // go. (Before: the unwinding freed the encodings under the sink thread.)
  struct WaitForSink {
    std::future<void>& done;
    ~WaitForSink() {
      if (done.valid()) done.wait();
    }
  } wait_for_sink{sink_done};
  for (int group = 0; group < loop_groups; ++group) {
    const bool render = group < num_groups;
    const int group_band0 = group * band_group;
    const int group_band1 = render ? std::min(num_bands, group_band0 + band_group) : group_band0;
    const size_t pos0 = render ? group_pos[group] : order.size(), pos1 = render ? group_pos[group + 1] : pos0;
    // Tiles in render order (TileRenderOrder; single bands: serpentine, odd
    // bands right to left, so the frames used last in a band are the first
    // the next band needs).
    // Work items: the group's tiles cut into chunks of kChunkRows rows (a band
    // has ~8 non-empty tiles of uneven cost; 8x more items than that keep
    // both threads busy up to the band's end), then the decodes of the
    // frames the next group needs first, so the thread that runs out of
    // chunks decodes them while the other finishes its last chunk. Group 0
    // decodes its own frames first. Chunk rows are multiples of the block
    // side from the tile's top and the world map is the tile's: the same
    // pixels as whole tiles.
    items.clear();
    // The previous group's encodings first: the largest items (~4 ms each).
    if (encode_tiles && group > 0) {
      for (int b = group_band0 - band_group; b < std::min(group_band0, num_bands); ++b) {
        encoded[b % slots].tiles.assign(tiles_x, CachedOrthoTile());
        for (int k = 0; k < tiles_x; ++k) items.push_back({kEncodeItem, k, 0, 0, b});
      }
    }
    // (At most a cache of them: more would be evicted before their use.)
    auto add_decodes = [&](int g) {
      size_t added = 0;
      for (size_t p = group_pos[g]; p < group_pos[g + 1]; ++p) {
        for (int f : tiles[static_cast<size_t>(order[p])].frames) {
          if (first_group[f] == g && !queued[f] && added++ < cache_frames) {
            queued[f] = 1;
            items.push_back({f, -1, 0, 0, -1});
          }
        }
      }
    };
    if (group == 0 && render) add_decodes(0);
    for (size_t p = pos0; p < pos1; ++p) {
      const Tile& tile = tiles[static_cast<size_t>(order[p])];
      const int band = order[p] / tiles_x, k = order[p] % tiles_x;
      chunks_left[p - pos0] = 0;
      if (tile.frames.empty()) {
        if (column_dirty_buf[band % slots][k]) items.push_back({-1, k, tile.row0, tile.row1, band});  // clear only
        continue;
      }
      for (int r = tile.row0; r < tile.row1; r += kChunkRows) {
        items.push_back({-1, k, r, std::min(tile.row1, r + kChunkRows), band});
        ++chunks_left[p - pos0];
      }
    }
    if (render) {
      size_t p = pos0;
      while (p < pos1 && chunks_left[p - pos0] == 0) ++p;
      render_pos = static_cast<uint32_t>(p);
    }
    if (render && prefetch_next[group]) add_decodes(group + 1);
    internal::ParallelFor(static_cast<long>(items.size()), threads, 1, [&](long item_index) {
      const WorkItem& item = items[item_index];
      if (item.frame == kEncodeItem) {
        encode_tile(item.band, item.tile);
        return;
      }
      if (item.frame >= 0) {
        cache.Get(item.frame);  // decoded and cached, idle until a chunk uses it
        return;
      }
      const int band = item.band;
      PixelBuffer& band_rgba = band_rgba_buf[band % slots];
      std::vector<int32_t>& band_source = band_source_buf[band % slots];
      std::vector<char>& column_dirty = column_dirty_buf[band % slots];
      const int band_row0 = band * tp;
      const int k = item.tile;
      const size_t tile_index = static_cast<size_t>(band) * tiles_x + k;
      const Tile& tile = tiles[tile_index];
      const int row0 = item.row0, row1 = item.row1;  // the chunk's rows
      if (column_dirty[k]) {
        for (int r = row0; r < row1; ++r) {
          const size_t first = static_cast<size_t>(r - band_row0) * width + tile.col0;
          std::memset(band_rgba.data() + first * 4, 0, static_cast<size_t>(tile.col1 - tile.col0) * 4);
          if (options.keep_source_map) {
            std::fill_n(band_source.begin() + first, tile.col1 - tile.col0, -1);
          }
        }
      }
      if (tile.frames.empty()) return;
      std::vector<char>& used = used_by_thread[omp_get_thread_num()];
      // Frames of the tile.
      std::vector<std::shared_ptr<const PreparedFrame>> held;
      std::vector<Candidate> cands;
      double dz_floor = std::numeric_limits<double>::max();
      // Frames another thread is decoding are waited for last, so that the
      // threads decode different frames in parallel.
      held.resize(tile.frames.size());
      for (size_t q = 0; q < tile.frames.size(); ++q) held[q] = cache.GetUnlessLoading(tile.frames[q]);
      for (size_t q = 0; q < tile.frames.size(); ++q) {
        if (!held[q]) held[q] = cache.Get(tile.frames[q]);
      }
      for (size_t q = 0; q < tile.frames.size(); ++q) {
        const int f = tile.frames[q];
        Candidate c;
        c.frame = f;
        const Eigen::Matrix3d& r = geometry[f].cam_from_world;
        for (int a = 0; a < 3; ++a) {
          for (int b = 0; b < 3; ++b) c.r[3 * a + b] = r(a, b);
        }
        c.cx = geometry[f].centre.x();
        c.cy = geometry[f].centre.y();
        c.cz = geometry[f].centre.z();
        c.pixels = held[q]->bgr.ptr<uint8_t>(0);
        c.stride = held[q]->bgr.step[0];
        c.inv_gain = static_cast<float>(1.0 / light.gain[f]);
        cands.push_back(c);
        dz_floor = std::min(dz_floor, c.cz - terrain.max_height_m());
      }
      const int m = static_cast<int>(cands.size());
      std::vector<std::vector<double>> iv_lo(m), iv_hi(m);
      for (int j = 0; j < m; ++j)
        TileRowIntervals(geometry[cands[j].frame].hull_px, row0, row1, kHullMarginPx, &iv_lo[j], &iv_hi[j]);
      // World map of the tile at its terrain height.
      const Eigen::Vector3d centre_w = proj.MapToWorld({tile.centre_x, tile.centre_y}, mid_height);
      double z_ref = terrain.Height(centre_w.x(), centre_w.y());
      if (!std::isfinite(z_ref)) z_ref = mid_height;
      const TileWorldMap wmap(proj, geo, tile.col0, tile.row0, tile.col1 - 1, tile.row1 - 1, z_ref);
      const double inv_dz_floor = dz_floor > 0 ? 1.0 / dz_floor : 1e9;
      const double max_tan2 = max_tan * max_tan;

      // Column interval of every candidate on every row of the tile.
      const int tile_rows = row1 - row0;
      std::vector<int> lo_c(static_cast<size_t>(tile_rows) * m), hi_c(static_cast<size_t>(tile_rows) * m);
      for (int r = 0; r < tile_rows; ++r) {
        for (int j = 0; j < m; ++j) {
          const double lo = iv_lo[j][r], hi = iv_hi[j][r];
          int& l = lo_c[static_cast<size_t>(r) * m + j];
          int& h = hi_c[static_cast<size_t>(r) * m + j];
          l = lo > hi ? tile.col1 : static_cast<int>(std::max<double>(std::ceil(lo), tile.col0));
          h = lo > hi ? tile.col0 - 1 : static_cast<int>(std::min<double>(std::floor(hi), tile.col1 - 1));
        }
      }
      std::vector<double> t2(m);
      std::vector<int> order_c(m);
      size_t covered_here = 0, fallback_here = 0;

      auto put = [&](int row, int col, const float rgb[3], int frame_id) {
        const size_t cell = static_cast<size_t>(row - band_row0) * width + col;
        uint8_t* o = band_rgba.data() + cell * 4;
        o[0] = resampler.ToSrgb(rgb[0]);
        o[1] = resampler.ToSrgb(rgb[1]);
        o[2] = resampler.ToSrgb(rgb[2]);
        o[3] = 255;
        if (options.keep_source_map) band_source[cell] = frame_id;
        ++covered_here;
      };

      // Signed distance (m, first order) of the cell from the seam where frame
      // c's view score overtakes a's: (tan_c - tan_a) / |grad tan_c - grad
      // tan_a|.
      auto seam_distance = [&](const Candidate& ca, const Candidate& cc, double x, double y, double z,
                               double tan_a, double tan_c) {
        const double dz_a = ca.cz - z, dz_c = cc.cz - z;
        const double dxa = x - ca.cx, dya = y - ca.cy, dxc = x - cc.cx, dyc = y - cc.cy;
        const double ra = std::max(std::sqrt(dxa * dxa + dya * dya), 1e-6);
        const double rc = std::max(std::sqrt(dxc * dxc + dyc * dyc), 1e-6);
        const double gx = dxc / (rc * dz_c) - dxa / (ra * dz_a), gy = dyc / (rc * dz_c) - dya / (ra * dz_a);
        return (tan_c - tan_a) / std::max(std::sqrt(gx * gx + gy * gy), 1e-9);
      };

      // A's edge weight at a projection: smoothstep of its distance (m) from
      // the usable image border over the feather (slow_cell's edge_w).
      auto edge_weight = [&](const Projection& p) {
        const double edge_m = resampler.EdgeDistancePx(p) * p.range * inv_fx;
        return edge_m >= feather_m ? 1.0 : SmoothStep(edge_m * inv_feather);
      };

      // The full per-cell procedure: candidates whose row interval holds the
      // cell ranked lazily by tan^2 (selection: usually one or two needed).
      auto slow_cell = [&](int row, int col, const std::vector<int>& active) {
        double x, y;
        wmap.At(col, row, &x, &y);
        const double z = heights.Height(x, y);
        if (!std::isfinite(z)) return;
        const int* lo = &lo_c[static_cast<size_t>(row - row0) * m];
        const int* hi = &hi_c[static_cast<size_t>(row - row0) * m];
        int k = 0;
        for (int j : active) {
          if (col < lo[j] || col > hi[j]) continue;
          const Candidate& c = cands[j];
          const double dx = x - c.cx, dy = y - c.cy, dz = c.cz - z;
          const double h2 = dx * dx + dy * dy;
          if (!(dz > 0) || h2 > max_tan2 * dz * dz) continue;
          t2[j] = h2 / (dz * dz);
          order_c[k++] = j;
        }
        // Moves the smallest tan^2 of order_c[pos, k) to pos.
        auto select = [&](int pos) {
          int best = pos;
          for (int q = pos + 1; q < k; ++q) {
            if (t2[order_c[q]] < t2[order_c[best]]) best = q;
          }
          std::swap(order_c[pos], order_c[best]);
        };
        // A: the best-scored frame that sees the cell.
        int ia = -1, pos = 0;
        Projection pa, pb;
        for (; pos < k; ++pos) {
          select(pos);
          if (resampler.Project(cands[order_c[pos]], x, y, z, &pa)) {
            ia = order_c[pos++];
            break;
          }
        }
        if (ia < 0) return;
        const Candidate& ca = cands[ia];
        const double dz_a = ca.cz - z;
        const double tan_a = std::sqrt(t2[ia]);
        if (feather_m > 0 && pos < k) {
          const double edge_m = resampler.EdgeDistancePx(pa) * pa.range * inv_fx;
          const double edge_w = edge_m >= feather_m ? 1.0 : SmoothStep(edge_m * inv_feather);
          select(pos);
          // B is needed only if the cell may lie within half a feather of a
          // seam: |grad(tan_B - tan_A)| <= 1/dz_A + 1/dz_B bounds the distance.
          const double reach = tan_a + 0.5 * feather_m * (1.0 / dz_a + inv_dz_floor);
          if (t2[order_c[pos]] < reach * reach || edge_w < 1.0) {
            int ib = -1;
            for (; pos < k; ++pos) {
              select(pos);
              if (resampler.Project(cands[order_c[pos]], x, y, z, &pb)) {
                ib = order_c[pos];
                break;
              }
            }
            if (ib >= 0) {
              const Candidate& cb = cands[ib];
              const double s = seam_distance(ca, cb, x, y, z, tan_a, std::sqrt(t2[ib]));
              const double lambda = SmoothStep(0.5 + s * inv_feather) * edge_w;
              if (lambda < 1.0) {
                float rgb_a[3] = {0, 0, 0}, rgb_b[3], rgb[3];
                if (lambda > 0) resampler.Sample(ca, pa, rgb_a);
                resampler.Sample(cb, pb, rgb_b);
                const float l = static_cast<float>(lambda);
                for (int ch = 0; ch < 3; ++ch) rgb[ch] = l * rgb_a[ch] + (1 - l) * rgb_b[ch];
                if (lambda > 0) used[ca.frame] = 1;
                used[cb.frame] = 1;
                put(row, col, rgb, lambda >= 0.5 ? ca.frame : cb.frame);
                return;
              }
            }
          }
        }
        float rgb[3];
        resampler.Sample(ca, pa, rgb);
        used[ca.frame] = 1;
        put(row, col, rgb, ca.frame);
      };

      // Blocks of kBlockPx^2 cells [c0, c1] x [r0, r1] that the corners
      // prove need one frame A, or only the pair A, B, everywhere in the
      // block (classify_block); the cells of those skip the ranking of the
      // candidates. Score differences and border distances change by at most
      // the diagonal across the block (first order, 1.25 x margin for the
      // terrain's slope), so:
      //  - single frame: A is the best-scored at the four corners against
      //    every candidate of the block, every other frame's seam is farther
      //    than half the feather plus the diagonal, and A's image border
      //    farther than the feather plus the diagonal (or than the diagonal
      //    when A is the block's only candidate: no frame to fade to, the
      //    full procedure never fades it): the full procedure gives A alone
      //    (lambda = 1) in every cell;
      //  - pair: {A, B} are the two best-scored at the four corners (in
      //    either order), every other frame's seam with either of them is
      //    farther than the diagonal (it never ranks in the first two), and
      //    both image borders farther than the diagonal (both see every
      //    cell): the full procedure blends the better of the two with the
      //    other by the seam's smoothstep times the better one's edge weight
      //    in every cell (lambda = 1 where B is beyond the feather and the
      //    border too, as there). Where a border is within the feather plus
      //    the diagonal at a corner the block is "faded": the edge weight is
      //    computed per cell (else it is 1 everywhere), and since it makes
      //    the blend asymmetric across the seam, cells whose interpolated
      //    seam distance is too close to 0 for its sign to be sure take the
      //    full procedure.
      const double diag_m = 1.25 * std::sqrt(2.0) * (kBlockPx + 1) * gsd;
      struct BlockPlan {
        int a = -1, b = -1;    // b < 0: single frame
        Projection pa[4], pb[4];  // exact corner projections of A and B
        double s_ab[4];           // pair: signed seam distance (m) at the corners, > 0 where A scores better
        bool faded = false;       // pair: a border within the feather plus the diagonal (edge weight per cell)
      };
      // Per candidate at the corner being classified: tan of the view angle,
      // 1 / height above the cell, and the gradient of tan over the ground
      // (seam_distance's terms, computed once per candidate, not per pair).
      std::vector<double> q_tan(m), q_inv_dz(m), q_gx(m), q_gy(m);
      // seam_distance(a, j) >= dist without its square root and division:
      // (tan_j - tan_a) >= dist |grad tan_j - grad tan_a|, whose norm is at
      // most 1/dz_a + 1/dz_j (each gradient's norm is 1/dz): most far frames
      // pass on that bound alone.
      auto seam_at_least = [&](int a, int j, double dist) {
        const double diff = q_tan[j] - q_tan[a];
        if (!(diff >= 0)) return false;
        if (diff >= dist * (q_inv_dz[a] + q_inv_dz[j])) return true;
        const double gx = q_gx[j] - q_gx[a], gy = q_gy[j] - q_gy[a];
        return diff * diff >= dist * dist * std::max(gx * gx + gy * gy, 1e-18);
      };
      auto classify_block = [&](int c0, int r0, int c1, int r1, const std::vector<int>& block_cands,
                                BlockPlan* plan) -> bool {
        if (!options.block_fast_path || !frames.mask.empty() || block_cands.empty()) return false;
        bool single_ok = true, pair_ok = block_cands.size() >= 2;
        int a0 = -1, b0 = -1;  // corner 0's best and second
        const int cc[4] = {c0, c1, c0, c1}, rr[4] = {r0, r0, r1, r1};
        const double single_seam = 0.5 * feather_m + diag_m, border = feather_m + diag_m;
        for (int q = 0; q < 4; ++q) {
          double x, y;
          wmap.At(cc[q], rr[q], &x, &y);
          const double z = heights.Height(x, y);
          if (!std::isfinite(z)) return false;
          int best = -1, second = -1;
          for (int j : block_cands) {
            const Candidate& c = cands[j];
            const double dx = x - c.cx, dy = y - c.cy, dz = c.cz - z;
            const double h2 = dx * dx + dy * dy;
            if (!(dz > 0) || h2 > max_tan2 * dz * dz) return false;
            const double inv_dz = 1.0 / dz, h = std::sqrt(h2);
            const double g = inv_dz / std::max(h, 1e-6);
            q_tan[j] = h * inv_dz;
            q_inv_dz[j] = inv_dz;
            q_gx[j] = dx * g;
            q_gy[j] = dy * g;
            if (best < 0 || q_tan[j] < q_tan[best]) {
              second = best;
              best = j;
            } else if (second < 0 || q_tan[j] < q_tan[second]) {
              second = j;
            }
          }
          if (q == 0) {
            a0 = best;
            b0 = second;
          }
          single_ok = single_ok && best == a0;
          pair_ok = pair_ok && ((best == a0 && second == b0) || (best == b0 && second == a0));
          if (!single_ok && !pair_ok) return false;
          // Other frames' seams: beyond half a feather plus the diagonal from
          // A (single), beyond the diagonal from both A and B (pair).
          for (int j : block_cands) {
            if (j == best) continue;
            single_ok = single_ok && seam_at_least(best, j, single_seam);
            if (pair_ok && j != second) pair_ok = seam_at_least(best, j, diag_m) && seam_at_least(second, j, diag_m);
            if (!single_ok && !pair_ok) return false;
          }
          // Corner projections of frames a0 and b0 (whichever ranks first here), borders.
          Projection pbest, psecond;
          if (!resampler.Project(cands[best], x, y, z, &pbest)) return false;
          const double edge_best = resampler.EdgeDistancePx(pbest) * pbest.range * inv_fx;
          // A frame alone in the block fades nowhere (there is no frame to
          // fade to): it only has to see every cell.
          single_ok = single_ok && edge_best >= (block_cands.size() == 1 ? diag_m : border);
          if (pair_ok) {
            // Both see every cell; near a border the cell's edge weight is
            // computed per cell (faded).
            const bool seen = edge_best >= diag_m && resampler.Project(cands[second], x, y, z, &psecond);
            const double edge_second = seen ? resampler.EdgeDistancePx(psecond) * psecond.range * inv_fx : 0.0;
            pair_ok = seen && edge_second >= diag_m;
            plan->faded = plan->faded || edge_best < border || edge_second < border;
          }
          if (!single_ok && !pair_ok) return false;
          plan->pa[q] = best == a0 ? pbest : psecond;
          if (pair_ok) {
            plan->pb[q] = best == a0 ? psecond : pbest;
            plan->s_ab[q] = seam_distance(cands[a0], cands[b0], x, y, z, q_tan[a0], q_tan[b0]);
          }
        }
        plan->a = a0;
        plan->b = single_ok ? -1 : b0;
        return true;
      };
      // The exact projection of a (fractional) cell into frame c.
      auto exact_at = [&](const Candidate& c) {
        return [&](double col, double row, Projection* p) {
          double x, y;
          wmap.At(col, row, &x, &y);
          const double z = heights.Height(x, y);
          return std::isfinite(z) && resampler.Project(c, x, y, z, p);
        };
      };
      // Frame c's interpolant over the block if its check points are within
      // the bound (internal::BlockInterpolationError), else false.
      const terrain::GridGeometry& dtm = terrain.geometry();
      auto checked_interpolant = [&](const Candidate& c, int c0, int r0, int c1, int r1, const Projection p[4],
                                     internal::BlockInterpolant* out) {
        *out = internal::BlockInterpolant(c0, r0, c1, r1, p);
        bool ok = internal::BlockInterpolationError(*out, exact_at(c)) <= internal::kMaxInterpolationErrorPx;
        if (ok) {
          // The terrain's kinks between the check points: its departure from
          // the corners' bilinear surface times the image motion per metre.
          double x[4], y[4], z[4];
          const int cc[4] = {c0, c1, c0, c1}, rr[4] = {r0, r0, r1, r1};
          for (int q = 0; q < 4; ++q) {
            wmap.At(cc[q], rr[q], &x[q], &y[q]);
            z[q] = heights.Height(x[q], y[q]);
          }
          const double dz = internal::TerrainKinkError(x, y, z, dtm.x0_m, dtm.y0_m, dtm.cell_m,
                                                       [&](double wx, double wy) { return heights.Height(wx, wy); });
          if (dz > 0) {
            constexpr double kStepM = 0.5;
            Projection up;
            ok = resampler.Project(c, x[0], y[0], z[0] + kStepM, &up) &&
                 dz * std::hypot(up.u - p[0].u, up.v - p[0].v) / kStepM <= internal::kMaxInterpolationErrorPx;
          }
        }
        if (!ok) ++fallback_here;
        return ok;
      };

      std::vector<int> block_cands;
      size_t fast_here = 0, pair_here = 0, faded_here = 0, interp_here = 0;
      std::vector<int> rows_lo(m), rows_hi(m);
      double check_pts[5][2];
      for (int br = row0; br < row1; br += kBlockPx) {
        const int br1 = std::min(row1, br + kBlockPx) - 1;
        // Per candidate the columns it covers in any of these rows (the hull
        // is convex: one interval), and those of all candidates.
        int band_lo = tile.col1, band_hi = tile.col0 - 1;
        for (int j = 0; j < m; ++j) {
          int lo = tile.col1, hi = tile.col0 - 1;
          for (int r = br; r <= br1; ++r) {
            const size_t i = static_cast<size_t>(r - row0) * m + j;
            if (lo_c[i] > hi_c[i]) continue;
            lo = std::min(lo, lo_c[i]);
            hi = std::max(hi, hi_c[i]);
          }
          rows_lo[j] = lo;
          rows_hi[j] = hi;
          band_lo = std::min(band_lo, lo);
          band_hi = std::max(band_hi, hi);
        }
        for (int bc = band_lo; bc <= band_hi; bc += kBlockPx) {
          const int bc1 = std::min(band_hi, bc + kBlockPx - 1);
          block_cands.clear();
          for (int j = 0; j < m; ++j) {
            if (rows_lo[j] <= bc1 && rows_hi[j] >= bc) block_cands.push_back(j);
          }
          const size_t block_cells = static_cast<size_t>(br1 - br + 1) * (bc1 - bc + 1);
          BlockPlan plan;
          if (!classify_block(bc, br, bc1, br1, block_cands, &plan)) {
            for (int r = br; r <= br1; ++r) {
              for (int c = bc; c <= bc1; ++c) slow_cell(r, c, block_cands);
            }
            continue;
          }
          const Candidate& ca = cands[plan.a];
          internal::BlockInterpolant ia, ib;
          if (plan.b < 0) {
            // Single frame: positions interpolated from the corners (when the
            // check allows), else projected per cell.
            if (options.interpolate_blocks && checked_interpolant(ca, bc, br, bc1, br1, plan.pa, &ia)) {
              for (int r = br; r <= br1; ++r) {
                Projection left, step;
                ia.Row(r, &left, &step);
                uint8_t* o = band_rgba.data() + (static_cast<size_t>(r - band_row0) * width + bc) * 4;
                resampler.SampleRowToSrgb(ca, left, step, bc1 - bc + 1, o);
                if (options.keep_source_map) {
                  std::fill_n(band_source.begin() + static_cast<size_t>(r - band_row0) * width + bc,
                              bc1 - bc + 1, ca.frame);
                }
              }
              covered_here += block_cells;
              interp_here += block_cells;
              fast_here += block_cells;
            } else {
              for (int r = br; r <= br1; ++r) {
                for (int c = bc; c <= bc1; ++c) {
                  double x, y;
                  wmap.At(c, r, &x, &y);
                  const double z = heights.Height(x, y);
                  Projection pa;
                  if (!std::isfinite(z) || !resampler.Project(ca, x, y, z, &pa)) {
                    slow_cell(r, c, block_cands);  // cannot happen with finite
                                                   // corners; stay exact anyway
                    continue;
                  }
                  float rgb[3];
                  resampler.Sample(ca, pa, rgb);
                  put(r, c, rgb, ca.frame);
                  ++fast_here;
                }
              }
            }
            used[ca.frame] = 1;
            continue;
          }
          // Pair: per cell the two scores (exact), the better one first, the
          // seam weight; positions of both frames interpolated (when both
          // checks allow), else projected per cell.
          const Candidate& cb = cands[plan.b];
          const bool interp = options.interpolate_blocks &&
                              checked_interpolant(ca, bc, br, bc1, br1, plan.pa, &ia) &&
                              checked_interpolant(cb, bc, br, bc1, br1, plan.pb, &ib);
          bool used_a = false, used_b = false;
          // Cell (r, c) of the pair: the better-scored frame (a when a_first)
          // at p1 with weight lambda, the other at second()'s projection,
          // computed only when it contributes (lambda < 1).
          auto blend = [&](int r, int c, double lambda, bool a_first, const Projection& p1, auto&& second) {
            const Candidate& c1st = a_first ? ca : cb;
            const Candidate& c2nd = a_first ? cb : ca;
            float rgb[3];
            if (lambda < 1.0) {
              float rgb_1[3] = {0, 0, 0}, rgb_2[3];
              if (lambda > 0) resampler.Sample(c1st, p1, rgb_1);
              resampler.Sample(c2nd, second(), rgb_2);
              const float l = static_cast<float>(lambda);
              for (int ch = 0; ch < 3; ++ch) rgb[ch] = l * rgb_1[ch] + (1 - l) * rgb_2[ch];
              if (lambda > 0) (a_first ? used_a : used_b) = true;
              (a_first ? used_b : used_a) = true;
            } else {
              resampler.Sample(c1st, p1, rgb);
              (a_first ? used_a : used_b) = true;
            }
            put(r, c, rgb, lambda >= 0.5 ? c1st.frame : c2nd.frame);
          };
          // With interpolated positions, the seam distance too: it is as
          // smooth (a ratio of the two views' geometry), checked at the same
          // points against kMaxSeamErrorGsd (a lambda error < 0.003).
          bool interp_seam = interp;
          for (int q = 0, n = interp ? internal::BlockCheckPoints(bc, br, bc1, br1, check_pts) : 0;
               q < n && interp_seam; ++q) {
            double x, y;
            wmap.At(check_pts[q][0], check_pts[q][1], &x, &y);
            const double z = heights.Height(x, y);
            const double dza = ca.cz - z, dzb = cb.cz - z;
            if (!std::isfinite(z) || !(dza > 0) || !(dzb > 0)) {
              interp_seam = false;
              break;
            }
            const double exact = seam_distance(ca, cb, x, y, z, std::hypot(x - ca.cx, y - ca.cy) / dza,
                                               std::hypot(x - cb.cx, y - cb.cy) / dzb);
            const double fx = bc1 > bc ? (check_pts[q][0] - bc) / (bc1 - bc) : 0.0;
            const double fy = br1 > br ? (check_pts[q][1] - br) / (br1 - br) : 0.0;
            const double interpolated = (1 - fy) * ((1 - fx) * plan.s_ab[0] + fx * plan.s_ab[1]) +
                                        fy * ((1 - fx) * plan.s_ab[2] + fx * plan.s_ab[3]);
            interp_seam = std::abs(interpolated - exact) <= kMaxSeamErrorGsd * gsd;
          }
          if (interp_seam) {
            const double inv_w = bc1 > bc ? 1.0 / (bc1 - bc) : 0.0, inv_h = br1 > br ? 1.0 / (br1 - br) : 0.0;
            const double sign_margin = kFadedSeamSignMarginGsd * gsd;
            size_t block_pair_cells = 0;
            for (int r = br; r <= br1; ++r) {
              Projection la, sa, lb, sb;
              ia.Row(r, &la, &sa);
              ib.Row(r, &lb, &sb);
              const double fy = (r - br) * inv_h;
              const double sl = plan.s_ab[0] + fy * (plan.s_ab[2] - plan.s_ab[0]);
              const double ss = (plan.s_ab[1] + fy * (plan.s_ab[3] - plan.s_ab[1]) - sl) * inv_w;
              for (int c = bc; c <= bc1; ++c) {
                const double k = c - bc;
                const double sab = sl + k * ss;
                if (plan.faded && std::abs(sab) < sign_margin) {
                  slow_cell(r, c, block_cands);  // the first frame's edge weight: exact order
                  continue;
                }
                ++block_pair_cells;
                const bool a_first = sab >= 0;
                const Projection& l1 = a_first ? la : lb;
                const Projection& s1 = a_first ? sa : sb;
                Projection p1;
                p1.u = l1.u + k * s1.u;
                p1.v = l1.v + k * s1.v;
                p1.r2 = l1.r2 + k * s1.r2;
                double lambda = feather_m > 0 ? SmoothStep(0.5 + std::abs(sab) * inv_feather) : 1.0;
                if (plan.faded && feather_m > 0) {
                  p1.range = l1.range + k * s1.range;
                  lambda *= edge_weight(p1);
                }
                blend(r, c, lambda, a_first, p1, [&] {
                  const Projection& l2 = a_first ? lb : la;
                  const Projection& s2 = a_first ? sb : sa;
                  Projection p2;
                  p2.u = l2.u + k * s2.u;
                  p2.v = l2.v + k * s2.v;
                  p2.r2 = l2.r2 + k * s2.r2;
                  return p2;
                });
              }
            }
            pair_here += block_pair_cells;
            interp_here += block_pair_cells;
            if (plan.faded) faded_here += block_pair_cells;
            if (used_a) used[ca.frame] = 1;
            if (used_b) used[cb.frame] = 1;
            continue;
          }
          for (int r = br; r <= br1; ++r) {
            Projection la, sa, lb, sb;
            if (interp) {
              ia.Row(r, &la, &sa);
              ib.Row(r, &lb, &sb);
            }
            for (int c = bc; c <= bc1; ++c) {
              double x, y;
              wmap.At(c, r, &x, &y);
              const double z = heights.Height(x, y);
              const double dza = ca.cz - z, dzb = cb.cz - z;
              Projection pa, pb;
              if (interp) {
                const double k = c - bc;
                pa.u = la.u + k * sa.u;
                pa.v = la.v + k * sa.v;
                pa.r2 = la.r2 + k * sa.r2;
                pb.u = lb.u + k * sb.u;
                pb.v = lb.v + k * sb.v;
                pb.r2 = lb.r2 + k * sb.r2;
              }
              if (!std::isfinite(z) || !(dza > 0) || !(dzb > 0) ||
                  (!interp && !(resampler.Project(ca, x, y, z, &pa) && resampler.Project(cb, x, y, z, &pb)))) {
                slow_cell(r, c, block_cands);  // cannot happen with finite corners; stay exact anyway
                continue;
              }
              const double dxa = x - ca.cx, dya = y - ca.cy, dxb = x - cb.cx, dyb = y - cb.cy;
              const double t2a = (dxa * dxa + dya * dya) / (dza * dza),
                           t2b = (dxb * dxb + dyb * dyb) / (dzb * dzb);
              // The better-scored first (ties: the earlier candidate, as the ranking).
              const bool a_first = t2a < t2b || (t2a == t2b && plan.a < plan.b);
              const Candidate& c1st = a_first ? ca : cb;
              const Candidate& c2nd = a_first ? cb : ca;
              const Projection& p1st = a_first ? pa : pb;
              const Projection& p2nd = a_first ? pb : pa;
              double lambda = 1.0;
              if (feather_m > 0) {
                // The seam weight, unless the second frame is beyond the
                // bound on the seam's distance that gives 1 anyway
                // (slow_cell's reach: |grad(tan_2 - tan_1)| <= 1/dz_1 + 1/dz_2),
                // times the first frame's edge weight near its border.
                const double t2_1 = a_first ? t2a : t2b, t2_2 = a_first ? t2b : t2a;
                const double tan_1 = std::sqrt(t2_1);
                const double reach = tan_1 + 0.5 * feather_m * (1.0 / dza + 1.0 / dzb);
                if (t2_2 < reach * reach) {
                  const double s = seam_distance(c1st, c2nd, x, y, z, tan_1, std::sqrt(t2_2));
                  lambda = SmoothStep(0.5 + s * inv_feather);
                }
                if (plan.faded) {
                  Projection p1 = p1st;
                  if (interp) {
                    const Projection& l1 = a_first ? la : lb;
                    const Projection& s1 = a_first ? sa : sb;
                    p1.range = l1.range + (c - bc) * s1.range;
                  }
                  lambda *= edge_weight(p1);
                }
              }
              blend(r, c, lambda, a_first, p1st, [&]() -> const Projection& { return p2nd; });
              ++pair_here;
              faded_here += plan.faded;
              interp_here += interp;
            }
          }
          if (used_a) used[ca.frame] = 1;
          if (used_b) used[cb.frame] = 1;
        }
      }
      covered_cells += covered_here;
      tile_cells[static_cast<size_t>(band) * tiles_x + k] += covered_here;
      fast_cells += fast_here;
      pair_cells += pair_here;
      faded_cells += faded_here;
      interp_cells += interp_here;
      fallback_blocks += fallback_here;
      if (row0 == tile.row0) ++tiles_done;
      // The chunk is done: the render position moves past the tiles with
      // no chunk left.
      if (--chunks_left[pos_of_tile[tile_index] - pos0] == 0) {
        std::lock_guard<std::mutex> lock(render_pos_mu);
        size_t p = render_pos.load();
        while (p < pos1 && chunks_left[p - pos0] == 0) ++p;
        render_pos = static_cast<uint32_t>(p);
      }
    });
    if (encode_tiles) {
      // Group - 2's encodings are out (their set is group's); group - 1's go.
      if (group > 0) {
        if (sink_done.valid()) sink_done.get();  // rethrows its error
        const int b0 = group_band0 - band_group, b1 = std::min(group_band0, num_bands);
        sink_done = std::async(std::launch::async, [&emit_band, b0, b1] {
          for (int b = b0; b < b1; ++b) emit_band(b);
        });
      }
      if (!render) break;
    }
    for (int band = group_band0; band < group_band1; ++band) {
      const int band_rows = band_rows_of(band);
      std::vector<char>& column_dirty = column_dirty_buf[band % slots];
      for (int k = 0; k < tiles_x; ++k) {
        const bool wrote = !tiles[static_cast<size_t>(band) * tiles_x + k].frames.empty();
        // Leading rows of the buffer that may hold pixels in this column (a
        // partial last band clears and writes only its own rows).
        int& d = dirty_rows_buf[band % slots][k];
        d = wrote ? std::max(d, band_rows) : (column_dirty[k] && d <= band_rows ? 0 : d);
        column_dirty[k] = wrote;
      }
    }
    for (size_t i = 0; i < n; ++i) {
      if (last_group[i] == group) cache.Release(i);
    }
    if (encode_tiles) continue;
    if (sink_done.valid()) sink_done.get();  // group - 1 is out: rethrows its error
    sink_done = std::async(std::launch::async, [&, group_band0, group_band1] {
      for (int band = group_band0; band < group_band1; ++band) {
        const uint8_t* rgba = band_rgba_buf[band % slots].data();
        const int32_t* source = options.keep_source_map ? band_source_buf[band % slots].data() : nullptr;
        sink.band(band * tp, band_rows_of(band), rgba, source);
      }
    });
  }
  // The tiles stage includes the sink work that overlapped the rendering;
  // what remains after the last band is the caller's (sink_s).
  report.tiles_s = timer.ElapsedSeconds();
  report.tiles_cpu_s = cpu_lap();
  Timer sink_timer;
  if (sink_done.valid()) sink_done.get();
  // The band buffers back to the pool, cleared where they hold pixels.
  for (int b = 0; b < slots; ++b) {
    for (int k = 0; k < tiles_x; ++k) {
      const Tile& t = tiles[k];
      for (int r = 0; r < dirty_rows_buf[b][k]; ++r) {
        std::memset(band_rgba_buf[b].data() + (static_cast<size_t>(r) * width + t.col0) * 4, 0,
                    static_cast<size_t>(t.col1 - t.col0) * 4);
      }
    }
    BandBufferPool::Instance().Give(std::move(band_rgba_buf[b]));
  }
  *sink_s = sink_timer.ElapsedSeconds();
  *sink_cpu_s = cpu_lap();

  const size_t covered = covered_cells + cache_reused_cells;
  report.tiles_rendered = tiles_done;
  for (size_t i = 0; i < n; ++i) {
    bool u = false;
    for (int t = 0; t < threads; ++t) u = u || used_by_thread[t][i];
    report.frames_used += u;
  }
  report.gsd_m = gsd;
  report.geo = geo;
  report.width = width;
  report.height = height;
  report.frame_loads = cache.loads();
  report.frames_blurred = blurred;
  report.tiles = tiles.size();
  report.tiles_processed = tiles_done + report.tiles_reused;
  if (tcache) report.cache_bytes = tcache->bytes();
  report.cells_covered = covered;
  report.cells_fast_path = fast_cells;
  report.cells_pair_path = pair_cells;
  report.cells_pair_faded = faded_cells;
  report.cells_interpolated = interp_cells;
  report.blocks_exact_fallback = fallback_blocks;
  report.coverage = static_cast<double>(covered) / (static_cast<double>(width) * height);
  report.illumination = light;
  report.total_s = total_timer.ElapsedSeconds();
  report.total_cpu_s = CpuSeconds() - cpu_start;
  if (report_out) *report_out = report;
}

}  // namespace

OrthoReport UpdateOrthoTileCache(const FrameSource& frames, const CameraModel& camera,
                                 const std::vector<Rigid3d>& world_from_cam, const terrain::Terrain& terrain,
                                 const LocalFrame& frame, const OrthoOptions& options,
                                 const std::vector<bool>& settled, OrthoTileCache* cache) {
  if (!cache) throw OptionsError("UpdateOrthoTileCache: no cache");
  OrthoOptions opt = options;
  opt.tile_cache = cache;
  opt.keep_source_map = false;
  OrthoSink sink;
  sink.grid = [](const io::GeoTransform&, int, int) {};
  double sink_s = 0, sink_cpu_s = 0;
  OrthoReport report;
  RenderOrtho(frames, camera, world_from_cam, terrain, frame, opt, sink, &report, &sink_s, &sink_cpu_s,
              &settled);
  report.tiles_s += sink_s;
  report.tiles_cpu_s += sink_cpu_s;
  return report;
}

OrthoImage ComputeOrthophoto(const FrameSource& frames, const CameraModel& camera,
                             const std::vector<Rigid3d>& world_from_cam, const terrain::Terrain& terrain,
                             const LocalFrame& frame, const OrthoOptions& options_in,
                             OrthoReport* report_out) {
  OrthoOptions options = options_in;
  options.tile_cache = nullptr;  // the cache holds encoded tiles: not for an in-memory image
  OrthoImage image;
  OrthoSink sink;
  sink.grid = [&](const io::GeoTransform& geo, int width, int height) {
    image.geo = geo;
    image.width = width;
    image.height = height;
    image.rgba.resize(static_cast<size_t>(width) * height * 4);  // zero pages, see ZeroPageAllocator
    if (options.keep_source_map) image.source_frame.assign(static_cast<size_t>(width) * height, -1);
  };
  sink.band = [&](int row0, int rows, const uint8_t* rgba, const int32_t* source) {
    const size_t first = static_cast<size_t>(row0) * image.width,
                 cells = static_cast<size_t>(rows) * image.width;
    std::memcpy(image.rgba.data() + first * 4, rgba, cells * 4);
    if (source) std::copy(source, source + cells, image.source_frame.begin() + first);
  };
  OrthoReport report;
  double sink_s = 0, sink_cpu_s = 0;
  RenderOrtho(frames, camera, world_from_cam, terrain, frame, options, sink, &report, &sink_s, &sink_cpu_s);
  report.tiles_s += sink_s;  // assembling the image is part of the tiles here
  report.tiles_cpu_s += sink_cpu_s;
  if (report_out) *report_out = report;
  return image;
}

void WriteOrthoGeoTiff(const OrthoImage& image, const std::string& path, const io::GeoTiffOptions& tiff) {
  io::WriteGeoTiff(path, io::RasterView::Uint8(image.width, image.height, 4, image.rgba.data()), image.geo,
                   std::nullopt, tiff);
}

OrthoReport BuildOrthophoto(const FrameSource& frames, const CameraModel& camera,
                            const std::vector<Rigid3d>& world_from_cam, const terrain::Terrain& terrain,
                            const LocalFrame& frame, const OrthoOptions& options,
                            const std::string& out_tif) {
  Timer total;
  const double cpu0 = CpuSeconds();
  OrthoReport report;
  OrthoOptions opt = options;
  opt.keep_source_map = false;
  // The GeoTIFF is written as the bands come: the full raster never exists.
  std::unique_ptr<io::GeoTiffStreamWriter> writer;
  OrthoSink sink;
  sink.grid = [&](const io::GeoTransform& geo, int width, int height) {
    // One thread: it runs beside the rendering threads (RenderOrtho's sink).
    writer = std::make_unique<io::GeoTiffStreamWriter>(out_tif, width, height, 4, geo, options.tiff, 1);
  };
  sink.band = [&](int, int rows, const uint8_t* rgba, const int32_t*) { writer->AppendRows(rgba, rows); };
  sink.encoded_band = [&](int, int rows, const std::vector<io::GeoTiffStreamWriter::EncodedTile>& level0,
                          const std::vector<io::GeoTiffStreamWriter::EncodedTile>& level1,
                          const uint8_t* level1_pixels) {
    if (writer->num_overview_levels() == 0) {
      writer->AppendEncodedRows(rows, level0, {}, nullptr);
    } else {
      writer->AppendEncodedRows(rows, level0, level1, level1_pixels);
    }
  };
  double sink_s = 0, sink_cpu_s = 0;
  RenderOrtho(frames, camera, world_from_cam, terrain, frame, opt, sink, &report, &sink_s, &sink_cpu_s);
  Timer timer;
  const double cpu1 = CpuSeconds();
  writer->Finish();
  report.write_s = sink_s + timer.ElapsedSeconds();
  report.write_cpu_s = sink_cpu_s + CpuSeconds() - cpu1;
  report.total_s = total.ElapsedSeconds();
  report.total_cpu_s = CpuSeconds() - cpu0;
  return report;
}

}  // namespace ortho
}  // namespace orthofuse
