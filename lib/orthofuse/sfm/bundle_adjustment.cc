#include "orthofuse/sfm/bundle_adjustment.h"

#include <ceres/ceres.h>
#include <ceres/product_manifold.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <deque>
#include <memory>
#include <optional>
#include <sstream>
#include <type_traits>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "orthofuse/sfm/cost_functions.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace sfm {
namespace {

constexpr double kDegPerRad = 180.0 / M_PI;

std::unique_ptr<ceres::LossFunction> MakeLoss(LossKind kind, double scale) {
  switch (kind) {
    case LossKind::kTrivial:
      return nullptr;
    case LossKind::kHuber:
      return std::make_unique<ceres::HuberLoss>(scale);
    case LossKind::kCauchy:
      return std::make_unique<ceres::CauchyLoss>(scale);
    case LossKind::kSoftL1:
      return std::make_unique<ceres::SoftLOneLoss>(scale);
  }
  return nullptr;
}

ceres::LinearSolverType ChooseLinearSolver(const CeresSolverOptions& o, size_t num_variable_images) {
  using L = CeresSolverOptions::LinearSolver;
  switch (o.linear_solver) {
    case L::kDenseSchur:
      return ceres::DENSE_SCHUR;
    case L::kSparseSchur:
      return ceres::SPARSE_SCHUR;
    case L::kIterativeSchur:
      return ceres::ITERATIVE_SCHUR;
    case L::kAuto:
      break;
  }
  if (num_variable_images <= static_cast<size_t>(o.dense_schur_max_images)) return ceres::DENSE_SCHUR;
  if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)) return ceres::SPARSE_SCHUR;
  return ceres::ITERATIVE_SCHUR;
}

ceres::Solver::Options ToCeresOptions(const CeresSolverOptions& o, size_t num_variable_images) {
  ceres::Solver::Options s;
  s.linear_solver_type = ChooseLinearSolver(o, num_variable_images);
  if (s.linear_solver_type == ceres::SPARSE_SCHUR) {
    s.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  }
  if (s.linear_solver_type == ceres::ITERATIVE_SCHUR) s.preconditioner_type = ceres::SCHUR_JACOBI;
  s.max_num_iterations = o.max_num_iterations;
  s.function_tolerance = o.function_tolerance;
  s.gradient_tolerance = o.gradient_tolerance;
  s.parameter_tolerance = o.parameter_tolerance;
  if (o.max_solver_time_s > 0) s.max_solver_time_in_seconds = o.max_solver_time_s;
  s.initial_trust_region_radius = o.initial_trust_region_radius;
  s.max_trust_region_radius = std::max(s.max_trust_region_radius, o.initial_trust_region_radius);
  s.num_threads = o.deterministic ? 1 : o.num_threads;
  s.minimizer_progress_to_stdout = o.print_progress;
  s.logging_type = o.print_progress ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  return s;
}

