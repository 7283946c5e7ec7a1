// Bundle adjustment with sensor priors, on Ceres (Triggs et al., "Bundle
// Adjustment - A Modern Synthesis", 2000; Schur-complement solvers as in
// Agarwal et al., "Bundle Adjustment in the Large", ECCV 2010).
//
// Cost (each term whitened, see cost_functions.h):
//   sum over observations    rho_px(|pi(K, cam_from_world * X) - x|^2 / sigma_px^2)
// + sum over images          |U_gnss (world_from_body * lever_arm - p_antenna)|^2
// + sum over images in gaps  |U_fused (c - c_fused)|^2 (camera centre c, no GNSS prior)
// + sum over images          |U_att Log(R_wc * R_wc_prior')|^2
// + sum over weak points     rho_t((z - h_terrain(x, y))^2 / sigma_t^2)
// The configuration says what is variable; the gauge (7 dof of a similarity)
// is fixed by the georeferenced priors in a global BA: no image is frozen,
// and the model is first moved onto the priors by that similarity
// (AlignModelToPriors, options.gauge).
// A local BA over a window may also hold the images outside it constant.
//
//   sfm::BundleAdjustmentConfig config;
//   for (image_t id : rec.RegisteredImageIds()) config.AddImage(id);
//   sfm::BundleAdjustmentSummary s = sfm::BundleAdjust(config, {}, terrain, &rec);
#pragma once

#include <set>
#include <string>
#include <unordered_set>
#include <vector>

#include "orthofuse/sfm/bundle_adjustment_ceres.h"
#include "orthofuse/sfm/reconstruction.h"
#include "orthofuse/sfm/terrain_prior.h"

namespace orthofuse {
namespace sfm {

// Which intrinsics are refined (self-calibration); all constant by default.
struct IntrinsicsRefinement {
  bool focal_length = false;     // fx (and fy with it)
  bool separate_focal = false;   // also the ratio fy / fx (else kept)
  bool principal_point = false;  // cx, cy
  bool distortion = false;       // k1, k2, p1, p2
  bool Any() const { return focal_length || separate_focal || principal_point || distortion; }
};

// What is adjusted. Images added are variable unless set constant; the points
// they observe are variable unless set constant. With
// include_outside_observations, those points' observations in registered
// images that are not in the configuration also enter, with the poses of
// those images held constant (a local BA window).
class BundleAdjustmentConfig {
 public:
  void AddImage(image_t image_id) { images_.insert(image_id); }
  void SetConstantPose(image_t image_id) { constant_poses_.insert(image_id); }
  void SetConstantPoint(point3D_t point3D_id) { constant_points_.insert(point3D_id); }
  bool HasImage(image_t image_id) const { return images_.count(image_id) != 0; }
  bool IsConstantPose(image_t image_id) const { return constant_poses_.count(image_id) != 0; }
  bool IsConstantPoint(point3D_t point3D_id) const { return constant_points_.count(point3D_id) != 0; }
  bool HasConstantPoints() const { return !constant_points_.empty(); }
  // Only these points (and their observations) enter the problem; by
  // default every point the images observe. See SelectPointsForBundleAdjustment.
  void RestrictToPoints(const std::vector<point3D_t>& point3D_ids) {
    restricted_ = true;
    points_.clear();
    points_.insert(point3D_ids.begin(), point3D_ids.end());
  }
  bool IsPointIncluded(point3D_t point3D_id) const { return !restricted_ || points_.count(point3D_id) != 0; }

  const std::set<image_t>& images() const { return images_; }
  const std::set<image_t>& constant_poses() const { return constant_poses_; }

  bool include_outside_observations = false;
  IntrinsicsRefinement intrinsics;

  // Empty if usable with `rec`, else the problem: unknown or unregistered
  // images, a constant pose that is not an added image.
  std::string Validate(const Reconstruction& rec) const;

 private:
  std::set<image_t> images_;
  std::set<image_t> constant_poses_;
  std::unordered_set<point3D_t> constant_points_;
  bool restricted_ = false;
  std::unordered_set<point3D_t> points_;
};

enum class LossKind { kTrivial, kHuber, kCauchy, kSoftL1 };
const char* LossKindName(LossKind kind);

struct BundleAdjustmentOptions {
  struct Reprojection {
    double keypoint_sigma_px = 1.0;  // 1-sigma of a keypoint, px, > 0
    LossKind loss = LossKind::kHuber;
    double loss_scale_px = 2.0;  // robust loss scale, px, > 0
  } reprojection;

