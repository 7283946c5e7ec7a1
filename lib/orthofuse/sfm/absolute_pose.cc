#include "orthofuse/sfm/absolute_pose.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace sfm {
namespace {

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// Applies the update [omega; dt]: R <- Exp(omega) R, t <- Exp(omega) t + dt
// (a left perturbation of the whole transform).
void ApplyUpdate(const Eigen::Matrix<double, 6, 1>& delta, Rigid3d* cam_from_world) {
  const Eigen::Vector3d omega = delta.head<3>();
  const double angle = omega.norm();
  const Eigen::Quaterniond dq = angle > 1e-15 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, omega / angle))
                                              : Eigen::Quaterniond::Identity();
  cam_from_world->rotation = (dq * cam_from_world->rotation).normalized();
  cam_from_world->translation = dq * cam_from_world->translation + delta.tail<3>();
}

// Accumulates the normal equations of one correspondence: p_c = R X + t,
// r = p_c.xy / p_c.z - x, with d p_c = -[p_c]x omega + dt. False if behind.
bool Accumulate(const Rigid3d& cam_from_world, const Eigen::Vector3d& X, const Eigen::Vector2d& x,
                double weight, Eigen::Matrix<double, 6, 6>* H, Eigen::Matrix<double, 6, 1>* g,
                double* sq_error) {
  const Eigen::Vector3d pc = cam_from_world * X;
  if (pc.z() <= 1e-6) return false;
  const double iz = 1.0 / pc.z();
  const Eigen::Vector2d r(pc.x() * iz - x.x(), pc.y() * iz - x.y());
  Eigen::Matrix<double, 2, 3> dproj;
  dproj << iz, 0, -pc.x() * iz * iz, 0, iz, -pc.y() * iz * iz;
  Eigen::Matrix<double, 3, 6> dpc;
  dpc.leftCols<3>() = -Skew(pc);
  dpc.rightCols<3>().setIdentity();
  const Eigen::Matrix<double, 2, 6> J = dproj * dpc;
  H->noalias() += weight * J.transpose() * J;
  g->noalias() += weight * J.transpose() * r;
  *sq_error = r.squaredNorm();
  return true;
}

double SquaredError(const Rigid3d& cam_from_world, const Eigen::Vector3d& X, const Eigen::Vector2d& x) {
  const Eigen::Vector3d pc = cam_from_world * X;
  if (pc.z() <= 1e-6) return 1e30;
  return (pc.head<2>() / pc.z() - x).squaredNorm();
}

size_t CountInliers(const std::vector<Eigen::Vector2d>& xs, const std::vector<Eigen::Vector3d>& Xs,
                    const Rigid3d& pose, double sq_threshold, std::vector<char>* mask, double* sum_sq) {
  size_t n = 0;
  double s = 0;
  if (mask) mask->assign(xs.size(), 0);
  for (size_t i = 0; i < xs.size(); ++i) {
    const double e = SquaredError(pose, Xs[i], xs[i]);
    if (e < sq_threshold) {
      ++n;
      s += e;
      if (mask) (*mask)[i] = 1;
    }
  }
  if (sum_sq) *sum_sq = s;
  return n;
}

}  // namespace

std::string AbsolutePoseOptions::Validate() const {
  std::ostringstream e;
  if (!(max_error_px > 0))
    e << "max_error_px must be > 0";
  else if (min_num_inliers < 3)
    e << "min_num_inliers must be >= 3";
  else if (!(min_inlier_ratio >= 0 && min_inlier_ratio <= 1))
    e << "min_inlier_ratio must be in [0, 1]";
  else if (min_num_trials < 1)
    e << "min_num_trials must be >= 1";
  else if (max_num_trials < min_num_trials)
    e << "max_num_trials must be >= min_num_trials";
  else if (!(confidence > 0 && confidence < 1))
    e << "confidence must be in (0, 1)";
  else if (gauss_newton_iterations < 1)
    e << "gauss_newton_iterations must be >= 1";
  else if (refine_iterations < 0)
    e << "refine_iterations must be >= 0";
  return e.str();
}

