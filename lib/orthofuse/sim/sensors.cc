#include "orthofuse/sim/sensors.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "orthofuse/sim/random.h"

namespace orthofuse {
namespace sim {
namespace internal {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kDeg = M_PI / 180.0;

int64_t PeriodNs(double rate_hz) { return static_cast<int64_t>(std::llround(1e9 / rate_hz)); }

// First sample time >= t_ns on the grid begin + k * period.
int64_t SnapUp(int64_t t_ns, int64_t begin_ns, int64_t period_ns) {
  if (t_ns <= begin_ns) return begin_ns;
  return begin_ns + ((t_ns - begin_ns + period_ns - 1) / period_ns) * period_ns;
}

double WrapDeg360(double deg) {
  double h = std::fmod(deg, 360.0);
  if (h < 0) h += 360.0;
  return h;
}

}  // namespace

void SimulateImu(const SimOptions& o, const FlightPlan& plan, Flight* flight, Truth* truth) {
  Rng rng(SubSeed(o.seed, kStreamImu));
  ImuSensor& imu = flight->imu;
  imu.rate_hz = o.imu_rate_hz;
  imu.noise = ImuNoise();
  const int64_t period = PeriodNs(o.imu_rate_hz);
  const double dt = period * 1e-9;
  const double sg = imu.noise.gyro_noise_density / std::sqrt(dt);
  const double sa = imu.noise.accel_noise_density / std::sqrt(dt);
  const double wg = imu.noise.gyro_random_walk * std::sqrt(dt);
  const double wa = imu.noise.accel_random_walk * std::sqrt(dt);
  Eigen::Vector3d bg = rng.Normal3(0.002), ba = rng.Normal3(0.05);
  if (!o.imu_noise) {
    bg.setZero();
    ba.setZero();
  }
  const size_t n = static_cast<size_t>((plan.data_end_ns - plan.data_begin_ns) / period) + 1;
  imu.samples.resize(n);
  truth->body_t_ns.resize(n);
  truth->world_from_body.resize(n);
  truth->velocity_in_world.resize(n);
  truth->gyro_bias.resize(n);
  truth->accel_bias.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const int64_t t = plan.data_begin_ns + static_cast<int64_t>(i) * period;
    const BodyState s = plan.trajectory.At(SecondsOf(t));
    truth->body_t_ns[i] = t;
    truth->world_from_body[i] = s.WorldFromBody();
    truth->velocity_in_world[i] = s.v_in_world;
    truth->gyro_bias[i] = bg;
    truth->accel_bias[i] = ba;
    ImuSample& m = imu.samples[i];
    m.t_ns = t;
    m.gyro_radps = s.omega_in_body + bg;
    m.accel_mps2 = s.SpecificForceInBody() + ba;
    if (o.imu_noise) {
      m.gyro_radps += rng.Normal3(sg);
      m.accel_mps2 += rng.Normal3(sa);
      bg += rng.Normal3(wg);
      ba += rng.Normal3(wa);
    }
  }
}

void SimulateGnss(const SimOptions& o, const FlightPlan& plan, Flight* flight, Truth* truth) {
  Rng rng(SubSeed(o.seed, kStreamGnss));
  GnssSensor& gnss = flight->gnss;
  gnss.rate_hz = o.gnss_rate_hz;
  gnss.lever_arm_m = SimGnssLeverArm();
  gnss.antenna_baseline_m = o.heading ? 1.0 : 0.0;
  const int64_t period = PeriodNs(o.gnss_rate_hz);
  const double dt = period * 1e-9;
  const LocalFrame frame(o.origin);

  // Degradation windows, seeded, in the middle of a strip, on the sample grid.
  const bool rtk = o.gnss == GnssMode::kRtk;
  const double jitter_float = rng.Uniform(-0.15, 0.15), jitter_drop = rng.Uniform(-0.15, 0.15);
  auto window = [&](int strip, double centre_frac, double jitter, double length_s, int64_t* b, int64_t* e) {
    *b = *e = 0;
    if (length_s <= 0) return;
    const double s0 = plan.strip_begin_s[strip], s1 = plan.strip_end_s[strip];
    const double centre = s0 + (centre_frac + jitter * 0.5) * (s1 - s0);
    const int64_t begin = std::max(plan.data_begin_ns, NanosOf(centre - 0.5 * length_s));
    *b = SnapUp(begin, plan.data_begin_ns, period);
    *e = std::min(plan.data_end_ns + 1, *b + static_cast<int64_t>(std::llround(length_s * 1e9)));
  };
  const bool one_strip = plan.num_strips == 1;
  if (rtk) window(0, one_strip ? 0.3 : 0.5, jitter_float, o.rtk_float_s, &truth->rtk_float_begin_ns, &truth->rtk_float_end_ns);
  window(one_strip ? 0 : 1, one_strip ? 0.8 : 0.5, jitter_drop, o.gnss_dropout_s, &truth->gnss_dropout_begin_ns,
         &truth->gnss_dropout_end_ns);

  GaussMarkov3 fixed_gm(Eigen::Vector3d(0.008, 0.008, 0.015), 20.0, dt);
  GaussMarkov3 float_gm(Eigen::Vector3d(0.15, 0.15, 0.25), 4.0, dt);
  GaussMarkov3 single_gm(Eigen::Vector3d(1.5, 1.5, 2.5), 60.0, dt);
  GaussMarkov3 heading_gm(Eigen::Vector3d::Constant(0.05), 100.0, dt);
  fixed_gm.Start(&rng, true);
  single_gm.Start(&rng, true);
  heading_gm.Start(&rng, true);
  const Eigen::Vector3d fixed_white(0.007, 0.007, 0.012), single_white(0.3, 0.3, 0.5);
  const Eigen::Vector3d fixed_sigma(0.012, 0.012, 0.020), float_sigma(0.25, 0.25, 0.40);
  const Eigen::Vector3d single_sigma(1.53, 1.53, 2.55);
  const Eigen::Vector3d lever = SimGnssLeverArm();

  const size_t n = static_cast<size_t>((plan.data_end_ns - plan.data_begin_ns) / period) + 1;
  gnss.samples.resize(n);
  truth->gnss_error_enu_m.resize(n);
  bool in_float_prev = false;
  for (size_t i = 0; i < n; ++i) {
    const int64_t t = plan.data_begin_ns + static_cast<int64_t>(i) * period;
    const BodyState s = plan.trajectory.At(SecondsOf(t));
    const Eigen::Vector3d antenna = s.p_in_world + s.world_from_body * lever;
    const bool in_float = rtk && t >= truth->rtk_float_begin_ns && t < truth->rtk_float_end_ns;
    const bool in_drop = t >= truth->gnss_dropout_begin_ns && t < truth->gnss_dropout_end_ns;
    if (in_float && !in_float_prev) float_gm.Start(&rng, false);
    in_float_prev = in_float;
    // Every process advances every epoch so that the streams do not depend
    // on the windows.
    const Eigen::Vector3d e_fixed = fixed_gm.Step(&rng) + rng.Normal3(fixed_white);
    const Eigen::Vector3d e_float = float_gm.Step(&rng);
    const Eigen::Vector3d e_single = single_gm.Step(&rng) + rng.Normal3(single_white);
    const double e_heading = heading_gm.Step(&rng).x() + rng.Normal(in_float ? 0.35 : 0.25);

    GnssSample& g = gnss.samples[i];
    g.t_ns = t;
    if (in_drop) {
      g.fix = GnssFix::kNone;
      g.position = {kNan, kNan, kNan};
      g.sigma_enu_m = Eigen::Vector3d::Constant(kNan);
      g.heading_deg = g.sigma_heading_deg = kNan;
      truth->gnss_error_enu_m[i] = Eigen::Vector3d::Constant(kNan);
      continue;
    }
    Eigen::Vector3d err;
    if (!rtk) {
      err = e_single;
      g.fix = GnssFix::kSingle;
      g.sigma_enu_m = single_sigma;
    } else if (in_float) {
      err = e_fixed + e_float;
      g.fix = GnssFix::kRtkFloat;
      g.sigma_enu_m = float_sigma;
    } else {
      err = e_fixed;
      g.fix = GnssFix::kRtkFixed;
      g.sigma_enu_m = fixed_sigma;
    }
    truth->gnss_error_enu_m[i] = err;
    g.position = frame.ToGeodetic(antenna + err);
    if (o.heading) {
      const Eigen::Vector3d x_axis = s.world_from_body * Eigen::Vector3d::UnitX();
      const double yaw_deg = std::atan2(x_axis.y(), x_axis.x()) / kDeg;
      g.heading_deg = WrapDeg360(90.0 - yaw_deg + e_heading);
      g.sigma_heading_deg = in_float ? 0.45 : 0.3;
    } else {
      g.heading_deg = g.sigma_heading_deg = kNan;
    }
  }
}

void SimulateRadar(const SimOptions& o, const FlightPlan& plan, const Scene& scene, Flight* flight, Truth* truth) {
  RadarSensor radar;
  radar.body_from_radar = SimBodyFromRadar();
  radar.rate_hz = o.radar_rate_hz;
  radar.fov_azimuth_deg = 120;
  radar.fov_elevation_deg = 60;
  radar.min_range_m = 0.5;
  radar.max_range_m = 200;
  const int64_t period = PeriodNs(o.radar_rate_hz);
  // Scans are offset by half a period from the IMU/GNSS grid, inside the span.
  const int64_t first = plan.data_begin_ns + period / 2;
  const size_t num_scans = static_cast<size_t>((plan.data_end_ns - first) / period) + 1;
  const double half_az = 0.5 * radar.fov_azimuth_deg * kDeg, half_el = 0.5 * radar.fov_elevation_deg * kDeg;
  const Eigen::Vector3d lever = radar.body_from_radar.translation;

  using Kind = Truth::RadarReturn;
  std::vector<std::vector<RadarPoint>> scan_points(num_scans);
  std::vector<std::vector<Kind>> scan_kinds(num_scans);
#pragma omp parallel for schedule(dynamic, 4)
  for (long si = 0; si < static_cast<long>(num_scans); ++si) {
    Rng rng(SubSeed(o.seed, kStreamRadar, static_cast<uint64_t>(si)));
    const int64_t t = first + si * period;
    const BodyState s = plan.trajectory.At(SecondsOf(t));
    const Rigid3d world_from_radar = s.WorldFromBody() * radar.body_from_radar;
    const Eigen::Vector3d origin = world_from_radar.translation;
    const Eigen::Vector3d v_sensor = s.v_in_world + s.world_from_body * s.omega_in_body.cross(lever);
    const Rigid3d radar_from_world = world_from_radar.Inverse();
    std::vector<RadarPoint>& pts = scan_points[si];
    std::vector<Kind>& kinds = scan_kinds[si];
    pts.reserve(o.radar_points_per_scan);
    kinds.reserve(o.radar_points_per_scan);
    for (int k = 0; k < o.radar_points_per_scan; ++k) {
      const double draw = rng.Uniform();
      const double az = rng.Uniform(-half_az, half_az), el = rng.Uniform(-half_el, half_el);
      const Eigen::Vector3d dir_r = Eigen::Vector3d(std::tan(az), std::tan(el), 1.0).normalized();
      const Eigen::Vector3d dir_w = world_from_radar.rotation * dir_r;
      Eigen::Vector3d p_w;
      Kind kind;
      double snr;
      bool random_doppler = false;
      if (draw < 0.06) {
        kind = Kind::kClutter;
        p_w = origin + rng.Uniform(2.0, 120.0) * dir_w;
        snr = rng.Uniform(3.0, 10.0);
        random_doppler = true;
      } else {
        double t_hit;
        SurfaceType type;
        if (!scene.IntersectSurface(origin, dir_w, radar.max_range_m, &t_hit, &type)) continue;
        kind = type == SurfaceType::kCanopy ? Kind::kVegetation
                                            : (type == SurfaceType::kRoof ? Kind::kStructure : Kind::kGround);
        if (kind == Kind::kVegetation && rng.Bernoulli(0.3)) {
          // Foliage penetration: the return comes from the ground below.
          double t_ground;
          if (scene.IntersectGround(origin, dir_w, radar.max_range_m, &t_ground)) {
            t_hit = t_ground;
            kind = Kind::kGround;
          }
        }
        if (draw < 0.10) {
          if (kind != Kind::kGround) continue;
          kind = Kind::kMultipath;
          t_hit += rng.Uniform(1.5, 8.0);
        }
        p_w = origin + t_hit * dir_w;
        if (kind == Kind::kGround) {
          const double crop = scene.CropHeight(p_w.x(), p_w.y());
          if (crop > 0 && rng.Bernoulli(0.4)) {
            t_hit -= crop * rng.Uniform(0.5, 1.0) / -dir_w.z();
            p_w = origin + t_hit * dir_w;
            kind = Kind::kVegetation;
          }
        }
        const double range = t_hit;
        snr = 32.0 - 20.0 * std::log10(std::max(range, 1.0) / 50.0) + rng.Normal(2.0);
        if (kind == Kind::kVegetation) snr -= 4.0;
        if (kind == Kind::kStructure) snr += 6.0;
        if (kind == Kind::kMultipath) snr = rng.Uniform(8.0, 14.0);
      }
      // True radial velocity, then measurement noise in (range, az, el).
      const Eigen::Vector3d u_w = (p_w - origin).normalized();
      double doppler = random_doppler ? rng.Normal(2.0) : -v_sensor.dot(u_w) + rng.Normal(0.05);
      const Eigen::Vector3d p_r = radar_from_world * p_w;
      const double range = p_r.norm() + rng.Normal(0.06);
      const double m_az = std::atan2(p_r.x(), p_r.z()) + rng.Normal(0.5 * kDeg);
      const double m_el = std::atan2(p_r.y(), p_r.z()) + rng.Normal(0.5 * kDeg);
      // The radar reports only inside its FOV and range window.
      if (range < radar.min_range_m || range > radar.max_range_m) continue;
      if (std::abs(m_az) > half_az || std::abs(m_el) > half_el) continue;
      const Eigen::Vector3d q = range * Eigen::Vector3d(std::tan(m_az), std::tan(m_el), 1.0).normalized();
      RadarPoint rp;
      rp.x = static_cast<float>(q.x());
      rp.y = static_cast<float>(q.y());
      rp.z = static_cast<float>(q.z());
      rp.doppler_mps = static_cast<float>(doppler);
      rp.snr_db = static_cast<float>(snr);
      pts.push_back(rp);
      kinds.push_back(kind);
    }
  }
  size_t total = 0;
  for (const auto& p : scan_points) total += p.size();
  radar.points.reserve(total);
  truth->radar_return.clear();
  truth->radar_return.reserve(total);
  for (size_t si = 0; si < num_scans; ++si) {
    if (scan_points[si].empty()) continue;
    RadarScan scan;
    scan.t_ns = first + static_cast<int64_t>(si) * period;
    scan.begin = static_cast<uint32_t>(radar.points.size());
    radar.points.insert(radar.points.end(), scan_points[si].begin(), scan_points[si].end());
    truth->radar_return.insert(truth->radar_return.end(), scan_kinds[si].begin(), scan_kinds[si].end());
    scan.end = static_cast<uint32_t>(radar.points.size());
    radar.scans.push_back(scan);
  }
  flight->radar = std::move(radar);
}

}  // namespace internal
}  // namespace sim
}  // namespace orthofuse
