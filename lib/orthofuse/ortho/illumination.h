// Illumination normalisation across frames: per-frame exposure gains and the
// lens vignetting, solved jointly from what overlapping frames see of the
// same ground, so the mosaic shows no exposure patchwork.
//
// Image model (linear intensity, i.e. after undoing the sRGB transfer curve):
//   I_i(p) = g_i * V(r) * A(X),   log V(r) = sum_k c_k r^(2k), k = 1..K,
// with g_i the exposure gain of frame i, V the vignetting of the lens as a
// function of the distance r of the pixel's undistorted normalised
// coordinates from the principal point (r = tan of the off-axis angle;
// V(0) = 1), and A(X) the scene radiance at the ground point X.
//
// For ground samples X_s seen by m_s >= 2 frames, with y_is = log I_i(X_s),
// the unknown radiance a_s = log A(X_s) is eliminated by centring each
// sample's equations on their weighted mean (a per-sample nuisance
// parameter), which leaves a linear least-squares problem in
// theta = (log g_1..log g_N, c_1..c_K):
//   y_is - ybar_s = (log g_i - mean_s log g) + (v(r_is) - mean_s v),
// solved by normal equations with a weak prior on every log g_i (frames
// without overlap keep g = 1), the gauge sum_i log g_i = 0 (the mosaic keeps
// the flight's mean exposure), and iteratively reweighted least squares with
// a Huber loss (moving objects, specular spots, misregistration on edges).
// Samples come from reduced frames (about 1/8 size), slightly blurred, so a
// pose error of a few full-resolution pixels does not matter.
// Related: the gain compensation of Brown & Lowe, "Automatic panoramic image
// stitching using invariant features", IJCV 74(1), 2007, Sec. 6 (there per
// image pair in the linear domain, without vignetting); joint gain and
// vignetting from overlaps: Goldman, "Vignette and exposure calibration and
// compensation", IEEE TPAMI 32(12), 2010.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/sensor/camera.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace ortho {

struct IlluminationOptions {
  bool enabled = true;              // false: every gain 1 and no vignetting correction
  int vignetting_terms = 3;         // K, terms c_k r^(2k) of log V; 0 = do not model vignetting
  int max_samples = 20000;          // ground samples (each seen by several frames)
  double sample_spacing_m = 0.0;    // ground spacing of the samples, m; 0 = from max_samples and the area
  double observation_sigma = 0.03;  // expected scatter of one log-intensity observation (~3 %)
  double huber_threshold = 2.0;     // Huber loss threshold, in observation sigmas
  int irls_iterations = 4;          // reweighting passes (>= 1)
  double gain_prior_sigma = 0.5;    // prior of each log gain around 0 (keeps unconstrained frames at 1)
  double min_level = 4.0;           // 8-bit levels; darker samples (noise, shadows) are not used
  double max_level = 250.0;         // 8-bit levels; brighter samples (clipping) are not used
  double blur_sigma_px = 1.0;       // Gaussian blur of the reduced frames, reduced pixels

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// The solved model; Correction() undoes it.
struct IlluminationModel {
  std::vector<double> gain;        // g_i per frame (1 = the flight's mean exposure)
  std::vector<double> vignetting;  // c_1..c_K (empty: V = 1)
  // What the solve saw.
  size_t samples = 0;         // ground samples seen by >= 2 frames
  size_t observations = 0;    // (sample, frame) pairs in those
  double rms_log_before = 0;  // RMS of the centred log intensities with g = 1, V = 1
  double rms_log_after = 0;   // RMS of the residuals of the solution

  // V(r) for r^2 = x^2 + y^2 of the undistorted normalised coordinates.
  double Vignetting(double r2) const;
  // Factor that maps frame i's linear intensity at r^2 to the normalised one.
  double Correction(size_t frame, double r2) const;
  // Identity model (gain 1, no vignetting) for n frames.
  static IlluminationModel Identity(size_t num_frames);
};

// One frame as the solve sees it.
struct IlluminationFrame {
  bool usable = false;  // false: frame not registered / not loaded (gain stays 1)
  Rigid3d world_from_cam;
  FrameImage reduced;  // reduced-size frame (BGR or grey), any size with the camera's aspect
  double x_min_m = 0, y_min_m = 0, x_max_m = 0, y_max_m = 0;  // world footprint bounding box
};

// Solves the model. `area` bounds the ground samples (world x/y); `mask`
// (optional, full-resolution, 0 = unusable pixel) keeps masked pixels out.
// Throws OptionsError on bad options. With too few overlaps (no sample seen
// by two frames) it returns the identity model (samples == 0).
// fixed_vignetting (optional, vignetting_terms values): the c_k are not
// solved but held at these (the gains are solved given them): the ortho tile
// cache keeps a lens model once estimated, so that a flight that grows does
// not move the vignetting of every cached tile (tile_cache.h).
IlluminationModel SolveIllumination(const std::vector<IlluminationFrame>& frames, const CameraModel& camera,
                                    const terrain::Terrain& terrain, const terrain::Bounds2d& area,
                                    const IlluminationOptions& options, const FrameImage& mask = FrameImage(),
                                    const std::vector<double>* fixed_vignetting = nullptr);

// sRGB transfer curve (IEC 61966-2-1): 8-bit code -> linear [0, 1], and a
// fast linear [0, 1] -> 8-bit code (table of 65536 entries, exact rounding
// of the curve to 1/65535 in linear).
const float* SrgbToLinearTable();     // 256 entries
const uint8_t* LinearToSrgb8Table();  // 65536 entries: code of linear i / 65535
inline uint8_t LinearToSrgb8(float linear) {
  if (!(linear > 0.0f)) return 0;  // also NaN
  if (linear >= 1.0f) return 255;
  return LinearToSrgb8Table()[static_cast<int>(linear * 65535.0f + 0.5f)];
}

}  // namespace ortho
}  // namespace orthofuse
