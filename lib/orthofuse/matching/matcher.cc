#include "orthofuse/matching/matcher.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <immintrin.h>
#include <numeric>
#include <sstream>

#include <opencv2/core.hpp>
#include <opencv2/flann.hpp>

#include "orthofuse/util/error.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace matching {

// The FLANN indices of a frame's padded windows of the widest level (the B
// role). Binary descriptors: FLANN's multi-probe LSH (cvflann::LshIndex, the
// index cv::flann::Index builds for FLANN_DIST_HAMMING) used directly, so
// that a block's queries skip the wrapper's per-call parameter and matrix
// handling; it reads the rows in place (`rows`: the windows' rows, owned here
// so that copies of the PreparedFrame share them). A pair whose padding is
// one cell narrower searches the same index and keeps only the candidates in
// its window (by their cell, `cells`): with the same hash functions that is
// exactly the candidate set of an index built over the narrower window.
// Float descriptors: cv::flann::Index (kd-trees) over a clone of the rows,
// used at the widest level's padding only (a kd-tree search cannot be
// filtered that way).
struct PreparedFrame::WindowIndices {
  using Lsh = cvflann::LshIndex<cvflann::Hamming<unsigned char>>;
  std::vector<uint8_t> rows;   // binary: the widest level's rows
  std::vector<uint32_t> cells; // binary: cell (cy << 16 | cx) of each row
  std::vector<std::unique_ptr<Lsh>>
      lsh; // binary: per window; null when the window is empty
  std::vector<std::unique_ptr<cv::flann::Index>>
      index; // float: per window; null when the window is empty
};

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

void CheckInputs(const MatcherOptions& options, const CameraModel& camera) {
  std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("MatcherOptions: " + problem);
  problem = camera.Validate();
  if (!problem.empty()) throw OptionsError("CameraModel: " + problem);
}

double LargestEigenvalue(const Eigen::Matrix3d& m) {
  const Eigen::Matrix3d s = 0.5 * (m + m.transpose());
  if (!s.allFinite()) return kNan;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(s, Eigen::EigenvaluesOnly);
  return std::max(0.0, es.eigenvalues().maxCoeff());
}

// CameraModel::PixelToNormalized by Newton's method with the analytic
// Jacobian of the radial-tangential model, started at the distorted point
// (the same fixed point as the camera's numeric-Jacobian iteration, ~1e-12;
// falls back to it if 10 steps do not converge).
// From the start (x, y).
Eigen::Vector2d PixelToNormalizedNewton(const CameraModel& c, double px, double py, double x, double y) {
  const double xd = (px - c.cx) / c.fx, yd = (py - c.cy) / c.fy;
  for (int it = 0; it < 10; ++it) {
    const double r2 = x * x + y * y;
    const double rad = 1.0 + r2 * (c.k1 + c.k2 * r2);
    const double drad = 2.0 * c.k1 + 4.0 * c.k2 * r2;  // d rad / d(r2) * 2
    const double fx = x * rad + 2.0 * c.p1 * x * y + c.p2 * (r2 + 2.0 * x * x) - xd;
    const double fy = y * rad + c.p1 * (r2 + 2.0 * y * y) + 2.0 * c.p2 * x * y - yd;
    if (fx * fx + fy * fy < 1e-26) return {x, y};
    const double j11 = rad + x * x * drad + 2.0 * c.p1 * y + 6.0 * c.p2 * x;
    const double j12 = x * y * drad + 2.0 * c.p1 * x + 2.0 * c.p2 * y;
    const double j21 = j12;
    const double j22 = rad + y * y * drad + 6.0 * c.p1 * y + 2.0 * c.p2 * x;
    const double det = j11 * j22 - j12 * j21;
    if (!(std::abs(det) > 1e-12)) break;
    x -= (j22 * fx - j12 * fy) / det;
    y -= (-j21 * fx + j11 * fy) / det;
  }
  return c.PixelToNormalized({px, py});
}

// Started from the first-order radial inverse (saves ~2 Newton steps).
Eigen::Vector2d PixelToNormalizedFast(const CameraModel& c, double px, double py) {
  const double xd = (px - c.cx) / c.fx, yd = (py - c.cy) / c.fy;
  const double rd2 = xd * xd + yd * yd;
  const double inv0 = 1.0 / (1.0 + rd2 * (c.k1 + c.k2 * rd2));
  return PixelToNormalizedNewton(c, px, py, xd * inv0, yd * inv0);
}

bool SameCamera(const CameraModel& x, const CameraModel& y) {
  return x.width == y.width && x.height == y.height && x.fx == y.fx && x.fy == y.fy && x.cx == y.cx &&
         x.cy == y.cy && x.k1 == y.k1 && x.k2 == y.k2 && x.p1 == y.p1 && x.p2 == y.p2;
}

// The undistortion of every keypoint of a frame (PrepareFrame): Newton's
// method as PixelToNormalizedFast, started from the bilinear interpolation of
// the exact solutions on a grid of kStepPx over the image (start error
// ~1e-7, so one step reaches the tolerance instead of ~3). The grid is built
// once per thread and camera. Same fixed point and tolerance as
// PixelToNormalizedFast.
class UndistortGrid {
 public:
  static constexpr int kStepPx = 16;
  Eigen::Vector2d Undistort(const CameraModel& c, double px, double py) {
    if (!(cols_ > 0 && SameCamera(c, camera_))) Build(c);
    const double u = (px + kMarginPx) / kStepPx, v = (py + kMarginPx) / kStepPx;
    if (!(u >= 0 && v >= 0 && u < cols_ - 1 && v < rows_ - 1)) return PixelToNormalizedFast(c, px, py);
    const int c0 = static_cast<int>(u), r0 = static_cast<int>(v);
    const double fu = u - c0, fv = v - r0;
    const Eigen::Vector2d* n = nodes_.data() + static_cast<size_t>(r0) * cols_ + c0;
    const Eigen::Vector2d s =
        (1 - fv) * ((1 - fu) * n[0] + fu * n[1]) + fv * ((1 - fu) * n[cols_] + fu * n[cols_ + 1]);
    return PixelToNormalizedNewton(c, px, py, s.x(), s.y());
  }

 private:
  static constexpr int kMarginPx = 2 * kStepPx;
  void Build(const CameraModel& c) {
    camera_ = c;
    cols_ = (c.width + 2 * kMarginPx) / kStepPx + 2;
    rows_ = (c.height + 2 * kMarginPx) / kStepPx + 2;
    nodes_.resize(static_cast<size_t>(cols_) * rows_);
    for (int r = 0; r < rows_; ++r) {
      for (int k = 0; k < cols_; ++k) {
        nodes_[static_cast<size_t>(r) * cols_ + k] =
            PixelToNormalizedFast(c, k * kStepPx - kMarginPx, r * kStepPx - kMarginPx);
      }
    }
  }
  CameraModel camera_;
  int cols_ = 0, rows_ = 0;
  std::vector<Eigen::Vector2d> nodes_;
};

// Terrain::Height for the common case (inside the grid, four valid corners:
// plain bilinear on the cell heights, the same value), inlined because the
// lifting calls it a few times per keypoint; anything else goes to Height.
inline double DtmHeight(const terrain::Terrain& t, double x, double y) {
  const terrain::GridGeometry& g = t.geometry();
  const double u = (x - g.x0_m) / g.cell_m, v = (y - g.y0_m) / g.cell_m;
  if (u >= 0 && v >= 0 && u < g.cols - 1 && v < g.rows - 1) {
    const int c0 = static_cast<int>(u), r0 = static_cast<int>(v);
    const double fx = u - c0, fy = v - r0;
    const float* h = t.heights().data() + static_cast<size_t>(r0) * g.cols + c0;
    const float h00 = h[0], h10 = h[1], h01 = h[g.cols], h11 = h[g.cols + 1];
    if (!std::isnan(h00) && !std::isnan(h10) && !std::isnan(h01) && !std::isnan(h11)) {
      return (1 - fx) * (1 - fy) * h00 + fx * (1 - fy) * h10 + (1 - fx) * fy * h01 + fx * fy * h11;
    }
  }
  return t.Height(x, y);
}

// Cells of the bucket grid (cell_px, cols x rows) that the block (bx, by) of
// block_px grown by pad_px covers, in u = x + 0.5 coordinates.
struct CellRange {
  int cx0, cx1, cy0, cy1;
};
inline CellRange PaddedBlockCells(int bx, int by, int block_px, double pad_px, int cell_px, int cols, int rows) {
  const double u0 = bx * block_px - pad_px, u1 = (bx + 1) * block_px + pad_px;
  const double v0 = by * block_px - pad_px, v1 = (by + 1) * block_px + pad_px;
  return {std::max(0, static_cast<int>(std::floor(u0 / cell_px))),
          std::min(cols - 1, static_cast<int>(std::ceil(u1 / cell_px)) - 1),
          std::max(0, static_cast<int>(std::floor(v0 / cell_px))),
          std::min(rows - 1, static_cast<int>(std::ceil(v1 / cell_px)) - 1)};
}

uint64_t Mix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// ---------------------------------------------------------------------------
// Subset matchers: the descriptor comparison of one block (guided) or of the
// whole pair (unguided). Both append to *out in a order.

class SubsetMatcher {
 public:
  virtual ~SubsetMatcher() = default;
  virtual void Match(const feature::Descriptors& a, const uint32_t* a_idx, size_t num_a,
                     const feature::Descriptors& b, const uint32_t* b_idx, size_t num_b,
                     std::vector<FeatureMatch>* out) = 0;
};

