// Evaluation of an output folder against a simulated flight's truth
// (`orthofuse evaluate`, and the accuracy tests).
//
//  - Ortho geolocation: on a grid of patches (patch_px^2, default 64^2) of
//    the ortho, the truth texture (sim::Scene::Albedo, prefiltered for the
//    GSD) is rendered on the same map grid, with a margin of search_px, and
//    the normalised cross-correlation of the ortho's linear grey patch over
//    the shifts of the truth window gives the integer shift at its peak,
//    refined to sub-pixel by Gauss-Newton on ortho = a truth(p + d) + b with
//    the truth re-rendered at the current d each step (no interpolation bias:
//    the truth is analytic), i.e. Lucas & Kanade, "An iterative image
//    registration technique", IJCAI 1981, with a gain and offset. Patches without data, with too little
//    texture (relative contrast), with one-dimensional texture (crop rows, road edges: small ratio of the
//    structure-tensor eigenvalues), a weak or ambiguous peak, or a peak on
//    the border of the search window are skipped. The geolocation error of a
//    patch is the ortho position of its content minus the true position.
//  - Coverage: the fraction of the flown footprint (ground cells inside any
//    truth camera's image, on the truth ground) that the ortho covers
//    (alpha > 0).
//  - DTM error: a DTM GeoTIFF (ellipsoidal heights) vs the scene's bare
//    earth at each valid pixel.
//  - Seams (tests / QA, needs OrthoImage::source_frame): across every seam
//    crossing (neighbouring cells whose main source frame differs) the
//    ortho/truth intensity ratio on one side is compared with the other
//    side, q = ortho grey / truth grey in two windows of window_px cells at
//    gap_px from the crossing; step = log q(side of frame b) - log q(side of
//    frame a). Steps are averaged per seam (frame pair a < b), so texture and
//    noise average out and what remains is the systematic brightness step a
//    viewer would see along that seam line.
//  - ATE: a TUM camera trajectory vs the truth camera poses at the same
//    times, in the truth world frame (no alignment: georeferencing is what is
//    measured); a trajectory whose header names another origin is moved into
//    the truth frame first.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/map_projection.h"
#include "orthofuse/ortho/orthophoto.h"
#include "orthofuse/ortho/tum.h"
#include "orthofuse/sensor/camera.h"
#include "orthofuse/sim/simulator.h"

namespace orthofuse {
namespace ortho {

struct GeolocationOptions {
  int patch_px = 64;              // patch side, px
  int step_px = 0;                // spacing of the patch centres, px; 0 = patch_px
  int search_px = 8;              // largest shift searched, px
  int max_patches = 600;          // the grid is thinned to at most this many patches
  int refine_iterations = 6;      // Gauss-Newton steps of the sub-pixel refinement (stops at 0.002 px)
  double min_ncc = 0.6;           // weaker correlation peaks are skipped
  double min_peak_margin = 0.02;  // the best peak must beat any other local maximum by this much NCC
  double min_contrast = 0.03;     // std / mean of the truth patch (linear grey)
  double min_isotropy = 0.2;      // smaller / larger eigenvalue of the truth patch's structure tensor

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct PatchOffset {
  double col = 0, row = 0;                     // patch centre in the ortho, px
  double error_east_m = 0, error_north_m = 0;  // ortho position of the content minus truth
  double ncc = 0;
};

struct GeolocationResult {
  size_t patches_tried = 0;  // patches fully covered by data
  size_t patches_used = 0;   // with a valid, unambiguous peak
  double rms_px = 0, p95_px = 0, max_px = 0;
  double rms_m = 0, p95_m = 0;
  double mean_east_m = 0, mean_north_m = 0;  // bias
  std::vector<PatchOffset> patches;
};

struct CoverageResult {
  size_t footprint_samples = 0;  // sample cells inside the flown footprint
  size_t covered_samples = 0;    // of those, with ortho data
  double fraction = 0;           // covered / footprint
  double footprint_area_m2 = 0;
};

struct DtmErrorResult {
  size_t cells = 0;  // valid DTM pixels over the truth terrain
  double rms_m = 0, mean_m = 0, p95_abs_m = 0, max_abs_m = 0;
};

struct SeamOptions {
  int gap_px = 0;          // distance of the windows from the crossing, px (the step right at the seam)
  int window_px = 4;       // window depth across the seam, px
  int half_width_px = 2;   // window half-width along the seam, px
  int min_crossings = 20;  // seams (frame pairs) with fewer crossings are not reported

