#include "orthofuse/ortho/evaluate.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "orthofuse/ortho/illumination.h"
#include "orthofuse/ortho/parallel.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace ortho {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr int kBlockPx = 128;  // exact map -> world conversion at the corners of blocks this size

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return kNan;
  const size_t k =
      std::min(v.size() - 1, static_cast<size_t>(std::ceil(p / 100.0 * v.size())) - (p > 0 ? 1 : 0));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// Parabola vertex offset through (-1, a), (0, b), (1, c).
double ParabolaPeak(double a, double b, double c) {
  const double d = a - 2 * b + c;
  if (!(d < 0)) return 0;
  return std::clamp(0.5 * (a - c) / d, -0.5, 0.5);
}

}  // namespace

std::string GeolocationOptions::Validate() const {
  std::ostringstream e;
  if (patch_px < 8 || patch_px > 1024)
    e << "patch_px must be in [8, 1024]";
  else if (step_px < 0)
    e << "step_px must be >= 0";
  else if (search_px < 2 || search_px > 256)
    e << "search_px must be in [2, 256]";
  else if (max_patches < 1)
    e << "max_patches must be >= 1";
  else if (!(min_ncc > -1 && min_ncc < 1))
    e << "min_ncc must be in (-1, 1)";
  else if (!(min_peak_margin >= 0))
    e << "min_peak_margin must be >= 0";
  else if (!(min_contrast >= 0))
    e << "min_contrast must be >= 0";
  else if (!(min_isotropy >= 0 && min_isotropy <= 1))
    e << "min_isotropy must be in [0, 1]";
  else if (refine_iterations < 1 || refine_iterations > 50)
    e << "refine_iterations must be in [1, 50]";
  return e.str();
}

OrthoImage OrthoFromGeoTiff(const io::GeoTiffRaster& raster, const std::string& path) {
  if (raster.type != io::SampleType::kUint8) throw InputError(path, 0, "an orthophoto must be 8-bit");
  if (raster.bands != 1 && raster.bands != 3 && raster.bands != 4) {
    throw InputError(path, 0,
                     "an orthophoto must have 1, 3 or 4 bands (got " + std::to_string(raster.bands) + ")");
  }
  OrthoImage o;
  o.geo = raster.geo;
  o.width = raster.width;
  o.height = raster.height;
  const size_t n = static_cast<size_t>(o.width) * o.height;
  o.rgba.resize(n * 4);
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* p = raster.uint8_pixels.data() + i * raster.bands;
    uint8_t* q = o.rgba.data() + 4 * i;
    if (raster.bands == 1) {
      q[0] = q[1] = q[2] = p[0];
      q[3] = 255;
    } else {
      q[0] = p[0];
      q[1] = p[1];
      q[2] = p[2];
      q[3] = raster.bands == 4 ? p[3] : 255;
    }
  }
  return o;
}

std::vector<float> OrthoLinearGrey(const OrthoImage& ortho) {
  const float* lut = SrgbToLinearTable();
  const size_t n = static_cast<size_t>(ortho.width) * ortho.height;
  std::vector<float> g(n);
#pragma omp parallel for schedule(static)
  for (long i = 0; i < static_cast<long>(n); ++i) {
    const uint8_t* p = ortho.rgba.data() + 4 * i;
    g[i] = p[3] == 0 ? std::numeric_limits<float>::quiet_NaN() : (lut[p[0]] + lut[p[1]] + lut[p[2]]) / 3.0f;
  }
  return g;
}

