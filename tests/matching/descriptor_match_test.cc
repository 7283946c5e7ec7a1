#include "orthofuse/matching/descriptor_match.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <random>
#include <set>

namespace orthofuse {
namespace matching {
namespace {

using feature::DescriptorKind;
using feature::Descriptors;

Descriptors RandomBinary(size_t rows, int bytes, std::mt19937_64* rng) {
  Descriptors d;
  d.kind = DescriptorKind::kBinary;
  d.dim = bytes;
  d.data.resize(rows * bytes);
  for (uint8_t& v : d.data) v = static_cast<uint8_t>((*rng)() & 0xFF);
  return d;
}

void FlipBits(Descriptors* d, size_t row, int bits, std::mt19937_64* rng) {
  std::set<int> done;
  while (static_cast<int>(done.size()) < bits) {
    const int b = static_cast<int>((*rng)() % (d->dim * 8));
    if (!done.insert(b).second) continue;
    d->data[row * d->dim + b / 8] ^= static_cast<uint8_t>(1u << (b % 8));
  }
}

std::vector<uint32_t> Iota(size_t n) {
  std::vector<uint32_t> v(n);
  std::iota(v.begin(), v.end(), 0u);
  return v;
}

std::set<std::pair<uint32_t, uint32_t>> Pairs(const std::vector<FeatureMatch>& m) {
  std::set<std::pair<uint32_t, uint32_t>> s;
  for (const FeatureMatch& x : m) s.insert({x.a, x.b});
  return s;
}

TEST(DescriptorDistanceTest, HammingAndL2AreExact) {
  std::mt19937_64 rng(1);
  for (int bytes : {32, 61}) {  // the ORB size and an odd size (word + byte tail)
    Descriptors a = RandomBinary(1, bytes, &rng);
    Descriptors b = a;
    FlipBits(&b, 0, 37, &rng);
    EXPECT_EQ(DescriptorDistance(a, 0, b, 0), 37.0f) << bytes;
  }
  Descriptors a, b;
  a.kind = b.kind = DescriptorKind::kFloat32;
  a.dim = b.dim = 131;  // 8 blocks of 16 + a tail of 3
  a.data.resize(131 * 4);
  b.data.resize(131 * 4);
  float* fa = reinterpret_cast<float*>(a.data.data());
  float* fb = reinterpret_cast<float*>(b.data.data());
  double expected = 0;
  for (int k = 0; k < 131; ++k) {
    fa[k] = 0.01f * k;
    fb[k] = 0.02f * (k % 7);
    expected += (fa[k] - fb[k]) * (fa[k] - fb[k]);
  }
  EXPECT_NEAR(DescriptorDistance(a, 0, b, 0), std::sqrt(expected), 1e-5);
}

// B: 300 random descriptors. A: noisy copies of B rows 0..99 (a_i ~ b_{2i+1}),
// plus 20 unrelated ones, plus two rows equidistant from two B rows
// (ambiguous: rejected by the ratio test), plus two A rows both closest to
// B row 250 (only the better one survives the mutual check).
struct BinaryCase {
  Descriptors a, b;
  std::set<std::pair<uint32_t, uint32_t>> expected;
};

BinaryCase MakeBinaryCase() {
  std::mt19937_64 rng(42);
  BinaryCase c;
  c.b = RandomBinary(300, 32, &rng);
  c.a = RandomBinary(126, 32, &rng);
  for (uint32_t i = 0; i < 100; ++i) {
    std::copy_n(c.b.data.begin() + (2 * i + 1) * 32, 32, c.a.data.begin() + i * 32);
    FlipBits(&c.a, i, 10, &rng);  // 10 bits of 256: far below random (~128)
    c.expected.insert({i, 2 * i + 1});
  }
  // Rows 100..119: random, no counterpart (nearest neighbours ~90 bits away,
  // second ~92: the ratio test rejects them).
  // Rows 120, 121: B rows 200 and 201 differ in 20 bits; A row = 200 with 10 of
  // those bits flipped = equidistant (10 and 10).
  std::copy_n(c.b.data.begin() + 200 * 32, 32, c.b.data.begin() + 201 * 32);
  FlipBits(&c.b, 201, 20, &rng);
  for (uint32_t r : {120u, 121u}) {
    for (int k = 0; k < 32; ++k) {
      uint8_t x = c.b.data[200 * 32 + k], y = c.b.data[201 * 32 + k];
      c.a.data[r * 32 + k] = x;
      (void)y;
    }
  }
  {
    // Flip exactly half of the differing bits of rows 200/201 into A 120 / 121.
    int flipped = 0;
    for (int bit = 0; bit < 256 && flipped < 10; ++bit) {
      const uint8_t mask = static_cast<uint8_t>(1u << (bit % 8));
      if ((c.b.data[200 * 32 + bit / 8] ^ c.b.data[201 * 32 + bit / 8]) & mask) {
        c.a.data[120 * 32 + bit / 8] ^= mask;
        c.a.data[121 * 32 + bit / 8] ^= mask;
        ++flipped;
      }
    }
  }
  // Rows 122..125: A 122 = B 250 + 2 bits, A 123 = B 250 + 6 bits (both map
  // to 250; mutual keeps 122); A 124/125 = B 260 / 261 + 3 bits each.
  for (uint32_t r = 122; r < 126; ++r) {
    const uint32_t src = r < 124 ? 250 : 260 + (r - 124);
    std::copy_n(c.b.data.begin() + src * 32, 32, c.a.data.begin() + r * 32);
    FlipBits(&c.a, r, r == 122 ? 2 : r == 123 ? 6 : 3, &rng);
  }
  c.expected.insert({122, 250});
  c.expected.insert({124, 260});
  c.expected.insert({125, 261});
  return c;
}

TEST(MatchSubsetsBruteForceTest, BinaryRatioAndMutualGiveExactlyTheTrueMatches) {
  const BinaryCase c = MakeBinaryCase();
  const std::vector<uint32_t> ia = Iota(c.a.rows()), ib = Iota(c.b.rows());
  MatchScratch scratch;
  std::vector<FeatureMatch> out;
  MatchSubsetsBruteForce(c.a, ia.data(), ia.size(), c.b, ib.data(), ib.size(), DescriptorMatchRules(), &scratch, &out);
  EXPECT_EQ(Pairs(out), c.expected);
  // Output in a order, distances exact.
  for (size_t k = 1; k < out.size(); ++k) EXPECT_LT(out[k - 1].a, out[k].a);
  for (const FeatureMatch& m : out) EXPECT_EQ(m.distance, DescriptorDistance(c.a, m.a, c.b, m.b));

  // Without the mutual check the second A row on B 250 comes back.
  DescriptorMatchRules no_mutual;
  no_mutual.mutual = false;
  out.clear();
  MatchSubsetsBruteForce(c.a, ia.data(), ia.size(), c.b, ib.data(), ib.size(), no_mutual, &scratch, &out);
  std::set<std::pair<uint32_t, uint32_t>> expected = c.expected;
  expected.insert({123, 250});
  EXPECT_EQ(Pairs(out), expected);

  // The distance cap removes every match worse than 5 bits.
  DescriptorMatchRules capped;
  capped.max_distance = 5;
  out.clear();
  MatchSubsetsBruteForce(c.a, ia.data(), ia.size(), c.b, ib.data(), ib.size(), capped, &scratch, &out);
  EXPECT_EQ(Pairs(out), (std::set<std::pair<uint32_t, uint32_t>>{{122, 250}, {124, 260}, {125, 261}}));
}

TEST(MatchSubsetsBruteForceTest, SubsetsAndRunsAgreeWithTheFullSearch) {
  const BinaryCase c = MakeBinaryCase();
  // Only B rows 0..149 and A rows 0..79: matches of A i < 75 (B 2i+1 < 150).
  const std::vector<uint32_t> ia = Iota(80), ib = Iota(150);
  MatchScratch scratch;
  std::vector<FeatureMatch> out;
  MatchSubsetsBruteForce(c.a, ia.data(), ia.size(), c.b, ib.data(), ib.size(), DescriptorMatchRules(), &scratch, &out);
  std::set<std::pair<uint32_t, uint32_t>> expected;
  for (uint32_t i = 0; i < 75; ++i) expected.insert({i, 2 * i + 1});
  EXPECT_EQ(Pairs(out), expected);

  // The same B rows as three runs with explicit ids, in another order.
  std::vector<uint8_t> rows;
  std::vector<uint32_t> ids;
  for (uint32_t j : {100u, 101u, 102u}) ids.push_back(j);
  for (uint32_t j = 0; j < 100; ++j) ids.push_back(j);
  for (uint32_t j = 103; j < 150; ++j) ids.push_back(j);
  for (uint32_t j : ids) rows.insert(rows.end(), c.b.data.begin() + j * 32, c.b.data.begin() + (j + 1) * 32);
  const DescriptorRun runs[3] = {{rows.data(), 3, ids.data(), 0},
                                 {rows.data() + 3 * 32, 100, ids.data() + 3, 0},
                                 {rows.data() + 103 * 32, 47, ids.data() + 103, 0}};
  out.clear();
  MatchRunsBruteForce(c.a, ia.data(), ia.size(), runs, 3, DescriptorMatchRules(), &scratch, &out);
  EXPECT_EQ(Pairs(out), expected);
}

TEST(MatchSubsetsBruteForceTest, FloatDescriptorsUseL2WithTheSameRules) {
  std::mt19937_64 rng(5);
  std::normal_distribution<float> n(0, 1);
  Descriptors b, a;
  a.kind = b.kind = DescriptorKind::kFloat32;
  a.dim = b.dim = 128;
  b.data.resize(200 * 128 * 4);
  a.data.resize(60 * 128 * 4);
  float* fb = reinterpret_cast<float*>(b.data.data());
  float* fa = reinterpret_cast<float*>(a.data.data());
  for (size_t k = 0; k < 200 * 128; ++k) fb[k] = n(rng);
  std::set<std::pair<uint32_t, uint32_t>> expected;
  for (uint32_t i = 0; i < 60; ++i) {
    const uint32_t j = 3 * i;
    for (int k = 0; k < 128; ++k) fa[i * 128 + k] = fb[j * 128 + k] + 0.05f * n(rng);
    expected.insert({i, j});
  }
  // A 59 sits exactly between B 177 and B 178: ambiguous, rejected.
  for (int k = 0; k < 128; ++k) fa[59 * 128 + k] = 0.5f * (fb[177 * 128 + k] + fb[178 * 128 + k]);
  expected.erase({59, 177});
  const std::vector<uint32_t> ia = Iota(60), ib = Iota(200);
  MatchScratch scratch;
  std::vector<FeatureMatch> out;
  MatchSubsetsBruteForce(a, ia.data(), 60, b, ib.data(), 200, DescriptorMatchRules(), &scratch, &out);
  EXPECT_EQ(Pairs(out), expected);
  for (const FeatureMatch& m : out) EXPECT_NEAR(m.distance, DescriptorDistance(a, m.a, b, m.b), 1e-4);
}

TEST(MatchSubsetsBruteForceTest, SingleCandidateHasNoCompetitorAndEmptySetsGiveNothing) {
  std::mt19937_64 rng(9);
  Descriptors a = RandomBinary(3, 32, &rng), b = RandomBinary(1, 32, &rng);
  const std::vector<uint32_t> ia = Iota(3), ib = Iota(1);
  MatchScratch scratch;
  std::vector<FeatureMatch> out;
  MatchSubsetsBruteForce(a, ia.data(), 3, b, ib.data(), 1, DescriptorMatchRules(), &scratch, &out);
  ASSERT_EQ(out.size(), 1u);  // mutual: only the closest of the three A rows
  float best = 1e9;
  uint32_t arg = 0;
  for (uint32_t i = 0; i < 3; ++i) {
    if (DescriptorDistance(a, i, b, 0) < best) {
      best = DescriptorDistance(a, i, b, 0);
      arg = i;
    }
  }
  EXPECT_EQ(out[0].a, arg);
  out.clear();
  MatchSubsetsBruteForce(a, ia.data(), 0, b, ib.data(), 1, DescriptorMatchRules(), &scratch, &out);
  MatchSubsetsBruteForce(a, ia.data(), 3, b, ib.data(), 0, DescriptorMatchRules(), &scratch, &out);
  EXPECT_TRUE(out.empty());
}

}  // namespace
}  // namespace matching
}  // namespace orthofuse
