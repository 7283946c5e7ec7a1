// The end-to-end run (pipeline.h).
//
// Output atomicity: every output is first written into a staging folder
// inside out_dir (".orthofuse-run.<pid>.tmp", same file system, so renames
// are atomic), and only when every stage succeeded are the outputs renamed
// into place (files replace their old version in one rename; sparse/ is
// swapped by two renames). Outputs of an earlier run that this run does not
// produce (ortho.tif with write_ortho = false) are removed then, so the
// folder never mixes two runs. A failure before that point removes the
// staging folder and leaves the previous outputs untouched; the staging
// folder of a killed run (its process gone) is removed by the next run.
#include "orthofuse/pipeline/pipeline.h"

#include <malloc.h>
#include <omp.h>
#include <signal.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/frame_prefetch.h"
#include "orthofuse/ortho/tile_cache.h"
#include "orthofuse/photo/photo_survey.h"
#include "orthofuse/report/html_report.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sfm/reconstruction_io.h"
#include "orthofuse/terrain/dtm_geotiff.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/log.h"
#include "orthofuse/util/text.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace pipeline {
namespace {

namespace fs = std::filesystem;

const char* const kStageNames[] = {"read", "fuse", "terrain", "extract", "match",
                                   "sfm",  "dtm",  "ortho",   "report"};
constexpr int kNumStages = 9;

// Every file or folder a run may leave in out_dir.
const char* const kOutputs[] = {"ortho.tif",        "dtm.tif", "trajectory.txt", "prior_trajectory.txt",
                                "prior_sigmas.csv", "sparse",  "points.ply",     "report.json",
                                "report.html"};

int StageIndex(const std::string& name) {
  for (int i = 0; i < kNumStages; ++i) {
    if (name == kStageNames[i]) return i;
  }
  return 0;
}

double ProcessCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

double TotalWall(const PipelineReport& r) {
  double s = 0;
  for (const StageReport& st : r.stages) s += st.wall_s;
  return s;
}

// One stage: progress at its start and end, wall + CPU time into the report.
class Stage {
 public:
  Stage(const std::string& name, const PipelineOptions& options, PipelineReport* report,
        const std::string& message = "")
      : name_(name), options_(options), report_(report), cpu0_(ProcessCpuSeconds()) {
    // The stage's own clock starts after the run's (start_steady_ns), on the
    // same clock, so the stages' walls never sum to more than the total.
    stage_start_ns_ = SteadyNowNs();
    if (report_ && report_->start_steady_ns == 0) report_->start_steady_ns = stage_start_ns_;
    start_ns_ = report_ ? report_->start_steady_ns : stage_start_ns_;
    Send(0.0, message);
  }
  // Progress within the stage.
  void Send(double fraction, const std::string& message) const {
    if (!options_.progress) return;
    Progress p;
    p.stage = name_;
    p.stage_index = StageIndex(name_);
    p.num_stages = kNumStages;
    p.fraction = fraction;
    p.elapsed_s = 1e-9 * static_cast<double>(SteadyNowNs() - start_ns_);
    p.message = message;
    options_.progress(p);
  }
  void End(const std::string& summary) {
    StageReport s;
    s.name = name_;
    s.wall_s = 1e-9 * static_cast<double>(SteadyNowNs() - stage_start_ns_);
    s.cpu_s = ProcessCpuSeconds() - cpu0_;
    s.summary = summary.substr(0, summary.find('\n'));  // one line
    if (report_) report_->stages.push_back(s);
    Send(1.0, s.summary);
  }

 private:
  std::string name_;
  const PipelineOptions& options_;
  PipelineReport* report_;
  double cpu0_;
  int64_t start_ns_ = 0;        // the run's start (Progress::elapsed_s)
  int64_t stage_start_ns_ = 0;  // this stage's start
};

// Sets the OpenMP thread count for the lifetime of the object (0 = leave).
class ThreadScope {
 public:
  explicit ThreadScope(int threads) : old_(omp_get_max_threads()), set_(threads > 0) {
    if (set_) omp_set_num_threads(threads);
  }
  ~ThreadScope() {
    if (set_) omp_set_num_threads(old_);
  }

 private:
  int old_;
  bool set_;
};

std::string Fmt(const char* format, double a) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), format, a);
  return buf;
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// A horizontal plane at world height z under the cameras, wide enough for
// their footprints (twice the height above it, at least 50 m beyond them).
terrain::Terrain PlaneUnderCameras(const std::vector<fusion::PoseWithCovariance>& cams, double z) {
  terrain::Bounds2d b{1e300, 1e300, -1e300, -1e300};
  double top = z;
  for (const fusion::PoseWithCovariance& c : cams) {
    const Eigen::Vector3d& p = c.world_from_x.translation;
    if (!p.allFinite()) continue;
    b = {std::min(b.x_min_m, p.x()), std::min(b.y_min_m, p.y()), std::max(b.x_max_m, p.x()),
         std::max(b.y_max_m, p.y())};
    top = std::max(top, p.z());
  }
  if (!b.Valid()) return {};
  const double margin = std::max(50.0, 2.0 * (top - z));
  return terrain::Terrain::Plane(
      z, {b.x_min_m - margin, b.y_min_m - margin, b.x_max_m + margin, b.y_max_m + margin}, 5.0);
}

// The points whose height is within max(k * 1.4826 MAD, floor_m) of the
// median height: SfM points from a wrong match (a 2-view track of a
// repeated texture) can be tens of metres off, and one of them in a sparse
// grid would be spread over its neighbourhood by the fill.
std::vector<Eigen::Vector3d> RobustHeightInliers(const std::vector<Eigen::Vector3d>& points, double k,
                                                 double floor_m) {
  if (points.empty()) return {};
  std::vector<double> z(points.size());
  for (size_t i = 0; i < points.size(); ++i) z[i] = points[i].z();
  const double med = Median(z);
  for (double& v : z) v = std::abs(v - med);
  const double limit = std::max(k * 1.4826 * Median(z), floor_m);
  std::vector<Eigen::Vector3d> kept;
  kept.reserve(points.size());
  for (const Eigen::Vector3d& p : points) {
    if (std::abs(p.z() - med) <= limit) kept.push_back(p);
  }
  return kept;
}

std::vector<matching::CameraPrior> MatchingPriors(const Survey& survey) {
  std::vector<matching::CameraPrior> priors(survey.camera_priors.size());
  for (size_t i = 0; i < priors.size(); ++i) {
    priors[i].world_from_cam = survey.camera_priors[i].world_from_x;
    priors[i].covariance = survey.camera_priors[i].covariance;
  }
  return priors;
}

