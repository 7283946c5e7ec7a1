#include "orthofuse/sfm/incremental_mapper.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <random>
#include <sstream>
#include <unordered_map>

#include "orthofuse/sfm/triangulation.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace sfm {
namespace {

constexpr double kDegPerRad = 180.0 / M_PI;

// Sorted a minus sorted b.
std::vector<point3D_t> Difference(const std::vector<point3D_t>& a, const std::vector<point3D_t>& b) {
  std::vector<point3D_t> d;
  std::set_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(d));
  return d;
}

}  // namespace

const char* RegistrationKindName(RegistrationKind kind) {
  switch (kind) {
    case RegistrationKind::kPnp:
      return "pnp";
    case RegistrationKind::kSeededAtPrior:
      return "seeded";
    case RegistrationKind::kNotRegistered:
      return "not_registered";
  }
  return "unknown";
}

std::string IncrementalMapperOptions::Validate() const {
  std::ostringstream e;
  const std::string t = tracks.Validate();
  const std::string p = registration.pnp.Validate();
  const std::string b = ba.Validate();
  if (num_threads < 1)
    e << "num_threads must be >= 1 (got " << num_threads << ")";
  else if (!t.empty())
    e << "tracks." << t;
  else if (!p.empty())
    e << "registration.pnp." << p;
  else if (registration.min_num_correspondences < 3)
    e << "registration.min_num_correspondences must be >= 3";
  else if (!(registration.max_prior_position_deviation_m > 0)) {
    e << "registration.max_prior_position_deviation_m must be > 0";
  } else if (!(registration.max_prior_position_deviation_sigmas >= 0)) {
    e << "registration.max_prior_position_deviation_sigmas must be >= 0";
  } else if (!(registration.max_prior_rotation_deviation_deg > 0)) {
    e << "registration.max_prior_rotation_deviation_deg must be > 0";
  } else if (registration.min_num_seed_tracks < 1)
    e << "registration.min_num_seed_tracks must be >= 1";
  else if (registration.min_relative_pose_matches < 5)
    e << "registration.min_relative_pose_matches must be >= 5";
  else if (!(triangulation.min_angle_deg > 0))
    e << "triangulation.min_angle_deg must be > 0";
  else if (!(triangulation.max_reprojection_error_px > 0))
    e << "triangulation.max_reprojection_error_px must be > 0";
  else if (triangulation.refine_iterations < 0)
    e << "triangulation.refine_iterations must be >= 0";
  else if (!(triangulation.max_terrain_range_m > 0))
    e << "triangulation.max_terrain_range_m must be > 0";
  else if (local_ba.interval_images < 1)
    e << "local_ba.interval_images must be >= 1";
  else if (local_ba.window_images < 1)
    e << "local_ba.window_images must be >= 1";
  else if (local_ba.max_num_iterations < 1)
    e << "local_ba.max_num_iterations must be >= 1";
  else if (!(local_ba.initial_trust_region_radius > 0))
    e << "local_ba.initial_trust_region_radius must be > 0";
  else if (!(local_ba.stop_relative_decrease >= 0 && local_ba.stop_relative_decrease < 1))
    e << "local_ba.stop_relative_decrease must be in [0, 1)";
  else if (local_ba.observations_per_image < 0)
    e << "local_ba.observations_per_image must be >= 0";
  else if (global_ba.observations_per_image < 0)
    e << "global_ba.observations_per_image must be >= 0";
  else if (global_ba.point_iterations < 1)
    e << "global_ba.point_iterations must be >= 1";
  else if (global_ba.max_num_iterations < 1)
    e << "global_ba.max_num_iterations must be >= 1";
  else if (global_ba.rounds < 1)
    e << "global_ba.rounds must be >= 1";
  else if (!(global_ba.function_tolerance > 0))
    e << "global_ba.function_tolerance must be > 0";
  else if (!(global_ba.initial_trust_region_radius > 0))
    e << "global_ba.initial_trust_region_radius must be > 0";
  else if (!(global_ba.stop_relative_decrease >= 0 && global_ba.stop_relative_decrease < 1))
    e << "global_ba.stop_relative_decrease must be in [0, 1)";
  else if (!(global_ba.min_removed_fraction_for_next_round >= 0 &&
             global_ba.min_removed_fraction_for_next_round < 1))
    e << "global_ba.min_removed_fraction_for_next_round must be in [0, 1)";
  else if (global_ba.min_images_for_self_calibration < 1)
    e << "global_ba.min_images_for_self_calibration must be >= 1";
  else if (global_ba.min_points_for_self_calibration < 1)
    e << "global_ba.min_points_for_self_calibration must be >= 1";
  else if (!(filter.max_reprojection_error_px > 0))
    e << "filter.max_reprojection_error_px must be > 0";
  else if (filter.min_image_observations < 0)
    e << "filter.min_image_observations must be >= 0";
  else if (!b.empty())
    e << "ba." << b;
  return e.str();
}

std::string MapperSummary::Summary() const {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(3);
  s << "registered " << num_registered << " / " << num_images << " frames (" << num_registered_pnp
    << " by PnP, of them " << num_position_only << " position-only; " << num_seeded_at_prior
    << " seeded at the prior), " << unregistered.size() << " flagged unregistered, " << no_gnss_prior.size()
    << " without a GNSS prior\n"
    << "points " << num_points3D << ", observations " << num_observations << ", mean track length "
    << mean_track_length << ", terrain-initialised " << num_terrain_initialised << "\n"
    << (num_relative_predicted + num_chains > 1
            ? "two-view predicted " + std::to_string(num_relative_predicted) + " frames, chains " +
                  std::to_string(num_chains) + "\n"
            : std::string())
    << "reprojection RMSE " << reprojection_rmse_px << " px, GNSS prior residual RMS " << gnss_residual_rms_m
    << " m, attitude prior residual RMS " << attitude_residual_rms_deg << " deg"
    << (self_calibrated ? ", self-calibrated" : "") << "\n"
    << "tracks " << num_tracks << " (" << num_conflicting_tracks << " conflicting split), local BAs "
    << num_local_ba << ", global BA rounds " << num_global_ba_rounds << " (" << global_ba_iterations
    << " iterations)\n"
    << "time: tracks " << tracks_seconds << " s, registration " << registration_seconds
    << " s, triangulation " << triangulation_seconds << " s, local BA " << local_ba_seconds
    << " s, global BA " << global_ba_seconds << " s, total " << total_seconds << " s\n";
  return s.str();
}

