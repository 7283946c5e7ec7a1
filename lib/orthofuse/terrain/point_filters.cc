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

// Points bucketed by x-y cell for neighbour search, stored in bucket order
// (counting sort; buckets row-major, so a row of buckets is one contiguous
// range).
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
    x0_ = x0;
    y0_ = y0;
    bucket_m_ = BucketSize(points, x0, y0, x1, y1, k_hint);
    cols_ = static_cast<int>((x1 - x0) / bucket_m_) + 1;
    rows_ = static_cast<int>((y1 - y0) / bucket_m_) + 1;
    const size_t num_buckets = static_cast<size_t>(cols_) * rows_;
    inv_bucket_ = 1.0 / bucket_m_;
    std::vector<uint32_t> bucket_of(points.size());
    start_.assign(num_buckets + 1, 0);
    for (size_t i = 0; i < points.size(); ++i) {
      bucket_of[i] = static_cast<uint32_t>(BucketIndex(Col(points[i].x()), Row(points[i].y())));
      ++start_[bucket_of[i] + 1];
    }
    for (size_t b = 0; b < num_buckets; ++b) start_[b + 1] += start_[b];
    // One record per point: the scatter touches one cache line per point.
    sorted_.resize(points.size());
    std::vector<uint32_t> next(start_.begin(), start_.end() - 1);
    for (size_t i = 0; i < points.size(); ++i) {
      sorted_[next[bucket_of[i]]++] = {points[i].x(), points[i].y(), points[i].z(), static_cast<uint32_t>(i)};
    }
  }

  size_t size() const { return sorted_.size(); }
  uint32_t OriginalIndex(size_t s) const { return sorted_[s].index; }

  // Mean distance from sorted point s to its k nearest other points; those
  // farther than max_distance_m (finite) count as max_distance_m. `best`
  // is scratch space.
  double MeanKnnDistance(size_t s, int k, double max_distance_m, std::vector<double>* best_buffer) const {
    const double qx = sorted_[s].x, qy = sorted_[s].y, qz = sorted_[s].z;
    const int qc = Col(qx), qr = Row(qy);
    // Distance from q to its own bucket's edges: ring rho (Chebyshev distance
    // rho in buckets) lies at least (rho - 1) * bucket + edge away.
    const double bx = qx - (x0_ + qc * bucket_m_), by = qy - (y0_ + qr * bucket_m_);
    const double edge = std::max(0.0, std::min({bx, bucket_m_ - bx, by, bucket_m_ - by}));
    std::vector<double>& best = *best_buffer;  // sorted squared distances, count of them valid
    best.resize(k);
    int count = 0;
    double worst = max_distance_m * max_distance_m;  // admission threshold
    // Sorted points [begin, end) of consecutive buckets.
    auto scan = [&](uint32_t begin, uint32_t end) {
      for (uint32_t j = begin; j < end; ++j) {
        const Record& p = sorted_[j];
        const double dx = p.x - qx, dy = p.y - qy, dz = p.z - qz;
        const double d2 = dx * dx + dy * dy + dz * dz;
        if (d2 > worst || (d2 == worst && count == k) || j == s) continue;
        int at = count < k ? count++ : k - 1;
        while (at > 0 && best[at - 1] > d2) {
          best[at] = best[at - 1];
          --at;
        }
        best[at] = d2;
        if (count == k) worst = best[k - 1];
      }
    };
    // Buckets [c0, c1] of row r (clamped).
    auto scan_row = [&](int r, int c0, int c1) {
      if (r < 0 || r >= rows_) return;
      c0 = std::max(c0, 0);
      c1 = std::min(c1, cols_ - 1);
      if (c0 > c1) return;
      scan(start_[BucketIndex(c0, r)], start_[BucketIndex(c1, r) + 1]);
    };
    const int max_ring = static_cast<int>(std::ceil(max_distance_m / bucket_m_)) + 1;
    scan_row(qr, qc, qc);
    for (int rho = 1; rho <= max_ring; ++rho) {
      const double bound = (rho - 1) * bucket_m_ + edge;
      if (bound > max_distance_m || (count == k && bound * bound >= worst)) break;
      scan_row(qr - rho, qc - rho, qc + rho);
      scan_row(qr + rho, qc - rho, qc + rho);
      for (int r = qr - rho + 1; r <= qr + rho - 1; ++r) {
        scan_row(r, qc - rho, qc - rho);
        scan_row(r, qc + rho, qc + rho);
      }
    }
    double sum = (k - count) * max_distance_m;
    for (int i = 0; i < count; ++i) sum += std::sqrt(best[i]);
    return sum / k;
  }

 private:
  // About k_hint points per bucket where there are points: the occupied
  // area is measured on a coarse 4 m raster (the bounding box of a survey
  // with turns is mostly empty). At most 16M buckets.
  static double BucketSize(const std::vector<Eigen::Vector3d>& points, double x0, double y0, double x1,
                           double y1, int k_hint) {
    const double area = std::max((x1 - x0) * (y1 - y0), 1e-6);
    double coarse = std::max(4.0, std::sqrt(area / 4e6));
    const int cols = static_cast<int>((x1 - x0) / coarse) + 1,
              rows = static_cast<int>((y1 - y0) / coarse) + 1;
    std::vector<uint8_t> occupied(static_cast<size_t>(cols) * rows, 0);
    size_t num_occupied = 0;
    for (const Eigen::Vector3d& p : points) {
      uint8_t& o = occupied[static_cast<size_t>((p.y() - y0) / coarse) * cols +
                            static_cast<size_t>((p.x() - x0) / coarse)];
      num_occupied += !o;
      o = 1;
    }
    const double occupied_area = std::min(area, num_occupied * coarse * coarse);
    const double n = std::max<double>(1.0, static_cast<double>(points.size()));
    double b = std::sqrt(occupied_area * std::max(1, k_hint) / n);
    b = std::max(b, std::sqrt(area / 16e6));
    return std::max(b, 1e-3);
  }

  int Col(double x) const {
    return std::min(cols_ - 1, std::max(0, static_cast<int>((x - x0_) / bucket_m_)));
  }
  int Row(double y) const {
    return std::min(rows_ - 1, std::max(0, static_cast<int>((y - y0_) / bucket_m_)));
  }
  size_t BucketIndex(int c, int r) const { return static_cast<size_t>(r) * cols_ + c; }

  struct Record {
    double x, y, z;
    uint32_t index;  // in the input
  };
  double x0_ = 0, y0_ = 0, bucket_m_ = 1, inv_bucket_ = 1;
  int cols_ = 0, rows_ = 0;
  std::vector<uint32_t> start_;
  std::vector<Record> sorted_;
};