// Ends the solve after a successful step, from the second on, that lowered
// the cost by at most `fraction` of it (CeresSolverOptions::stop_relative_decrease).
class StopOnSmallDecrease : public ceres::IterationCallback {
 public:
  explicit StopOnSmallDecrease(double fraction) : fraction_(fraction) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (s.iteration >= 2 && s.step_is_successful && s.cost_change <= fraction_ * s.cost) {
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const double fraction_;
};

// A camera after the similarity (q_s, t_s, log_s) about `centre`:
// C' = e^log_s R_s (C - centre) + centre + t_s, R_cw' = R_cw R_s'.
template <typename T>
void MovedCamera(const Eigen::Quaterniond& cam_from_world_rotation, const Eigen::Vector3d& projection_center,
                 const Eigen::Vector3d& centre, const T* q_s, const T* t_s, const T* log_s,
                 Eigen::Quaternion<T>* q_cw, Eigen::Matrix<T, 3, 1>* t_cw) {
  using std::exp;
  const Eigen::Map<const Eigen::Quaternion<T>> qs(q_s);
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> ts(t_s);
  const Eigen::Matrix<T, 3, 1> c =
      exp(log_s[0]) * (qs * (projection_center - centre).cast<T>()) + centre.cast<T>() + ts;
  *q_cw = cam_from_world_rotation.cast<T>() * qs.conjugate();
  *t_cw = -(*q_cw * c);
}

// The BA's prior terms of one image or point, with their weights, as both
// BundleAdjust and AlignModelToPriors add them (one definition, so the
// alignment always minimises exactly the BA's prior cost).
enum class PositionPriorKind { kNone, kGnss, kGap };
// The GNSS antenna prior, or in a GNSS gap the fused camera centre (the
// antenna prior's functor with a zero lever arm).
std::optional<GnssPositionPriorCostFunctor> PositionPrior(const BundleAdjustmentOptions& options,
                                                          const Reconstruction& rec, const Image& im,
                                                          PositionPriorKind* kind) {
  *kind = PositionPriorKind::kNone;
  if (!options.gnss.enabled) return std::nullopt;
  if (im.prior.has_gnss) {
    const Camera& cam = rec.camera(im.camera_id);
    const Eigen::Vector3d lever_in_cam = cam.body_from_cam.Inverse() * rec.gnss_lever_arm_in_body();
    const Eigen::Matrix3d cov =
        im.prior.antenna_covariance * (options.gnss.sigma_scale * options.gnss.sigma_scale);
    *kind = PositionPriorKind::kGnss;
    return GnssPositionPriorCostFunctor(lever_in_cam, im.prior.antenna_in_world, cov);
  }
  if (options.gnss.fused_position_in_gaps && im.prior.has_pose) {
    const Eigen::Matrix3d cov = im.prior.covariance.bottomRightCorner<3, 3>() *
                                (options.gnss.gap_sigma_scale * options.gnss.gap_sigma_scale);
    *kind = PositionPriorKind::kGap;
    return GnssPositionPriorCostFunctor(Eigen::Vector3d::Zero(), im.prior.world_from_cam.translation, cov);
  }
  return std::nullopt;
}

std::optional<AttitudePriorCostFunctor> AttitudePrior(const BundleAdjustmentOptions& options,
                                                      const Image& im) {
  if (!options.attitude.enabled || !im.prior.has_pose) return std::nullopt;
  const double min_sigma = options.attitude.min_sigma_deg / kDegPerRad;
  const Eigen::Matrix3d cov = im.prior.covariance.topLeftCorner<3, 3>() *
                                  (options.attitude.sigma_scale * options.attitude.sigma_scale) +
                              Eigen::Matrix3d::Identity() * (min_sigma * min_sigma);
  return AttitudePriorCostFunctor(im.prior.world_from_cam.rotation, cov);
}

// The height-above-terrain residual of a weakly triangulated point (none for
// a well triangulated one, or where the terrain has no plane). Only with
// options.terrain.enabled and a terrain.
std::optional<HeightAboveTerrainCostFunctor> TerrainResidual(const BundleAdjustmentOptions& options,
                                                             const TerrainHeightFn& terrain,
                                                             const Reconstruction& rec,
                                                             const Point3D& point) {
  if (options.terrain.max_triangulation_angle_deg < 180 &&
      MaxTriangulationAngleDeg(rec, point) >= options.terrain.max_triangulation_angle_deg) {
    return std::nullopt;
  }
  double h = 0;
  Eigen::Vector2d g;
  if (!TerrainPlaneAt(terrain, point.xyz.x(), point.xyz.y(), options.terrain.gradient_step_m, &h, &g)) {
    return std::nullopt;
  }
  return HeightAboveTerrainCostFunctor(point.xyz.head<2>(), h, g, options.terrain.sigma_m);
}

// The BA's prior terms of one image or point, as functions of the similarity.
// A camera prior (GNSS position or attitude) evaluated at the moved camera.
template <typename Prior>
class MovedCameraPrior {
 public:
  MovedCameraPrior(const Prior& prior, const Rigid3d& cam_from_world, const Eigen::Vector3d& centre)
      : prior_(prior),
        rotation_(cam_from_world.rotation),
        center_(cam_from_world.Inverse().translation),
        centre_(centre) {}
  template <typename T>
  bool operator()(const T* q_s, const T* t_s, const T* log_s, T* residuals) const {
    Eigen::Quaternion<T> q;
    Eigen::Matrix<T, 3, 1> t;
    MovedCamera(rotation_, center_, centre_, q_s, t_s, log_s, &q, &t);
    if constexpr (std::is_same_v<Prior, AttitudePriorCostFunctor>) {
      return prior_(q.coeffs().data(), residuals);  // the attitude prior sees only the rotation
    } else {
      return prior_(q.coeffs().data(), t.data(), residuals);
    }
  }

 private:
  const Prior prior_;
  const Eigen::Quaterniond rotation_;
  const Eigen::Vector3d center_, centre_;
};
using MovedGnssPrior = MovedCameraPrior<GnssPositionPriorCostFunctor>;
using MovedAttitudePrior = MovedCameraPrior<AttitudePriorCostFunctor>;

// A cost functor of (q, t, ...) or (q, ...) on the pose block [q, t].
template <typename Functor>
struct OnPose {
  Functor f;
  template <typename T>
  bool operator()(const T* pose, T* residuals) const {
    if constexpr (std::is_same_v<Functor, AttitudePriorCostFunctor>) {
      return f(pose, residuals);
    } else {
      return f(pose, pose + 4, residuals);
    }
  }
  template <typename T>
  bool operator()(const T* pose, const T* point, const T* intrinsics, T* residuals) const {
    return f(pose, pose + 4, point, intrinsics, residuals);
  }
};

// The height-above-terrain residual with a second, identically zero
// component. Ceres' Schur eliminators are compiled for fixed block sizes
// (rows x point x pose = 2 x 3 x 3 here) and are only used when every row
// block that holds a point has the same number of rows: a single 1-row
// terrain residual among the 2-row reprojection errors made the global BA
// fall back to the dynamic-size eliminator ("Schur structure d,d,d"), whose
// linear solves took 3x longer on road84. The padding adds 0 to the cost
// and a zero row to the Jacobian: the same problem.
class PaddedTerrainResidual {
 public:
  explicit PaddedTerrainResidual(const HeightAboveTerrainCostFunctor& residual) : residual_(residual) {}
  template <typename T>
  bool operator()(const T* point_in_world, T* residuals) const {
    residuals[1] = T(0);
    return residual_(point_in_world, residuals);
  }

 private:
  const HeightAboveTerrainCostFunctor residual_;
};

class MovedTerrainResidual {
 public:
  MovedTerrainResidual(const HeightAboveTerrainCostFunctor& residual, const Eigen::Vector3d& point,
                       const Eigen::Vector3d& centre)
      : residual_(residual), point_(point), centre_(centre) {}
  template <typename T>
  bool operator()(const T* q_s, const T* t_s, const T* log_s, T* residuals) const {
    using std::exp;
    const Eigen::Map<const Eigen::Quaternion<T>> qs(q_s);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> ts(t_s);
    const Eigen::Matrix<T, 3, 1> x =
        exp(log_s[0]) * (qs * (point_ - centre_).cast<T>()) + centre_.cast<T>() + ts;
    return residual_(x.data(), residuals);
  }

