// A growing flight fused window by window: what the streaming API's
// provisional passes and previews use, so that a fusion costs a window of
// samples, not the flight (fusion.h, "Restarting the fusion").
//
// Each Fuse restarts from a forward state kept by an earlier Fuse at least
// window_s before the flight's last sample (states are kept at the first
// node after every multiple of window_s / 4 of flight time), so its
// trajectory covers [kept state, end] and equals, bit for bit, FuseFlight
// over all the samples so far on that interval. Before the window, the
// camera priors and body poses come from a kept record of the earlier
// fusions: each frame's prior (~0.4 kB) as the last Fuse whose window held
// it gave it, and the body pose every 0.1 s of flight (64 B: 3.8 kB per
// minute) likewise, interpolated between (slerp, linear position: < 2 mm
// at 10 m/s with 1 m/s^2).
//
// Later data changes the smoothed states before a kept state t_k only
// through the smoothed state at t_k, by at most about the forward filter's
// uncertainty there. Before the first turn the tilt is barely observable
// (forward roll / pitch sigma ~0.56 deg on the simulated road flights, 0.05
// deg after the turn), and a record frozen then is off by up to 0.3-0.8 deg
// from the final smoother's; so a kept state is used as a restart point
// only once its attitude sigma is below settled_sigma_deg (0.25 deg): until
// the first turn a Fuse runs from the start (O(flight) as before), then
// from a window. A flight that never settles (no turn, hovering) is fused
// whole every time, as without a window.
//
// Deterministic: the same sequence of flights gives the same results (a
// stream's passes: a function of the pushed data only). window_s = 0:
// every Fuse is FuseFlight over all the samples (the stream's
// resident_imu_seconds = 0).
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

#include "orthofuse/fusion/fusion.h"

namespace orthofuse {
namespace fusion {

class WindowedFusion {
 public:
  explicit WindowedFusion(double window_s = 0, double settled_sigma_deg = kSettledSigmaDeg);

  // Fuses `flight` (the previous call's flight extended: the same frames,
  // fixes and samples, more appended; its IMU samples from ImuNeededFrom()
  // on, earlier ones are ignored and may be left out). Returns one prior per
  // flight.cam.frames entry (nullopt for a frame outside what was ever
  // fused: before the filter's start, after the last sample). Throws as
  // FuseFlight; a failed Fuse leaves the kept state as it was.
  std::vector<std::optional<PoseWithCovariance>> Fuse(const Flight& flight, const LocalFrame& frame,
                                                      const FusionOptions& options, FusionReport* report);

  // Of the last Fuse: the trajectory of its window, and the body pose at t
  // (in the window from it, before from the kept record; nullopt outside).
  const FusedTrajectory& trajectory() const { return trajectory_; }
  std::optional<Rigid3d> BodyPose(int64_t t_ns) const;
  int64_t end_t_ns() const { return trajectory_.end_t_ns(); }

  // The next Fuse reads the IMU samples from this time on
  // (numeric_limits<int64_t>::min(): all of them).
  int64_t ImuNeededFrom() const;
  double window_s() const { return window_s_; }

  // The kept record's size (bytes): priors, body poses, forward states.
  size_t KeptBytes() const;

  static constexpr int64_t kHistoryStepNs = 100'000'000;  // body pose record: every 0.1 s
  // A kept state is a restart point only once the forward filter's attitude
  // sigma (roll, pitch and yaw) there is below this (see the top).
  static constexpr double kSettledSigmaDeg = 0.25;

 private:
  struct PoseRecord {
    int64_t t_ns = 0;
    Eigen::Quaterniond world_from_body;
    Eigen::Vector3d p_in_world;
  };
  double window_s_;
  double settled_sigma_deg_;
  int64_t window_ns_, step_ns_;
  std::vector<ForwardState> states_;  // the settled ones, increasing in time
  int64_t captured_until_ns_ =
      std::numeric_limits<int64_t>::min();                      // the latest state taken (settled or not)
  std::vector<std::pair<int64_t, PoseWithCovariance>> priors_;  // by frame time, increasing
  std::vector<PoseRecord> history_;
  FusedTrajectory trajectory_;
  bool restarted_ = false;  // the last Fuse started from states_.front()
};

}  // namespace fusion
}  // namespace orthofuse
