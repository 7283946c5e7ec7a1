#include "orthofuse/feature/extractor.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "orthofuse/feature/grid_select.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace feature {
namespace {

void CheckOptions(const ExtractorOptions& options) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("ExtractorOptions: " + problem);
}

cv::Size WorkingSize(int full_width, int full_height, const ExtractorOptions& options) {
  if (options.max_working_width_px <= 0 || full_width <= options.max_working_width_px) {
    return {full_width, full_height};
  }
  const double s = static_cast<double>(options.max_working_width_px) / full_width;
  return {options.max_working_width_px, std::max(1, static_cast<int>(std::lround(full_height * s)))};
}

cv::Mat ToGrey(const cv::Mat& image) {
  if (image.empty()) throw std::invalid_argument("ExtractFeatures: empty image");
  if (image.depth() != CV_8U) throw std::invalid_argument("ExtractFeatures: image must be 8-bit");
  cv::Mat grey;
  switch (image.channels()) {
    case 1: return image;
    case 3: cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY); return grey;
    case 4: cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY); return grey;
    default: throw std::invalid_argument("ExtractFeatures: image must have 1, 3 or 4 channels");
  }
}

// Working-resolution mask: a working pixel is valid only if every full
// pixel it averages is valid (area-resize of the binary mask, == 255).
cv::Mat WorkingMask(const cv::Mat& mask, const cv::Size& work) {
  if (mask.empty()) return {};
  cv::Mat binary = mask != 0;  // 0 or 255
  if (binary.size() == work) return binary;
  cv::Mat resized;
  cv::resize(binary, resized, work, 0, 0, cv::INTER_AREA);
  return resized == 255;
}

void RootSift(float* d, int dim) {
  double l1 = 0;
  for (int k = 0; k < dim; ++k) l1 += std::abs(d[k]);
  const float inv = l1 > 0 ? static_cast<float>(1.0 / l1) : 0.0f;
  for (int k = 0; k < dim; ++k) d[k] = std::sqrt(std::abs(d[k]) * inv);
}

void UnitL2(float* d, int dim) {
  double l2 = 0;
  for (int k = 0; k < dim; ++k) l2 += static_cast<double>(d[k]) * d[k];
  const float inv = l2 > 0 ? static_cast<float>(1.0 / std::sqrt(l2)) : 0.0f;
  for (int k = 0; k < dim; ++k) d[k] *= inv;
}

int UnpackSiftOctave(int packed) {
  const int octave = packed & 255;
  return octave < 128 ? octave : (octave | -128);
}

}  // namespace

const char* FeatureKindName(FeatureKind kind) {
  switch (kind) {
    case FeatureKind::kOrb: return "orb";
    case FeatureKind::kSift: return "sift";
  }
  return "unknown";
}

bool ParseFeatureKind(const std::string& name, FeatureKind* kind) {
  for (FeatureKind k : {FeatureKind::kOrb, FeatureKind::kSift}) {
    if (name == FeatureKindName(k)) {
      *kind = k;
      return true;
    }
  }
  return false;
}

DescriptorKind DescriptorKindOf(FeatureKind kind) {
  return kind == FeatureKind::kSift ? DescriptorKind::kFloat32 : DescriptorKind::kBinary;
}

int DescriptorDim(FeatureKind kind) { return kind == FeatureKind::kSift ? 128 : 32; }

std::string ExtractorOptions::Validate() const {
  std::ostringstream e;
  auto finite = [](double v) { return std::isfinite(v); };
  if (kind != FeatureKind::kOrb && kind != FeatureKind::kSift) e << "kind is not a known feature kind";
  else if (max_features < 1 || max_features > 1000000) e << "max_features must be in [1, 1e6] (got " << max_features << ")";
  else if (max_working_width_px < 0 || (max_working_width_px > 0 && max_working_width_px < 32)) {
    e << "max_working_width_px must be 0 (full resolution) or >= 32 px (got " << max_working_width_px << ")";
  } else if (grid_cell_px < 0) {
    e << "grid_cell_px must be >= 0 px (got " << grid_cell_px << ")";
  } else if (!finite(candidate_factor) || candidate_factor < 1.0 || candidate_factor > 100.0) {
    e << "candidate_factor must be in [1, 100] (got " << candidate_factor << ")";
  } else if (orb.fast_threshold < 1 || orb.fast_threshold > 255) {
    e << "orb.fast_threshold must be in [1, 255] (got " << orb.fast_threshold << ")";
  } else if (orb.num_levels < 1 || orb.num_levels > 16) {
    e << "orb.num_levels must be in [1, 16] (got " << orb.num_levels << ")";
  } else if (!finite(orb.scale_factor) || orb.scale_factor <= 1.0 || orb.scale_factor > 2.0) {
    e << "orb.scale_factor must be in (1, 2] (got " << orb.scale_factor << ")";
  } else if (orb.patch_size < 7 || orb.patch_size > 255) {
    e << "orb.patch_size must be in [7, 255] px (got " << orb.patch_size << ")";
  } else if (sift.num_octave_layers < 1 || sift.num_octave_layers > 8) {
    e << "sift.num_octave_layers must be in [1, 8] (got " << sift.num_octave_layers << ")";
  } else if (!finite(sift.contrast_threshold) || sift.contrast_threshold <= 0) {
    e << "sift.contrast_threshold must be > 0 (got " << sift.contrast_threshold << ")";
  } else if (!finite(sift.edge_threshold) || sift.edge_threshold <= 1) {
    e << "sift.edge_threshold must be > 1 (got " << sift.edge_threshold << ")";
  } else if (!finite(sift.sigma) || sift.sigma <= 0) {
    e << "sift.sigma must be > 0 px (got " << sift.sigma << ")";
  }
  return e.str();
}