std::string MapperSummary::ToJson() const {
  std::ostringstream j;
  j.precision(10);
  auto ids = [](const std::vector<image_t>& v) {
    std::ostringstream o;
    o << "[";
    for (size_t i = 0; i < v.size(); ++i) o << (i ? ", " : "") << v[i];
    o << "]";
    return o.str();
  };
  std::string note;
  for (char c : self_calibration_note) {
    if (c == '"' || c == '\\') note += '\\';
    note += c;
  }
  j << "{\n"
    << "  \"frames\": " << num_images << ",\n"
    << "  \"registered_frames\": " << num_registered << ",\n"
    << "  \"registered_by_pnp\": " << num_registered_pnp << ",\n"
    << "  \"position_only\": " << num_position_only << ",\n"
    << "  \"two_view_predicted\": " << num_relative_predicted << ",\n"
    << "  \"chains\": " << num_chains << ",\n"
    << "  \"seeded_at_prior\": " << num_seeded_at_prior << ",\n"
    << "  \"unregistered_frames\": " << ids(unregistered) << ",\n"
    << "  \"frames_without_gnss_prior\": " << ids(no_gnss_prior) << ",\n"
    << "  \"points\": " << num_points3D << ",\n"
    << "  \"observations\": " << num_observations << ",\n"
    << "  \"terrain_initialised_points\": " << num_terrain_initialised << ",\n"
    << "  \"mean_track_length\": " << mean_track_length << ",\n"
    << "  \"reprojection_rmse_px\": " << reprojection_rmse_px << ",\n"
    << "  \"gnss_prior_residual_rms_m\": " << gnss_residual_rms_m << ",\n"
    << "  \"attitude_prior_residual_rms_deg\": " << attitude_residual_rms_deg << ",\n"
    << "  \"self_calibrated\": " << (self_calibrated ? "true" : "false") << ",\n"
    << "  \"self_calibration_note\": \"" << note << "\",\n"
    << "  \"tracks\": " << num_tracks << ",\n"
    << "  \"conflicting_tracks\": " << num_conflicting_tracks << ",\n"
    << "  \"local_bundle_adjustments\": " << num_local_ba << ",\n"
    << "  \"global_ba_gauge\": \"" << last_global_ba.gauge << "\",\n"
    << "  \"seconds\": {\"tracks\": " << tracks_seconds << ", \"registration\": " << registration_seconds
    << ", \"triangulation\": " << triangulation_seconds << ", \"local_ba\": " << local_ba_seconds
    << ", \"global_ba\": " << global_ba_seconds << ", \"total\": " << total_seconds << "}\n"
    << "}\n";
  return j.str();
}

struct IncrementalMapper::State {
  const IncrementalMapperOptions& o;
  const TerrainHeightFn& terrain;
  Reconstruction* rec;
  TrackSet tracks;
  std::vector<point3D_t> track_point;                    // per track
  std::vector<std::vector<Eigen::Vector2d>> normalized;  // per image, per point2D
  std::vector<image_t> registered_order;
  MapperSummary summary;
  int since_local_ba = 0;
  Eigen::Vector3d prior_offset = Eigen::Vector3d::Zero();  // model - prior camera centre, m
  image_t last_pnp = kInvalidImageId;
  const std::vector<matching::PairMatches>* matches = nullptr;
  std::vector<image_t> chain;  // registered frames of the current chain (relative_pose_seeding)
  std::vector<int> chain_of;   // per image, the chain it was registered in (-1: none)
  bool chain_joined = false;   // the current chain was predicted from an older chain's frame

