// Sequential incremental SfM for a survey flight with sensor priors.
//
// A general incremental mapper (COLMAP: Schonberger & Frahm, "Structure-
// from-Motion Revisited", CVPR 2016) must choose an initial pair and the
// next best view, and fixes the gauge arbitrarily. Our frames arrive in
// flight order with fused GNSS/IMU poses, so the mapper is much simpler:
//  1. tracks from the verified matches (track_builder.h);
//  2. for each frame in order: start from its fused prior pose (shifted by the
//     model-minus-prior offset of the previous frame); if enough of
//     its keypoints belong to tracks that already have a 3D point, refine
//     the pose by PnP-RANSAC on those 2D-3D matches (absolute_pose.h) and
//     add the inliers to the points; otherwise, if it shares enough tracks
//     with registered frames (the first frames of the flight, or after a
//     gap in the texture), register it at its prior pose ("seeded", refined
//     later by BA); otherwise leave it unregistered at its prior (flagged);
//  3. triangulate the tracks the new frame completes: multi-view DLT +
//     Gauss-Newton (triangulation.h), with a reprojection check (worst
//     observation dropped until all pass) and a triangulation-angle check;
//     a point whose angle is too small for the images (short baseline) is
//     initialised on the terrain along the newest ray (the radar depth) and
//     gets a height-above-terrain residual in BA;
//  4. every local_ba.interval_images registered frames, a local BA over the
//     last local_ba.window_images registered frames (with the priors; the
//     older frames that see most of the same points held constant, at most
//     local_ba.max_constant_images), then outlier observations are removed,
//     so the cost per frame stays flat;
//  5. at the end a global BA of all frames, the gauge fixed by the GNSS and
//     attitude priors (no frozen frame), optionally with self-calibration of
//     the intrinsics, repeated after outlier removal (when it removed more
//     than a small fraction of the observations).
//  Both BAs adjust the poses with a subset of the points that gives every
//  frame observations_per_image observations (SelectPointsForBundleAdjustment:
//  the longest tracks); the other points are then refined with the poses
//  fixed (RefinePoints), which is cheap and exact for them;
//  6. frames left with too few observations are unregistered and keep their
//     prior pose (flagged).
// The result is in the world frame of the priors (ENU at the origin).
//
//   sfm::IncrementalMapperOptions options;          // Validate() == ""
//   sfm::IncrementalMapper mapper(options, terrain);
//   sfm::MapperSummary summary = mapper.Run(pair_matches, &rec);
//   std::cout << summary.Summary();
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "orthofuse/matching/types.h"
#include "orthofuse/sfm/absolute_pose.h"
#include "orthofuse/sfm/bundle_adjustment.h"
#include "orthofuse/sfm/reconstruction.h"
#include "orthofuse/sfm/terrain_prior.h"
#include "orthofuse/sfm/track_builder.h"

namespace orthofuse {
namespace sfm {

struct IncrementalMapperOptions {
  uint64_t seed = 1;    // RANSAC seed (each frame uses seed + image id)
  int num_threads = 2;  // OpenMP and Ceres threads, >= 1

  TrackBuilderOptions tracks;

