// Options and report of the GNSS/IMU fusion (FuseFlight in fusion.h).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace orthofuse {
namespace fusion {

struct FusionOptions {
  // Online mode runs the forward filter only (what a real-time system could
  // compute); offline (default) adds the backward RTS smoothing pass, which
  // uses the whole flight and is what the pipeline wants.
  bool online = false;

  // The filter keeps a covariance "node" at every IMU sample where a GNSS
  // epoch is fused and at least every max_node_interval_s in between (e.g.
  // through dropouts). The smoother runs over nodes; the states between
  // nodes are smoothed exactly by an adjoint recursion (see fuse_flight.cc),
  // the pose covariance between nodes is interpolated linearly.
  double max_node_interval_s = 0.1;  // s, > 0
  // The error covariance is propagated over blocks of IMU steps this long
  // (the product of the steps' exact transitions, with the continuous-time
  // noise of the whole block added at its end): a quarter of the
  // covariance work of doing it per sample at 200 Hz, for a change in the
  // covariance far below its own accuracy. 0 = every IMU sample. Blocks
  // never span a node.
  double covariance_interval_s = 0.02;  // s, >= 0

  struct Imu {
    // The continuous-time noise comes from imu0/sensor.yaml (Flight::imu.noise,
    // with the reader's defaults when absent); these factors inflate it to
    // cover what the white-noise model leaves out (vibration, scale factor,
    // misalignment, the mechanisation's own error).
    double gyro_noise_scale = 2.0;         // x gyro_noise_density, >= 1e-3
    double accel_noise_scale = 2.0;        // x accel_noise_density, >= 1e-3
    double gyro_random_walk_scale = 2.0;   // x gyro_random_walk, >= 1e-3
    // The accelerometer bias walk is the state that sets the roll / pitch
    // uncertainty (a tilt error and a horizontal bias are one signal until the
    // aircraft accelerates). At 2.0 the reported roll / pitch sigma of the
    // camera priors was twice the true error on the simulated road flights
    // (0.134 deg vs 0.064-0.071 deg RMS); at 1.0 it is 0.081-0.095 deg vs
    // 0.065-0.078 deg, and yaw stays at 0.033 vs 0.031 deg
    // (FuseFlightTest.AttitudeSigmaIsCalibrated).
    double accel_random_walk_scale = 1.0;  // x accel_random_walk, >= 1e-3
    // Magnitude of gravity, m/s^2; 0 = WGS84 normal gravity (Somigliana,
    // with the free-air correction) at the origin's latitude and height.
    double gravity_mps2 = 0.0;
    // An IMU interval longer than this is reported as a gap (the filter
    // coasts through it on the last measurement), s.
    double gap_s = 0.05;
  } imu;

  struct Gnss {
    // Per-fix sigmas come from gnss0/data.csv (sigma_e/n/u, sigma_heading);
    // they are multiplied by sigma_scale and floored at these minimums.
    double sigma_scale = 1.0;             // >= 0.1
    double min_sigma_m = 0.005;           // m, > 0
    double min_heading_sigma_deg = 0.05;  // deg, > 0
    bool use_heading = true;              // fuse the dual-antenna heading
    // Extra de-weighting per fix type (x the scaled sigma), for errors that
    // are strongly time-correlated, which the filter would otherwise average
    // as if independent: an RTK float solution wanders with its unresolved
    // ambiguities over seconds, so its 10 Hz fixes carry far less
    // information than their sigma says.
    double rtk_fixed_sigma_scale = 1.0;  // >= 0.1
    double rtk_float_sigma_scale = 3.0;  // >= 0.1
    double dgps_sigma_scale = 1.0;       // >= 0.1
    double single_sigma_scale = 1.0;     // >= 0.1
    // For the same reason the fused position is no more accurate, in
    // absolute terms, than the fixes' slowly varying error: the reported pose
    // covariance (not the filter's) gets (fraction * scaled fix sigma)^2
    // added to its position block, from the fixes at or before that time.
    // 0 reports the filter's covariance, which then describes the precision
    // relative to the GNSS error, not the accuracy.
    double correlated_error_fraction = 1.0;  // >= 0
    // Fix types that are fused; others are counted as unused.
    bool use_single = true;
    bool use_dgps = true;
    bool use_rtk_float = true;
    bool use_rtk_fixed = true;
    // Two consecutive position fixes further apart than this are reported
    // as a gap, s.
    double gap_s = 0.5;
  } gnss;