// The ortho's frame decodes (a quarter of its CPU on 1080p JPEGs) started
// before the SfM, whose Ceres solves keep one core busy: a thread decodes
// the illumination solve's reduced frames, then the full
// frames north first (the order the ortho renders its bands in, from the
// prior poses), into a window of at most the ortho's frame cache
// (ortho::FramePrefetcher). nullptr when there is no idle core to use
// (--threads 1, one core), no ortho, or the source cannot be opened (the
// ortho stage then reports it as without a prefetch).
std::unique_ptr<ortho::FramePrefetcher> StartFramePrefetch(const Survey& survey,
                                                           const PipelineOptions& options) {
  if (!options.write_ortho) return nullptr;
  const int threads = options.threads > 0 ? options.threads : omp_get_max_threads();
  if (threads < 2 || options.ortho.max_cached_frames < 1) return nullptr;
  const CameraSensor& cam = survey.flight.cam;
  if (cam.frames.empty() || survey.camera_priors.size() != cam.frames.size()) return nullptr;
  ortho::FrameSource source;
  try {
    source = ortho::WithDecodedFrames(ortho::FramesFromFlight(cam), survey.decoded_frames);
  } catch (const std::exception&) {
    return nullptr;
  }
  std::vector<Rigid3d> priors(survey.camera_priors.size());
  for (size_t i = 0; i < priors.size(); ++i) priors[i] = survey.camera_priors[i].world_from_x;
  std::function<double(double, double)> ground;
  if (!survey.terrain.empty()) {
    const terrain::Terrain* t = &survey.terrain;
    ground = [t](double x, double y) { return t->Height(x, y); };
  }
  const std::vector<size_t> order =
      ortho::NorthFirstFrameOrder(cam.model, priors, ground, survey.ground_height_m);
  // Reduced frames the tile cache already holds (streaming) are not decoded
  // by the ortho: not prefetched either.
  std::vector<size_t> reduced;
  if (options.ortho.illumination.enabled) {
    for (size_t i : order) {
      if (!options.ortho.tile_cache || options.ortho.tile_cache->FindReduced(i).empty()) reduced.push_back(i);
    }
  }
  ortho::FramePrefetchOptions popt;
  popt.window = static_cast<size_t>(options.ortho.max_cached_frames);
  return std::make_unique<ortho::FramePrefetcher>(std::move(source), order, std::move(reduced), popt);
}

std::string JsonString(const std::string& s) {
  std::string o = "\"";
  for (const char c : s) {
    switch (c) {
      case '"':
        o += "\\\"";
        break;
      case '\\':
        o += "\\\\";
        break;
      case '\n':
        o += "\\n";
        break;
      case '\t':
        o += "\\t";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\u%04x", c);
          o += buf;
        } else {
          o += c;
        }
    }
  }
  return o + "\"";
}

std::string JsonNumber(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

constexpr const char* kStagingPrefix = ".orthofuse-run.";

// Staging folders of runs that were killed (their process is gone); a live
// run's folder, even from another process, is left alone.
void RemoveStaleStaging(const std::string& out_dir) {
  std::error_code ec;
  for (fs::directory_iterator it(out_dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(kStagingPrefix, 0) != 0) continue;
    const long pid = std::strtol(name.c_str() + std::strlen(kStagingPrefix), nullptr, 10);
    if (pid > 0 && (kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM)) continue;  // alive
    std::error_code ec2;
    fs::remove_all(it->path(), ec2);
  }
}

// Staging folder for one run's outputs (see the file comment).
class Staging {
 public:
  explicit Staging(const std::string& out_dir) : out_dir_(out_dir) {
    MakeDirectories(out_dir);
    dir_ = out_dir + "/" + kStagingPrefix + std::to_string(getpid()) + ".tmp";
    RemoveStaleStaging(out_dir);
    std::error_code ec;
    fs::remove_all(dir_, ec);
    MakeDirectories(dir_);
  }
  ~Staging() {
    std::error_code ec;
    fs::remove_all(dir_, ec);  // nothing left after Commit; everything after a failure
  }
  std::string Path(const std::string& name) const { return dir_ + "/" + name; }

  // Moves every output written into the staging folder to out_dir and
  // removes the known outputs this run did not write. Returns the names moved.
  std::vector<std::string> Commit() {
    std::vector<std::string> moved;
    for (const char* name : kOutputs) {
      const std::string src = Path(name), dst = out_dir_ + "/" + name;
      std::error_code ec;
      if (!fs::exists(src, ec)) {
        fs::remove_all(dst, ec);
        continue;
      }
      if (fs::is_directory(src)) {
        const std::string old = Path(std::string(".old.") + name);
        if (fs::exists(dst, ec)) fs::rename(dst, old);
        fs::rename(src, dst);
      } else {
        fs::rename(src, dst);
      }
      moved.push_back(name);
    }
    return moved;
  }

 private:
  std::string out_dir_;
  std::string dir_;
};

}  // namespace

double PriorShiftPx(const Rigid3d& before, const Rigid3d& now, double focal_px, double height_m) {
  const double moved_m = (now.translation - before.translation).norm();
  const double turned_rad = now.rotation.angularDistance(before.rotation);
  if (moved_m == 0 && turned_rad == 0) return 0;
  if (!(height_m > 0) || !(focal_px > 0)) return std::numeric_limits<double>::infinity();
  return moved_m / (height_m / focal_px) + turned_rad * focal_px;
}

namespace {

size_t EntryBytes(const CachedPairMatches& e) {
  size_t bytes = sizeof(PairMatchCache::Key) + sizeof(CachedPairMatches);
  if (e.matches) {
    bytes += sizeof(matching::PairMatches) + e.matches->matches.capacity() * sizeof(matching::FeatureMatch);
  }
  return bytes;
}

}  // namespace

void PairMatchCache::Put(matching::PairMatches m, const Rigid3d& prior_a, const Rigid3d& prior_b) {
  const Key key{m.frame_a, m.frame_b};
  const auto [it, inserted] = pairs_.try_emplace(key);
  CachedPairMatches& e = it->second;
  const bool was_resident = !inserted && e.matches;
  if (!inserted) {
    resident_bytes_ -= EntryBytes(e);
    if (!e.matches) --num_spilled_;
  }
  e.prior_a = prior_a;
  e.prior_b = prior_b;
  e.num_matches = static_cast<uint32_t>(m.matches.size());
  e.matches = std::make_unique<matching::PairMatches>(std::move(m));
  e.spill_offset = e.spill_bytes = 0;
  resident_bytes_ += EntryBytes(e);
  if (!was_resident) resident_keys_.push_back(key);
}

void PairMatchCache::Merge(PairMatchCache&& other) {
  for (auto& [key, e] : other.pairs_) {
    if (!e.matches) throw std::logic_error("PairMatchCache::Merge: a spilled entry");
    Put(std::move(*e.matches), e.prior_a, e.prior_b);
  }
  other.clear();
}

const CachedPairMatches* PairMatchCache::Find(uint32_t a, uint32_t b) const {
  const auto it = pairs_.find({a, b});
  return it == pairs_.end() ? nullptr : &it->second;
}

matching::PairMatches PairMatchCache::Matches(uint32_t a, uint32_t b) const {
  const CachedPairMatches& e = pairs_.at({a, b});
  if (e.matches) return *e.matches;
  if (!reader_) throw std::logic_error("PairMatchCache: a spilled pair and no reader");
  return reader_({a, b}, Place{e.spill_offset, e.spill_bytes});
}

size_t PairMatchCache::SpillBefore(uint32_t frame, const Writer& write) {
  size_t moved = 0;
  std::vector<Key> keep;
  std::sort(resident_keys_.begin(), resident_keys_.end());  // key order: the file's order is the flight's
  size_t i = 0;
  try {
    for (; i < resident_keys_.size(); ++i) {
      const Key& key = resident_keys_[i];
      CachedPairMatches& e = pairs_.at(key);
      if (key.second >= frame) {
        keep.push_back(key);
        continue;
      }
      const Place place = write(*e.matches);
      resident_bytes_ -= EntryBytes(e);
      e.matches.reset();
      e.spill_offset = place.offset;
      e.spill_bytes = place.bytes;
      resident_bytes_ += EntryBytes(e);
      ++num_spilled_;
      ++moved;
    }
  } catch (...) {
    keep.insert(keep.end(), resident_keys_.begin() + static_cast<std::ptrdiff_t>(i), resident_keys_.end());
    resident_keys_ = std::move(keep);
    throw;
  }
  resident_keys_ = std::move(keep);
  return moved;
}