  struct Registration {
    AbsolutePoseOptions pnp;           // PnP-RANSAC thresholds
    int min_num_correspondences = 20;  // 2D-3D matches needed to try PnP, >= 3
    // The prior is first moved by the offset between the model and the prior
    // of the last frame registered by PnP (the slowly varying GNSS error of
    // single-point fixes). A PnP pose further than
    // max(max_prior_position_deviation_m, max_prior_position_deviation_sigmas
    // x the frame's largest GNSS sigma) from that, or rotated more than
    // max_prior_rotation_deviation_deg, is rejected (a wrong solution).
    double max_prior_position_deviation_m = 5.0;       // m, > 0
    double max_prior_position_deviation_sigmas = 5.0;  // >= 0
    double max_prior_rotation_deviation_deg = 3.0;     // deg, > 0
    // Tracks shared with registered frames needed to register a frame at
    // its prior pose when PnP is not possible or fails (the first frame needs
    // this many tracked keypoints).
    int min_num_seed_tracks = 30;  // >= 1
    // When the 6-dof PnP fails or is rejected, estimate the position alone at
    // the fused attitude (EstimateAbsolutePosition) before falling back to
    // seeding at the prior. Real matches on the simulated road flights: the
    // 6-dof PnP of 4-6 of 24 frames landed 1-16 m / 4-17 deg off the prior.
    bool position_only_fallback = true;
    // For priors too coarse to seed frames at (plain GPS: metres, degrees),
    // predict a frame from the verified two-view relative pose of its pair
    // with the registered frame it shares the most matches with: rotation
    // and baseline direction from the essential matrix (PairMatches::
    // b_from_a_*), baseline length from the prior camera centres. The
    // prediction replaces the shifted prior as PnP start / gate reference and
    // as the seeding pose, so tracks pass the normal triangulation check.
    // A frame that matches no registered frame but has tracked keypoints
    // starts a new chain at its (shifted) prior; the chains meet in the BAs
    // through the GNSS priors. Off: the fused-prior path of flight folders.
    bool relative_pose_seeding = false;
    // Verified matches with a registered frame needed for the prediction.
    int min_relative_pose_matches = 30;  // >= 5
  } registration;

  struct Triangulation {
    double min_angle_deg = 2.0;              // largest ray angle below this = weak, deg, > 0
    double max_reprojection_error_px = 3.0;  // per observation, px, > 0
    int refine_iterations = 3;               // Gauss-Newton steps after the DLT, >= 0
    bool terrain_for_weak_points = true;     // weak points start on the terrain (if one is given)
    double max_terrain_range_m = 2000.0;     // ray length searched for the terrain, m, > 0
  } triangulation;

  struct LocalBa {
    bool enabled = true;
    int interval_images = 8;     // run after this many new registered frames, >= 1
    int window_images = 10;      // variable frames: the last ones registered, >= 1
    // Levenberg-Marquardt iterations (at most: see stop_relative_decrease).
    // On road84 (sfm_bench --flight, real matches) 2 would do: the first lowers a window's cost by ~900, the
    // second by ~0.7, the third by ~0.007 (of ~1000-2000), and 2 and 3 give
    // the same trajectory within 0.01 cm / 0.0001 deg of the truth error.
    // Not on real photos: mirafiori_p4m_rtk's windows (attitude priors ~3 deg
    // off) were still far from their optimum (cost 2992 -> 445 after 2, 323
    // after 3), the next frames' PnP failed more often and one frame ended
    // with 9 points, unregistered (32 / 33 instead of 33 / 33).
    int max_num_iterations = 3;  // >= 1
    // Levenberg-Marquardt's first trust region radius and the early stop
    // (CeresSolverOptions; these override ba.solver's for the local BAs).
    // A window whose second step lowered its cost by less than 1 % stops
    // there: 9 of road84's 10 windows (second step 2e-4..4e-3 of the cost,
    // third ~1e-5), none of mirafiori's (same 33 / 33 and 6379 points as 3
    // steps). The radius stays Ceres' 1e4: at 1e6 mirafiori's first window
    // (cost 2992) had all 3 steps rejected and 31 / 33 frames registered.
    double initial_trust_region_radius = 1e4;  // > 0
    double stop_relative_decrease = 1e-2;      // [0, 1)
    // Points in the BA: enough for this many observations per window frame
    // (0 = all); the others are refined afterwards with the poses fixed.
    int observations_per_image = 300;  // >= 0
    // Older frames observing those points, held constant: the ones sharing
    // the most points, at most this many.
    int max_constant_images = 20;  // >= 0
  } local_ba;

