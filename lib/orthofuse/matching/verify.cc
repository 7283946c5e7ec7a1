#include "orthofuse/matching/verify.h"

#include <cmath>
#include <random>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace matching {
namespace {

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// Sampson distances (normalized units) of the correspondences for E = [t]x R.
void SampsonResiduals(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const std::vector<Eigen::Vector3d>& xa,
                      const std::vector<Eigen::Vector3d>& xb, Eigen::VectorXd* r) {
  const Eigen::Matrix3d E = Skew(t) * R;
  r->resize(static_cast<Eigen::Index>(xa.size()));
  for (size_t i = 0; i < xa.size(); ++i) {
    const Eigen::Vector3d ea = E * xa[i], eb = E.transpose() * xb[i];
    const double d = ea.x() * ea.x() + ea.y() * ea.y() + eb.x() * eb.x() + eb.y() * eb.y();
    (*r)[static_cast<Eigen::Index>(i)] = xb[i].dot(ea) / std::sqrt(std::max(d, 1e-30));
  }
}

// Levenberg-Marquardt on the Sampson distances of the inliers over the 5
// degrees of freedom of a relative pose: R <- Exp(w) R, t <- normalize(t +
// B beta) with B a basis of the tangent plane of the unit sphere at t. The
// five-point RANSAC model comes from 5 points; this uses all inliers.
void RefinePose(const std::vector<Eigen::Vector3d>& xa, const std::vector<Eigen::Vector3d>& xb, Eigen::Matrix3d* R,
                Eigen::Vector3d* t) {
  if (xa.size() < 6) return;
  auto apply = [&](const Eigen::Matrix<double, 5, 1>& d, Eigen::Matrix3d* R2, Eigen::Vector3d* t2) {
    Eigen::Vector3d b1 = t->unitOrthogonal();
    const Eigen::Vector3d b2 = t->cross(b1);
    const Eigen::Vector3d w = d.head<3>();
    const double angle = w.norm();
    *R2 = (angle > 0 ? Eigen::AngleAxisd(angle, w / angle).toRotationMatrix() : Eigen::Matrix3d::Identity()) * *R;
    *t2 = (*t + d[3] * b1 + d[4] * b2).normalized();
  };
  Eigen::VectorXd r, r2;
  SampsonResiduals(*R, *t, xa, xb, &r);
  double cost = r.squaredNorm(), lambda = 1e-3;
  const double h = 1e-7;
  for (int it = 0; it < 10; ++it) {
    Eigen::MatrixXd J(r.size(), 5);
    for (int k = 0; k < 5; ++k) {
      Eigen::Matrix<double, 5, 1> d = Eigen::Matrix<double, 5, 1>::Zero();
      d[k] = h;
      Eigen::Matrix3d Rk;
      Eigen::Vector3d tk;
      apply(d, &Rk, &tk);
      SampsonResiduals(Rk, tk, xa, xb, &r2);
      J.col(k) = (r2 - r) / h;
    }
    const Eigen::Matrix<double, 5, 5> JtJ = J.transpose() * J;
    const Eigen::Matrix<double, 5, 1> g = J.transpose() * r;
    bool improved = false;
    for (int tries = 0; tries < 5 && !improved; ++tries) {
      Eigen::Matrix<double, 5, 5> A = JtJ;
      A.diagonal() *= 1.0 + lambda;
      const Eigen::Matrix<double, 5, 1> d = -A.ldlt().solve(g);
      if (!d.allFinite()) return;
      Eigen::Matrix3d Rn;
      Eigen::Vector3d tn;
      apply(d, &Rn, &tn);
      SampsonResiduals(Rn, tn, xa, xb, &r2);
      const double c = r2.squaredNorm();
      if (c < cost) {
        *R = Rn;
        *t = tn;
        r = r2;
        improved = cost - c > 1e-12 * cost;
        cost = c;
        lambda *= 0.3;
        if (!improved) return;  // converged
      } else {
        lambda *= 10;
      }
    }
    if (!improved) return;
  }
}

}  // namespace

