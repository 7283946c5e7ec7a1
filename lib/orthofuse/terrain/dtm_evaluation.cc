#include "orthofuse/terrain/dtm_evaluation.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace terrain {

std::string DtmErrorStats::Summary() const {
  std::ostringstream s;
  s.precision(3);
  s << std::fixed << "|dtm - ref| over " << cells << " cells (coverage " << 100 * coverage << " %): median "
    << median_abs_m << " m, p95 " << p95_abs_m << " m, max " << max_abs_m << " m, bias " << mean_m << " m";
  return s.str();
}

std::vector<uint8_t> CellsNearTracks(const GridGeometry& grid,
                                     const std::vector<std::vector<Eigen::Vector2d>>& tracks_xy,
                                     double radius_m) {
  std::vector<uint8_t> mask(grid.NumCells(), 0);
  const int reach = static_cast<int>(std::ceil(radius_m / grid.cell_m)) + 1;
  const double r2 = radius_m * radius_m;
  // Marks the cells of the segment's bounding box (grown by the radius)
  // that lie within the radius of the segment.
  auto mark_segment = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    const Eigen::Vector2d ab = b - a;
    const double len2 = ab.squaredNorm();
    const int c0 = static_cast<int>(std::floor((std::min(a.x(), b.x()) - grid.x0_m) / grid.cell_m)) - reach;
    const int c1 = static_cast<int>(std::ceil((std::max(a.x(), b.x()) - grid.x0_m) / grid.cell_m)) + reach;
    const int r0 = static_cast<int>(std::floor((std::min(a.y(), b.y()) - grid.y0_m) / grid.cell_m)) - reach;
    const int r1 = static_cast<int>(std::ceil((std::max(a.y(), b.y()) - grid.y0_m) / grid.cell_m)) + reach;
    for (int r = std::max(0, r0); r <= std::min(grid.rows - 1, r1); ++r) {
      for (int c = std::max(0, c0); c <= std::min(grid.cols - 1, c1); ++c) {
        const Eigen::Vector2d p(grid.CellX(c), grid.CellY(r));
        const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
        if ((a + t * ab - p).squaredNorm() <= r2) mask[grid.Index(c, r)] = 1;
      }
    }
  };
  for (const std::vector<Eigen::Vector2d>& track : tracks_xy) {
    for (size_t i = 0; i < track.size(); ++i) {
      mark_segment(track[i], track[std::min(i + 1, track.size() - 1)]);
    }
  }
  return mask;
}

DtmErrorStats CompareToReference(const Terrain& dtm, const GridGeometry& grid,
                                 const std::vector<float>& reference, const std::vector<uint8_t>& mask) {
  if (reference.size() != grid.NumCells() || (!mask.empty() && mask.size() != grid.NumCells())) {
    throw OptionsError("CompareToReference: reference heights / mask do not match the reference grid");
  }
  DtmErrorStats stats;
  std::vector<double> errors;
  double sum = 0;
  for (int r = 0; r < grid.rows; ++r) {
    for (int c = 0; c < grid.cols; ++c) {
      const size_t i = grid.Index(c, r);
      if ((!mask.empty() && !mask[i]) || !std::isfinite(reference[i])) continue;
      ++stats.cells;
      const double h = dtm.Height(grid.CellX(c), grid.CellY(r));
      if (!std::isfinite(h)) continue;
      errors.push_back(std::abs(h - reference[i]));
      sum += h - reference[i];
    }
  }
  stats.cells_with_value = errors.size();
  stats.coverage = stats.cells ? static_cast<double>(errors.size()) / stats.cells : 0.0;
  if (errors.empty()) return stats;
  stats.mean_m = sum / errors.size();
  auto quantile = [&](double q) {
    const size_t k =
        std::min(errors.size() - 1, static_cast<size_t>(std::floor(q * (errors.size() - 1) + 0.5)));
    std::nth_element(errors.begin(), errors.begin() + k, errors.end());
    return errors[k];
  };
  stats.median_abs_m = quantile(0.5);
  stats.p95_abs_m = quantile(0.95);
  stats.max_abs_m = *std::max_element(errors.begin(), errors.end());
  return stats;
}

}  // namespace terrain
}  // namespace orthofuse