  // Moves the current chain (its frames and the points they see) by the
  // similarity that best fits its camera centres onto their priors: yaw,
  // scale and shift about the vertical, then the tilt along the chain's main
  // horizontal direction (heights off the GPS growing along the strip). A
  // chain inherits the attitude error of the frame it started from (senseFly
  // heading vs the crabbing camera: ~13 deg on seneca), which the relative
  // poses carry down the strip, and the scale of the GPS baseline of its
  // first pair (metres of noise on tens of metres). No roll about the strip:
  // the centres of a straight strip do not fix it. Each part is applied only
  // once the GPS fixes it within kMaxChainYawSigmaDeg, and only while the
  // chain has not joined an older one.
  void AlignChain() {
    constexpr double kMaxChainYawSigmaDeg = 5.0;
    if (chain_joined) return;
    std::vector<Eigen::Vector3d> src, dst;
    std::vector<double> sigma_h;
    for (image_t id : chain) {
      const Image& im = rec->image(id);
      if (!im.registered || !im.prior.has_pose || !im.prior.has_gnss) continue;
      src.push_back(im.ProjectionCenter());
      dst.push_back(im.prior.world_from_cam.translation);
      sigma_h.push_back(
          std::sqrt(std::max(im.prior.antenna_covariance(0, 0), im.prior.antenna_covariance(1, 1))));
    }
    if (src.size() < 3) return;
    Eigen::Vector3d ms = Eigen::Vector3d::Zero(), md = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < src.size(); ++i) {
      ms += src[i];
      md += dst[i];
    }
    ms /= src.size();
    md /= dst.size();
    double sxx = 0, re = 0, im_part = 0;
    for (size_t i = 0; i < src.size(); ++i) {
      const Eigen::Vector2d a = (src[i] - ms).head<2>(), b = (dst[i] - md).head<2>();
      sxx += a.squaredNorm();
      re += a.x() * b.x() + a.y() * b.y();
      im_part += a.x() * b.y() - a.y() * b.x();
    }
    std::nth_element(sigma_h.begin(), sigma_h.begin() + sigma_h.size() / 2, sigma_h.end());
    const double yaw_sigma_deg = sigma_h[sigma_h.size() / 2] / std::sqrt(sxx) * kDegPerRad;
    if (yaw_sigma_deg > kMaxChainYawSigmaDeg) return;
    const double yaw = std::atan2(im_part, re);
    const double scale = std::hypot(re, im_part) / sxx;
    if (!(scale > 0.5 && scale < 2.0)) return;
    const Eigen::Quaterniond rz(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
    // The tilt along the chain's main horizontal direction u (a pitch of the
    // chain shows as heights off the GPS growing along u), when observable:
    // rotation about u x z.
    Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
    for (const Eigen::Vector3d& c : src) {
      const Eigen::Vector2d a = (rz * (c - ms)).head<2>();
      scatter += a * a.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(scatter);
    const Eigen::Vector3d u(eig.eigenvectors()(0, 1), eig.eigenvectors()(1, 1), 0.0);
    double sss = 0, ssz = 0;
    for (size_t i = 0; i < src.size(); ++i) {
      const Eigen::Vector3d a = scale * (rz * (src[i] - ms));
      const double along = a.dot(u);
      sss += along * along;
      ssz += along * ((dst[i] - md).z() - a.z());
    }
    Eigen::Quaterniond rt = Eigen::Quaterniond::Identity();
    double tilt_deg = 0;
    // Vertical GPS sigma ~ 5/3 of the horizontal one (the photo priors).
    if (sss > 0 &&
        sigma_h[sigma_h.size() / 2] * 5.0 / 3.0 / std::sqrt(sss) * kDegPerRad <= kMaxChainYawSigmaDeg) {
      const double tilt = std::atan(ssz / sss);
      tilt_deg = tilt * kDegPerRad;
      rt = Eigen::Quaterniond(Eigen::AngleAxisd(tilt, u.cross(Eigen::Vector3d::UnitZ()).normalized()));
    }
    const Eigen::Quaterniond r = rt * rz;
    auto move = [&](const Eigen::Vector3d& x) -> Eigen::Vector3d { return scale * (r * (x - ms)) + md; };
    std::vector<point3D_t> points = PointsSeenBy(chain);
    for (point3D_t pid : points) rec->point3D(pid).xyz = move(rec->point3D(pid).xyz);
    for (image_t id : chain) {
      Image& im = rec->image(id);
      if (!im.registered) continue;
      const Rigid3d world_from_cam = im.world_from_cam();
      im.cam_from_world = Rigid3d(r * world_from_cam.rotation, move(world_from_cam.translation)).Inverse();
    }
    ORTHOFUSE_LOG(kDebug, "sfm: chain of " << chain.size() << " frames aligned to the priors: yaw "
                                           << yaw * kDegPerRad << " deg (sigma " << yaw_sigma_deg
                                           << " deg), tilt " << tilt_deg << " deg, scale " << scale);
    UpdatePriorOffset();
  }
  std::vector<std::vector<size_t>> pairs_of;  // per image, indices of its verified pairs in *matches

  // The pose of `id` predicted from the verified relative pose of its pair
  // with the registered frame it shares the most matches with, the baseline
  // scaled by the prior camera centres (relative_pose_seeding).
  bool RelativePrediction(image_t id, Rigid3d* cam_from_world, double* baseline_out_m) {
    const Image& im = rec->image(id);
    if (!im.prior.has_pose) return false;
    size_t best = 0, best_count = 0;
    image_t best_other = 0;
    for (size_t k : pairs_of[id]) {
      const matching::PairMatches& p = (*matches)[k];
      const image_t other = p.frame_a == id ? p.frame_b : p.frame_a;
      const Image& o_im = rec->image(other);
      if (!o_im.registered || !o_im.prior.has_pose) continue;
      if (p.matches.size() > best_count || (p.matches.size() == best_count && other > best_other)) {
        best_count = p.matches.size();
        best = k;
        best_other = other;
      }
    }
    if (best_count < static_cast<size_t>(o.registration.min_relative_pose_matches)) return false;
    const matching::PairMatches& p = (*matches)[best];
    const Image& o_im = rec->image(best_other);
    if (!chain.empty() && chain_of[best_other] != chain_of[chain.front()]) chain_joined = true;
    const double baseline_m =
        (im.prior.world_from_cam.translation - o_im.prior.world_from_cam.translation).norm();
    if (!(baseline_m > 1e-3) || !(p.b_from_a_direction.norm() > 0.5)) return false;
    const Rigid3d b_from_a(Eigen::Quaterniond(p.b_from_a_rotation),
                           p.b_from_a_direction.normalized() * baseline_m);
    const Rigid3d id_from_other = p.frame_b == id ? b_from_a : b_from_a.Inverse();
    *cam_from_world = id_from_other * o_im.cam_from_world;
    *baseline_out_m = baseline_m;
    return true;
  }

  void UpdatePriorOffset() {
    if (last_pnp == kInvalidImageId) return;
    const Image& im = rec->image(last_pnp);
    if (im.registered && im.prior.has_pose) {
      prior_offset = im.ProjectionCenter() - im.prior.world_from_cam.translation;
    }
  }

  State(const IncrementalMapperOptions& options, const TerrainHeightFn& t, Reconstruction* r)
      : o(options), terrain(t), rec(r) {}

  point3D_t PointOfTrack(track_t t) {
    point3D_t& id = track_point[t];
    if (id != kInvalidPoint3DId && !rec->ExistsPoint3D(id)) id = kInvalidPoint3DId;
    return id;
  }

  BundleAdjustmentOptions BaOptions(int max_iterations) const {
    BundleAdjustmentOptions b = o.ba;
    b.solver.max_num_iterations = max_iterations;
    b.solver.num_threads = o.num_threads;
    return b;
  }

  // Initial pose: the prior shifted by the model-minus-prior offset of the
  // last frame registered by PnP, else the last registered image.
  bool InitialPose(image_t id, Rigid3d* pose) const {
    const Image& im = rec->image(id);
    if (im.prior.has_pose) {
      Rigid3d world_from_cam = im.prior.world_from_cam;
      world_from_cam.translation += prior_offset;
      *pose = world_from_cam.Inverse();
      return true;
    }
    for (auto it = registered_order.rbegin(); it != registered_order.rend(); ++it) {
      *pose = rec->image(*it).cam_from_world;
      return true;
    }
    return false;
  }

  RegistrationKind RegisterImage(image_t id) {
    Image& im = rec->image(id);
    const Camera& cam = rec->camera(im.camera_id);
    Rigid3d initial;
    if (!InitialPose(id, &initial)) return RegistrationKind::kNotRegistered;
    bool predicted = false;
    double predicted_baseline_m = 0;
    if (o.registration.relative_pose_seeding && !registered_order.empty()) {
      predicted = RelativePrediction(id, &initial, &predicted_baseline_m);
      if (predicted) ++summary.num_relative_predicted;
    }
    im.cam_from_world = initial;

    // 2D-3D correspondences through the tracks.
    std::vector<Eigen::Vector2d> xs;
    std::vector<Eigen::Vector3d> Xs;
    std::vector<std::pair<point2D_t, point3D_t>> which;
    for (point2D_t k = 0; k < im.points2D.size(); ++k) {
      const track_t t = im.points2D[k].track_id;
      if (t == kInvalidTrackId) continue;
      const point3D_t pid = PointOfTrack(t);
      if (pid == kInvalidPoint3DId) continue;
      xs.push_back(normalized[id][k]);
      Xs.push_back(rec->point3D(pid).xyz);
      which.push_back({k, pid});
    }
    if (xs.size() >= static_cast<size_t>(o.registration.min_num_correspondences)) {
      std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + id);
      const double focal = 0.5 * (cam.model.fx + cam.model.fy);
      const AbsolutePoseResult r = EstimateAbsolutePose(xs, Xs, initial, focal, o.registration.pnp, &rng);
      const double dp = (r.cam_from_world.Inverse().translation - initial.Inverse().translation).norm();
      const double dr = RotationDistanceRad(r.cam_from_world.rotation, initial.rotation) * kDegPerRad;
      double max_dp = o.registration.max_prior_position_deviation_m;
      if (im.prior.has_gnss) {
        const double sigma = std::sqrt(im.prior.antenna_covariance.diagonal().maxCoeff());
        max_dp = std::max(max_dp, o.registration.max_prior_position_deviation_sigmas * sigma);
      }
      // A prediction's baseline has the scale of the GPS, not of the model.
      max_dp += predicted_baseline_m;
      AbsolutePoseResult accepted = r;
      bool ok = r.success && dp <= max_dp && dr <= o.registration.max_prior_rotation_deviation_deg;
      if (!ok && o.registration.position_only_fallback) {
        // A 6-dof solution far from the prior (the tilt-shift ambiguity of
        // nadir views): the position alone at the fused attitude.
        ORTHOFUSE_LOG(kDebug, "sfm: frame " << id << " PnP rejected (" << r.num_inliers << " / " << xs.size()
                                            << " inliers, " << dp << " m / " << dr
                                            << " deg from the prior); trying the position alone");
        accepted = EstimateAbsolutePosition(xs, Xs, initial, focal, o.registration.pnp);
        const double dp2 =
            (accepted.cam_from_world.Inverse().translation - initial.Inverse().translation).norm();
        ok = accepted.success && dp2 <= max_dp;
        if (ok) ++summary.num_position_only;
      }
      if (ok) {
        const AbsolutePoseResult& r = accepted;
        im.cam_from_world = r.cam_from_world;
        rec->RegisterImage(id);
        for (size_t i = 0; i < which.size(); ++i) {
          if (r.inlier_mask[i]) rec->AddObservation(which[i].second, {id, which[i].first});
        }
        last_pnp = id;
        UpdatePriorOffset();
        return RegistrationKind::kPnp;
      }
      ORTHOFUSE_LOG(kDebug, "sfm: frame " << id << " PnP failed (" << r.num_inliers << " / " << xs.size()
                                          << " inliers, " << dp << " m / " << dr << " deg from the prior)");
    }
    // Seed at the prior if it shares enough tracks with the model.
    size_t ties = 0;
    const bool first = registered_order.empty();
    for (const Point2D& p : im.points2D) {
      if (p.track_id == kInvalidTrackId) continue;
      if (first) {
        ++ties;
        continue;
      }
      for (const TrackElement& e : tracks.tracks[p.track_id].elements) {
        if (e.image_id != id && rec->image(e.image_id).registered) {
          ++ties;
          break;
        }
      }
    }
    bool new_chain = first;
    if (o.registration.relative_pose_seeding && !first && !predicted &&
        ties < static_cast<size_t>(o.registration.min_num_seed_tracks)) {
      // The chain broke (no registered frame shares enough with this one):
      // a new chain starts here at the shifted prior if the frame has tracks.
      ties = 0;
      for (const Point2D& p : im.points2D) ties += p.track_id != kInvalidTrackId ? 1 : 0;
      new_chain = true;
    }
    if (ties >= static_cast<size_t>(o.registration.min_num_seed_tracks)) {
      rec->RegisterImage(id);
      im.flags |= kFlagSeededAtPrior;
      if (new_chain) {
        ++summary.num_chains;
        chain.clear();
        chain_joined = false;
      }
      return RegistrationKind::kSeededAtPrior;
    }
    return RegistrationKind::kNotRegistered;
  }

