// Terrain::FromPoints: points -> control values -> spike check -> ground
// filter -> smoothing -> fill (the steps documented at GridOptions in
// terrain.h).
#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "orthofuse/terrain/terrain.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace terrain {
namespace {

constexpr float kNanF = std::numeric_limits<float>::quiet_NaN();
constexpr float kInfF = std::numeric_limits<float>::infinity();
// A grid larger than this is a symptom of stray far-away points.
constexpr size_t kMaxCells = 200'000'000;

// Percentile (linear interpolation between order statistics, "type 7") of
// values[0, n); reorders the values.
float Percentile(float* values, size_t n, double percentile) {
  const double pos = percentile / 100.0 * static_cast<double>(n - 1);
  const size_t k = static_cast<size_t>(pos);
  std::nth_element(values, values + k, values + n);
  const float lo = values[k];
  if (k + 1 >= n) return lo;
  const float hi = *std::min_element(values + k + 1, values + n);
  return static_cast<float>(lo + (pos - k) * (hi - lo));
}

// Replaces *out by the measured (non-NaN) values in the (2w+1)^2 window
// around (c, r), clamped to the grid; the centre unless skip_centre, and no
// cell where `exclude` (optional) is set.
void GatherWindow(const GridGeometry& g, const std::vector<float>& values, int c, int r, int w,
                  bool skip_centre, std::vector<float>* out, const std::vector<uint8_t>* exclude = nullptr) {
  out->clear();
  for (int rr = std::max(0, r - w); rr <= std::min(g.rows - 1, r + w); ++rr) {
    for (int cc = std::max(0, c - w); cc <= std::min(g.cols - 1, c + w); ++cc) {
      const size_t j = g.Index(cc, rr);
      if ((skip_centre && rr == r && cc == c) || std::isnan(values[j]) || (exclude && (*exclude)[j]))
        continue;
      out->push_back(values[j]);
    }
  }
}

// Control value per cell from its points (NaN when it has too few).
std::vector<float> ControlValues(const std::vector<Eigen::Vector3d>& points, const GridGeometry& g,
                                 const GridOptions& o, GridReport* report) {
  const size_t n = points.size(), num_cells = g.NumCells();
  // Counting sort of the point heights by cell.
  std::vector<uint32_t> cell_of(n);
  constexpr uint32_t kOutside = std::numeric_limits<uint32_t>::max();
#pragma omp parallel for schedule(static)
  for (size_t i = 0; i < n; ++i) {
    int c, r;
    const Eigen::Vector3d& p = points[i];
    cell_of[i] =
        p.allFinite() && g.CellOf(p.x(), p.y(), &c, &r) ? static_cast<uint32_t>(g.Index(c, r)) : kOutside;
  }
  std::vector<uint32_t> start(num_cells + 1, 0);
  for (size_t i = 0; i < n; ++i) {
    if (cell_of[i] != kOutside) ++start[cell_of[i] + 1];
  }
  for (size_t c = 0; c < num_cells; ++c) start[c + 1] += start[c];
  report->points_used = start[num_cells];
  std::vector<float> z(start[num_cells]);
  {
    std::vector<uint32_t> fill(start.begin(), start.end() - 1);
    for (size_t i = 0; i < n; ++i) {
      if (cell_of[i] != kOutside) z[fill[cell_of[i]]++] = static_cast<float>(points[i].z());
    }
  }
  std::vector<float> control(num_cells, kNanF);
  const size_t min_points = static_cast<size_t>(o.min_points_per_cell);
#pragma omp parallel for schedule(dynamic, 1024)
  for (size_t c = 0; c < num_cells; ++c) {
    const size_t count = start[c + 1] - start[c];
    if (count >= min_points && count > 0) {
      control[c] = Percentile(z.data() + start[c], count, o.ground_percentile);
    }
  }
  if (o.low_outlier_margin_m <= 0) return control;

  // Second pass without the points far below the local ground level: the
  // reference is a quantile (the median by default) of the first-pass values
  // around each cell, robust to the few cells a low outlier pulled down, so
  // multipath and clutter that survived the outlier removal no longer drag
  // the percentile down.
  const int w = o.low_outlier_window_cells;
  std::vector<float> reference(num_cells, kNanF);
#pragma omp parallel
  {
    std::vector<float> window;
#pragma omp for schedule(dynamic, 16)
    for (int r = 0; r < g.rows; ++r) {
      for (int c = 0; c < g.cols; ++c) {
        if (std::isnan(control[g.Index(c, r)])) continue;
        GatherWindow(g, control, c, r, w, /*skip_centre=*/false, &window);
        reference[g.Index(c, r)] =
            Percentile(window.data(), window.size(), o.low_outlier_reference_percentile);
      }
    }
  }
  size_t dropped = 0;
#pragma omp parallel for schedule(dynamic, 1024) reduction(+ : dropped)
  for (size_t c = 0; c < num_cells; ++c) {
    if (std::isnan(reference[c])) continue;
    const float floor = reference[c] - static_cast<float>(o.low_outlier_margin_m);
    float* begin = z.data() + start[c];
    float* end = z.data() + start[c + 1];
    float* kept_end = std::partition(begin, end, [floor](float v) { return v >= floor; });
    dropped += end - kept_end;
    const size_t count = kept_end - begin;
    control[c] = count >= min_points && count > 0 ? Percentile(begin, count, o.ground_percentile) : kNanF;
  }
  report->points_below_ground = dropped;
  return control;
}

// Rejects cells that differ from the median of their measured neighbours by
// more than the threshold. Judged on the input values (order independent).
size_t RejectSpikes(const GridGeometry& g, const GridOptions& o, std::vector<float>* control) {
  const int w = o.spike_window_cells;
  if (w == 0) return 0;
  const std::vector<float> in = *control;
  size_t rejected = 0;
#pragma omp parallel reduction(+ : rejected)
  {
    std::vector<float> neighbors;
    neighbors.reserve((2 * w + 1) * (2 * w + 1));
#pragma omp for schedule(dynamic, 16)
    for (int r = 0; r < g.rows; ++r) {
      for (int c = 0; c < g.cols; ++c) {
        const float v = in[g.Index(c, r)];
        if (std::isnan(v)) continue;
        GatherWindow(g, in, c, r, w, /*skip_centre=*/true, &neighbors);
        if (static_cast<int>(neighbors.size()) < o.spike_min_neighbors) continue;
        const size_t mid = neighbors.size() / 2;
        std::nth_element(neighbors.begin(), neighbors.begin() + mid, neighbors.end());
        if (std::abs(v - neighbors[mid]) > o.spike_threshold_m) {
          (*control)[g.Index(c, r)] = kNanF;
          ++rejected;
        }
      }
    }
  }
  return rejected;
}

// Running minimum (or maximum) over a centred window of 2h+1 samples with the
// van Herk / Gil-Werman algorithm (3 comparisons per sample for any h).
// Samples equal to the identity (+inf for min, -inf for max) mean "no data".
template <bool kMax>
void RunningExtremum(const float* in, int n, int h, float* out, std::vector<float>* prefix,
                     std::vector<float>* suffix) {
  const int window = 2 * h + 1;
  const float identity = kMax ? -kInfF : kInfF;
  auto better = [](float a, float b) { return kMax ? std::max(a, b) : std::min(a, b); };
  // Padded sequence x[j] = in[j - h] (identity outside), j in [0, n + 2h).
  const int padded = n + 2 * h;
  const int blocks_len = (padded + window - 1) / window * window;
  prefix->resize(blocks_len);
  suffix->resize(blocks_len);
  auto x = [&](int j) { return (j >= h && j < n + h) ? in[j - h] : identity; };
  for (int b = 0; b < blocks_len; b += window) {
    float run = identity;
    for (int j = b; j < b + window; ++j) (*prefix)[j] = run = better(run, x(j));
    run = identity;
    for (int j = b + window - 1; j >= b; --j) (*suffix)[j] = run = better(run, x(j));
  }
  // Window [i, i + 2h] in padded coordinates = output i.
  for (int i = 0; i < n; ++i) out[i] = better((*suffix)[i], (*prefix)[i + window - 1]);
}

// Square-window erosion (kMax = false) or dilation of a grid, separable.
template <bool kMax>
void Morph(const GridGeometry& g, int h, const std::vector<float>& in, std::vector<float>* out) {
  std::vector<float> tmp(in.size());
  out->resize(in.size());
#pragma omp parallel
  {
    std::vector<float> prefix, suffix, line_in(g.rows), line_out(g.rows);
#pragma omp for schedule(static)
    for (int r = 0; r < g.rows; ++r) {
      RunningExtremum<kMax>(in.data() + g.Index(0, r), g.cols, h, tmp.data() + g.Index(0, r), &prefix,
                            &suffix);
    }
#pragma omp for schedule(static)
    for (int c = 0; c < g.cols; ++c) {
      for (int r = 0; r < g.rows; ++r) line_in[r] = tmp[g.Index(c, r)];
      RunningExtremum<kMax>(line_in.data(), g.rows, h, line_out.data(), &prefix, &suffix);
      for (int r = 0; r < g.rows; ++r) (*out)[g.Index(c, r)] = line_out[r];
    }
  }
}

// Median over the (2w+1)^2 window of each measured cell, taking a neighbour
// only together with its mirror image through the cell (both measured):
// the sample is then centro-symmetric and a plane keeps its value exactly,
// also at the edge of the data, where a plain median would be biased by
// slope x offset. Where no mirror pair is complete (the cell would stay
// unsmoothed, and a stray return in it uncorrected) the plain median of the
// measured window cells is used.
std::vector<float> SymmetricMedianSmooth(const GridGeometry& g, int w, const std::vector<float>& in) {
  std::vector<float> out(in.size(), kNanF);
#pragma omp parallel
  {
    std::vector<float> window;
#pragma omp for schedule(dynamic, 16)
    for (int r = 0; r < g.rows; ++r) {
      for (int c = 0; c < g.cols; ++c) {
        const float v0 = in[g.Index(c, r)];
        if (std::isnan(v0)) continue;
        window.assign(1, v0);
        for (int dr = -w; dr <= w; ++dr) {
          for (int dc = -w; dc <= w; ++dc) {
            if (dr < 0 || (dr == 0 && dc <= 0)) continue;  // each pair once
            const int c1 = c + dc, r1 = r + dr, c2 = c - dc, r2 = r - dr;
            if (c1 < 0 || r1 < 0 || c2 < 0 || r2 < 0 || c1 >= g.cols || c2 >= g.cols || r1 >= g.rows ||
                r2 >= g.rows) {
              continue;
            }
            const float a = in[g.Index(c1, r1)], b = in[g.Index(c2, r2)];
            if (std::isnan(a) || std::isnan(b)) continue;
            window.push_back(a);
            window.push_back(b);
          }
        }
        if (window.size() == 1) {  // no complete pair: the plain median of the window
          GatherWindow(g, in, c, r, w, /*skip_centre=*/false, &window);
        }
        out[g.Index(c, r)] = Percentile(window.data(), window.size(), 50.0);
      }
    }
  }
  return out;
}

// Progressive morphological filter (Zhang et al. 2003): rejects cells that
// rise above successive openings by more than the window's threshold.
size_t GroundFilter(const GridGeometry& g, const GridOptions& o, std::vector<float>* control) {
  if (o.ground_max_window_m <= 0) return 0;
  const size_t num_cells = g.NumCells();
  std::vector<uint8_t> nonground(num_cells, 0);
  // Surface: NaN -> +inf so that erosion ignores empty cells.
  std::vector<float> surface(num_cells), eroded, opened;
  for (size_t i = 0; i < num_cells; ++i) surface[i] = std::isnan((*control)[i]) ? kInfF : (*control)[i];
  int previous_window = 1;
  for (int k = 1;; ++k) {
    const int window = (1 << k) + 1;
    if (window * g.cell_m > o.ground_max_window_m) break;
    Morph<false>(g, window / 2, surface, &eroded);
    for (float& v : eroded) {
      if (v == kInfF) v = -kInfF;  // no data in the window: ignored by the dilation
    }
    Morph<true>(g, window / 2, eroded, &opened);
    const double dh =
        window <= 3
            ? o.ground_initial_threshold_m
            : std::min(o.ground_initial_threshold_m + o.ground_slope * (window - previous_window) * g.cell_m,
                       o.ground_max_threshold_m);
    for (size_t i = 0; i < num_cells; ++i) {
      if (surface[i] == kInfF) continue;
      if (opened[i] != -kInfF && surface[i] - opened[i] > dh) nonground[i] = 1;
      surface[i] = opened[i] == -kInfF ? surface[i] : opened[i];
    }
    previous_window = window;
  }
  // Rim: cells near a non-ground cell mix ground and object returns (the
  // percentile of a few points interpolates between them). Rejected if
  // higher by more than dh_0 than the final opening or than the median of
  // the ground cells around them (the opening alone misses rims on slopes:
  // the object props it up).
  const int rim = o.ground_rim_cells;
  const int w = std::max(2, o.spike_window_cells);
  std::vector<uint8_t> reject = nonground;
#pragma omp parallel
  {
    std::vector<float> neighbors;
#pragma omp for schedule(dynamic, 16)
    for (int r = 0; r < g.rows; ++r) {
      for (int c = 0; c < g.cols; ++c) {
        const size_t i = g.Index(c, r);
        const float v = (*control)[i];
        if (nonground[i] || std::isnan(v)) continue;
        bool near_object = false;
        for (int rr = std::max(0, r - rim); rr <= std::min(g.rows - 1, r + rim) && !near_object; ++rr) {
          for (int cc = std::max(0, c - rim); cc <= std::min(g.cols - 1, c + rim); ++cc) {
            if (nonground[g.Index(cc, rr)]) {
              near_object = true;
              break;
            }
          }
        }
        if (!near_object) continue;
        if (v - surface[i] > o.ground_initial_threshold_m) {
          reject[i] = 1;
          continue;
        }
        GatherWindow(g, *control, c, r, w, /*skip_centre=*/true, &neighbors, &nonground);
        if (static_cast<int>(neighbors.size()) < o.spike_min_neighbors) continue;
        const size_t mid = neighbors.size() / 2;
        std::nth_element(neighbors.begin(), neighbors.begin() + mid, neighbors.end());
        reject[i] = v - neighbors[mid] > o.ground_initial_threshold_m;
      }
    }
  }
  size_t rejected = 0;
  for (size_t i = 0; i < num_cells; ++i) {
    if (reject[i] && !std::isnan((*control)[i])) {
      (*control)[i] = kNanF;
      ++rejected;
    }
  }
  return rejected;
}

// Squared Euclidean distance (in cells) from every cell to the nearest cell
// with a value: Felzenszwalb & Huttenlocher, "Distance transforms of sampled
// functions", Theory of Computing 8, 2012 (exact, separable, linear time).
std::vector<float> SquaredDistanceToData(const GridGeometry& g, const std::vector<float>& values) {
  const float big = 1e20f;
  std::vector<float> d(values.size());
  for (size_t i = 0; i < values.size(); ++i) d[i] = std::isnan(values[i]) ? big : 0.0f;
  auto transform_1d = [big](const float* f, int n, float* out, std::vector<int>* v_buf,
                            std::vector<float>* z_buf) {
    std::vector<int>& v = *v_buf;
    std::vector<float>& z = *z_buf;
    v.resize(n);
    z.resize(n + 1);
    int k = 0;
    v[0] = 0;
    z[0] = -big;
    z[1] = big;
    // Lower envelope of the parabolas (q - p)^2 + f[p]; z[0] = -big stays
    // below every intersection s (|s| <= big / 2), so k never drops below 0.
    auto intersect = [&](int p, int q) {
      return ((f[q] + static_cast<float>(q) * q) - (f[p] + static_cast<float>(p) * p)) / (2.0f * (q - p));
    };
    for (int q = 1; q < n; ++q) {
      float s = intersect(v[k], q);
      while (s <= z[k]) {
        --k;
        s = intersect(v[k], q);
      }
      ++k;
      v[k] = q;
      z[k] = s;
      z[k + 1] = big;
    }
    k = 0;
    for (int q = 0; q < n; ++q) {
      while (z[k + 1] < q) ++k;
      const float dq = static_cast<float>(q - v[k]);
      out[q] = dq * dq + f[v[k]];
    }
  };
  std::vector<float> tmp(values.size());
#pragma omp parallel
  {
    std::vector<int> v;
    std::vector<float> z, line_in(std::max(g.rows, g.cols)), line_out(std::max(g.rows, g.cols));
#pragma omp for schedule(static)
    for (int c = 0; c < g.cols; ++c) {
      for (int r = 0; r < g.rows; ++r) line_in[r] = d[g.Index(c, r)];
      transform_1d(line_in.data(), g.rows, line_out.data(), &v, &z);
      for (int r = 0; r < g.rows; ++r) tmp[g.Index(c, r)] = std::min(line_out[r], big);
    }
#pragma omp for schedule(static)
    for (int r = 0; r < g.rows; ++r) {
      transform_1d(tmp.data() + g.Index(0, r), g.cols, d.data() + g.Index(0, r), &v, &z);
    }
  }
  return d;
}

// Gradient (dz/dx, dz/dy, m/m) of the least-squares plane through the
// measured cells within `w` cells of each measured cell; zero where fewer
// than 6 cells or a degenerate layout, clamped to max_slope.
std::vector<Eigen::Vector2f> Gradients(const GridGeometry& g, const std::vector<float>& control, int w,
                                       double max_slope) {
  std::vector<Eigen::Vector2f> grad(control.size(), Eigen::Vector2f::Zero());
#pragma omp parallel for schedule(dynamic, 16)
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      const float v0 = control[g.Index(c, r)];
      if (std::isnan(v0)) continue;
      // Normal equations of z - v0 = a dx + b dy + e (offsets in cells).
      double sxx = 0, sxy = 0, syy = 0, sx = 0, sy = 0, sz = 0, sxz = 0, syz = 0;
      int n = 0;
      for (int rr = std::max(0, r - w); rr <= std::min(g.rows - 1, r + w); ++rr) {
        for (int cc = std::max(0, c - w); cc <= std::min(g.cols - 1, c + w); ++cc) {
          const float v = control[g.Index(cc, rr)];
          if (std::isnan(v)) continue;
          const double dx = cc - c, dy = rr - r, dz = v - v0;
          sxx += dx * dx;
          sxy += dx * dy;
          syy += dy * dy;
          sx += dx;
          sy += dy;
          sz += dz;
          sxz += dx * dz;
          syz += dy * dz;
          ++n;
        }
      }
      if (n < 6) continue;
      Eigen::Matrix3d a;
      a << sxx, sxy, sx, sxy, syy, sy, sx, sy, n;
      const Eigen::Vector3d b(sxz, syz, sz);
      const Eigen::LDLT<Eigen::Matrix3d> ldlt(a);
      // Degenerate layouts (all cells on a line) have a near-singular system.
      if (ldlt.info() != Eigen::Success || std::abs(a.determinant()) < 1e-3 * n * n * n) continue;
      const Eigen::Vector3d x = ldlt.solve(b);
      const Eigen::Vector2d slope = Eigen::Vector2d(x(0), x(1)) / g.cell_m;
      const double norm = slope.norm();
      grad[g.Index(c, r)] = (norm > max_slope ? slope * (max_slope / norm) : slope).cast<float>();
    }
  }
  return grad;
}

