// Geometric verification of putative matches: an essential matrix (relative
// pose) on the undistorted keypoints (calibrated camera), seeded. An essential
// matrix rather than a fundamental matrix because survey scenes are close to
// planar, where F is degenerate and E is not (calibrated case).
//
// 1. With a prior relative pose (from the priors of the two frames), the
//    model is first grown from it: alternately classify the matches (Sampson
//    distance at 4x, 2x, 1x the threshold, cheirality) and refine the pose on
//    the inliers (Levenberg-Marquardt on their Sampson distances, 5 dof).
//    If it keeps prior_accept_ratio of the matches it is the answer. Near-
//    planar nadir pairs are where five-point RANSAC is least reliable (five
//    nearly coplanar points constrain E poorly) and where priors are good.
// 2. Otherwise OpenCV's RANSAC (Fischler & Bolles 1981) with the five-point
//    minimal solver (Nister, PAMI 2004) and cv::recoverPose's cheirality
//    check, then the same refinement; the model with more inliers wins.
//    OpenCV's RANSAC draws samples from a fixed-seed generator, so the seed
//    acts through a seeded permutation of the correspondences. (OpenCV 4.6's
//    USAC, which takes a seed, was rejected: with the same pixel threshold it
//    keeps ~72 % of the true inliers of a nadir pair against RANSAC's ~97 %.)
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/matching/types.h"
#include "orthofuse/sensor/camera.h"

namespace orthofuse {
namespace matching {

struct VerifyOptions {
  double max_error_px = 1.5;   // RANSAC inlier threshold on the undistorted image, px (> 0)
  double confidence = 0.999;   // RANSAC stopping confidence, (0, 1)
  int max_iterations = 2000;   // RANSAC iterations cap (>= 1)
  int min_inliers = 15;        // fewer verified inliers = pair not verified (>= 5)
  // Start from the priors' relative pose (when the caller gives one): it is
  // refined on the matches it explains (threshold 4x, 2x, 1x max_error_px)
  // and accepted without RANSAC when it keeps at least prior_accept_ratio of
  // them; otherwise RANSAC runs and the model with more inliers wins.
  bool use_prior = true;
  double prior_accept_ratio = 0.5;  // fraction of the putative matches, [0, 1]

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct Verification {
  bool verified = false;
  std::vector<uint8_t> inlier;  // parallel to the putative matches
  int num_inliers = 0;
  Eigen::Matrix3d b_from_a_rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b_from_a_direction = Eigen::Vector3d::Zero();  // unit translation
  bool from_prior = false;      // the model grew from the prior pose (else from RANSAC)
};

// Deterministic 64-bit seed of the pair (a, b) under a run seed.
uint64_t PairSeed(uint64_t seed, uint32_t frame_a, uint32_t frame_b);

// Verifies matches between keypoints whose undistorted normalized coordinates
// are normalized_a / normalized_b (PreparedFrame::normalized). An inlier has
// a Sampson distance <= max_error_px and lies in front of both cameras.
// b_from_a_prior (may be null): the relative pose from the priors,
// cam_b_from_world * world_from_cam_a. Throws OptionsError on bad options.
// Same inputs + seed = same output.
Verification VerifyPair(const std::vector<Eigen::Vector2d>& normalized_a,
                        const std::vector<Eigen::Vector2d>& normalized_b, const std::vector<FeatureMatch>& matches,
                        const CameraModel& camera, const VerifyOptions& options, uint64_t seed,
                        const Rigid3d* b_from_a_prior = nullptr);

}  // namespace matching
}  // namespace orthofuse