std::string VerifyOptions::Validate() const {
  std::ostringstream e;
  if (!std::isfinite(max_error_px) || max_error_px <= 0) e << "max_error_px must be > 0 px (got " << max_error_px << ")";
  else if (!(confidence > 0 && confidence < 1)) e << "confidence must be in (0, 1) (got " << confidence << ")";
  else if (max_iterations < 1) e << "max_iterations must be >= 1 (got " << max_iterations << ")";
  else if (min_inliers < 5) e << "min_inliers must be >= 5 (got " << min_inliers << ")";
  else if (!(prior_accept_ratio >= 0 && prior_accept_ratio <= 1)) {
    e << "prior_accept_ratio must be in [0, 1] (got " << prior_accept_ratio << ")";
  }
  return e.str();
}

uint64_t PairSeed(uint64_t seed, uint32_t frame_a, uint32_t frame_b) {
  // splitmix64 finaliser over (seed, a, b).
  uint64_t x = seed ^ (static_cast<uint64_t>(frame_a) << 32 | frame_b);
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  x ^= x >> 31;
  x += seed * 0xD6E8FEB86659FD93ull;
  x = (x ^ (x >> 32)) * 0xD6E8FEB86659FD93ull;
  return x ^ (x >> 32);
}

namespace {

// Inliers of (R, t) among all correspondences: Sampson distance <= thr
// (normalized units) and the point in front of both cameras (positive
// depths of the least-squares solution of la R xa - lb xb = -t).
int ClassifyInliers(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const std::vector<Eigen::Vector3d>& xa,
                    const std::vector<Eigen::Vector3d>& xb, double thr, std::vector<uint8_t>* inlier) {
  Eigen::VectorXd r;
  SampsonResiduals(R, t, xa, xb, &r);
  inlier->assign(xa.size(), 0);
  int n = 0;
  for (size_t i = 0; i < xa.size(); ++i) {
    if (!(std::abs(r[static_cast<Eigen::Index>(i)]) <= thr)) continue;
    const Eigen::Vector3d u = R * xa[i], v = xb[i];
    const double uu = u.dot(u), vv = v.dot(v), uv = u.dot(v);
    const double det = uu * vv - uv * uv;
    if (!(det > 1e-18)) continue;  // parallel rays: no depth
    const double tu = -t.dot(u), tv = -t.dot(v);
    const double la = (vv * tu - uv * tv) / det, lb = (uv * tu - uu * tv) / det;
    if (la > 0 && lb > 0) {
      (*inlier)[i] = 1;
      ++n;
    }
  }
  return n;
}

// From a starting pose (the priors' b_from_a), alternate classification at
// a shrinking threshold (4x, 2x, 1x the final one) and refinement on the
// inliers. Returns the final inlier count.
int FitFromStart(const std::vector<Eigen::Vector3d>& xa, const std::vector<Eigen::Vector3d>& xb, double thr,
                 Eigen::Matrix3d* R, Eigen::Vector3d* t, std::vector<uint8_t>* inlier) {
  std::vector<Eigen::Vector3d> ia, ib;
  for (double scale : {4.0, 2.0, 1.0, 1.0}) {
    ClassifyInliers(*R, *t, xa, xb, scale * thr, inlier);
    ia.clear();
    ib.clear();
    for (size_t i = 0; i < xa.size(); ++i) {
      if (!(*inlier)[i]) continue;
      ia.push_back(xa[i]);
      ib.push_back(xb[i]);
    }
    RefinePose(ia, ib, R, t);
  }
  return ClassifyInliers(*R, *t, xa, xb, thr, inlier);
}

}  // namespace