struct VoxelRecord {
  uint64_t key;
  Eigen::Vector3d p;
};

// Stable LSD radix sort by the low `key_bits` bits of the key (11 bits per
// pass): linear time, where std::sort of 300k records is the slowest step of
// voxel downsampling.
void RadixSortByKey(std::vector<VoxelRecord>* items, int key_bits) {
  constexpr int kDigitBits = 11;
  constexpr size_t kBuckets = size_t{1} << kDigitBits;
  std::vector<VoxelRecord> tmp(items->size());
  std::vector<size_t> offset(kBuckets);
  for (int shift = 0; shift < key_bits; shift += kDigitBits) {
    std::fill(offset.begin(), offset.end(), 0);
    for (const VoxelRecord& it : *items) ++offset[(it.key >> shift) & (kBuckets - 1)];
    size_t sum = 0;
    for (size_t& o : offset) {
      const size_t count = o;
      o = sum;
      sum += count;
    }
    for (const VoxelRecord& it : *items) tmp[offset[(it.key >> shift) & (kBuckets - 1)]++] = it;
    items->swap(tmp);
  }
}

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
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(kInf), hi = Eigen::Vector3d::Constant(-kInf);
  size_t num_finite = 0;
  for (const Eigen::Vector3d& p : points) {
    if (!p.allFinite()) continue;
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
    ++num_finite;
  }
  if (!(voxel_m > 0) || num_finite == 0) {
    std::vector<Eigen::Vector3d> finite;
    finite.reserve(num_finite);
    for (const Eigen::Vector3d& p : points) {
      if (p.allFinite()) finite.push_back(p);
    }
    return finite;
  }
  // Key: voxel indices relative to the lowest voxel, packed y-major (rows of
  // the later x-y grids, so that their counting sorts scatter nearly in
  // order) with as many bits per axis as its span needs.
  const Eigen::Vector3d base = (lo / voxel_m).array().floor();
  const Eigen::Vector3d span = (hi / voxel_m).array().floor() - base.array();
  int bits[3];
  for (int a = 0; a < 3; ++a) {
    bits[a] = 1;
    while (bits[a] < 63 && std::ldexp(1.0, bits[a]) <= span[a]) ++bits[a];
  }
  if (bits[0] + bits[1] + bits[2] > 63) {
    throw OptionsError("VoxelDownsample: the points span " + std::to_string((hi - lo).maxCoeff()) +
                       " m, too many voxels of " + std::to_string(voxel_m) + " m for a 63-bit key");
  }
  // The records carry the coordinates so that the centroids are summed in
  // one sequential pass after the sort.
  std::vector<VoxelRecord> records;
  records.reserve(num_finite);
  for (const Eigen::Vector3d& p : points) {
    if (!p.allFinite()) continue;
    const Eigen::Vector3d v = (p / voxel_m).array().floor() - base.array();
    const uint64_t ix = static_cast<uint64_t>(v.x()), iy = static_cast<uint64_t>(v.y()),
                   iz = static_cast<uint64_t>(v.z());
    records.push_back({(iy << (bits[0] + bits[2])) | (ix << bits[2]) | iz, p});
  }
  RadixSortByKey(&records, bits[0] + bits[1] + bits[2]);
  std::vector<Eigen::Vector3d> out;
  out.reserve(records.size());
  for (size_t a = 0; a < records.size();) {
    size_t b = a;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (; b < records.size() && records[b].key == records[a].key; ++b) sum += records[b].p;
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

std::vector<bool> StatisticalInliers(const std::vector<Eigen::Vector3d>& points,
                                     const OutlierOptions& options) {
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

size_t RemoveStatisticalOutliers(std::vector<Eigen::Vector3d>* points, const OutlierOptions& options) {
  if (points->size() <= static_cast<size_t>(options.neighbors)) return 0;
  const std::vector<bool> keep = StatisticalInliers(*points, options);
  size_t n = 0;
  for (size_t i = 0; i < points->size(); ++i) {
    if (keep[i]) (*points)[n++] = (*points)[i];
  }
  const size_t removed = points->size() - n;
  points->resize(n);
  return removed;
}

}  // namespace terrain
}  // namespace orthofuse