FeatureSet ExtractFeaturesFromReduced(const cv::Mat& image, int full_width, int full_height, const cv::Mat& mask,
                                      const ExtractorOptions& options) {
  CheckOptions(options);
  if (full_width <= 0 || full_height <= 0) throw std::invalid_argument("ExtractFeatures: full size must be positive");
  if (!mask.empty() && (mask.type() != CV_8UC1 || mask.cols != full_width || mask.rows != full_height)) {
    std::ostringstream e;
    e << "ExtractFeatures: mask must be CV_8UC1 of " << full_width << "x" << full_height << " (got " << mask.cols
      << "x" << mask.rows << ", type " << mask.type() << ")";
    throw std::invalid_argument(e.str());
  }
  const cv::Mat grey_in = ToGrey(image);
  if (grey_in.cols > full_width || grey_in.rows > full_height) {
    throw std::invalid_argument("ExtractFeatures: image larger than the stated full size");
  }
  const cv::Size work = WorkingSize(full_width, full_height, options);
  cv::Mat grey = grey_in;
  if (grey_in.size() != work) {
    cv::resize(grey_in, grey, work, 0, 0, grey_in.cols > work.width ? cv::INTER_AREA : cv::INTER_LINEAR);
  }
  const cv::Mat work_mask = WorkingMask(mask, work);
  const double sx = static_cast<double>(full_width) / work.width;
  const double sy = static_cast<double>(full_height) / work.height;

  const int pool = static_cast<int>(std::min<double>(std::numeric_limits<int>::max() / 2,
                                                     std::ceil(options.candidate_factor * options.max_features)));
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  if (options.kind == FeatureKind::kOrb) {
    const auto& o = options.orb;
    cv::Ptr<cv::ORB> orb = cv::ORB::create(pool, static_cast<float>(o.scale_factor), o.num_levels, o.patch_size, 0,
                                           2, cv::ORB::HARRIS_SCORE, o.patch_size, o.fast_threshold);
    orb->detectAndCompute(grey, work_mask, kps, desc);
  } else {
    const auto& o = options.sift;
    cv::Ptr<cv::SIFT> sift = cv::SIFT::create(pool, o.num_octave_layers, o.contrast_threshold, o.edge_threshold, o.sigma);
    sift->detectAndCompute(grey, work_mask, kps, desc);
  }

  // Candidates in full-resolution coordinates, masked at full resolution.
  std::vector<GridCandidate> cands;
  std::vector<size_t> cand_row;
  cands.reserve(kps.size());
  cand_row.reserve(kps.size());
  for (size_t i = 0; i < kps.size(); ++i) {
    const float x = static_cast<float>((kps[i].pt.x + 0.5) * sx - 0.5);
    const float y = static_cast<float>((kps[i].pt.y + 0.5) * sy - 0.5);
    if (!mask.empty()) {
      const int ix = std::clamp(static_cast<int>(std::lround(x)), 0, full_width - 1);
      const int iy = std::clamp(static_cast<int>(std::lround(y)), 0, full_height - 1);
      if (mask.at<uint8_t>(iy, ix) == 0) continue;
    }
    cands.push_back({x, y, kps[i].response});
    cand_row.push_back(i);
  }
  const std::vector<size_t> selected = SelectGridAdaptive(cands, full_width, full_height, options.grid_cell_px,
                                                          static_cast<size_t>(options.max_features));

  FeatureSet out;
  out.descriptors.kind = DescriptorKindOf(options.kind);
  out.descriptors.dim = DescriptorDim(options.kind);
  const size_t row_bytes = out.descriptors.RowBytes();
  out.keypoints.reserve(selected.size());
  out.descriptors.data.resize(selected.size() * row_bytes);
  const double size_scale = 0.5 * (sx + sy);
  for (size_t k = 0; k < selected.size(); ++k) {
    const size_t i = cand_row[selected[k]];
    const cv::KeyPoint& kp = kps[i];
    Keypoint p;
    p.x = cands[selected[k]].x;
    p.y = cands[selected[k]].y;
    p.size = static_cast<float>(kp.size * size_scale);
    p.angle_deg = kp.angle;
    p.response = kp.response;
    p.octave = options.kind == FeatureKind::kSift ? UnpackSiftOctave(kp.octave) : kp.octave;
    out.keypoints.push_back(p);
    uint8_t* dst = out.descriptors.data.data() + k * row_bytes;
    ORTHOFUSE_CHECK(static_cast<size_t>(desc.cols * desc.elemSize()) == row_bytes, "descriptor width");
    std::memcpy(dst, desc.ptr<uint8_t>(static_cast<int>(i)), row_bytes);
    if (options.kind == FeatureKind::kSift) {
      float* d = reinterpret_cast<float*>(dst);
      if (options.sift.root_sift) {
        RootSift(d, out.descriptors.dim);
      } else {
        UnitL2(d, out.descriptors.dim);
      }
    }
  }
  return out;
}

