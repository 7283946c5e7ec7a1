#include "orthofuse/terrain/point_filters.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace terrain {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Points bucketed by x-y cell for neighbour search. Buckets are stored
// contiguously (counting sort) with the points copied in bucket order.
class BucketGrid {
 public:
  BucketGrid(const std::vector<Eigen::Vector3d>& points, int k_hint) {
    double x0 = kInf, y0 = kInf, x1 = -kInf, y1 = -kInf;
    for (const Eigen::Vector3d& p : points) {
      x0 = std::min(x0, p.x());
      y0 = std::min(y0, p.y());
      x1 = std::max(x1, p.x());
      y1 = std::max(y1, p.y());
    }
    const double n = std::max<double>(1.0, static_cast<double>(points.size()));
    const double area = std::max((x1 - x0) * (y1 - y0), 1e-6);
    // About k_hint points per bucket on average, at most 16M buckets.
    bucket_m_ = std::sqrt(area * std::max(1, k_hint) / n);
    bucket_m_ = std::max(bucket_m_, std::sqrt(area / 16e6));
    bucket_m_ = std::max(bucket_m_, 1e-3);
    x0_ = x0;
    y0_ = y0;
    cols_ = static_cast<int>((x1 - x0) / bucket_m_) + 1;
    rows_ = static_cast<int>((y1 - y0) / bucket_m_) + 1;
    const size_t num_buckets = static_cast<size_t>(cols_) * rows_;
    std::vector<uint32_t> bucket_of(points.size());
    start_.assign(num_buckets + 1, 0);
    for (size_t i = 0; i < points.size(); ++i) {
      bucket_of[i] = static_cast<uint32_t>(BucketIndex(Col(points[i].x()), Row(points[i].y())));
      ++start_[bucket_of[i] + 1];
    }
    for (size_t b = 0; b < num_buckets; ++b) start_[b + 1] += start_[b];
    sorted_.resize(points.size());
    original_index_.resize(points.size());
    std::vector<uint32_t> next(start_.begin(), start_.end() - 1);
    for (size_t i = 0; i < points.size(); ++i) {
      const uint32_t at = next[bucket_of[i]]++;
      sorted_[at] = points[i];
      original_index_[at] = static_cast<uint32_t>(i);
    }
  }

  size_t size() const { return sorted_.size(); }
  const Eigen::Vector3d& SortedPoint(size_t s) const { return sorted_[s]; }
  uint32_t OriginalIndex(size_t s) const { return original_index_[s]; }

  // Mean distance from sorted point s to its k nearest other points; those
  // farther than max_distance_m (finite) count as max_distance_m.
  double MeanKnnDistance(size_t s, int k, double max_distance_m, std::vector<double>* best) const {
    const Eigen::Vector3d& q = sorted_[s];
    const int qc = Col(q.x()), qr = Row(q.y());
    // Distance from q to its own bucket's edges: ring rho (Chebyshev distance
    // rho in buckets) lies at least (rho - 1) * bucket + edge away.
    const double bx = q.x() - (x0_ + qc * bucket_m_), by = q.y() - (y0_ + qr * bucket_m_);
    const double edge = std::min({bx, bucket_m_ - bx, by, bucket_m_ - by});
    const double max2 = max_distance_m * max_distance_m;
    best->clear();  // sorted squared distances, at most k
    auto scan_bucket = [&](int c, int r) {
      if (c < 0 || r < 0 || c >= cols_ || r >= rows_) return;
      const size_t b = BucketIndex(c, r);
      for (uint32_t j = start_[b]; j < start_[b + 1]; ++j) {
        if (j == s) continue;
        const double d2 = (sorted_[j] - q).squaredNorm();
        if (d2 > max2) continue;
        if (static_cast<int>(best->size()) == k && d2 >= best->back()) continue;
        best->insert(std::upper_bound(best->begin(), best->end(), d2), d2);
        if (static_cast<int>(best->size()) > k) best->pop_back();
      }
    };
    const int max_ring = static_cast<int>(std::ceil(max_distance_m / bucket_m_)) + 1;
    for (int rho = 0; rho <= max_ring; ++rho) {
      if (rho > 0) {
        const double bound = (rho - 1) * bucket_m_ + edge;
        if (bound > max_distance_m) break;
        if (static_cast<int>(best->size()) == k && bound * bound >= best->back()) break;
      }
      if (rho == 0) {
        scan_bucket(qc, qr);
        continue;
      }
      for (int d = -rho; d <= rho; ++d) {
        scan_bucket(qc + d, qr - rho);
        scan_bucket(qc + d, qr + rho);
      }
      for (int d = -rho + 1; d <= rho - 1; ++d) {
        scan_bucket(qc - rho, qr + d);
        scan_bucket(qc + rho, qr + d);
      }
    }
    double sum = (k - static_cast<int>(best->size())) * max_distance_m;
    for (double d2 : *best) sum += std::sqrt(d2);
    return sum / k;
  }

