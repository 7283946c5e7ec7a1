#include "orthofuse/sfm/synthetic.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <sstream>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace sfm {
namespace {

uint64_t Mix(uint64_t x) {  // splitmix64 finaliser
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// Ground point seen by pixel (u, v), on the plane z = ground under the camera.
Eigen::Vector2d CornerOnGround(const CameraModel& cam, const Rigid3d& world_from_cam, double u, double v,
                               double ground_z) {
  const Eigen::Vector3d ray = world_from_cam.rotation * cam.Unproject({u, v});
  const Eigen::Vector3d c = world_from_cam.translation;
  const double t = ray.z() < -1e-6 ? (ground_z - c.z()) / ray.z() : 0.0;
  return (c + t * ray).head<2>();
}

}  // namespace

std::string SyntheticObservationOptions::Validate() const {
  std::ostringstream e;
  if (features_per_frame < 10)
    e << "features_per_frame must be >= 10";
  else if (!(detection_probability > 0 && detection_probability <= 1))
    e << "detection_probability must be in (0, 1]";
  else if (!(clutter_fraction >= 0 && clutter_fraction <= 0.9))
    e << "clutter_fraction must be in [0, 0.9]";
  else if (!(pixel_noise_px >= 0))
    e << "pixel_noise_px must be >= 0";
  else if (!(match_recall > 0 && match_recall <= 1))
    e << "match_recall must be in (0, 1]";
  else if (!(outlier_fraction >= 0 && outlier_fraction <= 0.5))
    e << "outlier_fraction must be in [0, 0.5]";
  else if (min_pair_matches < 1)
    e << "min_pair_matches must be >= 1";
  else if (!(margin_px >= 0))
    e << "margin_px must be >= 0";
  else if (!(max_pair_distance_m >= 0))
    e << "max_pair_distance_m must be >= 0";
  return e.str();
}

SyntheticObservations SynthesizeObservations(const CameraModel& cam,
                                             const std::vector<Rigid3d>& world_from_cam,
                                             const std::function<double(double, double)>& ground,
                                             const SyntheticObservationOptions& o) {
  const std::string problem = o.Validate();
  if (!problem.empty()) throw OptionsError("SyntheticObservationOptions: " + problem);
  const std::string cam_problem = cam.Validate();
  if (!cam_problem.empty()) throw OptionsError("SynthesizeObservations: camera: " + cam_problem);
  SyntheticObservations out;
  const size_t n = world_from_cam.size();
  out.features.resize(n);
  out.keypoint_landmark.resize(n);
  if (n == 0) return out;

  // Footprints on the local ground plane.
  const double W = cam.width - 0.5, H = cam.height - 0.5;
  std::vector<std::array<Eigen::Vector2d, 4>> footprint(n);
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(1e300), hi = Eigen::Vector2d::Constant(-1e300);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d c = world_from_cam[i].translation;
    const double gz = ground(c.x(), c.y());
    footprint[i] = {CornerOnGround(cam, world_from_cam[i], -0.5, -0.5, gz),
                    CornerOnGround(cam, world_from_cam[i], W, -0.5, gz),
                    CornerOnGround(cam, world_from_cam[i], W, H, gz),
                    CornerOnGround(cam, world_from_cam[i], -0.5, H, gz)};
    for (const Eigen::Vector2d& p : footprint[i]) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
  }
  const double kMargin = 10.0;
  lo.array() -= kMargin;
  hi.array() += kMargin;
  double area0 = 0;  // shoelace
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d& a = footprint[0][k];
    const Eigen::Vector2d& b = footprint[0][(k + 1) % 4];
    area0 += a.x() * b.y() - b.x() * a.y();
  }
  area0 = std::abs(area0) * 0.5;
  const double diag0 = (footprint[0][0] - footprint[0][2]).norm();
  const double detections = o.features_per_frame * (1.0 - o.clutter_fraction);
  const double density = detections / (std::max(area0, 1.0) * o.detection_probability);  // per m^2
  const Eigen::Vector2d extent = hi - lo;
  const size_t num_landmarks = static_cast<size_t>(std::ceil(density * extent.x() * extent.y()));

  std::mt19937_64 rng(Mix(o.seed));
  std::uniform_real_distribution<double> ux(lo.x(), hi.x()), uy(lo.y(), hi.y());
  out.landmarks.resize(num_landmarks);
  for (size_t i = 0; i < num_landmarks; ++i) {
    const double x = ux(rng), y = uy(rng);
    out.landmarks[i] = Eigen::Vector3d(x, y, ground(x, y));
  }

  // Buckets of landmarks (CSR) on a grid.
  const double cell = 8.0;
  const int cols = static_cast<int>(std::ceil(extent.x() / cell)) + 1;
  const int rows = static_cast<int>(std::ceil(extent.y() / cell)) + 1;
  auto cell_of = [&](const Eigen::Vector2d& p, int* c, int* r) {
    *c = std::clamp(static_cast<int>((p.x() - lo.x()) / cell), 0, cols - 1);
    *r = std::clamp(static_cast<int>((p.y() - lo.y()) / cell), 0, rows - 1);
  };
  std::vector<uint32_t> start(static_cast<size_t>(cols) * rows + 1, 0);
  std::vector<uint32_t> cell_index(num_landmarks);
  for (size_t i = 0; i < num_landmarks; ++i) {
    int c, r;
    cell_of(out.landmarks[i].head<2>(), &c, &r);
    cell_index[i] = static_cast<uint32_t>(r) * cols + c;
    ++start[cell_index[i] + 1];
  }
  for (size_t k = 1; k < start.size(); ++k) start[k] += start[k - 1];
  std::vector<uint32_t> bucket(num_landmarks);
  {
    std::vector<uint32_t> fill(start.begin(), start.end() - 1);
    for (size_t i = 0; i < num_landmarks; ++i) bucket[fill[cell_index[i]]++] = static_cast<uint32_t>(i);
  }

  // Detections per frame, sorted by landmark: (landmark, keypoint index).
  std::vector<std::vector<std::pair<int32_t, uint32_t>>> seen(n);
  const int num_frames = static_cast<int>(n);
