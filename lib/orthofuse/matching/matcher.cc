#include "orthofuse/matching/matcher.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <sstream>

#include <opencv2/core.hpp>
#include <opencv2/flann.hpp>

#include "orthofuse/util/error.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace matching {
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
  FlannSubsets(const DescriptorMatchRules& rules, const MatcherOptions::Flann& flann) : rules_(rules), flann_(flann) {}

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

  void Search(const cv::Mat& data, const cv::Mat& query, int k, cv::Mat* idx, cv::Mat* dist) const {
    if (data.type() == CV_8U) {
      cv::flann::Index index(data, cv::flann::LshIndexParams(flann_.lsh_tables, flann_.lsh_key_bits, flann_.lsh_multi_probe),
                             cvflann::FLANN_DIST_HAMMING);
      index.knnSearch(query, *idx, *dist, k, cv::flann::SearchParams(flann_.checks));
    } else {
      cv::flann::Index index(data, cv::flann::KDTreeIndexParams(flann_.kd_trees), cvflann::FLANN_DIST_L2);
      index.knnSearch(query, *idx, *dist, k, cv::flann::SearchParams(flann_.checks));
    }
  }

  DescriptorMatchRules rules_;
  MatcherOptions::Flann flann_;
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
    std::unique_ptr<SubsetMatcher> sm = MakeSubsetMatcher(options_);
    sm->Match(a.features->descriptors, ia.data(), na, b.features->descriptors, ib.data(), nb, &out.matches);
    out.num_candidates = static_cast<uint32_t>(na);
    out.seconds = timer.ElapsedSeconds();
    return out;
  }

 private:
  MatcherOptions options_;
};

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
  double pad[2], sig[2];
  for (int c = 0; c < 2; ++c) {
    sig[c] = SearchSigmaPx(a.prior, b.prior, camera_, depth_m, c == 0 ? g.dtm_sigma_m : g.flat_sigma_m);
    pad[c] = std::min<double>(g.max_padding_px, std::max<double>(options_.EffectivePadding(), g.sigma_multiplier * sig[c]));
    if (!std::isfinite(pad[c])) pad[c] = g.max_padding_px;
  }

  // 1-2. Predict A's keypoints in B; bucket them by (class, block).
  const size_t na = a.features->size();
  const Eigen::Matrix3d R_bw = b.cam_from_world.rotation.toRotationMatrix();
  const Eigen::Vector3d t_bw = b.cam_from_world.translation;
  std::vector<int> key(na, -1);  // class * nbx * nby + block, -1 = not a candidate
  const int nblocks = nbx * nby;
  std::vector<uint32_t> start(2 * nblocks + 1, 0);
  uint32_t candidates = 0, flat_candidates = 0;
  for (size_t i = 0; i < na; ++i) {
    const Eigen::Vector3d& p = a.points_in_world[i];
    if (!std::isfinite(p.x())) continue;
    const Eigen::Vector3d pb = R_bw * p + t_bw;
    Eigen::Vector2d q;
    if (!camera_.Project(pb, &q)) continue;
    const int c = a.on_dtm[i] ? 0 : 1;
    if (!camera_.InImage(q, -pad[c])) continue;
    const int bx = std::clamp(static_cast<int>(std::floor((q.x() + 0.5) / block)), 0, nbx - 1);
    const int by = std::clamp(static_cast<int>(std::floor((q.y() + 0.5) / block)), 0, nby - 1);
    key[i] = c * nblocks + by * nbx + bx;
    ++start[key[i] + 1];
    ++candidates;
    flat_candidates += c;
  }
  std::partial_sum(start.begin(), start.end(), start.begin());
  std::vector<uint32_t> items(candidates);
  {
    std::vector<uint32_t> fill(start.begin(), start.end() - 1);
    for (size_t i = 0; i < na; ++i) {
      if (key[i] >= 0) items[fill[key[i]]++] = static_cast<uint32_t>(i);
    }
  }
  out.num_candidates = candidates;
  out.sigma_px = sig[flat_candidates * 2 > candidates ? 1 : 0];
  out.padding_px = pad[flat_candidates * 2 > candidates ? 1 : 0];

  // 3. Per block: A points predicted into it vs B points in the padded block.
  std::unique_ptr<SubsetMatcher> sm = MakeSubsetMatcher(options_);
  const feature::Descriptors& da = a.features->descriptors;
  const feature::Descriptors& db = b.features->descriptors;
  const std::vector<feature::Keypoint>& kb = b.features->keypoints;
  std::vector<uint32_t> b_idx;
  std::vector<FeatureMatch> block_matches, all;
  all.reserve(candidates);
  for (int by = 0; by < nby; ++by) {
    for (int bx = 0; bx < nbx; ++bx) {
      block_matches.clear();
      for (int c = 0; c < 2; ++c) {
        const int k = c * nblocks + by * nbx + bx;
        const uint32_t n_a = start[k + 1] - start[k];
        if (n_a == 0) continue;
        const double x0 = bx * block - 0.5 - pad[c], x1 = (bx + 1) * block - 0.5 + pad[c];
        const double y0 = by * block - 0.5 - pad[c], y1 = (by + 1) * block - 0.5 + pad[c];
        const int cx0 = std::max(0, static_cast<int>(std::floor((x0 + 0.5) / b.cell_px)));
        const int cx1 = std::min(b.grid_cols - 1, static_cast<int>(std::floor((x1 + 0.5) / b.cell_px)));
        const int cy0 = std::max(0, static_cast<int>(std::floor((y0 + 0.5) / b.cell_px)));
        const int cy1 = std::min(b.grid_rows - 1, static_cast<int>(std::floor((y1 + 0.5) / b.cell_px)));
        b_idx.clear();
        for (int cy = cy0; cy <= cy1; ++cy) {
          for (int cx = cx0; cx <= cx1; ++cx) {
            const int cell = cy * b.grid_cols + cx;
            for (uint32_t m = b.cell_start[cell]; m < b.cell_start[cell + 1]; ++m) {
              const uint32_t j = b.cell_items[m];
              const feature::Keypoint& kp = kb[j];
              if (kp.x >= x0 && kp.x < x1 && kp.y >= y0 && kp.y < y1) b_idx.push_back(j);
            }
          }
        }
        if (b_idx.empty()) continue;
        std::sort(b_idx.begin(), b_idx.end());
        sm->Match(da, items.data() + start[k], n_a, db, b_idx.data(), b_idx.size(), &block_matches);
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

  // A B keypoint reached from two blocks keeps its better match.
  std::sort(all.begin(), all.end(), [](const FeatureMatch& x, const FeatureMatch& y) {
    if (x.b != y.b) return x.b < y.b;
    return x.distance != y.distance ? x.distance < y.distance : x.a < y.a;
  });
  all.erase(std::unique(all.begin(), all.end(), [](const FeatureMatch& x, const FeatureMatch& y) { return x.b == y.b; }),
            all.end());
  std::sort(all.begin(), all.end(), [](const FeatureMatch& x, const FeatureMatch& y) { return x.a < y.a; });
  out.matches = std::move(all);
  out.seconds = timer.ElapsedSeconds();
  return out;
}

}  // namespace

bool Ground::Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, Eigen::Vector3d* hit,
                       bool* on_dtm) const {
  if (terrain && !terrain->empty() && terrain->IntersectRay(origin, dir, hit)) {
    if (on_dtm) *on_dtm = true;
    return true;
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

double SearchSigmaPx(const CameraPrior& a, const CameraPrior& b, const CameraModel& camera, double depth_m,
                     double sigma_h_m) {
  const double f = std::max(camera.fx, camera.fy);
  const double var_rot = LargestEigenvalue(a.covariance.topLeftCorner<3, 3>()) +
                         LargestEigenvalue(b.covariance.topLeftCorner<3, 3>());
  const double var_pos = LargestEigenvalue(a.covariance.bottomRightCorner<3, 3>()) +
                         LargestEigenvalue(b.covariance.bottomRightCorner<3, 3>());
  const double z = std::max(depth_m, 1e-3);
  const double baseline = (a.world_from_cam.translation - b.world_from_cam.translation).norm();
  const double s_pos = f * std::sqrt(var_pos) / z;
  const double s_rot = f * std::sqrt(var_rot);
  const double s_h = f * baseline * sigma_h_m / (z * z);
  return std::sqrt(s_pos * s_pos + s_rot * s_rot + s_h * s_h);
}

PreparedFrame PrepareFrame(uint32_t frame, const feature::FeatureSet& features, const CameraPrior& prior,
                           const CameraModel& camera, const Ground& ground, const MatcherOptions& options) {
  CheckInputs(options, camera);
  PreparedFrame p;
  p.frame = frame;
  p.features = &features;
  p.prior = prior;
  p.cam_from_world = prior.world_from_cam.Inverse();
  const size_t n = features.size();
  p.normalized.resize(n);
  for (size_t i = 0; i < n; ++i) {
    p.normalized[i] = camera.PixelToNormalized({features.keypoints[i].x, features.keypoints[i].y});
  }
  if (!IsGuided(options.kind)) return p;

  // Lift every keypoint onto the ground.
  p.points_in_world.assign(n, Eigen::Vector3d::Constant(kNan));
  p.on_dtm.assign(n, 0);
  const Eigen::Matrix3d R_wc = prior.world_from_cam.rotation.toRotationMatrix();
  const Eigen::Vector3d c_w = prior.world_from_cam.translation;
  std::vector<double> depths;
  depths.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d ray_w = R_wc * Eigen::Vector3d(p.normalized[i].x(), p.normalized[i].y(), 1.0);
    Eigen::Vector3d hit;
    bool on_dtm = false;
    if (!ground.Intersect(c_w, ray_w, &hit, &on_dtm)) continue;
    p.points_in_world[i] = hit;
    p.on_dtm[i] = on_dtm ? 1 : 0;
    depths.push_back((p.cam_from_world * hit).z());
  }
  if (!depths.empty()) {
    std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
    p.median_depth_m = depths[depths.size() / 2];
  }

  // Bucket the keypoints by cells of a quarter block (the B side of a pair).
  p.cell_px = std::max(4, options.guided.block_px / 4);
  p.grid_cols = (camera.width + p.cell_px - 1) / p.cell_px;
  p.grid_rows = (camera.height + p.cell_px - 1) / p.cell_px;
  const size_t cells = static_cast<size_t>(p.grid_cols) * p.grid_rows;
  p.cell_start.assign(cells + 1, 0);
  std::vector<uint32_t> cell_of(n);
  for (size_t i = 0; i < n; ++i) {
    const int cx = std::clamp(static_cast<int>(std::floor((features.keypoints[i].x + 0.5) / p.cell_px)), 0, p.grid_cols - 1);
    const int cy = std::clamp(static_cast<int>(std::floor((features.keypoints[i].y + 0.5) / p.cell_px)), 0, p.grid_rows - 1);
    cell_of[i] = static_cast<uint32_t>(cy * p.grid_cols + cx);
    ++p.cell_start[cell_of[i] + 1];
  }
  std::partial_sum(p.cell_start.begin(), p.cell_start.end(), p.cell_start.begin());
  p.cell_items.resize(n);
  std::vector<uint32_t> fill(p.cell_start.begin(), p.cell_start.end() - 1);
  for (size_t i = 0; i < n; ++i) p.cell_items[fill[cell_of[i]]++] = static_cast<uint32_t>(i);
  return p;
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