void PairMatchCache::clear() {
  pairs_.clear();
  reader_ = nullptr;
  resident_keys_.clear();
  resident_keys_.shrink_to_fit();
  resident_bytes_ = 0;
  num_spilled_ = 0;
}

size_t PairMatchCache::AllResidentBytes() const {
  size_t bytes = resident_bytes_;
  for (const auto& [key, e] : pairs_) {
    if (!e.matches) {
      bytes += sizeof(matching::PairMatches) + size_t{e.num_matches} * sizeof(matching::FeatureMatch);
    }
  }
  return bytes;
}

const CachedPairMatches* ReusablePair(const Survey& survey, const PairMatchCache& cache, uint32_t a, uint32_t b,
                                      double tolerance_px) {
  const CachedPairMatches* entry = cache.Find(a, b);
  if (!entry) return nullptr;
  const CameraModel& cam = survey.flight.cam.model;
  const double focal_px = 0.5 * (cam.fx + cam.fy);
  auto within = [&](uint32_t frame, const Rigid3d& then) {
    const Rigid3d& now = survey.camera_priors.at(frame).world_from_x;
    const Eigen::Vector3d& c = now.translation;
    double ground = survey.terrain.empty() ? std::numeric_limits<double>::quiet_NaN()
                                           : survey.terrain.Height(c.x(), c.y());
    if (!std::isfinite(ground)) ground = survey.ground_height_m;
    return PriorShiftPx(then, now, focal_px, c.z() - ground) <= tolerance_px;
  };
  if (!within(a, entry->prior_a) || !within(b, entry->prior_b)) return nullptr;
  return entry;
}

std::mutex& PhotoLoaderMutex() {
  static std::mutex m;
  return m;
}

SurveyLoader& PhotoLoader() {
  static SurveyLoader loader;
  return loader;
}

void SetPhotoSurveyLoader(SurveyLoader loader) {
  const std::lock_guard<std::mutex> lock(PhotoLoaderMutex());
  PhotoLoader() = std::move(loader);
}

const char* TerrainSourceName(TerrainSource source) {
  switch (source) {
    case TerrainSource::kRadar:
      return "radar";
    case TerrainSource::kPlane:
      return "plane";
    case TerrainSource::kNone:
      return "none";
  }
  return "none";
}

feature::ExtractorOptions PipelineOptions::DefaultFallbackFeatures() {
  feature::ExtractorOptions f;
  f.kind = feature::FeatureKind::kSift;
  f.max_features = 4000;
  return f;
}

std::string PipelineOptions::Validate() const {
  if (threads < 0) return "threads must be >= 0 (0 = all cores)";
  if (!(feature_fallback_below_registered >= 0 && feature_fallback_below_registered <= 1))
    return "feature_fallback_below_registered must be in [0, 1]";
  if (!(plane_agl_m > 0) || !std::isfinite(plane_agl_m))
    return "plane_agl_m must be a positive number of metres";
  if (min_sfm_terrain_points < 1) return "min_sfm_terrain_points must be >= 1";
  const std::pair<const char*, std::string> subs[] = {
      {"fusion", fusion.Validate()},     {"terrain", terrain.Validate()},
      {"features", features.Validate()}, {"pairs", pairs.Validate()},
      {"matching", matching.Validate()}, {"gnss_priors", gnss_priors.Validate()},
      {"sfm", sfm.Validate()},           {"terrain_fusion", terrain_fusion.Validate()},
      {"ortho", ortho.Validate()},       {"fallback_features", fallback_features.Validate()},
  };
  for (const auto& [name, e] : subs) {
    if (!e.empty()) return std::string(name) + ": " + e;
  }
  return "";
}

std::string PipelineReport::ToJson() const {
  std::ostringstream j;
  j << "{\n";
  j << "  \"input\": " << JsonString(input) << ",\n";
  j << "  \"kind\": " << JsonString(kind) << ",\n";
  j << "  \"output_dir\": " << JsonString(output_dir) << ",\n";
  j << "  \"stages\": [\n";
  for (size_t i = 0; i < stages.size(); ++i) {
    const StageReport& s = stages[i];
    j << "    {\"name\": " << JsonString(s.name) << ", \"wall_s\": " << JsonNumber(s.wall_s)
      << ", \"cpu_s\": " << JsonNumber(s.cpu_s) << ", \"summary\": " << JsonString(s.summary) << "}"
      << (i + 1 < stages.size() ? "," : "") << "\n";
  }
  j << "  ],\n";
  j << "  \"total_wall_s\": " << JsonNumber(total_wall_s) << ",\n";
  j << "  \"total_cpu_s\": " << JsonNumber(total_cpu_s) << ",\n";
  j << "  \"frames\": " << num_frames << ",\n";
  j << "  \"registered_frames\": " << num_registered << ",\n";
  j << "  \"features\": " << num_features << ",\n";
  j << "  \"pairs\": " << num_pairs << ",\n";
  j << "  \"verified_pairs\": " << num_verified_pairs << ",\n";
  j << "  \"pairs_reused\": " << num_pairs_reused << ",\n";
  j << "  \"matches\": " << num_matches << ",\n";
  j << "  \"points3D\": " << num_points3D << ",\n";
  j << "  \"mean_track_length\": " << JsonNumber(mean_track_length) << ",\n";
  j << "  \"reprojection_rmse_px\": " << JsonNumber(reprojection_rmse_px) << ",\n";
  j << "  \"gnss_residual_rms_m\": " << JsonNumber(gnss_residual_rms_m) << ",\n";
  j << "  \"attitude_residual_rms_deg\": " << JsonNumber(attitude_residual_rms_deg) << ",\n";
  j << "  \"prior_position_change_rms_m\": " << JsonNumber(prior_position_change_rms_m) << ",\n";
  j << "  \"self_calibrated\": " << (self_calibrated ? "true" : "false") << ",\n";
  j << "  \"terrain_source\": " << JsonString(terrain_source) << ",\n";
  j << "  \"ortho_terrain\": " << JsonString(ortho_terrain) << ",\n";
  j << "  \"terrain_fusion\": {\"points_kept\": " << terrain_points_kept
    << ", \"offset_m\": " << JsonNumber(terrain_offset_m)
    << ", \"residual_rms_before_m\": " << JsonNumber(terrain_residual_before_m)
    << ", \"residual_rms_after_m\": " << JsonNumber(terrain_residual_after_m) << "},\n";
  j << "  \"gnss_used\": " << gnss_used << ",\n";
  j << "  \"gnss_rejected\": " << gnss_rejected << ",\n";
  j << "  \"ortho\": {\"epsg\": " << ortho_epsg << ", \"gsd_m\": " << JsonNumber(ortho_gsd_m)
    << ", \"width\": " << ortho_width << ", \"height\": " << ortho_height
    << ", \"coverage\": " << JsonNumber(ortho_coverage) << "},\n";
  j << "  \"warnings\": [";
  for (size_t i = 0; i < warnings.size(); ++i) j << (i ? ", " : "") << JsonString(warnings[i]);
  j << "],\n";
  j << "  \"outputs\": [";
  for (size_t i = 0; i < outputs.size(); ++i) j << (i ? ", " : "") << JsonString(outputs[i]);
  j << "]\n}\n";
  return j.str();
}

