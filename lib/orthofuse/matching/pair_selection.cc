#include "orthofuse/matching/pair_selection.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace matching {
namespace {

using Polygon = std::vector<Eigen::Vector2d>;

double Cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

double Area(const Polygon& p) {
  double s = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const Eigen::Vector2d& u = p[i];
    const Eigen::Vector2d& v = p[(i + 1) % p.size()];
    s += u.x() * v.y() - v.x() * u.y();
  }
  return 0.5 * s;
}

// Andrew's monotone chain; counter-clockwise, no collinear points.
Polygon ConvexHull(Polygon pts) {
  std::sort(pts.begin(), pts.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() != b.x() ? a.x() < b.x() : a.y() < b.y();
  });
  if (pts.size() < 3) return pts;
  Polygon h(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && Cross(h[k - 2], h[k - 1], pts[i]) <= 0) --k;
    h[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && Cross(h[k - 2], h[k - 1], pts[i - 1]) <= 0) --k;
    h[k++] = pts[i - 1];
  }
  h.resize(k - 1);
  return h;
}

// Sutherland-Hodgman: subject clipped by the convex CCW polygon `clip`.
Polygon Clip(const Polygon& subject, const Polygon& clip) {
  Polygon out = subject;
  for (size_t e = 0; e < clip.size() && !out.empty(); ++e) {
    const Eigen::Vector2d& c0 = clip[e];
    const Eigen::Vector2d& c1 = clip[(e + 1) % clip.size()];
    const Polygon in = out;
    out.clear();
    for (size_t i = 0; i < in.size(); ++i) {
      const Eigen::Vector2d& p = in[i];
      const Eigen::Vector2d& q = in[(i + 1) % in.size()];
      const double sp = Cross(c0, c1, p), sq = Cross(c0, c1, q);
      if (sp >= 0) out.push_back(p);
      if ((sp >= 0) != (sq >= 0)) out.push_back(p + (q - p) * (sp / (sp - sq)));
    }
  }
  return out;
}

}  // namespace

std::string PairSelectionOptions::Validate() const {
  std::ostringstream e;
  if (sequential_window < 0) e << "sequential_window must be >= 0 frames (got " << sequential_window << ")";
  else if (!(min_overlap > 0 && min_overlap <= 1)) e << "min_overlap must be in (0, 1] (got " << min_overlap << ")";
  else if (max_overlap_neighbors < 0) e << "max_overlap_neighbors must be >= 0 (got " << max_overlap_neighbors << ")";
  else if (border_samples < 1 || border_samples > 1000) {
    e << "border_samples must be in [1, 1000] (got " << border_samples << ")";
  }
  return e.str();
}

std::vector<Eigen::Vector2d> Footprint(const CameraPrior& prior, const CameraModel& camera, const Ground& ground,
                                       int border_samples) {
  const double W = camera.width - 1, H = camera.height - 1;
  Polygon pts;
  const int n = std::max(1, border_samples);
  for (int k = 0; k < n; ++k) {
    const double s = static_cast<double>(k) / n;
    for (const Eigen::Vector2d& px : {Eigen::Vector2d(s * W, 0), Eigen::Vector2d(W, s * H),
                                      Eigen::Vector2d(W - s * W, H), Eigen::Vector2d(0, H - s * H)}) {
      const Eigen::Vector3d ray = prior.world_from_cam.rotation * camera.Unproject(px);
      Eigen::Vector3d hit;
      if (ground.Intersect(prior.world_from_cam.translation, ray, &hit)) pts.push_back(hit.head<2>());
    }
  }
  if (pts.size() < 3) return {};
  Polygon hull = ConvexHull(pts);
  if (hull.size() < 3 || Area(hull) <= 0) return {};
  return hull;
}

