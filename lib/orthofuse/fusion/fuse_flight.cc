// FuseFlight: initialisation, forward error-state EKF, backward smoother.
//
// Smoother between nodes. Let nodes k and k+1 sit at IMU samples a < b with
// no measurement in between; Phi_j is the one-step transition j -> j+1 and
// Q_j its noise. With the forward estimate at every sample j in [a, b] being
// the propagation of the update at a (so its error estimate is zero), the
// fixed-interval smoothed error at j is (RTS through the interval)
//   dx_j = P_{j|a} Phi(b, j)' lambda,   lambda = P_{b|a}^-1 (x_b^s [-] x_b^-).
// Writing P_{j|a} = Phi(j, a) P_a Phi(j, a)' + sum_{i<j} Phi(j, i+1) Q_i Phi(j, i+1)'
// and mu_j = Phi(b, j)' lambda gives two matrix-vector recursions:
//   mu_b = lambda,       mu_j = Phi_j' mu_{j+1}                (backward)
//   dx_a = P_a mu_a,     dx_{j+1} = Phi_j dx_j + Q_j mu_{j+1}  (forward)
// (with the covariance propagated in blocks of a few IMU steps, Q_j is the
// block's noise at a block's last step and zero inside it, as in the
// forward pass).
// dx_a is the RTS correction of node k and dx_b reproduces x_b^s [-] x_b^-,
// so the states between nodes are smoothed exactly at O(15^2) per sample.
// The 15x15 RTS covariance recursion runs only at the nodes.
#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "orthofuse/fusion/ekf.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace fusion {
namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kDegToRad = M_PI / 180.0;

std::string Sec(int64_t t_ns) {
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%.3f s", 1e-9 * static_cast<double>(t_ns));
  return buf;
}

double Seconds(int64_t dt_ns) { return 1e-9 * static_cast<double>(dt_ns); }