  std::string Validate() const;
};

struct SeamStep {
  int frame_a = 0, frame_b = 0;  // a < b
  size_t crossings = 0;
  double mean_step = 0;  // log(q_b / q_a), ~ relative brightness step
};

struct SeamResult {
  size_t crossings = 0;     // crossings measured (in reported seams)
  double rms_step = 0;      // crossing-weighted RMS of the per-seam mean steps
  double max_abs_step = 0;  // largest per-seam |mean step|
  std::vector<SeamStep> seams;
};

struct AteResult {
  size_t matched = 0;  // poses matched to truth frames by time (within 1 ms)
  double rms_m = 0, rms_horizontal_m = 0, rms_vertical_m = 0, max_m = 0;
  double rms_rotation_deg = 0;
};

// An ortho raster read back from a GeoTIFF (uint8 RGBA, or RGB/grey with
// full coverage) as an OrthoImage. Throws InputError(path) otherwise.
OrthoImage OrthoFromGeoTiff(const io::GeoTiffRaster& raster, const std::string& path);

// Linear grey (mean of the sRGB-decoded channels) of the ortho, NaN where
// alpha == 0.
std::vector<float> OrthoLinearGrey(const OrthoImage& ortho);

// The truth texture (linear grey albedo) on the ortho's grid, cells
// [col0, col0 + cols) x [row0, row0 + rows) (they may extend past the ortho),
// each sampled at its centre moved by (dcol, drow) pixels.
std::vector<float> RenderTruthGrey(const OrthoImage& ortho, const MapProjection& projection,
                                   const sim::Scene& scene, int col0, int row0, int cols, int rows,
                                   double dcol = 0, double drow = 0);

GeolocationResult EvaluateGeolocation(const OrthoImage& ortho, const MapProjection& projection,
                                      const sim::Scene& scene, const GeolocationOptions& options);

// Footprint sampled every step_px ortho pixels over the union of the truth
// cameras' footprints (which may extend past the ortho: uncovered there).
CoverageResult EvaluateCoverage(const OrthoImage& ortho, const MapProjection& projection,
                                const sim::Scene& scene, const CameraModel& camera,
                                const std::vector<Rigid3d>& truth_world_from_cam, int step_px = 4);

DtmErrorResult EvaluateDtm(const io::GeoTiffRaster& dtm, const MapProjection& projection,
                           const sim::Scene& scene);

// `truth_grey` is RenderTruthGrey over the whole ortho. Throws OptionsError
// if the ortho has no source map or the sizes differ.
SeamResult EvaluateSeams(const OrthoImage& ortho, const std::vector<float>& truth_grey,
                         const SeamOptions& options);

// `truth_frame` is the truth world frame (ENU at the simulation origin).
AteResult EvaluateTrajectory(const TumTrajectory& estimate, const sim::Truth& truth,
                             const LocalFrame& truth_frame);

// Pixel differences of two uint8 RGBA rasters of one grid (e.g. a stream's
// and a batch's ortho, a cached and a cold render), over the cells both
// cover (alpha != 0); per cell the largest difference over R, G, B.
struct RgbaDifference {
  bool comparable = false;    // both 4-band uint8 of the same size (else nothing was compared)
  size_t covered = 0;         // cells covered in both
  size_t alpha_mismatch = 0;  // cells covered in one only
  size_t within2 = 0;         // covered cells whose bands all differ by <= 2 DN
  int max = 0;                // largest band difference, DN
  double mean_max = 0;        // mean over covered cells of the largest band difference, DN
  double mean_abs = 0;        // mean absolute difference over the covered cells' colour bands, DN
  double WithinTwoFraction() const { return covered ? static_cast<double>(within2) / covered : 0.0; }
};
RgbaDifference CompareRgba(const io::GeoTiffRaster& a, const io::GeoTiffRaster& b);

}  // namespace ortho
}  // namespace orthofuse