  double ReprojectionErrorPx(const TrackElement& e, const Eigen::Vector3d& X) const {
    const Image& im = rec->image(e.image_id);
    Eigen::Vector2d px;
    if (!ProjectToImage(rec->camera(im.camera_id).model, im.cam_from_world, X, &px)) {
      return std::numeric_limits<double>::infinity();
    }
    return (px - im.points2D[e.point2D_idx].xy).norm();
  }

  // Triangulates track t from its observations in registered images.
  void TriangulateTrack(track_t t) {
    std::vector<TrackElement> elements;
    for (const TrackElement& e : tracks.tracks[t].elements) {
      const Image& im = rec->image(e.image_id);
      if (im.registered && !im.points2D[e.point2D_idx].HasPoint3D()) elements.push_back(e);
    }
    if (elements.size() < 2) return;
    const double max_err = o.triangulation.max_reprojection_error_px;
    Eigen::Vector3d X;
    std::vector<Rigid3d> cams;
    std::vector<Eigen::Vector2d> xs;
    bool ok = false;
    while (elements.size() >= 2) {
      cams.clear();
      xs.clear();
      for (const TrackElement& e : elements) {
        cams.push_back(rec->image(e.image_id).cam_from_world);
        xs.push_back(normalized[e.image_id][e.point2D_idx]);
      }
      if (!TriangulateMultiView(cams, xs, o.triangulation.refine_iterations, &X)) break;
      size_t worst = 0;
      double worst_err = -1;
      for (size_t i = 0; i < elements.size(); ++i) {
        const double err = ReprojectionErrorPx(elements[i], X);
        if (err > worst_err) {
          worst_err = err;
          worst = i;
        }
      }
      if (worst_err <= max_err) {
        ok = true;
        break;
      }
      elements.erase(elements.begin() + worst);
    }
    double max_angle = 0;
    if (ok) {
      for (size_t i = 0; i < elements.size(); ++i) {
        const Eigen::Vector3d ci = rec->image(elements[i].image_id).ProjectionCenter();
        for (size_t j = i + 1; j < elements.size(); ++j) {
          max_angle = std::max(
              max_angle, TriangulationAngleDeg(ci, rec->image(elements[j].image_id).ProjectionCenter(), X));
        }
      }
    }
    bool on_terrain = false;
    if (!ok || max_angle < o.triangulation.min_angle_deg) {
      // Weak (or failed) triangulation: the radar terrain gives the depth
      // along the newest observation's ray, if every observation agrees.
      if (!(o.triangulation.terrain_for_weak_points && terrain)) return;
      if (!ok) {
        elements.clear();
        for (const TrackElement& e : tracks.tracks[t].elements) {
          const Image& im = rec->image(e.image_id);
          if (im.registered && !im.points2D[e.point2D_idx].HasPoint3D()) elements.push_back(e);
        }
      }
      const TrackElement& newest = elements.back();
      const Image& im = rec->image(newest.image_id);
      const Eigen::Vector2d& n = normalized[newest.image_id][newest.point2D_idx];
      const Eigen::Vector3d ray = im.cam_from_world.rotation.conjugate() * Eigen::Vector3d(n.x(), n.y(), 1.0);
      Eigen::Vector3d hit;
      if (!IntersectTerrain(terrain, im.ProjectionCenter(), ray, o.triangulation.max_terrain_range_m, &hit))
        return;
      std::vector<TrackElement> agreeing;
      for (const TrackElement& e : elements) {
        if (ReprojectionErrorPx(e, hit) <= max_err) agreeing.push_back(e);
      }
      if (agreeing.size() < 2) return;
      elements.swap(agreeing);
      X = hit;
      on_terrain = true;
    }
    const point3D_t pid = rec->AddPoint3D(X, elements, t);
    track_point[t] = pid;
    if (on_terrain) ++summary.num_terrain_initialised;
  }