#pragma omp parallel for schedule(dynamic, 1)
  for (int fi = 0; fi < num_frames; ++fi) {
    const size_t i = static_cast<size_t>(fi);
    std::mt19937_64 frng(Mix(o.seed ^ Mix(0x100000 + i)));
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    std::normal_distribution<double> noise(0.0, o.pixel_noise_px);
    Eigen::Vector2d flo = Eigen::Vector2d::Constant(1e300), fhi = Eigen::Vector2d::Constant(-1e300);
    for (const Eigen::Vector2d& p : footprint[i]) {
      flo = flo.cwiseMin(p);
      fhi = fhi.cwiseMax(p);
    }
    flo.array() -= kMargin;
    fhi.array() += kMargin;
    int c0, r0, c1, r1;
    cell_of(flo, &c0, &r0);
    cell_of(fhi, &c1, &r1);
    const Rigid3d cam_from_world = world_from_cam[i].Inverse();
    std::vector<std::pair<int32_t, Eigen::Vector2d>> det;
    for (int r = r0; r <= r1; ++r) {
      for (int c = c0; c <= c1; ++c) {
        const size_t k = static_cast<size_t>(r) * cols + c;
        for (uint32_t b = start[k]; b < start[k + 1]; ++b) {
          const uint32_t l = bucket[b];
          Eigen::Vector2d px;
          if (!cam.Project(cam_from_world * out.landmarks[l], &px) || !cam.InImage(px, o.margin_px)) continue;
          det.push_back({static_cast<int32_t>(l), px});
        }
      }
    }
    std::sort(det.begin(), det.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    feature::FeatureSet& fs = out.features[i];
    std::vector<int32_t>& kl = out.keypoint_landmark[i];
    for (const auto& [l, px] : det) {
      if (u01(frng) >= o.detection_probability) continue;
      feature::Keypoint kp;
      kp.x = static_cast<float>(px.x() + noise(frng));
      kp.y = static_cast<float>(px.y() + noise(frng));
      kp.size = 8;
      kp.response = static_cast<float>(u01(frng));
      fs.keypoints.push_back(kp);
      kl.push_back(l);
    }
    const size_t num_clutter = static_cast<size_t>(
        std::round(fs.keypoints.size() * o.clutter_fraction / std::max(1e-9, 1.0 - o.clutter_fraction)));
    std::uniform_real_distribution<double> uu(0.0, cam.width - 1.0), uv(0.0, cam.height - 1.0);
    for (size_t k = 0; k < num_clutter; ++k) {
      feature::Keypoint kp;
      kp.x = static_cast<float>(uu(frng));
      kp.y = static_cast<float>(uv(frng));
      kp.size = 8;
      kp.response = static_cast<float>(u01(frng));
      fs.keypoints.push_back(kp);
      kl.push_back(-1);
    }
    // Shuffle so that keypoint indices carry no landmark order.
    std::vector<uint32_t> perm(fs.keypoints.size());
    for (uint32_t k = 0; k < perm.size(); ++k) perm[k] = k;
    std::shuffle(perm.begin(), perm.end(), frng);
    std::vector<feature::Keypoint> kps(perm.size());
    std::vector<int32_t> kls(perm.size());
    for (size_t k = 0; k < perm.size(); ++k) {
      kps[k] = fs.keypoints[perm[k]];
      kls[k] = kl[perm[k]];
    }
    fs.keypoints.swap(kps);
    kl.swap(kls);
    for (uint32_t k = 0; k < kl.size(); ++k) {
      if (kl[k] >= 0) seen[i].push_back({kl[k], k});
    }
    std::sort(seen[i].begin(), seen[i].end());
  }

  // Candidate pairs by horizontal distance of the projection centres.
  const double max_dist = o.max_pair_distance_m > 0 ? o.max_pair_distance_m : diag0;
  std::vector<std::pair<uint32_t, uint32_t>> candidates;
  for (size_t a = 0; a < n; ++a) {
    for (size_t b = a + 1; b < n; ++b) {
      if ((world_from_cam[a].translation - world_from_cam[b].translation).head<2>().norm() <= max_dist) {
        candidates.push_back({static_cast<uint32_t>(a), static_cast<uint32_t>(b)});
      }
    }
  }
  std::vector<matching::PairMatches> pairs(candidates.size());
  std::vector<size_t> outliers(candidates.size(), 0);
  const int num_candidates = static_cast<int>(candidates.size());
#pragma omp parallel for schedule(dynamic, 16)
  for (int ci = 0; ci < num_candidates; ++ci) {
    const uint32_t a = candidates[ci].first, b = candidates[ci].second;
    std::mt19937_64 prng(Mix(o.seed ^ Mix((static_cast<uint64_t>(a) << 32) | b)));
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    matching::PairMatches& pm = pairs[ci];
    pm.frame_a = a;
    pm.frame_b = b;
    const auto& sa = seen[a];
    const auto& sb = seen[b];
    size_t ia = 0, ib = 0;
    while (ia < sa.size() && ib < sb.size()) {
      if (sa[ia].first < sb[ib].first) {
        ++ia;
      } else if (sb[ib].first < sa[ia].first) {
        ++ib;
      } else {
        if (u01(prng) < o.match_recall) {
          matching::FeatureMatch m;
          m.a = sa[ia].second;
          m.b = sb[ib].second;
          m.distance = static_cast<float>(20.0 + 40.0 * u01(prng));
          pm.matches.push_back(m);
        }
        ++ia;
        ++ib;
      }
    }
    if (pm.matches.size() < static_cast<size_t>(o.min_pair_matches)) {
      pm.matches.clear();
      continue;
    }
    // Wrong matches: the b side replaced by a random keypoint.
    const size_t nb = out.features[b].keypoints.size();
    std::uniform_int_distribution<size_t> pick_b(0, nb - 1);
    for (matching::FeatureMatch& m : pm.matches) {
      if (u01(prng) >= o.outlier_fraction) continue;
      uint32_t wrong = m.b;
      while (wrong == m.b) wrong = static_cast<uint32_t>(pick_b(prng));
      m.b = wrong;
      m.distance = static_cast<float>(40.0 + 50.0 * u01(prng));
      ++outliers[ci];
    }
    pm.verified = true;
    pm.num_candidates = static_cast<uint32_t>(out.features[a].keypoints.size());
    pm.num_putative = static_cast<uint32_t>(pm.matches.size());
  }
  for (size_t ci = 0; ci < pairs.size(); ++ci) {
    if (!pairs[ci].verified) continue;
    out.num_outlier_matches += outliers[ci];
    out.matches.push_back(std::move(pairs[ci]));
  }
  return out;
}

}  // namespace sfm
}  // namespace orthofuse