std::string PipelineReport::Summary() const {
  std::ostringstream s;
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "%s %s: %zu frames, %zu registered, %zu points (track %.2f), reprojection %.3f px, "
                "GNSS residual %.3f m\n",
                kind.c_str(), input.c_str(), num_frames, num_registered, num_points3D, mean_track_length,
                reprojection_rmse_px, gnss_residual_rms_m);
  s << buf;
  if (ortho_width > 0) {
    std::snprintf(buf, sizeof(buf), "ortho: %d x %d px at %.4f m, EPSG:%d, %.1f %% of the grid covered\n",
                  ortho_width, ortho_height, ortho_gsd_m, ortho_epsg, 100.0 * ortho_coverage);
    s << buf;
  }
  s << "time:";
  for (const StageReport& st : stages) {
    std::snprintf(buf, sizeof(buf), " %s %.2f", st.name.c_str(), st.wall_s);
    s << buf;
  }
  std::snprintf(buf, sizeof(buf), "; total %.2f s wall, %.2f s CPU\n", total_wall_s, total_cpu_s);
  s << buf;
  for (const std::string& w : warnings) s << "warning: " << w << "\n";
  return s.str();
}

ProgressFn PlainProgressPrinter(std::FILE* out) {
  return [out](const Progress& p) {
    if (p.fraction <= 0.0) return;  // one line per stage, when it ends
    std::fprintf(out, "[%d/%d] %-8s %6.2f s  %s\n", p.stage_index + 1, p.num_stages, p.stage.c_str(),
                 p.elapsed_s, p.message.c_str());
    std::fflush(out);
  };
}

Survey LoadFlightSurvey(const std::string& flight_dir, const PipelineOptions& options,
                        PipelineReport* report) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("PipelineOptions: " + e);
  const ThreadScope threads(options.threads);
  if (report) {
    report->input = flight_dir;
    report->kind = "flight";
  }

  Stage read("read", options, report);
  FlightReadOptions read_options;
  read_options.check_frames = true;
  Flight flight = ReadFlight(flight_dir, read_options);
  read.End(std::to_string(flight.cam.frames.size()) + " frames " + std::to_string(flight.cam.model.width) +
           "x" + std::to_string(flight.cam.model.height) + (flight.radar ? ", radar" : ", no radar"));
  return FlightSurvey(std::move(flight), options, report);
}

Survey FlightSurvey(Flight flight, const PipelineOptions& options, PipelineReport* report,
                    const RadarTerrainFn& radar_terrain, const FuseFn& fuse_fn) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("PipelineOptions: " + e);
  const ThreadScope threads(options.threads);
  Survey survey;
  survey.kind = "flight";
  if (report) {
    if (report->input.empty()) report->input = flight.root;
    report->kind = "flight";
  }
  survey.flight = std::move(flight);
  survey.frame = LocalFrame(survey.flight.Origin());
  for (const std::string& w : survey.flight.warnings) survey.warnings.push_back(w);

  Stage fuse("fuse", options, report);
  fusion::FusionReport fusion_report;
  fusion::FusedTrajectory trajectory;
  FusedPoses fused;
  if (fuse_fn) {
    fused = fuse_fn(survey.flight, survey.frame, &fusion_report);
    survey.camera_priors = std::move(fused.camera_priors);
  } else {
    trajectory = fusion::FuseFlight(survey.flight, survey.frame, options.fusion, &fusion_report);
    survey.camera_priors = fusion::CameraPriors(survey.flight, trajectory);
  }
  for (const std::string& w : fusion_report.warnings) survey.warnings.push_back("fusion: " + w);
  if (report) {
    report->gnss_used = fusion_report.gnss_used;
    report->gnss_rejected = fusion_report.gnss_rejected;
  }
  fuse.End(fusion_report.Summary());

  Stage ter("terrain", options, report);
  std::string what;
  if (survey.flight.radar) {
    const terrain::BodyPoseAt pose = fuse_fn ? fused.body_pose : [&](int64_t t_ns) -> std::optional<Rigid3d> {
      if (!trajectory.Covers(t_ns)) return std::nullopt;
      return trajectory.WorldFromBody(t_ns);
    };
    std::string summary;
    if (radar_terrain) {
      survey.terrain = radar_terrain(*survey.flight.radar, pose, fuse_fn ? fused.end_t_ns : trajectory.end_t_ns(), &summary);
    } else {
      terrain::RadarTerrainReport terrain_report;
      survey.terrain = terrain::BuildRadarTerrain(*survey.flight.radar, pose, options.terrain, &terrain_report);
      summary = terrain_report.Summary();
    }
    if (!survey.terrain.empty() && survey.terrain.NumValidCells() > 0) {
      survey.terrain_source = TerrainSource::kRadar;
      survey.ground_height_m = 0.5 * (survey.terrain.min_height_m() + survey.terrain.max_height_m());
      what = "radar DTM: " + summary;
    } else {
      survey.terrain = {};
      survey.warnings.push_back("terrain: no radar return survived gating and filtering (" + summary +
                                "); a plane is used instead");
    }
  }
  if (survey.terrain_source != TerrainSource::kRadar) {
    std::vector<double> z;
    for (const fusion::PoseWithCovariance& c : survey.camera_priors)
      z.push_back(c.world_from_x.translation.z());
    survey.ground_height_m = Median(z) - options.plane_agl_m;
    survey.terrain = PlaneUnderCameras(survey.camera_priors, survey.ground_height_m);
    survey.terrain_source = survey.terrain.empty() ? TerrainSource::kNone : TerrainSource::kPlane;
    what = "plane at z = " + Fmt("%.2f", survey.ground_height_m) + " m (" + Fmt("%.1f", options.plane_agl_m) +
           " m below the median camera height)";
    if (!survey.flight.radar) survey.warnings.push_back("no radar0: the terrain is a " + what);
  }
  ter.End(what);
  return survey;
}

namespace {

// ExtractAndMatch, taking the precomputed features from *consumable (the
// survey's own, moved) when it is given. from_frames: extract every frame
// and match every pair now, ignoring the survey's precomputed features and
// matched pairs (the feature fallback of a streamed survey: those were made
// with the first descriptor).
Observations ExtractAndMatchImpl(const Survey& survey, std::vector<feature::FeatureSet>* consumable,
                                 const PipelineOptions& options, PipelineReport* report, bool from_frames = false) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("PipelineOptions: " + e);
  const ThreadScope threads(options.threads);
  const Flight& flight = survey.flight;
  if (survey.camera_priors.size() != flight.cam.frames.size()) {
    throw OptionsError("Survey: " + std::to_string(survey.camera_priors.size()) + " camera priors for " +
                       std::to_string(flight.cam.frames.size()) + " frames");
  }
  Observations obs;

  feature::ExtractorOptions eopt = options.features;
  if (survey.extraction_width_px > 0) {
    eopt.orb.max_working_width_px = survey.extraction_width_px;
    eopt.sift.max_working_width_px = survey.extraction_width_px;
  }
  Stage extract("extract", options, report,
                std::to_string(flight.cam.frames.size()) + " frames, " + feature::FeatureKindName(eopt.kind));
  feature::ExtractionStats es;
  const bool precomputed = !from_frames && !survey.precomputed_features.empty();
  if (precomputed) {
    if (survey.precomputed_features.size() != flight.cam.frames.size()) {
      throw OptionsError("Survey: " + std::to_string(survey.precomputed_features.size()) +
                         " precomputed feature sets for " + std::to_string(flight.cam.frames.size()) +
                         " frames");
    }
    if (consumable) {
      obs.features = std::move(*consumable);
    } else {
      obs.features = survey.precomputed_features;
    }
    es.num_frames = obs.features.size();
    for (const feature::FeatureSet& f : obs.features) es.num_features += f.size();
  } else {
    obs.features = feature::ExtractFlightFeatures(flight, eopt, &es);
  }
  if (report) report->num_features = es.num_features;
  extract.End(std::to_string(es.num_features) + " " + feature::FeatureKindName(eopt.kind) + " features in " +
              std::to_string(es.num_frames) + " frames" +
              (precomputed ? " (precomputed)" : ""));

