// Feature extraction: keypoints + descriptors per frame, capped, honouring
// the cam0 mask, grid-adaptive, optionally on a downscaled working image.
//
// Two descriptor families behind one entry point:
//  - kOrb: FAST corners on an image pyramid, Harris-ranked, oriented BRIEF
//    (Rublee et al., "ORB: an efficient alternative to SIFT or SURF", ICCV
//    2011); 32-byte binary descriptors, Hamming distance.
//  - kSift: DoG extrema (Lowe, "Distinctive image features from
//    scale-invariant keypoints", IJCV 2004); 128 floats, unit L2 norm,
//    optionally RootSIFT (Arandjelovic & Zisserman, CVPR 2012: L1-normalise
//    then square-root, so Euclidean distance compares Hellinger kernels).
// Both descriptors are rotation invariant (each keypoint has an orientation),
// which cross-strip pairs of a lawnmower flight need (headings differ by
// ~180 deg).
//
// Speed: the detector runs on a working image whose width is at most
// orb/sift.max_working_width_px (INTER_AREA downscale; for flights on disk JPEG
// frames are decoded directly at 1/2 or 1/4 size, which libjpeg does by
// DCT scaling at a fraction of the full decode cost). The detector produces
// up to candidate_factor * max_features candidates; SelectGridAdaptive
// (grid_select.h) keeps max_features spread over cells of grid_cell_px.
// Keypoints are returned in FULL-resolution pixel coordinates of the
// distorted image (pixel centres at integers: x_full = (x_work + 0.5) * s - 0.5
// with s = full width / working width), sizes in full-resolution pixels.
//
//   feature::ExtractorOptions opt;           // opt.kind = feature::FeatureKind::kSift;
//   feature::FeatureSet f = feature::ExtractFeatures(image_bgr, mask, opt);
//   std::vector<feature::FeatureSet> all = feature::ExtractFlightFeatures(flight, opt, &stats);
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "orthofuse/feature/types.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace feature {

enum class FeatureKind { kOrb, kSift };

const char* FeatureKindName(FeatureKind kind);            // "orb", "sift"
bool ParseFeatureKind(const std::string& name, FeatureKind* kind);

struct ExtractorOptions {
  // Descriptor family. ORB is the default: on the simulator's farmland it
  // gives more verified matches per second of the whole extraction+matching
  // budget (tools/bench/match_bench, docs/matching.md).
  FeatureKind kind = FeatureKind::kOrb;
  int max_features = 2000;            // per-frame cap, keypoints (>= 1)
  // Grid-adaptive selection cell side, FULL-resolution pixels; 0 = off (the
  // max_features strongest candidates are kept).
  int grid_cell_px = 80;
  // SIFT: the detector is asked for up to candidate_factor * max_features
  // candidates, the grid selection keeps max_features of them (>= 1). ORB
  // takes every FAST corner as a candidate.
  double candidate_factor = 3.0;

  struct Orb {
    // Detection on the frame downscaled to at most this width, px; 0 = full
    // resolution (default: FAST + BRIEF are cheap enough, and half-resolution
    // corners are only good to ~2 px, which costs verified inliers).
    int max_working_width_px = 0;
    int fast_threshold = 10;    // FAST intensity threshold, grey levels (1..255); low for faint farmland
    // Pyramid levels (1..16). Nadir frames of one flight share their scale
    // (terrain-following), so two levels suffice; more only add coarse,
    // poorly localised corners.
    int num_levels = 2;
    double scale_factor = 1.3;  // pyramid decimation ratio (1 < s <= 2)
    int patch_size = 31;        // BRIEF patch and border, working pixels (>= 7)
  } orb;

  struct Sift {
    // Detection on the frame downscaled to at most this width, px; 0 = full
    // resolution. OpenCV's SIFT doubles its input internally, so 960 for a
    // 1920 px frame costs about what full resolution would without doubling.
    int max_working_width_px = 960;
    int num_octave_layers = 3;         // DoG layers per octave (1..8)
    double contrast_threshold = 0.02;  // DoG contrast threshold (> 0); OpenCV default 0.04, lower for farmland
    double edge_threshold = 10;        // principal curvature ratio limit (> 1)
    double sigma = 1.6;                // base Gaussian sigma, working pixels (> 0)
    bool root_sift = true;             // RootSIFT (Hellinger) instead of plain unit-L2 SIFT
  } sift;

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// The descriptor layout `options` produces (kind and dim of Descriptors).
DescriptorKind DescriptorKindOf(FeatureKind kind);
int DescriptorDim(FeatureKind kind);  // ORB 32 bytes, SIFT 128 floats

// Extracts features from one full-resolution frame. `image`: 8-bit grey
// (CV_8UC1), BGR (CV_8UC3) or BGRA (CV_8UC4). `mask`: empty, or CV_8UC1 of the
// image size, 0 = ignore the pixel (no keypoint is returned there).
// Throws OptionsError on bad options, std::invalid_argument on an empty or
// unsupported image or a mask of the wrong size/type.
FeatureSet ExtractFeatures(const cv::Mat& image, const cv::Mat& mask, const ExtractorOptions& options);

// As ExtractFeatures, for an `image` that may already be downscaled from a
// full frame of full_width x full_height (e.g. decoded at reduced size);
// keypoints are mapped to full-resolution coordinates. `mask` is empty or
// full resolution.
FeatureSet ExtractFeaturesFromReduced(const cv::Mat& image, int full_width, int full_height, const cv::Mat& mask,
                                      const ExtractorOptions& options);

struct ExtractionStats {
  size_t num_frames = 0;
  size_t num_features = 0;          // over all frames
  double wall_seconds = 0;          // whole batch, wall clock
  double load_seconds = 0;          // image loading/decoding, summed over threads
  double extract_seconds = 0;       // detection + description, summed over threads
  double cpu_seconds = 0;           // CPU time of the process during the batch (all threads), s
};

// Returns frame `i` as an 8-bit image of full resolution or downscaled by an
// integer factor (the caller states the full size), throwing on failure.
using FrameLoader = std::function<cv::Mat(size_t i)>;

// Extracts frames [0, num_frames) in parallel (OpenMP over frames, one image
// per thread in memory at a time: load, extract, drop). Frame i's loader
// result must represent a full_width x full_height frame. Output in frame
// order; deterministic. An exception from the loader is rethrown (the
// first one, by frame index) after the loop.
std::vector<FeatureSet> ExtractFeaturesBatch(size_t num_frames, int full_width, int full_height,
                                             const FrameLoader& load, const cv::Mat& mask,
                                             const ExtractorOptions& options, ExtractionStats* stats = nullptr);

// The cam0 mask of a flight as CV_8UC1 (empty when there is none). Throws
// InputError naming the mask file if it is unreadable or not of the camera
// resolution.
cv::Mat LoadCameraMask(const CameraSensor& cam);

// All frames of a flight on disk: decodes cam0/data/<file> in grey (at
// reduced size when the working width allows), honours the cam0 mask.
// Throws InputError naming the frame file when it cannot be decoded or its
// size differs from cam0's resolution.
std::vector<FeatureSet> ExtractFlightFeatures(const Flight& flight, const ExtractorOptions& options,
                                              ExtractionStats* stats = nullptr);

}  // namespace feature
}  // namespace orthofuse