std::vector<float> RenderTruthGrey(const OrthoImage& ortho, const MapProjection& projection,
                                   const sim::Scene& scene, int col0, int row0, int cols, int rows,
                                   double dcol, double drow) {
  std::vector<float> out(static_cast<size_t>(cols) * rows);
  const int bx = (cols + kBlockPx - 1) / kBlockPx, by = (rows + kBlockPx - 1) / kBlockPx;
  const double gsd = ortho.geo.pixel_size_m;
  internal::ParallelFor(static_cast<long>(bx) * by, 0, 1, [&](long b) {
    const int c0 = col0 + (b % bx) * kBlockPx, r0 = row0 + (b / bx) * kBlockPx;
    const int c1 = std::min(col0 + cols, c0 + kBlockPx), r1 = std::min(row0 + rows, r0 + kBlockPx);
    const Eigen::Vector3d mid = projection.MapToWorld(
        {ortho.geo.CenterX(0.5 * (c0 + c1 - 1)), ortho.geo.CenterY(0.5 * (r0 + r1 - 1))}, 0.0);
    const TileWorldMap map(projection, ortho.geo, c0, r0, c1 - 1, r1 - 1,
                           scene.GroundHeight(mid.x(), mid.y()));
    const size_t n = static_cast<size_t>(c1 - c0) * (r1 - r0);
    std::vector<double> x(n), y(n), fp(n, gsd);
    std::vector<Eigen::Vector3f> albedo(n);
    size_t k = 0;
    for (int r = r0; r < r1; ++r) {
      for (int c = c0; c < c1; ++c, ++k) map.At(c + dcol, r + drow, &x[k], &y[k]);
    }
    scene.AlbedoBatch(x.data(), y.data(), fp.data(), n, albedo.data());
    k = 0;
    for (int r = r0; r < r1; ++r) {
      for (int c = c0; c < c1; ++c, ++k) {
        out[static_cast<size_t>(r - row0) * cols + (c - col0)] = albedo[k].mean();
      }
    }
  });
  return out;
}