// Fills empty cells within reach by inverse-distance weighting of the k
// nearest measured cells (ring search outwards on the grid), each
// contributing its value extrapolated along its local gradient.
void Fill(const GridGeometry& g, const GridOptions& o, const std::vector<float>& control,
          std::vector<float>* out, GridReport* report) {
  *out = control;
  const double reach_cells = o.max_fill_distance_m / g.cell_m;
  const float reach2 = static_cast<float>(reach_cells * reach_cells);
  const int max_ring = static_cast<int>(std::floor(reach_cells));
  const std::vector<float> dist2 = SquaredDistanceToData(g, control);
  const std::vector<Eigen::Vector2f> grad =
      o.fill_gradient_window_cells > 0
          ? Gradients(g, control, o.fill_gradient_window_cells, o.fill_max_slope)
          : std::vector<Eigen::Vector2f>(control.size(), Eigen::Vector2f::Zero());
  const int k = o.fill_neighbors;
  size_t filled = 0, nodata = 0;
#pragma omp parallel reduction(+ : filled, nodata)
  {
    struct Candidate {
      float d2;    // squared distance, cells^2
      int dc, dr;  // offset from the cell being filled to the candidate
    };
    std::vector<Candidate> best;  // sorted by d2
    best.reserve(k + 1);
#pragma omp for schedule(dynamic, 8)
    for (int r = 0; r < g.rows; ++r) {
      for (int c = 0; c < g.cols; ++c) {
        const size_t idx = g.Index(c, r);
        if (!std::isnan(control[idx])) continue;
        if (dist2[idx] > reach2) {
          ++nodata;
          continue;
        }
        best.clear();
        auto consider = [&](int cc, int rr) {
          if (cc < 0 || rr < 0 || cc >= g.cols || rr >= g.rows) return;
          if (std::isnan(control[g.Index(cc, rr)])) return;
          const float d2 = static_cast<float>((cc - c) * (cc - c) + (rr - r) * (rr - r));
          if (d2 > reach2) return;
          if (static_cast<int>(best.size()) == k && d2 >= best.back().d2) return;
          const Candidate cand{d2, cc - c, rr - r};
          best.insert(std::upper_bound(best.begin(), best.end(), cand,
                                       [](const Candidate& a, const Candidate& b) { return a.d2 < b.d2; }),
                      cand);
          if (static_cast<int>(best.size()) > k) best.pop_back();
        };
        // Ring rho holds the cells at Chebyshev distance rho; all are at
        // least rho cells away, so stop once k are found closer than that.
        // Rings closer than the nearest data (distance transform) are skipped.
        const int first_ring = std::max(1, static_cast<int>(std::floor(std::sqrt(dist2[idx] / 2.0f))));
        for (int rho = first_ring; rho <= max_ring; ++rho) {
          if (static_cast<int>(best.size()) == k && static_cast<float>(rho) * rho > best.back().d2) break;
          for (int d = -rho; d <= rho; ++d) {
            consider(c + d, r - rho);
            consider(c + d, r + rho);
          }
          for (int d = -rho + 1; d <= rho - 1; ++d) {
            consider(c - rho, r + d);
            consider(c + rho, r + d);
          }
        }
        if (best.empty()) {
          ++nodata;
          continue;
        }
        double sum = 0, weight = 0;
        for (const Candidate& b : best) {
          const size_t j = g.Index(c + b.dc, r + b.dr);
          const double wgt =
              1.0 / std::pow(static_cast<double>(b.d2) * g.cell_m * g.cell_m, 0.5 * o.fill_power);
          // Value extrapolated from the candidate back to this cell.
          const double v = control[j] - g.cell_m * (grad[j].x() * b.dc + grad[j].y() * b.dr);
          sum += wgt * v;
          weight += wgt;
        }
        (*out)[idx] = static_cast<float>(sum / weight);
        ++filled;
      }
    }
  }
  report->cells_filled = filled;
  report->cells_nodata = nodata;
}

}  // namespace

