// A minimal downward radar over an analytic surface, for terrain tests that
// must control every return (gaps, outlier fractions, exact poses) without
// the full flight simulator. Deterministic for a seed.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <functional>
#include <random>
#include <vector>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace testing {

using SurfaceFn = std::function<double(double x, double y)>;

// Radar frame z (boresight) = body -z (down), x = body x, y = body -y.
inline Rigid3d DownwardRadarInBody() {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())),
                 Eigen::Vector3d(0, 0, -0.1));
}

struct SyntheticRadarOptions {
  uint64_t seed = 1;
  double x_start_m = 0, x_end_m = 100;  // straight line along world x at y = line_y_m
  double line_y_m = 0;
  double agl_m = 30;  // above the surface under the platform
  double speed_mps = 10;
  double rate_hz = 20;
  int points_per_scan = 200;
  double range_sigma_m = 0.05;
  double gross_outlier_fraction = 0;  // returns at a random range along their ray
  // Returns whose world x falls in [gap_x_min_m, gap_x_max_m] are dropped.
  double gap_x_min_m = 1, gap_x_max_m = 0;
};

struct SyntheticRadar {
  RadarSensor radar;
  std::vector<int64_t> scan_t_ns;
  std::vector<Rigid3d> world_from_body;  // per scan
  Rigid3d WorldFromBodyAt(int64_t t_ns) const {
    for (size_t i = 0; i < scan_t_ns.size(); ++i) {
      if (scan_t_ns[i] == t_ns) return world_from_body[i];
    }
    return Rigid3d();
  }
};

// Range along a ray (origin o, unit direction d) to the surface z = f(x, y).
inline double CastRay(const SurfaceFn& f, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                      double max_range) {
  double t0 = 0, step = 0.25;
  for (double t = step; t <= max_range; t += step) {
    const Eigen::Vector3d p = o + t * d;
    if (p.z() <= f(p.x(), p.y())) {
      double a = t0, b = t;
      for (int i = 0; i < 40; ++i) {
        const double m = 0.5 * (a + b);
        const Eigen::Vector3d q = o + m * d;
        (q.z() <= f(q.x(), q.y()) ? b : a) = m;
      }
      return 0.5 * (a + b);
    }
    t0 = t;
  }
  return -1;
}

inline SyntheticRadar MakeSyntheticRadar(const SurfaceFn& surface, const SyntheticRadarOptions& o) {
  SyntheticRadar out;
  RadarSensor& r = out.radar;
  r.body_from_radar = DownwardRadarInBody();
  r.rate_hz = o.rate_hz;
  r.fov_azimuth_deg = 120;
  r.fov_elevation_deg = 60;
  r.min_range_m = 0.5;
  r.max_range_m = 200;
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const double duration_s = (o.x_end_m - o.x_start_m) / o.speed_mps;
  const int num_scans = static_cast<int>(duration_s * o.rate_hz) + 1;
  for (int s = 0; s < num_scans; ++s) {
    const double t_s = s / o.rate_hz;
    const int64_t t_ns = static_cast<int64_t>(std::llround(t_s * 1e9)) + 1'000'000'000;
    const double x = o.x_start_m + o.speed_mps * t_s;
    // Small attitude wobble so that the pose matters.
    const Eigen::Quaterniond q(Eigen::AngleAxisd(0.2 * std::sin(0.3 * t_s), Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(0.05 * std::sin(1.1 * t_s), Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(0.04 * std::cos(0.7 * t_s), Eigen::Vector3d::UnitY()));
    const Rigid3d world_from_body(q, Eigen::Vector3d(x, o.line_y_m, surface(x, o.line_y_m) + o.agl_m));
    const Rigid3d world_from_radar = world_from_body * r.body_from_radar;
    RadarScan scan;
    scan.t_ns = t_ns;
    scan.begin = static_cast<uint32_t>(r.points.size());
    for (int i = 0; i < o.points_per_scan; ++i) {
      // Uniform in azimuth / elevation tangents inside the field of view.
      const double az = (uniform(rng) - 0.5) * r.fov_azimuth_deg * M_PI / 180.0;
      const double el = (uniform(rng) - 0.5) * r.fov_elevation_deg * M_PI / 180.0;
      const Eigen::Vector3d dir_in_radar = Eigen::Vector3d(std::tan(az), std::tan(el), 1.0).normalized();
      const Eigen::Vector3d dir_in_world = world_from_radar.rotation * dir_in_radar;
      double range = CastRay(surface, world_from_radar.translation, dir_in_world, r.max_range_m);
      if (range < 0) continue;
      const bool outlier = uniform(rng) < o.gross_outlier_fraction;
      range = outlier ? r.min_range_m + uniform(rng) * (r.max_range_m - r.min_range_m)
                      : range + o.range_sigma_m * normal(rng);
      const Eigen::Vector3d p_in_radar = range * dir_in_radar;
      const Eigen::Vector3d p_in_world = world_from_radar * p_in_radar;
      if (p_in_world.x() >= o.gap_x_min_m && p_in_world.x() <= o.gap_x_max_m) continue;
      RadarPoint p;
      p.x = static_cast<float>(p_in_radar.x());
      p.y = static_cast<float>(p_in_radar.y());
      p.z = static_cast<float>(p_in_radar.z());
      p.snr_db = 20;
      r.points.push_back(p);
    }
    scan.end = static_cast<uint32_t>(r.points.size());
    r.scans.push_back(scan);
    out.scan_t_ns.push_back(t_ns);
    out.world_from_body.push_back(world_from_body);
  }
  return out;
}

}  // namespace testing
}  // namespace orthofuse
