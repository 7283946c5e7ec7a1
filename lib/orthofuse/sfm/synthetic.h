// Synthetic keypoints and verified matches for SfM tests, benchmarks and
// `orthofuse sfm --synthetic-observations`, in the spirit of COLMAP's
// scene/synthetic.h: no images are rendered; landmarks
// are scattered on the ground, projected through the true camera poses with
// the camera model, detected with some probability, perturbed by pixel
// noise, and matched between overlapping frames with a fraction of wrong
// matches. The result has exactly the types the real extraction and
// matching produce (feature::FeatureSet, matching::PairMatches).
//
//   sfm::SyntheticObservationOptions opt;  opt.seed = 3;
//   sfm::SyntheticObservations obs =
//       sfm::SynthesizeObservations(sim.flight.cam.model, sim.truth.world_from_cam,
//                                   [&](double x, double y) { return sim.scene->GroundHeight(x, y); }, opt);
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "orthofuse/feature/types.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/matching/types.h"
#include "orthofuse/sensor/camera.h"

namespace orthofuse {
namespace sfm {

struct SyntheticObservationOptions {
  uint64_t seed = 1;
  int features_per_frame = 1000;        // mean keypoints per frame (landmark detections + clutter), >= 10
  double detection_probability = 0.85;  // a visible landmark gives a keypoint in a frame, (0, 1]
  double clutter_fraction = 0.05;       // keypoints of no landmark, [0, 0.9]
  double pixel_noise_px = 0.5;          // 1-sigma per axis, px, >= 0
  double match_recall = 0.9;            // shared detections the matcher finds, (0, 1]
  double outlier_fraction = 0.03;       // wrong matches per pair (of the matches), [0, 0.5]
  int min_pair_matches = 20;            // pairs with fewer true matches are not reported, >= 1
  double margin_px = 2.0;               // detections this close to the border are dropped, px
  // Frames further apart than this (projection centres, horizontally) are
  // not matched; 0 = the ground footprint diagonal.
  double max_pair_distance_m = 0;
  // Pixels of landmark i are unique per frame; the landmark density follows
  // from features_per_frame and the ground footprint of the first frame.

  std::string Validate() const;
};

struct SyntheticObservations {
  std::vector<feature::FeatureSet> features;   // per frame (no descriptors)
  std::vector<matching::PairMatches> matches;  // verified, frame_a < frame_b
  std::vector<Eigen::Vector3d> landmarks;      // world, m
  // Per frame, per keypoint: the landmark index, or -1 for clutter.
  std::vector<std::vector<int32_t>> keypoint_landmark;
  size_t num_outlier_matches = 0;
};

// world_from_cam: the true camera poses; ground_height_m: world z of the
// ground at (x, y). Deterministic for (inputs, options). Throws OptionsError.
SyntheticObservations SynthesizeObservations(const CameraModel& camera,
                                             const std::vector<Rigid3d>& world_from_cam,
                                             const std::function<double(double, double)>& ground_height_m,
                                             const SyntheticObservationOptions& options);

}  // namespace sfm
}  // namespace orthofuse
