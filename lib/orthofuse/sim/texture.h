// Procedural texture primitives of the simulator (internal): lattice value
// noise, band-limited fractal noise and box-filtered coverage of edges and
// lines, all prefiltered for a sampling footprint so that a scene rendered
// at any ground sample distance does not alias.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "orthofuse/sim/random.h"

namespace orthofuse {
namespace sim {
namespace internal {

inline float Smoothstep(float e0, float e1, float x) {
  const float t = std::clamp((x - e0) / (e1 - e0), 0.0f, 1.0f);
  return t * t * (3.0f - 2.0f * t);
}

// Value noise in [-1, 1] on the unit integer lattice, quintic interpolation
// (C2), so features have a wavelength of ~1 lattice unit.
inline float ValueNoise(double x, double y, uint32_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  float tx = static_cast<float>(x - fx), ty = static_cast<float>(y - fy);
  tx = tx * tx * tx * (tx * (tx * 6.0f - 15.0f) + 10.0f);
  ty = ty * ty * ty * (ty * (ty * 6.0f - 15.0f) + 10.0f);
  constexpr float kScale = 2.0f / 16777216.0f;
  // One murmur finaliser per corner over a linear combination of the indices.
  const uint32_t hx0 = static_cast<uint32_t>(ix) * 0x8DA6B343u, hx1 = hx0 + 0x8DA6B343u;
  const uint32_t hy0 = static_cast<uint32_t>(iy) * 0xD8163841u ^ seed, hy1 = (static_cast<uint32_t>(iy) + 1u) * 0xD8163841u ^ seed;
  const float v00 = (Fmix32(hx0 ^ hy0) >> 8) * kScale - 1.0f;
  const float v10 = (Fmix32(hx1 ^ hy0) >> 8) * kScale - 1.0f;
  const float v01 = (Fmix32(hx0 ^ hy1) >> 8) * kScale - 1.0f;
  const float v11 = (Fmix32(hx1 ^ hy1) >> 8) * kScale - 1.0f;
  const float a = v00 + (v10 - v00) * tx;
  const float b = v01 + (v11 - v01) * tx;
  return a + (b - a) * ty;
}

// Weight of a noise octave of wavelength lambda sampled with footprint fp:
// the response of a box pixel of width fp to that wavelength, sinc(fp /
// lambda), and 0 below lambda = fp (past its first zero).
inline float OctaveWeight(double lambda_m, double footprint_m) {
  const double x = footprint_m / lambda_m;
  if (x >= 1.0) return 0.0f;
  if (x < 1e-6) return 1.0f;
  return static_cast<float>(std::sin(M_PI * x) / (M_PI * x));
}

// Fractal (fBm) value noise: `octaves` octaves from wavelength lambda_max_m
// halving each time, amplitude * gain per octave, each octave rotated to hide
// the lattice. Normalised by the unfiltered amplitude sum, so filtering out
// fine octaves lowers the variance as a true low-pass would. Roughly in
// [-0.7, 0.7], standard deviation ~0.25.
inline float Fbm(double x, double y, double footprint_m, double lambda_max_m, int octaves, float gain,
                 uint32_t seed) {
  static constexpr double kCos[8] = {1.0, 0.764842, 0.169967, -0.504846, -0.942222, -0.856889, -0.33915, 0.362358};
  static constexpr double kSin[8] = {0.0, 0.644218, 0.98545, 0.863209, 0.334988, -0.515501, -0.940731, -0.932039};
  float full = 0, w = 1;
  for (int k = 0; k < octaves; ++k, w *= gain) full += w;
  float sum = 0;
  w = 1;
  double lambda = lambda_max_m;
  for (int k = 0; k < octaves; ++k) {
    const float a = OctaveWeight(lambda, footprint_m);
    if (a <= 0) break;  // all finer octaves are filtered out too
    const double inv = 1.0 / lambda;
    const double xr = (kCos[k & 7] * x - kSin[k & 7] * y) * inv;
    const double yr = (kSin[k & 7] * x + kCos[k & 7] * y) * inv;
    sum += w * a * ValueNoise(xr, yr, seed + 0x9E37u * static_cast<uint32_t>(k));
    w *= gain;
    lambda *= 0.5;
  }
  return sum / full;
}

// Box-filtered coverage of the half-plane {s > 0} (s = signed distance, m)
// by a pixel of width fp.
inline float EdgeCoverage(double s, double fp) {
  return std::clamp(static_cast<float>(s / fp + 0.5), 0.0f, 1.0f);
}

// Box-filtered coverage of a line of width w centred at distance 0 by a pixel
// of width fp centred at signed distance d.
inline float LineCoverage(double d, double w, double fp) {
  const double lo = std::max(d - 0.5 * fp, -0.5 * w);
  const double hi = std::min(d + 0.5 * fp, 0.5 * w);
  return hi > lo ? static_cast<float>((hi - lo) / fp) : 0.0f;
}

// Attenuation of a sinusoid of period P sampled by a box of width fp
// (|sinc(fp / P)|, clamped to 0 beyond the first zero).
inline float SinusoidMtf(double period_m, double footprint_m) {
  const double x = footprint_m / period_m;
  if (x >= 1.0) return 0.0f;
  if (x < 1e-6) return 1.0f;
  return static_cast<float>(std::sin(M_PI * x) / (M_PI * x));
}

}  // namespace internal
}  // namespace sim
}  // namespace orthofuse
