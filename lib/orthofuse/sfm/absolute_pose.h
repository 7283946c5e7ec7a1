// Absolute pose (PnP) by RANSAC with a prior-initialised minimal solver.
//
// Our frames come with a fused GNSS/IMU pose that is within metres and a
// fraction of a degree of the truth, so the minimal problem does not need the
// closed-form P3P and its up-to-four roots: every hypothesis is the
// Gauss-Newton solution of the 3-point problem (6 equations, 6 unknowns)
// started from the prior, which converges to the root nearest the prior.
// Hypotheses are scored by the inlier count in the undistorted normalised
// image plane (threshold max_error_px / f), the best one is refined on its
// inliers by iteratively reweighted Gauss-Newton (Huber weights) and the
// inliers recomputed (the local optimisation of LO-RANSAC, Chum, Matas,
// Kittler, DAGM 2003). The number of trials adapts to the inlier ratio
// (Fischler & Bolles, CACM 24(6), 1981).
//
//   std::mt19937_64 rng(seed);
//   sfm::AbsolutePoseResult r = sfm::EstimateAbsolutePose(normalized, points, prior, focal_px, {}, &rng);
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "orthofuse/geometry/rigid3.h"

namespace orthofuse {
namespace sfm {

struct AbsolutePoseOptions {
  double max_error_px = 3.0;        // inlier threshold on the reprojection error, px, > 0
  int min_num_inliers = 12;         // success needs at least this many inliers, >= 3
  double min_inlier_ratio = 0.2;    // ... and this fraction of the correspondences, [0, 1]
  int min_num_trials = 10;          // RANSAC trials, >= 1
  int max_num_trials = 300;         // >= min_num_trials
  double confidence = 0.9999;       // of having drawn one all-inlier sample, (0, 1)
  int gauss_newton_iterations = 8;  // per hypothesis, >= 1
  int refine_iterations = 10;       // final IRLS Gauss-Newton iterations, >= 0

  std::string Validate() const;
};

struct AbsolutePoseResult {
  bool success = false;
  Rigid3d cam_from_world;         // the estimate (the prior when !success)
  std::vector<char> inlier_mask;  // per correspondence
  size_t num_inliers = 0;
  int num_trials = 0;
  double inlier_rmse_px = 0;  // approx. (normalised error x focal)
};

// points_normalized[i] (undistorted normalised image coordinates, x/z, y/z)
// observes points_in_world[i]. focal_px converts the pixel threshold.
// Throws OptionsError on bad options.
AbsolutePoseResult EstimateAbsolutePose(const std::vector<Eigen::Vector2d>& points_normalized,
                                        const std::vector<Eigen::Vector3d>& points_in_world,
                                        const Rigid3d& cam_from_world_prior, double focal_px,
                                        const AbsolutePoseOptions& options, std::mt19937_64* rng);

// The camera position alone, the rotation held at initial's (the fused
// attitude): robust Gauss-Newton from `initial` on all correspondences, then
// twice on the inliers of max_error_px (no sampling, so no rng). Nadir views
// of flat ground cannot tell a small tilt from a shift (both move the image
// almost uniformly), so with noisy, weakly triangulated points the 6-dof PnP
// can land degrees and metres off; with the attitude known to ~0.1 deg the 3
// unknowns are well determined. Success as for EstimateAbsolutePose (inlier
// count and ratio). Throws OptionsError on bad options.
AbsolutePoseResult EstimateAbsolutePosition(const std::vector<Eigen::Vector2d>& points_normalized,
                                            const std::vector<Eigen::Vector3d>& points_in_world,
                                            const Rigid3d& initial, double focal_px,
                                            const AbsolutePoseOptions& options);

// Gauss-Newton refinement of cam_from_world on the given correspondences
// (normalised coordinates), Huber weights with threshold huber_normalized.
// Returns false if the normal equations become singular.
bool RefineAbsolutePose(const std::vector<Eigen::Vector2d>& points_normalized,
                        const std::vector<Eigen::Vector3d>& points_in_world, const std::vector<int>& indices,
                        int iterations, double huber_normalized, Rigid3d* cam_from_world);

}  // namespace sfm
}  // namespace orthofuse