  struct Gnss {
    bool enabled = true;  // GNSS antenna position priors
    // x the prior's sigma, > 0. GNSS errors are correlated over tens of
    // seconds (many frames) but enter as independent per frame; inflating
    // them keeps the block from bending to follow their slow wander
    // (simulated RTK road flights: 0.039 -> 0.031 deg rotation RMSE at 2).
    double sigma_scale = 2.0;
    // Images without a GNSS prior (in a GNSS gap) get the fused camera
    // position instead (ImagePrior::world_from_cam, which the EKF + smoother
    // bridge across the gap with the IMU), weighted by the position block of
    // ImagePrior::covariance x gap_sigma_scale^2. Without it only the
    // images, which cannot tell a small shift from a small tilt, place those
    // frames (simulated 24-frame road flight, 2 s gap: 7 cm errors).
    bool fused_position_in_gaps = true;
    double gap_sigma_scale = 1.0;  // > 0
  } gnss;

  struct Attitude {
    bool enabled = true;  // fused attitude priors
    // Sigma = sigma_scale^2 Sigma_ekf + min_sigma^2 I. The EKF's per-frame
    // attitude sigma matches its true error
    // (FuseFlightTest.AttitudeSigmaIsCalibrated), but the errors are
    // correlated over many frames (a slowly varying accelerometer bias tilts
    // a whole strip), which independent priors would over-count. Measured on
    // the simulated road flights: 1 fails the self-calibration test (the BA
    // follows the biased tilt: 0.054 deg), 2 passes every test and gives
    // 0.022 deg on the 84-frame 1080p flight with real matches (sfm_bench).
    // (It was 3 while the fusion reported a tilt sigma twice its error.)
    double sigma_scale = 2.0;     // > 0
    double min_sigma_deg = 0.02;  // deg, >= 0
  } attitude;

  struct Terrain {
    bool enabled = true;    // height-above-terrain residuals (needs a terrain)
    double sigma_m = 0.15;  // 1-sigma of the DTM height, m, > 0
    // Only points whose largest triangulation angle (between any two of their
    // rays) is below this get the residual: the terrain constrains the points
    // that the images constrain weakly. 180 applies it to every point.
    double max_triangulation_angle_deg = 6.0;  // deg, (0, 180]
    LossKind loss = LossKind::kCauchy;         // non-ground points (trees, roofs) are outliers
    double loss_scale_sigmas = 2.0;            // robust scale in units of sigma_m, > 0
    double gradient_step_m = 1.0;              // central-difference step of the linearisation, m, > 0
  } terrain;

  struct Gauge {
    // A BA whose gauge the priors alone fix (every registered image in it,
    // none held constant, no constant point: the global BA) first moves the
    // whole model by the similarity (rotation, translation, scale) that
    // minimises its prior terms (GNSS, gap positions, attitude, terrain;
    // AlignModelToPriors). The reprojection terms do not change under a
    // similarity, but Levenberg-Marquardt, which moves every pose and point
    // separately, follows a rotation of a model hundreds of metres wide only
    // in small steps: on seneca_subset (plain GPS, 5 m vertical) the global
    // BA ended its 10 iterations with the block still tilted by 7 deg, the
    // camera heights 8.0 m RMS off the GPS (50 iterations: 3.6 m, still
    // moving). Off: the BA starts from the model as it is.
    bool align_to_priors = true;
  } gauge;

  CeresSolverOptions solver;