  void Triangulate(image_t id) {
    const Image& im = rec->image(id);
    for (point2D_t k = 0; k < im.points2D.size(); ++k) {
      const Point2D& p = im.points2D[k];
      if (p.track_id == kInvalidTrackId || p.HasPoint3D()) continue;
      if (PointOfTrack(p.track_id) != kInvalidPoint3DId) continue;  // a PnP outlier of an existing point
      TriangulateTrack(p.track_id);
    }
  }

  // Removes observations with a reprojection error above the threshold (or
  // behind the camera) among the given points; returns how many.
  size_t FilterPoints(const std::vector<point3D_t>& ids) {
    const double max_err = o.filter.max_reprojection_error_px;
    std::vector<TrackElement> bad;
    for (point3D_t pid : ids) {
      if (!rec->ExistsPoint3D(pid)) continue;
      const Point3D& point = rec->point3D(pid);
      for (const TrackElement& e : point.track) {
        double err = 0;
        if (!rec->ReprojectionError(point, e, &err) || err > max_err) bad.push_back(e);
      }
    }
    for (const TrackElement& e : bad) rec->DeleteObservation(e.image_id, e.point2D_idx);
    return bad.size();
  }

  std::vector<point3D_t> PointsSeenBy(const std::vector<image_t>& images) const {
    std::vector<point3D_t> ids;
    for (image_t id : images) {
      for (const Point2D& p : rec->image(id).points2D) {
        if (p.HasPoint3D()) ids.push_back(p.point3D_id);
      }
    }
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    return ids;
  }

