// Pairwise feature matching, prior-pose guided or not, behind one interface.
//
// Guided matching (the paper's contribution; cf. also "guided matching" in
// Hartley & Zisserman, sec. 11.9): for a pair (A, B)
//  1. A's keypoints are undistorted and lifted to 3D along their viewing rays
//     with A's prior pose onto the terrain (the DTM; where the ray misses it,
//     a horizontal plane at Ground::fallback_height_m: the paper's flat-height
//     approximation);
//  2. the 3D points are projected into B with B's prior pose and the camera
//     model (distortion applied), giving each A keypoint a predicted pixel;
//  3. B's pixel plane is divided into square blocks of block_px; each block's
//     A points (those predicted into it) are matched against the B keypoints
//     inside the block grown by the padding on every side (rounded out to
//     the bucket cells of block_px / 4), by brute force
//     (descriptor_match.h) or FLANN; ratio test and mutual check inside the
//     block; optionally only the homogenize_per_block best matches of a block
//     are kept; a B keypoint matched from two blocks keeps the better match.
//     B's padded windows (1 and 2 cells) and, for FLANN, one index per
//     window are built once per frame (PrepareFrame) and shared by all its
//     pairs; guided FLANN's mutual check is exact over the block's A points.
//  4. Padding = max(padding_px, sigma_multiplier * sigma_px) where sigma_px
//     is the predicted-pixel uncertainty from the two priors' covariances and
//     the terrain height uncertainty (Matcher::SearchSigmaPx).
// Unguided baselines (the paper's "None" rows) match all of A against all of
// B with the same rules, by the same brute-force kernel or FLANN.
//
//   matching::MatcherOptions opt;                       // guided BF by default
//   std::unique_ptr<matching::Matcher> m = matching::CreateMatcher(opt, camera);
//   matching::Ground ground{&dtm, dtm_mean_height_m};
//   matching::PreparedFrame a = matching::PrepareFrame(0, features[0], priors[0], camera, ground, opt);
//   matching::PreparedFrame b = matching::PrepareFrame(1, features[1], priors[1], camera, ground, opt);
//   matching::PutativeMatches pm = m->Match(a, b);
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "orthofuse/feature/types.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/matching/descriptor_match.h"
#include "orthofuse/matching/types.h"
#include "orthofuse/sensor/camera.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace matching {

// A prior camera pose with its uncertainty, the convention of
// fusion::PoseWithCovariance: the rotation error is a small rotation vector in
// the WORLD frame (world_from_cam_true = Exp(dtheta) * world_from_cam), the
// position error dp = p_true - p in W, and `covariance` is the 6x6 covariance
// of [dtheta (rad), dp (m)].
struct CameraPrior {
  Rigid3d world_from_cam;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity() * 1e-4;
};

// Where keypoints are lifted: the DTM, and the flat plane used where it has
// no data (or when it is empty / null).
struct Ground {
  const terrain::Terrain* terrain = nullptr;   // not owned; may be null
  double fallback_height_m = std::numeric_limits<double>::quiet_NaN();  // world z of the plane, m

  // Intersection of origin + t * direction (t > 0) with the DTM, else with the
  // plane. False if both miss (e.g. ray not pointing down, fallback NaN).
  // *on_dtm (may be null) tells which one was hit. For a downward ray the DTM
  // is intersected by solving z = H(x(z), y(z)) along the ray (secant
  // iteration from height_hint_m, else the plane height; it converges while
  // the terrain slope times the ray's tangent off the vertical is < 1: nadir
  // views of farmland) to 2 mm in height; where it does not converge, by
  // Terrain::IntersectRay (first crossing by ray marching).
  bool Intersect(const Eigen::Vector3d& origin_in_world, const Eigen::Vector3d& direction_in_world,
                 Eigen::Vector3d* hit_in_world, bool* on_dtm = nullptr,
                 double height_hint_m = std::numeric_limits<double>::quiet_NaN()) const;
};

enum class MatcherKind {
  kGuidedBruteForce,  // "bf"
  kGuidedFlann,       // "flann"
  kBruteForce,        // "bf-noprior"
  kFlann,             // "flann-noprior"
};
const char* MatcherKindName(MatcherKind kind);
bool ParseMatcherKind(const std::string& name, MatcherKind* kind);
bool IsGuided(MatcherKind kind);

