#include "orthofuse/feature/grid_select.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace orthofuse {
namespace feature {
namespace {

// Strongest first; equal responses by index so the order is total.
bool Stronger(const std::vector<GridCandidate>& c, size_t a, size_t b) {
  if (c[a].response != c[b].response) return c[a].response > c[b].response;
  return a < b;
}

}  // namespace

std::vector<size_t> SelectGridAdaptive(const std::vector<GridCandidate>& candidates, int width, int height,
                                       int cell_px, size_t cap) {
  std::vector<size_t> order(candidates.size());
  std::iota(order.begin(), order.end(), size_t{0});
  if (cap == 0 || candidates.empty()) return {};
  if (cell_px <= 0 || width <= 0 || height <= 0) {
    const size_t n = std::min(cap, order.size());
    std::partial_sort(order.begin(), order.begin() + n, order.end(),
                      [&](size_t a, size_t b) { return Stronger(candidates, a, b); });
    order.resize(n);
    return order;
  }
  if (candidates.size() <= cap) {
    std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return Stronger(candidates, a, b); });
    return order;
  }

  const int cols = (width + cell_px - 1) / cell_px, rows = (height + cell_px - 1) / cell_px;
  auto cell_of = [&](size_t i) {
    const int cx = std::clamp(static_cast<int>(std::floor(candidates[i].x / cell_px)), 0, cols - 1);
    const int cy = std::clamp(static_cast<int>(std::floor(candidates[i].y / cell_px)), 0, rows - 1);
    return cy * cols + cx;
  };
  // Counting sort by cell, then each cell's list by strength.
  std::vector<int> cell(candidates.size());
  std::vector<size_t> start(static_cast<size_t>(cols) * rows + 1, 0);
  for (size_t i = 0; i < candidates.size(); ++i) {
    cell[i] = cell_of(i);
    ++start[cell[i] + 1];
  }
  std::partial_sum(start.begin(), start.end(), start.begin());
  std::vector<size_t> by_cell(candidates.size());
  {
    std::vector<size_t> fill(start.begin(), start.end() - 1);
    for (size_t i = 0; i < candidates.size(); ++i) by_cell[fill[cell[i]]++] = i;
  }
  size_t max_per_cell = 0;
  for (size_t c = 0; c + 1 < start.size(); ++c) {
    std::sort(by_cell.begin() + start[c], by_cell.begin() + start[c + 1],
              [&](size_t a, size_t b) { return Stronger(candidates, a, b); });
    max_per_cell = std::max(max_per_cell, start[c + 1] - start[c]);
  }

  std::vector<size_t> selected;
  selected.reserve(cap);
  std::vector<size_t> rank_items;
  for (size_t rank = 0; rank < max_per_cell && selected.size() < cap; ++rank) {
    rank_items.clear();
    for (size_t c = 0; c + 1 < start.size(); ++c) {
      if (start[c] + rank < start[c + 1]) rank_items.push_back(by_cell[start[c] + rank]);
    }
    const size_t take = std::min(cap - selected.size(), rank_items.size());
    std::partial_sort(rank_items.begin(), rank_items.begin() + take, rank_items.end(),
                      [&](size_t a, size_t b) { return Stronger(candidates, a, b); });
    selected.insert(selected.end(), rank_items.begin(), rank_items.begin() + take);
  }
  return selected;
}

}  // namespace feature
}  // namespace orthofuse