GeolocationResult EvaluateGeolocation(const OrthoImage& ortho, const MapProjection& projection,
                                      const sim::Scene& scene, const GeolocationOptions& options) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("GeolocationOptions: " + e);
  GeolocationResult result;
  const int N = options.patch_px, S = options.search_px;
  if (ortho.width < N || ortho.height < N) return result;
  const std::vector<float> grey = OrthoLinearGrey(ortho);
  int step = options.step_px > 0 ? options.step_px : N;
  auto count = [&](int s) {
    return static_cast<size_t>((ortho.width - N) / s + 1) * static_cast<size_t>((ortho.height - N) / s + 1);
  };
  while (count(step) > static_cast<size_t>(options.max_patches)) {
    step =
        static_cast<int>(std::ceil(step * std::sqrt(static_cast<double>(count(step)) / options.max_patches)));
  }
  std::vector<std::pair<int, int>> corners;  // patch top-left (col, row)
  for (int r = 0; r + N <= ortho.height; r += step) {
    for (int c = 0; c + N <= ortho.width; c += step) corners.emplace_back(c, r);
  }
  std::vector<PatchOffset> found(corners.size());
  std::vector<char> tried(corners.size(), 0), used(corners.size(), 0);
  const double gsd = ortho.geo.pixel_size_m;
  internal::ParallelFor(static_cast<long>(corners.size()), 0, 1, [&](long k) {
    const auto [c0, r0] = corners[k];
    cv::Mat patch(N, N, CV_32F);
    bool complete = true;
    for (int r = 0; r < N && complete; ++r) {
      for (int c = 0; c < N; ++c) {
        const float v = grey[static_cast<size_t>(r0 + r) * ortho.width + c0 + c];
        if (std::isnan(v)) {
          complete = false;
          break;
        }
        patch.at<float>(r, c) = v;
      }
    }
    if (!complete) return;
    tried[k] = 1;
    cv::Scalar patch_mean, patch_std;
    cv::meanStdDev(patch, patch_mean, patch_std);
    if (!(patch_mean[0] > 0) || patch_std[0] / patch_mean[0] < 0.5 * options.min_contrast) return;
    const int W = N + 2 * S;
    const std::vector<float> truth = RenderTruthGrey(ortho, projection, scene, c0 - S, r0 - S, W, W);
    cv::Mat window(W, W, CV_32F, const_cast<float*>(truth.data()));
    // Texture of the truth patch at zero shift.
    double sum = 0, sum2 = 0, jxx = 0, jyy = 0, jxy = 0;
    for (int r = S; r < S + N; ++r) {
      for (int c = S; c < S + N; ++c) {
        const double v = window.at<float>(r, c);
        sum += v;
        sum2 += v * v;
        const double gx = 0.5 * (window.at<float>(r, c + 1) - window.at<float>(r, c - 1));
        const double gy = 0.5 * (window.at<float>(r + 1, c) - window.at<float>(r - 1, c));
        jxx += gx * gx;
        jyy += gy * gy;
        jxy += gx * gy;
      }
    }
    const double mean = sum / (N * N), var = std::max(0.0, sum2 / (N * N) - mean * mean);
    const double half = 0.5 * (jxx + jyy), root = std::sqrt(0.25 * (jxx - jyy) * (jxx - jyy) + jxy * jxy);
    const double lmax = half + root, lmin = half - root;
    if (!(mean > 0) || std::sqrt(var) / mean < options.min_contrast) return;
    if (!(lmax > 0) || lmin / lmax < options.min_isotropy) return;
    cv::Mat score;
    cv::matchTemplate(window, patch, score, cv::TM_CCOEFF_NORMED);
    double best;
    cv::Point at;
    cv::minMaxLoc(score, nullptr, &best, nullptr, &at);
    if (best < options.min_ncc || at.x <= 0 || at.y <= 0 || at.x >= 2 * S || at.y >= 2 * S) return;
    // Ambiguity: any other local maximum at least 2 px away must be clearly lower.
    double second = -1;
    for (int y = 1; y < 2 * S; ++y) {
      for (int x = 1; x < 2 * S; ++x) {
        if (std::abs(x - at.x) < 2 && std::abs(y - at.y) < 2) continue;
        const float v = score.at<float>(y, x);
        bool local_max = true;
        for (int dy = -1; dy <= 1 && local_max; ++dy) {
          for (int dx = -1; dx <= 1; ++dx) {
            if ((dx || dy) && score.at<float>(y + dy, x + dx) > v) {
              local_max = false;
              break;
            }
          }
        }
        if (local_max) second = std::max(second, static_cast<double>(v));
      }
    }
    if (second > best - options.min_peak_margin) return;
    double dx = at.x - S +
                ParabolaPeak(score.at<float>(at.y, at.x - 1), score.at<float>(at.y, at.x),
                             score.at<float>(at.y, at.x + 1));
    double dy = at.y - S +
                ParabolaPeak(score.at<float>(at.y - 1, at.x), score.at<float>(at.y, at.x),
                             score.at<float>(at.y + 1, at.x));
    // Gauss-Newton on ortho = a T(p + d) + b: unknowns (a, b, a ddx, a ddy),
    // T and its gradient rendered at the current d (one cell of margin).
    bool converged = false;
    for (int it = 0; it < options.refine_iterations; ++it) {
      const int M = N + 2;
      const std::vector<float> t = RenderTruthGrey(ortho, projection, scene, c0 - 1, r0 - 1, M, M, dx, dy);
      Eigen::Matrix4d h = Eigen::Matrix4d::Zero();
      Eigen::Vector4d g = Eigen::Vector4d::Zero();
      for (int r = 0; r < N; ++r) {
        for (int c = 0; c < N; ++c) {
          const size_t i = static_cast<size_t>(r + 1) * M + c + 1;
          const Eigen::Vector4d j(t[i], 1.0, 0.5 * (t[i + 1] - t[i - 1]), 0.5 * (t[i + M] - t[i - M]));
          h += j * j.transpose();
          g += j * patch.at<float>(r, c);
        }
      }
      const Eigen::Vector4d sol = h.ldlt().solve(g);
      if (!sol.allFinite() || !(sol(0) > 0)) break;
      const double ddx = sol(2) / sol(0), ddy = sol(3) / sol(0);
      if (std::abs(ddx) > 1 || std::abs(ddy) > 1) break;  // not a small correction: keep the NCC estimate
      dx += ddx;
      dy += ddy;
      if (std::hypot(ddx, ddy) < 0.002) {
        converged = true;
        break;
      }
    }
    if (!converged || std::abs(dx) > S || std::abs(dy) > S) return;
    // ortho(p) ~ truth(p + d): the content sits at p in the ortho but at p + d in truth.
    PatchOffset& o = found[k];
    o.col = c0 + 0.5 * N;
    o.row = r0 + 0.5 * N;
    o.error_east_m = -dx * gsd;
    o.error_north_m = dy * gsd;
    o.ncc = best;
    used[k] = 1;
  });
  std::vector<double> err_px;
  double sum2 = 0, se = 0, sn = 0;
  for (size_t k = 0; k < corners.size(); ++k) {
    result.patches_tried += tried[k];
    if (!used[k]) continue;
    result.patches.push_back(found[k]);
    const double e = std::hypot(found[k].error_east_m, found[k].error_north_m) / gsd;
    err_px.push_back(e);
    sum2 += e * e;
    se += found[k].error_east_m;
    sn += found[k].error_north_m;
  }
  result.patches_used = err_px.size();
  if (err_px.empty()) {
    result.rms_px = result.p95_px = result.max_px = result.rms_m = result.p95_m = kNan;
    return result;
  }
  result.rms_px = std::sqrt(sum2 / err_px.size());
  result.p95_px = Percentile(err_px, 95);
  result.max_px = *std::max_element(err_px.begin(), err_px.end());
  result.rms_m = result.rms_px * gsd;
  result.p95_m = result.p95_px * gsd;
  result.mean_east_m = se / err_px.size();
  result.mean_north_m = sn / err_px.size();
  return result;
}