  std::string Validate() const;
};

// The similarity AlignModelToPriors applied: new = scale * R (old - centre)
// + centre + translation, centre = the mean registered camera centre.
struct PriorAlignment {
  bool applied = false;  // false: too few priors, or the solve failed
  double rotation_deg = 0;
  double translation_m = 0;  // |translation|
  double scale = 1;
  double initial_cost = 0, final_cost = 0;  // 0.5 sum |r|^2 of the prior terms
};

struct BundleAdjustmentSummary {
  bool usable = false;      // Ceres returned a usable solution
  bool converged = false;   // Ceres stopped on a tolerance or stop_relative_decrease (not on max_num_iterations)
  std::string termination;  // Ceres' message
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;  // 0.5 sum |r|^2 with robust losses
  double seconds = 0;
  // Where `seconds` went: the gauge alignment, building the problem (and the
  // prior / terrain terms), Ceres' preprocessing (ordering, Schur structure),
  // its residual + Jacobian evaluations, its linear solves, and the residual
  // statistics after the solve.
  double alignment_seconds = 0, setup_seconds = 0, preprocessor_seconds = 0, evaluation_seconds = 0,
         linear_solver_seconds = 0, statistics_seconds = 0;
  std::string linear_solver;  // the one used
  // The Schur eliminator Ceres ran, "rows,point,camera" block sizes (e.g.
  // "2,3,6": the fixed-size kernels; "d,d,d": the dynamic-size fallback);
  // empty for non-Schur solvers or an empty problem.
  std::string schur_structure;
  std::string gauge;          // "priors" or "constant poses"

  size_t num_variable_images = 0;
  size_t num_constant_images = 0;  // in the config, or outside observations
  size_t num_variable_points = 0;
  size_t num_constant_points = 0;
  size_t num_reprojection_residuals = 0;
  size_t num_skipped_observations = 0;  // point behind the camera at setup
  size_t num_gnss_priors = 0;
  size_t num_gap_position_priors = 0;  // fused camera positions of images in a GNSS gap
  size_t num_attitude_priors = 0;
  size_t num_terrain_residuals = 0;
  bool intrinsics_refined = false;
  PriorAlignment gauge_alignment;  // options.gauge.align_to_priors, before the solve

  // After the solve, over the terms in the problem.
  double reprojection_rmse_px = 0;
  double gnss_residual_rms_m = 0;        // |predicted - measured antenna|
  double attitude_residual_rms_deg = 0;  // angle between estimate and prior
  double terrain_residual_rms_m = 0;     // |z - h(x, y)|

  std::string Summary() const;  // one line
};

// Adjusts `rec` in place. `terrain` may be empty (no terrain residuals).
// Throws OptionsError if options.Validate() or config.Validate(*rec) fail, or
// if the gauge would be free: no constant pose and fewer than two GNSS
// priors (with attitude priors) or three (without) on variable images.
BundleAdjustmentSummary BundleAdjust(const BundleAdjustmentConfig& config,
                                     const BundleAdjustmentOptions& options, const TerrainHeightFn& terrain,
                                     Reconstruction* rec);

// Moves every registered image and every point of `rec` by the similarity
// that minimises the prior terms of a BA over all registered images with
// `options` (GNSS antenna, gap position and attitude priors; the terrain
// residuals of the points that would get one), solved by Ceres over the 7
// parameters. Reprojection errors are unchanged: the similarity moves the
// gauge, not the shape. Not applied (applied = false) when the priors do
// not fix a similarity (fewer than 3 images with a position prior, or 2
// without any attitude prior) or the solve fails.
PriorAlignment AlignModelToPriors(const BundleAdjustmentOptions& options, const TerrainHeightFn& terrain,
                                  Reconstruction* rec);

// A subset of the points seen by `images` that gives each image at least
// min_observations_per_image observations where it has them: images are
// visited in order and take their points by decreasing track length (the
// most constraining first). The poses of a BA on the subset are as good as
// on all points for a fraction of the cost (the structure has ~3 orders of
// magnitude more unknowns than the poses); RefinePoints then moves the
// remaining points to the adjusted poses.
std::vector<point3D_t> SelectPointsForBundleAdjustment(const Reconstruction& rec,
                                                       const std::vector<image_t>& images,
                                                       int min_observations_per_image);

// Structure-only adjustment: each point separately, poses and intrinsics
// fixed, by iteratively reweighted Gauss-Newton on its reprojection errors
// (the loss of options.reprojection) plus, for weak points, the terrain
// residual of options.terrain. Points are independent, so this runs on up
// to num_threads threads (one per 8192 points: fewer is not worth a thread).
// Returns the number of points refined.
size_t RefinePoints(const std::vector<point3D_t>& point3D_ids, const BundleAdjustmentOptions& options,
                    const TerrainHeightFn& terrain, int iterations, int num_threads, Reconstruction* rec);

// Largest angle between the rays from the projection centres of the
// registered images of `point`'s track to the point, degrees.
double MaxTriangulationAngleDeg(const Reconstruction& rec, const Point3D& point);

}  // namespace sfm
}  // namespace orthofuse
