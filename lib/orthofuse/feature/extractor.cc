#include "orthofuse/feature/extractor.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <ctime>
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

int MaxWorkingWidth(const ExtractorOptions& options) {
  return options.kind == FeatureKind::kSift ? options.sift.max_working_width_px : options.orb.max_working_width_px;
}

cv::Size WorkingSize(int full_width, int full_height, const ExtractorOptions& options) {
  const int max_width = MaxWorkingWidth(options);
  if (max_width <= 0 || full_width <= max_width) return {full_width, full_height};
  const double s = static_cast<double>(max_width) / full_width;
  return {max_width, std::max(1, static_cast<int>(std::lround(full_height * s)))};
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

double ProcessCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// Full-resolution pixel of working pixel (x, y): pixel centres at integers
// in both, s = full / working size.
inline float ToFull(double x_work, double s) { return static_cast<float>((x_work + 0.5) * s - 0.5); }

bool MaskedOut(const cv::Mat& mask, float x, float y) {
  if (mask.empty()) return false;
  const int ix = std::clamp(static_cast<int>(std::lround(x)), 0, mask.cols - 1);
  const int iy = std::clamp(static_cast<int>(std::lround(y)), 0, mask.rows - 1);
  return mask.at<uint8_t>(iy, ix) == 0;
}

// Orientation by the intensity centroid (Rosin 1999; ORB, Rublee et al.
// 2011, sec. 3.2) over the disc of radius `half` around (cx, cy), degrees in
// [0, 360), y down. umax[v] = half-width of the disc at row offset v.
float IntensityCentroidAngle(const cv::Mat& img, int cx, int cy, int half, const std::vector<int>& umax) {
  const uint8_t* center = img.ptr<uint8_t>(cy) + cx;
  const ptrdiff_t step = static_cast<ptrdiff_t>(img.step1());
  long m01 = 0, m10 = 0;
  for (int u = -half; u <= half; ++u) m10 += static_cast<long>(u) * center[u];
  for (int v = 1; v <= half; ++v) {
    long v_sum = 0;
    const int d = umax[v];
    for (int u = -d; u <= d; ++u) {
      const int plus = center[u + v * step], minus = center[u - v * step];
      v_sum += plus - minus;
      m10 += static_cast<long>(u) * (plus + minus);
    }
    m01 += v * v_sum;
  }
  double a = std::atan2(static_cast<double>(m01), static_cast<double>(m10)) * 180.0 / M_PI;
  if (a < 0) a += 360.0;
  if (a >= 360.0) a -= 360.0;
  return static_cast<float>(a);
}

// Grid-adaptive ORB. OpenCV's ORB ranks all FAST corners of a level by one
// global Harris ranking and keeps the top N, so faint farmland loses its
// corners to the few textured spots before any grid could spread them.
// Instead: FAST (low threshold, non-max suppressed) on every pyramid level,
// every corner a candidate with its FAST score; SelectGridAdaptive keeps
// max_features over the full-resolution grid; intensity-centroid
// orientation; OpenCV's rotated-BRIEF descriptors on the kept ones (its
// pyramid matches ours: level L is the working image / s^L, sizes rounded).
void ExtractOrb(const cv::Mat& grey, const cv::Mat& work_mask, const cv::Mat& full_mask, double sx, double sy,
                int full_width, int full_height, const ExtractorOptions& options, FeatureSet* out) {
  const auto& o = options.orb;
  const int half = o.patch_size / 2;
  const int border = o.patch_size + 1;  // ORB's edge threshold is the patch size
  struct Candidate {
    int level;
    float x, y;  // level pixels
  };
  std::vector<cv::Mat> levels;
  std::vector<double> level_scale;  // s^L
  std::vector<Candidate> cands;
  std::vector<GridCandidate> grid;
  std::vector<cv::KeyPoint> fast;
  for (int L = 0; L < o.num_levels; ++L) {
    const double scale = std::pow(o.scale_factor, L);
    const cv::Size size(cvRound(grey.cols / scale), cvRound(grey.rows / scale));
    if (size.width <= 2 * border + 1 || size.height <= 2 * border + 1) break;
    cv::Mat img;
    if (L == 0) {
      img = grey;
    } else {
      cv::resize(levels.back(), img, size, 0, 0, cv::INTER_LINEAR_EXACT);
    }
    cv::Mat lmask;
    if (!work_mask.empty()) {
      if (L == 0) {
        lmask = work_mask;
      } else {
        cv::resize(work_mask, lmask, size, 0, 0, cv::INTER_AREA);
        lmask = lmask == 255;
      }
    }
    levels.push_back(img);
    level_scale.push_back(scale);
    fast.clear();
    cv::FAST(img, fast, o.fast_threshold, true);
    const double lsx = sx * grey.cols / static_cast<double>(size.width);
    const double lsy = sy * grey.rows / static_cast<double>(size.height);
    for (const cv::KeyPoint& k : fast) {
      if (k.pt.x < border || k.pt.y < border || k.pt.x >= size.width - border || k.pt.y >= size.height - border) continue;
      if (!lmask.empty() && lmask.at<uint8_t>(cvRound(k.pt.y), cvRound(k.pt.x)) == 0) continue;
      const float xf = ToFull(k.pt.x, lsx), yf = ToFull(k.pt.y, lsy);
      if (MaskedOut(full_mask, xf, yf)) continue;
      cands.push_back({L, k.pt.x, k.pt.y});
      grid.push_back({xf, yf, k.response});
    }
  }
  const std::vector<size_t> selected = SelectGridAdaptive(grid, full_width, full_height, options.grid_cell_px,
                                                          static_cast<size_t>(options.max_features));
  if (selected.empty()) return;

  std::vector<int> umax(half + 1);
  for (int v = 0; v <= half; ++v) umax[v] = cvRound(std::sqrt(static_cast<double>(half * half - v * v)));
  std::vector<cv::KeyPoint> kps;
  kps.reserve(selected.size());
  for (size_t k = 0; k < selected.size(); ++k) {
    const Candidate& c = cands[selected[k]];
    const double scale = level_scale[c.level];
    cv::KeyPoint kp;
    // OpenCV's ORB maps level coordinates to level 0 by x * s^L.
    kp.pt = cv::Point2f(static_cast<float>(c.x * scale), static_cast<float>(c.y * scale));
    kp.octave = c.level;
    kp.size = static_cast<float>(o.patch_size * scale);
    kp.angle = IntensityCentroidAngle(levels[c.level], cvRound(c.x), cvRound(c.y), half, umax);
    kp.response = grid[selected[k]].response;
    kp.class_id = static_cast<int>(k);
    kps.push_back(kp);
  }
  cv::Ptr<cv::ORB> orb = cv::ORB::create(static_cast<int>(kps.size()), static_cast<float>(o.scale_factor),
                                         static_cast<int>(levels.size()), o.patch_size, 0, 2, cv::ORB::HARRIS_SCORE,
                                         o.patch_size, o.fast_threshold);
  cv::Mat desc;
  orb->compute(grey, kps, desc);
  ORTHOFUSE_CHECK(desc.empty() || (desc.type() == CV_8UC1 && desc.cols == 32), "ORB descriptor layout");

  // compute() regroups the keypoints by level; class_id leads back.
  std::vector<int> row_of(selected.size(), -1);
  for (size_t r = 0; r < kps.size(); ++r) row_of[kps[r].class_id] = static_cast<int>(r);
  const size_t rb = out->descriptors.RowBytes();
  out->keypoints.reserve(selected.size());
  out->descriptors.data.reserve(selected.size() * rb);
  for (size_t k = 0; k < selected.size(); ++k) {
    if (row_of[k] < 0) continue;
    const cv::KeyPoint& kp = kps[row_of[k]];
    Keypoint p;
    p.x = grid[selected[k]].x;
    p.y = grid[selected[k]].y;
    p.size = static_cast<float>(kp.size * 0.5 * (sx + sy));
    p.angle_deg = kp.angle;
    p.response = kp.response;
    p.octave = kp.octave;
    out->keypoints.push_back(p);
    const uint8_t* row = desc.ptr<uint8_t>(row_of[k]);
    out->descriptors.data.insert(out->descriptors.data.end(), row, row + rb);
  }
}

// SIFT through OpenCV (DoG, sub-pixel extrema, 128-d descriptors). The
// detector keeps the candidate_factor * max_features strongest (contrast),
// the grid selection spreads max_features of them.
void ExtractSift(const cv::Mat& grey, const cv::Mat& work_mask, const cv::Mat& full_mask, double sx, double sy,
                 int full_width, int full_height, const ExtractorOptions& options, FeatureSet* out) {
  const auto& o = options.sift;
  const int pool = static_cast<int>(std::min<double>(std::numeric_limits<int>::max() / 2,
                                                     std::ceil(options.candidate_factor * options.max_features)));
  cv::Ptr<cv::SIFT> sift = cv::SIFT::create(pool, o.num_octave_layers, o.contrast_threshold, o.edge_threshold, o.sigma);
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  sift->detectAndCompute(grey, work_mask, kps, desc);
  // OpenCV 4.6 SIFT doubles the image (INTER_LINEAR, pixel-centre aligned)
  // but maps keypoints back by x / 2, which puts every keypoint 0.25 px
  // right of and below its true position (OpenCV issue #23223, addressed in
  // 4.8 by the opt-in enable_precise_upscale): undone here.
  constexpr double kUpscaleShift = 0.25;
  std::vector<GridCandidate> grid;
  std::vector<size_t> row;
  for (size_t i = 0; i < kps.size(); ++i) {
    const float xf = ToFull(kps[i].pt.x - kUpscaleShift, sx), yf = ToFull(kps[i].pt.y - kUpscaleShift, sy);
    if (MaskedOut(full_mask, xf, yf)) continue;
    grid.push_back({xf, yf, kps[i].response});
    row.push_back(i);
  }
  const std::vector<size_t> selected = SelectGridAdaptive(grid, full_width, full_height, options.grid_cell_px,
                                                          static_cast<size_t>(options.max_features));
  if (selected.empty()) return;
  ORTHOFUSE_CHECK(desc.type() == CV_32FC1 && desc.cols == 128, "SIFT descriptor layout");
  const size_t rb = out->descriptors.RowBytes();
  out->descriptors.data.resize(selected.size() * rb);
  for (size_t k = 0; k < selected.size(); ++k) {
    const cv::KeyPoint& kp = kps[row[selected[k]]];
    Keypoint p;
    p.x = grid[selected[k]].x;
    p.y = grid[selected[k]].y;
    p.size = static_cast<float>(kp.size * 0.5 * (sx + sy));
    p.angle_deg = kp.angle;
    p.response = kp.response;
    p.octave = UnpackSiftOctave(kp.octave);
    out->keypoints.push_back(p);
    float* d = reinterpret_cast<float*>(out->descriptors.data.data() + k * rb);
    std::memcpy(d, desc.ptr<float>(static_cast<int>(row[selected[k]])), rb);
    if (o.root_sift) {
      RootSift(d, 128);
    } else {
      UnitL2(d, 128);
    }
  }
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
  else if (orb.max_working_width_px < 0 || (orb.max_working_width_px > 0 && orb.max_working_width_px < 32)) {
    e << "orb.max_working_width_px must be 0 (full resolution) or >= 32 px (got " << orb.max_working_width_px << ")";
  } else if (sift.max_working_width_px < 0 || (sift.max_working_width_px > 0 && sift.max_working_width_px < 32)) {
    e << "sift.max_working_width_px must be 0 (full resolution) or >= 32 px (got " << sift.max_working_width_px << ")";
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

  FeatureSet out;
  out.descriptors.kind = DescriptorKindOf(options.kind);
  out.descriptors.dim = DescriptorDim(options.kind);
  if (options.kind == FeatureKind::kOrb) {
    ExtractOrb(grey, work_mask, mask, sx, sy, full_width, full_height, options, &out);
  } else {
    ExtractSift(grey, work_mask, mask, sx, sy, full_width, full_height, options, &out);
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
  const double cpu0 = ProcessCpuSeconds();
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
    stats->cpu_seconds = ProcessCpuSeconds() - cpu0;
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