CoverageResult EvaluateCoverage(const OrthoImage& ortho, const MapProjection& projection,
                                const sim::Scene& scene, const CameraModel& camera,
                                const std::vector<Rigid3d>& truth_world_from_cam, int step_px) {
  if (step_px < 1) throw OptionsError("EvaluateCoverage: step_px must be >= 1");
  if (std::string e = camera.Validate(); !e.empty()) throw OptionsError("EvaluateCoverage: camera: " + e);
  CoverageResult result;
  const size_t n = truth_world_from_cam.size();
  // Footprint boxes (map) of the truth cameras.
  struct Box {
    double x0, y0, x1, y1;
    Eigen::Matrix3d cam_from_world;
    Eigen::Vector3d centre;
  };
  std::vector<Box> boxes(n);
  std::vector<char> ok(n, 0);
  internal::ParallelFor(static_cast<long>(n), 0, 1, [&](long i) {
    const Rigid3d& pose = truth_world_from_cam[i];
    Box b{std::numeric_limits<double>::max(),           std::numeric_limits<double>::max(),
          std::numeric_limits<double>::lowest(),        std::numeric_limits<double>::lowest(),
          pose.rotation.conjugate().toRotationMatrix(), pose.translation};
    bool all = true;
    for (int k = 0; k < 32 && all; ++k) {
      const int side = k / 8;
      const double t = (k % 8) / 8.0, w = camera.width - 0.5, h = camera.height - 0.5;
      Eigen::Vector2d px;
      switch (side) {
        case 0:
          px = {-0.5 + t * (w + 0.5), -0.5};
          break;
        case 1:
          px = {w, -0.5 + t * (h + 0.5)};
          break;
        case 2:
          px = {w - t * (w + 0.5), h};
          break;
        default:
          px = {-0.5, h - t * (h + 0.5)};
          break;
      }
      const Eigen::Vector3d ray = pose.rotation * camera.Unproject(px);
      double tt;
      if (!scene.IntersectGround(pose.translation, ray, 1e4, &tt)) {
        all = false;
        break;
      }
      const Eigen::Vector2d en = projection.WorldToMap(pose.translation + tt * ray);
      b.x0 = std::min(b.x0, en.x());
      b.y0 = std::min(b.y0, en.y());
      b.x1 = std::max(b.x1, en.x());
      b.y1 = std::max(b.y1, en.y());
    }
    if (!all) return;
    boxes[i] = b;
    ok[i] = 1;
  });
  double x0 = std::numeric_limits<double>::max(), y0 = x0, x1 = std::numeric_limits<double>::lowest(),
         y1 = x1;
  for (size_t i = 0; i < n; ++i) {
    if (!ok[i]) continue;
    x0 = std::min(x0, boxes[i].x0);
    y0 = std::min(y0, boxes[i].y0);
    x1 = std::max(x1, boxes[i].x1);
    y1 = std::max(y1, boxes[i].y1);
  }
  if (!(x0 < x1)) return result;
  const io::GeoTransform& geo = ortho.geo;
  const double gsd = geo.pixel_size_m;
  // Sample grid: ortho pixel indices (possibly outside the ortho), every step_px.
  const int c_begin = static_cast<int>(std::floor((x0 - geo.x_min_m) / gsd));
  const int c_end = static_cast<int>(std::ceil((x1 - geo.x_min_m) / gsd));
  const int r_begin = static_cast<int>(std::floor((geo.y_max_m - y1) / gsd));
  const int r_end = static_cast<int>(std::ceil((geo.y_max_m - y0) / gsd));
  const int sc = (c_end - c_begin) / step_px + 1, sr = (r_end - r_begin) / step_px + 1;
  const int blocks_x = (sc + kBlockPx - 1) / kBlockPx, blocks_y = (sr + kBlockPx - 1) / kBlockPx;
  std::atomic<size_t> inside{0}, covered{0};
  internal::ParallelFor(static_cast<long>(blocks_x) * blocks_y, 0, 1, [&](long b) {
    const int i0 = (b % blocks_x) * kBlockPx, j0 = (b / blocks_x) * kBlockPx;
    const int i1 = std::min(sc, i0 + kBlockPx), j1 = std::min(sr, j0 + kBlockPx);
    const int c0 = c_begin + i0 * step_px, c1 = c_begin + (i1 - 1) * step_px;
    const int r0 = r_begin + j0 * step_px, r1 = r_begin + (j1 - 1) * step_px;
    const Eigen::Vector3d mid =
        projection.MapToWorld({geo.CenterX(0.5 * (c0 + c1)), geo.CenterY(0.5 * (r0 + r1))}, 0);
    const TileWorldMap map(projection, geo, c0, r0, c1, r1, scene.GroundHeight(mid.x(), mid.y()));
    const double bx0 = geo.x_min_m + c0 * gsd, bx1 = geo.x_min_m + (c1 + 1) * gsd;
    const double by1 = geo.y_max_m - r0 * gsd, by0 = geo.y_max_m - (r1 + 1) * gsd;
    std::vector<size_t> cands;
    for (size_t i = 0; i < n; ++i) {
      if (ok[i] && boxes[i].x1 >= bx0 && boxes[i].x0 <= bx1 && boxes[i].y1 >= by0 && boxes[i].y0 <= by1) {
        cands.push_back(i);
      }
    }
    if (cands.empty()) return;
    size_t in_block = 0, covered_block = 0;
    for (int j = j0; j < j1; ++j) {
      const int r = r_begin + j * step_px;
      for (int i = i0; i < i1; ++i) {
        const int c = c_begin + i * step_px;
        double x, y;
        map.At(c, r, &x, &y);
        const Eigen::Vector3d p(x, y, scene.GroundHeight(x, y));
        bool in = false;
        for (size_t f : cands) {
          Eigen::Vector2d px;
          if (camera.Project(boxes[f].cam_from_world * (p - boxes[f].centre), &px) && camera.InImage(px)) {
            in = true;
            break;
          }
        }
        if (!in) continue;
        ++in_block;
        if (c >= 0 && r >= 0 && c < ortho.width && r < ortho.height &&
            ortho.rgba[(static_cast<size_t>(r) * ortho.width + c) * 4 + 3] != 0) {
          ++covered_block;
        }
      }
    }
    inside += in_block;
    covered += covered_block;
  });
  result.footprint_samples = inside;
  result.covered_samples = covered;
  result.fraction = inside ? static_cast<double>(covered) / inside : 0.0;
  result.footprint_area_m2 = inside * (step_px * gsd) * (step_px * gsd);
  return result;
}

