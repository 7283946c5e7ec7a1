#include "orthofuse/fusion/options.h"

#include <cmath>
#include <sstream>

namespace orthofuse {
namespace fusion {
namespace {

// "" if lo <= v <= hi (with the bounds' inclusivity), else the problem.
std::string Range(const char* name, double v, double lo, bool lo_inclusive, double hi = INFINITY) {
  const bool ok = std::isfinite(v) && (lo_inclusive ? v >= lo : v > lo) && v <= hi;
  if (ok) return "";
  std::ostringstream s;
  s << name << " = " << v << " must be " << (lo_inclusive ? ">= " : "> ") << lo;
  if (std::isfinite(hi)) s << " and <= " << hi;
  return s.str();
}

}  // namespace

std::string FusionOptions::Validate() const {
  const std::string checks[] = {
      Range("max_node_interval_s", max_node_interval_s, 0, false, 10.0),
      Range("covariance_interval_s", covariance_interval_s, 0, true, 1.0),
      Range("imu.gyro_noise_scale", imu.gyro_noise_scale, 1e-3, true),
      Range("imu.accel_noise_scale", imu.accel_noise_scale, 1e-3, true),
      Range("imu.gyro_random_walk_scale", imu.gyro_random_walk_scale, 1e-3, true),
      Range("imu.accel_random_walk_scale", imu.accel_random_walk_scale, 1e-3, true),
      imu.gravity_mps2 == 0 ? std::string() : Range("imu.gravity_mps2", imu.gravity_mps2, 9.0, true, 10.5),
      Range("imu.gap_s", imu.gap_s, 0, false),
      Range("gnss.sigma_scale", gnss.sigma_scale, 0.1, true),
      Range("gnss.min_sigma_m", gnss.min_sigma_m, 0, false),
      Range("gnss.min_heading_sigma_deg", gnss.min_heading_sigma_deg, 0, false),
      Range("gnss.gap_s", gnss.gap_s, 0, false),
      Range("gnss.rtk_fixed_sigma_scale", gnss.rtk_fixed_sigma_scale, 0.1, true),
      Range("gnss.rtk_float_sigma_scale", gnss.rtk_float_sigma_scale, 0.1, true),
      Range("gnss.dgps_sigma_scale", gnss.dgps_sigma_scale, 0.1, true),
      Range("gnss.single_sigma_scale", gnss.single_sigma_scale, 0.1, true),
      Range("gnss.correlated_error_fraction", gnss.correlated_error_fraction, 0, true),
      Range("gating.position_chi2", gating.position_chi2, 0, false),
      Range("gating.heading_chi2", gating.heading_chi2, 0, false),
      gating.max_consecutive_rejections >= 1
          ? std::string()
          : "gating.max_consecutive_rejections = " + std::to_string(gating.max_consecutive_rejections) +
                " must be >= 1",
      Range("init.gravity_window_s", init.gravity_window_s, 0, false),
      Range("init.min_track_speed_mps", init.min_track_speed_mps, 0, false),
      Range("init.track_baseline_s", init.track_baseline_s, 0, false),
      Range("init.max_yaw_delay_s", init.max_yaw_delay_s, 0, true),
      Range("init.velocity_baseline_s", init.velocity_baseline_s, 0, false),
      Range("init.roll_pitch_sigma_deg", init.roll_pitch_sigma_deg, 0, false, 45.0),
      Range("init.track_yaw_sigma_deg", init.track_yaw_sigma_deg, 0, false, 45.0),
      Range("init.velocity_sigma_mps", init.velocity_sigma_mps, 0, false),
      Range("init.gyro_bias_sigma_radps", init.gyro_bias_sigma_radps, 0, false),
      Range("init.accel_bias_sigma_mps2", init.accel_bias_sigma_mps2, 0, false),
  };
  for (const std::string& c : checks) {
    if (!c.empty()) return c;
  }
  if (!gnss.use_single && !gnss.use_dgps && !gnss.use_rtk_float && !gnss.use_rtk_fixed) {
    return "gnss.use_*: every fix type is disabled";
  }
  return "";
}

std::string FusionReport::Summary() const {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(3);
  s << (smoothed ? "forward filter + RTS smoother" : "forward filter only (online)") << " over "
    << 1e-9 * static_cast<double>(end_t_ns - start_t_ns) << " s: " << imu_samples << " IMU samples, " << nodes
    << " nodes\n";
  s << "attitude initialised from " << init_attitude_source << "\n";
  s << "GNSS rows " << gnss_rows << ": used " << gnss_used << ", rejected by gating " << gnss_rejected
    << ", no fix " << gnss_no_fix << ", fix type unused " << gnss_fix_type_unused << ", outside "
    << gnss_outside << ", gating resets " << gating_resets << "\n";
  s << "heading updates used " << heading_used << ", rejected " << heading_rejected << "\n";
  for (const TimeGap& g : gnss_gaps) {
    s << "GNSS gap " << g.duration_s() << " s from " << 1e-9 * static_cast<double>(g.begin_t_ns) << " s\n";
  }
  for (const TimeGap& g : imu_gaps) {
    s << "IMU gap " << g.duration_s() << " s from " << 1e-9 * static_cast<double>(g.begin_t_ns) << " s\n";
  }
  if (!warnings.empty()) s << warnings.size() << " warning(s), logged and in FusionReport::warnings\n";
  s << "time: forward " << 1e3 * forward_seconds << " ms, smoother " << 1e3 * smoother_seconds << " ms";
  return s.str();
}

}  // namespace fusion
}  // namespace orthofuse