  Stage match("match", options, report);
  const std::vector<matching::CameraPrior> priors = MatchingPriors(survey);
  const matching::Ground ground{survey.terrain.empty() ? nullptr : &survey.terrain, survey.ground_height_m};
  const std::vector<matching::ImagePair> pairs =
      matching::SelectPairs(priors, flight.cam.model, ground, options.pairs);
  matching::MatchFlightOptions mopt = options.matching;
  mopt.seed = options.seed;
  matching::MatchFlightStats ms;
  // Pairs a provisional pass matched with (nearly) these priors are taken
  // from it; the rest are matched now, and the two merged in `pairs` order.
  std::vector<const CachedPairMatches*> reused(pairs.size(), nullptr);
  std::vector<matching::ImagePair> todo;
  const bool reuse = survey.matched_pairs && !from_frames;
  for (size_t i = 0; i < pairs.size(); ++i) {
    if (reuse) {
      reused[i] = ReusablePair(survey, *survey.matched_pairs, pairs[i].a, pairs[i].b,
                               survey.match_reuse_tolerance_px);
    }
    if (!reused[i]) todo.push_back(pairs[i]);
  }
  std::vector<matching::PairMatches> fresh =
      matching::MatchFlight(obs.features, priors, flight.cam.model, ground, todo, mopt, &ms);
  const size_t num_reused = pairs.size() - todo.size();
  if (num_reused == 0) {
    obs.matches = std::move(fresh);
  } else {
    obs.matches.reserve(pairs.size());
    size_t next = 0;
    for (size_t i = 0; i < pairs.size(); ++i) {
      if (reused[i]) {
        // Resident: a copy; spilled: read back (the same bytes).
        obs.matches.push_back(survey.matched_pairs->Matches(pairs[i].a, pairs[i].b));
        ++ms.num_pairs;
        if (obs.matches.back().verified) {
          ++ms.num_verified;
          ms.num_inliers += obs.matches.back().matches.size();
        }
      } else {
        obs.matches.push_back(std::move(fresh.at(next++)));
      }
    }
  }
  if (report) {
    report->num_pairs = ms.num_pairs;
    report->num_verified_pairs = ms.num_verified;
    report->num_matches = ms.num_inliers;
    report->num_pairs_reused = num_reused;
  }
  std::string summary = std::to_string(pairs.size()) + " pairs, " + std::to_string(ms.num_verified) +
                        " verified, " + std::to_string(ms.num_inliers) + " matches";
  if (reuse) summary += ", " + std::to_string(num_reused) + " reused from the stream";
  match.End(summary);
  return obs;
}

}  // namespace

Observations ExtractAndMatch(const Survey& survey, const PipelineOptions& options, PipelineReport* report) {
  return ExtractAndMatchImpl(survey, nullptr, options, report);
}

SparseModel Reconstruct(const Survey& survey, Observations&& observations, const PipelineOptions& options,
                        PipelineReport* report) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("PipelineOptions: " + e);
  const ThreadScope threads(options.threads);
  Stage stage("sfm", options, report);
  SparseModel model;
  const std::vector<sfm::ImagePrior> priors =
      sfm::MakeImagePriors(survey.flight, survey.frame, survey.camera_priors, options.gnss_priors);
  model.reconstruction = sfm::MakeReconstruction(survey.flight, observations.features, priors);
  observations.features.clear();
  observations.features.shrink_to_fit();

  sfm::IncrementalMapperOptions mopt = options.sfm;
  mopt.seed = options.seed;
  mopt.num_threads = options.threads > 0 ? options.threads : std::max(1, omp_get_max_threads());
  if (survey.self_calibrate) {
    mopt.global_ba.self_calibration.focal_length = true;
    mopt.global_ba.self_calibration.principal_point = true;
    mopt.global_ba.self_calibration.distortion = true;
  }
  sfm::TerrainHeightFn terrain_fn;
  if (survey.terrain_source == TerrainSource::kRadar && survey.terrain.NumValidCells() > 0) {
    const terrain::Terrain* t = &survey.terrain;
    terrain_fn = [t](double x, double y) { return t->Height(x, y); };
  }
  sfm::IncrementalMapper mapper(mopt, terrain_fn);
  std::vector<bool> held;
  if (!survey.known_world_from_cam.empty() && survey.hold_fixed_recent_frames > 0) {
    held = FramesToHoldFixed(survey.flight.cam.frames.size(), survey.known_world_from_cam, observations.matches,
                             survey.hold_fixed_recent_frames, options.pairs.sequential_window);
  }
  model.summary = survey.known_world_from_cam.empty()
                      ? mapper.Run(observations.matches, &model.reconstruction)
                      : mapper.RunWarmStarted(observations.matches, survey.known_world_from_cam,
                                              &model.reconstruction, held);
  observations.matches.clear();
  observations.matches.shrink_to_fit();
#ifdef __GLIBC__
  // The global BA's Ceres problem (residual blocks, Jacobian, Schur
  // structures) is freed by now, but glibc keeps the pages: 822 MB resident
  // for 353 MB in use after the mapper on 1000 frames (docs/scaling.md).
  // Returning them before the ortho lowered paper_bench's peak on that
  // flight from 1215 to 856 MB (--malloc-trim 1); results are unchanged.
  malloc_trim(0);
#endif

  const sfm::MapperSummary& s = model.summary;
  if (report) {
    report->num_frames = s.num_images;
    report->num_registered = s.num_registered;
    report->num_held_fixed = s.num_held_fixed;
    report->num_points3D = s.num_points3D;
    report->mean_track_length = s.mean_track_length;
    report->reprojection_rmse_px = s.reprojection_rmse_px;
    report->gnss_residual_rms_m = s.gnss_residual_rms_m;
    report->attitude_residual_rms_deg = s.attitude_residual_rms_deg;
    report->self_calibrated = s.self_calibrated;
    double sq = 0;
    size_t n = 0;
    for (const sfm::Image& im : model.reconstruction.images()) {
      if (!im.registered || im.image_id >= survey.camera_priors.size()) continue;
      sq +=
          (im.ProjectionCenter() - survey.camera_priors[im.image_id].world_from_x.translation).squaredNorm();
      ++n;
    }
    report->prior_position_change_rms_m = n ? std::sqrt(sq / n) : 0.0;
    if (s.num_registered < s.num_images) {
      report->warnings.push_back("sfm: " + std::to_string(s.num_images - s.num_registered) +
                                 " frames not registered (their prior poses are used)");
    }
    if (survey.self_calibrate && !s.self_calibrated) {
      report->warnings.push_back("sfm: self-calibration skipped: " + s.self_calibration_note);
    }
  }
  char buf[256];
  std::snprintf(buf, sizeof(buf), "registered %zu / %zu frames, %zu points, track %.2f, reprojection %.3f px",
                s.num_registered, s.num_images, s.num_points3D, s.mean_track_length, s.reprojection_rmse_px);
  std::string summary = buf;
  if (!survey.known_world_from_cam.empty())
    summary += ", " + std::to_string(s.num_warm_started) + " warm-started";
  if (s.num_held_fixed > 0) summary += ", " + std::to_string(s.num_held_fixed) + " held fixed";
  stage.End(summary);
  return model;
}