  struct GlobalBa {
    int max_num_iterations = 10;       // per round, >= 1
    // Relative cost change of the next candidate step that ends a round
    // (Ceres' function_tolerance; ba.solver's is for the local BAs).
    double function_tolerance = 1e-6;  // > 0
    // As local_ba's, for the global BA. At Ceres' radius 1e4 the damping
    // diag(J'J) / radius held back the weak directions: road84 took 3 steps
    // and a discarded fourth candidate (cost 7118 -> 6898.4 -> 6895.34 ->
    // 6895.18), and a 24-frame flight with an unmatched frame
    // (IncrementalMapper.UnmatchedFrameKeepsItsPriorAndIsFlagged) crept
    // along one in small steps, so that a looser tolerance stopped early:
    // 3.27 cm at 1e-6, 5.31 cm at 1e-4. From 1e6 two steps reach 6895.18 on
    // road84 (the second lowers the cost by 1.2e-5 of it: the stop keeps it
    // and computes no third), and the 24 frames end at 3.25 cm with a stop
    // of 0, 1e-5, 1e-4 or 1e-3.
    double initial_trust_region_radius = 1e6;  // > 0
    double stop_relative_decrease = 1e-4;      // [0, 1)
    int rounds = 2;                    // BA, remove outliers, BA again..., >= 1
    // Another round only if the outlier removal took more than this fraction
    // of the observations: the robust loss has already bounded the pull of
    // a few, and a round costs as much as the first (road84 warm-started
    // from its own solution: 2 of 82533 removed, a second round of 0.3 s).
    // A round that stopped at max_num_iterations without converging is
    // followed by another whenever the removal took any (as before this
    // option): the photo flights' global BAs are still moving then
    // (mirafiori_p4m_rtk: 10 iterations, then 7 more in the second round).
    double min_removed_fraction_for_next_round = 1e-3;  // [0, 1)
    int observations_per_image = 600;  // as local_ba.observations_per_image, >= 0
    int point_iterations = 4;          // structure-only Gauss-Newton steps of the other points, >= 1
    // Self-calibration (refined only in the global BA, and only when the
    // flight supports it: enough registered frames and points, and for the
    // focal length a terrain: nadir frames at a constant height above ground
    // cannot tell a focal error from a ground-depth error, so with focal
    // refinement every point gets the height-above-terrain residual).
    IntrinsicsRefinement self_calibration;
    int min_images_for_self_calibration = 20;    // >= 1
    int min_points_for_self_calibration = 1000;  // >= 1
  } global_ba;

  struct Filter {
    double max_reprojection_error_px = 3.0;  // observations above are removed after each BA, px, > 0
    int min_image_observations = 20;         // frames with fewer 3D points at the end are unregistered, >= 0
  } filter;

  // Terms, weights and solver of every BA (max_num_iterations,
  // initial_trust_region_radius, stop_relative_decrease and num_threads are
  // overridden by local_ba / global_ba and num_threads, function_tolerance
  // by global_ba in the global BA).
  BundleAdjustmentOptions ba;

  std::string Validate() const;
};

// How one frame was registered.
enum class RegistrationKind { kPnp, kSeededAtPrior, kNotRegistered };
const char* RegistrationKindName(RegistrationKind kind);

struct MapperSummary {
  size_t num_images = 0;
  size_t num_registered = 0;           // in the model at the end
  size_t num_registered_pnp = 0;       // registered by PnP (before the final check)
  size_t num_seeded_at_prior = 0;      // registered at the prior pose
  size_t num_position_only = 0;        // of the PnP ones: position alone at the fused attitude
  size_t num_relative_predicted = 0;   // started from a two-view relative pose (relative_pose_seeding)
  size_t num_chains = 0;               // chains started at a prior (the first frame + each break)
  std::vector<image_t> unregistered;   // flagged: not in the model, pose = prior
  std::vector<image_t> no_gnss_prior;  // flagged: in a GNSS gap
  size_t num_points3D = 0;
  size_t num_observations = 0;
  size_t num_terrain_initialised = 0;    // weak points started on the terrain
  double mean_track_length = 0;          // observations per point
  double reprojection_rmse_px = 0;       // all observations of the final model
  double gnss_residual_rms_m = 0;        // predicted vs measured antenna, registered frames with a prior
  double attitude_residual_rms_deg = 0;  // estimate vs fused attitude, registered frames
  bool self_calibrated = false;          // intrinsics refined in the global BA
  std::string self_calibration_note;     // why not, when requested