class BruteForceSubsets : public SubsetMatcher {
 public:
  explicit BruteForceSubsets(const DescriptorMatchRules& rules) : rules_(rules) {}
  void Match(const feature::Descriptors& a, const uint32_t* a_idx, size_t num_a, const feature::Descriptors& b,
             const uint32_t* b_idx, size_t num_b, std::vector<FeatureMatch>* out) override {
    MatchSubsetsBruteForce(a, a_idx, num_a, b, b_idx, num_b, rules_, &scratch_, out);
  }

 private:
  DescriptorMatchRules rules_;
  MatchScratch scratch_;
};

// FLANN (Muja & Lowe, VISAPP 2009): randomised kd-trees for float
// descriptors, multi-probe LSH (Lv et al., VLDB 2007) for binary ones. Its
// randomness comes from cv::theRNG() (thread-local), which Match() seeds per
// pair, so results are reproducible.
class FlannSubsets : public SubsetMatcher {
 public:
  FlannSubsets(const DescriptorMatchRules& rules, const MatcherOptions::Flann& flann)
      : rules_(rules),
        flann_(flann),
        lsh_params_(flann.lsh_tables, flann.lsh_key_bits, flann.lsh_multi_probe),
        kd_params_(flann.kd_trees),
        search_params_(flann.checks) {}

  void Match(const feature::Descriptors& a, const uint32_t* a_idx, size_t num_a, const feature::Descriptors& b,
             const uint32_t* b_idx, size_t num_b, std::vector<FeatureMatch>* out) override {
    if (num_a == 0 || num_b == 0) return;
    const bool binary = a.kind == feature::DescriptorKind::kBinary;
    const cv::Mat qa = Gather(a, a_idx, num_a, &buf_a_);
    const cv::Mat db = Gather(b, b_idx, num_b, &buf_b_);
    const int k = num_b >= 2 ? 2 : 1;
    Search(db, qa, k, &idx_ab_, &dist_ab_);
    if (rules_.mutual) Search(qa, db, 1, &idx_ba_, &dist_ba_);

    const double r = rules_.ratio;
    const double ratio_k = binary ? r : r * r;  // FLANN L2 distances are squared
    const double max_k = rules_.max_distance > 0 ? (binary ? rules_.max_distance : rules_.max_distance * rules_.max_distance)
                                                 : std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < num_a; ++i) {
      const int j = idx_ab_.at<int>(static_cast<int>(i), 0);
      if (j < 0 || j >= static_cast<int>(num_b)) continue;
      const double d1 = Dist(dist_ab_, static_cast<int>(i), 0);
      if (!(d1 <= max_k)) continue;
      if (r < 1.0 && k == 2) {
        const int j2 = idx_ab_.at<int>(static_cast<int>(i), 1);
        // No second neighbour found (LSH can miss): no competitor, passes.
        if (j2 >= 0 && j2 < static_cast<int>(num_b) && !(d1 < ratio_k * Dist(dist_ab_, static_cast<int>(i), 1))) continue;
      }
      if (rules_.mutual && idx_ba_.at<int>(j, 0) != static_cast<int>(i)) continue;
      FeatureMatch m;
      m.a = a_idx[i];
      m.b = b_idx[j];
      m.distance = static_cast<float>(binary ? d1 : std::sqrt(d1));
      out->push_back(m);
    }
  }

  // A's a_idx against the B keypoints of window w of `bf`'s widest level
  // (ids bf.windows[kWindowLevels - 1].ids from start[w]) that lie in the
  // cells `cells`, through the window's prebuilt index. The forward search
  // (k = 2, ratio test) is FLANN's; the mutual check is exact over the
  // block's A rows: there are a handful (~7 at the defaults), where building
  // an index over them costs ~10x the scan. Thread-safe on a shared index:
  // FLANN's searches only read it.
  void MatchIndexed(const PreparedFrame &bf, size_t w, const CellRange &cells,
                    const feature::Descriptors &a, const uint32_t *a_idx,
                    size_t num_a, std::vector<FeatureMatch> *out) {
    const feature::Descriptors &b = bf.features->descriptors;
    const bool binary = a.kind == feature::DescriptorKind::kBinary;
    const PreparedFrame::Windows &win =
        bf.windows[PreparedFrame::kWindowLevels - 1];
    const uint32_t *b_ids = win.ids.data() + win.start[w];
    const size_t num_b = win.start[w + 1] - win.start[w];
    if (num_a == 0 || num_b == 0)
      return;
    const int k = num_b >= 2 ? 2 : 1;
    const size_t rb = a.RowBytes();
    nn_.resize(num_a);
    if (binary) {
      // FLANN's LSH candidates, reduced to the best two (by
      // distance, then index) without the std::set of its KNNUniqueResultSet.
      PreparedFrame::WindowIndices::Lsh &lsh = *bf.window_indices->lsh[w];
      for (size_t i = 0; i < num_a; ++i) {
        Top2 top(k, bf.window_indices->cells.data() + win.start[w], cells);
        lsh.findNeighbors(top,
                          a.data.data() + static_cast<size_t>(a_idx[i]) * rb,
                          lsh_search_);
        nn_[i] = {top.i[0], top.i[1], static_cast<double>(top.d[0]),
                  static_cast<double>(top.d[1])};
      }
    } else {
      const cv::Mat qa = Gather(a, a_idx, num_a, &buf_a_);
      const_cast<cv::flann::Index &>(*bf.window_indices->index[w])
          .knnSearch(qa, idx_ab_, dist_ab_, k, search_params_);
      for (size_t i = 0; i < num_a; ++i) {
        const int r = static_cast<int>(i);
        nn_[i] = {idx_ab_.at<int>(r, 0), k == 2 ? idx_ab_.at<int>(r, 1) : -1,
                  Dist(dist_ab_, r, 0), k == 2 ? Dist(dist_ab_, r, 1) : 0.0};
      }
    }
    const double r = rules_.ratio;
    const double ratio_k = binary ? r : r * r; // FLANN L2 distances are squared
    const double max_k =
        rules_.max_distance > 0
            ? (binary ? rules_.max_distance
                      : rules_.max_distance * rules_.max_distance)
            : std::numeric_limits<double>::infinity();
    const int limit = static_cast<int>(num_b);
    for (size_t i = 0; i < num_a; ++i) {
      const Neighbours &nn = nn_[i];
      if (nn.j1 < 0 || nn.j1 >= limit)
        continue;
      if (!(nn.d1 <= max_k))
        continue;
      // No second neighbour found (LSH can miss): no competitor, passes.
      if (r < 1.0 && nn.j2 >= 0 && nn.j2 < limit && !(nn.d1 < ratio_k * nn.d2))
        continue;
      const uint32_t bj = b_ids[nn.j1];
      if (rules_.mutual) {
        // b's nearest among the block's A rows (ties: the lower position) must
        // be a.
        const float dab = DescriptorDistance(a, a_idx[i], b, bj);
        bool best = true;
        for (size_t m = 0; m < num_a && best; ++m) {
          if (m == i)
            continue;
          const float d = DescriptorDistance(a, a_idx[m], b, bj);
          best = d > dab || (d == dab && m > i);
        }
        if (!best)
          continue;
      }
      FeatureMatch fm;
      fm.a = a_idx[i];
      fm.b = bj;
      fm.distance = static_cast<float>(binary ? nn.d1 : std::sqrt(nn.d1));
      out->push_back(fm);
    }
  }

  // Window w's index over n rows at `rows` (of the layout of `d`; binary
  // rows are read in place, so they must outlive the index, float rows are
  // cloned), with this matcher's parameters.
  void BuildIndex(const feature::Descriptors &d, const uint8_t *rows, size_t n,
                  size_t w, PreparedFrame::WindowIndices *out) const {
    if (d.kind == feature::DescriptorKind::kBinary) {
      // cvflann reads these as int (cv::flann::LshIndexParams' convention).
      cvflann::IndexParams params;
      params["algorithm"] = cvflann::FLANN_INDEX_LSH;
      params["table_number"] = flann_.lsh_tables;
      params["key_size"] = flann_.lsh_key_bits;
      params["multi_probe_level"] = flann_.lsh_multi_probe;
      const cvflann::Matrix<unsigned char> data(const_cast<uint8_t *>(rows), n,
                                                static_cast<size_t>(d.dim));
      out->lsh[w] =
          std::make_unique<PreparedFrame::WindowIndices::Lsh>(data, params);
      out->lsh[w]->buildIndex();
      return;
    }
    const cv::Mat data(static_cast<int>(n), d.dim, CV_32F,
                       const_cast<uint8_t *>(rows));
    out->index[w] = std::make_unique<cv::flann::Index>();
    out->index[w]->build(data, kd_params_, cvflann::FLANN_DIST_L2);
  }

 private:
  static cv::Mat Gather(const feature::Descriptors& d, const uint32_t* idx, size_t n, std::vector<uint8_t>* buf) {
    const size_t rb = d.RowBytes();
    buf->resize(n * rb);
    for (size_t i = 0; i < n; ++i) std::memcpy(buf->data() + i * rb, d.data.data() + idx[i] * rb, rb);
    const int type = d.kind == feature::DescriptorKind::kBinary ? CV_8U : CV_32F;
    return cv::Mat(static_cast<int>(n), d.dim, type, buf->data());
  }

  static double Dist(const cv::Mat& dist, int row, int col) {
    return dist.type() == CV_32S ? static_cast<double>(dist.at<int>(row, col)) : static_cast<double>(dist.at<float>(row, col));
  }

  // One index object and one set of parameters for all the searches of a
  // pair (their construction costs more than a small block's search).
  void Search(const cv::Mat& data, const cv::Mat& query, int k, cv::Mat* idx, cv::Mat* dist) {
    if (data.type() == CV_8U) {
      index_.build(data, lsh_params_, cvflann::FLANN_DIST_HAMMING);
    } else {
      index_.build(data, kd_params_, cvflann::FLANN_DIST_L2);
    }
    index_.knnSearch(query, *idx, *dist, k, search_params_);
  }

  // The best two (distance, then index) of the distinct points offered.
  // Only points whose cell (cell_of[index]: cy << 16 | cx) is in `cells` count.
  struct Top2 : public cvflann::ResultSet<int> {
    Top2(int k, const uint32_t *cell_of, const CellRange &cells)
        : k(k), cell_of(cell_of), cells(cells) {}
    bool full() const override { return n >= k; }
    int worstDist() const override {
      return n >= k ? d[k - 1] : std::numeric_limits<int>::max();
    }
    void addPoint(int dist, int index) override {
      const int cx = static_cast<int>(cell_of[index] & 0xFFFFu),
                cy = static_cast<int>(cell_of[index] >> 16);
      if (cx < cells.cx0 || cx > cells.cx1 || cy < cells.cy0 || cy > cells.cy1)
        return;
      if ((n > 0 && i[0] == index) || (n > 1 && i[1] == index))
        return; // LSH offers a point once per table
      if (n == 0 || dist < d[0] || (dist == d[0] && index < i[0])) {
        d[1] = d[0];
        i[1] = i[0];
        d[0] = dist;
        i[0] = index;
        n = std::min(n + 1, 2);
      } else if (k == 2 &&
                 (n == 1 || dist < d[1] || (dist == d[1] && index < i[1]))) {
        d[1] = dist;
        i[1] = index;
        n = 2;
      }
    }
    int k;
    const uint32_t *cell_of;
    CellRange cells;
    int n = 0;
    int d[2] = {0, 0};
    int i[2] = {-1, -1};
  };
  struct Neighbours {
    int j1, j2;    // positions in the window, -1 = none
    double d1, d2; // distances (bits, or squared L2)
  };

  DescriptorMatchRules rules_;
  MatcherOptions::Flann flann_;
  cvflann::SearchParams lsh_search_;
  std::vector<Neighbours> nn_;
  cv::flann::LshIndexParams lsh_params_;
  cv::flann::KDTreeIndexParams kd_params_;
  cv::flann::SearchParams search_params_;
  cv::flann::Index index_;
  std::vector<uint8_t> buf_a_, buf_b_;
  cv::Mat idx_ab_, dist_ab_, idx_ba_, dist_ba_;
};