Verification VerifyPair(const std::vector<Eigen::Vector2d>& normalized_a,
                        const std::vector<Eigen::Vector2d>& normalized_b, const std::vector<FeatureMatch>& matches,
                        const CameraModel& camera, const VerifyOptions& options, uint64_t seed,
                        const Rigid3d* b_from_a_prior) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("VerifyOptions: " + problem);
  Verification v;
  v.inlier.assign(matches.size(), 0);
  if (matches.size() < static_cast<size_t>(options.min_inliers)) return v;
  const int n = static_cast<int>(matches.size());
  std::vector<Eigen::Vector3d> xa(n), xb(n);
  for (int i = 0; i < n; ++i) {
    const FeatureMatch& m = matches[i];
    ORTHOFUSE_CHECK(m.a < normalized_a.size() && m.b < normalized_b.size(), "match index out of range");
    xa[i] = Eigen::Vector3d(normalized_a[m.a].x(), normalized_a[m.a].y(), 1.0);
    xb[i] = Eigen::Vector3d(normalized_b[m.b].x(), normalized_b[m.b].y(), 1.0);
  }
  const double thr = options.max_error_px / std::max(camera.fx, camera.fy);  // normalized units

  // 1. From the prior relative pose, if any: accepted as it is when it
  // explains enough of the matches (no RANSAC needed).
  int prior_inliers = -1;
  Eigen::Matrix3d prior_R;
  Eigen::Vector3d prior_t;
  std::vector<uint8_t> prior_mask;
  if (b_from_a_prior && options.use_prior && b_from_a_prior->translation.norm() > 1e-9) {
    prior_R = b_from_a_prior->rotation.toRotationMatrix();
    prior_t = b_from_a_prior->translation.normalized();
    prior_inliers = FitFromStart(xa, xb, thr, &prior_R, &prior_t, &prior_mask);
    if (prior_inliers >= options.min_inliers && prior_inliers >= options.prior_accept_ratio * n) {
      v.inlier = prior_mask;
      v.num_inliers = prior_inliers;
      v.verified = true;
      v.from_prior = true;
      v.b_from_a_rotation = prior_R;
      v.b_from_a_direction = prior_t;
      return v;
    }
  }

  // 2. Five-point RANSAC. Undistorted pixels of an ideal pinhole with the
  // camera's K, so the threshold is in pixels. The correspondences go in a
  // seeded random order: OpenCV's RANSAC draws its samples from a fixed-seed
  // generator, so the order is what makes the result depend on the seed.
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::mt19937_64 rng(seed);
  for (int i = n - 1; i > 0; --i) std::swap(order[i], order[static_cast<int>(rng() % static_cast<uint64_t>(i + 1))]);
  cv::Mat pa(n, 2, CV_64F), pb(n, 2, CV_64F);
  for (int r = 0; r < n; ++r) {
    const Eigen::Vector3d& a = xa[order[r]];
    const Eigen::Vector3d& b = xb[order[r]];
    pa.at<double>(r, 0) = camera.fx * a.x() + camera.cx;
    pa.at<double>(r, 1) = camera.fy * a.y() + camera.cy;
    pb.at<double>(r, 0) = camera.fx * b.x() + camera.cx;
    pb.at<double>(r, 1) = camera.fy * b.y() + camera.cy;
  }
  const cv::Matx33d K(camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
  cv::Mat mask, E;
  bool ransac_ok = true;
  try {
    E = cv::findEssentialMat(pa, pb, K, cv::RANSAC, options.confidence, options.max_error_px, options.max_iterations,
                             mask);
  } catch (const cv::Exception&) {
    ransac_ok = false;  // degenerate input (e.g. all points identical)
  }
  ransac_ok = ransac_ok && E.rows >= 3 && E.cols == 3 && !mask.empty();
  int ransac_inliers = -1;
  Eigen::Matrix3d ransac_R;
  Eigen::Vector3d ransac_t;
  std::vector<uint8_t> ransac_mask;
  if (ransac_ok) {
    // Several solutions may come back stacked; the first is the best scored.
    cv::Mat R, t;
    mask.convertTo(mask, CV_8U);
    cv::recoverPose(E.rowRange(0, 3), pa, pb, K, R, t, mask);
    cv::cv2eigen(R, ransac_R);
    Eigen::Vector3d tt;
    cv::cv2eigen(t, tt);
    ransac_t = tt.normalized();
    std::vector<Eigen::Vector3d> ia, ib;
    for (int r = 0; r < n; ++r) {
      if (!mask.at<uint8_t>(r)) continue;
      ia.push_back(xa[order[r]]);
      ib.push_back(xb[order[r]]);
    }
    RefinePose(ia, ib, &ransac_R, &ransac_t);
    ransac_inliers = ClassifyInliers(ransac_R, ransac_t, xa, xb, thr, &ransac_mask);
  }

  // 3. The better of the two.
  const bool use_prior = prior_inliers > ransac_inliers;
  const int best = use_prior ? prior_inliers : ransac_inliers;
  if (best < options.min_inliers) return v;
  v.inlier = use_prior ? prior_mask : ransac_mask;
  v.num_inliers = best;
  v.verified = true;
  v.from_prior = use_prior;
  v.b_from_a_rotation = use_prior ? prior_R : ransac_R;
  v.b_from_a_direction = use_prior ? prior_t : ransac_t;
  return v;
}

}  // namespace matching
}  // namespace orthofuse