struct MatcherOptions {
  MatcherKind kind = MatcherKind::kGuidedBruteForce;
  DescriptorMatchRules rules;  // ratio 0.8, mutual, no distance cap (same for every matcher)

  struct Guided {
    int block_px = 120;               // block side in B's pixel plane, px (>= 8)
    int padding_px = 0;               // block growth on every side, px; 0 = auto (block_px / 4)
    int homogenize_per_block = 4;     // keep at most N best matches per block; 0 = off
    // Widening: padding >= sigma_multiplier * sigma_px (see SearchSigmaPx).
    double sigma_multiplier = 3.0;    // k, dimensionless (>= 0)
    double dtm_sigma_m = 0.5;         // height uncertainty where a ray hit the DTM, m (>= 0)
    double flat_sigma_m = 3.0;        // height uncertainty of the flat fallback plane, m (>= 0)
    int max_padding_px = 1000;        // upper bound of the padding, px (>= padding), bounds the work of bad priors
  } guided;

  struct Flann {
    int kd_trees = 4;        // randomized kd-trees (float descriptors), >= 1
    int checks = 64;         // leaves visited per query (float) / LSH probes scale, >= 1
    int lsh_tables = 6;      // LSH hash tables (binary descriptors), >= 1
    int lsh_key_bits = 12;   // LSH key size, bits (1..32)
    int lsh_multi_probe = 1; // LSH multi-probe level, 0..4
  } flann;

  uint64_t seed = 1;  // FLANN's randomised trees/hashes are seeded per pair from this