namespace {

// Iteratively reweighted Gauss-Newton on the pose, or (translation_only) on
// its translation with the rotation held.
bool Refine(const std::vector<Eigen::Vector2d>& xs, const std::vector<Eigen::Vector3d>& Xs,
            const std::vector<int>& indices, int iterations, double huber, bool translation_only, Rigid3d* pose) {
  for (int it = 0; it < iterations; ++it) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    for (int i : indices) {
      // Huber weight from the current error.
      const double e = std::sqrt(SquaredError(*pose, Xs[i], xs[i]));
      const double w = e <= huber ? 1.0 : huber / e;
      double sq = 0;
      Accumulate(*pose, Xs[i], xs[i], w, &H, &g, &sq);
    }
    Eigen::Matrix<double, 6, 1> delta = Eigen::Matrix<double, 6, 1>::Zero();
    if (translation_only) {
      const Eigen::Matrix3d Ht = H.bottomRightCorner<3, 3>();
      Eigen::LDLT<Eigen::Matrix3d> ldlt(Ht);
      if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-12 * std::max(1.0, Ht.trace()))) {
        return false;
      }
      delta.tail<3>() = -ldlt.solve(g.tail<3>());
    } else {
      Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
      if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-12 * std::max(1.0, H.trace()))) {
        return false;
      }
      delta = -ldlt.solve(g);
    }
    if (!delta.allFinite()) return false;
    ApplyUpdate(delta, pose);
    if (delta.squaredNorm() < 1e-14) break;  // ~1e-7 rad and m
  }
  return true;
}

}  // namespace

bool RefineAbsolutePose(const std::vector<Eigen::Vector2d>& xs, const std::vector<Eigen::Vector3d>& Xs,
                        const std::vector<int>& indices, int iterations, double huber, Rigid3d* pose) {
  return Refine(xs, Xs, indices, iterations, huber, false, pose);
}

AbsolutePoseResult EstimateAbsolutePosition(const std::vector<Eigen::Vector2d>& xs,
                                            const std::vector<Eigen::Vector3d>& Xs, const Rigid3d& initial,
                                            double focal_px, const AbsolutePoseOptions& options) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("AbsolutePoseOptions: " + problem);
  ORTHOFUSE_CHECK(xs.size() == Xs.size(), "2D and 3D point counts differ");
  ORTHOFUSE_CHECK(focal_px > 0, "bad focal");
  AbsolutePoseResult result;
  result.cam_from_world = initial;
  const size_t n = xs.size();
  if (n < 3 || n < static_cast<size_t>(options.min_num_inliers)) return result;
  const double threshold = options.max_error_px / focal_px;
  const double sq_threshold = threshold * threshold;
  // All correspondences with a Huber loss of 10 thresholds first (the
  // initial pose may be metres off), then twice on the inliers.
  std::vector<int> idx(n);
  for (size_t i = 0; i < n; ++i) idx[i] = static_cast<int>(i);
  Rigid3d pose = initial;
  if (!Refine(xs, Xs, idx, options.refine_iterations, 10 * threshold, true, &pose)) return result;
  std::vector<char> mask;
  for (int round = 0; round < 2; ++round) {
    CountInliers(xs, Xs, pose, sq_threshold, &mask, nullptr);
    idx.clear();
    for (size_t i = 0; i < n; ++i) {
      if (mask[i]) idx.push_back(static_cast<int>(i));
    }
    if (idx.size() < 3) return result;
    if (!Refine(xs, Xs, idx, options.refine_iterations, 0.5 * threshold, true, &pose)) return result;
  }
  double sum = 0;
  result.num_inliers = CountInliers(xs, Xs, pose, sq_threshold, &result.inlier_mask, &sum);
  result.cam_from_world = pose;
  result.inlier_rmse_px = result.num_inliers ? std::sqrt(sum / result.num_inliers) * focal_px : 0.0;
  result.success = result.num_inliers >= static_cast<size_t>(options.min_num_inliers) &&
                   result.num_inliers >= options.min_inlier_ratio * n;
  return result;
}