 private:
  const HeightAboveTerrainCostFunctor residual_;
  const Eigen::Vector3d point_, centre_;
};

}  // namespace

PriorAlignment AlignModelToPriors(const BundleAdjustmentOptions& options, const TerrainHeightFn& terrain,
                                  Reconstruction* rec) {
  ORTHOFUSE_CHECK(rec != nullptr, "null reconstruction");
  PriorAlignment out;
  const std::vector<image_t> ids = rec->RegisteredImageIds();
  if (ids.empty()) return out;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (image_t id : ids) centre += rec->image(id).ProjectionCenter();
  centre /= static_cast<double>(ids.size());

  double q_s[4] = {0, 0, 0, 1};  // Eigen order x, y, z, w
  double t_s[3] = {0, 0, 0};
  double log_s[1] = {0};
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  ceres::EigenQuaternionManifold quaternion_manifold;
  problem.AddParameterBlock(q_s, 4, &quaternion_manifold);
  problem.AddParameterBlock(t_s, 3);
  problem.AddParameterBlock(log_s, 1);
  size_t num_positions = 0, num_attitudes = 0;
  // The same terms and weights as BundleAdjust's priors.
  for (image_t id : ids) {
    const Image& im = rec->image(id);
    PositionPriorKind kind;
    if (const auto prior = PositionPrior(options, *rec, im, &kind)) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<MovedGnssPrior, 3, 4, 3, 1>(
                                   new MovedGnssPrior(*prior, im.cam_from_world, centre)),
                               nullptr, q_s, t_s, log_s);
      ++num_positions;
    }
    if (const auto prior = AttitudePrior(options, im)) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<MovedAttitudePrior, 3, 4, 3, 1>(
                                   new MovedAttitudePrior(*prior, im.cam_from_world, centre)),
                               nullptr, q_s, t_s, log_s);
      ++num_attitudes;
    }
  }
  if (!(num_positions >= 3 || (num_positions >= 2 && num_attitudes >= 1))) return out;
  const std::unique_ptr<ceres::LossFunction> terrain_loss =
      MakeLoss(options.terrain.loss, options.terrain.loss_scale_sigmas);
  if (options.terrain.enabled && terrain) {
    for (point3D_t pid : rec->Point3DIds()) {
      const Point3D& point = rec->point3D(pid);
      if (const auto residual = TerrainResidual(options, terrain, *rec, point)) {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<MovedTerrainResidual, 1, 4, 3, 1>(
                                     new MovedTerrainResidual(*residual, point.xyz, centre)),
                                 terrain_loss.get(), q_s, t_s, log_s);
      }
    }
  }
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = 50;
  solver_options.function_tolerance = 1e-10;
  solver_options.parameter_tolerance = 1e-10;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  if (!summary.IsSolutionUsable() || !(std::isfinite(log_s[0]) && std::abs(log_s[0]) < 1.0)) return out;
  const Eigen::Quaterniond r = Eigen::Quaterniond(q_s[3], q_s[0], q_s[1], q_s[2]).normalized();
  const Eigen::Vector3d t(t_s[0], t_s[1], t_s[2]);
  const double scale = std::exp(log_s[0]);
  auto move = [&](const Eigen::Vector3d& x) -> Eigen::Vector3d {
    return scale * (r * (x - centre)) + centre + t;
  };
  for (image_t id : ids) {
    Image& im = rec->image(id);
    const Rigid3d world_from_cam = im.world_from_cam();
    im.cam_from_world = Rigid3d(r * world_from_cam.rotation, move(world_from_cam.translation)).Inverse();
  }
  for (point3D_t pid : rec->Point3DIds()) {
    Point3D& point = rec->point3D(pid);
    point.xyz = move(point.xyz);
  }
  out.applied = true;
  out.rotation_deg = RotationDistanceRad(r, Eigen::Quaterniond::Identity()) * kDegPerRad;
  out.translation_m = t.norm();
  out.scale = scale;
  out.initial_cost = summary.initial_cost;
  out.final_cost = summary.final_cost;
  return out;
}

const char* LinearSolverName(CeresSolverOptions::LinearSolver solver) {
  using L = CeresSolverOptions::LinearSolver;
  switch (solver) {
    case L::kAuto:
      return "auto";
    case L::kDenseSchur:
      return "dense_schur";
    case L::kSparseSchur:
      return "sparse_schur";
    case L::kIterativeSchur:
      return "iterative_schur";
  }
  return "unknown";
}

const char* LossKindName(LossKind kind) {
  switch (kind) {
    case LossKind::kTrivial:
      return "trivial";
    case LossKind::kHuber:
      return "huber";
    case LossKind::kCauchy:
      return "cauchy";
    case LossKind::kSoftL1:
      return "soft_l1";
  }
  return "unknown";
}

std::string CeresSolverOptions::Validate() const {
  std::ostringstream e;
  if (dense_schur_max_images < 1)
    e << "dense_schur_max_images must be >= 1 (got " << dense_schur_max_images << ")";
  else if (max_num_iterations < 1)
    e << "max_num_iterations must be >= 1 (got " << max_num_iterations << ")";
  else if (!(function_tolerance > 0))
    e << "function_tolerance must be > 0";
  else if (!(gradient_tolerance > 0))
    e << "gradient_tolerance must be > 0";
  else if (!(parameter_tolerance > 0))
    e << "parameter_tolerance must be > 0";
  else if (!(initial_trust_region_radius > 0))
    e << "initial_trust_region_radius must be > 0";
  else if (!(stop_relative_decrease >= 0 && stop_relative_decrease < 1))
    e << "stop_relative_decrease must be in [0, 1)";
  else if (!(max_solver_time_s >= 0))
    e << "max_solver_time_s must be >= 0";
  else if (num_threads < 1)
    e << "num_threads must be >= 1 (got " << num_threads << ")";
  return e.str();
}

