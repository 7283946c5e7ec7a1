#include "orthofuse/sfm/sensor_priors.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace sfm {
namespace {

// Larger is better.
int FixRank(GnssFix fix) {
  switch (fix) {
    case GnssFix::kNone:
      return 0;
    case GnssFix::kSingle:
      return 1;
    case GnssFix::kDgps:
      return 2;
    case GnssFix::kRtkFloat:
      return 3;
    case GnssFix::kRtkFixed:
      return 4;
  }
  return 0;
}

bool Usable(const GnssSample& s, const GnssPriorOptions& o) {
  if (!s.has_position() || !s.sigma_enu_m.allFinite()) return false;
  switch (s.fix) {
    case GnssFix::kSingle:
      return o.use_single;
    case GnssFix::kDgps:
      return o.use_dgps;
    case GnssFix::kRtkFloat:
      return o.use_rtk_float;
    case GnssFix::kRtkFixed:
      return o.use_rtk_fixed;
    case GnssFix::kNone:
      return false;
  }
  return false;
}

std::string FlightName(const Flight& flight, const std::string& relative) {
  return (flight.root.empty() ? "<in-memory flight " + flight.name + ">" : flight.root) + "/" + relative;
}

}  // namespace

std::string GnssPriorOptions::Validate() const {
  std::ostringstream e;
  if (!(max_interpolation_gap_s > 0))
    e << "max_interpolation_gap_s must be > 0 (got " << max_interpolation_gap_s << ")";
  else if (!(sigma_scale > 0))
    e << "sigma_scale must be > 0 (got " << sigma_scale << ")";
  else if (!(min_sigma_m > 0))
    e << "min_sigma_m must be > 0 (got " << min_sigma_m << ")";
  return e.str();
}

ImagePrior InterpolateGnssPrior(const GnssSensor& gnss, const std::vector<Eigen::Vector3d>& antenna_in_world,
                                int64_t t_ns, const GnssPriorOptions& options) {
  ImagePrior prior;
  const std::vector<GnssSample>& s = gnss.samples;
  ORTHOFUSE_CHECK(antenna_in_world.size() == s.size(), "one antenna position per GNSS sample");
  // First sample with t >= t_ns.
  const size_t hi0 = static_cast<size_t>(
      std::lower_bound(s.begin(), s.end(), t_ns, [](const GnssSample& g, int64_t t) { return g.t_ns < t; }) -
      s.begin());
  // Nearest usable rows at or after / at or before t_ns.
  size_t hi = hi0;
  while (hi < s.size() && !Usable(s[hi], options)) ++hi;
  size_t lo = hi0;  // candidate index + 1
  if (hi0 < s.size() && s[hi0].t_ns == t_ns && Usable(s[hi0], options)) lo = hi0 + 1;
  while (lo > 0 && !Usable(s[lo - 1], options)) --lo;
  if (hi >= s.size() || lo == 0) return prior;
  const GnssSample& a = s[lo - 1];
  const GnssSample& b = s[hi];
  const int64_t max_gap_ns = static_cast<int64_t>(options.max_interpolation_gap_s * 1e9);
  if (b.t_ns - a.t_ns > max_gap_ns) return prior;
  const double alpha =
      b.t_ns == a.t_ns ? 0.0 : static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
  prior.has_gnss = true;
  prior.antenna_in_world = (1 - alpha) * antenna_in_world[lo - 1] + alpha * antenna_in_world[hi];
  const Eigen::Vector3d sigma = ((1 - alpha) * a.sigma_enu_m + alpha * b.sigma_enu_m) * options.sigma_scale;
  prior.antenna_covariance = sigma.cwiseMax(options.min_sigma_m).array().square().matrix().asDiagonal();
  prior.fix = FixRank(a.fix) <= FixRank(b.fix) ? a.fix : b.fix;
  return prior;
}

