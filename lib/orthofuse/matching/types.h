// Plain match data: the output of matching and the input of SfM.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace orthofuse {
namespace matching {

// Keypoint index a in frame_a matches keypoint index b in frame_b.
struct FeatureMatch {
  uint32_t a = 0;
  uint32_t b = 0;
  float distance = 0;  // descriptor distance (L2 for float, Hamming for binary)
};

// The matches of one image pair. `matches` holds the geometrically verified
// inliers only (what SfM consumes); counts describe the funnel.
struct PairMatches {
  uint32_t frame_a = 0;   // index into the flight's frames, frame_a < frame_b
  uint32_t frame_b = 0;
  std::vector<FeatureMatch> matches;   // verified inliers
  uint32_t num_candidates = 0;         // A keypoints predicted inside B (guided) or all (unguided)
  uint32_t num_putative = 0;           // after ratio test / mutual check / homogenisation
  bool verified = false;               // RANSAC found a model with enough inliers
  // Relative pose from verification (b_from_a up to scale), if verified.
  Eigen::Matrix3d b_from_a_rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b_from_a_direction = Eigen::Vector3d::Zero();  // unit translation
  double match_seconds = 0;            // time spent matching this pair
  double verify_seconds = 0;           // time spent in RANSAC
};

}  // namespace matching
}  // namespace orthofuse
