// Lawnmower flight plan and its smooth trajectory.
//
// 1. A planar path in the field frame (u along the strips): straight strips
//    joined by semicircles, with a lead-in before the first strip and a
//    lead-out after the last.
// 2. A speed profile along the path: speed_mps on the strips, slowing to the
//    turn speed (<= 5 m/s, centripetal <= 2.5 m/s^2) with a C2 smootherstep
//    over the braking distance (1.5 m/s^2) before and after each turn.
// 3. Arc length as a function of time by RK4 (2 ms); frames trigger every
//    trigger_distance_m along each strip.
// 4. Position control points every 0.25 s (height = ground smoothed over
//    30 m + AGL with slow variation); roll/pitch/yaw control points every
//    0.1 s from the multirotor force balance (thrust along body z balances
//    gravity, acceleration and linear drag against the wind), yaw along the
//    track plus a wind crab angle, plus small attitude wobble.
#include "orthofuse/sim/trajectory.h"

#include <algorithm>
#include <cmath>

#include "orthofuse/sim/random.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace sim {
namespace internal {
namespace {

constexpr double kPosKnotS = 0.25;
constexpr double kRpyKnotS = 0.1;
constexpr double kPreRollS = 2.5;        // sensor data before the first frame / after the last
constexpr double kSplineMarginS = 2.0;   // trajectory time before 0 and after the path end
constexpr double kBrakeMps2 = 1.5;
constexpr double kMaxTurnAccelMps2 = 2.5;
constexpr double kDragPerS = 0.05;       // linear drag / mass, 1/s

struct Segment {
  bool arc = false;
  double s0 = 0, len = 0;
  Eigen::Vector2d start = Eigen::Vector2d::Zero(), dir = Eigen::Vector2d::Zero();  // line
  Eigen::Vector2d center = Eigen::Vector2d::Zero();                                // arc
  double radius = 0, angle0 = 0, sweep = 0;
};

class Path {
 public:
  void AddLine(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    Segment s;
    s.s0 = total_;
    s.len = (b - a).norm();
    s.start = a;
    s.dir = (b - a) / s.len;
    segs_.push_back(s);
    total_ += s.len;
  }
  void AddArc(const Eigen::Vector2d& center, double radius, double angle0, double sweep) {
    Segment s;
    s.arc = true;
    s.s0 = total_;
    s.len = radius * std::abs(sweep);
    s.center = center;
    s.radius = radius;
    s.angle0 = angle0;
    s.sweep = sweep;
    segs_.push_back(s);
    arcs_.emplace_back(s.s0, s.s0 + s.len);
    total_ += s.len;
  }
  double total() const { return total_; }
  double last_line_start() const { return segs_.back().s0; }

  // Point at arc length s; the first and last lines extend beyond the ends.
  Eigen::Vector2d At(double s) const {
    if (s <= 0) return segs_.front().start + s * segs_.front().dir;
    if (s >= total_) {
      const Segment& l = segs_.back();
      return l.start + (s - l.s0) * l.dir;
    }
    auto it = std::upper_bound(segs_.begin(), segs_.end(), s, [](double v, const Segment& g) { return v < g.s0; });
    const Segment& g = *(it - 1);
    const double sigma = s - g.s0;
    if (!g.arc) return g.start + sigma * g.dir;
    const double a = g.angle0 + g.sweep * sigma / g.len;
    return g.center + g.radius * Eigen::Vector2d(std::cos(a), std::sin(a));
  }

  double Speed(double s, double cruise, double turn, double brake_dist) const {
    double dist = 1e300;
    for (const auto& a : arcs_) dist = std::min(dist, std::max({0.0, a.first - s, s - a.second}));
    if (dist >= brake_dist) return cruise;
    const double x = dist / brake_dist;
    const double w = x * x * x * (x * (x * 6.0 - 15.0) + 10.0);  // C2 smootherstep
    return turn + (cruise - turn) * w;
  }