std::unique_ptr<SubsetMatcher> MakeSubsetMatcher(const MatcherOptions& o) {
  if (o.kind == MatcherKind::kGuidedFlann || o.kind == MatcherKind::kFlann) {
    return std::make_unique<FlannSubsets>(o.rules, o.flann);
  }
  return std::make_unique<BruteForceSubsets>(o.rules);
}

// Seeds cv::theRNG() of this thread for one pair and restores it after.
class ScopedPairRng {
 public:
  ScopedPairRng(uint64_t seed, uint32_t a, uint32_t b) : saved_(cv::theRNG().state) {
    uint64_t s = Mix64(Mix64(seed) ^ (static_cast<uint64_t>(a) << 32 | b));
    cv::theRNG().state = s != 0 ? s : 1;
  }
  ~ScopedPairRng() { cv::theRNG().state = saved_; }

 private:
  uint64_t saved_;
};

void CheckPair(const PreparedFrame& a, const PreparedFrame& b) {
  ORTHOFUSE_CHECK(a.features && b.features, "PreparedFrame without features");
  const feature::Descriptors& da = a.features->descriptors;
  const feature::Descriptors& db = b.features->descriptors;
  if (da.kind != db.kind || da.dim != db.dim) {
    throw std::invalid_argument("Matcher: frames " + std::to_string(a.frame) + " and " + std::to_string(b.frame) +
                                " have different descriptor kinds or sizes");
  }
  if (da.rows() != a.features->size() || db.rows() != b.features->size()) {
    throw std::invalid_argument("Matcher: descriptor rows differ from the keypoint count");
  }
}

// ---------------------------------------------------------------------------

class UnguidedMatcher : public Matcher {
 public:
  explicit UnguidedMatcher(const MatcherOptions& o) : options_(o) {}
  MatcherKind kind() const override { return options_.kind; }

  PutativeMatches Match(const PreparedFrame& a, const PreparedFrame& b) const override {
    CheckPair(a, b);
    Timer timer;
    ScopedPairRng rng(options_.seed, a.frame, b.frame);
    PutativeMatches out;
    const size_t na = a.features->size(), nb = b.features->size();
    std::vector<uint32_t> ia(na), ib(nb);
    std::iota(ia.begin(), ia.end(), 0u);
    std::iota(ib.begin(), ib.end(), 0u);
    if (options_.kind == MatcherKind::kBruteForce) {
      out.num_comparisons = static_cast<uint64_t>(na) * nb;
      MatchScratch scratch;
      const DescriptorRun run{b.features->descriptors.data.data(), nb, nullptr, 0};
      MatchRunsBruteForce(a.features->descriptors, ia.data(), na, &run, 1, options_.rules, &scratch, &out.matches);
    } else {
      std::unique_ptr<SubsetMatcher> sm = MakeSubsetMatcher(options_);
      sm->Match(a.features->descriptors, ia.data(), na, b.features->descriptors, ib.data(), nb, &out.matches);
    }
    out.num_candidates = static_cast<uint32_t>(na);
    out.seconds = timer.ElapsedSeconds();
    return out;
  }

 private:
  MatcherOptions options_;
};

struct GuidedWorkspace {
  std::vector<int> key, range_key;
  std::vector<uint8_t> tile_skip;  // per tile of a tile row of A
  std::vector<uint32_t> start, items, fill, owner, by_a, b_ids;
  // The bounds of the padded image in normalized coordinates for
  // bounds_pad_px and the camera bounds_camera (the last pair's).
  double bounds_pad_px = -1, bounds[4] = {0, 0, 0, 0};
  CameraModel bounds_camera;
  std::vector<DescriptorRun> runs;
  std::vector<FeatureMatch> block_matches, all;
  MatchScratch scratch;
};

// The prediction of GuidedMatcher::Match for len lifted points of A (cell
// order): rk[j] = class * nblocks + block of B the point projects into, or
// -1. Branch-free. Where the CPU has AVX2, four points at a time
// (PredictBlockKeysAvx2: the same operations in the same order, without FMA,
// so the same roundings and the same keys as this portable version).
struct PredictParams {
  double R[9], t[3];                      // cam_b_from_world, row-major
  double nx0, nx1, ny0, ny1;              // bounds of the padded image, normalized
  double k1, k2, p1, p2, fx, fy, cx, cy;  // camera
  double lo_u[2], hi_u[2], hi_v[2];       // padded image bounds per class, px
  double inv_block, max_bx, max_by;
  int nbx, nblocks;
};

void PredictBlockKeysScalar(const PredictParams& P, const double* px, const double* py, const double* pz,
                            const uint8_t* flat, int len, int* rk) {
  const double R00 = P.R[0], R01 = P.R[1], R02 = P.R[2], R10 = P.R[3], R11 = P.R[4], R12 = P.R[5],
               R20 = P.R[6], R21 = P.R[7], R22 = P.R[8];
  const double tx_b = P.t[0], ty_b = P.t[1], tz_b = P.t[2];
  const double nx0 = P.nx0, nx1 = P.nx1, ny0 = P.ny0, ny1 = P.ny1;
  const double k1 = P.k1, k2 = P.k2, p1 = P.p1, p2 = P.p2, fx = P.fx, fy = P.fy, cx = P.cx, cy = P.cy;
  const double inv_block = P.inv_block, max_bx = P.max_bx, max_by = P.max_by;
  const int nbx = P.nbx, nblocks = P.nblocks;
  const double lo0 = P.lo_u[0], lo1 = P.lo_u[1], hu0 = P.hi_u[0], hu1 = P.hi_u[1], hv0 = P.hi_v[0],
               hv1 = P.hi_v[1];
  for (int j = 0; j < len; ++j) {
    const double X = px[j], Y = py[j], Z = pz[j];
    const double xb = R00 * X + R01 * Y + R02 * Z + tx_b;
    const double yb = R10 * X + R11 * Y + R12 * Z + ty_b;
    const double zb = R20 * X + R21 * Y + R22 * Z + tz_b;
    const bool front = zb > 1e-9;  // false for NaN (ray missed the ground)
    const double inv_z = 1.0 / (front ? zb : 1.0);
    const double x = xb * inv_z, y = yb * inv_z;
    // Bitwise &: no short circuit, no branch.
    const bool in_bounds = front & (x >= nx0) & (x <= nx1) & (y >= ny0) & (y <= ny1);
    // Distortion (as CameraModel::Project, inlined).
    const double r2 = x * x + y * y;
    const double rad = 1.0 + r2 * (k1 + k2 * r2);
    const double qx = fx * (x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)) + cx;
    const double qy = fy * (y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y) + cy;
    const bool c = flat[j] != 0;
    const double lo = c ? lo1 : lo0, hu = c ? hu1 : hu0, hv = c ? hv1 : hv0;
    const bool inside = in_bounds & (qx >= lo) & (qy >= lo) & (qx <= hu) & (qy <= hv);
    // Block index: floor of u = q + 0.5 in blocks, clamped to the grid.
    // (Every arithmetic operation unconditional, then selects: GCC does not
    // speculate floating-point operations into a select.)
    const double ux_all = (qx + 0.5) * inv_block, uy_all = (qy + 0.5) * inv_block;
    const double ux = inside ? ux_all : 0.0, uy = inside ? uy_all : 0.0;
    // std::min(std::max(u, 0.0), max) by value (the reference-returning
    // std::min/max keep GCC from vectorising).
    const double ux0 = ux < 0.0 ? 0.0 : ux, uy0 = uy < 0.0 ? 0.0 : uy;
    const int bx = static_cast<int>(max_bx < ux0 ? max_bx : ux0);
    const int by = static_cast<int>(max_by < uy0 ? max_by : uy0);
    rk[j] = inside ? (c ? nblocks : 0) + by * nbx + bx : -1;
  }
}