  // Tracks.
  size_t num_tracks = 0;
  size_t num_conflicting_tracks = 0;

  // Work and time.
  int num_local_ba = 0;
  int num_global_ba_rounds = 0;  // global BA rounds run (<= global_ba.rounds)
  int global_ba_iterations = 0;  // Levenberg-Marquardt iterations over those rounds
  double tracks_seconds = 0;
  double registration_seconds = 0;  // PnP + seeding
  double triangulation_seconds = 0;
  double local_ba_seconds = 0;
  double global_ba_seconds = 0;
  double total_seconds = 0;
  BundleAdjustmentSummary last_global_ba;

  // Of the registered frames: registered at a known pose (RunWarmStarted).
  size_t num_warm_started = 0;
  // Of those: held at that pose through the global BA (RunWarmStarted's held_fixed).
  size_t num_held_fixed = 0;

  std::vector<RegistrationKind> kind;  // per image, as registered in the sequential pass
  // Per image, wall time of its sequential step: registration, triangulation
  // and the local BA it triggered (the streaming cost per frame), s.
  std::vector<double> frame_seconds;

  std::string Summary() const;  // a few lines for logs / the CLI
  // The same as a JSON object (summary.json of `orthofuse sfm`).
  std::string ToJson() const;
};

class IncrementalMapper {
 public:
  // terrain may be empty (no terrain priors).
  IncrementalMapper(const IncrementalMapperOptions& options, TerrainHeightFn terrain);
  ~IncrementalMapper();

  // Reconstructs `rec` (from sensor_priors.h MakeReconstruction: images at
  // their priors, none registered, no points) from the pair matches. Throws
  // OptionsError on bad options and InputError on matches inconsistent with
  // rec (see BuildTracks), or if rec already has registered images.
  MapperSummary Run(const std::vector<matching::PairMatches>& matches, Reconstruction* rec);

  // Warm start (the streaming API's provisional passes and Finish, which
  // reconstruct a growing flight again and again): the frames i with
  // known_world_from_cam[i] set (a shorter vector leaves the rest unknown)
  // are registered at that pose in the sequential pass, with no PnP and no
  // local BA for them: the observations of their keypoints that reproject
  // within triangulation.max_reprojection_error_px join the existing points,
  // and the tracks they complete are triangulated as usual. The other frames
  // are registered as in Run (their local BAs count only them), and the
  // global BA and the final checks are Run's, over all frames, so a known
  // pose is only a starting point. They are counted in
  // MapperSummary::num_warm_started and reported as kSeededAtPrior in `kind`.
  // Same errors as Run; known poses must be finite.
  //
  // held_fixed (a shorter vector leaves the rest free): frames i with a
  // known pose and held_fixed[i] keep exactly that pose through the global
  // BA (the streaming API's bounded Finish: frames no longer tied to the
  // latest ones, pipeline::FramesToHoldFixed). The global BA then adjusts
  // the other registered frames and the points they see, with the held
  // frames observing those points as constants (their gauge: no alignment
  // to the priors, no self-calibration); the points only held frames see
  // are refined with the poses fixed, as all points are. So its cost follows
  // the free frames, not the flight. Counted in MapperSummary::num_held_fixed.
  MapperSummary RunWarmStarted(const std::vector<matching::PairMatches>& matches,
                               const std::vector<std::optional<Rigid3d>>& known_world_from_cam,
                               Reconstruction* rec, const std::vector<bool>& held_fixed = {});

 private:
  struct State;
  IncrementalMapperOptions options_;
  TerrainHeightFn terrain_;
  const std::vector<std::optional<Rigid3d>>* known_ = nullptr;  // RunWarmStarted, during the call
  const std::vector<bool>* held_fixed_ = nullptr;                 // idem
};

}  // namespace sfm
}  // namespace orthofuse
