#include "orthofuse/feature/grid_select.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <set>

namespace orthofuse {
namespace feature {
namespace {

TEST(GridSelectTest, EveryCellContributesBeforeAStrongCellTakesMore) {
  // 4 x 2 cells of 100 px on 400 x 200. Cell (0, 0) holds 100 strong
  // candidates, every other cell 3 weak ones.
  std::vector<GridCandidate> c;
  for (int i = 0; i < 100; ++i) c.push_back({10.0f + i * 0.5f, 10.0f, 100.0f + i});
  for (int cell = 1; cell < 8; ++cell) {
    const float x0 = (cell % 4) * 100.0f, y0 = (cell / 4) * 100.0f;
    for (int k = 0; k < 3; ++k) c.push_back({x0 + 20.0f + 10 * k, y0 + 50.0f, 1.0f + k});
  }
  const std::vector<size_t> sel = SelectGridAdaptive(c, 400, 200, 100, 24);
  ASSERT_EQ(sel.size(), 24u);
  // Ranks 0, 1, 2 of the 8 cells = 24 picks: 3 from the strong cell, all 21 weak ones.
  int strong = 0;
  for (size_t i : sel) strong += i < 100;
  EXPECT_EQ(strong, 3);
  // Rank 0 first, strongest first within the rank: the strong cell's best.
  EXPECT_EQ(sel[0], 99u);
  // The strong cell's picks are its three best.
  std::set<size_t> strong_picks;
  for (size_t i : sel) {
    if (i < 100) strong_picks.insert(i);
  }
  EXPECT_EQ(strong_picks, (std::set<size_t>{97, 98, 99}));
}

TEST(GridSelectTest, FillsTheCapFromRichCellsWhenOthersAreEmpty) {
  std::vector<GridCandidate> c;
  for (int i = 0; i < 50; ++i) c.push_back({5.0f, 5.0f, static_cast<float>(i)});   // cell 0
  for (int i = 0; i < 5; ++i) c.push_back({150.0f, 5.0f, 100.0f + i});             // cell 1
  const std::vector<size_t> sel = SelectGridAdaptive(c, 200, 100, 100, 20);
  ASSERT_EQ(sel.size(), 20u);
  int from_cell1 = 0;
  for (size_t i : sel) from_cell1 += i >= 50;
  EXPECT_EQ(from_cell1, 5);
}

TEST(GridSelectTest, NoGridKeepsTheStrongest) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> u(0, 100);
  std::vector<GridCandidate> c(200);
  for (GridCandidate& g : c) g = {u(rng), u(rng), u(rng)};
  const std::vector<size_t> sel = SelectGridAdaptive(c, 100, 100, 0, 10);
  ASSERT_EQ(sel.size(), 10u);
  std::vector<float> r;
  for (const GridCandidate& g : c) r.push_back(g.response);
  std::sort(r.rbegin(), r.rend());
  for (size_t k = 0; k < sel.size(); ++k) EXPECT_EQ(c[sel[k]].response, r[k]);
}

TEST(GridSelectTest, DeterministicWithTiesAndOutOfImageCandidates) {
  std::vector<GridCandidate> c;
  for (int i = 0; i < 30; ++i) c.push_back({-5.0f + 10.0f * i, 1000.0f * (i % 2), 1.0f});  // equal responses
  const std::vector<size_t> a = SelectGridAdaptive(c, 200, 100, 50, 12);
  const std::vector<size_t> b = SelectGridAdaptive(c, 200, 100, 50, 12);
  EXPECT_EQ(a, b);
  ASSERT_EQ(a.size(), 12u);
  // Ties are broken by index within a rank.
  EXPECT_TRUE(std::is_sorted(a.begin(), a.begin() + 4) || a.size() < 4);
  EXPECT_TRUE(SelectGridAdaptive(c, 200, 100, 50, 0).empty());
  EXPECT_EQ(SelectGridAdaptive(c, 200, 100, 50, 100).size(), 30u);
}

}  // namespace
}  // namespace feature
}  // namespace orthofuse