#if defined(__x86_64__) && defined(__GNUC__)
#define ORTHOFUSE_HAVE_PREDICT_AVX2 1
__attribute__((target("avx2"))) void PredictBlockKeysAvx2(const PredictParams& P, const double* px,
                                                          const double* py, const double* pz,
                                                          const uint8_t* flat, int len, int* rk) {
  const __m256d R00 = _mm256_set1_pd(P.R[0]), R01 = _mm256_set1_pd(P.R[1]), R02 = _mm256_set1_pd(P.R[2]);
  const __m256d R10 = _mm256_set1_pd(P.R[3]), R11 = _mm256_set1_pd(P.R[4]), R12 = _mm256_set1_pd(P.R[5]);
  const __m256d R20 = _mm256_set1_pd(P.R[6]), R21 = _mm256_set1_pd(P.R[7]), R22 = _mm256_set1_pd(P.R[8]);
  const __m256d tx = _mm256_set1_pd(P.t[0]), ty = _mm256_set1_pd(P.t[1]), tz = _mm256_set1_pd(P.t[2]);
  const __m256d nx0 = _mm256_set1_pd(P.nx0), nx1 = _mm256_set1_pd(P.nx1), ny0 = _mm256_set1_pd(P.ny0),
                ny1 = _mm256_set1_pd(P.ny1);
  const __m256d k1 = _mm256_set1_pd(P.k1), k2 = _mm256_set1_pd(P.k2), p1 = _mm256_set1_pd(P.p1),
                p2 = _mm256_set1_pd(P.p2);
  const __m256d fx = _mm256_set1_pd(P.fx), fy = _mm256_set1_pd(P.fy), cx = _mm256_set1_pd(P.cx),
                cy = _mm256_set1_pd(P.cy);
  const __m256d lo0 = _mm256_set1_pd(P.lo_u[0]), lo1 = _mm256_set1_pd(P.lo_u[1]);
  const __m256d hu0 = _mm256_set1_pd(P.hi_u[0]), hu1 = _mm256_set1_pd(P.hi_u[1]);
  const __m256d hv0 = _mm256_set1_pd(P.hi_v[0]), hv1 = _mm256_set1_pd(P.hi_v[1]);
  const __m256d inv_block = _mm256_set1_pd(P.inv_block), max_bx = _mm256_set1_pd(P.max_bx),
                max_by = _mm256_set1_pd(P.max_by);
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0), two = _mm256_set1_pd(2.0),
                half = _mm256_set1_pd(0.5), eps = _mm256_set1_pd(1e-9);
  const __m256d two_p1 = _mm256_mul_pd(two, p1), two_p2 = _mm256_mul_pd(two, p2);
  const __m128i nbx = _mm_set1_epi32(P.nbx), nblocks = _mm_set1_epi32(P.nblocks), minus1 = _mm_set1_epi32(-1);
  const __m256i even = _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6);
  int j = 0;
  for (; j + 4 <= len; j += 4) {
    const __m256d X = _mm256_loadu_pd(px + j), Y = _mm256_loadu_pd(py + j), Z = _mm256_loadu_pd(pz + j);
    const __m256d xb = _mm256_add_pd(
        _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(R00, X), _mm256_mul_pd(R01, Y)), _mm256_mul_pd(R02, Z)),
        tx);
    const __m256d yb = _mm256_add_pd(
        _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(R10, X), _mm256_mul_pd(R11, Y)), _mm256_mul_pd(R12, Z)),
        ty);
    const __m256d zb = _mm256_add_pd(
        _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(R20, X), _mm256_mul_pd(R21, Y)), _mm256_mul_pd(R22, Z)),
        tz);
    const __m256d front = _mm256_cmp_pd(zb, eps, _CMP_GT_OQ);
    const __m256d inv_z = _mm256_div_pd(one, _mm256_blendv_pd(one, zb, front));
    const __m256d x = _mm256_mul_pd(xb, inv_z), y = _mm256_mul_pd(yb, inv_z);
    __m256d in = _mm256_and_pd(front, _mm256_cmp_pd(x, nx0, _CMP_GE_OQ));
    in = _mm256_and_pd(in, _mm256_cmp_pd(x, nx1, _CMP_LE_OQ));
    in = _mm256_and_pd(in, _mm256_cmp_pd(y, ny0, _CMP_GE_OQ));
    in = _mm256_and_pd(in, _mm256_cmp_pd(y, ny1, _CMP_LE_OQ));
    const __m256d r2 = _mm256_add_pd(_mm256_mul_pd(x, x), _mm256_mul_pd(y, y));
    const __m256d rad = _mm256_add_pd(one, _mm256_mul_pd(r2, _mm256_add_pd(k1, _mm256_mul_pd(k2, r2))));
    const __m256d xy2p1 = _mm256_mul_pd(_mm256_mul_pd(two_p1, x), y);
    const __m256d xy2p2 = _mm256_mul_pd(_mm256_mul_pd(two_p2, x), y);
    const __m256d sx =
        _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(x, rad), xy2p1),
                      _mm256_mul_pd(p2, _mm256_add_pd(r2, _mm256_mul_pd(_mm256_mul_pd(two, x), x))));
    const __m256d sy = _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(y, rad),
                      _mm256_mul_pd(p1, _mm256_add_pd(r2, _mm256_mul_pd(_mm256_mul_pd(two, y), y)))),
        xy2p2);
    const __m256d qx = _mm256_add_pd(_mm256_mul_pd(fx, sx), cx);
    const __m256d qy = _mm256_add_pd(_mm256_mul_pd(fy, sy), cy);
    int32_t flat4;
    std::memcpy(&flat4, flat + j, 4);
    const __m128i c32 = _mm_cmpgt_epi32(_mm_cvtepu8_epi32(_mm_cvtsi32_si128(flat4)), _mm_setzero_si128());
    const __m256d c = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(c32));
    const __m256d lo = _mm256_blendv_pd(lo0, lo1, c), hu = _mm256_blendv_pd(hu0, hu1, c),
                  hv = _mm256_blendv_pd(hv0, hv1, c);
    in = _mm256_and_pd(in, _mm256_cmp_pd(qx, lo, _CMP_GE_OQ));
    in = _mm256_and_pd(in, _mm256_cmp_pd(qy, lo, _CMP_GE_OQ));
    in = _mm256_and_pd(in, _mm256_cmp_pd(qx, hu, _CMP_LE_OQ));
    in = _mm256_and_pd(in, _mm256_cmp_pd(qy, hv, _CMP_LE_OQ));
    const __m256d ux = _mm256_and_pd(in, _mm256_mul_pd(_mm256_add_pd(qx, half), inv_block));
    const __m256d uy = _mm256_and_pd(in, _mm256_mul_pd(_mm256_add_pd(qy, half), inv_block));
    const __m256d ux0 = _mm256_blendv_pd(ux, zero, _mm256_cmp_pd(ux, zero, _CMP_LT_OQ));
    const __m256d uy0 = _mm256_blendv_pd(uy, zero, _mm256_cmp_pd(uy, zero, _CMP_LT_OQ));
    const __m128i bx =
        _mm256_cvttpd_epi32(_mm256_blendv_pd(ux0, max_bx, _mm256_cmp_pd(max_bx, ux0, _CMP_LT_OQ)));
    const __m128i by =
        _mm256_cvttpd_epi32(_mm256_blendv_pd(uy0, max_by, _mm256_cmp_pd(max_by, uy0, _CMP_LT_OQ)));
    const __m128i key =
        _mm_add_epi32(_mm_add_epi32(_mm_and_si128(c32, nblocks), _mm_mullo_epi32(by, nbx)), bx);
    const __m128i in32 = _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(_mm256_castpd_si256(in), even));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(rk + j), _mm_blendv_epi8(minus1, key, in32));
  }
  if (j < len) PredictBlockKeysScalar(P, px + j, py + j, pz + j, flat + j, len - j, rk + j);
}
#endif

void PredictBlockKeys(const PredictParams& P, const double* px, const double* py, const double* pz,
                      const uint8_t* flat, int len, int* rk) {
#ifdef ORTHOFUSE_HAVE_PREDICT_AVX2
  static const bool avx2 = __builtin_cpu_supports("avx2");
  if (avx2) {
    PredictBlockKeysAvx2(P, px, py, pz, flat, len, rk);
    return;
  }
#endif
  PredictBlockKeysScalar(P, px, py, pz, flat, len, rk);
}