  int EffectivePadding() const { return guided.padding_px > 0 ? guided.padding_px : guided.block_px / 4; }
  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// Per-frame data a matcher needs, computed once per frame (PrepareFrame) and
// shared by all pairs of the frame.
struct PreparedFrame {
  uint32_t frame = 0;
  const feature::FeatureSet* features = nullptr;  // not owned
  CameraPrior prior;
  Rigid3d cam_from_world;
  // Undistorted normalized coordinates (x/z, y/z) of every keypoint.
  std::vector<Eigen::Vector2d> normalized;
  // Guided only: every keypoint lifted onto the ground (NaN when the ray
  // missed), and whether it hit the DTM (1) or the flat plane (0).
  std::vector<Eigen::Vector3d> points_in_world;
  std::vector<uint8_t> on_dtm;
  double median_depth_m = 0;   // median camera-frame z of the lifted points, m
  double relief_m = 0;         // height range of the lifted points (+ 2 flat_sigma_m if any is on the plane), m
  double lmax_rotation_var = 0;  // largest eigenvalue of the prior's rotation covariance, rad^2
  double lmax_position_var = 0;  // largest eigenvalue of the prior's position covariance, m^2
  // Guided only: keypoints bucketed by cells of cell_px in the distorted
  // image: cell (cx, cy) holds cell_items[cell_start[k] .. cell_start[k+1]),
  // k = cy * grid_cols + cx.
  int cell_px = 0, grid_cols = 0, grid_rows = 0;
  std::vector<uint32_t> cell_start, cell_items;
  // Guided only: points_in_world in cell_items order, as three runs (all x,
  // then all y, then all z), and 1 where the point is on the flat plane.
  std::vector<double> cell_points;
  std::vector<uint8_t> cell_flat;
  // Guided brute force only: the descriptor rows in cell_items order, so the
  // B side of a block is a few contiguous runs (one per cell row).
  std::vector<uint8_t> cell_descriptors;
  // Guided only: tiles of kTileCells x kTileCells cells; the image points at
  // the tile corners lifted onto the ground ((tile_cols + 1) x (tile_rows + 1),
  // row-major, NaN when missed). A tile whose corners all project far
  // outside B (beyond padding + relief parallax) is skipped as a whole.
  static constexpr int kTileCells = 4;
  int tile_cols = 0, tile_rows = 0;
  std::vector<Eigen::Vector3d> tile_corners_in_world;
  // Guided brute force with binary descriptors, and guided FLANN: for every
  // block of the B role (blocks of window_block_px), its padded windows:
  // the block grown by l + 1 bucket cells on every side (the padding of a
  // pair, rounded out to cells, is a whole number of cells: at the defaults
  // 1 cell = 30 px; pairs with a wider baseline need 2), for l <
  // kWindowLevels. Level l: keypoint ids of window k in
  // ids[start[k] .. start[k + 1]) (cell order), and (brute force) their
  // descriptor rows stored contiguously in the same order. Built once per
  // frame (~2.25x + 4x the descriptors), they spare each pair the gathering
  // of the window (wider paddings gather). Guided FLANN builds only the
  // widest level (its index serves the narrower ones, see matcher.cc).
  static constexpr int kWindowLevels = 2;
  struct Windows {
    std::vector<uint32_t> start, ids;
    std::vector<uint8_t> descriptors;
  };
  int window_block_px = 0;
  Windows windows[kWindowLevels];
  // Guided FLANN only: one FLANN index (LSH for binary, kd-trees for float
  // descriptors) per window of the widest level, built once per frame with the
  // randomness seeded by (MatcherOptions::seed, frame, block), and searched
  // (read only) by every pair in which the frame is B. Opaque (matcher.cc).
  struct WindowIndices;
  std::shared_ptr<const WindowIndices> window_indices;
};

// Builds the per-frame data. Throws OptionsError on bad options or camera.
PreparedFrame PrepareFrame(uint32_t frame, const feature::FeatureSet& features, const CameraPrior& prior,
                           const CameraModel& camera, const Ground& ground, const MatcherOptions& options);

// Heap bytes held by a PreparedFrame (capacities of its arrays; a guided
// FLANN frame's indices counted by their rows, cells and OpenCV's
// usedMemory(), which leaves out part of the hash tables / trees).
size_t PreparedFrameBytes(const PreparedFrame& frame);

// The putative matches of one pair (before geometric verification).
struct PutativeMatches {
  std::vector<FeatureMatch> matches;  // a = keypoint of A, b = keypoint of B, ascending a
  uint32_t num_candidates = 0;        // A keypoints predicted inside B (guided) or all of A (unguided)
  uint64_t num_comparisons = 0;       // descriptor pairs compared (brute force; 0 for FLANN)
  double padding_px = 0;              // search padding used (guided), px
  double sigma_px = 0;                // predicted-pixel uncertainty (guided), px
  double seconds = 0;                 // wall time of Match, s
};

class Matcher {
 public:
  virtual ~Matcher() = default;
  // Matches A's keypoints to B's. Thread-safe (const; no shared state).
  virtual PutativeMatches Match(const PreparedFrame& a, const PreparedFrame& b) const = 0;
  virtual MatcherKind kind() const = 0;
};

// Throws OptionsError on bad options or camera.
std::unique_ptr<Matcher> CreateMatcher(const MatcherOptions& options, const CameraModel& camera);

// One-call convenience: prepares both frames and matches them.
PutativeMatches MatchPair(const feature::FeatureSet& a, const CameraPrior& prior_a, const feature::FeatureSet& b,
                          const CameraPrior& prior_b, const CameraModel& camera, const Ground& ground,
                          const MatcherOptions& options);

// 1-sigma uncertainty, px, of where a point of A lands in B, from the priors
// and the ground height uncertainty sigma_h_m (first-order):
//   sigma_pos = sqrt(lmax(Sp_a) + lmax(Sp_b))       relative position, m
//   sigma_rot = sqrt(lmax(Sr_a) + lmax(Sr_b))       relative rotation, rad
//   sigma_px^2 = (f sigma_pos / depth)^2 + (f sigma_rot)^2 + (f baseline sigma_h / depth^2)^2
// with lmax the largest eigenvalue of the position (Sp) / rotation (Sr)
// blocks, f the larger focal length, depth the scene depth and baseline the
// distance between the two prior camera centres. The rotation term bounds
// the shift of the image centre (roll/pitch) and of the corners (yaw, r <= f).
double SearchSigmaPx(const CameraPrior& a, const CameraPrior& b, const CameraModel& camera, double depth_m,
                     double sigma_h_m);
// The same from the largest eigenvalues (PreparedFrame::lmax_*), computed once per frame.
double SearchSigmaPx(double lmax_rotation_var_a, double lmax_position_var_a, double lmax_rotation_var_b,
                     double lmax_position_var_b, double baseline_m, const CameraModel& camera, double depth_m,
                     double sigma_h_m);

}  // namespace matching
}  // namespace orthofuse