double FootprintOverlap(const std::vector<Eigen::Vector2d>& p, const std::vector<Eigen::Vector2d>& q) {
  if (p.size() < 3 || q.size() < 3) return 0;
  const double ap = Area(p), aq = Area(q);
  if (!(ap > 0 && aq > 0)) return 0;
  const Polygon inter = Clip(p, q);
  if (inter.size() < 3) return 0;
  return std::clamp(Area(inter) / std::min(ap, aq), 0.0, 1.0);
}

std::vector<ImagePair> SelectPairs(const std::vector<CameraPrior>& priors, const CameraModel& camera,
                                   const Ground& ground, const PairSelectionOptions& options) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("PairSelectionOptions: " + problem);
  const std::string cam_problem = camera.Validate();
  if (!cam_problem.empty()) throw OptionsError("CameraModel: " + cam_problem);
  const size_t n = priors.size();
  std::vector<Polygon> fp(n);
  std::vector<Eigen::Vector4d> box(n);  // xmin, ymin, xmax, ymax
  const long ln = static_cast<long>(n);
#pragma omp parallel for schedule(static)
  for (long i = 0; i < ln; ++i) {
    fp[i] = Footprint(priors[i], camera, ground, options.border_samples);
    Eigen::Vector4d b(1e300, 1e300, -1e300, -1e300);
    for (const Eigen::Vector2d& v : fp[i]) {
      b[0] = std::min(b[0], v.x());
      b[1] = std::min(b[1], v.y());
      b[2] = std::max(b[2], v.x());
      b[3] = std::max(b[3], v.y());
    }
    box[i] = b;
  }

  std::map<std::pair<uint32_t, uint32_t>, ImagePair> pairs;
  const size_t window = static_cast<size_t>(options.sequential_window);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = i + 1; j < n && j <= i + window; ++j) {
      const double ov = FootprintOverlap(fp[i], fp[j]);
      const bool known = !fp[i].empty() && !fp[j].empty();
      if (options.drop_disjoint_sequential && known && ov <= 0) continue;
      pairs[{static_cast<uint32_t>(i), static_cast<uint32_t>(j)}] =
          ImagePair{static_cast<uint32_t>(i), static_cast<uint32_t>(j), true, ov};
    }
  }
  if (options.max_overlap_neighbors > 0) {
    // Candidates per frame, best overlap first; a pair is kept if either
    // frame ranks it among its best max_overlap_neighbors.
    std::vector<std::vector<std::pair<double, uint32_t>>> partners(n);
    for (size_t i = 0; i < n; ++i) {
      if (fp[i].empty()) continue;
      for (size_t j = i + window + 1; j < n; ++j) {
        if (fp[j].empty()) continue;
        if (box[i][0] > box[j][2] || box[j][0] > box[i][2] || box[i][1] > box[j][3] || box[j][1] > box[i][3]) continue;
        const double ov = FootprintOverlap(fp[i], fp[j]);
        if (ov < options.min_overlap) continue;
        partners[i].push_back({ov, static_cast<uint32_t>(j)});
        partners[j].push_back({ov, static_cast<uint32_t>(i)});
      }
    }
    for (size_t i = 0; i < n; ++i) {
      auto& p = partners[i];
      std::sort(p.begin(), p.end(), [](const auto& x, const auto& y) {
        return x.first != y.first ? x.first > y.first : x.second < y.second;
      });
      const size_t keep = std::min(p.size(), static_cast<size_t>(options.max_overlap_neighbors));
      for (size_t k = 0; k < keep; ++k) {
        const uint32_t a = std::min<uint32_t>(static_cast<uint32_t>(i), p[k].second);
        const uint32_t b = std::max<uint32_t>(static_cast<uint32_t>(i), p[k].second);
        pairs.emplace(std::make_pair(a, b), ImagePair{a, b, false, p[k].first});
      }
    }
  }
  std::vector<ImagePair> out;
  out.reserve(pairs.size());
  for (const auto& kv : pairs) out.push_back(kv.second);
  return out;
}

}  // namespace matching
}  // namespace orthofuse