class GuidedMatcher : public Matcher {
 public:
  GuidedMatcher(const MatcherOptions& o, const CameraModel& camera) : options_(o), camera_(camera) {}
  MatcherKind kind() const override { return options_.kind; }

  PutativeMatches Match(const PreparedFrame& a, const PreparedFrame& b) const override;

 private:
  MatcherOptions options_;
  CameraModel camera_;
};

PutativeMatches GuidedMatcher::Match(const PreparedFrame& a, const PreparedFrame& b) const {
  CheckPair(a, b);
  if (a.points_in_world.size() != a.features->size() || b.cell_px <= 0) {
    throw std::invalid_argument("GuidedMatcher: frames must be prepared with a guided MatcherOptions");
  }
  Timer timer;
  ScopedPairRng rng(options_.seed, a.frame, b.frame);
  PutativeMatches out;
  const auto& g = options_.guided;
  const int block = g.block_px;
  const int W = camera_.width, H = camera_.height;
  const int nbx = (W + block - 1) / block, nby = (H + block - 1) / block;

  // Search padding per lifting class (0: on the DTM, 1: on the flat plane).
  const double depth_m = a.median_depth_m > 0 ? a.median_depth_m : 1.0;
  const double baseline_m = (a.prior.world_from_cam.translation - b.prior.world_from_cam.translation).norm();
  double pad[2], sig[2];
  for (int c = 0; c < 2; ++c) {
    sig[c] = SearchSigmaPx(a.lmax_rotation_var, a.lmax_position_var, b.lmax_rotation_var, b.lmax_position_var,
                           baseline_m, camera_, depth_m, c == 0 ? g.dtm_sigma_m : g.flat_sigma_m);
    pad[c] = std::min<double>(g.max_padding_px, std::max<double>(options_.EffectivePadding(), g.sigma_multiplier * sig[c]));
    if (!std::isfinite(pad[c])) pad[c] = g.max_padding_px;
  }

  // 1-2. Predict A's keypoints in B; bucket them by (class, block).
  const size_t na = a.features->size();
  const Eigen::Matrix3d R_bw = b.cam_from_world.rotation.toRotationMatrix();
  const Eigen::Vector3d t_bw = b.cam_from_world.translation;
  // Per-thread buffers, reused across pairs.
  thread_local GuidedWorkspace ws;
  std::vector<int>& key = ws.key;  // class * nbx * nby + block, -1 = not a candidate
  key.assign(na, -1);
  const int nblocks = nbx * nby;
  std::vector<uint32_t>& start = ws.start;
  start.assign(2 * nblocks + 1, 0);
  uint32_t candidates = 0, flat_candidates = 0;
  // Cheap rejection first: the image grown by the padding, in undistorted
  // normalized coordinates, lies inside [nx0, nx1] x [ny0, ny1] (bounds of
  // its undistorted border, 2 % wider); outside it no projection is needed.
  const double pad_max = std::max(pad[0], pad[1]);
  if (!(ws.bounds_pad_px == pad_max && SameCamera(ws.bounds_camera, camera_))) {
    double nx0 = 1e300, nx1 = -1e300, ny0 = 1e300, ny1 = -1e300;
    for (int k = 0; k <= 16; ++k) {
      const double u = -0.5 - pad_max + (W + 2 * pad_max) * k / 16.0;
      const double v = -0.5 - pad_max + (H + 2 * pad_max) * k / 16.0;
      for (const Eigen::Vector2d &px :
           {Eigen::Vector2d(u, -0.5 - pad_max),
            Eigen::Vector2d(u, H - 0.5 + pad_max),
            Eigen::Vector2d(-0.5 - pad_max, v),
            Eigen::Vector2d(W - 0.5 + pad_max, v)}) {
        const Eigen::Vector2d n =
            PixelToNormalizedFast(camera_, px.x(), px.y());
        nx0 = std::min(nx0, n.x());
        nx1 = std::max(nx1, n.x());
        ny0 = std::min(ny0, n.y());
        ny1 = std::max(ny1, n.y());
      }
    }
    const double mx = 0.02 * (nx1 - nx0), my = 0.02 * (ny1 - ny0);
    ws.bounds[0] = nx0 - mx;
    ws.bounds[1] = nx1 + mx;
    ws.bounds[2] = ny0 - my;
    ws.bounds[3] = ny1 + my;
    ws.bounds_pad_px = pad_max;
    ws.bounds_camera = camera_;
  }
  const double nx0 = ws.bounds[0], nx1 = ws.bounds[1], ny0 = ws.bounds[2],
               ny1 = ws.bounds[3];
  const CameraModel& cm = camera_;
  const double inv_block = 1.0 / block;
  // Undistorted normalized (x, y) of p_in_b, or false if outside the bounds.
  auto normalized_in_b = [&](const Eigen::Vector3d& p, double* x, double* y) {
    const Eigen::Vector3d pb = R_bw * p + t_bw;
    if (!(pb.z() > 1e-9)) return false;
    *x = pb.x() / pb.z();
    *y = pb.y() / pb.z();
    return true;
  };
  // The keys of A's cell-order positions [m0, m1): branch-free over the
  // cell-ordered coordinates (so it vectorises), then scattered to key[id].
  const double *px = a.cell_points.data();
  const double *py = px + na;
  const double *pz = py + na;
  const uint8_t *flat = a.cell_flat.data();
  std::vector<int>& range_key = ws.range_key;
  const double tx_b = t_bw.x(), ty_b = t_bw.y(), tz_b = t_bw.z();
  const double lo_u[2] = {-0.5 - pad[0], -0.5 - pad[1]};
  const double hi_u[2] = {W - 0.5 + pad[0], W - 0.5 + pad[1]};
  const double hi_v[2] = {H - 0.5 + pad[0], H - 0.5 + pad[1]};
  const double max_bx = nbx - 1, max_by = nby - 1;
  PredictParams pp;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) pp.R[3 * r + c] = R_bw(r, c);
  }
  pp.t[0] = tx_b;
  pp.t[1] = ty_b;
  pp.t[2] = tz_b;
  pp.nx0 = nx0;
  pp.nx1 = nx1;
  pp.ny0 = ny0;
  pp.ny1 = ny1;
  pp.k1 = cm.k1;
  pp.k2 = cm.k2;
  pp.p1 = cm.p1;
  pp.p2 = cm.p2;
  pp.fx = cm.fx;
  pp.fy = cm.fy;
  pp.cx = cm.cx;
  pp.cy = cm.cy;
  for (int c = 0; c < 2; ++c) {
    pp.lo_u[c] = lo_u[c];
    pp.hi_u[c] = hi_u[c];
    pp.hi_v[c] = hi_v[c];
  }
  pp.inv_block = inv_block;
  pp.max_bx = max_bx;
  pp.max_by = max_by;
  pp.nbx = nbx;
  pp.nblocks = nblocks;
  auto predict_range = [&](uint32_t m0, uint32_t m1) {
    const int len = static_cast<int>(m1 - m0);
    if (len <= 0)
      return;
    if (range_key.size() < static_cast<size_t>(len))
      range_key.resize(len);
    int *rk = range_key.data();
    PredictBlockKeys(pp, px + m0, py + m0, pz + m0, flat + m0, len, rk);
    for (int j = 0; j < len; ++j) {
      const int k = rk[j];
      if (k < 0)
        continue;
      key[a.cell_items[m0 + j]] = k;
      ++start[k + 1];
      ++candidates;
      flat_candidates += k >= nblocks;
    }
  };
  uint32_t pend0 = 0, pend1 = 0;  // the range waiting to be predicted
  auto flush_range = [&]() {
    predict_range(pend0, pend1);
    pend0 = pend1 = 0;
  };
  auto add_range = [&](uint32_t m0, uint32_t m1) {
    if (m0 == m1) return;
    if (m0 != pend1) flush_range();
    if (pend0 == pend1) pend0 = m0;
    pend1 = m1;
  };
  // Tiles of A whose four lifted corners project (undistorted, normalized)
  // beyond the bounds on one side, by more than the relief parallax
  // f * baseline * relief / depth^2 (+ 16 px), cannot have a candidate.
  const int TC = PreparedFrame::kTileCells;
  const double f = std::max(cm.fx, cm.fy);
  const double relief_px = 16.0 + f * baseline_m * a.relief_m / (depth_m * depth_m);
  const double rx = relief_px / cm.fx, ry = relief_px / cm.fy;
  const int ncols = a.tile_cols + 1;
  std::vector<uint8_t>& tile_skip = ws.tile_skip;
  tile_skip.resize(a.tile_cols);
  for (int ty = 0; ty < a.tile_rows; ++ty) {
    for (int tx = 0; tx < a.tile_cols; ++tx) {
      bool skip = true;
      int side = 15;  // bit set of the sides every corner is beyond: 1 left, 2 right, 4 top, 8 bottom
      for (int k = 0; k < 4 && skip; ++k) {
        const Eigen::Vector3d& p = a.tile_corners_in_world[(ty + k / 2) * ncols + tx + k % 2];
        double x, y;
        if (!std::isfinite(p.x()) || !normalized_in_b(p, &x, &y)) {
          skip = false;
          break;
        }
        int s = 0;
        if (x < nx0 - rx) s |= 1;
        if (x > nx1 + rx) s |= 2;
        if (y < ny0 - ry) s |= 4;
        if (y > ny1 + ry) s |= 8;
        side &= s;
        if (side == 0) skip = false;
      }
      tile_skip[tx] = skip ? 1 : 0;
    }
    // The cells of one cell row are consecutive in cell order, across the
    // tiles of the tile row, and the last cell row's end is the next one's
    // start: the kept tiles' ranges are merged, so that the prediction runs
    // over long ranges (it vectorises).
    for (int cy = ty * TC; cy < std::min((ty + 1) * TC, a.grid_rows); ++cy) {
      for (int tx = 0; tx < a.tile_cols; ++tx) {
        if (tile_skip[tx]) continue;
        const int cx0 = tx * TC, cx1 = std::min((tx + 1) * TC, a.grid_cols);
        add_range(a.cell_start[cy * a.grid_cols + cx0], a.cell_start[cy * a.grid_cols + cx1]);
      }
    }
  }
  flush_range();
  std::partial_sum(start.begin(), start.end(), start.begin());
  std::vector<uint32_t>& items = ws.items;
  items.resize(candidates);
  {
    std::vector<uint32_t>& fill = ws.fill;
    fill.assign(start.begin(), start.end() - 1);
    for (size_t i = 0; i < na; ++i) {
      if (key[i] >= 0) items[fill[key[i]]++] = static_cast<uint32_t>(i);
    }
  }
  out.num_candidates = candidates;
  out.sigma_px = sig[flat_candidates * 2 > candidates ? 1 : 0];
  out.padding_px = pad[flat_candidates * 2 > candidates ? 1 : 0];

  // 3. Per block: A points predicted into it vs B points in the padded block
  // (rounded out to B's bucket cells). For brute force the B side is read
  // in place from B's cell-ordered descriptor copy, one run per cell row.
  const bool brute_force = options_.kind == MatcherKind::kGuidedBruteForce;
  std::unique_ptr<SubsetMatcher> sm = brute_force ? nullptr : MakeSubsetMatcher(options_);
  MatchScratch& scratch = ws.scratch;
  const feature::Descriptors& da = a.features->descriptors;
  const feature::Descriptors& db = b.features->descriptors;
  const size_t rb = db.RowBytes();
  std::vector<uint32_t>& b_ids = ws.b_ids;
  std::vector<DescriptorRun>& runs = ws.runs;
  std::vector<FeatureMatch>& block_matches = ws.block_matches;
  std::vector<FeatureMatch>& all = ws.all;
  all.clear();
  all.reserve(candidates);
  // B's precomputed windows: the level of each class's padding (-1: none,
  // gather), checked per block against the cell range.
  const bool flann_windows =
      !brute_force && b.window_indices && b.window_block_px == block;
  const bool bf_windows =
      brute_force && b.window_block_px == block && !b.windows[0].start.empty();
  FlannSubsets *flann =
      brute_force ? nullptr : static_cast<FlannSubsets *>(sm.get());
  int level[2] = {-1, -1};
  for (int c = 0; c < 2; ++c) {
    const int l = static_cast<int>(std::ceil(pad[c] / b.cell_px)) - 1;
    if (l < 0 || l >= PreparedFrame::kWindowLevels)
      continue;
    if (bf_windows)
      level[c] = l;
    // FLANN: the widest level's index, filtered; float only at the widest
    // level.
    if (flann_windows && (da.kind == feature::DescriptorKind::kBinary ||
                          l == PreparedFrame::kWindowLevels - 1)) {
      level[c] = l;
    }
  }
  for (int by = 0; by < nby; ++by) {
    for (int bx = 0; bx < nbx; ++bx) {
      block_matches.clear();
      if (brute_force && bx + 1 < nbx) {
        // The next block's A rows (scattered over A's descriptors) are
        // fetched while this block is matched.
        for (int c = 0; c < 2; ++c) {
          const int k = c * nblocks + by * nbx + bx + 1;
          for (uint32_t m = start[k]; m < start[k + 1]; ++m) {
            __builtin_prefetch(da.data.data() + static_cast<size_t>(items[m]) * rb);
          }
        }
      }
      for (int c = 0; c < 2; ++c) {
        const int k = c * nblocks + by * nbx + bx;
        const uint32_t n_a = start[k + 1] - start[k];
        if (n_a == 0) continue;
        b_ids.clear();
        runs.clear();
        size_t num_b_block = 0;
        const CellRange r = PaddedBlockCells(bx, by, block, pad[c], b.cell_px,
                                             b.grid_cols, b.grid_rows);
        int l = level[c];
        if (l >= 0) {
          const CellRange rl =
              PaddedBlockCells(bx, by, block, (l + 1) * b.cell_px, b.cell_px,
                               b.grid_cols, b.grid_rows);
          if (rl.cx0 != r.cx0 || rl.cx1 != r.cx1 || rl.cy0 != r.cy0 ||
              rl.cy1 != r.cy1)
            l = -1;
        }
        const int w = by * nbx + bx;
        if (l >= 0 && !brute_force) {
          flann->MatchIndexed(b, static_cast<size_t>(w), r, da,
                              items.data() + start[k], n_a, &block_matches);
          continue;
        }
        if (l >= 0) {
          // The frame's precomputed window of this block.
          const PreparedFrame::Windows &win = b.windows[l];
          const uint32_t first = win.start[w], last = win.start[w + 1];
          if (last > first) {
            runs.push_back(
                {win.descriptors.data() + static_cast<size_t>(first) * rb,
                 last - first, win.ids.data() + first, 0});
          }
          num_b_block = last - first;
        } else {
          for (int cy = r.cy0; cy <= r.cy1; ++cy) {
            const uint32_t first = b.cell_start[cy * b.grid_cols + r.cx0];
            const uint32_t last = b.cell_start[cy * b.grid_cols + r.cx1 + 1];
            if (last <= first) continue;
            if (brute_force) {
              runs.push_back({b.cell_descriptors.data() + static_cast<size_t>(first) * rb, last - first,
                              b.cell_items.data() + first, 0});
            } else {
              b_ids.insert(b_ids.end(), b.cell_items.begin() + first, b.cell_items.begin() + last);
            }
            num_b_block += last - first;
          }
        }
        if (num_b_block == 0) continue;
        if (brute_force) {
          out.num_comparisons += static_cast<uint64_t>(n_a) * num_b_block;
          MatchRunsBruteForce(da, items.data() + start[k], n_a, runs.data(), runs.size(), options_.rules, &scratch,
                              &block_matches);
        } else {
          sm->Match(da, items.data() + start[k], n_a, db, b_ids.data(), b_ids.size(), &block_matches);
        }
      }
      if (g.homogenize_per_block > 0 && block_matches.size() > static_cast<size_t>(g.homogenize_per_block)) {
        const size_t keep = static_cast<size_t>(g.homogenize_per_block);
        std::partial_sort(block_matches.begin(), block_matches.begin() + keep, block_matches.end(),
                          [](const FeatureMatch& x, const FeatureMatch& y) {
                            return x.distance != y.distance ? x.distance < y.distance : x.a < y.a;
                          });
        block_matches.resize(keep);
      }
      all.insert(all.end(), block_matches.begin(), block_matches.end());
    }
  }

  // A B keypoint reached from two blocks keeps its better match (lower
  // distance, then lower A index); output in ascending A order.
  constexpr uint32_t kNone = 0xFFFFFFFFu;
  std::vector<uint32_t>& owner = ws.owner;
  owner.assign(b.features->size(), kNone);
  for (uint32_t k = 0; k < all.size(); ++k) {
    uint32_t& o = owner[all[k].b];
    if (o == kNone || all[k].distance < all[o].distance ||
        (all[k].distance == all[o].distance && all[k].a < all[o].a)) {
      o = k;
    }
  }
  // An A keypoint is in one block of one class, so it has at most one match:
  // ascending A order by a scatter instead of a sort.
  std::vector<uint32_t> &by_a = ws.by_a;
  by_a.assign(na, kNone);
  size_t kept = 0;
  for (uint32_t k = 0; k < all.size(); ++k) {
    if (owner[all[k].b] == k) {
      by_a[all[k].a] = k;
      ++kept;
    }
  }
  out.matches.reserve(kept);
  for (size_t i = 0; i < na; ++i) {
    if (by_a[i] != kNone)
      out.matches.push_back(all[by_a[i]]);
  }
  out.seconds = timer.ElapsedSeconds();
  return out;
}

}  // namespace

