#include "orthofuse/fusion/windowed_fusion.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace orthofuse {
namespace fusion {

WindowedFusion::WindowedFusion(double window_s, double settled_sigma_deg)
    : window_s_(window_s),
      settled_sigma_deg_(settled_sigma_deg),
      window_ns_(static_cast<int64_t>(window_s * 1e9)),
      step_ns_(std::max<int64_t>(static_cast<int64_t>(window_s * 1e9) / 4, 1)) {}

int64_t WindowedFusion::ImuNeededFrom() const {
  // Until a Fuse has started from a kept state, the next one may start from the beginning.
  if (window_ns_ <= 0 || !restarted_ || states_.empty()) return std::numeric_limits<int64_t>::min();
  return states_.front().t_ns;
}

std::vector<std::optional<PoseWithCovariance>> WindowedFusion::Fuse(const Flight& flight,
                                                                    const LocalFrame& frame,
                                                                    const FusionOptions& options,
                                                                    FusionReport* report) {
  const auto& frames = flight.cam.frames;
  std::vector<std::optional<PoseWithCovariance>> out(frames.size());
  if (window_ns_ <= 0) {
    trajectory_ = FuseFlight(flight, frame, options, report);
    const std::vector<PoseWithCovariance> cams = CameraPriors(flight, trajectory_);
    for (size_t i = 0; i < cams.size(); ++i) out[i] = cams[i];
    return out;
  }
  if (flight.imu.samples.empty()) FuseFlight(flight, frame, options, report);  // throws naming the IMU file
  const int64_t end = flight.imu.samples.back().t_ns;
  const ForwardState* from = nullptr;
  // The latest kept state at least a window before the end whose attitude
  // has settled (see the header).
  for (const ForwardState& s : states_) {
    if (s.t_ns <= end - window_ns_) from = &s;
  }
  // New states at the multiples of the step after the latest kept one.
  std::vector<int64_t> keep_at;
  int64_t t = std::max(flight.imu.samples.front().t_ns, captured_until_ns_);
  t = (t / step_ns_ + 1) * step_ns_;
  for (; t < end; t += step_ns_) keep_at.push_back(t);
  std::vector<ForwardState> kept;
  FusedTrajectory traj = FuseFlightFrom(flight, frame, options, from, keep_at, &kept, report);

  // Only states at or after `from` are needed again (the next end is later).
  const int64_t from_t = from ? from->t_ns : std::numeric_limits<int64_t>::min();
  states_.erase(
      std::remove_if(states_.begin(), states_.end(), [&](const ForwardState& s) { return s.t_ns < from_t; }),
      states_.end());
  // Only settled states are kept: a state's covariance does not change, so
  // one that has not settled never will.
  const double max_var = std::pow(settled_sigma_deg_ * M_PI / 180, 2);
  for (ForwardState& s : kept) {
    captured_until_ns_ = std::max(captured_until_ns_, s.t_ns);
    const bool settled = s.p(kTheta, kTheta) < max_var && s.p(kTheta + 1, kTheta + 1) < max_var &&
                         s.p(kTheta + 2, kTheta + 2) < max_var;
    if (settled && (states_.empty() || s.t_ns > states_.back().t_ns)) states_.push_back(std::move(s));
  }

  // The record: this window's poses replace the earlier fusions' from its start.
  const int64_t start = traj.start_t_ns();
  history_.erase(std::lower_bound(history_.begin(), history_.end(), start,
                                  [](const PoseRecord& r, int64_t t) { return r.t_ns < t; }),
                 history_.end());
  for (const FusedTrajectory::Sample& s : traj.samples()) {
    if (!history_.empty() && s.t_ns / kHistoryStepNs == history_.back().t_ns / kHistoryStepNs &&
        &s != &traj.samples().back())
      continue;
    history_.push_back({s.t_ns, s.world_from_body, s.p_in_world});
  }
  priors_.erase(std::lower_bound(priors_.begin(), priors_.end(), start,
                                 [](const auto& r, int64_t t) { return r.first < t; }),
                priors_.end());
  for (size_t i = 0; i < frames.size(); ++i) {
    const int64_t tf = frames[i].t_ns;
    if (traj.Covers(tf)) {
      out[i] = SensorPose(traj, tf, flight.cam.body_from_cam);
      if (priors_.empty() || priors_.back().first < tf) priors_.emplace_back(tf, *out[i]);
    } else if (tf < start) {
      const auto it = std::lower_bound(priors_.begin(), priors_.end(), tf,
                                       [](const auto& r, int64_t t) { return r.first < t; });
      if (it != priors_.end() && it->first == tf) out[i] = it->second;
    }
  }
  trajectory_ = std::move(traj);
  restarted_ = from != nullptr;
  return out;
}

std::optional<Rigid3d> WindowedFusion::BodyPose(int64_t t_ns) const {
  if (trajectory_.Covers(t_ns)) return trajectory_.WorldFromBody(t_ns);
  if (history_.empty() || t_ns < history_.front().t_ns || t_ns > trajectory_.start_t_ns())
    return std::nullopt;
  auto b = std::lower_bound(history_.begin(), history_.end(), t_ns,
                            [](const PoseRecord& r, int64_t t) { return r.t_ns < t; });
  if (b == history_.end()) return std::nullopt;
  if (b->t_ns == t_ns || b == history_.begin()) return Rigid3d(b->world_from_body, b->p_in_world);
  const PoseRecord& a = *(b - 1);
  const double f = static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b->t_ns - a.t_ns);
  return Rigid3d(a.world_from_body.slerp(f, b->world_from_body).normalized(),
                 (1 - f) * a.p_in_world + f * b->p_in_world);
}

size_t WindowedFusion::KeptBytes() const {
  return states_.size() * sizeof(ForwardState) + priors_.size() * sizeof(priors_[0]) +
         history_.size() * sizeof(PoseRecord);
}

}  // namespace fusion
}  // namespace orthofuse
