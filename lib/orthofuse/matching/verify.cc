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

Verification VerifyPair(const std::vector<Eigen::Vector2d>& normalized_a,
                        const std::vector<Eigen::Vector2d>& normalized_b, const std::vector<FeatureMatch>& matches,
                        const CameraModel& camera, const VerifyOptions& options, uint64_t seed) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("VerifyOptions: " + problem);
  Verification v;
  v.inlier.assign(matches.size(), 0);
  if (matches.size() < static_cast<size_t>(options.min_inliers)) return v;

  // Undistorted pixels of an ideal pinhole with the camera's K, so the
  // threshold is in pixels. The correspondences go in a seeded random order:
  // OpenCV's RANSAC draws its samples from a fixed-seed generator, so the
  // order is what makes the result depend on (and only on) the seed.
  const int n = static_cast<int>(matches.size());
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::mt19937_64 rng(seed);
  for (int i = n - 1; i > 0; --i) std::swap(order[i], order[static_cast<int>(rng() % static_cast<uint64_t>(i + 1))]);
  cv::Mat pa(n, 2, CV_64F), pb(n, 2, CV_64F);
  for (int r = 0; r < n; ++r) {
    const FeatureMatch& m = matches[order[r]];
    ORTHOFUSE_CHECK(m.a < normalized_a.size() && m.b < normalized_b.size(), "match index out of range");
    const Eigen::Vector2d& a = normalized_a[m.a];
    const Eigen::Vector2d& b = normalized_b[m.b];
    pa.at<double>(r, 0) = camera.fx * a.x() + camera.cx;
    pa.at<double>(r, 1) = camera.fy * a.y() + camera.cy;
    pb.at<double>(r, 0) = camera.fx * b.x() + camera.cx;
    pb.at<double>(r, 1) = camera.fy * b.y() + camera.cy;
  }
  const cv::Matx33d K(camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
  cv::Mat mask, E;
  try {
    E = cv::findEssentialMat(pa, pb, K, cv::RANSAC, options.confidence, options.max_error_px, options.max_iterations,
                             mask);
  } catch (const cv::Exception&) {
    return v;  // degenerate input (e.g. all points identical): not verified
  }
  if (E.rows < 3 || E.cols != 3 || mask.empty()) return v;
  // Several solutions may come back stacked; the first is the best scored.
  cv::Mat R, t;
  mask.convertTo(mask, CV_8U);
  const int good = cv::recoverPose(E.rowRange(0, 3), pa, pb, K, R, t, mask);
  if (good < options.min_inliers) return v;
  for (int r = 0; r < n; ++r) v.inlier[order[r]] = mask.at<uint8_t>(r) ? 1 : 0;
  int kept = 0;
  for (uint8_t in : v.inlier) kept += in;
  v.num_inliers = kept;
  v.verified = true;
  cv::cv2eigen(R, v.b_from_a_rotation);
  Eigen::Vector3d tt;
  cv::cv2eigen(t, tt);
  v.b_from_a_direction = tt.normalized();
  std::vector<Eigen::Vector3d> xa, xb;
  xa.reserve(kept);
  xb.reserve(kept);
  for (size_t i = 0; i < matches.size(); ++i) {
    if (!v.inlier[i]) continue;
    const Eigen::Vector2d& a = normalized_a[matches[i].a];
    const Eigen::Vector2d& b = normalized_b[matches[i].b];
    xa.emplace_back(a.x(), a.y(), 1.0);
    xb.emplace_back(b.x(), b.y(), 1.0);
  }
  RefinePose(xa, xb, &v.b_from_a_rotation, &v.b_from_a_direction);
  return v;
}

}  // namespace matching
}  // namespace orthofuse