  void LocalBa() {
    Timer timer;
    const size_t n = std::min(registered_order.size(), static_cast<size_t>(o.local_ba.window_images));
    const std::vector<image_t> window(registered_order.end() - n, registered_order.end());
    BundleAdjustmentConfig config;
    for (image_t id : window) {
      config.AddImage(id);
      if (HeldFixed(id)) config.SetConstantPose(id);
    }
    const std::vector<point3D_t> seen = PointsSeenBy(window);
    const std::vector<point3D_t> subset =
        o.local_ba.observations_per_image > 0
            ? SelectPointsForBundleAdjustment(*rec, window, o.local_ba.observations_per_image)
            : seen;
    config.RestrictToPoints(subset);
    // The older frames that see the most of these points enter with their
    // poses held constant (at most max_constant_images: the cost of a
    // window stays flat however many strips overlap it).
    std::unordered_map<image_t, int> shared;
    for (point3D_t pid : subset) {
      for (const TrackElement& e : rec->point3D(pid).track) {
        if (!config.HasImage(e.image_id) && rec->image(e.image_id).registered) ++shared[e.image_id];
      }
    }
    std::vector<std::pair<int, image_t>> outside;
    for (const auto& [id, count] : shared) outside.push_back({-count, id});
    std::sort(outside.begin(), outside.end());
    if (outside.size() > static_cast<size_t>(o.local_ba.max_constant_images)) {
      outside.resize(o.local_ba.max_constant_images);
    }
    for (const auto& [count, id] : outside) {
      config.AddImage(id);
      config.SetConstantPose(id);
    }
    // Without older frames and with too few priors in the window (e.g. the
    // first frames in a GNSS gap), the oldest frame of the window holds the gauge.
    size_t gnss = 0;
    for (image_t id : window) gnss += rec->image(id).prior.has_gnss ? 1 : 0;
    if (gnss < 3 && outside.empty()) config.SetConstantPose(window.front());
    BundleAdjustmentOptions ba = BaOptions(o.local_ba.max_num_iterations);
    ba.solver.initial_trust_region_radius = o.local_ba.initial_trust_region_radius;
    ba.solver.stop_relative_decrease = o.local_ba.stop_relative_decrease;
    const double select_s = timer.ElapsedSeconds();
    const BundleAdjustmentSummary s = BundleAdjust(config, ba, terrain, rec);
    Timer step;
    if (subset.size() < seen.size()) RefinePoints(Difference(seen, subset), ba, terrain, 3, o.num_threads, rec);
    const double refine_s = step.ElapsedSeconds();
    step.Restart();
    const size_t removed = FilterPoints(seen);
    ORTHOFUSE_LOG(kDebug, "sfm: local: select " << select_s << " s, refine " << refine_s << " s, filter "
                                                << step.ElapsedSeconds() << " s (" << removed << " removed); "
                                                << s.Summary());
    UpdatePriorOffset();
    ++summary.num_local_ba;
    summary.local_ba_seconds += timer.ElapsedSeconds();
  }

  // RunWarmStarted's held_fixed: frame `id` keeps its known pose in the global BA.
  bool HeldFixed(image_t id) const {
    return held_fixed != nullptr && known != nullptr && id < held_fixed->size() && (*held_fixed)[id] &&
           id < known->size() && (*known)[id];
  }

  void GlobalBa() {
    Timer timer;
    std::vector<image_t> ids, held;  // free / held fixed registered frames
    for (image_t id : rec->RegisteredImageIds()) (HeldFixed(id) ? held : ids).push_back(id);
    if (ids.empty() && held.empty()) return;
    summary.num_held_fixed = held.size();
    BundleAdjustmentConfig config;
    for (image_t id : ids) config.AddImage(id);
    // With held frames, only the points the free frames see enter (the
    // subset below, or all of those), and the held frames observing them
    // are constants: the problem is the free frames' neighbourhood.
    const auto add_held_observers = [&](const std::vector<point3D_t>& points) {
      for (point3D_t pid : points) {
        for (const TrackElement& e : rec->point3D(pid).track) {
          if (!config.HasImage(e.image_id) && HeldFixed(e.image_id) && rec->image(e.image_id).registered) {
            config.AddImage(e.image_id);
            config.SetConstantPose(e.image_id);
          }
        }
      }
    };
    const IntrinsicsRefinement& sc = o.global_ba.self_calibration;
    if (sc.Any() && !held.empty()) {
      summary.self_calibration_note = "frames held fixed (bounded warm start): intrinsics kept";
    } else if (sc.Any()) {
      if (ids.size() < static_cast<size_t>(o.global_ba.min_images_for_self_calibration)) {
        summary.self_calibration_note = "too few registered frames for self-calibration";
      } else if (rec->NumPoints3D() < static_cast<size_t>(o.global_ba.min_points_for_self_calibration)) {
        summary.self_calibration_note = "too few points for self-calibration";
      } else {
        config.intrinsics = sc;
        if (sc.focal_length && !terrain) {
          config.intrinsics.focal_length = false;
          summary.self_calibration_note =
              "focal length kept: without the terrain it trades against the depth of the ground";
        }
      }
    }
    size_t gnss = 0;
    for (image_t id : ids) gnss += rec->image(id).prior.has_gnss ? 1 : 0;
    // No georeference: the first frame holds the gauge (held frames hold it when there are any).
    if (gnss < 3 && held.empty()) config.SetConstantPose(ids.front());
    BundleAdjustmentOptions ba = BaOptions(o.global_ba.max_num_iterations);
    ba.solver.function_tolerance = o.global_ba.function_tolerance;
    ba.solver.initial_trust_region_radius = o.global_ba.initial_trust_region_radius;
    ba.solver.stop_relative_decrease = o.global_ba.stop_relative_decrease;
    // Nadir frames at a constant height above ground see the same image for
    // (f, ground depth) and (f (1 + e), depth (1 + e)): the GNSS fixes the
    // cameras but not the ground. The terrain on every point does.
    if (config.intrinsics.focal_length) ba.terrain.max_triangulation_angle_deg = 180;
    // Every point first refined at the current poses (structure only, each
    // point apart, on num_threads threads: ~10 ms on road84). A warm-started
    // run triangulates points from the known poses with no BA after, and the
    // global BA spent an iteration moving them (road84 warm-started from its
    // own solution: 4 -> 3 iterations, global BA 0.73 -> 0.41 s; the cold
    // run keeps its 4).
    RefinePoints(rec->Point3DIds(), ba, terrain, o.global_ba.point_iterations, o.num_threads, rec);
    for (int round = 0; round < o.global_ba.rounds && !ids.empty(); ++round) {
      Timer step;
      const std::vector<point3D_t> all = rec->Point3DIds();
      std::vector<point3D_t> subset;
      if (o.global_ba.observations_per_image > 0) {
        subset = SelectPointsForBundleAdjustment(*rec, ids, o.global_ba.observations_per_image);
        config.RestrictToPoints(subset);
      } else if (!held.empty()) {
        subset = PointsSeenBy(ids);
        config.RestrictToPoints(subset);
      }
      if (!held.empty()) add_held_observers(subset);
      const double select_s = step.ElapsedSeconds();
      summary.last_global_ba = BundleAdjust(config, ba, terrain, rec);
      ++summary.num_global_ba_rounds;
      summary.global_ba_iterations += summary.last_global_ba.iterations;
      step.Restart();
      if (o.global_ba.observations_per_image > 0 || !held.empty()) {
        RefinePoints(Difference(all, subset), ba, terrain, o.global_ba.point_iterations, o.num_threads, rec);
      }
      const double refine_s = step.ElapsedSeconds();
      step.Restart();
      const size_t observations = rec->ComputeNumObservations();
      const size_t removed = FilterPoints(all);
      ORTHOFUSE_LOG(kDebug, "sfm: global round " << round << ": select " << select_s << " s, refine " << refine_s
                                                 << " s, filter " << step.ElapsedSeconds() << " s (" << removed
                                                 << " of " << observations << " observations removed); "
                                                 << summary.last_global_ba.Summary());
      if (removed == 0) break;
      if (summary.last_global_ba.converged &&
          static_cast<double>(removed) <= o.global_ba.min_removed_fraction_for_next_round * observations)
        break;
    }
    summary.self_calibrated = config.intrinsics.Any();
    summary.global_ba_seconds += timer.ElapsedSeconds();
  }