std::vector<bool> FramesToHoldFixed(size_t num_frames, const std::vector<std::optional<Rigid3d>>& known,
                                    const std::vector<matching::PairMatches>& matches, int recent,
                                    int sequential_window) {
  std::vector<bool> held(num_frames, false);
  if (recent <= 0) return held;
  const auto first_of = [&](size_t latest) { return num_frames > latest ? num_frames - latest : 0; };
  const size_t first_recent = first_of(static_cast<size_t>(recent));
  const size_t first_young = first_of(static_cast<size_t>(recent) * kHoldFixedMaxFreeFactor);
  // Per frame, from its verified pairs: one beyond the sequential window,
  // one with a latest frame.
  std::vector<bool> crossed(num_frames, false), tied_to_latest(num_frames, false);
  for (const matching::PairMatches& m : matches) {
    if (!m.verified || m.frame_a >= num_frames || m.frame_b >= num_frames) continue;
    const uint32_t lo = std::min(m.frame_a, m.frame_b), hi = std::max(m.frame_a, m.frame_b);
    if (hi - lo > static_cast<uint32_t>(std::max(sequential_window, 0))) crossed[lo] = crossed[hi] = true;
    if (hi >= first_recent) tied_to_latest[lo] = true;
  }
  for (size_t i = 0; i < first_recent && i < known.size(); ++i)
    held[i] = known[i].has_value() && !tied_to_latest[i] && (crossed[i] || i < first_young);
  return held;
}

std::vector<Rigid3d> FramePoses(const Survey& survey, const sfm::Reconstruction& rec) {
  std::vector<Rigid3d> poses(survey.flight.cam.frames.size());
  for (size_t i = 0; i < poses.size(); ++i) {
    if (i < rec.NumImages() && rec.image(static_cast<sfm::image_t>(i)).registered) {
      poses[i] = rec.image(static_cast<sfm::image_t>(i)).world_from_cam();
    } else if (i < survey.camera_priors.size()) {
      poses[i] = survey.camera_priors[i].world_from_x;
    } else {
      poses[i].translation.setConstant(std::nan(""));
    }
  }
  return poses;
}

terrain::Terrain OrthoDtm(const Survey& survey, const sfm::Reconstruction& rec,
                          const PipelineOptions& options, PipelineReport* report) {
  PipelineReport scratch;
  PipelineReport& r = report ? *report : scratch;
  std::vector<Eigen::Vector3d> points;
  points.reserve(rec.NumPoints3D());
  for (const sfm::point3D_t id : rec.Point3DIds()) points.push_back(rec.point3D(id).xyz);
  terrain::Terrain dtm;
  if (survey.terrain_from_sfm || survey.terrain.empty() || survey.terrain_source == TerrainSource::kPlane) {
    const std::vector<Eigen::Vector3d> inliers = RobustHeightInliers(points, 6.0, 3.0);
    if (inliers.size() >= static_cast<size_t>(options.min_sfm_terrain_points)) {
      terrain::GridOptions grid;
      grid.cell_m = 1.0;
      grid.ground_percentile = 30.0;
      grid.max_fill_distance_m = 60.0;  // sparse points: fill out to the footprint edges
      grid.margin_m = 30.0;
      terrain::GridReport gr;
      dtm = terrain::Terrain::FromPoints(inliers, grid, &gr);
      r.ortho_terrain = "SfM points gridded (" + std::to_string(gr.points_used) + " of " +
                        std::to_string(points.size()) + " points, " + std::to_string(gr.cells_measured) +
                        " cells measured)";
    }
    if (dtm.empty() || dtm.NumValidCells() == 0) {
      if (survey.terrain.empty())
        throw std::runtime_error("no terrain for the ortho: no SfM points and no plane");
      dtm = survey.terrain;
      r.ortho_terrain = std::string(TerrainSourceName(survey.terrain_source)) +
                        " (too few SfM points: " + std::to_string(points.size()) + ")";
      r.warnings.push_back("dtm: " + r.ortho_terrain);
    }
  } else {
    ortho::TerrainFusionReport fr;
    dtm = ortho::FuseTerrainWithPoints(survey.terrain, points, options.terrain_fusion, &fr);
    char buf[256];
    std::snprintf(buf, sizeof(buf),
                  "%s fused with %zu of %zu SfM points (offset %.3f m, residual rms %.3f -> %.3f m)",
                  TerrainSourceName(survey.terrain_source), fr.points_kept, fr.points_in, fr.global_offset_m,
                  fr.rms_residual_before_m, fr.rms_residual_after_m);
    r.ortho_terrain = buf;
    r.terrain_points_kept = fr.points_kept;
    r.terrain_offset_m = fr.global_offset_m;
    r.terrain_residual_before_m = fr.rms_residual_before_m;
    r.terrain_residual_after_m = fr.rms_residual_after_m;
  }
  return dtm;
}

ProvisionalPass RunProvisionalPass(const Survey& survey, const PipelineOptions& options,
                                   const PairMatchCache& cache, PipelineReport* report, bool reconstruct,
                                   const FeatureLoader& load_features) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("PipelineOptions: " + e);
  const ThreadScope threads(options.threads);
  const Flight& flight = survey.flight;
  if (survey.camera_priors.size() != flight.cam.frames.size() ||
      (!load_features && survey.precomputed_features.size() != flight.cam.frames.size())) {
    throw OptionsError("RunProvisionalPass: the survey needs one prior and one feature set per frame");
  }
  ProvisionalPass pass;

  // Matching: only the selected pairs no earlier pass matched.
  Stage match("match", options, report);
  const std::vector<matching::CameraPrior> priors = MatchingPriors(survey);
  const matching::Ground ground{survey.terrain.empty() ? nullptr : &survey.terrain, survey.ground_height_m};
  const std::vector<matching::ImagePair> pairs =
      matching::SelectPairs(priors, flight.cam.model, ground, options.pairs);
  std::vector<matching::ImagePair> todo;
  for (const matching::ImagePair& p : pairs) {
    if (!ReusablePair(survey, cache, p.a, p.b, survey.match_reuse_tolerance_px)) todo.push_back(p);
  }
  matching::MatchFlightOptions mopt = options.matching;
  mopt.seed = options.seed;
  matching::MatchFlightStats ms;
  // With a loader: the features of the frames of `todo` only (MatchFlight
  // reads no other frame's).
  std::vector<feature::FeatureSet> loaded;
  std::vector<bool> is_loaded;
  if (load_features) {
    loaded.resize(flight.cam.frames.size());
    is_loaded.assign(loaded.size(), false);
    for (const matching::ImagePair& p : todo) is_loaded[p.a] = is_loaded[p.b] = true;
    std::vector<uint32_t> frames;
    for (uint32_t i = 0; i < is_loaded.size(); ++i) {
      if (is_loaded[i]) frames.push_back(i);
    }
    load_features(frames, &loaded);
  }
  const std::vector<feature::FeatureSet>& features = load_features ? loaded : survey.precomputed_features;
  std::vector<matching::PairMatches> fresh =
      matching::MatchFlight(features, priors, flight.cam.model, ground, todo, mopt, &ms);
  for (matching::PairMatches& m : fresh) {
    const Rigid3d& prior_a = priors.at(m.frame_a).world_from_cam;
    const Rigid3d& prior_b = priors.at(m.frame_b).world_from_cam;
    pass.new_pairs.Put(std::move(m), prior_a, prior_b);
  }
  pass.pairs_matched = todo.size();
  pass.pairs_reused = pairs.size() - todo.size();
  match.End(std::to_string(pairs.size()) + " pairs, " + std::to_string(todo.size()) + " matched now");
  if (!reconstruct) return pass;  // matching only: no poses, no DTM
  Observations obs;
  if (load_features) {
    std::vector<uint32_t> rest;
    for (uint32_t i = 0; i < is_loaded.size(); ++i) {
      if (!is_loaded[i]) rest.push_back(i);
    }
    load_features(rest, &loaded);
    obs.features = std::move(loaded);
  } else {
    obs.features = survey.precomputed_features;
  }
  obs.matches.reserve(pairs.size());
  for (const matching::ImagePair& p : pairs) {
    const CachedPairMatches* fresh_entry = pass.new_pairs.Find(p.a, p.b);
    obs.matches.push_back(fresh_entry ? *fresh_entry->matches : cache.Matches(p.a, p.b));  // (spilled: read back)
  }

  SparseModel model = Reconstruct(survey, std::move(obs), options, report);
  pass.sfm = model.summary;
  pass.world_from_cam = FramePoses(survey, model.reconstruction);
  pass.registered.assign(flight.cam.frames.size(), false);
  for (size_t i = 0; i < pass.registered.size() && i < model.reconstruction.NumImages(); ++i)
    pass.registered[i] = model.reconstruction.image(static_cast<sfm::image_t>(i)).registered;

  Stage dtm_stage("dtm", options, report);
  PipelineReport dtm_report;
  pass.dtm = OrthoDtm(survey, model.reconstruction, options, &dtm_report);
  dtm_stage.End(dtm_report.ortho_terrain);
  return pass;
}

