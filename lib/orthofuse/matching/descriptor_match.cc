#include "orthofuse/matching/descriptor_match.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace matching {
namespace {

// The kernels are compiled in several versions (ifunc dispatch at load
// time): for x86-64-v3 CPUs (AVX2, FMA, POPCNT: Haswell, Zen and later), with
// POPCNT only, and a portable fallback, so the library runs on any x86-64 but
// uses the fast instructions where they exist. ("arch=haswell" would not do:
// its dispatcher tests the CPU model, so a Zen takes the fallback.)
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define ORTHOFUSE_CLONES_POPCNT __attribute__((target_clones("arch=x86-64-v3", "popcnt", "default")))
#define ORTHOFUSE_CLONES_AVX2 __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define ORTHOFUSE_CLONES_POPCNT
#define ORTHOFUSE_CLONES_AVX2
#endif

// A rows are processed in chunks: one kernel call computes the chunk's
// distance matrix, another reduces it, so small guided blocks pay two calls,
// not two per row, and the b rows stay in cache across the chunk's rows.
constexpr size_t kChunkRows = 64;

inline uint64_t Load64(const uint8_t* p) {
  uint64_t v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}

// dist[i * nb + j] = Hamming(a row a_idx[i], b row j), rows of `row_bytes`.
ORTHOFUSE_CLONES_POPCNT
void HammingChunk(const uint8_t* a_base, const uint32_t* a_idx, size_t n, const uint8_t* b, size_t nb,
                  size_t row_bytes, float* dist) {
  if (row_bytes == 32) {
    for (size_t i = 0; i < n; ++i) {
      const uint8_t* a = a_base + static_cast<size_t>(a_idx[i]) * 32;
      const uint64_t a0 = Load64(a), a1 = Load64(a + 8), a2 = Load64(a + 16), a3 = Load64(a + 24);
      float* out = dist + i * nb;
      for (size_t j = 0; j < nb; ++j) {
        const uint8_t* r = b + j * 32;
        out[j] = static_cast<float>(__builtin_popcountll(a0 ^ Load64(r)) + __builtin_popcountll(a1 ^ Load64(r + 8)) +
                                    __builtin_popcountll(a2 ^ Load64(r + 16)) +
                                    __builtin_popcountll(a3 ^ Load64(r + 24)));
      }
    }
    return;
  }
  const size_t words = row_bytes / 8;
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* a = a_base + static_cast<size_t>(a_idx[i]) * row_bytes;
    for (size_t j = 0; j < nb; ++j) {
      const uint8_t* r = b + j * row_bytes;
      int d = 0;
      for (size_t w = 0; w < words; ++w) d += __builtin_popcountll(Load64(a + 8 * w) ^ Load64(r + 8 * w));
      for (size_t k = words * 8; k < row_bytes; ++k) d += __builtin_popcount(static_cast<unsigned>(a[k] ^ r[k]));
      dist[i * nb + j] = static_cast<float>(d);
    }
  }
}

// dist[i * nb + j] = squared L2(a row a_idx[i], b row j), rows of `dim`
// floats. Sixteen independent accumulators so the compiler vectorises
// without reassociating the sum.
ORTHOFUSE_CLONES_AVX2
void SquaredL2Chunk(const uint8_t* a_base, const uint32_t* a_idx, size_t n, const uint8_t* b_bytes, size_t nb,
                    size_t dim, float* dist) {
  const float* b = reinterpret_cast<const float*>(b_bytes);
  const size_t blocks = dim / 16;
  for (size_t i = 0; i < n; ++i) {
    const float* a = reinterpret_cast<const float*>(a_base + static_cast<size_t>(a_idx[i]) * dim * sizeof(float));
    for (size_t j = 0; j < nb; ++j) {
      const float* r = b + j * dim;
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
      dist[i * nb + j] = s;
    }
  }
}