bool Ground::Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, Eigen::Vector3d* hit,
                       bool* on_dtm, double height_hint_m) const {
  if (terrain && !terrain->empty() && terrain->NumValidCells() > 0) {
    // Root of g(z) = H(P(z)) - z, P(z) = origin + (z - origin.z) / dir.z * dir:
    // a fixed-point step, then secant steps (superlinear; 2-3 evaluations of
    // H from a neighbouring keypoint's height).
    if (dir.z() < 0 && origin.allFinite() && dir.allFinite()) {
      constexpr double kTolerance = 2e-3;  // m (the DTM itself is good to decimetres)
      auto g = [&](double z, double* h) {
        const double t = (z - origin.z()) / dir.z();
        if (!(t > 0)) return std::numeric_limits<double>::quiet_NaN();
        *h = DtmHeight(*terrain, origin.x() + t * dir.x(), origin.y() + t * dir.y());
        return *h - z;
      };
      double z0 = std::isfinite(height_hint_m) ? height_hint_m
                  : std::isfinite(fallback_height_m) ? fallback_height_m
                                                     : 0.5 * (terrain->min_height_m() + terrain->max_height_m());
      double h = 0;
      double g0 = g(z0, &h);
      double z1 = h, g1 = std::isfinite(g0) ? g(z1, &h) : g0;
      for (int it = 0; it < 12 && std::isfinite(g0) && std::isfinite(g1); ++it) {
        if (std::abs(g1) < kTolerance) {
          *hit = origin + ((h - origin.z()) / dir.z()) * dir;
          if (on_dtm) *on_dtm = true;
          return true;
        }
        const double slope = (g1 - g0) / (z1 - z0);
        const double z2 = std::abs(z1 - z0) > 1e-12 && std::abs(slope) > 1e-6 ? z1 - g1 / slope : z1 + g1;
        z0 = z1;
        g0 = g1;
        z1 = z2;
        g1 = g(z1, &h);
      }
    }
    if (terrain->IntersectRay(origin, dir, hit)) {
      if (on_dtm) *on_dtm = true;
      return true;
    }
  }
  if (on_dtm) *on_dtm = false;
  if (!std::isfinite(fallback_height_m) || !(dir.z() < 0) || !origin.allFinite()) return false;
  const double t = (fallback_height_m - origin.z()) / dir.z();
  if (!(t > 0)) return false;
  *hit = origin + t * dir;
  return true;
}

