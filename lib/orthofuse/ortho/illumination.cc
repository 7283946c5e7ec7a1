#include "orthofuse/ortho/illumination.h"

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "orthofuse/ortho/huge_pages.h"
#include "orthofuse/ortho/opencv_frames.h"
#include "orthofuse/ortho/parallel.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace ortho {
namespace {

struct Observation {
  uint32_t frame = 0;
  float r2 = 0;     // squared radius of the undistorted normalised coordinates
  float log_i = 0;  // log linear luminance
};

// The reduced frame as linear luminance, blurred.
cv::Mat LinearLuminance(const FrameImage& f, double blur_sigma) {
  const float* lut = SrgbToLinearTable();
  cv::Mat out(f.height, f.width, CV_32F);
  for (int y = 0; y < f.height; ++y) {
    const uint8_t* in = f.Row(y);
    float* o = out.ptr<float>(y);
    if (f.channels == 1) {
      for (int x = 0; x < f.width; ++x) o[x] = lut[in[x]];
    } else {
      for (int x = 0; x < f.width; ++x) {
        const uint8_t* p = in + x * f.channels;
        o[x] = (lut[p[0]] + lut[p[1]] + lut[p[2]]) * (1.0f / 3.0f);
      }
    }
  }
  if (blur_sigma > 0)
    cv::GaussianBlur(out, out, cv::Size(0, 0), blur_sigma, blur_sigma, cv::BORDER_REPLICATE);
  return out;
}

float Bilinear(const cv::Mat& m, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const double ax = x - x0, ay = y - y0;
  const float* r0 = m.ptr<float>(y0);
  const float* r1 = m.ptr<float>(y0 + 1);
  return static_cast<float>((1 - ay) * ((1 - ax) * r0[x0] + ax * r0[x0 + 1]) +
                            ay * ((1 - ax) * r1[x0] + ax * r1[x0 + 1]));
}

}  // namespace

std::string IlluminationOptions::Validate() const {
  std::ostringstream e;
  if (vignetting_terms < 0 || vignetting_terms > 6)
    e << "vignetting_terms must be in [0, 6]";
  else if (max_samples < 10 || max_samples > 10000000)
    e << "max_samples must be in [10, 1e7]";
  else if (!(sample_spacing_m >= 0) || !std::isfinite(sample_spacing_m))
    e << "sample_spacing_m must be >= 0";
  else if (!(observation_sigma > 0) || !std::isfinite(observation_sigma))
    e << "observation_sigma must be > 0";
  else if (!(huber_threshold > 0) || !std::isfinite(huber_threshold))
    e << "huber_threshold must be > 0";
  else if (irls_iterations < 1 || irls_iterations > 50)
    e << "irls_iterations must be in [1, 50]";
  else if (!(gain_prior_sigma > 0) || !std::isfinite(gain_prior_sigma))
    e << "gain_prior_sigma must be > 0";
  else if (!(min_level >= 0 && min_level < max_level && max_level <= 255)) {
    e << "min_level / max_level must satisfy 0 <= min_level < max_level <= 255";
  } else if (!(blur_sigma_px >= 0 && blur_sigma_px <= 10)) {
    e << "blur_sigma_px must be in [0, 10]";
  }
  return e.str();
}

double IlluminationModel::Vignetting(double r2) const {
  double log_v = 0, rk = r2;
  for (double c : vignetting) {
    log_v += c * rk;
    rk *= r2;
  }
  return std::exp(log_v);
}

double IlluminationModel::Correction(size_t frame, double r2) const {
  return 1.0 / (gain[frame] * Vignetting(r2));
}

IlluminationModel IlluminationModel::Identity(size_t num_frames) {
  IlluminationModel m;
  m.gain.assign(num_frames, 1.0);
  return m;
}

const float* SrgbToLinearTable() {
  static const std::vector<float> table = [] {
    std::vector<float> t(256);
    for (int i = 0; i < 256; ++i) {
      const double s = i / 255.0;
      t[i] = static_cast<float>(s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4));
    }
    return t;
  }();
  return table.data();
}