  // ---- Warm start (RunWarmStarted) ----------------------------------------
  const std::vector<std::optional<Rigid3d>>* known = nullptr;
  const std::vector<bool>* held_fixed = nullptr;

  // If frame `id` has a known pose: registers it there (no PnP, no local BA
  // count), adds its keypoints' observations to the existing points of their
  // tracks that reproject within the triangulation threshold, triangulates
  // the tracks it completes, and returns true. Else false (Run registers it).
  bool RegisterKnownPose(image_t id) {
    if (known == nullptr || id >= known->size() || !(*known)[id]) return false;
    Timer timer;
    Image& im = rec->image(id);
    im.cam_from_world = (*known)[id]->Inverse();
    rec->RegisterImage(id);
    const double max_err = o.triangulation.max_reprojection_error_px;
    for (point2D_t k = 0; k < im.points2D.size(); ++k) {
      const track_t t = im.points2D[k].track_id;
      if (t == kInvalidTrackId || im.points2D[k].HasPoint3D()) continue;
      const point3D_t pid = PointOfTrack(t);
      if (pid == kInvalidPoint3DId) continue;
      if (ReprojectionErrorPx({id, k}, rec->point3D(pid).xyz) <= max_err) rec->AddObservation(pid, {id, k});
    }
    summary.registration_seconds += timer.ElapsedSeconds();
    summary.kind[id] = RegistrationKind::kSeededAtPrior;
    ++summary.num_warm_started;
    registered_order.push_back(id);
    timer.Restart();
    Triangulate(id);
    summary.triangulation_seconds += timer.ElapsedSeconds();
    // The next frame's PnP starts from its prior shifted like this frame's.
    last_pnp = id;
    UpdatePriorOffset();
    return true;
  }
};

IncrementalMapper::IncrementalMapper(const IncrementalMapperOptions& options, TerrainHeightFn terrain)
    : options_(options), terrain_(std::move(terrain)) {}
IncrementalMapper::~IncrementalMapper() = default;