 private:
  std::vector<Segment> segs_;
  std::vector<std::pair<double, double>> arcs_;
  double total_ = 0;
};

double SmoothedGround(const Scene& scene, double x, double y) {
  double sum = scene.GroundHeight(x, y);
  int n = 1;
  for (double r : {15.0, 30.0}) {
    for (int k = 0; k < 8; ++k) {
      const double a = k * M_PI / 4.0;
      sum += scene.GroundHeight(x + r * std::cos(a), y + r * std::sin(a));
      ++n;
    }
  }
  return sum / n;
}

struct Sinusoids {
  double amp[3], freq[3], phase[3];
  void Draw(Rng* rng, double total_amp, double f_lo, double f_hi) {
    for (int i = 0; i < 3; ++i) {
      amp[i] = total_amp * (i == 0 ? 0.5 : 0.25);
      freq[i] = rng->Uniform(f_lo, f_hi);
      phase[i] = rng->Uniform(0.0, 2.0 * M_PI);
    }
  }
  double operator()(double t) const {
    double v = 0;
    for (int i = 0; i < 3; ++i) v += amp[i] * std::sin(2.0 * M_PI * freq[i] * t + phase[i]);
    return v;
  }
};

}  // namespace

BodyState Trajectory::At(double t_s) const {
  BodyState s;
  Eigen::Vector3d p[3], e[2];
  position_.Evaluate(t_s, 2, p);
  rpy_.Evaluate(t_s, 1, e);
  s.p_in_world = p[0];
  s.v_in_world = p[1];
  s.a_in_world = p[2];
  s.rpy = e[0];
  const double r = e[0].x(), pi = e[0].y(), y = e[0].z();
  const double dr = e[1].x(), dp = e[1].y(), dy = e[1].z();
  s.world_from_body = Eigen::AngleAxisd(y, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pi, Eigen::Vector3d::UnitY()) *
                      Eigen::AngleAxisd(r, Eigen::Vector3d::UnitX());
  // Body rates of R = Rz(yaw) Ry(pitch) Rx(roll).
  s.omega_in_body = {dr - dy * std::sin(pi), dp * std::cos(r) + dy * std::sin(r) * std::cos(pi),
                     -dp * std::sin(r) + dy * std::cos(r) * std::cos(pi)};
  return s;
}

CameraModel SimCamera(const SimOptions& o) {
  CameraModel c;
  c.width = o.width;
  c.height = o.height;
  const double scale = o.width / 1920.0;
  c.fx = kFocalPxAt1920 * scale;
  c.fy = c.fx * 1.0003;
  c.cx = 0.5 * o.width - 0.5 + 3.2 * scale;
  c.cy = 0.5 * o.height - 0.5 - 2.1 * scale;
  c.k1 = -0.08;
  c.k2 = 0.02;
  c.p1 = 1e-4;
  c.p2 = -2e-4;
  return c;
}

Rigid3d SimBodyFromCam() {
  Eigen::Matrix3d nominal;
  nominal << 0, -1, 0, -1, 0, 0, 0, 0, -1;  // columns: x_c = -y_B, y_c = -x_B, z_c = -z_B
  const Eigen::Quaterniond mount(Eigen::AngleAxisd(0.6 * M_PI / 180.0, Eigen::Vector3d(0.3, -0.8, 0.5).normalized()));
  return Rigid3d(mount * Eigen::Quaterniond(nominal), Eigen::Vector3d(0.08, -0.01, -0.06));
}

Rigid3d SimBodyFromRadar() {
  Eigen::Matrix3d nominal;
  nominal << 0, -1, 0, -1, 0, 0, 0, 0, -1;
  const Eigen::Quaterniond mount(Eigen::AngleAxisd(0.4 * M_PI / 180.0, Eigen::Vector3d(-0.6, 0.2, 0.7).normalized()));
  return Rigid3d(mount * Eigen::Quaterniond(nominal), Eigen::Vector3d(0.12, 0.02, -0.09));
}

Eigen::Vector3d SimGnssLeverArm() { return {-0.05, 0.0, 0.15}; }

int DefaultFramesPerStrip(SceneKind kind) {
  switch (kind) {
    case SceneKind::kRoad: return 42;
    case SceneKind::kHill: return 37;
    case SceneKind::kFlat: return 40;
  }
  return 40;
}

FlightPlan PlanFlight(const SimOptions& o, const Scene& scene) {
  FlightPlan plan;
  Rng rng(SubSeed(o.seed, kStreamTrajectory));
  const CameraModel cam = SimCamera(o);
  plan.footprint_width_m = o.width / cam.fx * o.agl_m;
  plan.footprint_height_m = o.height / cam.fy * o.agl_m;
  plan.strip_spacing_m = plan.footprint_width_m * (1.0 - o.side_overlap);

  // Strips: K strips, frames spread evenly (earlier strips take the remainder).
  const int per_strip = o.frames_per_strip > 0 ? o.frames_per_strip : DefaultFramesPerStrip(o.scene);
  const int K = (o.num_frames + per_strip - 1) / per_strip;
  plan.num_strips = K;
  std::vector<int> n(K, o.num_frames / K);
  for (int k = 0; k < o.num_frames % K; ++k) ++n[k];
  std::vector<double> half_len(K), v(K);
  for (int k = 0; k < K; ++k) {
    half_len[k] = 0.5 * (n[k] - 1) * o.trigger_distance_m;
    v[k] = (k - 0.5 * (K - 1)) * plan.strip_spacing_m;
  }
  const double radius = 0.5 * plan.strip_spacing_m;
  const double turn_speed = std::min({5.0, o.speed_mps, std::sqrt(kMaxTurnAccelMps2 * radius)});
  const double brake = std::max(10.0, (o.speed_mps * o.speed_mps - turn_speed * turn_speed) / (2.0 * kBrakeMps2));
  const double lead = o.speed_mps * (kPreRollS + 0.5) + 5.0;

  // The path, and the arc length of every trigger.
  Path path;
  std::vector<double> trigger_s;
  std::vector<int> trigger_strip;
  double u_start = -(half_len[0] + lead);  // strip 0 flies +u
  for (int k = 0; k < K; ++k) {
    const double dir = (k % 2 == 0) ? 1.0 : -1.0;
    const double u_end = k + 1 < K ? dir * (std::max(half_len[k], half_len[k + 1]) + brake) : dir * (half_len[k] + lead);
    const double s_line = path.total();
    path.AddLine({u_start, v[k]}, {u_end, v[k]});
    for (int m = 0; m < n[k]; ++m) {
      const double u = dir * (-half_len[k] + m * o.trigger_distance_m);
      trigger_s.push_back(s_line + std::abs(u - u_start));
      trigger_strip.push_back(k);
    }
    if (k + 1 < K) {
      const Eigen::Vector2d center(u_end, 0.5 * (v[k] + v[k + 1]));
      path.AddArc(center, radius, -0.5 * M_PI, dir * M_PI);
      u_start = u_end;
    }
  }

  // Arc length over time, RK4 on ds/dt = speed(s).
  const double dt = 0.002;
  std::vector<double> s_of_t{0.0};
  auto speed = [&](double s) { return path.Speed(s, o.speed_mps, turn_speed, brake); };
  while (s_of_t.back() < path.total()) {
    const double s = s_of_t.back();
    const double k1 = speed(s), k2 = speed(s + 0.5 * dt * k1), k3 = speed(s + 0.5 * dt * k2), k4 = speed(s + dt * k3);
    s_of_t.push_back(s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4));
  }
  const double t_path_end = (s_of_t.size() - 1) * dt;
  const double s_end = s_of_t.back();
  auto s_at = [&](double t) {
    if (t <= 0) return o.speed_mps * t;
    if (t >= t_path_end) return s_end + o.speed_mps * (t - t_path_end);
    const double x = t / dt;
    const size_t i = static_cast<size_t>(x);
    const double f = x - i;
    return s_of_t[i] + f * (s_of_t[i + 1] - s_of_t[i]);
  };
  auto t_at = [&](double s) {
    auto it = std::lower_bound(s_of_t.begin(), s_of_t.end(), s);
    if (it == s_of_t.begin()) return 0.0;
    const size_t i = static_cast<size_t>(it - s_of_t.begin());
    const double f = (s - s_of_t[i - 1]) / (s_of_t[i] - s_of_t[i - 1]);
    return (i - 1 + f) * dt;
  };