// Per row of the chunk the smallest and second-smallest distance and the
// first index of the smallest; with `columns`, the column minima for the
// mutual check (first row reaching the minimum kept). Rows are numbered from
// row0. The top-2 update is a chain of conditional moves (no branches: the
// short rows of guided blocks would mispredict every other element); four
// rows are reduced side by side so their chains overlap. The column update
// is branch-free and vectorises.
ORTHOFUSE_CLONES_AVX2
void ReduceChunk(const float* dist, size_t n, size_t nb, uint32_t row0, bool columns, MatchScratch::RowBest* best,
                 float* col_best, uint32_t* col_arg) {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    const float* r0 = dist + i * nb;
    const float* r1 = r0 + nb;
    const float* r2 = r1 + nb;
    const float* r3 = r2 + nb;
    float a1 = kInf, a2 = kInf, b1 = kInf, b2 = kInf, c1 = kInf, c2 = kInf, e1 = kInf, e2 = kInf;
    uint32_t aa = 0, ba = 0, ca = 0, ea = 0;
    for (size_t j = 0; j < nb; ++j) {
      const uint32_t jj = static_cast<uint32_t>(j);
#define ORTHOFUSE_TOP2(row, m1, m2, arg)           \
  {                                                \
    const float d = row[j];                        \
    const bool lt = d < m1;                        \
    m2 = lt ? m1 : (d < m2 ? d : m2);              \
    arg = lt ? jj : arg;                           \
    m1 = lt ? d : m1;                              \
  }
      ORTHOFUSE_TOP2(r0, a1, a2, aa)
      ORTHOFUSE_TOP2(r1, b1, b2, ba)
      ORTHOFUSE_TOP2(r2, c1, c2, ca)
      ORTHOFUSE_TOP2(r3, e1, e2, ea)
    }
    best[i] = {aa, a1, a2};
    best[i + 1] = {ba, b1, b2};
    best[i + 2] = {ca, c1, c2};
    best[i + 3] = {ea, e1, e2};
  }
  for (; i < n; ++i) {
    const float* r0 = dist + i * nb;
    float a1 = kInf, a2 = kInf;
    uint32_t aa = 0;
    for (size_t j = 0; j < nb; ++j) {
      const uint32_t jj = static_cast<uint32_t>(j);
      ORTHOFUSE_TOP2(r0, a1, a2, aa)
    }
#undef ORTHOFUSE_TOP2
    best[i] = {aa, a1, a2};
  }
  if (!columns) return;
  for (size_t k = 0; k < n; ++k) {
    const float* row = dist + k * nb;
    const uint32_t r = row0 + static_cast<uint32_t>(k);
    for (size_t j = 0; j < nb; ++j) {
      const bool lt = row[j] < col_best[j];
      col_best[j] = lt ? row[j] : col_best[j];
      col_arg[j] = lt ? r : col_arg[j];
    }
  }
}