// A number for a message, with `digits` decimals.
std::string Num(double v, int digits) {
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

// A GNSS row prepared for the filter.
struct Fix {
  int64_t t_ns = 0;
  Vector3d antenna_in_world = Vector3d::Zero();  // m
  Vector3d sigma_m = Vector3d::Zero();           // as fused: scaled and floored
  Vector3d reported_sigma_m = Vector3d::Zero();  // as reported x sigma_scale
  bool has_heading = false;
  double yaw_rad = 0;  // ENU yaw of the body x axis
  double sigma_yaw_rad = 0;
};

// A symmetric 15x15 matrix as its upper triangle (column by column), to
// halve the memory of the stored forward covariances.
class PackedCovariance {
 public:
  void Pack(const ErrorCovariance& m) {
    double* out = upper_;
    for (int c = 0; c < kErrorDim; ++c) {
      for (int r = 0; r <= c; ++r) *out++ = m(r, c);
    }
  }
  void Unpack(ErrorCovariance* m) const {
    const double* in = upper_;
    for (int c = 0; c < kErrorDim; ++c) {
      for (int r = 0; r <= c; ++r) (*m)(r, c) = (*m)(c, r) = *in++;
    }
  }

 private:
  double upper_[kErrorDim * (kErrorDim + 1) / 2];
};

// The forward filter at one covariance node. Between nodes the forward
// states live in the output samples (attitude, position, velocity) and the
// biases are those of the preceding node (no update changes them there).
struct ForwardNode {
  size_t imu_index = 0;    // index in flight.imu.samples
  NavState x_pred, x_upd;  // before / after the GNSS update
  PackedCovariance p_pred, p_upd;
  Vector3d floor_var_m2 = Vector3d::Zero();  // see Gnss::correlated_error_fraction
};

struct Start {
  size_t imu_index = 0;
  size_t fix_index = 0;                                           // consumed by the initialisation
  size_t heading_fix_index = std::numeric_limits<size_t>::max();  // idem, if any
  NavState x;
  ErrorCovariance p = ErrorCovariance::Zero();
};

bool FixTypeUsed(GnssFix fix, const FusionOptions::Gnss& o) {
  switch (fix) {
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

double FixTypeSigmaScale(GnssFix fix, const FusionOptions::Gnss& o) {
  switch (fix) {
    case GnssFix::kSingle:
      return o.single_sigma_scale;
    case GnssFix::kDgps:
      return o.dgps_sigma_scale;
    case GnssFix::kRtkFloat:
      return o.rtk_float_sigma_scale;
    case GnssFix::kRtkFixed:
      return o.rtk_fixed_sigma_scale;
    case GnssFix::kNone:
      return 1.0;
  }
  return 1.0;
}

void Warn(FusionReport* report, const std::string& what) {
  ORTHOFUSE_LOG(kWarning, "fusion: " << what);
  report->warnings.push_back(what);
}

void CheckImu(const ImuSensor& imu, const std::string& file) {
  const auto& s = imu.samples;
  if (s.size() < 2) {
    throw InputError(file, 0, "the IMU needs at least 2 samples, it has " + std::to_string(s.size()));
  }
  for (size_t i = 0; i < s.size(); ++i) {
    if (!s[i].gyro_radps.allFinite() || !s[i].accel_mps2.allFinite()) {
      throw InputError(file, 0,
                       "IMU sample " + std::to_string(i) + " at " + Sec(s[i].t_ns) + " is not finite");
    }
    if (i > 0 && s[i].t_ns <= s[i - 1].t_ns) {
      throw InputError(file, 0,
                       "IMU timestamps not strictly increasing at sample " + std::to_string(i) + " (" +
                           Sec(s[i].t_ns) + " after " + Sec(s[i - 1].t_ns) + ")");
    }
  }
}

std::vector<Fix> PrepareFixes(const Flight& flight, const LocalFrame& frame, const FusionOptions& o,
                              const std::string& file, FusionReport* report) {
  const auto& rows = flight.gnss.samples;
  report->gnss_rows = static_cast<int>(rows.size());
  if (rows.empty()) throw InputError(file, 0, "no GNSS rows: the filter needs at least one valid fix");
  std::vector<Fix> fixes;
  fixes.reserve(rows.size());
  int with_position = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    const GnssSample& g = rows[i];
    if (i > 0 && g.t_ns <= rows[i - 1].t_ns) {
      throw InputError(
          file, 0,
          "GNSS timestamps not strictly increasing at row " + std::to_string(i) + " (" + Sec(g.t_ns) + ")");
    }
    if (!g.has_position()) {
      ++report->gnss_no_fix;
      continue;
    }
    ++with_position;
    if (!std::isfinite(g.position.lat_deg) || !std::isfinite(g.position.lon_deg) ||
        !std::isfinite(g.position.height_m) || !g.sigma_enu_m.allFinite() ||
        (g.sigma_enu_m.array() < 0).any()) {
      throw InputError(file, 0,
                       "GNSS row " + std::to_string(i) + " at " + Sec(g.t_ns) + " has fix " +
                           GnssFixName(g.fix) + " but a non-finite position or a bad sigma");
    }
    if (!FixTypeUsed(g.fix, o.gnss)) {
      ++report->gnss_fix_type_unused;
      continue;
    }
    Fix f;
    f.t_ns = g.t_ns;
    f.antenna_in_world = frame.ToEnu(g.position);
    f.reported_sigma_m = (o.gnss.sigma_scale * g.sigma_enu_m).cwiseMax(o.gnss.min_sigma_m);
    f.sigma_m = FixTypeSigmaScale(g.fix, o.gnss) * f.reported_sigma_m;
    if (o.gnss.use_heading && g.has_heading()) {
      f.has_heading = true;
      f.yaw_rad = WrapAngle(M_PI / 2 - g.heading_deg * kDegToRad);
      f.sigma_yaw_rad =
          std::max(o.gnss.sigma_scale * g.sigma_heading_deg, o.gnss.min_heading_sigma_deg) * kDegToRad;
    }
    fixes.push_back(f);
  }
  if (with_position == 0) {
    throw InputError(
        file, 0, "no valid GNSS fix: all " + std::to_string(rows.size()) + " rows have fix 0 (no position)");
  }
  if (fixes.empty()) {
    throw InputError(file, 0,
                     "no usable GNSS fix: the " + std::to_string(with_position) +
                         " fixes with a position are of types disabled in FusionOptions::gnss");
  }
  for (size_t i = 1; i < fixes.size(); ++i) {
    if (Seconds(fixes[i].t_ns - fixes[i - 1].t_ns) > o.gnss.gap_s) {
      report->gnss_gaps.push_back({fixes[i - 1].t_ns, fixes[i].t_ns});
    }
  }
  return fixes;
}

size_t NearestImuIndex(const std::vector<ImuSample>& imu, int64_t t_ns) {
  auto it = std::lower_bound(imu.begin(), imu.end(), t_ns,
                             [](const ImuSample& s, int64_t t) { return s.t_ns < t; });
  if (it == imu.end()) return imu.size() - 1;
  const size_t i = static_cast<size_t>(it - imu.begin());
  if (i > 0 && t_ns - imu[i - 1].t_ns < imu[i].t_ns - t_ns) return i - 1;
  return i;
}

// Rotation body(j0) <- body(t) by integrating the gyro (zero bias) from
// sample j0 to t_ns.
Quaterniond IntegrateGyro(const std::vector<ImuSample>& imu, size_t j0, int64_t t_ns) {
  Quaterniond q = Quaterniond::Identity();
  size_t j = j0;
  for (; j + 1 < imu.size() && imu[j + 1].t_ns <= t_ns; ++j) {
    const double dt = Seconds(imu[j + 1].t_ns - imu[j].t_ns);
    q = q * ExpQuat(0.5 * dt * (imu[j].gyro_radps + imu[j + 1].gyro_radps));
  }
  if (t_ns > imu[j].t_ns) q = q * ExpQuat(Seconds(t_ns - imu[j].t_ns) * imu[j].gyro_radps);
  return q.normalized();
}

// Mean over [t(j0), t(j0) + window] of the specific force rotated into
// body(j0) by the gyro (zero bias).
Vector3d MeanSpecificForce(const std::vector<ImuSample>& imu, size_t j0, double window_s) {
  Quaterniond q = Quaterniond::Identity();
  Vector3d sum = imu[j0].accel_mps2;
  int n = 1;
  const int64_t end_ns = imu[j0].t_ns + static_cast<int64_t>(window_s * 1e9);
  for (size_t j = j0; j + 1 < imu.size() && imu[j + 1].t_ns <= end_ns; ++j) {
    const double dt = Seconds(imu[j + 1].t_ns - imu[j].t_ns);
    q = q * ExpQuat(0.5 * dt * (imu[j].gyro_radps + imu[j + 1].gyro_radps));
    sum += q * imu[j + 1].accel_mps2;
    ++n;
  }
  return sum / n;
}

// A yaw observation used by the initialisation.
struct YawObservation {
  bool found = false;
  int64_t t_ns = 0;
  double yaw_rad = 0;
  double sigma_rad = 0;
  size_t heading_fix = std::numeric_limits<size_t>::max();
};

YawObservation FirstHeading(const std::vector<Fix>& fixes, size_t from) {
  YawObservation y;
  for (size_t i = from; i < fixes.size(); ++i) {
    if (!fixes[i].has_heading) continue;
    y.found = true;
    y.t_ns = fixes[i].t_ns;
    y.yaw_rad = fixes[i].yaw_rad;
    y.sigma_rad = fixes[i].sigma_yaw_rad;
    y.heading_fix = i;
    break;
  }
  return y;
}

YawObservation FirstTrack(const std::vector<Fix>& fixes, size_t from, const FusionOptions::Init& o) {
  YawObservation y;
  const int64_t baseline_ns = static_cast<int64_t>(o.track_baseline_s * 1e9);
  size_t b = from;
  for (size_t a = from; a < fixes.size(); ++a) {
    b = std::max(b, a + 1);
    while (b < fixes.size() && fixes[b].t_ns - fixes[a].t_ns < baseline_ns) ++b;
    if (b >= fixes.size()) break;
    // Skip pairs across a gap (the track would average over the gap).
    if (fixes[b].t_ns - fixes[a].t_ns > 2 * baseline_ns) continue;
    const Vector3d d = fixes[b].antenna_in_world - fixes[a].antenna_in_world;
    const double dt = Seconds(fixes[b].t_ns - fixes[a].t_ns);
    const double speed = std::hypot(d.x(), d.y()) / dt;
    if (speed < o.min_track_speed_mps) continue;
    y.found = true;
    y.t_ns = fixes[a].t_ns + (fixes[b].t_ns - fixes[a].t_ns) / 2;
    y.yaw_rad = std::atan2(d.y(), d.x());
    // The track itself: horizontal position noise over the baseline.
    const double sigma_track =
        std::hypot(fixes[a].sigma_m.head<2>().norm(), fixes[b].sigma_m.head<2>().norm()) / (speed * dt);
    y.sigma_rad = std::hypot(o.track_yaw_sigma_deg * kDegToRad, sigma_track);
    break;
  }
  return y;
}

Start Initialise(const Flight& flight, const std::vector<Fix>& fixes, const FusionOptions& o,
                 const std::string& gnss_file, FusionReport* report) {
  const auto& imu = flight.imu.samples;
  const int64_t tolerance_ns = (imu[1].t_ns - imu[0].t_ns) / 2;
  size_t f0 = 0;
  while (f0 < fixes.size() && fixes[f0].t_ns < imu.front().t_ns - tolerance_ns) ++f0;
  if (f0 == fixes.size() || fixes[f0].t_ns > imu.back().t_ns) {
    throw InputError(
        gnss_file, 0,
        "no GNSS fix inside the IMU time span [" + Sec(imu.front().t_ns) + ", " + Sec(imu.back().t_ns) + "]");
  }
  const int64_t max_delay_ns = static_cast<int64_t>(o.init.max_yaw_delay_s * 1e9);

  // Yaw: the dual-antenna heading if it comes soon enough, else the track.
  YawObservation heading = FirstHeading(fixes, f0);
  YawObservation yaw;
  if (heading.found && heading.t_ns - fixes[f0].t_ns <= max_delay_ns) {
    yaw = heading;
    report->init_attitude_source = "gravity + dual-antenna heading";
  } else {
    YawObservation track = FirstTrack(fixes, f0, o.init);
    if (heading.found && (!track.found || heading.t_ns <= track.t_ns)) {
      yaw = heading;
      report->init_attitude_source = "gravity + dual-antenna heading";
    } else if (track.found) {
      yaw = track;
      report->init_attitude_source = "gravity + GNSS track";
      Warn(report,
           std::string(flight.HasHeading() && o.gnss.use_heading ? "no heading at the start" : "no heading") +
               ": yaw initialised from GNSS track at " + Sec(track.t_ns));
    } else {
      throw InputError(
          gnss_file, 0,
          "cannot initialise the yaw: no dual-antenna heading and the GNSS track never reaches " +
              Num(o.init.min_track_speed_mps, 1) + " m/s");
    }
  }
  if (yaw.t_ns - fixes[f0].t_ns > max_delay_ns) {
    const size_t old = f0;
    while (f0 + 1 < fixes.size() && fixes[f0].t_ns < yaw.t_ns - max_delay_ns) ++f0;
    Warn(report, "filter starts at " + Sec(fixes[f0].t_ns) + " instead of " + Sec(fixes[old].t_ns) +
                     ": no yaw observation before " + Sec(yaw.t_ns));
  }

  Start st;
  st.fix_index = f0;
  st.heading_fix_index = yaw.heading_fix;
  st.imu_index = NearestImuIndex(imu, fixes[f0].t_ns);
  const size_t j0 = st.imu_index;
  const int64_t t0 = imu[j0].t_ns;

  // Roll and pitch: gravity is the mean specific force (up) in body(j0).
  const Vector3d f = MeanSpecificForce(imu, j0, o.init.gravity_window_s);
  const double g_norm = f.norm();
  if (g_norm < 4.9 || g_norm > 14.7) {
    Warn(report, "mean specific force at the start is " + Num(g_norm, 2) +
                     " m/s^2, far from gravity: roll and pitch may be wrong");
  }
  const double roll = std::atan2(f.y(), f.z());
  const double pitch = std::atan2(-f.x(), std::hypot(f.y(), f.z()));
  const Quaterniond tilt =
      Quaterniond(Eigen::AngleAxisd(pitch, Vector3d::UnitY()) * Eigen::AngleAxisd(roll, Vector3d::UnitX()));
  // Yaw: make the body x axis at the observation time point along yaw.
  const Quaterniond rel = IntegrateGyro(imu, j0, std::max(yaw.t_ns, t0));
  const Vector3d u = tilt * (rel * Vector3d::UnitX());
  const double psi = yaw.yaw_rad - std::atan2(u.y(), u.x());
  st.x.world_from_body = (Quaterniond(Eigen::AngleAxisd(psi, Vector3d::UnitZ())) * tilt).normalized();
  const double sigma_yaw =
      std::hypot(yaw.sigma_rad, o.init.gyro_bias_sigma_radps * std::abs(Seconds(yaw.t_ns - t0)));

  // Velocity from the first fixes over the baseline.
  const Fix& a = fixes[f0];
  const int64_t vb_ns = static_cast<int64_t>(o.init.velocity_baseline_s * 1e9);
  size_t fb = f0 + 1;
  while (fb < fixes.size() && fixes[fb].t_ns - a.t_ns < vb_ns) ++fb;
  double sigma_v = 10.0;
  if (fb < fixes.size() && fixes[fb].t_ns - a.t_ns <= 3 * vb_ns) {
    const double dt = Seconds(fixes[fb].t_ns - a.t_ns);
    st.x.v_in_world = (fixes[fb].antenna_in_world - a.antenna_in_world) / dt;
    sigma_v =
        std::hypot(o.init.velocity_sigma_mps, std::hypot(a.sigma_m.norm(), fixes[fb].sigma_m.norm()) / dt);
  } else {
    Warn(report, "no second GNSS fix within " + Num(3 * o.init.velocity_baseline_s, 2) +
                     " s of the first: initial velocity unknown (0 +- 10 m/s)");
  }
  st.x.p_in_world = a.antenna_in_world - st.x.world_from_body * flight.gnss.lever_arm_m -
                    Seconds(a.t_ns - t0) * st.x.v_in_world;

  const double srp = o.init.roll_pitch_sigma_deg * kDegToRad;
  st.p.diagonal().segment<3>(kTheta) << srp * srp, srp * srp, sigma_yaw * sigma_yaw;
  st.p.diagonal().segment<3>(kPos) = a.sigma_m.cwiseAbs2();
  st.p.diagonal().segment<3>(kVel).setConstant(sigma_v * sigma_v);
  st.p.diagonal().segment<3>(kGyroBias).setConstant(std::pow(o.init.gyro_bias_sigma_radps, 2));
  st.p.diagonal().segment<3>(kAccelBias).setConstant(std::pow(o.init.accel_bias_sigma_mps2, 2));
  return st;
}

// Sequential GNSS updates at one node, with gating and its reset.
class GnssUpdater {
 public:
  GnssUpdater(const Flight& flight, const FusionOptions& o, FusionReport* report)
      : lever_arm_m_(flight.gnss.lever_arm_m), o_(o), report_(report) {}

  // The gating streaks (ForwardState).
  void SaveTo(ForwardState* s) const {
    s->position_streak = position_streak_;
    s->heading_streak = heading_streak_;
    s->streak_start_ns = streak_start_ns_;
  }
  void RestoreFrom(const ForwardState& s) {
    position_streak_ = s.position_streak;
    heading_streak_ = s.heading_streak;
    streak_start_ns_ = s.streak_start_ns;
  }

  void Update(const Fix& fix, size_t fix_index, size_t skip_heading_index, int64_t t_node_ns,
              const Vector3d& gyro_unbiased, NavState* x, ErrorCovariance* p) {
    const double dt = Seconds(fix.t_ns - t_node_ns);
    const double pos_gate = o_.gating.enabled ? o_.gating.position_chi2 : 0.0;
    Eigen::Matrix<double, 3, kErrorDim> h;
    const Vector3d y = fix.antenna_in_world - PredictAntenna(*x, lever_arm_m_, gyro_unbiased, dt, &h);
    const Matrix3d r = fix.sigma_m.cwiseAbs2().asDiagonal();
    ErrorVector dx;
    double nis;
    if (KalmanUpdate<3>(y, h, r, pos_gate, p, &dx, &nis)) {
      InjectError(dx, x);
      ++report_->gnss_used;
      position_streak_ = 0;
    } else if (++position_streak_ >= o_.gating.max_consecutive_rejections) {
      // The filter has drifted away from a consistent run of fixes: widen
      // its position / velocity uncertainty to the innovation and fuse.
      const double span_s = std::max(Seconds(fix.t_ns - streak_start_ns_), 0.1);
      p->block<3, 3>(kPos, kPos) += y * y.transpose();
      p->block<3, 3>(kVel, kVel) += (y * y.transpose()) / (span_s * span_s);
      KalmanUpdate<3>(y, h, r, 0.0, p, &dx, &nis);
      InjectError(dx, x);
      ++report_->gnss_used;
      ++report_->gating_resets;
      Warn(report_, "GNSS gating reset at " + Sec(fix.t_ns) + ": " + std::to_string(position_streak_) +
                        " consecutive fixes rejected, the filter was re-anchored (innovation " +
                        Num(y.norm(), 3) + " m)");
      position_streak_ = 0;
    } else {
      if (position_streak_ == 1) streak_start_ns_ = fix.t_ns;
      ++report_->gnss_rejected;
      report_->gnss_rejected_t_ns.push_back(fix.t_ns);
    }

    if (!fix.has_heading) return;
    if (fix_index == skip_heading_index) {
      ++report_->heading_used;  // consumed by the initialisation
      return;
    }
    double yaw;
    Eigen::Matrix<double, 1, kErrorDim> hy;
    if (!PredictYaw(*x, gyro_unbiased, dt, &yaw, &hy)) return;
    const Eigen::Matrix<double, 1, 1> yy(WrapAngle(fix.yaw_rad - yaw));
    const Eigen::Matrix<double, 1, 1> ry(fix.sigma_yaw_rad * fix.sigma_yaw_rad);
    const double yaw_gate = o_.gating.enabled ? o_.gating.heading_chi2 : 0.0;
    if (KalmanUpdate<1>(yy, hy, ry, yaw_gate, p, &dx, &nis)) {
      InjectError(dx, x);
      ++report_->heading_used;
      heading_streak_ = 0;
    } else if (++heading_streak_ >= o_.gating.max_consecutive_rejections) {
      (*p)(kTheta + 2, kTheta + 2) += yy(0) * yy(0);
      KalmanUpdate<1>(yy, hy, ry, 0.0, p, &dx, &nis);
      InjectError(dx, x);
      ++report_->heading_used;
      ++report_->gating_resets;
      Warn(report_, "heading gating reset at " + Sec(fix.t_ns) + ": " + std::to_string(heading_streak_) +
                        " consecutive headings rejected (innovation " + Num(yy(0) / kDegToRad, 2) + " deg)");
      heading_streak_ = 0;
    } else {
      ++report_->heading_rejected;
      report_->heading_rejected_t_ns.push_back(fix.t_ns);
    }
  }

 private:
  Vector3d lever_arm_m_;
  const FusionOptions& o_;
  FusionReport* report_;
  int position_streak_ = 0;
  int heading_streak_ = 0;
  int64_t streak_start_ns_ = 0;
};

StepNoise NoiseFor(const ImuNoise& n, const FusionOptions::Imu& o, double dt) {
  return StepNoise::FromDensities(
      o.gyro_noise_scale * n.gyro_noise_density, o.accel_noise_scale * n.accel_noise_density,
      o.gyro_random_walk_scale * n.gyro_random_walk, o.accel_random_walk_scale * n.accel_random_walk, dt);
}

FusedTrajectory::Sample ToSample(int64_t t_ns, const NavState& x) {
  FusedTrajectory::Sample s;
  s.t_ns = t_ns;
  s.world_from_body = x.world_from_body;
  s.p_in_world = x.p_in_world;
  s.v_in_world = x.v_in_world;
  return s;
}

FusedTrajectory::Node ToNode(int64_t t_ns, const NavState& x, const ErrorCovariance& before,
                             const ErrorCovariance& after, const Vector3d& floor_var_m2) {
  FusedTrajectory::Node n;
  n.t_ns = t_ns;
  n.covariance_before = before.topLeftCorner<6, 6>();
  n.covariance_after = after.topLeftCorner<6, 6>();
  n.covariance_before.diagonal().tail<3>() += floor_var_m2;
  n.covariance_after.diagonal().tail<3>() += floor_var_m2;
  n.velocity_sigma_mps = after.diagonal().segment<3>(kVel).cwiseMax(0.0).cwiseSqrt();
  n.gyro_bias_radps = x.gyro_bias_radps;
  n.accel_bias_mps2 = x.accel_bias_mps2;
  return n;
}

// Variance the reported position never drops below near a fix (see
// FusionOptions::Gnss::correlated_error_fraction).
Vector3d FloorVariance(const Fix& fix, const FusionOptions::Gnss& o) {
  return (o.correlated_error_fraction * fix.reported_sigma_m).cwiseAbs2();
}

// Solves P x = b for a covariance P via a Cholesky factor of D P D with
// D = diag(P)^-1/2 (the state mixes rad, m and rad/s scales).
class CovarianceSolver {
 public:
  explicit CovarianceSolver(const ErrorCovariance& p)
      : d_(p.diagonal().cwiseSqrt().cwiseInverse()), llt_(d_.asDiagonal() * p * d_.asDiagonal()) {
    ORTHOFUSE_CHECK(llt_.info() == Eigen::Success, "predicted covariance not positive definite");
  }
  template <typename Rhs>
  Rhs Solve(const Rhs& b) const {
    return d_.asDiagonal() * llt_.solve(d_.asDiagonal() * b);
  }

 private:
  ErrorVector d_;
  Eigen::LLT<ErrorCovariance> llt_;
};

}  // namespace

std::string FlightFilePath(const Flight& flight, const std::string& relative) {
  if (!flight.root.empty()) return flight.root + "/" + relative;
  return "<in-memory flight '" + flight.name + "'>/" + relative;
}

namespace {

bool SameSample(const ImuSample& a, const ImuSample& b) {
  return a.t_ns == b.t_ns && a.gyro_radps == b.gyro_radps && a.accel_mps2 == b.accel_mps2;
}

// FuseFlight (from == nullptr) or its continuation from a kept forward
// state (FuseFlightFrom); captures the states keep_at_ns asks for.
FusedTrajectory Fuse(const Flight& flight, const LocalFrame& frame, const FusionOptions& options,
                     const ForwardState* from, const std::vector<int64_t>& keep_at_ns,
                     std::vector<ForwardState>* kept, FusionReport* report_out) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("FusionOptions: " + problem);
  FusionReport local_report;
  FusionReport* report = report_out ? report_out : &local_report;
  *report = FusionReport();
  const std::string imu_file = FlightFilePath(flight, "imu0/data.csv");
  const std::string gnss_file = FlightFilePath(flight, "gnss0/data.csv");
  const auto& imu = flight.imu.samples;

  CheckImu(flight.imu, imu_file);
  const auto& frames = flight.cam.frames;
  if (!frames.empty()) {
    // (A continuation only covers its window: the frames before it were fused before.)
    if (from == nullptr && frames.front().t_ns < imu.front().t_ns) {
      throw InputError(imu_file, 0,
                       "no IMU samples before the first frame: the IMU starts at " + Sec(imu.front().t_ns) +
                           ", the first frame is at " + Sec(frames.front().t_ns));
    }
    if (frames.back().t_ns > imu.back().t_ns) {
      throw InputError(imu_file, 0,
                       "no IMU samples after the last frame: the IMU ends at " + Sec(imu.back().t_ns) +
                           ", the last frame is at " + Sec(frames.back().t_ns));
    }
  }
  const std::vector<Fix> fixes = PrepareFixes(flight, frame, options, gnss_file, report);
  for (const TimeGap& g : report->gnss_gaps) {
    Warn(report,
         "GNSS gap of " + Num(g.duration_s(), 2) + " s from " + Sec(g.begin_t_ns) + ": coasting on the IMU");
  }

  Start start;
  if (from == nullptr) {
    start = Initialise(flight, fixes, options, gnss_file, report);
  } else {
    // The kept node's sample must be in this flight, bit for bit, and its
    // fixes the same (the flight extends the one the state was taken from).
    const auto it = std::lower_bound(imu.begin(), imu.end(), from->t_ns,
                                     [](const ImuSample& s, int64_t t) { return s.t_ns < t; });
    if (it == imu.end() || !SameSample(*it, from->sample) || it + 1 == imu.end()) {
      throw InputError(imu_file, 0,
                       "FuseFlightFrom: the IMU samples do not hold the kept state's sample at " + Sec(from->t_ns) +
                           " (or nothing after it)");
    }
    if (from->next_fix > fixes.size() ||
        from->fixes_before_ns != (from->next_fix > 0 ? fixes[from->next_fix - 1].t_ns : 0)) {
      throw InputError(gnss_file, 0,
                       "FuseFlightFrom: the GNSS fixes are not those the kept state at " + Sec(from->t_ns) +
                           " was fused with");
    }
    start.imu_index = static_cast<size_t>(it - imu.begin());
    start.heading_fix_index = from->heading_fix_index;
    start.x = from->x;
    start.p = from->p;
    const FusionReport& r = from->report;
    report->gnss_used = r.gnss_used;
    report->gnss_rejected = r.gnss_rejected;
    report->gnss_rejected_t_ns = r.gnss_rejected_t_ns;
    report->gating_resets = r.gating_resets;
    report->heading_used = r.heading_used;
    report->heading_rejected = r.heading_rejected;
    report->heading_rejected_t_ns = r.heading_rejected_t_ns;
    report->imu_gaps = r.imu_gaps;
    report->init_attitude_source = r.init_attitude_source;
  }
  const size_t j0 = start.imu_index;
  if (from == nullptr && !frames.empty() && frames.front().t_ns < imu[j0].t_ns) {
    throw InputError(gnss_file, 0,
                     "the filter can only start at " + Sec(imu[j0].t_ns) +
                         " (first usable GNSS fix and yaw), after the first frame at " +
                         Sec(frames.front().t_ns));
  }
  if (from == nullptr && flight.radar && !flight.radar->scans.empty() &&
      (flight.radar->scans.front().t_ns < imu[j0].t_ns ||
       flight.radar->scans.back().t_ns > imu.back().t_ns)) {
    Warn(report, "some radar scans lie outside the fused time range [" + Sec(imu[j0].t_ns) + ", " +
                     Sec(imu.back().t_ns) + "]: they have no prior pose");
  }

  const double g = options.imu.gravity_mps2 > 0
                       ? options.imu.gravity_mps2
                       : NormalGravity(frame.origin().lat_deg, frame.origin().height_m);
  const Vector3d gravity_in_world(0, 0, -g);
  const int64_t node_ns = static_cast<int64_t>(options.max_node_interval_s * 1e9);
  const int64_t block_ns = static_cast<int64_t>(options.covariance_interval_s * 1e9);
  const int64_t imu_gap_ns = static_cast<int64_t>(options.imu.gap_s * 1e9);
  const size_t n = imu.size() - j0;  // states
  report->imu_samples = static_cast<int>(n);
  report->start_t_ns = imu[j0].t_ns;
  report->end_t_ns = imu.back().t_ns;
  if (from == nullptr) {
    report->gnss_outside = static_cast<int>(start.fix_index);
    ++report->gnss_used;  // the initialising fix
    if (start.heading_fix_index == start.fix_index) ++report->heading_used;
  } else {
    report->gnss_outside = from->report.gnss_outside;
  }

  // ---------------------------------------------------------------- forward
  Timer timer;
  std::vector<FusedTrajectory::Sample> samples(n);
  std::vector<ForwardNode> nodes;
  nodes.reserve(static_cast<size_t>((imu.back().t_ns - imu[j0].t_ns) / std::max<int64_t>(node_ns, 1)) +
                fixes.size() - (from ? from->next_fix : 0) + 2);
  NavState x = start.x;
  ErrorCovariance p = start.p;
  samples[0] = ToSample(imu[j0].t_ns, x);
  Vector3d floor_var = from ? from->floor_var_m2 : FloorVariance(fixes[start.fix_index], options.gnss);
  {
    ForwardNode& first = nodes.emplace_back();
    first.imu_index = j0;
    first.x_pred = from ? from->x_pred : x;
    first.x_upd = x;
    first.p_pred.Pack(from ? from->p_pred : p);
    first.p_upd.Pack(p);
    first.floor_var_m2 = floor_var;
  }
  GnssUpdater updater(flight, options, report);
  if (from) updater.RestoreFrom(*from);
  size_t next_fix = from ? from->next_fix : start.fix_index + 1;
  // At a node the covariance block has just ended: a continuation starts as a run does.
  Transition step, block = Transition::Identity();
  int64_t t_node = imu[j0].t_ns, t_block = imu[j0].t_ns;
  size_t next_keep = 0;
  while (next_keep < keep_at_ns.size() && keep_at_ns[next_keep] <= imu[j0].t_ns) ++next_keep;
  for (size_t j = j0; j + 1 < imu.size(); ++j) {
    const ImuSample& a = imu[j];
    const ImuSample& b = imu[j + 1];
    const int64_t dt_ns = b.t_ns - a.t_ns;
    if (dt_ns > imu_gap_ns) report->imu_gaps.push_back({a.t_ns, b.t_ns});
    PropagateImu(a, b, gravity_in_world, &x, &step);
    block = step.After(block);
    const bool last = j + 2 == imu.size();
    const int64_t boundary = last ? b.t_ns + dt_ns / 2 : b.t_ns + (imu[j + 2].t_ns - b.t_ns) / 2;
    const bool measurement = next_fix < fixes.size() && fixes[next_fix].t_ns <= boundary;
    const bool is_node = measurement || last || b.t_ns - t_node >= node_ns;
    if (is_node || b.t_ns - t_block >= block_ns) {
      // Covariance block (see FusionOptions::covariance_interval_s).
      block.PropagateCovariance(&p);
      NoiseFor(flight.imu.noise, options.imu, Seconds(b.t_ns - t_block)).AddTo(&p);
      block = Transition::Identity();
      t_block = b.t_ns;
    }
    if (is_node) {
      ForwardNode& node = nodes.emplace_back();
      node.imu_index = j + 1;
      node.x_pred = x;
      node.p_pred.Pack(p);
      const Vector3d gyro_unbiased = b.gyro_radps - x.gyro_bias_radps;
      if (measurement) floor_var.setZero();
      int fused = 0;
      // A kept state: not at the last sample, whose node depends on where
      // this run's samples end (a longer run has no node there, or another one).
      const bool keep = kept != nullptr && next_keep < keep_at_ns.size() && b.t_ns >= keep_at_ns[next_keep] && !last;
      ErrorCovariance p_pred;
      if (keep) p_pred = p;
      for (; next_fix < fixes.size() && fixes[next_fix].t_ns <= boundary; ++next_fix) {
        updater.Update(fixes[next_fix], next_fix, start.heading_fix_index, b.t_ns, gyro_unbiased, &x, &p);
        floor_var += FloorVariance(fixes[next_fix], options.gnss);
        ++fused;
      }
      if (fused > 1) floor_var /= fused;
      node.x_upd = x;
      node.p_upd.Pack(p);
      node.floor_var_m2 = floor_var;
      t_node = b.t_ns;
      if (keep) {
        ForwardState& st = kept->emplace_back();
        st.t_ns = b.t_ns;
        st.sample = b;
        st.x_pred = node.x_pred;
        st.x = x;
        st.p_pred = p_pred;
        st.p = p;
        st.floor_var_m2 = floor_var;
        st.next_fix = next_fix;
        st.fixes_before_ns = next_fix > 0 ? fixes[next_fix - 1].t_ns : 0;
        st.heading_fix_index = start.heading_fix_index;
        updater.SaveTo(&st);
        st.report = *report;
        st.report.warnings.clear();
        while (next_keep < keep_at_ns.size() && keep_at_ns[next_keep] <= b.t_ns) ++next_keep;
      }
    }
    samples[j + 1 - j0] = ToSample(b.t_ns, x);
  }
  report->gnss_outside += static_cast<int>(fixes.size() - next_fix);
  report->nodes = static_cast<int>(nodes.size());
  report->forward_seconds = timer.ElapsedSeconds();
  for (const TimeGap& gap : report->imu_gaps) {
    Warn(report, "IMU gap of " + Num(gap.duration_s(), 3) + " s from " + Sec(gap.begin_t_ns));
  }
  if (fixes.back().t_ns < imu.back().t_ns - static_cast<int64_t>(options.gnss.gap_s * 1e9)) {
    Warn(report, "the last GNSS fix is at " + Sec(fixes.back().t_ns) + ": coasting on the IMU to " +
                     Sec(imu.back().t_ns));
  }

  std::vector<FusedTrajectory::Node> out_nodes(nodes.size());
  ErrorCovariance pa, pb;
  if (options.online) {
    for (size_t k = 0; k < nodes.size(); ++k) {
      nodes[k].p_pred.Unpack(&pb);
      nodes[k].p_upd.Unpack(&pa);
      out_nodes[k] = ToNode(imu[nodes[k].imu_index].t_ns, nodes[k].x_upd, pb, pa, nodes[k].floor_var_m2);
    }
    report->smoothed = false;
    return FusedTrajectory(std::move(samples), std::move(out_nodes), false);
  }

  // ---------------------------------------------------------------- backward
  timer.Restart();
  size_t max_len = 0;
  for (size_t k = 1; k < nodes.size(); ++k) {
    max_len = std::max(max_len, nodes[k].imu_index - nodes[k - 1].imu_index);
  }
  std::vector<Transition> phis(max_len);
  std::vector<StepNoise> noises(max_len);
  std::vector<ErrorVector> mus(max_len + 1);

  NavState xs_next = nodes.back().x_upd;
  ErrorCovariance ps_next;
  nodes.back().p_upd.Unpack(&ps_next);
  out_nodes.back() = ToNode(imu.back().t_ns, xs_next, ps_next, ps_next, nodes.back().floor_var_m2);
  for (size_t k = nodes.size() - 1; k-- > 0;) {
    const ForwardNode& na = nodes[k];
    const ForwardNode& nb = nodes[k + 1];
    const size_t ja = na.imu_index;
    const size_t len = nb.imu_index - ja;
    na.p_upd.Unpack(&pa);
    nb.p_pred.Unpack(&pb);
    const CovarianceSolver solver(pb);
    // Re-linearise the interval exactly as the forward pass did (same
    // states, same IMU samples, same arithmetic) and compose its transition.
    // The same covariance blocks too: their noise enters at their ends.
    Transition phi_ab = Transition::Identity();
    NavState fwd = na.x_upd;
    int64_t t_block_b = imu[ja].t_ns;
    for (size_t i = 0; i < len; ++i) {
      const FusedTrajectory::Sample& sf = samples[ja + i - j0];
      fwd.world_from_body = sf.world_from_body;
      fwd.p_in_world = sf.p_in_world;
      fwd.v_in_world = sf.v_in_world;
      ImuTransition(imu[ja + i], imu[ja + i + 1], fwd, &phis[i]);
      phi_ab = phis[i].After(phi_ab);
      const int64_t t_end = imu[ja + i + 1].t_ns;
      if (i + 1 == len || t_end - t_block_b >= block_ns) {
        noises[i] = NoiseFor(flight.imu.noise, options.imu, Seconds(t_end - t_block_b));
        t_block_b = t_end;
      } else {
        noises[i] = StepNoise();
      }
    }
    mus[len] = solver.Solve(StateDifference(xs_next, nb.x_pred));
    for (size_t i = len; i-- > 0;) mus[i] = phis[i].ApplyTransposed(mus[i + 1]);
    ErrorVector d = pa * mus[0];
    NavState xs = na.x_upd;
    InjectError(d, &xs);
    samples[ja - j0] = ToSample(imu[ja].t_ns, xs);
    for (size_t i = 0; i + 1 < len; ++i) {
      d = phis[i].Apply(d) + noises[i].Apply(mus[i + 1]);
      FusedTrajectory::Sample& sf = samples[ja + i + 1 - j0];
      fwd.world_from_body = sf.world_from_body;
      fwd.p_in_world = sf.p_in_world;
      fwd.v_in_world = sf.v_in_world;
      InjectError(d, &fwd);
      sf = ToSample(sf.t_ns, fwd);
    }
    // RTS covariance: C' = P_{b|a}^-1 Phi P_a, P_a^s = P_a + C (P_b^s - P_{b|a}) C'.
    ErrorCovariance phi_pa = pa;
    phi_ab.LeftMultiply(&phi_pa);
    const ErrorCovariance ct = solver.Solve(phi_pa);
    ps_next -= pb;
    const ErrorCovariance dp_ct = ps_next.lazyProduct(ct);
    pa.noalias() += ct.transpose().lazyProduct(dp_ct);
    ps_next = 0.5 * (pa + pa.transpose());
    xs_next = xs;
    out_nodes[k] = ToNode(imu[ja].t_ns, xs, ps_next, ps_next, na.floor_var_m2);
  }
  report->smoothed = true;
  report->smoother_seconds = timer.ElapsedSeconds();
  return FusedTrajectory(std::move(samples), std::move(out_nodes), true);
}

}  // namespace

FusedTrajectory FuseFlight(const Flight& flight, const LocalFrame& frame, const FusionOptions& options,
                           FusionReport* report) {
  return Fuse(flight, frame, options, nullptr, {}, nullptr, report);
}

FusedTrajectory FuseFlightFrom(const Flight& flight, const LocalFrame& frame, const FusionOptions& options,
                               const ForwardState* from, const std::vector<int64_t>& keep_at_ns,
                               std::vector<ForwardState>* kept, FusionReport* report) {
  if (!std::is_sorted(keep_at_ns.begin(), keep_at_ns.end()))
    throw OptionsError("FuseFlightFrom: keep_at_ns must be in increasing order");
  return Fuse(flight, frame, options, from, keep_at_ns, kept, report);
}

}  // namespace fusion
}  // namespace orthofuse