std::string BundleAdjustmentOptions::Validate() const {
  std::ostringstream e;
  if (!(reprojection.keypoint_sigma_px > 0))
    e << "reprojection.keypoint_sigma_px must be > 0";
  else if (!(reprojection.loss_scale_px > 0))
    e << "reprojection.loss_scale_px must be > 0";
  else if (!(gnss.sigma_scale > 0))
    e << "gnss.sigma_scale must be > 0";
  else if (!(gnss.gap_sigma_scale > 0))
    e << "gnss.gap_sigma_scale must be > 0";
  else if (!(attitude.sigma_scale > 0))
    e << "attitude.sigma_scale must be > 0";
  else if (!(attitude.min_sigma_deg >= 0))
    e << "attitude.min_sigma_deg must be >= 0";
  else if (!(terrain.sigma_m > 0))
    e << "terrain.sigma_m must be > 0";
  else if (!(terrain.max_triangulation_angle_deg > 0 && terrain.max_triangulation_angle_deg <= 180)) {
    e << "terrain.max_triangulation_angle_deg must be in (0, 180]";
  } else if (!(terrain.loss_scale_sigmas > 0))
    e << "terrain.loss_scale_sigmas must be > 0";
  else if (!(terrain.gradient_step_m > 0))
    e << "terrain.gradient_step_m must be > 0";
  else {
    const std::string s = solver.Validate();
    if (!s.empty()) e << "solver." << s;
  }
  return e.str();
}

std::string BundleAdjustmentConfig::Validate(const Reconstruction& rec) const {
  if (images_.empty()) return "no images";
  for (image_t id : images_) {
    if (id >= rec.NumImages()) return "unknown image " + std::to_string(id);
    if (!rec.image(id).registered) return "image " + std::to_string(id) + " is not registered";
  }
  for (image_t id : constant_poses_) {
    if (!images_.count(id))
      return "constant pose of image " + std::to_string(id) + " that is not in the config";
  }
  return "";
}

std::string BundleAdjustmentSummary::Summary() const {
  std::ostringstream s;
  s.precision(4);
  s << "BA: " << num_variable_images << " images (+" << num_constant_images << " const), "
    << num_variable_points << " points, " << num_reprojection_residuals << " obs, " << num_gnss_priors
    << " gnss (+" << num_gap_position_priors << " gap), " << num_attitude_priors << " att, "
    << num_terrain_residuals << " terrain; " << iterations << " it, " << linear_solver
    << (schur_structure.empty() ? "" : " " + schur_structure) << ", cost " << initial_cost << " -> "
    << final_cost << ", rmse " << reprojection_rmse_px << " px, gnss rms " << gnss_residual_rms_m
    << " m, att rms " << attitude_residual_rms_deg << " deg, " << seconds << " s (align " << alignment_seconds
    << ", setup " << setup_seconds << ", preprocess " << preprocessor_seconds << ", evaluate "
    << evaluation_seconds << ", linear " << linear_solver_seconds << ", stats " << statistics_seconds << "); "
    << termination;
  if (gauge_alignment.applied) {
    s << "; gauge aligned to the priors first: " << gauge_alignment.rotation_deg << " deg, "
      << gauge_alignment.translation_m << " m, scale " << gauge_alignment.scale;
  }
  return s.str();
}

double MaxTriangulationAngleDeg(const Reconstruction& rec, const Point3D& point) {
  // Unit rays; the largest angle is the smallest dot product over pairs.
  constexpr size_t kMaxRays = 12;
  Eigen::Vector3d rays[kMaxRays];
  size_t n = 0;
  const size_t step =
      std::max<size_t>(1, point.track.size() / kMaxRays + (point.track.size() % kMaxRays ? 1 : 0));
  for (size_t i = 0; i < point.track.size() && n < kMaxRays; i += step) {
    const Image& im = rec.image(point.track[i].image_id);
    const Eigen::Vector3d r = point.xyz - im.ProjectionCenter();
    const double norm = r.norm();
    if (norm > 0) rays[n++] = r / norm;
  }
  double min_dot = 1.0;
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = i + 1; j < n; ++j) min_dot = std::min(min_dot, rays[i].dot(rays[j]));
  }
  return std::acos(std::clamp(min_dot, -1.0, 1.0)) * kDegPerRad;
}