namespace {

// RunSurvey; consumable: the survey's own precomputed features, moved into
// the matching (RunSurvey(Survey&&)), else null.
PipelineReport RunSurveyImpl(const Survey& survey, std::vector<feature::FeatureSet>* consumable,
                             const std::string& out_dir, const PipelineOptions& options, PipelineReport report) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("PipelineOptions: " + e);
  if (out_dir.empty()) throw OptionsError("RunSurvey: out_dir is empty");
  const ThreadScope threads(options.threads);
  const double cpu0 = ProcessCpuSeconds();
  const double wall_before = TotalWall(report);
  double cpu_before = 0;
  for (const StageReport& s : report.stages) cpu_before += s.cpu_s;
  Timer timer;
  report.kind = survey.kind;
  report.output_dir = out_dir;
  report.num_frames = survey.flight.cam.frames.size();
  report.terrain_source = TerrainSourceName(survey.terrain_source);
  for (const std::string& w : survey.warnings) {
    if (std::find(report.warnings.begin(), report.warnings.end(), w) == report.warnings.end()) {
      report.warnings.push_back(w);
    }
  }
  if (survey.flight.cam.frames.empty()) throw InputError(survey.flight.root, 0, "the survey has no frames");

  Staging staging(out_dir);

  const PipelineReport before_sfm = report;
  // (Read before the features may be moved out of the survey.)
  const bool precomputed = !survey.precomputed_features.empty();
  Observations obs = ExtractAndMatchImpl(survey, consumable, options, &report);
  // Decodes the ortho's first frames during the SfM (stopped and joined when
  // it goes out of scope, also on an exception).
  std::unique_ptr<ortho::FramePrefetcher> prefetch = StartFramePrefetch(survey, options);
  // Meanwhile the SfM stage leaves that thread a core: its OpenMP loops
  // (point refinement between the BAs) on two threads waited at their
  // barriers for a worker sharing its core with the decodes (road84: SfM
  // 1.57 s against 1.20 s without a prefetch; on one thread 1.25 s). The
  // results do not depend on the thread count.
  PipelineOptions sfm_options = options;
  if (prefetch) sfm_options.threads = std::max(1, omp_get_max_threads() - 1);
  SparseModel model = Reconstruct(survey, std::move(obs), sfm_options, &report);
  const size_t num_images = model.summary.num_images;
  if (options.feature_fallback_below_registered > 0 &&
      options.fallback_features.kind != options.features.kind && num_images > 0 &&
      static_cast<double>(model.summary.num_registered) <
          options.feature_fallback_below_registered * static_cast<double>(num_images)) {
    // One retry with the fallback descriptor. Its report starts from the
    // state before the first attempt plus the first attempt's stage times
    // (that time was spent), so counts and warnings are those of the model
    // kept.
    PipelineOptions retry = options;
    retry.features = options.fallback_features;
    PipelineOptions retry_sfm = retry;
    retry_sfm.threads = sfm_options.threads;
    const std::string first = std::string(feature::FeatureKindName(options.features.kind)) + " " +
                              std::to_string(options.features.max_features);
    const std::string second = std::string(feature::FeatureKindName(retry.features.kind)) + " " +
                               std::to_string(retry.features.max_features);
    const std::string attempt =
        "features: " + first + " registered " + std::to_string(model.summary.num_registered) + " / " +
        std::to_string(num_images) + " frames; extraction, matching and SfM redone with " + second;
    PipelineReport retry_report = before_sfm;
    retry_report.stages = report.stages;
    // A streamed survey's features and pairs came with the first
    // descriptor: the retry extracts and matches from the frames.
    Observations obs2 = ExtractAndMatchImpl(survey, nullptr, retry, &retry_report, /*from_frames=*/precomputed);
    SparseModel model2 = Reconstruct(survey, std::move(obs2), retry_sfm, &retry_report);
    if (model2.summary.num_registered > model.summary.num_registered) {
      retry_report.warnings.insert(
          retry_report.warnings.begin() + static_cast<long>(before_sfm.warnings.size()),
          attempt + ": kept (" + std::to_string(model2.summary.num_registered) + " / " +
              std::to_string(num_images) + ")");
      report = std::move(retry_report);
      model = std::move(model2);
    } else {
      for (size_t i = report.stages.size(); i < retry_report.stages.size(); ++i)
        report.stages.push_back(retry_report.stages[i]);
      report.warnings.push_back(attempt + ": not kept (" + std::to_string(model2.summary.num_registered) +
                                " / " + std::to_string(num_images) + ")");
    }
  }
  const sfm::Reconstruction& rec = model.reconstruction;

  // DTM under the ortho.
  Stage dtm_stage("dtm", options, &report);
  const terrain::Terrain dtm = OrthoDtm(survey, rec, options, &report);
  terrain::WriteDtmGeoTiff(staging.Path("dtm.tif"), dtm, survey.frame);
  dtm_stage.End(report.ortho_terrain);