const uint8_t* LinearToSrgb8Table() {
  static const std::vector<uint8_t> table = [] {
    std::vector<uint8_t> t(65536);
    for (int i = 0; i < 65536; ++i) {
      const double v = i / 65535.0;
      const double s = v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
      t[i] = static_cast<uint8_t>(std::clamp(std::lround(255.0 * s), 0L, 255L));
    }
    return t;
  }();
  return table.data();
}

IlluminationModel SolveIllumination(const std::vector<IlluminationFrame>& frames, const CameraModel& camera,
                                    const terrain::Terrain& terrain, const terrain::Bounds2d& area,
                                    const IlluminationOptions& options, const FrameImage& mask,
                                    const std::vector<double>* fixed_vignetting) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("IlluminationOptions: " + e);
  if (std::string e = camera.Validate(); !e.empty()) throw OptionsError("SolveIllumination: camera: " + e);
  if (!mask.empty() && (mask.width != camera.width || mask.height != camera.height || mask.channels != 1)) {
    throw OptionsError("SolveIllumination: the mask must be 1 channel of the camera's size");
  }
  const size_t n = frames.size();
  IlluminationModel model = IlluminationModel::Identity(n);
  if (!options.enabled || n < 2 || !area.Valid() || terrain.empty()) return model;
  const int K = options.vignetting_terms;
  if (fixed_vignetting && static_cast<int>(fixed_vignetting->size()) != K) {
    throw OptionsError("SolveIllumination: " + std::to_string(fixed_vignetting->size()) +
                       " fixed vignetting terms, the options say " + std::to_string(K));
  }
  // Fixed vignetting: a prior so stiff that the c_k stay at the given values
  // (to ~1e-12) and the normal equations solve the gains alone.
  constexpr double kFixedPrior = 1e12;

  // 1. Reduced frames as blurred linear luminance; cameras.
  std::vector<cv::Mat> lum(n);
  std::vector<Eigen::Matrix3d> cam_from_world(n);
  std::vector<Eigen::Vector3d> centre(n);
  internal::ParallelFor(static_cast<long>(n), 0, 1, [&](long i) {
    const IlluminationFrame& f = frames[i];
    if (!f.usable || f.reduced.empty()) return;
    lum[i] = LinearLuminance(f.reduced, options.blur_sigma_px);
    cam_from_world[i] = f.world_from_cam.rotation.conjugate().toRotationMatrix();
    centre[i] = f.world_from_cam.translation;
  });
  const float* lut = SrgbToLinearTable();
  const double min_lin = lut[static_cast<int>(std::ceil(options.min_level))];
  const double max_lin = lut[static_cast<int>(std::floor(options.max_level))];

  // 2. Ground samples on a regular world grid; observations of each.
  const double w_m = area.x_max_m - area.x_min_m, h_m = area.y_max_m - area.y_min_m;
  double spacing = options.sample_spacing_m;
  if (spacing <= 0) spacing = std::sqrt(std::max(w_m * h_m, 1e-6) / options.max_samples);
  const long nx = std::max(1L, static_cast<long>(std::floor(w_m / spacing)) + 1);
  const long ny = std::max(1L, std::min(static_cast<long>(std::floor(h_m / spacing)) + 1,
                                        static_cast<long>(options.max_samples) / nx + 1));
  std::vector<std::vector<Observation>> row_obs(ny);
  std::vector<std::vector<uint32_t>> row_counts(ny);