MapperSummary IncrementalMapper::Run(const std::vector<matching::PairMatches>& matches, Reconstruction* rec) {
  ORTHOFUSE_CHECK(rec != nullptr, "null reconstruction");
  const std::string problem = options_.Validate();
  if (!problem.empty()) throw OptionsError("IncrementalMapperOptions: " + problem);
  if (rec->NumRegisteredImages() != 0 || rec->NumPoints3D() != 0) {
    throw InputError("<reconstruction>", 0, "the mapper needs a fresh reconstruction (no registered images)");
  }
  Timer total;
  State st(options_, terrain_, rec);
  st.known = known_;
  st.held_fixed = held_fixed_;
  MapperSummary& sum = st.summary;
  st.matches = &matches;
  st.chain_of.assign(rec->NumImages(), -1);
  st.pairs_of.resize(rec->NumImages());
  for (size_t k = 0; k < matches.size(); ++k) {
    const matching::PairMatches& p = matches[k];
    if (!p.verified || p.frame_a >= rec->NumImages() || p.frame_b >= rec->NumImages()) continue;
    st.pairs_of[p.frame_a].push_back(k);
    st.pairs_of[p.frame_b].push_back(k);
  }
  sum.num_images = rec->NumImages();
  sum.kind.assign(rec->NumImages(), RegistrationKind::kNotRegistered);

  // 1. Tracks.
  {
    Timer timer;
    std::vector<size_t> num_keypoints(rec->NumImages());
    for (size_t i = 0; i < rec->NumImages(); ++i)
      num_keypoints[i] = rec->image(static_cast<image_t>(i)).points2D.size();
    st.tracks = BuildTracks(num_keypoints, matches, options_.tracks);
    st.track_point.assign(st.tracks.tracks.size(), kInvalidPoint3DId);
    for (track_t t = 0; t < st.tracks.tracks.size(); ++t) {
      for (const TrackElement& e : st.tracks.tracks[t].elements) {
        rec->image(e.image_id).points2D[e.point2D_idx].track_id = t;
      }
    }
    sum.num_tracks = st.tracks.tracks.size();
    sum.num_conflicting_tracks = st.tracks.num_conflicting_components;
    // Undistorted normalised coordinates of the tracked keypoints.
    st.normalized.resize(rec->NumImages());
    const int n = static_cast<int>(rec->NumImages());
#pragma omp parallel for num_threads(options_.num_threads) schedule(dynamic, 1)
    for (int i = 0; i < n; ++i) {
      const Image& im = rec->image(static_cast<image_t>(i));
      const CameraModel& cam = rec->camera(im.camera_id).model;
      std::vector<Eigen::Vector2d>& out = st.normalized[i];
      out.assign(im.points2D.size(), Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN()));
      for (size_t k = 0; k < im.points2D.size(); ++k) {
        if (im.points2D[k].track_id != kInvalidTrackId) out[k] = cam.PixelToNormalized(im.points2D[k].xy);
      }
    }
    sum.tracks_seconds = timer.ElapsedSeconds();
  }

  // 2-4. Sequential registration, triangulation, local BA.
  sum.frame_seconds.assign(rec->NumImages(), 0.0);
  for (image_t id = 0; id < rec->NumImages(); ++id) {
    const Timer frame_timer;
    if (st.RegisterKnownPose(id)) {  // RunWarmStarted
      sum.frame_seconds[id] = frame_timer.ElapsedSeconds();
      continue;
    }
    Timer timer;
    const RegistrationKind kind = st.RegisterImage(id);
    sum.registration_seconds += timer.ElapsedSeconds();
    sum.kind[id] = kind;
    if (kind == RegistrationKind::kNotRegistered) {
      ORTHOFUSE_LOG(kInfo, "sfm: frame " << id << " (" << rec->image(id).name
                                         << ") could not be registered; it keeps its prior pose");
      continue;
    }
    if (kind == RegistrationKind::kPnp)
      ++sum.num_registered_pnp;
    else
      ++sum.num_seeded_at_prior;
    st.registered_order.push_back(id);
    timer.Restart();
    st.Triangulate(id);
    sum.triangulation_seconds += timer.ElapsedSeconds();
    if (options_.registration.relative_pose_seeding) {
      st.chain.push_back(id);
      st.chain_of[id] = static_cast<int>(sum.num_chains);
      const size_t n = st.chain.size();
      if (n == 3 || n == 4 || n == 6 || n == 8 || n == 11 || n == 16 || n == 23 || n == 32 || n == 45 ||
          n == 64)
        st.AlignChain();
    }
    if (options_.local_ba.enabled && ++st.since_local_ba >= options_.local_ba.interval_images &&
        rec->NumPoints3D() > 0) {
      st.LocalBa();
      st.since_local_ba = 0;
    }
    sum.frame_seconds[id] = frame_timer.ElapsedSeconds();
  }

  // 5. Global BA.
  if (rec->NumPoints3D() > 0) st.GlobalBa();

  // 6. Frames with too few observations leave the model.
  for (image_t id : rec->RegisteredImageIds()) {
    Image& im = rec->image(id);
    if (im.num_points3D() < static_cast<uint32_t>(options_.filter.min_image_observations)) {
      ORTHOFUSE_LOG(kInfo, "sfm: frame " << id << " (" << im.name << ") has only " << im.num_points3D()
                                         << " points after BA; unregistered, it keeps its prior pose");
      rec->DeRegisterImage(id);
    }
  }
  for (image_t id = 0; id < rec->NumImages(); ++id) {
    Image& im = rec->image(id);
    if (!im.registered) {
      im.flags |= kFlagNotRegistered;
      if (im.prior.has_pose) im.cam_from_world = im.prior.world_from_cam.Inverse();
      sum.unregistered.push_back(id);
    }
    if (!im.prior.has_gnss) sum.no_gnss_prior.push_back(id);
  }

  // Summary.
  sum.num_registered = rec->NumRegisteredImages();
  sum.num_points3D = rec->NumPoints3D();
  sum.num_observations = rec->ComputeNumObservations();
  sum.mean_track_length = rec->ComputeMeanTrackLength();
  sum.reprojection_rmse_px = rec->UpdateReprojectionErrors();
  double sum_gnss = 0, sum_att = 0;
  size_t n_gnss = 0, n_att = 0;
  for (image_t id : rec->RegisteredImageIds()) {
    const Image& im = rec->image(id);
    const Rigid3d world_from_cam = im.world_from_cam();
    if (im.prior.has_gnss) {
      const Rigid3d world_from_body = world_from_cam * rec->camera(im.camera_id).body_from_cam.Inverse();
      sum_gnss += (world_from_body * rec->gnss_lever_arm_in_body() - im.prior.antenna_in_world).squaredNorm();
      ++n_gnss;
    }
    if (im.prior.has_pose) {
      const double a =
          RotationDistanceRad(world_from_cam.rotation, im.prior.world_from_cam.rotation) * kDegPerRad;
      sum_att += a * a;
      ++n_att;
    }
  }
  sum.gnss_residual_rms_m = n_gnss ? std::sqrt(sum_gnss / n_gnss) : 0.0;
  sum.attitude_residual_rms_deg = n_att ? std::sqrt(sum_att / n_att) : 0.0;
  sum.total_seconds = total.ElapsedSeconds();
  return sum;
}

MapperSummary IncrementalMapper::RunWarmStarted(
    const std::vector<matching::PairMatches>& matches,
    const std::vector<std::optional<Rigid3d>>& known_world_from_cam, Reconstruction* rec,
    const std::vector<bool>& held_fixed) {
  for (size_t i = 0; i < known_world_from_cam.size(); ++i) {
    const std::optional<Rigid3d>& p = known_world_from_cam[i];
    if (p && !(p->translation.allFinite() && p->rotation.coeffs().allFinite())) {
      throw InputError("<warm start>", 0, "known pose of image " + std::to_string(i) + " is not finite");
    }
  }
  struct Reset {  // known_ and held_fixed_ only for this call, also when Run throws
    IncrementalMapper* m;
    ~Reset() {
      m->known_ = nullptr;
      m->held_fixed_ = nullptr;
    }
  } reset{this};
  known_ = &known_world_from_cam;
  held_fixed_ = &held_fixed;
  return Run(matches, rec);
}

}  // namespace sfm
}  // namespace orthofuse