// Binary descriptors, integer keys: key = distance << 16 | column, so one
// unsigned minimum gives the best distance AND its first index (ties: lower
// index), and the second best is the minimum over the other keys. All of it
// vectorises (AVX2 vpminud), unlike a float top-2 with its index. Needs
// fewer than 65536 rows on either side and distances < 65536 bits.
ORTHOFUSE_CLONES_POPCNT
void HammingKeysChunk(const uint8_t* a_base, const uint32_t* a_idx, size_t n, const DescriptorRun* runs,
                      size_t num_runs, size_t nb, size_t stride, size_t row_bytes, uint32_t* keys) {
  // The chunk's A rows are scattered over A's descriptors (and often not in
  // L1): their loads are issued up front, so that only the first row pair
  // waits. On a guided block (~7 A rows against ~40 B rows) a waiting row
  // pair costs about as much as its comparisons.
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* r = a_base + static_cast<size_t>(a_idx[i]) * row_bytes;
    __builtin_prefetch(r);
    __builtin_prefetch(r + row_bytes - 1);
  }
  if (row_bytes == 32 && num_runs == 1) {
    // ORB rows, one run (every unguided pair; a guided block's window): two
    // A rows per pass, so each B row is loaded once for both.
    const uint8_t *b = runs[0].rows;
    size_t i = 0;
    for (; i + 2 <= n; i += 2) {
      const uint8_t *a = a_base + static_cast<size_t>(a_idx[i]) * 32;
      const uint8_t *c = a_base + static_cast<size_t>(a_idx[i + 1]) * 32;
      const uint64_t a0 = Load64(a), a1 = Load64(a + 8), a2 = Load64(a + 16),
                     a3 = Load64(a + 24);
      const uint64_t c0 = Load64(c), c1 = Load64(c + 8), c2 = Load64(c + 16),
                     c3 = Load64(c + 24);
      uint32_t *out0 = keys + i * stride;
      uint32_t *out1 = out0 + stride;
      for (size_t j = 0; j < nb; ++j) {
        const uint8_t *q = b + j * 32;
        const uint64_t q0 = Load64(q), q1 = Load64(q + 8), q2 = Load64(q + 16),
                       q3 = Load64(q + 24);
        const uint32_t d0 = static_cast<uint32_t>(
            __builtin_popcountll(a0 ^ q0) + __builtin_popcountll(a1 ^ q1) +
            __builtin_popcountll(a2 ^ q2) + __builtin_popcountll(a3 ^ q3));
        const uint32_t d1 = static_cast<uint32_t>(
            __builtin_popcountll(c0 ^ q0) + __builtin_popcountll(c1 ^ q1) +
            __builtin_popcountll(c2 ^ q2) + __builtin_popcountll(c3 ^ q3));
        out0[j] = d0 << 16 | static_cast<uint32_t>(j);
        out1[j] = d1 << 16 | static_cast<uint32_t>(j);
      }
      for (size_t j = nb; j < stride; ++j)
        out0[j] = out1[j] = 0xFFFFFFFFu; // padding: never a minimum
    }
    if (i < n) { // the odd last row
      const uint8_t *a = a_base + static_cast<size_t>(a_idx[i]) * 32;
      const uint64_t a0 = Load64(a), a1 = Load64(a + 8), a2 = Load64(a + 16),
                     a3 = Load64(a + 24);
      uint32_t *out0 = keys + i * stride;
      for (size_t j = 0; j < nb; ++j) {
        const uint8_t *q = b + j * 32;
        const uint32_t d0 =
            static_cast<uint32_t>(__builtin_popcountll(a0 ^ Load64(q)) +
                                  __builtin_popcountll(a1 ^ Load64(q + 8)) +
                                  __builtin_popcountll(a2 ^ Load64(q + 16)) +
                                  __builtin_popcountll(a3 ^ Load64(q + 24)));
        out0[j] = d0 << 16 | static_cast<uint32_t>(j);
      }
      for (size_t j = nb; j < stride; ++j)
        out0[j] = 0xFFFFFFFFu;
    }
    return;
  }
  const size_t words = row_bytes / 8;
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* a = a_base + static_cast<size_t>(a_idx[i]) * row_bytes;
    uint32_t* out = keys + i * stride;
    for (size_t j = nb; j < stride; ++j) out[j] = 0xFFFFFFFFu;  // padding: never a minimum
    uint32_t col = 0;
    for (size_t r = 0; r < num_runs; ++r) {
      const uint8_t* b = runs[r].rows;
      const size_t count = runs[r].count;
      if (row_bytes == 32) {
        const uint64_t a0 = Load64(a), a1 = Load64(a + 8), a2 = Load64(a + 16), a3 = Load64(a + 24);
        for (size_t j = 0; j < count; ++j, ++col) {
          const uint8_t* q = b + j * 32;
          const uint32_t d = static_cast<uint32_t>(
              __builtin_popcountll(a0 ^ Load64(q)) + __builtin_popcountll(a1 ^ Load64(q + 8)) +
              __builtin_popcountll(a2 ^ Load64(q + 16)) + __builtin_popcountll(a3 ^ Load64(q + 24)));
          out[col] = d << 16 | col;
        }
        continue;
      }
      for (size_t j = 0; j < count; ++j, ++col) {
        const uint8_t* q = b + j * row_bytes;
        uint32_t d = 0;
        for (size_t w = 0; w < words; ++w) d += __builtin_popcountll(Load64(a + 8 * w) ^ Load64(q + 8 * w));
        for (size_t k = words * 8; k < row_bytes; ++k) d += __builtin_popcount(static_cast<unsigned>(a[k] ^ q[k]));
        out[col] = d << 16 | col;
      }
    }
  }
}