AbsolutePoseResult EstimateAbsolutePose(const std::vector<Eigen::Vector2d>& xs,
                                        const std::vector<Eigen::Vector3d>& Xs, const Rigid3d& prior,
                                        double focal_px, const AbsolutePoseOptions& options,
                                        std::mt19937_64* rng) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("AbsolutePoseOptions: " + problem);
  ORTHOFUSE_CHECK(xs.size() == Xs.size(), "2D and 3D point counts differ");
  ORTHOFUSE_CHECK(focal_px > 0 && rng != nullptr, "bad focal or rng");
  AbsolutePoseResult result;
  result.cam_from_world = prior;
  const size_t n = xs.size();
  if (n < 3 || n < static_cast<size_t>(options.min_num_inliers)) return result;
  const double threshold = options.max_error_px / focal_px;
  const double sq_threshold = threshold * threshold;
  // Minimal samples whose image points are closer than this are degenerate.
  const double min_separation = 20.0 / focal_px;

  Rigid3d best = prior;
  size_t best_inliers = CountInliers(xs, Xs, prior, sq_threshold, nullptr, nullptr);
  double best_sum = 0;
  int max_trials = options.max_num_trials;
  int trial = 0;
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  for (; trial < max_trials; ++trial) {
    size_t s[3];
    s[0] = pick(*rng);
    do s[1] = pick(*rng);
    while (s[1] == s[0]);
    do s[2] = pick(*rng);
    while (s[2] == s[0] || s[2] == s[1]);
    if ((xs[s[0]] - xs[s[1]]).norm() < min_separation || (xs[s[0]] - xs[s[2]]).norm() < min_separation ||
        (xs[s[1]] - xs[s[2]]).norm() < min_separation) {
      continue;
    }
    Rigid3d pose = prior;
    bool ok = true;
    for (int it = 0; it < options.gauss_newton_iterations && ok; ++it) {
      Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
      double sq = 0;
      for (size_t k = 0; k < 3 && ok; ++k) ok = Accumulate(pose, Xs[s[k]], xs[s[k]], 1.0, &H, &g, &sq);
      if (!ok) break;
      // 6 equations, 6 unknowns: a tiny damping keeps near-degenerate
      // samples from exploding (they then fail the residual check below).
      H.diagonal().array() += 1e-12 * std::max(1.0, H.diagonal().maxCoeff());
      const Eigen::Matrix<double, 6, 1> delta = -H.ldlt().solve(g);
      if (!delta.allFinite())
        ok = false;
      else
        ApplyUpdate(delta, &pose);
    }
    if (!ok) continue;
    // The sample itself must be fitted.
    bool fitted = true;
    for (size_t k = 0; k < 3; ++k)
      fitted = fitted && SquaredError(pose, Xs[s[k]], xs[s[k]]) < 0.01 * sq_threshold;
    if (!fitted) continue;
    double sum = 0;
    const size_t inliers = CountInliers(xs, Xs, pose, sq_threshold, nullptr, &sum);
    if (inliers > best_inliers || (inliers == best_inliers && sum < best_sum)) {
      best_inliers = inliers;
      best_sum = sum;
      best = pose;
      // Adaptive stopping: P(all-inlier sample) = w^3.
      const double w = static_cast<double>(inliers) / n;
      const double p_good = w * w * w;
      if (p_good >= 1.0 - 1e-12) {
        max_trials = std::min(max_trials, options.min_num_trials);
      } else if (p_good > 0) {
        const double needed = std::log(1.0 - options.confidence) / std::log(1.0 - p_good);
        max_trials = std::min(options.max_num_trials,
                              std::max(options.min_num_trials, static_cast<int>(std::ceil(needed))));
      }
    }
  }
  result.num_trials = trial;

  // Local optimisation: refine on the inliers, recompute, refine again.
  std::vector<char> mask;
  for (int round = 0; round < 2; ++round) {
    CountInliers(xs, Xs, best, sq_threshold, &mask, nullptr);
    std::vector<int> idx;
    for (size_t i = 0; i < n; ++i) {
      if (mask[i]) idx.push_back(static_cast<int>(i));
    }
    if (idx.size() < 3) break;
    Rigid3d refined = best;
    if (!RefineAbsolutePose(xs, Xs, idx, options.refine_iterations, 0.5 * threshold, &refined)) break;
    if (CountInliers(xs, Xs, refined, sq_threshold, nullptr, nullptr) + 2 < idx.size()) break;  // diverged
    best = refined;
  }
  double sum = 0;
  result.num_inliers = CountInliers(xs, Xs, best, sq_threshold, &result.inlier_mask, &sum);
  result.cam_from_world = best;
  result.inlier_rmse_px = result.num_inliers ? std::sqrt(sum / result.num_inliers) * focal_px : 0.0;
  result.success = result.num_inliers >= static_cast<size_t>(options.min_num_inliers) &&
                   result.num_inliers >= options.min_inlier_ratio * n;
  return result;
}

}  // namespace sfm
}  // namespace orthofuse