const char* MatcherKindName(MatcherKind kind) {
  switch (kind) {
    case MatcherKind::kGuidedBruteForce: return "bf";
    case MatcherKind::kGuidedFlann: return "flann";
    case MatcherKind::kBruteForce: return "bf-noprior";
    case MatcherKind::kFlann: return "flann-noprior";
  }
  return "unknown";
}

bool ParseMatcherKind(const std::string& name, MatcherKind* kind) {
  for (MatcherKind k :
       {MatcherKind::kGuidedBruteForce, MatcherKind::kGuidedFlann, MatcherKind::kBruteForce, MatcherKind::kFlann}) {
    if (name == MatcherKindName(k)) {
      *kind = k;
      return true;
    }
  }
  return false;
}

bool IsGuided(MatcherKind kind) { return kind == MatcherKind::kGuidedBruteForce || kind == MatcherKind::kGuidedFlann; }

std::string MatcherOptions::Validate() const {
  std::ostringstream e;
  auto finite = [](double v) { return std::isfinite(v); };
  if (!IsGuided(kind) && kind != MatcherKind::kBruteForce && kind != MatcherKind::kFlann) {
    e << "kind is not a known matcher";
  } else if (!finite(rules.ratio) || rules.ratio <= 0 || rules.ratio > 1) {
    e << "rules.ratio must be in (0, 1] (got " << rules.ratio << ")";
  } else if (!finite(rules.max_distance) || rules.max_distance < 0) {
    e << "rules.max_distance must be >= 0 (got " << rules.max_distance << ")";
  } else if (guided.block_px < 8 || guided.block_px > 4096) {
    e << "guided.block_px must be in [8, 4096] px (got " << guided.block_px << ")";
  } else if (guided.padding_px < 0) {
    e << "guided.padding_px must be >= 0 px (0 = block_px / 4) (got " << guided.padding_px << ")";
  } else if (guided.homogenize_per_block < 0) {
    e << "guided.homogenize_per_block must be >= 0 (0 = off) (got " << guided.homogenize_per_block << ")";
  } else if (!finite(guided.sigma_multiplier) || guided.sigma_multiplier < 0) {
    e << "guided.sigma_multiplier must be >= 0 (got " << guided.sigma_multiplier << ")";
  } else if (!finite(guided.dtm_sigma_m) || guided.dtm_sigma_m < 0) {
    e << "guided.dtm_sigma_m must be >= 0 m (got " << guided.dtm_sigma_m << ")";
  } else if (!finite(guided.flat_sigma_m) || guided.flat_sigma_m < 0) {
    e << "guided.flat_sigma_m must be >= 0 m (got " << guided.flat_sigma_m << ")";
  } else if (guided.max_padding_px < EffectivePadding()) {
    e << "guided.max_padding_px must be >= the padding " << EffectivePadding() << " px (got " << guided.max_padding_px
      << ")";
  } else if (flann.kd_trees < 1 || flann.kd_trees > 64) {
    e << "flann.kd_trees must be in [1, 64] (got " << flann.kd_trees << ")";
  } else if (flann.checks < 1) {
    e << "flann.checks must be >= 1 (got " << flann.checks << ")";
  } else if (flann.lsh_tables < 1 || flann.lsh_tables > 64) {
    e << "flann.lsh_tables must be in [1, 64] (got " << flann.lsh_tables << ")";
  } else if (flann.lsh_key_bits < 1 || flann.lsh_key_bits > 32) {
    e << "flann.lsh_key_bits must be in [1, 32] (got " << flann.lsh_key_bits << ")";
  } else if (flann.lsh_multi_probe < 0 || flann.lsh_multi_probe > 4) {
    e << "flann.lsh_multi_probe must be in [0, 4] (got " << flann.lsh_multi_probe << ")";
  }
  return e.str();
}

double SearchSigmaPx(double lmax_rotation_var_a, double lmax_position_var_a, double lmax_rotation_var_b,
                     double lmax_position_var_b, double baseline_m, const CameraModel& camera, double depth_m,
                     double sigma_h_m) {
  const double f = std::max(camera.fx, camera.fy);
  const double z = std::max(depth_m, 1e-3);
  const double s_pos = f * std::sqrt(lmax_position_var_a + lmax_position_var_b) / z;
  const double s_rot = f * std::sqrt(lmax_rotation_var_a + lmax_rotation_var_b);
  const double s_h = f * baseline_m * sigma_h_m / (z * z);
  return std::sqrt(s_pos * s_pos + s_rot * s_rot + s_h * s_h);
}

double SearchSigmaPx(const CameraPrior& a, const CameraPrior& b, const CameraModel& camera, double depth_m,
                     double sigma_h_m) {
  return SearchSigmaPx(LargestEigenvalue(a.covariance.topLeftCorner<3, 3>()),
                       LargestEigenvalue(a.covariance.bottomRightCorner<3, 3>()),
                       LargestEigenvalue(b.covariance.topLeftCorner<3, 3>()),
                       LargestEigenvalue(b.covariance.bottomRightCorner<3, 3>()),
                       (a.world_from_cam.translation - b.world_from_cam.translation).norm(), camera, depth_m,
                       sigma_h_m);
}