  // Ortho.
  if (options.write_ortho) {
    Stage ortho_stage("ortho", options, &report);
    const std::vector<Rigid3d> poses = FramePoses(survey, rec);
    const CameraModel& camera = rec.NumCameras() > 0 ? rec.cameras().front().model : survey.flight.cam.model;
    ortho::OrthoOptions oopt = options.ortho;
    if (options.threads > 0) oopt.threads = options.threads;
    const ortho::FrameSource frames =
        prefetch
            ? prefetch->source()
            : ortho::WithDecodedFrames(ortho::FramesFromFlight(survey.flight.cam), survey.decoded_frames);
    const ortho::OrthoReport orep =
        ortho::BuildOrthophoto(frames, camera, poses, dtm, survey.frame, oopt, staging.Path("ortho.tif"));
    ortho::FramePrefetchStats pstats;
    if (prefetch) {
      prefetch->Stop();
      pstats = prefetch->stats();
    }
    report.ortho_gsd_m = orep.gsd_m;
    report.ortho_epsg = orep.geo.epsg;
    report.ortho_width = orep.width;
    report.ortho_height = orep.height;
    report.ortho_coverage = orep.coverage;
    report.ortho_tiles_reused = orep.tiles_reused;
    report.ortho_tiles_rendered = orep.tiles_rendered;
    std::string summary = StrPrintf("%d x %d px at %.4f m, EPSG:%d, %zu frames used", orep.width, orep.height,
                                    orep.gsd_m, orep.geo.epsg, orep.frames_used);
    // Where the stage's time went (OrthoReport: the tiles include the
    // compression, which runs in the rendering's loop).
    summary += StrPrintf("; wall s: geometry %.2f, illumination %.2f, tiles %.2f, write %.2f",
                         orep.geometry_s, orep.illumination_s, orep.tiles_s, orep.write_s);
    // Full-resolution frame loads of the render (a frame loaded again after
    // its eviction counts again) and what the cache simulation predicted.
    summary += StrPrintf("; frame loads %zu (simulated %zu, bands of %d, cache %zu frames)", orep.frame_loads,
                         orep.frame_loads_simulated, orep.band_group, orep.cache_frames);
    if (oopt.tile_cache) {
      // Why cached tiles were not reused (OrthoReport::cache_miss_*).
      summary += StrPrintf(
          "; tile cache: %zu reused, %zu rendered (not cached %zu, options %zu, frames %zu, pose %zu, "
          "gain %zu, terrain %zu)",
          orep.tiles_reused, orep.tiles_rendered, orep.cache_miss_absent, orep.cache_miss_options,
          orep.cache_miss_frames, orep.cache_miss_pose, orep.cache_miss_gain, orep.cache_miss_terrain);
    }
    if (prefetch) {
      // Decodes that the prefetch thread did (mostly during the sfm stage).
      summary += StrPrintf("; prefetched %zu of %zu full and %zu of %zu reduced decodes (%.2f CPU-s)",
                           pstats.full_handed, pstats.full_handed + pstats.full_self, pstats.reduced_handed,
                           pstats.reduced_handed + pstats.reduced_self, pstats.thread_cpu_s);
    }
    if (survey.decoded_frames) {
      std::lock_guard<std::mutex> lock(survey.decoded_frames->mu);
      summary += StrPrintf("; %zu full and %zu reduced frames decoded during the stream",
                           survey.decoded_frames->full_taken, survey.decoded_frames->reduced_taken);
    }
    ortho_stage.End(summary);
  }

  // Trajectories, model, points, report.
  Stage out_stage("report", options, &report);
  sfm::WriteTumTrajectory(rec, survey.frame, staging.Path("trajectory.txt"));
  fusion::WriteCameraPriors(survey.flight, survey.frame, survey.camera_priors, staging.Path(""));
  sfm::WriteColmapText(rec, staging.Path("sparse"));
  sfm::WritePointsPly(rec, survey.frame, staging.Path("points.ply"));
  report.outputs.clear();
  for (const char* name : kOutputs) {
    if (std::string(name) == "ortho.tif" && !options.write_ortho) continue;
    if (std::string(name) == "report.html" && !options.write_html_report) continue;
    report.outputs.push_back(std::string(name) == "sparse" ? "sparse/" : name);
  }
  out_stage.End("wrote " + std::to_string(report.outputs.size()) + " outputs");
  report.total_wall_s = report.start_steady_ns > 0
                            ? 1e-9 * static_cast<double>(SteadyNowNs() - report.start_steady_ns)
                            : wall_before + timer.ElapsedSeconds();
  report.total_cpu_s = cpu_before + (ProcessCpuSeconds() - cpu0);
  WriteTextFileAtomically(staging.Path("report.json"), report.ToJson());
  if (options.write_html_report) {
    // After report.json, which it reads (so its own time is not in report.json).
    report::HtmlReportOptions html;
    html.folder_label = out_dir;
    const report::HtmlReportResult r = report::WriteHtmlReport(staging.Path(""), html);
    for (const std::string& problem : r.problems) report.warnings.push_back("report.html: " + problem);
  }
  staging.Commit();
  return report;
}

}  // namespace

PipelineReport RunSurvey(const Survey& survey, const std::string& out_dir, const PipelineOptions& options,
                         PipelineReport report) {
  return RunSurveyImpl(survey, nullptr, out_dir, options, std::move(report));
}

PipelineReport RunSurvey(Survey&& survey, const std::string& out_dir, const PipelineOptions& options,
                         PipelineReport report) {
  return RunSurveyImpl(survey, &survey.precomputed_features, out_dir, options, std::move(report));
}

PipelineReport Run(const std::string& input_dir, const std::string& out_dir, const PipelineOptions& options) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("PipelineOptions: " + e);
  std::error_code ec;
  if (!fs::is_directory(input_dir, ec)) {
    throw InputError(input_dir, 0, fs::exists(input_dir, ec) ? "is not a folder" : "no such folder");
  }
  PipelineReport report;
  report.input = input_dir;
  if (fs::exists(input_dir + "/cam0", ec)) {
    const Survey survey = LoadFlightSurvey(input_dir, options, &report);
    return RunSurvey(survey, out_dir, options, std::move(report));
  }
  // A folder of geotagged photos (photo/photo_survey.h), or whatever front
  // end an embedding program installed (SetPhotoSurveyLoader).
  SurveyLoader custom;
  {
    const std::lock_guard<std::mutex> lock(PhotoLoaderMutex());
    custom = PhotoLoader();
  }
  if (!custom && !photo::IsPhotoFolder(input_dir)) {
    throw InputError(input_dir, 0,
                     "neither a flight folder (no cam0/) nor a folder of photos (no .jpg/.tif/.png)");
  }
  const ThreadScope threads(options.threads);
  report.kind = "photos";
  Stage read("read", options, &report);
  Survey survey;
  if (custom) {
    survey = custom(input_dir, options, &report);
  } else {
    photo::PhotoSurveyOptions photo_options;
    photo_options.half_turn.seed = options.seed;
    survey = photo::LoadPhotoSurvey(input_dir, photo_options);
  }
  read.End(std::to_string(survey.flight.cam.frames.size()) + " photos, " + survey.flight.notes);
  // Plain-GPS priors are metres / degrees off: a frame seeded at its prior fails the 3 px triangulation
  // check of its tracks (brighton_beach: 3 / 18 frames registered). Without RTK the mapper predicts
  // each frame from the verified two-view relative pose with a registered frame, the baseline scaled
  // by the GPS (sfm relative_pose_seeding), and starts a new chain when the matches break; the BAs
  // tie the chains through the GNSS priors. RTK priors keep the options as given.
  PipelineOptions photo_run = options;
  const bool all_rtk = std::all_of(survey.flight.gnss.samples.begin(), survey.flight.gnss.samples.end(),
                                   [](const GnssSample& g) { return g.fix == GnssFix::kRtkFixed; });
  if (!all_rtk) {
    photo_run.sfm.registration.relative_pose_seeding = true;
    report.warnings.push_back(
        "photos without RTK: SfM frames predicted from two-view relative poses scaled by the GPS baseline");
  }
  return RunSurvey(survey, out_dir, photo_run, std::move(report));
}

}  // namespace pipeline
}  // namespace orthofuse