// Row top-2 and (with `columns`) column minima col_key[j] = min(distance << 16
// | row) over the chunk's keys. Rows are numbered from row0. Rows are `stride`
// keys apart, stride a multiple of 8 padded with 0xFFFFFFFF, so the vector
// loops have no scalar remainder (guided rows are short: ~40 keys).
ORTHOFUSE_CLONES_AVX2
void ReduceKeysChunk(const uint32_t* keys, size_t n, size_t stride, uint32_t row0, bool columns,
                     MatchScratch::RowBest* best, uint32_t* col_key) {
  const size_t nb = stride;
  constexpr uint32_t kNone = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) {
    const uint32_t* row = keys + i * stride;
    uint32_t k1 = kNone;
    for (size_t j = 0; j < nb; ++j) k1 = std::min(k1, row[j]);
    // Keys are unique in a row (the index is in them): all but k1 compete.
    uint32_t k2 = kNone;
    for (size_t j = 0; j < nb; ++j) k2 = std::min(k2, row[j] | (0u - static_cast<uint32_t>(row[j] == k1)));
    best[i].b = k1 & 0xFFFFu;
    best[i].d1 = static_cast<float>(k1 >> 16);
    best[i].d2 = k2 == kNone ? std::numeric_limits<float>::infinity() : static_cast<float>(k2 >> 16);
    if (columns) {
      const uint32_t r = row0 + static_cast<uint32_t>(i);
      for (size_t j = 0; j < nb; ++j) {
        col_key[j] = std::min(col_key[j], (row[j] & 0xFFFF0000u) | r);
      }
    }
  }
}

}  // namespace

float DescriptorDistance(const feature::Descriptors& a, size_t i, const feature::Descriptors& b, size_t j) {
  ORTHOFUSE_CHECK(a.kind == b.kind && a.dim == b.dim, "descriptor kinds differ");
  const uint32_t ia = static_cast<uint32_t>(i);
  float d = 0;
  if (a.kind == feature::DescriptorKind::kBinary) {
    HammingChunk(a.data.data(), &ia, 1, b.BinaryRow(j), 1, a.RowBytes(), &d);
    return d;
  }
  SquaredL2Chunk(a.data.data(), &ia, 1, b.data.data() + j * b.RowBytes(), 1, static_cast<size_t>(a.dim), &d);
  return std::sqrt(d);
}

