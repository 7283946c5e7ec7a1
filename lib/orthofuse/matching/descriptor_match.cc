#include "orthofuse/matching/descriptor_match.h"

#include <cmath>
#include <cstring>
#include <limits>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace matching {
namespace {

// The row kernels are compiled twice (ifunc dispatch at load time): for CPUs
// with POPCNT / AVX2+FMA and a portable fallback, so the library runs on any
// x86-64 but uses the fast instructions where they exist.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define ORTHOFUSE_CLONES_POPCNT __attribute__((target_clones("popcnt", "default")))
#define ORTHOFUSE_CLONES_AVX2 __attribute__((target_clones("arch=haswell", "default")))
#else
#define ORTHOFUSE_CLONES_POPCNT
#define ORTHOFUSE_CLONES_AVX2
#endif

inline uint64_t Load64(const uint8_t* p) {
  uint64_t v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}

// Hamming distances of `a` to nb contiguous rows of `row_bytes` bytes.
ORTHOFUSE_CLONES_POPCNT
void HammingRow(const uint8_t* a, const uint8_t* rows, size_t nb, size_t row_bytes, float* out) {
  if (row_bytes == 32) {
    const uint64_t a0 = Load64(a), a1 = Load64(a + 8), a2 = Load64(a + 16), a3 = Load64(a + 24);
    for (size_t j = 0; j < nb; ++j) {
      const uint8_t* r = rows + j * 32;
      out[j] = static_cast<float>(__builtin_popcountll(a0 ^ Load64(r)) + __builtin_popcountll(a1 ^ Load64(r + 8)) +
                                  __builtin_popcountll(a2 ^ Load64(r + 16)) + __builtin_popcountll(a3 ^ Load64(r + 24)));
    }
    return;
  }
  const size_t words = row_bytes / 8;
  for (size_t j = 0; j < nb; ++j) {
    const uint8_t* r = rows + j * row_bytes;
    int d = 0;
    for (size_t w = 0; w < words; ++w) d += __builtin_popcountll(Load64(a + 8 * w) ^ Load64(r + 8 * w));
    for (size_t k = words * 8; k < row_bytes; ++k) d += __builtin_popcount(static_cast<unsigned>(a[k] ^ r[k]));
    out[j] = static_cast<float>(d);
  }
}

// Squared L2 distances of `a` to nb contiguous rows of `dim` floats. Sixteen
// independent accumulators so the compiler vectorises without reassociation.
ORTHOFUSE_CLONES_AVX2
void SquaredL2Row(const float* a, const float* rows, size_t nb, size_t dim, float* out) {
  const size_t blocks = dim / 16;
  for (size_t j = 0; j < nb; ++j) {
    const float* r = rows + j * dim;
    float acc[16] = {0};
    for (size_t k = 0; k < blocks; ++k) {
      for (int l = 0; l < 16; ++l) {
        const float d = a[16 * k + l] - r[16 * k + l];
        acc[l] += d * d;
      }
    }
    float s = 0;
    for (int l = 0; l < 16; ++l) s += acc[l];
    for (size_t k = blocks * 16; k < dim; ++k) {
      const float d = a[k] - r[k];
      s += d * d;
    }
    out[j] = s;
  }
}

}  // namespace

float DescriptorDistance(const feature::Descriptors& a, size_t i, const feature::Descriptors& b, size_t j) {
  ORTHOFUSE_CHECK(a.kind == b.kind && a.dim == b.dim, "descriptor kinds differ");
  float d = 0;
  if (a.kind == feature::DescriptorKind::kBinary) {
    HammingRow(a.BinaryRow(i), b.BinaryRow(j), 1, a.RowBytes(), &d);
    return d;
  }
  SquaredL2Row(a.FloatRow(i), b.FloatRow(j), 1, static_cast<size_t>(a.dim), &d);
  return std::sqrt(d);
}

void MatchSubsetsBruteForce(const feature::Descriptors& a, const uint32_t* a_idx, size_t num_a,
                            const feature::Descriptors& b, const uint32_t* b_idx, size_t num_b,
                            const DescriptorMatchRules& rules, MatchScratch* scratch, std::vector<FeatureMatch>* out) {
  ORTHOFUSE_CHECK(a.kind == b.kind && a.dim == b.dim, "descriptor kinds differ between the two frames");
  if (num_a == 0 || num_b == 0) return;
  const bool binary = a.kind == feature::DescriptorKind::kBinary;
  const size_t row_bytes = b.RowBytes();

  // Contiguous copy of the b rows (cheap next to num_a * num_b distances).
  scratch->gathered_b.resize(num_b * row_bytes);
  for (size_t j = 0; j < num_b; ++j) {
    std::memcpy(scratch->gathered_b.data() + j * row_bytes, b.data.data() + b_idx[j] * row_bytes, row_bytes);
  }
  scratch->row_dist.resize(num_b);
  scratch->col_best.assign(num_b, std::numeric_limits<float>::infinity());
  scratch->col_arg.assign(num_b, 0);

  // Work in the kernel's units: bits, or squared L2.
  const double ratio = rules.ratio;
  const float ratio_k = static_cast<float>(binary ? ratio : ratio * ratio);
  const float max_k = rules.max_distance > 0
                          ? static_cast<float>(binary ? rules.max_distance : rules.max_distance * rules.max_distance)
                          : std::numeric_limits<float>::infinity();

  std::vector<MatchScratch::RowBest>& best = scratch->row_best;
  best.assign(num_a, MatchScratch::RowBest());
  float* dist = scratch->row_dist.data();
  for (size_t i = 0; i < num_a; ++i) {
    if (binary) {
      HammingRow(a.BinaryRow(a_idx[i]), scratch->gathered_b.data(), num_b, row_bytes, dist);
    } else {
      SquaredL2Row(a.FloatRow(a_idx[i]), reinterpret_cast<const float*>(scratch->gathered_b.data()), num_b,
                   static_cast<size_t>(a.dim), dist);
    }
    MatchScratch::RowBest& r = best[i];
    for (size_t j = 0; j < num_b; ++j) {
      const float d = dist[j];
      if (d < r.d1) {
        r.d2 = r.d1;
        r.d1 = d;
        r.b = static_cast<uint32_t>(j);
      } else if (d < r.d2) {
        r.d2 = d;
      }
      if (d < scratch->col_best[j]) {
        scratch->col_best[j] = d;
        scratch->col_arg[j] = static_cast<uint32_t>(i);
      }
    }
  }
  for (size_t i = 0; i < num_a; ++i) {
    const MatchScratch::RowBest& r = best[i];
    if (!(r.d1 <= max_k)) continue;
    if (ratio < 1.0 && num_b > 1 && !(r.d1 < ratio_k * r.d2)) continue;
    if (rules.mutual && scratch->col_arg[r.b] != i) continue;
    FeatureMatch m;
    m.a = a_idx[i];
    m.b = b_idx[r.b];
    m.distance = binary ? r.d1 : std::sqrt(r.d1);
    out->push_back(m);
  }
}

}  // namespace matching
}  // namespace orthofuse
