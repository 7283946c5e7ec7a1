#include "orthofuse/photo/half_turn_check.h"

#include <cmath>
#include <ctime>
#include <deque>
#include <opencv2/imgcodecs.hpp>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/matching/match_flight.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace photo {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

double CpuSeconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

}  // namespace

std::string HalfTurnCheckOptions::Validate() const {
  if (min_decode_width_px < 100) return "min_decode_width_px must be >= 100";
  if (max_features < 50) return "max_features must be >= 50";
  if (window < 1) return "window must be >= 1";
  if (min_inliers < 8) return "min_inliers must be >= 8";
  if (!(max_error_deg > 0)) return "max_error_deg must be > 0";
  if (!(min_margin_deg >= 0)) return "min_margin_deg must be >= 0";
  return "";
}

HalfTurnCheckResult CheckHalfTurns(pipeline::Survey* survey, const HalfTurnCheckOptions& options) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("HalfTurnCheckOptions: " + problem);
  const Timer timer;
  const double cpu0 = CpuSeconds();
  const CameraSensor& cam = survey->flight.cam;
  const size_t n = cam.frames.size();
  HalfTurnCheckResult result;
  result.turned.assign(n, false);
  if (n < 2) return result;
  ORTHOFUSE_CHECK(survey->camera_priors.size() == n, "one camera prior per frame");

  // 1. Features on reduced-size decodes.
  int factor = 1;
  while (factor < 8 && cam.model.width / (factor * 2) >= options.min_decode_width_px) factor *= 2;
  const int flag = factor == 8   ? cv::IMREAD_REDUCED_GRAYSCALE_8
                   : factor == 4 ? cv::IMREAD_REDUCED_GRAYSCALE_4
                   : factor == 2 ? cv::IMREAD_REDUCED_GRAYSCALE_2
                                 : cv::IMREAD_GRAYSCALE;
  feature::ExtractorOptions fo;
  fo.kind = options.kind;
  fo.max_features = options.max_features;
  // Work at the decoded size (0 would mean full resolution: the reduced
  // decode would be upsampled back).
  fo.sift.max_working_width_px = std::max(32, cam.model.width / factor);
  fo.orb.max_working_width_px = fo.sift.max_working_width_px;
  const feature::FrameLoader load = [&](size_t i) {
    cv::Mat img = cv::imread(cam.FramePath(i), flag);
    if (img.empty()) throw InputError(cam.FramePath(i), 0, "cannot decode the image");
    return img;
  };
  const std::vector<feature::FeatureSet> features =
      feature::ExtractFeaturesBatch(n, cam.model.width, cam.model.height, load, cv::Mat(), fo);

  // 2. Unguided matching and verification of the pairs in the window.
  std::vector<matching::CameraPrior> priors(n);
  for (size_t i = 0; i < n; ++i) {
    priors[i].world_from_cam = survey->camera_priors[i].world_from_x;
    priors[i].covariance = survey->camera_priors[i].covariance;
  }
  std::vector<matching::ImagePair> pairs;
  for (uint32_t a = 0; a < n; ++a) {
    for (uint32_t b = a + 1; b < n && b <= a + static_cast<uint32_t>(options.window); ++b) {
      pairs.push_back({a, b, true, 0});
    }
  }
  matching::MatchFlightOptions mo;
  mo.matcher.kind = matching::MatcherKind::kBruteForce;
  mo.verify.use_prior = false;
  mo.verify.max_error_px = 1.5 * factor;  // keypoints from a 1/factor decode, full-resolution pixels
  mo.verify.min_inliers = options.min_inliers;
  mo.seed = options.seed;
  mo.matcher.seed = options.seed;
  const matching::Ground ground{&survey->terrain, survey->ground_height_m};
  const std::vector<matching::PairMatches> matches =
      matching::MatchFlight(features, priors, cam.model, ground, pairs, mo);
  result.num_pairs = pairs.size();

  // 3. Votes: same (0) or opposite (1) parity.
  const Eigen::Quaterniond half_turn(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()));
  struct Vote {
    uint32_t a, b;
    int parity;
  };
  std::vector<std::vector<Vote>> votes(n);
  // Absolute votes: the baseline direction the matches show, in each
  // photo's camera frame, against the GPS baseline seen with the prior
  // attitude (a half turn about the optical axis reverses its x-y part).
  std::vector<int> absolute_turned(n, 0), absolute_kept(n, 0);
  auto absolute_vote = [&](size_t i, const Eigen::Vector3d& measured_in_cam,
                           const Eigen::Vector3d& gps_baseline) {
    const double sigma_m = std::sqrt(survey->camera_priors[i].covariance.block<2, 2>(3, 3).trace());
    if (gps_baseline.head<2>().norm() < 3.0 * sigma_m) return;  // GPS cannot tell the direction
    const Eigen::Vector3d predicted = priors[i].world_from_cam.rotation.conjugate() * gps_baseline;
    const Eigen::Vector2d p = predicted.head<2>(), m = measured_in_cam.head<2>();
    if (p.norm() < 1e-9 || m.norm() < 1e-9) return;
    const double cos_angle = p.normalized().dot(m.normalized());
    if (cos_angle < -0.5) ++absolute_turned[i];
    if (cos_angle > 0.5) ++absolute_kept[i];
  };
  for (const matching::PairMatches& pm : matches) {
    if (!pm.verified || static_cast<int>(pm.matches.size()) < options.min_inliers) continue;
    const Eigen::Quaterniond measured(pm.b_from_a_rotation);
    const Eigen::Quaterniond prior_b_from_a =
        priors[pm.frame_b].world_from_cam.rotation.conjugate() * priors[pm.frame_a].world_from_cam.rotation;
    const double same_deg = RotationDistanceRad(measured, prior_b_from_a) * kRadToDeg;
    const double opposite_deg =
        RotationDistanceRad(measured, half_turn.conjugate() * prior_b_from_a) * kRadToDeg;
    const double best = std::min(same_deg, opposite_deg), other = std::max(same_deg, opposite_deg);
    if (best > options.max_error_deg || other - best < options.min_margin_deg) continue;
    const Vote v{pm.frame_a, pm.frame_b, opposite_deg < same_deg ? 1 : 0};
    // b_from_a direction = position of a in b's frame; a's view of b: -R^T t.
    const Eigen::Vector3d c_a = priors[pm.frame_a].world_from_cam.translation;
    const Eigen::Vector3d c_b = priors[pm.frame_b].world_from_cam.translation;
    absolute_vote(pm.frame_b, pm.b_from_a_direction, c_a - c_b);
    absolute_vote(pm.frame_a, -(pm.b_from_a_rotation.transpose() * pm.b_from_a_direction), c_b - c_a);
    votes[v.a].push_back(v);
    votes[v.b].push_back(v);
    ++result.num_votes;
  }

  // 4. Propagation per connected component; the minority side is turned.
  std::vector<int> parity(n, -1);
  for (size_t root = 0; root < n; ++root) {
    if (parity[root] >= 0 || votes[root].empty()) continue;
    std::vector<size_t> component;
    std::deque<size_t> queue{root};
    parity[root] = 0;
    while (!queue.empty()) {
      const size_t i = queue.front();
      queue.pop_front();
      component.push_back(i);
      for (const Vote& v : votes[i]) {
        const size_t j = v.a == i ? v.b : v.a;
        const int expected = parity[i] ^ v.parity;
        if (parity[j] < 0) {
          parity[j] = expected;
          queue.push_back(j);
        } else if (parity[j] != expected && i < j) {
          ++result.num_conflicts;
        }
      }
    }
    // The side the absolute votes say is turned; on a tie, the smaller side
    // (the metadata of most photos is trusted).
    long evidence = 0;  // > 0: parity-1 photos are the turned ones
    size_t ones = 0;
    for (size_t i : component) {
      ones += parity[i];
      const long turned_minus_kept = absolute_turned[i] - absolute_kept[i];
      evidence += parity[i] == 1 ? turned_minus_kept : -turned_minus_kept;
    }
    const int turned_parity = evidence > 0 ? 1 : evidence < 0 ? 0 : (2 * ones > component.size() ? 0 : 1);
    for (size_t i : component) result.turned[i] = parity[i] == turned_parity;
  }

  std::string names;
  size_t num_turned = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!result.turned[i]) continue;
    fusion::PoseWithCovariance& p = survey->camera_priors[i];
    p.world_from_x.rotation = (p.world_from_x.rotation * half_turn).normalized();
    names += (num_turned++ ? ", " : "") + cam.frames[i].filename;
  }
  if (num_turned > 0) {
    result.warnings.push_back(
        std::to_string(num_turned) +
        " photos show pixels turned by 180 deg relative to their metadata attitude (e.g. "
        "rotated in an image viewer): their attitude priors were turned: " +
        names);
  }
  if (result.num_conflicts > 0) {
    result.warnings.push_back("half-turn check: " + std::to_string(result.num_conflicts) +
                              " pair votes contradict the others (ignored)");
  }
  size_t unchecked = 0;
  for (size_t i = 0; i < n; ++i) unchecked += parity[i] < 0;
  if (unchecked > 0) {
    result.warnings.push_back("half-turn check: " + std::to_string(unchecked) +
                              " photos matched no neighbour well enough to be checked");
  }
  result.wall_s = timer.ElapsedSeconds();
  result.cpu_s = CpuSeconds() - cpu0;
  return result;
}

}  // namespace photo
}  // namespace orthofuse