void MatchRunsBruteForce(const feature::Descriptors& a, const uint32_t* a_idx, size_t num_a, const DescriptorRun* b_runs,
                         size_t num_runs, const DescriptorMatchRules& rules, MatchScratch* scratch,
                         std::vector<FeatureMatch>* out) {
  size_t num_b = 0;
  for (size_t r = 0; r < num_runs; ++r) num_b += b_runs[r].count;
  if (num_a == 0 || num_b == 0) return;
  const bool binary = a.kind == feature::DescriptorKind::kBinary;
  const size_t row_bytes = a.RowBytes();
  const size_t dim = static_cast<size_t>(a.dim);

  // Work in the kernel's units: bits, or squared L2.
  const double ratio = rules.ratio;
  const float ratio_k = static_cast<float>(binary ? ratio : ratio * ratio);
  const float max_k = rules.max_distance > 0
                          ? static_cast<float>(binary ? rules.max_distance : rules.max_distance * rules.max_distance)
                          : std::numeric_limits<float>::infinity();

  // Row bests and column arg-minima, A rows in chunks.
  std::vector<MatchScratch::RowBest>& best = scratch->row_best;
  best.resize(num_a);
  const bool keyed = binary && num_a < 65536 && num_b < 65536 && row_bytes < 8192;
  if (!keyed) scratch->col_arg.resize(num_b);
  uint32_t* col_arg = scratch->col_arg.data();
  if (keyed) {
    // Integer keys. Many short runs (a guided block spans ~7 cell rows of ~6
    // keypoints) are first copied into one, so the kernel's inner loop is
    // long: the copy is cheaper than the loop overhead of short runs.
    const DescriptorRun* runs = b_runs;
    size_t nr = num_runs;
    DescriptorRun joined;
    if (num_runs > 1 && num_a > 1) {
      scratch->gathered_b.resize(num_b * row_bytes);
      size_t off = 0;
      for (size_t r = 0; r < num_runs; ++r) {
        std::memcpy(scratch->gathered_b.data() + off, b_runs[r].rows, b_runs[r].count * row_bytes);
        off += b_runs[r].count * row_bytes;
      }
      joined.rows = scratch->gathered_b.data();
      joined.count = num_b;
      runs = &joined;
      nr = 1;
    }
    const size_t stride = (num_b + 7) / 8 * 8;
    scratch->keys.resize(std::min(num_a, kChunkRows) * stride);
    scratch->col_key.assign(stride, 0xFFFFFFFFu);
    for (size_t c0 = 0; c0 < num_a; c0 += kChunkRows) {
      const size_t n = std::min(kChunkRows, num_a - c0);
      HammingKeysChunk(a.data.data(), a_idx + c0, n, runs, nr, num_b, stride, row_bytes, scratch->keys.data());
      ReduceKeysChunk(scratch->keys.data(), n, stride, static_cast<uint32_t>(c0), rules.mutual, best.data() + c0,
                      scratch->col_key.data());
    }
  } else {
    // Several runs: one contiguous copy (num_b rows, cheap next to the
    // num_a * num_b distances), so the kernels see one matrix.
    const uint8_t* b_rows = b_runs[0].rows;
    if (num_runs > 1) {
      scratch->gathered_b.resize(num_b * row_bytes);
      size_t off = 0;
      for (size_t r = 0; r < num_runs; ++r) {
        std::memcpy(scratch->gathered_b.data() + off, b_runs[r].rows, b_runs[r].count * row_bytes);
        off += b_runs[r].count * row_bytes;
      }
      b_rows = scratch->gathered_b.data();
    }
    scratch->col_best.assign(num_b, std::numeric_limits<float>::infinity());
    std::fill(col_arg, col_arg + num_b, 0u);
    scratch->row_dist.resize(std::min(num_a, kChunkRows) * num_b);
    float* dist = scratch->row_dist.data();
    for (size_t c0 = 0; c0 < num_a; c0 += kChunkRows) {
      const size_t n = std::min(kChunkRows, num_a - c0);
      if (binary) {
        HammingChunk(a.data.data(), a_idx + c0, n, b_rows, num_b, row_bytes, dist);
      } else {
        SquaredL2Chunk(a.data.data(), a_idx + c0, n, b_rows, num_b, dim, dist);
      }
      ReduceChunk(dist, n, num_b, static_cast<uint32_t>(c0), rules.mutual, best.data() + c0,
                  scratch->col_best.data(), col_arg);
    }
  }
  // The rules; column index -> keypoint id through the runs.
  const uint32_t* col_key = scratch->col_key.data();
  size_t run = 0, run_start = 0;  // accepted columns are looked up in increasing a order, not column order
  for (size_t i = 0; i < num_a; ++i) {
    const MatchScratch::RowBest& r = best[i];
    if (!(r.d1 <= max_k)) continue;
    if (ratio < 1.0 && num_b > 1 && !(r.d1 < ratio_k * r.d2)) continue;
    if (rules.mutual && (keyed ? (col_key[r.b] & 0xFFFFu) : col_arg[r.b]) != i) continue;
    // Run containing column r.b (few runs: linear from the last one found).
    if (r.b < run_start) run = run_start = 0;
    while (r.b >= run_start + b_runs[run].count) run_start += b_runs[run++].count;
    const DescriptorRun& br = b_runs[run];
    const size_t k = r.b - run_start;
    FeatureMatch m;
    m.a = a_idx[i];
    m.b = br.ids ? br.ids[k] : br.first_id + static_cast<uint32_t>(k);
    m.distance = binary ? r.d1 : std::sqrt(r.d1);
    out->push_back(m);
  }
}

void MatchSubsetsBruteForce(const feature::Descriptors& a, const uint32_t* a_idx, size_t num_a,
                            const feature::Descriptors& b, const uint32_t* b_idx, size_t num_b,
                            const DescriptorMatchRules& rules, MatchScratch* scratch, std::vector<FeatureMatch>* out) {
  ORTHOFUSE_CHECK(a.kind == b.kind && a.dim == b.dim, "descriptor kinds differ between the two frames");
  if (num_a == 0 || num_b == 0) return;
  const size_t row_bytes = b.RowBytes();
  scratch->gathered_b.resize(num_b * row_bytes);
  for (size_t j = 0; j < num_b; ++j) {
    std::memcpy(scratch->gathered_b.data() + j * row_bytes, b.data.data() + static_cast<size_t>(b_idx[j]) * row_bytes,
                row_bytes);
  }
  const DescriptorRun run{scratch->gathered_b.data(), num_b, b_idx, 0};
  MatchRunsBruteForce(a, a_idx, num_a, &run, 1, rules, scratch, out);
}

}  // namespace matching
}  // namespace orthofuse