DtmErrorResult EvaluateDtm(const io::GeoTiffRaster& dtm, const MapProjection& projection,
                           const sim::Scene& scene) {
  DtmErrorResult result;
  if (dtm.type != io::SampleType::kFloat32 || dtm.bands != 1) return result;
  std::vector<double> err(static_cast<size_t>(dtm.width) * dtm.height, kNan);
  internal::ParallelFor(dtm.height, 0, 4, [&](long r) {
    for (int c = 0; c < dtm.width; ++c) {
      const float v = dtm.FloatAt(c, r);
      if (!std::isfinite(v) || (dtm.nodata && v == static_cast<float>(*dtm.nodata))) continue;
      const Eigen::Vector3d p = projection.MapToWorld({dtm.geo.CenterX(c), dtm.geo.CenterY(r)}, 0.0);
      const double z = scene.GroundHeight(p.x(), p.y());
      const double h = projection.frame().ToGeodetic({p.x(), p.y(), z}).height_m;
      err[static_cast<size_t>(r) * dtm.width + c] = v - h;
    }
  });
  std::vector<double> abs_err;
  double s = 0, s2 = 0;
  for (double e : err) {
    if (std::isnan(e)) continue;
    s += e;
    s2 += e * e;
    abs_err.push_back(std::abs(e));
  }
  result.cells = abs_err.size();
  if (abs_err.empty()) return result;
  result.mean_m = s / abs_err.size();
  result.rms_m = std::sqrt(s2 / abs_err.size());
  result.p95_abs_m = Percentile(abs_err, 95);
  result.max_abs_m = *std::max_element(abs_err.begin(), abs_err.end());
  return result;
}

