#include "orthofuse/matching/verify.h"

#include <cmath>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace matching {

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
  // threshold is in pixels.
  const int n = static_cast<int>(matches.size());
  cv::Mat pa(n, 2, CV_64F), pb(n, 2, CV_64F);
  for (int i = 0; i < n; ++i) {
    const FeatureMatch& m = matches[i];
    ORTHOFUSE_CHECK(m.a < normalized_a.size() && m.b < normalized_b.size(), "match index out of range");
    const Eigen::Vector2d& a = normalized_a[m.a];
    const Eigen::Vector2d& b = normalized_b[m.b];
    pa.at<double>(i, 0) = camera.fx * a.x() + camera.cx;
    pa.at<double>(i, 1) = camera.fy * a.y() + camera.cy;
    pb.at<double>(i, 0) = camera.fx * b.x() + camera.cx;
    pb.at<double>(i, 1) = camera.fy * b.y() + camera.cy;
  }
  const cv::Matx33d K(camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);

  cv::UsacParams params;
  params.confidence = options.confidence;
  params.isParallel = false;
  params.maxIterations = options.max_iterations;
  params.threshold = options.max_error_px;
  params.sampler = cv::SAMPLING_UNIFORM;
  params.score = cv::SCORE_METHOD_MSAC;
  params.loMethod = cv::LOCAL_OPTIM_INNER_LO;
  params.randomGeneratorState = static_cast<int>(seed & 0x7FFFFFFF);
  cv::Mat mask;
  cv::Mat E;
  try {
    E = cv::findEssentialMat(pa, pb, K, K, cv::noArray(), cv::noArray(), mask, params);
  } catch (const cv::Exception&) {
    return v;  // degenerate input (e.g. all points identical): not verified
  }
  if (E.rows != 3 || E.cols != 3 || mask.empty()) return v;
  cv::Mat R, t;
  mask.convertTo(mask, CV_8U);
  const int good = cv::recoverPose(E, pa, pb, K, R, t, mask);
  if (good < options.min_inliers) return v;
  for (int i = 0; i < n; ++i) v.inlier[i] = mask.at<uint8_t>(i) ? 1 : 0;
  v.num_inliers = good;
  v.verified = true;
  cv::cv2eigen(R, v.b_from_a_rotation);
  Eigen::Vector3d tt;
  cv::cv2eigen(t, tt);
  v.b_from_a_direction = tt.normalized();
  return v;
}

}  // namespace matching
}  // namespace orthofuse
