// Geometric verification of putative matches: essential-matrix RANSAC on the
// undistorted keypoints (calibrated camera), seeded.
//
// The estimator is OpenCV's USAC (Ivashechkin, Barath & Matas, "USAC: a
// universal framework for robust estimation", 2021) with the five-point
// minimal solver (Nister, PAMI 2004), MSAC scoring and inner local
// optimisation, its random generator seeded per pair (PairSeed), followed by
// the cheirality check of cv::recoverPose, which also gives the relative
// pose b_from_a (rotation, unit translation). An essential matrix is used
// rather than a fundamental matrix because survey scenes are close to planar,
// where F is degenerate and E is not (calibrated case).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "orthofuse/matching/types.h"
#include "orthofuse/sensor/camera.h"

namespace orthofuse {
namespace matching {

struct VerifyOptions {
  double max_error_px = 1.5;   // RANSAC inlier threshold on the undistorted image, px (> 0)
  double confidence = 0.999;   // RANSAC stopping confidence, (0, 1)
  int max_iterations = 2000;   // RANSAC iterations cap (>= 1)
  int min_inliers = 15;        // fewer verified inliers = pair not verified (>= 5)

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct Verification {
  bool verified = false;
  std::vector<uint8_t> inlier;  // parallel to the putative matches
  int num_inliers = 0;
  Eigen::Matrix3d b_from_a_rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b_from_a_direction = Eigen::Vector3d::Zero();  // unit translation
};

// Deterministic 64-bit seed of the pair (a, b) under a run seed.
uint64_t PairSeed(uint64_t seed, uint32_t frame_a, uint32_t frame_b);

// Verifies matches between keypoints whose undistorted normalized coordinates
// are normalized_a / normalized_b (PreparedFrame::normalized). Throws
// OptionsError on bad options. Same inputs + seed = same output.
Verification VerifyPair(const std::vector<Eigen::Vector2d>& normalized_a,
                        const std::vector<Eigen::Vector2d>& normalized_b, const std::vector<FeatureMatch>& matches,
                        const CameraModel& camera, const VerifyOptions& options, uint64_t seed);

}  // namespace matching
}  // namespace orthofuse