BundleAdjustmentSummary BundleAdjust(const BundleAdjustmentConfig& config,
                                     const BundleAdjustmentOptions& options, const TerrainHeightFn& terrain,
                                     Reconstruction* rec) {
  ORTHOFUSE_CHECK(rec != nullptr, "null reconstruction");
  {
    const std::string p = options.Validate();
    if (!p.empty()) throw OptionsError("BundleAdjustmentOptions: " + p);
    const std::string c = config.Validate(*rec);
    if (!c.empty()) throw OptionsError("BundleAdjustmentConfig: " + c);
  }
  Timer timer;
  BundleAdjustmentSummary summary;
  const double sigma_px = options.reprojection.keypoint_sigma_px;
  // 0. The gauge first, when the priors alone hold it: all registered images,
  // none constant (config.Validate: every config image is registered).
  if (options.gauge.align_to_priors && config.constant_poses().empty() && !config.HasConstantPoints() &&
      config.images().size() == rec->NumRegisteredImages()) {
    summary.gauge_alignment = AlignModelToPriors(options, terrain, rec);
  }
  summary.alignment_seconds = timer.ElapsedSeconds();

  // 1. What enters: poses (config images, then the images of outside
  // observations, held constant) and points, each in increasing id order.
  // The parameters live in contiguous arrays in that order, so that Ceres'
  // orderings (sets of addresses) and hence the result do not depend on
  // where the Reconstruction happens to be allocated.
  std::vector<point3D_t> point_ids;
  for (image_t id : config.images()) {
    for (const Point2D& p : rec->image(id).points2D) {
      if (p.HasPoint3D() && config.IsPointIncluded(p.point3D_id)) point_ids.push_back(p.point3D_id);
    }
  }
  std::sort(point_ids.begin(), point_ids.end());
  point_ids.erase(std::unique(point_ids.begin(), point_ids.end()), point_ids.end());
  std::vector<image_t> pose_ids(config.images().begin(), config.images().end());
  if (config.include_outside_observations) {
    for (point3D_t pid : point_ids) {
      for (const TrackElement& e : rec->point3D(pid).track) {
        if (!config.HasImage(e.image_id) && rec->image(e.image_id).registered) pose_ids.push_back(e.image_id);
      }
    }
    std::sort(pose_ids.begin(), pose_ids.end());
    pose_ids.erase(std::unique(pose_ids.begin(), pose_ids.end()), pose_ids.end());
  }
  std::unordered_map<image_t, size_t> pose_index;
  std::unordered_map<point3D_t, size_t> point_index;
  pose_index.reserve(pose_ids.size());
  point_index.reserve(point_ids.size());
  std::vector<double> poses(7 * pose_ids.size());  // per image: q (x, y, z, w), t
  std::vector<double> points(3 * point_ids.size());
  for (size_t i = 0; i < pose_ids.size(); ++i) {
    pose_index[pose_ids[i]] = i;
    const Rigid3d& T = rec->image(pose_ids[i]).cam_from_world;
    std::copy(T.rotation.coeffs().data(), T.rotation.coeffs().data() + 4, &poses[7 * i]);
    std::copy(T.translation.data(), T.translation.data() + 3, &poses[7 * i + 4]);
  }
  for (size_t i = 0; i < point_ids.size(); ++i) {
    point_index[point_ids[i]] = i;
    const Eigen::Vector3d& xyz = rec->point3D(point_ids[i]).xyz;
    std::copy(xyz.data(), xyz.data() + 3, &points[3 * i]);
  }
  // Each pose is one parameter block of 7 (PoseReprojectionErrorCostFunction).
  auto pose_of = [&](size_t i) { return &poses[7 * i]; };
  auto x_of = [&](size_t i) { return &points[3 * i]; };

  // The cost functions live here, not in the problem (declared before it,
  // so they outlive it): the reprojection errors, one per observation, in
  // one deque (tens of thousands of them: one allocation per block and
  // Ceres' per-function reference count otherwise cost as much as a
  // Levenberg-Marquardt iteration of the global BA), the rest one by one.
  std::deque<PoseReprojectionErrorCostFunction> reprojection_costs;
  std::vector<std::unique_ptr<ceres::CostFunction>> other_costs;
  auto own = [&other_costs](ceres::CostFunction* f) {
    other_costs.emplace_back(f);
    return f;
  };
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  // The blocks are disjoint slices of `poses` and `points`, each residual's
  // blocks distinct and of the sizes its cost function declares: Ceres'
  // checks for aliasing and duplicate blocks (a map search per block of
  // every residual) would find nothing.
  problem_options.disable_all_safety_checks = true;
  ceres::Problem problem(problem_options);
  const std::unique_ptr<ceres::LossFunction> reprojection_loss = MakeLoss(
      options.reprojection.loss, options.reprojection.loss_scale_px / options.reprojection.keypoint_sigma_px);
  const std::unique_ptr<ceres::LossFunction> terrain_loss =
      MakeLoss(options.terrain.loss, options.terrain.loss_scale_sigmas);
  ceres::ProductManifold<ceres::EigenQuaternionManifold, ceres::EuclideanManifold<3>> pose_manifold;

  // Intrinsics blocks (only when refined).
  const bool refine_intrinsics = config.intrinsics.Any();
  std::vector<std::array<double, kNumIntrinsics>> intrinsics(rec->NumCameras());
  std::unique_ptr<ceres::Manifold> intrinsics_manifold;
  if (refine_intrinsics) {
    std::vector<int> constant;
    if (!config.intrinsics.focal_length) constant.push_back(0);
    if (!config.intrinsics.separate_focal) constant.push_back(1);
    if (!config.intrinsics.principal_point) {
      constant.push_back(2);
      constant.push_back(3);
    }
    if (!config.intrinsics.distortion) {
      for (int i = 4; i < 8; ++i) constant.push_back(i);
    }
    if (!constant.empty())
      intrinsics_manifold = std::make_unique<ceres::SubsetManifold>(kNumIntrinsics, constant);
    for (size_t c = 0; c < rec->NumCameras(); ++c)
      IntrinsicsToParams(rec->cameras()[c].model, intrinsics[c].data());
  }

  // The fixed intrinsics the reprojection errors refer to, one per camera.
  std::vector<PinholeOpenCv> pinholes(rec->NumCameras());
  for (size_t c = 0; c < rec->NumCameras(); ++c) pinholes[c] = PinholeOpenCv::Of(rec->cameras()[c].model);

  std::vector<char> pose_constant(pose_ids.size(), 0);
  for (size_t i = 0; i < pose_ids.size(); ++i) {
    pose_constant[i] = !config.HasImage(pose_ids[i]) || config.IsConstantPose(pose_ids[i]);
    problem.AddParameterBlock(pose_of(i), 7, &pose_manifold);
    if (pose_constant[i]) problem.SetParameterBlockConstant(pose_of(i));
  }
  std::vector<char> point_used(point_ids.size(), 0);
  auto add_observation = [&](const Image& im, size_t pose, const Point2D& p2d) {
    const size_t pt = point_index.at(p2d.point3D_id);
    const Eigen::Map<const Eigen::Vector3d> X(x_of(pt));
    if ((im.cam_from_world * X).z() <= 1e-6) {
      ++summary.num_skipped_observations;
      return;
    }
    if (refine_intrinsics) {
      problem.AddResidualBlock(
          own(new ceres::AutoDiffCostFunction<OnPose<ReprojectionErrorWithIntrinsicsCostFunctor>, 2, 7, 3,
                                              kNumIntrinsics>(
              new OnPose<ReprojectionErrorWithIntrinsicsCostFunctor>{{p2d.xy, sigma_px}})),
          reprojection_loss.get(), pose_of(pose), x_of(pt), intrinsics[im.camera_id - 1].data());
    } else {
      reprojection_costs.emplace_back(pinholes[im.camera_id - 1], p2d.xy, sigma_px);
      problem.AddResidualBlock(&reprojection_costs.back(), reprojection_loss.get(), pose_of(pose), x_of(pt));
    }
    ++summary.num_reprojection_residuals;
    point_used[pt] = 1;
  };
  // Observations: of the config images, then (local BA) of the same points
  // in the images outside.
  for (image_t id : config.images()) {
    const Image& im = rec->image(id);
    const size_t pose = pose_index.at(id);
    for (const Point2D& p2d : im.points2D) {
      if (p2d.HasPoint3D() && config.IsPointIncluded(p2d.point3D_id)) add_observation(im, pose, p2d);
    }
  }
  if (config.include_outside_observations) {
    for (point3D_t pid : point_ids) {
      for (const TrackElement& e : rec->point3D(pid).track) {
        if (config.HasImage(e.image_id)) continue;
        const Image& im = rec->image(e.image_id);
        if (!im.registered) continue;
        add_observation(im, pose_index.at(e.image_id), im.points2D[e.point2D_idx]);
      }
    }
  }
  for (size_t i = 0; i < point_ids.size(); ++i) {
    if (!point_used[i]) continue;
    if (config.IsConstantPoint(point_ids[i])) {
      problem.SetParameterBlockConstant(x_of(i));
      ++summary.num_constant_points;
    } else {
      ++summary.num_variable_points;
    }
  }

  // 2. Priors on the variable poses.
  size_t num_variable_with_gnss = 0, num_variable_with_attitude = 0;
  for (size_t i = 0; i < pose_ids.size(); ++i) {
    if (pose_constant[i]) continue;
    const Image& im = rec->image(pose_ids[i]);
    PositionPriorKind kind;
    if (const auto prior = PositionPrior(options, *rec, im, &kind)) {
      problem.AddResidualBlock(own(new ceres::AutoDiffCostFunction<OnPose<GnssPositionPriorCostFunctor>, 3, 7>(
                                   new OnPose<GnssPositionPriorCostFunctor>{*prior})),
                               nullptr, pose_of(i));
      if (kind == PositionPriorKind::kGnss) {
        ++num_variable_with_gnss;
      } else {
        ++summary.num_gap_position_priors;
      }
    }
    if (const auto prior = AttitudePrior(options, im)) {
      problem.AddResidualBlock(own(new ceres::AutoDiffCostFunction<OnPose<AttitudePriorCostFunctor>, 3, 7>(
                                   new OnPose<AttitudePriorCostFunctor>{*prior})),
                               nullptr, pose_of(i));
      ++num_variable_with_attitude;
    }
  }
  summary.num_gnss_priors = num_variable_with_gnss;
  summary.num_attitude_priors = num_variable_with_attitude;

  // 3. Terrain residuals on weakly triangulated variable points.
  std::vector<size_t> terrain_points;
  if (options.terrain.enabled && terrain) {
    for (size_t i = 0; i < point_ids.size(); ++i) {
      if (!point_used[i] || config.IsConstantPoint(point_ids[i])) continue;
      const auto residual = TerrainResidual(options, terrain, *rec, rec->point3D(point_ids[i]));
      if (!residual) continue;
      problem.AddResidualBlock(
          own(new ceres::AutoDiffCostFunction<PaddedTerrainResidual, 2, 3>(new PaddedTerrainResidual(*residual))),
          terrain_loss.get(), x_of(i));
      terrain_points.push_back(i);
    }
  }
  summary.num_terrain_residuals = terrain_points.size();

  // Gauge.
  size_t num_constant = 0;
  for (char c : pose_constant) num_constant += c ? 1 : 0;
  summary.num_constant_images = num_constant;
  summary.num_variable_images = pose_ids.size() - num_constant;
  if (!config.constant_poses().empty()) {
    summary.gauge = "constant poses";
  } else if (num_variable_with_gnss >= 3 ||
             (num_variable_with_gnss >= 2 && num_variable_with_attitude >= 1)) {
    summary.gauge = "priors";
  } else if (num_constant > 0) {
    summary.gauge = "constant poses";  // images outside a local window
  } else {
    throw OptionsError("BundleAdjustmentConfig: the gauge is not fixed: no constant pose and only " +
                       std::to_string(num_variable_with_gnss) + " GNSS priors on variable images");
  }
  if (refine_intrinsics) {
    for (size_t c = 0; c < intrinsics.size(); ++c) {
      if (!problem.HasParameterBlock(intrinsics[c].data())) continue;
      if (intrinsics_manifold) problem.SetManifold(intrinsics[c].data(), intrinsics_manifold.get());
    }
    summary.intrinsics_refined = true;
  }

  ceres::Solver::Options solver_options = ToCeresOptions(options.solver, summary.num_variable_images);
  // Schur elimination order: points first, then poses and intrinsics.
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (size_t i = 0; i < point_ids.size(); ++i) {
    if (point_used[i]) ordering->AddElementToGroup(x_of(i), 0);
  }
  for (size_t i = 0; i < pose_ids.size(); ++i) ordering->AddElementToGroup(pose_of(i), 1);
  for (auto& block : intrinsics) {
    if (refine_intrinsics && problem.HasParameterBlock(block.data()))
      ordering->AddElementToGroup(block.data(), 1);
  }
  solver_options.linear_solver_ordering = ordering;
  summary.linear_solver = ceres::LinearSolverTypeToString(solver_options.linear_solver_type);

  StopOnSmallDecrease stop(options.solver.stop_relative_decrease);
  if (options.solver.stop_relative_decrease > 0) solver_options.callbacks.push_back(&stop);
  ceres::Solver::Summary ceres_summary;
  summary.setup_seconds = timer.ElapsedSeconds() - summary.alignment_seconds;
  if (problem.NumResidualBlocks() > 0) ceres::Solve(solver_options, &problem, &ceres_summary);
  summary.preprocessor_seconds = ceres_summary.preprocessor_time_in_seconds;
  summary.evaluation_seconds =
      ceres_summary.residual_evaluation_time_in_seconds + ceres_summary.jacobian_evaluation_time_in_seconds;
  summary.linear_solver_seconds = ceres_summary.linear_solver_time_in_seconds;
  summary.schur_structure = ceres_summary.schur_structure_used;
  const double solved_at = timer.ElapsedSeconds();
  summary.usable = ceres_summary.IsSolutionUsable();
  summary.converged = ceres_summary.termination_type == ceres::CONVERGENCE ||
                      ceres_summary.termination_type == ceres::USER_SUCCESS;
  summary.termination = ceres_summary.message;
  summary.iterations = static_cast<int>(ceres_summary.iterations.size());
  summary.initial_cost = ceres_summary.initial_cost;
  summary.final_cost = ceres_summary.final_cost;

  // Copy back (only a usable solution).
  if (summary.usable) {
    if (refine_intrinsics) {
      for (size_t c = 0; c < intrinsics.size(); ++c) {
        ParamsToIntrinsics(intrinsics[c].data(), &rec->camera(static_cast<camera_t>(c + 1)).model);
      }
    }
    for (size_t i = 0; i < pose_ids.size(); ++i) {
      if (pose_constant[i]) continue;
      Rigid3d& T = rec->image(pose_ids[i]).cam_from_world;
      T.rotation.coeffs() = Eigen::Map<const Eigen::Vector4d>(pose_of(i));
      T.rotation.normalize();
      T.translation = Eigen::Map<const Eigen::Vector3d>(pose_of(i) + 4);
    }
    for (size_t i = 0; i < point_ids.size(); ++i) {
      if (point_used[i]) rec->point3D(point_ids[i]).xyz = Eigen::Map<const Eigen::Vector3d>(x_of(i));
    }
  }

  // Residual statistics after the solve.
  double sum_px = 0;
  size_t n_px = 0;
  for (size_t i = 0; i < point_ids.size(); ++i) {
    if (!point_used[i]) continue;
    const Point3D& point = rec->point3D(point_ids[i]);
    for (const TrackElement& e : point.track) {
      if (!pose_index.count(e.image_id)) continue;
      double err = 0;
      if (rec->ReprojectionError(point, e, &err)) {
        sum_px += err * err;
        ++n_px;
      }
    }
  }
  summary.reprojection_rmse_px = n_px ? std::sqrt(sum_px / n_px) : 0.0;
  double sum_gnss = 0, sum_att = 0;
  for (size_t i = 0; i < pose_ids.size(); ++i) {
    if (pose_constant[i]) continue;
    const Image& im = rec->image(pose_ids[i]);
    const Rigid3d world_from_cam = im.world_from_cam();
    if (options.gnss.enabled && im.prior.has_gnss) {
      const Rigid3d world_from_body = world_from_cam * rec->camera(im.camera_id).body_from_cam.Inverse();
      sum_gnss += (world_from_body * rec->gnss_lever_arm_in_body() - im.prior.antenna_in_world).squaredNorm();
    }
    if (options.attitude.enabled && im.prior.has_pose) {
      const double a =
          RotationDistanceRad(world_from_cam.rotation, im.prior.world_from_cam.rotation) * kDegPerRad;
      sum_att += a * a;
    }
  }
  summary.gnss_residual_rms_m = num_variable_with_gnss ? std::sqrt(sum_gnss / num_variable_with_gnss) : 0.0;
  summary.attitude_residual_rms_deg =
      num_variable_with_attitude ? std::sqrt(sum_att / num_variable_with_attitude) : 0.0;
  double sum_t = 0;
  for (size_t i : terrain_points) {
    const Eigen::Vector3d& x = rec->point3D(point_ids[i]).xyz;
    const double h = terrain(x.x(), x.y());
    if (std::isfinite(h)) sum_t += (x.z() - h) * (x.z() - h);
  }
  summary.terrain_residual_rms_m = terrain_points.empty() ? 0.0 : std::sqrt(sum_t / terrain_points.size());
  summary.seconds = timer.ElapsedSeconds();
  summary.statistics_seconds = summary.seconds - solved_at;
  return summary;
}