FeatureSet ExtractFeatures(const cv::Mat& image, const cv::Mat& mask, const ExtractorOptions& options) {
  if (image.empty()) throw std::invalid_argument("ExtractFeatures: empty image");
  return ExtractFeaturesFromReduced(image, image.cols, image.rows, mask, options);
}

std::vector<FeatureSet> ExtractFeaturesBatch(size_t num_frames, int full_width, int full_height,
                                             const FrameLoader& load, const cv::Mat& mask,
                                             const ExtractorOptions& options, ExtractionStats* stats) {
  CheckOptions(options);
  Timer wall;
  std::vector<FeatureSet> out(num_frames);
  std::vector<double> load_s(num_frames, 0.0), extract_s(num_frames, 0.0);
  std::vector<std::exception_ptr> errors(num_frames);
  const long n = static_cast<long>(num_frames);
#pragma omp parallel for schedule(dynamic, 1)
  for (long i = 0; i < n; ++i) {
    try {
      Timer t;
      cv::Mat image = load(static_cast<size_t>(i));
      load_s[i] = t.ElapsedSeconds();
      t.Restart();
      out[i] = ExtractFeaturesFromReduced(image, full_width, full_height, mask, options);
      extract_s[i] = t.ElapsedSeconds();
    } catch (...) {
      errors[i] = std::current_exception();
    }
  }
  for (const std::exception_ptr& e : errors) {
    if (e) std::rethrow_exception(e);
  }
  if (stats) {
    *stats = ExtractionStats();
    stats->num_frames = num_frames;
    for (size_t i = 0; i < num_frames; ++i) {
      stats->num_features += out[i].size();
      stats->load_seconds += load_s[i];
      stats->extract_seconds += extract_s[i];
    }
    stats->wall_seconds = wall.ElapsedSeconds();
  }
  return out;
}

cv::Mat LoadCameraMask(const CameraSensor& cam) {
  if (cam.mask_path.empty()) return {};
  cv::Mat mask = cv::imread(cam.mask_path, cv::IMREAD_GRAYSCALE);
  if (mask.empty()) throw InputError(cam.mask_path, 0, "cannot decode the cam0 mask image");
  if (mask.cols != cam.model.width || mask.rows != cam.model.height) {
    std::ostringstream e;
    e << "mask is " << mask.cols << "x" << mask.rows << " px, cam0 resolution is " << cam.model.width << "x"
      << cam.model.height;
    throw InputError(cam.mask_path, 0, e.str());
  }
  return mask;
}

std::vector<FeatureSet> ExtractFlightFeatures(const Flight& flight, const ExtractorOptions& options,
                                              ExtractionStats* stats) {
  CheckOptions(options);
  const CameraSensor& cam = flight.cam;
  const int W = cam.model.width, H = cam.model.height;
  const cv::Mat mask = LoadCameraMask(cam);
  const cv::Size work = WorkingSize(W, H, options);
  // Largest libjpeg DCT scaling whose output still covers the working size.
  auto covers = [&](int f) { return (W + f - 1) / f >= work.width && (H + f - 1) / f >= work.height; };
  int flag = cv::IMREAD_GRAYSCALE, factor = 1;
  if (covers(4)) {
    flag = cv::IMREAD_REDUCED_GRAYSCALE_4;
    factor = 4;
  } else if (covers(2)) {
    flag = cv::IMREAD_REDUCED_GRAYSCALE_2;
    factor = 2;
  }
  const FrameLoader load = [&](size_t i) {
    const std::string path = cam.FramePath(i);
    cv::Mat image = cv::imread(path, flag);
    if (image.empty()) throw InputError(path, 0, "cannot decode the frame image");
    const int ew = (W + factor - 1) / factor, eh = (H + factor - 1) / factor;
    if (std::abs(image.cols - ew) > 1 || std::abs(image.rows - eh) > 1) {
      std::ostringstream e;
      e << "frame is " << image.cols * factor << "x" << image.rows * factor << " px, cam0 resolution is " << W << "x"
        << H;
      throw InputError(path, 0, e.str());
    }
    return image;
  };
  return ExtractFeaturesBatch(cam.frames.size(), W, H, load, mask, options, stats);
}

}  // namespace feature
}  // namespace orthofuse
