// GNSS/IMU fusion: an error-state EKF (position, velocity, attitude, gyro and
// accelerometer biases) with a backward RTS smoothing pass, and the prior
// pose of every camera frame and radar scan.
//
// CONTRACT (other modules code against these names; extend, do not rename):
//   fusion::FusionOptions opt;                 // Validate() == "" when usable
//   fusion::FusionReport report;
//   fusion::FusedTrajectory traj = fusion::FuseFlight(flight, frame, opt, &report);
//   Rigid3d world_from_body = traj.WorldFromBody(t_ns);
//   fusion::PoseWithCovariance p = traj.BodyAt(t_ns);
//   std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(flight, traj);
//   fusion::WriteCameraPriors(flight, frame, cams, out_dir);   // TUM + sigma CSV
//
// Algorithm (FuseFlight):
//  1. Initialisation at the first usable GNSS fix: roll and pitch from the
//     mean specific force (gravity), yaw from the dual-antenna heading, or,
//     without one, from the GNSS track once the drone moves (carried back to
//     the start by the gyro); velocity from the first fixes; position from
//     the first fix minus the lever arm.
//  2. Forward pass at the IMU rate: strapdown mechanisation in ENU with
//     gravity, covariance propagation of the 15-dim error state (ekf.h) in
//     20 ms blocks, and at each GNSS epoch (at the nearest IMU sample, the
//     time difference compensated) a position update (lever arm, per-fix
//     sigmas) and a heading update, both chi-square gated. Through GNSS
//     dropouts the filter coasts on the IMU.
//  3. Backward pass (offline mode): Rauch-Tung-Striebel on the error state
//     over the covariance nodes (Rauch, Tung, Striebel, AIAA J. 3(8), 1965;
//     error-state form as in Sola 2017), and inside each node interval the
//     exact fixed-interval smoothing of the IMU-rate states by the adjoint
//     recursion dx_j = P_j Phi(k+1, j)' P_{k+1|k}^-1 dx_{k+1} evaluated with
//     matrix-vector products only (see fuse_flight.cc).
// Reported covariances add the GNSS fixes' own sigma to the position block
// (FusionOptions::Gnss::correlated_error_fraction): receiver errors are
// time-correlated, and the filter's covariance alone would state the
// precision, not the accuracy.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "orthofuse/fusion/ekf.h"
#include "orthofuse/fusion/options.h"
#include "orthofuse/fusion/priors.h"
#include "orthofuse/fusion/trajectory.h"
#include "orthofuse/fusion/types.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace fusion {

// Fuses flight.imu and flight.gnss into the body trajectory, world = ENU
// of `frame`. `report` (may be null) receives the counts, gaps and warnings.
//
// Throws OptionsError if options.Validate() fails, and InputError (naming
// flight.root + "/imu0/data.csv" or "/gnss0/data.csv") when the IMU has
// fewer than two samples, non-increasing or non-finite samples, does not
// cover the camera frames ("no IMU samples before the first frame"), when
// there is no valid GNSS fix, or when the attitude cannot be initialised
// before the first frame (no heading and no motion).
FusedTrajectory FuseFlight(const Flight& flight, const LocalFrame& frame, const FusionOptions& options,
                           FusionReport* report);

// ---- Restarting the fusion from a kept forward state (a window of samples)
//
// The forward filter is causal: its state at a covariance node (the nominal
// state and covariance after the node's GNSS update, the node's predicted
// ones, the floor variance, the next fix, the gating streaks, the report's
// counters) is all a run needs to continue from there. So a run of
// FuseFlightFrom from a state kept at node k over the samples from k on
// produces the same forward states, bit for bit, as a run over all the
// samples; and the backward pass from the end to node k gives the same
// smoothed states as the full smoother on that interval (the RTS recursion
// at t reads only forward quantities at >= t and the smoothed state after
// t). A streaming caller fuses a window (a kept state at roughly now - W
// and the samples since) at O(W) cost instead of O(flight), and gets
// exactly what FuseFlight over all the samples so far gives on [k, now]
// (fuse_window_test.cc compares every sample and node).
//
// What a state depends on: the samples up to two after its node and the
// GNSS fixes up to that node's update; so it is taken only at a node that
// is not the run's last (the last node's place depends on where the run's
// samples end), and a later run must get a flight that extends the one
// it was taken from (the same samples and GNSS rows up to there).
struct ForwardState {
  int64_t t_ns = 0;  // time of the node's IMU sample (the continuation's first state)
  ImuSample sample;  // that sample (checked bit for bit by FuseFlightFrom)
  NavState x_pred, x;                 // before / after the node's GNSS update
  ErrorCovariance p_pred, p;          // idem
  Eigen::Vector3d floor_var_m2 = Eigen::Vector3d::Zero();
  size_t next_fix = 0;                // index of the next usable fix
  int64_t fixes_before_ns = 0;        // time of the fix before it (a check)
  size_t heading_fix_index = 0;       // the heading fix the initialisation consumed
  int position_streak = 0, heading_streak = 0;  // gating (see Gating::max_consecutive_rejections)
  int64_t streak_start_ns = 0;
  FusionReport report;                // counters up to here (no warnings)
};

// FuseFlight from `from` (null: from the start, with the initialisation,
// exactly FuseFlight) over flight.imu.samples from the kept state's sample
// on (earlier samples are ignored, and may be left out); its frames before
// that are not checked. The trajectory starts at that sample. For every
// time in keep_at_ns (increasing) after the run's first sample, appends to
// *kept (may be null) the state at the first node at or after it (none if
// that is the run's last node; several times may share one node, then one
// state). `report` as FuseFlight's, its counters continuing the kept
// state's. Throws as FuseFlight, and InputError when the flight does not
// hold the kept sample or the fixes it was taken with.
FusedTrajectory FuseFlightFrom(const Flight& flight, const LocalFrame& frame, const FusionOptions& options,
                               const ForwardState* from, const std::vector<int64_t>& keep_at_ns,
                               std::vector<ForwardState>* kept, FusionReport* report);

// The file a message about a sensor of `flight` names: flight.root + "/" +
// relative ("<in-memory flight NAME>/relative" for in-memory flights).
std::string FlightFilePath(const Flight& flight, const std::string& relative);

}  // namespace fusion
}  // namespace orthofuse