std::vector<point3D_t> SelectPointsForBundleAdjustment(const Reconstruction& rec,
                                                       const std::vector<image_t>& images,
                                                       int min_observations_per_image) {
  std::unordered_map<image_t, int> count;
  for (image_t id : images) count[id] = 0;
  std::unordered_set<point3D_t> selected;
  std::vector<point3D_t> out;
  std::vector<std::pair<size_t, point3D_t>> candidates;  // (-track length, id)
  for (image_t id : images) {
    if (count[id] >= min_observations_per_image) continue;
    candidates.clear();
    for (const Point2D& p : rec.image(id).points2D) {
      if (p.HasPoint3D() && !selected.count(p.point3D_id)) {
        candidates.push_back({~rec.point3D(p.point3D_id).track.size(), p.point3D_id});
      }
    }
    std::sort(candidates.begin(), candidates.end());
    for (const auto& [neg_len, pid] : candidates) {
      if (count[id] >= min_observations_per_image) break;
      selected.insert(pid);
      out.push_back(pid);
      for (const TrackElement& e : rec.point3D(pid).track) {
        auto it = count.find(e.image_id);
        if (it != count.end()) ++it->second;
      }
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

size_t RefinePoints(const std::vector<point3D_t>& ids, const BundleAdjustmentOptions& options,
                    const TerrainHeightFn& terrain, int iterations, int num_threads, Reconstruction* rec) {
  const double sigma_px = options.reprojection.keypoint_sigma_px;
  const double loss_scale = options.reprojection.loss_scale_px / sigma_px;  // in whitened units
  const std::unique_ptr<ceres::LossFunction> loss = MakeLoss(options.reprojection.loss, loss_scale);
  const std::unique_ptr<ceres::LossFunction> terrain_loss =
      MakeLoss(options.terrain.loss, options.terrain.loss_scale_sigmas);
  const bool use_terrain = options.terrain.enabled && static_cast<bool>(terrain);
  // IRLS weight of a residual with squared norm s: rho'(s).
  auto weight = [](const ceres::LossFunction* l, double s) {
    if (l == nullptr) return 1.0;
    double rho[3];
    l->Evaluate(s, rho);
    return rho[1];
  };
  std::vector<Point3D*> points;
  points.reserve(ids.size());
  for (point3D_t id : ids) {
    if (rec->ExistsPoint3D(id)) points.push_back(&rec->point3D(id));
  }
  const int n = static_cast<int>(points.size());
  const Reconstruction& crec = *rec;
  std::vector<PinholeOpenCv> pinholes(crec.NumCameras());
  for (size_t c = 0; c < crec.NumCameras(); ++c) pinholes[c] = PinholeOpenCv::Of(crec.cameras()[c].model);
  const double inv_sigma = 1.0 / sigma_px;
  // A second thread only for enough points (the global BA's tens of
  // thousands, not a local window's few thousand: ~1 ms of work, less than
  // the wake-up, and libgomp's worker then spins for milliseconds after the
  // loop, a core taken from the frame prefetch or the other stages).
  // The points are independent: the same bits on any number of threads.
  constexpr int kMinPointsPerThread = 8192;
  const int threads = std::max(1, std::min(num_threads, n / kMinPointsPerThread));
#pragma omp parallel for num_threads(threads) schedule(dynamic, 64)
  for (int i = 0; i < n; ++i) {
    Point3D& point = *points[i];
    const bool weak =
        use_terrain && (options.terrain.max_triangulation_angle_deg >= 180 ||
                        MaxTriangulationAngleDeg(crec, point) < options.terrain.max_triangulation_angle_deg);
    for (int it = 0; it < iterations; ++it) {
      Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      bool ok = true;
      for (const TrackElement& e : point.track) {
        const Image& im = crec.image(e.image_id);
        if ((im.cam_from_world * point.xyz).z() <= 1e-6) {
          ok = false;
          break;
        }
        // ReprojectionErrorCostFunction's residual and point Jacobian (a
        // cost function object per observation allocated Ceres' block-size
        // vector each time: 0.3 M mallocs in road84's global refinement).
        double r[2];
        double J[6];
        EvaluateReprojectionError(pinholes[im.camera_id - 1], im.points2D[e.point2D_idx].xy, inv_sigma,
                                  im.cam_from_world.rotation.coeffs().data(), im.cam_from_world.translation.data(),
                                  point.xyz.data(), r, nullptr, 4, nullptr, 3, J);
        const Eigen::Map<const Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> Jm(J);
        const Eigen::Map<const Eigen::Vector2d> rv(r);
        const double w = weight(loss.get(), rv.squaredNorm());
        H.noalias() += w * Jm.transpose() * Jm;
        g.noalias() += w * Jm.transpose() * rv;
      }
      if (!ok) break;
      if (weak) {
        double h = 0;
        Eigen::Vector2d grad;
        if (TerrainPlaneAt(terrain, point.xyz.x(), point.xyz.y(), options.terrain.gradient_step_m, &h,
                           &grad)) {
          const double r = (point.xyz.z() - h) / options.terrain.sigma_m;
          const Eigen::Vector3d J = Eigen::Vector3d(-grad.x(), -grad.y(), 1.0) / options.terrain.sigma_m;
          const double w = weight(terrain_loss.get(), r * r);
          H.noalias() += w * J * J.transpose();
          g.noalias() += w * J * r;
        }
      }
      Eigen::LDLT<Eigen::Matrix3d> ldlt(H);
      if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-12 * std::max(1.0, H.trace())))
        break;
      const Eigen::Vector3d delta = -ldlt.solve(g);
      if (!delta.allFinite()) break;
      point.xyz += delta;
      if (delta.squaredNorm() < 1e-12) break;
    }
  }
  return points.size();
}

}  // namespace sfm
}  // namespace orthofuse
