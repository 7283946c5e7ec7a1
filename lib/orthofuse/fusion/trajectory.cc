#include "orthofuse/fusion/trajectory.h"

#include <algorithm>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "orthofuse/fusion/ekf.h"

namespace orthofuse {
namespace fusion {
namespace {

std::string Seconds(int64_t t_ns) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6f s", 1e-9 * static_cast<double>(t_ns));
  return buf;
}

}  // namespace

FusedTrajectory::FusedTrajectory(std::vector<Sample> samples, std::vector<Node> nodes, bool smoothed)
    : samples_(std::move(samples)), nodes_(std::move(nodes)), smoothed_(smoothed) {
  if (samples_.size() < 2) throw std::invalid_argument("FusedTrajectory: needs at least 2 samples");
  for (size_t i = 1; i < samples_.size(); ++i) {
    if (samples_[i].t_ns <= samples_[i - 1].t_ns) {
      throw std::invalid_argument("FusedTrajectory: sample times not strictly increasing at " +
                                  std::to_string(i));
    }
  }
  if (nodes_.empty() || nodes_.front().t_ns != samples_.front().t_ns ||
      nodes_.back().t_ns != samples_.back().t_ns) {
    throw std::invalid_argument("FusedTrajectory: nodes must span the samples exactly");
  }
  for (size_t i = 1; i < nodes_.size(); ++i) {
    if (nodes_[i].t_ns <= nodes_[i - 1].t_ns) {
      throw std::invalid_argument("FusedTrajectory: node times not strictly increasing at " +
                                  std::to_string(i));
    }
  }
}

void FusedTrajectory::CheckCovers(int64_t t_ns) const {
  if (!Covers(t_ns)) {
    throw std::out_of_range("fused trajectory: query at " + Seconds(t_ns) +
                            " is outside the covered range [" + Seconds(start_t_ns()) + ", " +
                            Seconds(end_t_ns()) + "]");
  }
}

size_t FusedTrajectory::Locate(int64_t t_ns, double* alpha) const {
  auto it = std::upper_bound(samples_.begin(), samples_.end(), t_ns,
                             [](int64_t t, const Sample& s) { return t < s.t_ns; });
  size_t i = static_cast<size_t>(it - samples_.begin());
  i = std::min(std::max<size_t>(i, 1), samples_.size() - 1) - 1;
  const Sample& a = samples_[i];
  const Sample& b = samples_[i + 1];
  *alpha = static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
  return i;
}

size_t FusedTrajectory::LocateNode(int64_t t_ns, double* alpha) const {
  if (nodes_.size() == 1) {
    *alpha = 0;
    return 0;
  }
  auto it = std::upper_bound(nodes_.begin(), nodes_.end(), t_ns,
                             [](int64_t t, const Node& n) { return t < n.t_ns; });
  size_t i = static_cast<size_t>(it - nodes_.begin());
  i = std::min(std::max<size_t>(i, 1), nodes_.size() - 1) - 1;
  *alpha =
      static_cast<double>(t_ns - nodes_[i].t_ns) / static_cast<double>(nodes_[i + 1].t_ns - nodes_[i].t_ns);
  return i;
}

Rigid3d FusedTrajectory::WorldFromBody(int64_t t_ns) const {
  CheckCovers(t_ns);
  double s;
  const size_t i = Locate(t_ns, &s);
  const Sample& a = samples_[i];
  const Sample& b = samples_[i + 1];
  const double h = 1e-9 * static_cast<double>(b.t_ns - a.t_ns);
  // Cubic Hermite basis.
  const double s2 = s * s, s3 = s2 * s;
  const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s, h01 = -2 * s3 + 3 * s2, h11 = s3 - s2;
  const Eigen::Vector3d p =
      h00 * a.p_in_world + (h10 * h) * a.v_in_world + h01 * b.p_in_world + (h11 * h) * b.v_in_world;
  return Rigid3d(a.world_from_body.slerp(s, b.world_from_body), p);
}

PoseWithCovariance FusedTrajectory::BodyAt(int64_t t_ns) const {
  PoseWithCovariance out;
  out.t_ns = t_ns;
  out.world_from_x = WorldFromBody(t_ns);
  double s;
  const size_t i = Locate(t_ns, &s);
  out.velocity_in_world = (1 - s) * samples_[i].v_in_world + s * samples_[i + 1].v_in_world;
  double alpha;
  const size_t k = LocateNode(t_ns, &alpha);
  if (nodes_.size() == 1) {
    out.covariance = nodes_[0].covariance_after;
  } else {
    out.covariance = (1 - alpha) * nodes_[k].covariance_after + alpha * nodes_[k + 1].covariance_before;
  }
  return out;
}

Eigen::Vector3d FusedTrajectory::AngularVelocityInWorld(int64_t t_ns) const {
  CheckCovers(t_ns);
  double s;
  const size_t i = Locate(t_ns, &s);
  const Sample& a = samples_[i];
  const Sample& b = samples_[i + 1];
  const double h = 1e-9 * static_cast<double>(b.t_ns - a.t_ns);
  return LogQuat(b.world_from_body * a.world_from_body.conjugate()) / h;
}

Eigen::Vector3d FusedTrajectory::GyroBiasAt(int64_t t_ns) const {
  CheckCovers(t_ns);
  double alpha;
  const size_t k = LocateNode(t_ns, &alpha);
  if (nodes_.size() == 1) return nodes_[0].gyro_bias_radps;
  return (1 - alpha) * nodes_[k].gyro_bias_radps + alpha * nodes_[k + 1].gyro_bias_radps;
}

Eigen::Vector3d FusedTrajectory::AccelBiasAt(int64_t t_ns) const {
  CheckCovers(t_ns);
  double alpha;
  const size_t k = LocateNode(t_ns, &alpha);
  if (nodes_.size() == 1) return nodes_[0].accel_bias_mps2;
  return (1 - alpha) * nodes_[k].accel_bias_mps2 + alpha * nodes_[k + 1].accel_bias_mps2;
}

}  // namespace fusion
}  // namespace orthofuse