std::string SeamOptions::Validate() const {
  if (gap_px < 0 || gap_px > 1000) return "gap_px must be in [0, 1000]";
  if (window_px < 1 || window_px > 1000) return "window_px must be in [1, 1000]";
  if (half_width_px < 0 || half_width_px > 1000) return "half_width_px must be in [0, 1000]";
  if (min_crossings < 1) return "min_crossings must be >= 1";
  return "";
}

SeamResult EvaluateSeams(const OrthoImage& ortho, const std::vector<float>& truth_grey,
                         const SeamOptions& options) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("SeamOptions: " + e);
  const size_t n = static_cast<size_t>(ortho.width) * ortho.height;
  if (ortho.source_frame.size() != n) throw OptionsError("EvaluateSeams: the ortho has no source map");
  if (truth_grey.size() != n) throw OptionsError("EvaluateSeams: truth raster size differs from the ortho");
  const std::vector<float> grey = OrthoLinearGrey(ortho);
  const int W = ortho.width, H = ortho.height;
  auto src = [&](int c, int r) { return ortho.source_frame[static_cast<size_t>(r) * W + c]; };
  // Mean ortho and truth over the window starting `from` cells away along (ex, ey).
  auto side = [&](int c, int r, int ex, int ey, int from, double* o, double* t) {
    double so = 0, st = 0;
    int cnt = 0;
    for (int d = from; d < from + options.window_px; ++d) {
      for (int l = -options.half_width_px; l <= options.half_width_px; ++l) {
        const int cc = c + ex * d + ey * l, rr = r + ey * d + ex * l;
        if (cc < 0 || rr < 0 || cc >= W || rr >= H) return false;
        const size_t i = static_cast<size_t>(rr) * W + cc;
        if (std::isnan(grey[i]) || !(truth_grey[i] > 0)) return false;
        so += grey[i];
        st += truth_grey[i];
        ++cnt;
      }
    }
    *o = so / cnt;
    *t = st / cnt;
    return *o > 0 && *t > 0;
  };
  std::map<std::pair<int, int>, std::pair<double, size_t>> acc;
  for (int r = 0; r < H; ++r) {
    for (int c = 0; c < W; ++c) {
      const int a = src(c, r);
      if (a < 0) continue;
      for (int dir = 0; dir < 2; ++dir) {
        const int ex = dir == 0 ? 1 : 0, ey = 1 - ex;
        if (c + ex >= W || r + ey >= H) continue;
        const int b = src(c + ex, r + ey);
        if (b < 0 || b == a) continue;
        // Windows: behind (c, r) going -e, and beyond (c + e, r + e) going +e.
        double o0, t0, o1, t1;
        if (!side(c, r, -ex, -ey, options.gap_px, &o0, &t0)) continue;
        if (!side(c + ex, r + ey, ex, ey, options.gap_px, &o1, &t1)) continue;
        double step = std::log((o1 / t1) / (o0 / t0));  // from a's side to b's side
        int fa = a, fb = b;
        if (fa > fb) {
          std::swap(fa, fb);
          step = -step;
        }
        auto& e = acc[{fa, fb}];
        e.first += step;
        ++e.second;
      }
    }
  }
  SeamResult result;
  double sum2 = 0;
  for (const auto& [key, v] : acc) {
    if (v.second < static_cast<size_t>(options.min_crossings)) continue;
    SeamStep s{key.first, key.second, v.second, v.first / v.second};
    result.seams.push_back(s);
    result.crossings += v.second;
    sum2 += v.second * s.mean_step * s.mean_step;
    result.max_abs_step = std::max(result.max_abs_step, std::abs(s.mean_step));
  }
  result.rms_step = result.crossings ? std::sqrt(sum2 / result.crossings) : 0.0;
  return result;
}