std::vector<ImagePrior> MakeImagePriors(const Flight& flight, const LocalFrame& frame,
                                        const std::vector<fusion::PoseWithCovariance>& camera_priors,
                                        const GnssPriorOptions& options) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("GnssPriorOptions: " + problem);
  const size_t n = flight.cam.frames.size();
  if (!camera_priors.empty() && camera_priors.size() != n) {
    throw InputError("<camera priors>", 0,
                     "expected one prior per frame (" + std::to_string(n) + "), got " +
                         std::to_string(camera_priors.size()));
  }
  std::vector<Eigen::Vector3d> antenna(flight.gnss.samples.size(), Eigen::Vector3d::Constant(std::nan("")));
  for (size_t i = 0; i < flight.gnss.samples.size(); ++i) {
    const GnssSample& g = flight.gnss.samples[i];
    if (Usable(g, options)) antenna[i] = frame.ToEnu(g.position);
  }
  std::vector<ImagePrior> priors(n);
  for (size_t i = 0; i < n; ++i) {
    const int64_t t = flight.cam.frames[i].t_ns;
    priors[i] = InterpolateGnssPrior(flight.gnss, antenna, t, options);
    if (!camera_priors.empty()) {
      const fusion::PoseWithCovariance& p = camera_priors[i];
      if (p.t_ns != t) {
        throw InputError(FlightName(flight, "cam0/data.csv"), 0,
                         "camera prior " + std::to_string(i) + " is at t = " + std::to_string(p.t_ns) +
                             " ns, the frame at " + std::to_string(t) + " ns");
      }
      if (!p.covariance.allFinite() || !p.world_from_x.translation.allFinite() ||
          !p.world_from_x.rotation.coeffs().allFinite()) {
        throw InputError("<camera priors>", 0, "prior " + std::to_string(i) + " is not finite");
      }
      priors[i].has_pose = true;
      priors[i].world_from_cam = p.world_from_x;
      priors[i].covariance = p.covariance;
    }
  }
  return priors;
}

Reconstruction MakeReconstruction(const Flight& flight, const std::vector<feature::FeatureSet>& features,
                                  const std::vector<ImagePrior>& priors) {
  const size_t n = flight.cam.frames.size();
  if (features.size() != n) {
    throw InputError("<features>", 0,
                     "expected one feature set per frame (" + std::to_string(n) + "), got " +
                         std::to_string(features.size()));
  }
  if (priors.size() != n) {
    throw InputError(
        "<image priors>", 0,
        "expected one prior per frame (" + std::to_string(n) + "), got " + std::to_string(priors.size()));
  }
  const std::string cam_problem = flight.cam.model.Validate();
  if (!cam_problem.empty()) throw InputError(FlightName(flight, "cam0/sensor.yaml"), 0, cam_problem);
  Reconstruction rec;
  Camera cam;
  cam.model = flight.cam.model;
  cam.body_from_cam = flight.cam.body_from_cam;
  const camera_t camera_id = rec.AddCamera(cam);
  rec.set_gnss_lever_arm_in_body(flight.gnss.lever_arm_m);
  for (size_t i = 0; i < n; ++i) {
    Image im;
    im.image_id = static_cast<image_t>(i);
    im.camera_id = camera_id;
    im.name = flight.cam.frames[i].filename;
    im.t_ns = flight.cam.frames[i].t_ns;
    im.prior = priors[i];
    if (im.prior.has_pose) im.cam_from_world = im.prior.world_from_cam.Inverse();
    if (!im.prior.has_gnss) im.flags |= kFlagNoGnssPrior;
    if (!im.prior.has_pose) im.flags |= kFlagNoPosePrior;
    const std::vector<feature::Keypoint>& kps = features[i].keypoints;
    im.points2D.resize(kps.size());
    for (size_t k = 0; k < kps.size(); ++k) {
      if (!std::isfinite(kps[k].x) || !std::isfinite(kps[k].y)) {
        throw InputError("<features>", 0,
                         "frame " + std::to_string(i) + " keypoint " + std::to_string(k) + " is not finite");
      }
      im.points2D[k].xy = Eigen::Vector2d(kps[k].x, kps[k].y);
    }
    rec.AddImage(std::move(im));
  }
  return rec;
}

}  // namespace sfm
}  // namespace orthofuse