PreparedFrame PrepareFrame(uint32_t frame, const feature::FeatureSet& features, const CameraPrior& prior,
                           const CameraModel& camera, const Ground& ground, const MatcherOptions& options) {
  CheckInputs(options, camera);
  PreparedFrame p;
  p.frame = frame;
  p.features = &features;
  p.prior = prior;
  p.cam_from_world = prior.world_from_cam.Inverse();
  p.lmax_rotation_var = LargestEigenvalue(prior.covariance.topLeftCorner<3, 3>());
  p.lmax_position_var = LargestEigenvalue(prior.covariance.bottomRightCorner<3, 3>());
  const size_t n = features.size();
  p.normalized.resize(n);
  thread_local UndistortGrid undistort;
  for (size_t i = 0; i < n; ++i) {
    p.normalized[i] = undistort.Undistort(camera, features.keypoints[i].x, features.keypoints[i].y);
  }
  if (!IsGuided(options.kind)) return p;

  // Bucket the keypoints by cells of a quarter block (the B side of a pair).
  p.cell_px = std::max(4, options.guided.block_px / 4);
  p.grid_cols = (camera.width + p.cell_px - 1) / p.cell_px;
  p.grid_rows = (camera.height + p.cell_px - 1) / p.cell_px;
  const size_t cells = static_cast<size_t>(p.grid_cols) * p.grid_rows;
  p.cell_start.assign(cells + 1, 0);
  std::vector<uint32_t> cell_of(n);
  const double inv_cell = 1.0 / p.cell_px;
  for (size_t i = 0; i < n; ++i) {
    const double ux = (features.keypoints[i].x + 0.5) * inv_cell, uy = (features.keypoints[i].y + 0.5) * inv_cell;
    const int cx = ux <= 0 ? 0 : std::min(static_cast<int>(ux), p.grid_cols - 1);
    const int cy = uy <= 0 ? 0 : std::min(static_cast<int>(uy), p.grid_rows - 1);
    cell_of[i] = static_cast<uint32_t>(cy * p.grid_cols + cx);
    ++p.cell_start[cell_of[i] + 1];
  }
  std::partial_sum(p.cell_start.begin(), p.cell_start.end(), p.cell_start.begin());
  p.cell_items.resize(n);
  std::vector<uint32_t> fill(p.cell_start.begin(), p.cell_start.end() - 1);
  for (size_t i = 0; i < n; ++i) p.cell_items[fill[cell_of[i]]++] = static_cast<uint32_t>(i);
  // Lift every keypoint onto the ground, in cell order.
  p.points_in_world.assign(n, Eigen::Vector3d::Constant(kNan));
  p.on_dtm.assign(n, 0);
  const Eigen::Matrix3d R_wc = prior.world_from_cam.rotation.toRotationMatrix();
  const Eigen::Vector3d c_w = prior.world_from_cam.translation;
  std::vector<double> depths;
  depths.reserve(n);
  double hint = kNan;  // the previous keypoint's ground height: a close start
  double z_min = 1e300, z_max = -1e300;
  bool any_flat = false;
  for (size_t m = 0; m < n; ++m) {  // cell order: the hint is a neighbour's height
    const uint32_t i = p.cell_items[m];
    const Eigen::Vector3d ray_w = R_wc * Eigen::Vector3d(p.normalized[i].x(), p.normalized[i].y(), 1.0);
    Eigen::Vector3d hit;
    bool on_dtm = false;
    if (!ground.Intersect(c_w, ray_w, &hit, &on_dtm, hint)) continue;
    if (on_dtm) hint = hit.z();
    any_flat |= !on_dtm;
    z_min = std::min(z_min, hit.z());
    z_max = std::max(z_max, hit.z());
    p.points_in_world[i] = hit;
    p.on_dtm[i] = on_dtm ? 1 : 0;
    depths.push_back((p.cam_from_world * hit).z());
  }
  // The same in cell order, coordinates in three runs (the prediction's loads).
  p.cell_points.resize(3 * n);
  p.cell_flat.resize(n);
  for (size_t m = 0; m < n; ++m) {
    const uint32_t i = p.cell_items[m];
    p.cell_points[m] = p.points_in_world[i].x();
    p.cell_points[n + m] = p.points_in_world[i].y();
    p.cell_points[2 * n + m] = p.points_in_world[i].z();
    p.cell_flat[m] = p.on_dtm[i] ? 0 : 1;
  }
  if (!depths.empty()) {
    std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
    p.median_depth_m = depths[depths.size() / 2];
    p.relief_m = z_max - z_min + (any_flat ? 2.0 * options.guided.flat_sigma_m : 0.0);
  }

  // Tile corners on the ground (the culling of Match).
  const int tile_px = p.cell_px * PreparedFrame::kTileCells;
  p.tile_cols = (p.grid_cols + PreparedFrame::kTileCells - 1) / PreparedFrame::kTileCells;
  p.tile_rows = (p.grid_rows + PreparedFrame::kTileCells - 1) / PreparedFrame::kTileCells;
  p.tile_corners_in_world.assign(static_cast<size_t>(p.tile_cols + 1) * (p.tile_rows + 1),
                                 Eigen::Vector3d::Constant(kNan));
  for (int ty = 0; ty <= p.tile_rows; ++ty) {
    for (int tx = 0; tx <= p.tile_cols; ++tx) {
      const Eigen::Vector2d n01 = PixelToNormalizedFast(camera, tx * tile_px - 0.5, ty * tile_px - 0.5);
      Eigen::Vector3d hit;
      if (ground.Intersect(c_w, R_wc * Eigen::Vector3d(n01.x(), n01.y(), 1.0), &hit, nullptr, hint)) {
        p.tile_corners_in_world[static_cast<size_t>(ty) * (p.tile_cols + 1) + tx] = hit;
      }
    }
  }
  // B's descriptors in cell order: a window is one contiguous run per cell row.
  const size_t rb = features.descriptors.RowBytes();
  p.cell_descriptors.resize(n * rb);
  for (size_t m = 0; m < n; ++m) {
    std::memcpy(p.cell_descriptors.data() + m * rb,
                features.descriptors.data.data() + p.cell_items[m] * rb, rb);
  }
  const bool flann = options.kind == MatcherKind::kGuidedFlann;
  const bool binary =
      features.descriptors.kind == feature::DescriptorKind::kBinary;
  if (flann || binary) {
    const int block = options.guided.block_px;
    const int nbx = (camera.width + block - 1) / block, nby = (camera.height + block - 1) / block;
    const size_t num_windows = static_cast<size_t>(nbx) * nby;
    p.window_block_px = block;
    for (int l = flann ? PreparedFrame::kWindowLevels - 1 : 0;
         l < PreparedFrame::kWindowLevels; ++l) {
      PreparedFrame::Windows &win = p.windows[l];
      const double pad_px = (l + 1) * p.cell_px;
      // Pass 1: window sizes; pass 2: ids and rows, one memcpy per cell row.
      win.start.assign(num_windows + 1, 0);
      for (int by = 0; by < nby; ++by) {
        for (int bx = 0; bx < nbx; ++bx) {
          const CellRange r = PaddedBlockCells(bx, by, block, pad_px, p.cell_px,
                                               p.grid_cols, p.grid_rows);
          uint32_t count = 0;
          for (int cy = r.cy0; cy <= r.cy1; ++cy) {
            count += p.cell_start[cy * p.grid_cols + r.cx1 + 1] -
                     p.cell_start[cy * p.grid_cols + r.cx0];
          }
          win.start[by * nbx + bx + 1] = win.start[by * nbx + bx] + count;
        }
      }
      // Appended run by run into reserved storage (no zero fill first).
      const size_t total = win.start.back();
      win.ids.reserve(total);
      win.descriptors.reserve(total * rb);
      for (int by = 0; by < nby; ++by) {
        for (int bx = 0; bx < nbx; ++bx) {
          const CellRange r = PaddedBlockCells(bx, by, block, pad_px, p.cell_px,
                                               p.grid_cols, p.grid_rows);
          for (int cy = r.cy0; cy <= r.cy1; ++cy) {
            const uint32_t first = p.cell_start[cy * p.grid_cols + r.cx0];
            const uint32_t last = p.cell_start[cy * p.grid_cols + r.cx1 + 1];
            win.ids.insert(win.ids.end(), p.cell_items.begin() + first,
                           p.cell_items.begin() + last);
            win.descriptors.insert(
                win.descriptors.end(),
                p.cell_descriptors.begin() + static_cast<size_t>(first) * rb,
                p.cell_descriptors.begin() + static_cast<size_t>(last) * rb);
          }
        }
      }
    }
    if (flann) {
      // One index per window of the widest level.
      PreparedFrame::Windows &win = p.windows[PreparedFrame::kWindowLevels - 1];
      auto indices = std::make_shared<PreparedFrame::WindowIndices>();
      if (binary) {
        indices->lsh.resize(num_windows);
        indices->cells.resize(win.ids.size());
        for (size_t m = 0; m < win.ids.size(); ++m) {
          const uint32_t cell = cell_of[win.ids[m]];
          indices->cells[m] = (cell / p.grid_cols) << 16 | (cell % p.grid_cols);
        }
      } else {
        indices->index.resize(num_windows);
      }
      indices->rows = std::move(win.descriptors);
      win.descriptors = std::vector<uint8_t>();
      FlannSubsets builder(options.rules, options.flann);
      for (size_t w = 0; w < num_windows; ++w) {
        const uint32_t first = win.start[w], last = win.start[w + 1];
        if (last == first)
          continue;
        ScopedPairRng rng(options.seed ^ 0x57696E646F77ull, frame,
                          static_cast<uint32_t>(w)); // "Window"
        builder.BuildIndex(features.descriptors,
                           indices->rows.data() + first * rb, last - first, w,
                           indices.get());
      }
      if (!binary)
        indices->rows =
            std::vector<uint8_t>(); // cloned into the kd-tree indices
      p.window_indices = std::move(indices);
      p.cell_descriptors = std::vector<uint8_t>(); // FLANN reads B's rows
                                                   // through the indices only
    }
  }
  return p;
}

namespace {
template <typename T>
size_t VectorBytes(const std::vector<T>& v) {
  return v.capacity() * sizeof(T);
}
}  // namespace

size_t PreparedFrameBytes(const PreparedFrame& p) {
  size_t bytes = sizeof(PreparedFrame) + VectorBytes(p.normalized) + VectorBytes(p.points_in_world) +
                 VectorBytes(p.on_dtm) + VectorBytes(p.cell_start) + VectorBytes(p.cell_items) +
                 VectorBytes(p.cell_points) + VectorBytes(p.cell_flat) + VectorBytes(p.cell_descriptors) +
                 VectorBytes(p.tile_corners_in_world);
  for (const PreparedFrame::Windows& w : p.windows) {
    bytes += VectorBytes(w.start) + VectorBytes(w.ids) + VectorBytes(w.descriptors);
  }
  if (p.window_indices) {
    const PreparedFrame::WindowIndices& wi = *p.window_indices;
    bytes += VectorBytes(wi.rows) + VectorBytes(wi.cells);
    for (const auto& lsh : wi.lsh) {
      if (lsh) bytes += static_cast<size_t>(lsh->usedMemory());
    }
    // kd-trees: each holds a clone of its window's rows.
    const PreparedFrame::Windows& widest = p.windows[PreparedFrame::kWindowLevels - 1];
    if (!wi.index.empty() && !widest.start.empty() && p.features) {
      bytes += static_cast<size_t>(widest.start.back()) * p.features->descriptors.RowBytes();
    }
  }
  return bytes;
}

std::unique_ptr<Matcher> CreateMatcher(const MatcherOptions& options, const CameraModel& camera) {
  CheckInputs(options, camera);
  if (IsGuided(options.kind)) return std::make_unique<GuidedMatcher>(options, camera);
  return std::make_unique<UnguidedMatcher>(options);
}

PutativeMatches MatchPair(const feature::FeatureSet& a, const CameraPrior& prior_a, const feature::FeatureSet& b,
                          const CameraPrior& prior_b, const CameraModel& camera, const Ground& ground,
                          const MatcherOptions& options) {
  const std::unique_ptr<Matcher> m = CreateMatcher(options, camera);
  const PreparedFrame pa = PrepareFrame(0, a, prior_a, camera, ground, options);
  const PreparedFrame pb = PrepareFrame(1, b, prior_b, camera, ground, options);
  return m->Match(pa, pb);
}

}  // namespace matching
}  // namespace orthofuse