  // Chi-square innovation gating: a fix whose normalised innovation squared
  // y' S^-1 y exceeds the threshold is rejected (counted, not fused).
  struct Gating {
    bool enabled = true;
    double position_chi2 = 16.27;  // 3 dof, 99.9 %; > 0
    double heading_chi2 = 10.83;   // 1 dof, 99.9 %; > 0
    // After this many consecutive rejected position fixes the filter, not
    // the receiver, is presumed wrong: its position/velocity covariance is
    // inflated to the innovation and the fix is fused (reported as a reset).
    int max_consecutive_rejections = 20;  // >= 1
  } gating;

  struct Init {
    // Roll and pitch from the mean specific force over this window after
    // the start (rotation during the window compensated by the gyro), s.
    double gravity_window_s = 0.5;  // > 0
    // Without a heading fix, yaw comes from the GNSS track: the first pair of
    // fixes track_baseline_s apart with a horizontal speed above
    // min_track_speed_mps; the body x axis is assumed along the track.
    double min_track_speed_mps = 2.0;  // m/s, > 0
    double track_baseline_s = 1.0;     // s, > 0
    // The start (the first usable fix) may precede the first yaw
    // observation (heading fix or track) by at most this much: the yaw is
    // carried back to the start by the gyro. Otherwise the filter starts
    // this long before the observation (reported as a warning), s.
    double max_yaw_delay_s = 10.0;  // s, >= 0
    // Velocity from the first fixes, over this baseline, s.
    double velocity_baseline_s = 0.5;  // s, > 0
    // Initial 1-sigma uncertainties.
    double roll_pitch_sigma_deg = 3.0;     // deg, > 0
    double track_yaw_sigma_deg = 10.0;     // deg, > 0 (yaw from the track)
    double velocity_sigma_mps = 1.0;       // m/s, > 0 (added to the fix noise)
    double gyro_bias_sigma_radps = 0.005;  // rad/s, > 0
    double accel_bias_sigma_mps2 = 0.1;    // m/s^2, > 0
  } init;

  // Empty if usable, else the first problem (names the field).
  std::string Validate() const;
};

// A span of time without data.
struct TimeGap {
  int64_t begin_t_ns = 0;  // last sample before the gap
  int64_t end_t_ns = 0;    // first sample after it
  double duration_s() const { return 1e-9 * static_cast<double>(end_t_ns - begin_t_ns); }
};

// What happened in a FuseFlight call. Counts are over gnss0 rows.
struct FusionReport {
  bool smoothed = false;   // the backward pass ran (offline mode)
  int64_t start_t_ns = 0;  // time covered by the trajectory
  int64_t end_t_ns = 0;
  int imu_samples = 0;  // IMU samples integrated
  int nodes = 0;        // covariance nodes (see max_node_interval_s)

  int gnss_rows = 0;             // all rows of gnss0
  int gnss_no_fix = 0;           // fix 0
  int gnss_outside = 0;          // outside the covered time range
  int gnss_fix_type_unused = 0;  // fix type disabled in the options
  int gnss_used = 0;             // fused (including the one that initialises)
  int gnss_rejected = 0;         // rejected by the chi-square gate
  std::vector<int64_t> gnss_rejected_t_ns;
  int gating_resets = 0;  // see Gating::max_consecutive_rejections
  int heading_used = 0;
  int heading_rejected = 0;
  std::vector<int64_t> heading_rejected_t_ns;

  std::vector<TimeGap> gnss_gaps;  // between consecutive position fixes
  std::vector<TimeGap> imu_gaps;

  // How the attitude was initialised: "gravity + dual-antenna heading" or
  // "gravity + GNSS track".
  std::string init_attitude_source;
  std::vector<std::string> warnings;  // also logged

  double forward_seconds = 0;   // wall time of the forward pass
  double smoother_seconds = 0;  // wall time of the backward pass

  // A few lines for logs / the CLI (the warnings themselves are logged when
  // they happen).
  std::string Summary() const;
};

}  // namespace fusion
}  // namespace orthofuse