  // Position controls.
  const double az = scene.FieldAzimuthRad();
  const double ca = std::cos(az), sa = std::sin(az);
  const double agl_phase = rng.Uniform(0.0, 2.0 * M_PI), agl_phase2 = rng.Uniform(0.0, 2.0 * M_PI);
  auto world_xy = [&](double t) {
    const Eigen::Vector2d uv = path.At(s_at(t));
    return Eigen::Vector2d(ca * uv.x() - sa * uv.y(), sa * uv.x() + ca * uv.y());
  };
  const double t_lo = -kSplineMarginS, t_hi = t_path_end + kSplineMarginS;
  std::vector<Eigen::Vector3d> pos_ctrl;
  for (double t = t_lo; t <= t_hi + 1e-9; t += kPosKnotS) {
    const Eigen::Vector2d xy = world_xy(t);
    const double agl = o.agl_m + 3.0 * std::sin(2.0 * M_PI * t / 83.0 + agl_phase) +
                       0.3 * std::sin(2.0 * M_PI * t / 11.0 + agl_phase2);
    pos_ctrl.emplace_back(xy.x(), xy.y(), SmoothedGround(scene, xy.x(), xy.y()) + agl);
  }
  QuinticSpline position(t_lo, kPosKnotS, std::move(pos_ctrl));

