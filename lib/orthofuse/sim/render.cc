// RenderFrame: what the nadir camera sees.
//
// Per frame:
//  1. On a coarse grid of pixels (every kGridPx px, plus the last row and
//     column) exactly: pixel -> undistorted ray (CameraModel::Unproject) ->
//     world ray -> ray/terrain intersection (Scene::IntersectGround). The
//     pixel footprint is the square root of the ground area of one pixel
//     (|dX/du x dX/dv|, from the neighbouring grid nodes), and the
//     vignetting is v = 0.4 + 0.6 cos^4(theta) with theta the off-axis angle.
//  2. Every pixel interpolates (x, y, footprint, vignetting) bilinearly in
//     its grid cell (all four vary smoothly: over 8 px the interpolation error
//     of the ground point is < 0.01 px), evaluates Scene::Albedo prefiltered
//     by its footprint, and applies: exposure (kExposure * per-frame gain),
//     vignetting, sensor noise (shot + read, Gaussian-like from a per-pixel
//     hash, so the result does not depend on the thread schedule), the sRGB
//     transfer curve and 8-bit quantisation.
// Rows are rendered in parallel with OpenMP.
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "orthofuse/sim/random.h"
#include "orthofuse/sim/simulator.h"

namespace orthofuse {
namespace sim {
namespace {

constexpr int kGridPx = 8;
constexpr float kExposure = 1.8f;     // linear signal per unit albedo at gain 1
constexpr float kReadNoise2 = 1.0e-5f;  // read noise variance (linear units^2)
constexpr float kShotNoise = 2.0e-4f;   // shot noise variance per unit signal
constexpr int kLutSize = 16384;

struct GridNode {
  double x = 0, y = 0;  // world ground point, m
  double footprint = 0.05;
  double vignetting = 1;
  bool valid = false;
};

const std::vector<uint8_t>& SrgbLut() {
  static const std::vector<uint8_t> lut = [] {
    std::vector<uint8_t> t(kLutSize + 1);
    for (int i = 0; i <= kLutSize; ++i) {
      const double v = static_cast<double>(i) / kLutSize;
      const double s = v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
      t[i] = static_cast<uint8_t>(std::clamp(std::lround(255.0 * s), 0L, 255L));
    }
    return t;
  }();
  return lut;
}

// Approximately standard normal from a 32-bit hash: Irwin-Hall sum of its
// four bytes (variance 4 * (256^2 - 1) / 12).
inline float HashNormal(uint32_t h) {
  const int sum = static_cast<int>(h & 0xFF) + static_cast<int>((h >> 8) & 0xFF) + static_cast<int>((h >> 16) & 0xFF) +
                  static_cast<int>(h >> 24);
  return (static_cast<float>(sum) - 510.0f) * (1.0f / 147.8f);
}

}  // namespace

cv::Mat RenderFrame(const SimulatedFlight& sim, size_t i) {
  if (i >= sim.truth.world_from_cam.size()) {
    throw std::out_of_range("RenderFrame: frame " + std::to_string(i) + " of " +
                            std::to_string(sim.truth.world_from_cam.size()));
  }
  if (!sim.scene) throw std::invalid_argument("RenderFrame: simulated flight has no scene");
  const CameraModel& cam = sim.flight.cam.model;
  const Scene& scene = *sim.scene;
  const Rigid3d& world_from_cam = sim.truth.world_from_cam[i];
  const float gain = static_cast<float>(sim.truth.frame_exposure_gain.empty() ? 1.0 : sim.truth.frame_exposure_gain[i]);
  const int W = cam.width, H = cam.height;
  const int gw = (W - 1 + kGridPx - 1) / kGridPx + 1, gh = (H - 1 + kGridPx - 1) / kGridPx + 1;

  // 1. Exact ground points on the grid.
  std::vector<GridNode> grid(static_cast<size_t>(gw) * gh);
  const Eigen::Vector3d centre = world_from_cam.translation;
  const double max_t = 1e4;
#pragma omp parallel for schedule(static)
  for (int gy = 0; gy < gh; ++gy) {
    for (int gx = 0; gx < gw; ++gx) {
      GridNode& n = grid[static_cast<size_t>(gy) * gw + gx];
      const Eigen::Vector3d ray_c = cam.Unproject({std::min(gx * kGridPx, W - 1) * 1.0, std::min(gy * kGridPx, H - 1) * 1.0});
      const Eigen::Vector3d ray_w = world_from_cam.rotation * ray_c;
      double t;
      if (scene.IntersectGround(centre, ray_w, max_t, &t)) {
        const Eigen::Vector3d p = centre + t * ray_w;
        n.x = p.x();
        n.y = p.y();
        n.valid = true;
      }
      const double c2 = 1.0 / ray_c.squaredNorm();  // cos^2 of the off-axis angle
      n.vignetting = 0.4 + 0.6 * c2 * c2;
    }
  }
  for (int gy = 0; gy < gh; ++gy) {
    for (int gx = 0; gx < gw; ++gx) {
      GridNode& n = grid[static_cast<size_t>(gy) * gw + gx];
      if (!n.valid) continue;
      const int ax = gx + 1 < gw ? gx + 1 : gx - 1, ay = gy + 1 < gh ? gy + 1 : gy - 1;
      const GridNode& nx = grid[static_cast<size_t>(gy) * gw + ax];
      const GridNode& ny = grid[static_cast<size_t>(ay) * gw + gx];
      if (!nx.valid || !ny.valid) continue;
      const double dpx = std::abs(std::min(ax * kGridPx, W - 1) - std::min(gx * kGridPx, W - 1));
      const double dpy = std::abs(std::min(ay * kGridPx, H - 1) - std::min(gy * kGridPx, H - 1));
      const double ux = (nx.x - n.x) / dpx, uy = (nx.y - n.y) / dpx;
      const double vx = (ny.x - n.x) / dpy, vy = (ny.y - n.y) / dpy;
      n.footprint = std::sqrt(std::abs(ux * vy - uy * vx));
    }
  }
  for (const GridNode& n : grid) {
    if (!n.valid) throw std::runtime_error("RenderFrame: a viewing ray of frame " + std::to_string(i) + " misses the ground");
  }

  // 2. Pixels.
  cv::Mat image(H, W, CV_8UC3);
  const std::vector<uint8_t>& lut = SrgbLut();
  const uint32_t noise_seed = static_cast<uint32_t>(internal::SubSeed(sim.options.seed, internal::kStreamRender, 1000 + i));
  // Tiles are the grid cells; tile (tx, ty) holds the pixels whose
  // interpolation cell it is (the last row/column of tiles also the border).
#pragma omp parallel for schedule(dynamic, 1)
  for (int ty = 0; ty < gh - 1; ++ty) {
    const int y_begin = ty * kGridPx, y_end = ty == gh - 2 ? H : (ty + 1) * kGridPx;
    const int y0 = ty * kGridPx, y1 = std::min((ty + 1) * kGridPx, H - 1);
    double tile_x[(kGridPx + 1) * (kGridPx + 1)], tile_y[(kGridPx + 1) * (kGridPx + 1)];
    double tile_fp[(kGridPx + 1) * (kGridPx + 1)];
    float tile_vig[(kGridPx + 1) * (kGridPx + 1)];
    Eigen::Vector3f tile_albedo[(kGridPx + 1) * (kGridPx + 1)];
    for (int tx = 0; tx < gw - 1; ++tx) {
      const int x_begin = tx * kGridPx, x_end = tx == gw - 2 ? W : (tx + 1) * kGridPx;
      const int x0 = tx * kGridPx, x1 = std::min((tx + 1) * kGridPx, W - 1);
      const GridNode& a = grid[static_cast<size_t>(ty) * gw + tx];
      const GridNode& b = grid[static_cast<size_t>(ty) * gw + tx + 1];
      const GridNode& c = grid[static_cast<size_t>(ty + 1) * gw + tx];
      const GridNode& d = grid[static_cast<size_t>(ty + 1) * gw + tx + 1];
      size_t n = 0;
      for (int y = y_begin; y < y_end; ++y) {
        const double fy = y1 > y0 ? static_cast<double>(y - y0) / (y1 - y0) : 0.0;
        for (int x = x_begin; x < x_end; ++x, ++n) {
          const double fx = x1 > x0 ? static_cast<double>(x - x0) / (x1 - x0) : 0.0;
          const double w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
          tile_x[n] = w00 * a.x + w10 * b.x + w01 * c.x + w11 * d.x;
          tile_y[n] = w00 * a.y + w10 * b.y + w01 * c.y + w11 * d.y;
          tile_fp[n] = w00 * a.footprint + w10 * b.footprint + w01 * c.footprint + w11 * d.footprint;
          tile_vig[n] =
              static_cast<float>(w00 * a.vignetting + w10 * b.vignetting + w01 * c.vignetting + w11 * d.vignetting);
        }
      }
      scene.AlbedoBatch(tile_x, tile_y, tile_fp, n, tile_albedo);
      n = 0;
      for (int y = y_begin; y < y_end; ++y) {
        uint8_t* row = image.ptr<uint8_t>(y);
        for (int x = x_begin; x < x_end; ++x, ++n) {
          const float k = kExposure * gain * tile_vig[n];
          const uint32_t h = internal::HashLattice(x, y, noise_seed);
          for (int ch = 0; ch < 3; ++ch) {
            const float s = tile_albedo[n][2 - ch] * k;  // BGR
            const float noisy =
                s + std::sqrt(kReadNoise2 + kShotNoise * s) * HashNormal(internal::Fmix32(h + 0x9E3779B9u * ch));
            const int idx = static_cast<int>(std::clamp(noisy, 0.0f, 1.0f) * kLutSize + 0.5f);
            row[3 * x + ch] = lut[idx];
          }
        }
      }
    }
  }
  return image;
}

}  // namespace sim
}  // namespace orthofuse