#pragma omp parallel for schedule(dynamic, 4)
  for (long r = 0; r < ny; ++r) {
    std::vector<Observation> sample;
    for (long c = 0; c < nx; ++c) {
      const double x = area.x_min_m + (c + 0.5) * (w_m / nx), y = area.y_min_m + (r + 0.5) * (h_m / ny);
      const double z = terrain.Height(x, y);
      if (!std::isfinite(z)) continue;
      const Eigen::Vector3d p(x, y, z);
      sample.clear();
      for (size_t i = 0; i < n; ++i) {
        const IlluminationFrame& f = frames[i];
        if (lum[i].empty() || x < f.x_min_m || x > f.x_max_m || y < f.y_min_m || y > f.y_max_m) continue;
        const Eigen::Vector3d pc = cam_from_world[i] * (p - centre[i]);
        Eigen::Vector2d px;
        if (!camera.Project(pc, &px)) continue;
        const double sx = static_cast<double>(lum[i].cols) / camera.width;
        const double sy = static_cast<double>(lum[i].rows) / camera.height;
        const double u = (px.x() + 0.5) * sx - 0.5, v = (px.y() + 0.5) * sy - 0.5;
        // Two reduced pixels from the border: the blur there mixes in the replicated edge.
        if (!(u >= 2 && v >= 2 && u <= lum[i].cols - 3 && v <= lum[i].rows - 3)) continue;
        if (!mask.empty()) {
          // Masked anywhere under the reduced pixel's blurred support (~3 reduced px).
          const int r = static_cast<int>(std::ceil(2.0 / sx));
          const int mx = static_cast<int>(px.x() + 0.5), my = static_cast<int>(px.y() + 0.5);
          bool masked = false;
          for (int yy = std::max(0, my - r); yy <= std::min(camera.height - 1, my + r) && !masked;
               yy += std::max(1, r / 2)) {
            const uint8_t* row = mask.Row(yy);
            for (int xx = std::max(0, mx - r); xx <= std::min(camera.width - 1, mx + r);
                 xx += std::max(1, r / 2)) {
              if (row[xx] == 0) {
                masked = true;
                break;
              }
            }
          }
          if (masked) continue;
        }
        const double value = Bilinear(lum[i], u, v);
        if (!(value >= min_lin && value <= max_lin)) continue;
        const Eigen::Vector2d xn = pc.head<2>() / pc.z();
        sample.push_back({static_cast<uint32_t>(i), static_cast<float>(xn.squaredNorm()),
                          static_cast<float>(std::log(value))});
      }
      if (sample.size() < 2) continue;
      row_obs[r].insert(row_obs[r].end(), sample.begin(), sample.end());
      row_counts[r].push_back(static_cast<uint32_t>(sample.size()));
    }
  }
  std::vector<Observation> obs;
  std::vector<uint32_t> begin{0};
  for (long r = 0; r < ny; ++r) {
    obs.insert(obs.end(), row_obs[r].begin(), row_obs[r].end());
    for (uint32_t m : row_counts[r]) begin.push_back(begin.back() + m);
  }
  const size_t num_samples = begin.size() - 1;
  if (num_samples == 0) return model;

  // 3. IRLS on the centred normal equations.
  const int dim = static_cast<int>(n) + K;
  std::vector<double> weight(obs.size(), 1.0);
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(dim);
  const double inv_var = 1.0 / (options.observation_sigma * options.observation_sigma);
  const double huber = options.huber_threshold * options.observation_sigma;
  auto powers = [K](double r2, double* v) {
    double rk = r2;
    for (int k = 0; k < K; ++k, rk *= r2) v[k] = rk;
  };
  double rms_before = 0;
  // The normal equations' entries, the same count every pass: reserved once
  // at their exact size and reused (a fresh, growing vector per pass was
  // ~20 MB of new memory per pass, first-touch page faults), in huge pages.
  std::vector<Eigen::Triplet<double>, internal::HugePageAllocator<Eigen::Triplet<double>>> triplets;
  {
    size_t entries = n + K;
    for (size_t s = 0; s < num_samples; ++s) {
      const size_t m = begin[s + 1] - begin[s] + K;
      entries += m * m;
    }
    triplets.reserve(entries);
  }
  for (int it = 0; it < options.irls_iterations; ++it) {
    triplets.clear();
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(dim);
    double sum_t2 = 0, sum_w = 0;
    for (size_t s = 0; s < num_samples; ++s) {
      const uint32_t b = begin[s], m = begin[s + 1] - begin[s];
      double wsum = 0, ybar = 0;
      double vbar[6] = {0, 0, 0, 0, 0, 0}, v[6];
      for (uint32_t j = 0; j < m; ++j) {
        const double w = weight[b + j];
        wsum += w;
        ybar += w * obs[b + j].log_i;
        powers(obs[b + j].r2, v);
        for (int k = 0; k < K; ++k) vbar[k] += w * v[k];
      }
      if (wsum <= 0) continue;
      ybar /= wsum;
      for (int k = 0; k < K; ++k) vbar[k] /= wsum;
      // Local design: columns = the m frames of the sample, then the K vignetting terms.
      Eigen::MatrixXd d(m, m + K);
      Eigen::VectorXd t(m), w(m);
      for (uint32_t j = 0; j < m; ++j) {
        for (uint32_t l = 0; l < m; ++l) d(j, l) = (j == l ? 1.0 : 0.0) - weight[b + l] / wsum;
        powers(obs[b + j].r2, v);
        for (int k = 0; k < K; ++k) d(j, m + k) = v[k] - vbar[k];
        t(j) = obs[b + j].log_i - ybar;
        w(j) = weight[b + j] * inv_var;
        sum_t2 += weight[b + j] * t(j) * t(j);
        sum_w += weight[b + j];
      }
      const Eigen::MatrixXd h = d.transpose() * w.asDiagonal() * d;
      const Eigen::VectorXd g = d.transpose() * w.cwiseProduct(t);
      auto global = [&](uint32_t local) {
        return local < m ? static_cast<int>(obs[b + local].frame)
                         : static_cast<int>(n) + static_cast<int>(local - m);
      };
      for (uint32_t a = 0; a < m + K; ++a) {
        rhs(global(a)) += g(a);
        for (uint32_t c = 0; c < m + K; ++c) triplets.emplace_back(global(a), global(c), h(a, c));
      }
    }
    if (it == 0) rms_before = std::sqrt(sum_t2 / std::max(sum_w, 1e-12));
    const double gain_prior = 1.0 / (options.gain_prior_sigma * options.gain_prior_sigma);
    for (size_t i = 0; i < n; ++i)
      triplets.emplace_back(static_cast<int>(i), static_cast<int>(i), gain_prior);
    for (int k = 0; k < K; ++k) {
      const double prior = fixed_vignetting ? kFixedPrior : 1e-2;
      triplets.emplace_back(static_cast<int>(n) + k, static_cast<int>(n) + k, prior);
      if (fixed_vignetting) rhs(n + k) += prior * (*fixed_vignetting)[k];
    }
    Eigen::SparseMatrix<double> hmat(dim, dim);
    hmat.setFromTriplets(triplets.begin(), triplets.end());
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(hmat);
    if (solver.info() != Eigen::Success) return model;  // cannot happen with the priors; keep identity
    theta = solver.solve(rhs);

    // Residuals and Huber weights for the next pass.
    double sum_e2 = 0, sum_w2 = 0;
    for (size_t s = 0; s < num_samples; ++s) {
      const uint32_t b = begin[s], m = begin[s + 1] - begin[s];
      // Residuals centred with the current weights: r_j = (y_j - pred_j) - weighted mean.
      double wsum = 0, mean = 0;
      std::vector<double> e(m);
      double v[6];
      for (uint32_t j = 0; j < m; ++j) {
        powers(obs[b + j].r2, v);
        double pred = theta(obs[b + j].frame);
        for (int k = 0; k < K; ++k) pred += theta(n + k) * v[k];
        e[j] = obs[b + j].log_i - pred;
        wsum += weight[b + j];
        mean += weight[b + j] * e[j];
      }
      mean /= std::max(wsum, 1e-12);
      for (uint32_t j = 0; j < m; ++j) {
        const double r = e[j] - mean;
        sum_e2 += weight[b + j] * r * r;
        sum_w2 += weight[b + j];
        weight[b + j] = std::abs(r) <= huber ? 1.0 : huber / std::abs(r);
      }
    }
    model.rms_log_after = std::sqrt(sum_e2 / std::max(sum_w2, 1e-12));
  }

  for (size_t i = 0; i < n; ++i) model.gain[i] = std::exp(theta(i));
  model.vignetting.assign(K, 0.0);
  for (int k = 0; k < K; ++k) model.vignetting[k] = fixed_vignetting ? (*fixed_vignetting)[k] : theta(n + k);
  model.samples = num_samples;
  model.observations = obs.size();
  model.rms_log_before = rms_before;
  return model;
}

}  // namespace ortho
}  // namespace orthofuse