  // Attitude controls.
  const double wind_dir = rng.Uniform(0.0, 2.0 * M_PI);
  const double wind_mps = rng.Uniform(1.0, 3.0);
  const Eigen::Vector3d wind(wind_mps * std::cos(wind_dir), wind_mps * std::sin(wind_dir), 0.0);
  const double crab_rad = rng.Uniform(1.5, 3.5) * M_PI / 180.0;
  Sinusoids wob_roll, wob_pitch, wob_yaw;
  wob_roll.Draw(&rng, 0.5 * M_PI / 180.0, 0.15, 1.2);
  wob_pitch.Draw(&rng, 0.5 * M_PI / 180.0, 0.15, 1.2);
  wob_yaw.Draw(&rng, 0.3 * M_PI / 180.0, 0.05, 0.5);
  std::vector<Eigen::Vector3d> rpy_ctrl;
  double prev_track = 0;
  bool first = true;
  const double t_rpy_lo = position.begin_time() + 0.05;
  const double t_rpy_hi = position.end_time() - 0.05;
  for (double t = t_rpy_lo; t <= t_rpy_hi; t += kRpyKnotS) {
    Eigen::Vector3d d[3];
    position.Evaluate(t, 2, d);
    double track = std::atan2(d[1].y(), d[1].x());
    if (!first) track = prev_track + std::remainder(track - prev_track, 2.0 * M_PI);
    first = false;
    prev_track = track;
    const double yaw = track + crab_rad * std::sin(wind_dir - track) + wob_yaw(t);
    const Eigen::Vector3d thrust = d[2] + Eigen::Vector3d(0, 0, kGravity) + kDragPerS * (d[1] - wind);
    const Eigen::Vector3d n = Eigen::AngleAxisd(-yaw, Eigen::Vector3d::UnitZ()) * thrust.normalized();
    const double roll = -std::asin(std::clamp(n.y(), -1.0, 1.0)) + wob_roll(t);
    const double pitch = std::atan2(n.x(), n.z()) + wob_pitch(t);
    rpy_ctrl.emplace_back(roll, pitch, yaw);
  }
  QuinticSpline rpy(t_rpy_lo, kRpyKnotS, std::move(rpy_ctrl));
  plan.trajectory = Trajectory(std::move(position), std::move(rpy));

  // Frames and the sensor span.
  plan.strip_begin_s.assign(K, 0.0);
  plan.strip_end_s.assign(K, 0.0);
  for (size_t i = 0; i < trigger_s.size(); ++i) {
    const double t = t_at(trigger_s[i]);
    plan.frame_t_ns.push_back(NanosOf(t));
    plan.frame_strip.push_back(trigger_strip[i]);
    const int k = trigger_strip[i];
    if (i == 0 || trigger_strip[i - 1] != k) plan.strip_begin_s[k] = t;
    plan.strip_end_s[k] = t;
  }
  plan.data_begin_ns = NanosOf(SecondsOf(plan.frame_t_ns.front()) - kPreRollS);
  plan.data_end_ns = NanosOf(SecondsOf(plan.frame_t_ns.back()) + kPreRollS);
  ORTHOFUSE_CHECK(SecondsOf(plan.data_begin_ns) > plan.trajectory.begin_time() &&
                      SecondsOf(plan.data_end_ns) < plan.trajectory.end_time(),
                  "sensor span outside the trajectory");
  return plan;
}

}  // namespace internal
}  // namespace sim
}  // namespace orthofuse