std::string GridOptions::Validate() const {
  if (!(cell_m > 0) || !std::isfinite(cell_m)) return "cell_m must be > 0";
  if (!(ground_percentile >= 0 && ground_percentile <= 100)) return "ground_percentile must be in [0, 100]";
  if (min_points_per_cell < 1) return "min_points_per_cell must be >= 1";
  if (!(low_outlier_margin_m >= 0) || !std::isfinite(low_outlier_margin_m)) {
    return "low_outlier_margin_m must be >= 0";
  }
  if (low_outlier_window_cells < 1 || low_outlier_window_cells > 20) {
    return "low_outlier_window_cells must be in [1, 20]";
  }
  if (!(low_outlier_reference_percentile >= 0 && low_outlier_reference_percentile <= 100)) {
    return "low_outlier_reference_percentile must be in [0, 100]";
  }
  if (smooth_window_cells < 0 || smooth_window_cells > 10) return "smooth_window_cells must be in [0, 10]";
  if (spike_window_cells < 0 || spike_window_cells > 50) return "spike_window_cells must be in [0, 50]";
  if (!(spike_threshold_m > 0)) return "spike_threshold_m must be > 0";
  if (spike_min_neighbors < 1) return "spike_min_neighbors must be >= 1";
  if (!(ground_max_window_m >= 0) || !std::isfinite(ground_max_window_m)) {
    return "ground_max_window_m must be >= 0";
  }
  if (!(ground_slope >= 0)) return "ground_slope must be >= 0";
  if (ground_rim_cells < 0 || ground_rim_cells > 10) return "ground_rim_cells must be in [0, 10]";
  if (!(ground_initial_threshold_m > 0)) return "ground_initial_threshold_m must be > 0";
  if (!(ground_max_threshold_m >= ground_initial_threshold_m)) {
    return "ground_max_threshold_m must be >= ground_initial_threshold_m";
  }
  if (fill_neighbors < 1 || fill_neighbors > 64) return "fill_neighbors must be in [1, 64]";
  if (!(fill_power > 0)) return "fill_power must be > 0";
  if (fill_gradient_window_cells < 0 || fill_gradient_window_cells > 20) {
    return "fill_gradient_window_cells must be in [0, 20]";
  }
  if (!(fill_max_slope >= 0) || !std::isfinite(fill_max_slope)) return "fill_max_slope must be >= 0";
  if (!(max_fill_distance_m >= 0) || !std::isfinite(max_fill_distance_m)) {
    return "max_fill_distance_m must be >= 0";
  }
  if (!(margin_m >= 0) || !std::isfinite(margin_m)) return "margin_m must be >= 0";
  const bool bounds_given = bounds.x_min_m < bounds.x_max_m && bounds.y_min_m < bounds.y_max_m;
  const bool bounds_unset = !bounds.Valid();
  if (!bounds_given && !bounds_unset) return "bounds must have x_min < x_max and y_min < y_max (or be unset)";
  return "";
}

