// Deterministic random numbers and lattice hashing for the simulator
// (internal). Everything is derived from explicit seeds, and Normal() uses its
// own Box-Muller transform so the streams do not depend on the standard
// library's distribution implementations.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <random>

namespace orthofuse {
namespace sim {
namespace internal {

// Independent random streams of one simulation (stream ids for SubSeed).
enum Stream : uint64_t {
  kStreamScene = 1,
  kStreamTrajectory = 2,
  kStreamImu = 3,
  kStreamGnss = 4,
  kStreamRadar = 5,
  kStreamRender = 6,
};

// SplitMix64 finaliser (Steele, Lea, Flood 2014): a bijective 64-bit mixer.
inline uint64_t Mix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

inline uint64_t SubSeed(uint64_t seed, uint64_t stream, uint64_t index = 0) {
  return Mix64(Mix64(seed ^ Mix64(stream)) + index);
}

// 32-bit hash of an integer lattice point (murmur3 finaliser per coordinate).
inline uint32_t Fmix32(uint32_t h) {
  h ^= h >> 16;
  h *= 0x85EBCA6Bu;
  h ^= h >> 13;
  h *= 0xC2B2AE35u;
  h ^= h >> 16;
  return h;
}
inline uint32_t HashLattice(int64_t i, int64_t j, uint32_t seed) {
  uint32_t h = Fmix32(seed ^ (static_cast<uint32_t>(i) * 0x9E3779B1u));
  h = Fmix32(h + static_cast<uint32_t>(j) * 0x85EBCA77u + 0x27D4EB2Fu);
  return h;
}
inline uint32_t HashLattice(int64_t i, uint32_t seed) { return Fmix32(seed ^ (static_cast<uint32_t>(i) * 0x9E3779B1u + 0x165667B1u)); }
// Uniform [0, 1) from a hash; `k` selects another independent value.
inline double Unit(uint32_t h, uint32_t k = 0) {
  return Fmix32(h + k * 0x632BE5ABu) * (1.0 / 4294967296.0);
}

class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  uint64_t Next() { return engine_(); }
  double Uniform() { return (engine_() >> 11) * 0x1.0p-53; }  // [0, 1)
  double Uniform(double a, double b) { return a + (b - a) * Uniform(); }
  double Normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u1 = Uniform();
    while (u1 <= 1e-300) u1 = Uniform();
    const double u2 = Uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * M_PI * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * M_PI * u2);
  }
  double Normal(double sigma) { return sigma * Normal(); }
  Eigen::Vector3d Normal3(double sigma) { return {Normal(sigma), Normal(sigma), Normal(sigma)}; }
  Eigen::Vector3d Normal3(const Eigen::Vector3d& sigma) {
    return {Normal(sigma.x()), Normal(sigma.y()), Normal(sigma.z())};
  }
  bool Bernoulli(double p) { return Uniform() < p; }

 private:
  std::mt19937_64 engine_;
  bool has_spare_ = false;
  double spare_ = 0;
};

// First-order Gauss-Markov process with stationary sigma and correlation time
// tau: x_{k+1} = phi x_k + sqrt(1 - phi^2) sigma w_k, phi = exp(-dt / tau).
class GaussMarkov3 {
 public:
  GaussMarkov3(const Eigen::Vector3d& sigma, double tau_s, double dt_s)
      : sigma_(sigma), phi_(std::exp(-dt_s / tau_s)) {}
  void Start(Rng* rng, bool stationary) { x_ = stationary ? rng->Normal3(sigma_) : Eigen::Vector3d::Zero(); }
  const Eigen::Vector3d& Step(Rng* rng) {
    x_ = phi_ * x_ + std::sqrt(1.0 - phi_ * phi_) * rng->Normal3(sigma_);
    return x_;
  }
  const Eigen::Vector3d& value() const { return x_; }

 private:
  Eigen::Vector3d sigma_;
  double phi_;
  Eigen::Vector3d x_ = Eigen::Vector3d::Zero();
};

}  // namespace internal
}  // namespace sim
}  // namespace orthofuse