 private:
  int Col(double x) const { return std::min(cols_ - 1, std::max(0, static_cast<int>((x - x0_) / bucket_m_))); }
  int Row(double y) const { return std::min(rows_ - 1, std::max(0, static_cast<int>((y - y0_) / bucket_m_))); }
  size_t BucketIndex(int c, int r) const { return static_cast<size_t>(r) * cols_ + c; }

  double x0_ = 0, y0_ = 0, bucket_m_ = 1;
  int cols_ = 0, rows_ = 0;
  std::vector<uint32_t> start_;
  std::vector<Eigen::Vector3d> sorted_;
  std::vector<uint32_t> original_index_;
};

}  // namespace

std::vector<double> MeanNeighborDistances(const std::vector<Eigen::Vector3d>& points, int k,
                                          double max_distance_m) {
  ORTHOFUSE_CHECK(k >= 1 && max_distance_m > 0 && std::isfinite(max_distance_m),
                  "MeanNeighborDistances needs k >= 1 and a finite positive max_distance_m");
  std::vector<double> out(points.size(), max_distance_m);
  if (points.empty()) return out;
  const BucketGrid grid(points, k);
#pragma omp parallel
  {
    std::vector<double> best;
    best.reserve(k + 1);
#pragma omp for schedule(dynamic, 4096)
    for (size_t s = 0; s < grid.size(); ++s) {
      out[grid.OriginalIndex(s)] = grid.MeanKnnDistance(s, k, max_distance_m, &best);
    }
  }
  return out;
}

std::vector<Eigen::Vector3d> VoxelDownsample(const std::vector<Eigen::Vector3d>& points, double voxel_m) {
  std::vector<Eigen::Vector3d> finite;
  finite.reserve(points.size());
  for (const Eigen::Vector3d& p : points) {
    if (p.allFinite()) finite.push_back(p);
  }
  if (!(voxel_m > 0) || finite.empty()) return finite;
  Eigen::Vector3d lo = finite[0];
  Eigen::Vector3d hi = finite[0];
  for (const Eigen::Vector3d& p : finite) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  // 21 bits per axis relative to the lowest voxel.
  constexpr double kMaxVoxels = static_cast<double>(1 << 21);
  const Eigen::Vector3d base = (lo / voxel_m).array().floor();
  const Eigen::Vector3d span = (hi / voxel_m).array().floor() - base.array();
  if (span.maxCoeff() >= kMaxVoxels) {
    throw OptionsError("VoxelDownsample: the points span " + std::to_string((hi - lo).maxCoeff()) +
                       " m, more than 2^21 voxels of " + std::to_string(voxel_m) + " m");
  }
  std::vector<std::pair<uint64_t, uint32_t>> keyed(finite.size());
#pragma omp parallel for schedule(static)
  for (size_t i = 0; i < finite.size(); ++i) {
    const Eigen::Vector3d v = (finite[i] / voxel_m).array().floor() - base.array();
    const uint64_t ix = static_cast<uint64_t>(v.x()), iy = static_cast<uint64_t>(v.y()),
                   iz = static_cast<uint64_t>(v.z());
    keyed[i] = {(ix << 42) | (iy << 21) | iz, static_cast<uint32_t>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<Eigen::Vector3d> out;
  for (size_t a = 0; a < keyed.size();) {
    size_t b = a;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (; b < keyed.size() && keyed[b].first == keyed[a].first; ++b) sum += finite[keyed[b].second];
    out.push_back(sum / static_cast<double>(b - a));
    a = b;
  }
  return out;
}

std::string OutlierOptions::Validate() const {
  if (neighbors < 1 || neighbors > 64) return "neighbors must be in [1, 64]";
  if (!(std_multiplier >= 0) || !std::isfinite(std_multiplier)) return "std_multiplier must be >= 0";
  if (!(max_distance_m > 0) || !std::isfinite(max_distance_m)) return "max_distance_m must be > 0";
  return "";
}

std::vector<bool> StatisticalInliers(const std::vector<Eigen::Vector3d>& points, const OutlierOptions& options) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("OutlierOptions: " + e);
  std::vector<bool> keep(points.size(), true);
  if (points.size() < 2) return keep;
  const std::vector<double> d = MeanNeighborDistances(points, options.neighbors, options.max_distance_m);
  // Serial sums: the same result whatever the thread count.
  double sum = 0, sum2 = 0;
  size_t n = 0;
  for (double v : d) {
    sum += v;
    sum2 += v * v;
    ++n;
  }
  const double mean = n ? sum / n : 0;
  const double std_dev = n > 1 ? std::sqrt(std::max(0.0, (sum2 - n * mean * mean) / (n - 1))) : 0;
  const double threshold = mean + options.std_multiplier * std_dev;
  for (size_t i = 0; i < points.size(); ++i) keep[i] = d[i] <= threshold;
  return keep;
}

}  // namespace terrain
}  // namespace orthofuse