Terrain Terrain::FromPoints(const std::vector<Eigen::Vector3d>& points, const GridOptions& options,
                            GridReport* report_out) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("GridOptions: " + e);
  GridReport report;
  report.points_in = points.size();

  Bounds2d bounds = options.bounds;
  if (!bounds.Valid()) {
    bounds = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
              -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
    for (const Eigen::Vector3d& p : points) {
      if (!p.allFinite()) continue;
      bounds.x_min_m = std::min(bounds.x_min_m, p.x());
      bounds.y_min_m = std::min(bounds.y_min_m, p.y());
      bounds.x_max_m = std::max(bounds.x_max_m, p.x());
      bounds.y_max_m = std::max(bounds.y_max_m, p.y());
    }
    if (!bounds.Valid()) {
      if (report_out) *report_out = report;
      return Terrain();
    }
    bounds.x_min_m -= options.margin_m;
    bounds.y_min_m -= options.margin_m;
    bounds.x_max_m += options.margin_m;
    bounds.y_max_m += options.margin_m;
  }
  const double cells = ((bounds.x_max_m - bounds.x_min_m) / options.cell_m + 2) *
                       ((bounds.y_max_m - bounds.y_min_m) / options.cell_m + 2);
  if (cells > static_cast<double>(kMaxCells)) {
    throw OptionsError(
        "Terrain::FromPoints: the points span " + std::to_string(bounds.x_max_m - bounds.x_min_m) + " x " +
        std::to_string(bounds.y_max_m - bounds.y_min_m) + " m, more than " + std::to_string(kMaxCells) +
        " cells of " + std::to_string(options.cell_m) + " m; remove stray points or set GridOptions::bounds");
  }
  const GridGeometry g = GridGeometry::Covering(bounds, options.cell_m);
  report.cells = g.NumCells();

  std::vector<float> control = ControlValues(points, g, options, &report);
  for (float v : control) report.cells_measured += !std::isnan(v);
  report.cells_rejected = RejectSpikes(g, options, &control);
  report.cells_rejected += GroundFilter(g, options, &control);
  if (options.smooth_window_cells > 0) {
    control = SymmetricMedianSmooth(g, options.smooth_window_cells, control);
  }
  std::vector<float> heights;
  Fill(g, options, control, &heights, &report);
  if (report_out) *report_out = report;
  return Terrain(g, std::move(heights));
}

}  // namespace terrain
}  // namespace orthofuse
