// Uniform quintic B-spline of 3-vectors with analytic derivatives (internal).
//
// Control point i sits at time t0 + i * dt; the curve is
//   c(t) = sum_i P_i N5((t - t0) / dt - i + 3),
// with N5 the cardinal quintic B-spline on [0, 6] in its truncated-power form
//   N5^(d)(x) = 1 / (5 - d)! * sum_{k=0..6} (-1)^k C(6, k) (x - k)_+^(5 - d)
// (de Boor, "A Practical Guide to Splines", ch. IX). The curve is C4, so
// position, velocity, acceleration and jerk are all continuous; it reproduces
// polynomials up to degree 5 (a straight line at constant speed stays one).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <vector>

namespace orthofuse {
namespace sim {
namespace internal {

class QuinticSpline {
 public:
  QuinticSpline() = default;
  QuinticSpline(double t0, double dt, std::vector<Eigen::Vector3d> controls)
      : t0_(t0), dt_(dt), controls_(std::move(controls)) {}

  // The span where every basis function that contributes has a control point.
  double begin_time() const { return t0_ + 3.0 * dt_; }
  double end_time() const { return t0_ + (static_cast<double>(controls_.size()) - 4.0) * dt_; }

  // Derivatives 0..max_order (<= 4) at time t into out[0..max_order].
  void Evaluate(double t, int max_order, Eigen::Vector3d* out) const {
    for (int d = 0; d <= max_order; ++d) out[d].setZero();
    const double y = (t - t0_) / dt_;
    const int n = static_cast<int>(controls_.size());
    const int i_lo = std::max(0, static_cast<int>(std::ceil(y - 3.0)));
    const int i_hi = std::min(n - 1, static_cast<int>(std::floor(y + 3.0)));
    double scale[5];
    scale[0] = 1.0;
    for (int d = 1; d <= 4; ++d) scale[d] = scale[d - 1] / dt_;
    for (int i = i_lo; i <= i_hi; ++i) {
      const double x = y - i + 3.0;
      double basis[5];
      Basis(x, max_order, basis);
      for (int d = 0; d <= max_order; ++d) out[d] += (basis[d] * scale[d]) * controls_[i];
    }
  }
  Eigen::Vector3d Value(double t) const {
    Eigen::Vector3d v[1];
    Evaluate(t, 0, v);
    return v[0];
  }

  // Derivatives 0..max_order of N5 at x.
  static void Basis(double x, int max_order, double* out) {
    static constexpr double kBinom[7] = {1, -6, 15, -20, 15, -6, 1};
    static constexpr double kInvFact[6] = {1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0};
    for (int d = 0; d <= max_order; ++d) out[d] = 0.0;
    if (x <= 0.0 || x >= 6.0) return;
    for (int k = 0; k < 6 && x > k; ++k) {
      const double s = x - k;
      // Powers s^0..s^5.
      double pw[6];
      pw[0] = 1.0;
      for (int e = 1; e <= 5; ++e) pw[e] = pw[e - 1] * s;
      for (int d = 0; d <= max_order; ++d) out[d] += kBinom[k] * pw[5 - d] * kInvFact[5 - d];
    }
  }

 private:
  double t0_ = 0, dt_ = 1;
  std::vector<Eigen::Vector3d> controls_;
};

}  // namespace internal
}  // namespace sim
}  // namespace orthofuse