AteResult EvaluateTrajectory(const TumTrajectory& estimate, const sim::Truth& truth,
                             const LocalFrame& truth_frame) {
  AteResult result;
  // Estimate world -> truth world (identity when the origins agree).
  bool same = true;
  std::unique_ptr<LocalFrame> est_frame;
  Eigen::Matrix3d r_te = Eigen::Matrix3d::Identity();
  if (estimate.origin) {
    const GeodeticPoint& a = *estimate.origin;
    const GeodeticPoint& b = truth_frame.origin();
    same = std::abs(a.lat_deg - b.lat_deg) < 1e-10 && std::abs(a.lon_deg - b.lon_deg) < 1e-10 &&
           std::abs(a.height_m - b.height_m) < 1e-6;
    if (!same) {
      est_frame = std::make_unique<LocalFrame>(a);
      const Eigen::Vector3d o = truth_frame.ToEnu(est_frame->ToGeodetic(Eigen::Vector3d::Zero()));
      for (int k = 0; k < 3; ++k) {
        r_te.col(k) = truth_frame.ToEnu(est_frame->ToGeodetic(Eigen::Vector3d::Unit(k))) - o;
      }
      Eigen::JacobiSVD<Eigen::Matrix3d> svd(r_te, Eigen::ComputeFullU | Eigen::ComputeFullV);
      r_te = svd.matrixU() * svd.matrixV().transpose();
    }
  }
  const std::vector<Rigid3d> est = PosesAtTimes(estimate, truth.frame_t_ns, 1000000, false);
  double s2 = 0, sh = 0, sv = 0, sr = 0;
  for (size_t i = 0; i < est.size(); ++i) {
    if (!est[i].translation.allFinite()) continue;
    Eigen::Vector3d p = est[i].translation;
    Eigen::Quaterniond q = est[i].rotation;
    if (!same) {
      p = truth_frame.ToEnu(est_frame->ToGeodetic(p));
      q = Eigen::Quaterniond(r_te) * q;
    }
    const Eigen::Vector3d d = p - truth.world_from_cam[i].translation;
    s2 += d.squaredNorm();
    sh += d.head<2>().squaredNorm();
    sv += d.z() * d.z();
    const double rot = RotationDistanceRad(q, truth.world_from_cam[i].rotation) * 180.0 / M_PI;
    sr += rot * rot;
    result.max_m = std::max(result.max_m, d.norm());
    ++result.matched;
  }
  if (result.matched == 0) return result;
  const double m = static_cast<double>(result.matched);
  result.rms_m = std::sqrt(s2 / m);
  result.rms_horizontal_m = std::sqrt(sh / m);
  result.rms_vertical_m = std::sqrt(sv / m);
  result.rms_rotation_deg = std::sqrt(sr / m);
  return result;
}

RgbaDifference CompareRgba(const io::GeoTiffRaster& a, const io::GeoTiffRaster& b) {
  RgbaDifference d;
  if (a.bands != 4 || b.bands != 4 || a.type != io::SampleType::kUint8 || b.type != io::SampleType::kUint8 ||
      a.width != b.width || a.height != b.height || a.uint8_pixels.size() != b.uint8_pixels.size()) {
    return d;
  }
  d.comparable = true;
  double sum_max = 0, sum_abs = 0;
  for (size_t c = 0; c + 3 < a.uint8_pixels.size(); c += 4) {
    const uint8_t* p = &a.uint8_pixels[c];
    const uint8_t* q = &b.uint8_pixels[c];
    if ((p[3] == 0) != (q[3] == 0)) ++d.alpha_mismatch;
    if (p[3] == 0 || q[3] == 0) continue;
    int m = 0;
    for (int ch = 0; ch < 3; ++ch) {
      const int e = std::abs(int(p[ch]) - int(q[ch]));
      m = std::max(m, e);
      sum_abs += e;
    }
    ++d.covered;
    d.within2 += m <= 2;
    d.max = std::max(d.max, m);
    sum_max += m;
  }
  if (d.covered) {
    d.mean_max = sum_max / d.covered;
    d.mean_abs = sum_abs / (3.0 * d.covered);
  }
  return d;
}

}  // namespace ortho
}  // namespace orthofuse
