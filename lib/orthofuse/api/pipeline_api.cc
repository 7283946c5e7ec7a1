// orthofuse::Pipeline (orthofuse.h): the batch run over pipeline::Run and
// the streaming front end (sample buffers, frame files, preview worker).
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <ctime>
#include <deque>
#include <exception>
#include <filesystem>
#include <limits>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <stdexcept>
#include <thread>
#include <utility>

#include "orthofuse/api/convert.h"
#include "orthofuse/api/kept_radar_grid.h"
#include "orthofuse/api/preview.h"
#include "orthofuse/api/imu_store.h"
#include "orthofuse/api/radar_store.h"
#include "orthofuse/fusion/windowed_fusion.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sensor/image_header.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/timer.h"

#ifdef ORTHOFUSE_API_HAVE_PIPELINE
#include <omp.h>

#include "orthofuse/api/feature_spill.h"
#include "orthofuse/api/pair_spill.h"
#include "orthofuse/feature/extractor.h"
#include "orthofuse/matching/matcher.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/frame_prefetch.h"
#include "orthofuse/ortho/tile_cache.h"
#include "orthofuse/pipeline/pipeline.h"
#endif

namespace orthofuse {
namespace fs = std::filesystem;

namespace {

std::string Absolute(const std::string& path) {
  std::error_code ec;
  const fs::path p = fs::absolute(path, ec);
  return ec ? path : p.lexically_normal().string();
}

std::string FrameFileName(size_t index, const std::string& ext) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06zu", index);
  return buf + ext;
}

std::string LowerExtension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

#ifdef ORTHOFUSE_API_HAVE_PIPELINE
pipeline::PipelineOptions ToPipelineOptions(const Options& o) {
  pipeline::PipelineOptions p;
  p.threads = o.threads;
  p.seed = o.seed;
  p.ortho.gsd_m = o.gsd_m;
  p.ortho.epsg = o.epsg;
  matching::ParseMatcherKind(o.matcher, &p.matching.matcher.kind);
  p.features.max_features = o.max_features;
  p.features.kind = o.features == "sift" ? feature::FeatureKind::kSift : feature::FeatureKind::kOrb;
  p.write_ortho = o.write_ortho;
  if (o.progress) {
    ProgressCallback cb = o.progress;
    p.progress = [cb](const pipeline::Progress& in) {
      Progress out;
      out.stage = in.stage;
      out.stage_index = in.stage_index;
      out.num_stages = in.num_stages;
      out.fraction = in.fraction;
      out.elapsed_s = in.elapsed_s;
      out.message = in.message;
      cb(out);
    };
  }
  return p;
}

Result ToResult(const pipeline::PipelineReport& r, const std::string& out_dir) {
  Result out;
  out.output_dir = Absolute(out_dir);
  auto path_if = [&](const char* name) {
    return std::find(r.outputs.begin(), r.outputs.end(), name) != r.outputs.end()
               ? out.output_dir + "/" + name
               : std::string();
  };
  out.ortho_path = path_if("ortho.tif");
  out.dtm_path = path_if("dtm.tif");
  out.trajectory_path = path_if("trajectory.txt");
  out.report_path = path_if("report.json");
  out.kind = r.kind;
  out.num_frames = r.num_frames;
  out.num_registered = r.num_registered;
  out.frames_held_fixed = static_cast<int>(r.num_held_fixed);
  out.num_points3D = r.num_points3D;
  out.reprojection_rmse_px = r.reprojection_rmse_px;
  out.ortho_gsd_m = r.ortho_gsd_m;
  out.ortho_epsg = r.ortho_epsg;
  out.ortho_width = r.ortho_width;
  out.ortho_height = r.ortho_height;
  out.total_wall_s = r.total_wall_s;
  out.total_cpu_s = r.total_cpu_s;
  out.tiles_reused = r.ortho_tiles_reused;
  out.tiles_rendered = r.ortho_tiles_rendered;
  for (const pipeline::StageReport& s : r.stages) out.stages.push_back({s.name, s.wall_s, s.cpu_s});
  out.warnings = r.warnings;
  out.outputs = r.outputs;
  return out;
}
#endif

Result RunBatch(const Options& options, const std::string& input_dir, const std::string& output_dir) {
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  const pipeline::PipelineOptions p = ToPipelineOptions(options);
  if (std::string e = p.Validate(); !e.empty()) throw OptionsError(e);
  return ToResult(pipeline::Run(input_dir, output_dir, p), output_dir);
#else
  (void)options;
  (void)input_dir;
  (void)output_dir;
  throw std::runtime_error(
      "orthofuse was built without the pipeline module (lib/orthofuse/pipeline): batch runs and "
      "Finish() are unavailable in this build");
#endif
}

double ThreadCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double ProcessCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void CheckFinite(const double* v, int n, const std::string& what, int64_t t_ns) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) {
      throw InputError("<stream>", 0, what + " at t_ns " + std::to_string(t_ns) + " has a non-finite value");
    }
  }
}

// The first `frames` frames of `f` and its samples up to t_end_ns (a
// provisional pass's input: a function of the pushed data only). The
// stream's IMU samples are in its ImuStore (the pass adds a window of them).
Flight CropFlight(const Flight& f, size_t frames, int64_t t_end_ns) {
  Flight c;
  c.name = f.name;
  c.root = f.root;
  c.origin_hint = f.origin_hint;
  c.notes = f.notes;
  c.cam = f.cam;
  c.cam.frames.resize(std::min(frames, f.cam.frames.size()));
  c.imu.rate_hz = f.imu.rate_hz;
  c.imu.noise = f.imu.noise;
  for (const ImuSample& s : f.imu.samples) {
    if (s.t_ns > t_end_ns) break;
    c.imu.samples.push_back(s);
  }
  c.gnss.rate_hz = f.gnss.rate_hz;
  c.gnss.lever_arm_m = f.gnss.lever_arm_m;
  c.gnss.antenna_baseline_m = f.gnss.antenna_baseline_m;
  for (const GnssSample& s : f.gnss.samples) {
    if (s.t_ns > t_end_ns) break;
    c.gnss.samples.push_back(s);
  }
  if (f.radar) {
    // The stream's radar holds the scan records; their returns are in the
    // RadarStore (points empty): a pass reads the ones its kept grid needs.
    RadarSensor r = *f.radar;
    size_t n = 0;
    while (n < r.scans.size() && r.scans[n].t_ns <= t_end_ns) ++n;
    r.scans.resize(n);
    if (!r.points.empty()) r.points.resize(n ? r.scans.back().end : 0);
    c.radar = std::move(r);
  }
  c.warnings = f.warnings;
  return c;
}

// Samples after frame N-1 a provisional pass at checkpoint N waits for
// (and takes): the fusion's and the radar DTM's view of the last frames.
constexpr int64_t kCheckpointMarginNs = 500'000'000;

#ifdef ORTHOFUSE_API_HAVE_PIPELINE
struct FeatureSlot {
  bool done = false;
  feature::FeatureSet features;  // empty once spilled
  bool spilled = false;          // features are in the spill file at `entry`
  api::FeatureSpill::Entry entry;
};

// A provisional pass computed (SfM, DTM) but not yet used: it is used once
// provisional_settle_frames more frames have arrived (then its settled tiles
// are rendered into the cache and its poses become Finish()'s start).
struct PendingPass {
  int frames = 0;
  pipeline::ProvisionalPass pass;
  // Per frame: its pose has settled (older than settle_frames and moved by
  // less than tile_tolerance_gsd output px since the previous pass); only
  // tiles that settled frames alone touch are rendered into the cache.
  std::vector<bool> settled;
  CameraSensor cam;                           // model, data_dir, frames [0, frames)
  LocalFrame frame{GeodeticPoint{}};          // world frame of the poses
  std::vector<std::optional<Rigid3d>> poses;  // registered frames' poses (the next warm start)
  Result::ProvisionalPass info;
};
#else
struct FeatureSlot {
  bool done = false;
};
#endif

}  // namespace

struct Pipeline::Impl {
  Options options;

  // Stream state. `mu` guards everything below it; `frame_mu` serialises
  // PushFrame* (file I/O happens outside `mu`).
  std::mutex frame_mu;
  mutable std::mutex mu;
  std::condition_variable wake;
  bool running = false;
  bool stopping = false;
  StreamConfig config;
  std::string work_dir, flight_dir, frames_dir;
  Flight flight;  // samples and frames so far (frames as files in frames_dir; radar: scan records only)
  // The radar returns (StreamConfig::resident_radar_scans): the latest
  // scans' in memory, older ones in work_dir/radar.spill; indexed by
  // flight.radar->scans. Thread-safe (its own mutex).
  api::RadarStore radar_store;
  // The IMU samples (StreamConfig::resident_imu_seconds): the latest in
  // memory, older ones in work_dir/imu.spill; flight.imu holds the settings
  // only. Thread-safe (its own mutex).
  api::ImuStore imu_store;
  size_t imu_pass_max = 0;  // the most IMU samples a provisional pass fused (under `mu`)
  int frames_since_preview = 0;
  std::atomic<bool> cancel_preview{false};  // Finish: abandon a preview in progress
  int previews = 0;
  std::string last_preview_error;
  Timer since_start;
  std::thread worker;

  // Background feature extraction (StreamConfig::extract_while_streaming):
  // one thread extracts frame after frame as they arrive, so that Finish()
  // only extracts the frames it has not reached. Guarded by `mu`.
  std::thread extractor;
  std::condition_variable wake_extractor;
  bool stop_extractor = false;
  CameraSensor extract_cam;           // flight.cam without frames (model, data_dir, mask)
  size_t next_extract = 0;            // next frame index the extractor takes
  std::vector<FeatureSlot> features;  // one per frame pushed
  int frames_extracted = 0;           // slots with done = true
  double extract_cpu_s = 0;           // extractor thread CPU so far, s
  std::string last_extract_error;
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  // The latest frames decoded for Finish()'s ortho by the extractor thread
  // (StreamConfig::decode_ahead_frames; null when 0). Guarded by its own
  // mutex; decoded_order (extractor thread only): their indices, oldest first.
  std::shared_ptr<ortho::DecodedFrames> decoded;
  std::deque<size_t> decoded_order;
  // Features of frames older than resident_feature_frames (before the
  // latest extracted frame) go to `spill` (open only with a window; the
  // extractor appends, anyone reads; removed by Finish and the destructor).
  // next_spill (extractor thread only): the oldest frame not yet considered.
  // The figures below are guarded by `mu`.
  api::FeatureSpill spill;
  size_t next_spill = 0;
  bool spill_failed = false;              // an append failed: no more spilling
  std::string spill_error;                // why (a Finish() warning)
  size_t feature_bytes_resident = 0;      // in `features`
  size_t feature_bytes_resident_max = 0;  // its peak
  size_t feature_bytes_pass_max = 0;      // the most a provisional pass loaded
  int frames_spilled = 0;
#endif

  // Frame times as pushed (PushFramePixels frames join `flight` only once the
  // spooler has written them). Guarded by `mu`.
  size_t frames_pushed = 0;
  int64_t last_frame_t_ns = std::numeric_limits<int64_t>::min();
  int64_t last_radar_t_ns = std::numeric_limits<int64_t>::min();  // also scans without returns

  // Spooler: PushFramePixels hands its (converted) pixels to this thread,
  // which encodes them into frames_dir and appends the frame. At most
  // kMaxSpooled frames wait (the pusher blocks beyond). Guarded by `mu`.
  struct SpoolItem {
    int64_t t_ns = 0;
    std::string name;
    cv::Mat pixels;
  };
  static constexpr size_t kMaxSpooled = 4;
  std::thread spooler;
  std::condition_variable wake_spooler, spool_space;
  std::deque<SpoolItem> spool;
  bool spool_busy = false;  // an item taken, not yet appended
  bool stop_spooler = false;
  std::string spool_error;  // the first frame that could not be written (Finish throws it)

  // Provisional passes (StreamConfig::provisional_every_frames). The worker
  // takes checkpoints in order, none skipped; Finish() sets `finishing` and
  // waits for the work its frame count makes due. Guarded by `mu` unless noted.
  std::thread provisional;
  std::condition_variable wake_provisional;
  bool finishing = false;                // Finish: do what is due, then return
  bool stop_provisional = false;         // destructor / Start: return now
  std::atomic<bool> cancel_pass{false};  // the pass being computed will not be used
  int next_checkpoint = 0;               // frames of the next checkpoint
  int computing = 0;                     // checkpoint being computed (0 = none)
  int64_t provisional_wait_t_ns = std::numeric_limits<int64_t>::max();  // samples it waits for
  int provisional_done = 0;
  std::string last_provisional_error;
  std::vector<Result::ProvisionalPass> used_passes;
  std::vector<std::optional<Rigid3d>> used_poses;  // of the last used pass: Finish's warm start
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  std::optional<PendingPass> pending;
  pipeline::PairMatchCache match_cache;               // worker only
  // The matches of cached pairs older than resident_pair_frames (before the
  // last used pass's checkpoint) go to `pair_spill` (open only with a window
  // and provisional passes; written and read by the worker, then read by
  // Finish; removed by Finish and the destructor). Worker only, then Finish.
  api::PairSpill pair_spill;
  std::string pair_spill_error;       // an append failed: no more spilling (a Finish() warning)
  size_t pair_cache_bytes_max = 0;    // the peak of match_cache.ResidentBytes()
  double pair_spill_read_s = 0;       // reading spilled matches back
  std::unique_ptr<ortho::OrthoTileCache> tile_cache;  // worker, then Finish
  // The passes' radar terrain (ProvisionalLoop), then, with
  // hold_fixed_recent_frames, Finish()'s. Worker, then Finish.
  std::unique_ptr<api::KeptRadarGrid> pass_grid;
#endif

  // How far a scan of the passes' kept grid may have moved before it is
  // gridded again (at a return 60 m away): see ProvisionalLoop.
  double PassGridPoseMovedM() const { return config.hold_fixed_recent_frames > 0 ? 0.05 : 0.3; }

#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  // pass_grid as FlightSurvey's radar terrain: updated with the scans it
  // needs, read from radar_store; *report receives the update's figures,
  // the stage summary starts with `label`.
  pipeline::RadarTerrainFn PassGridTerrain(const terrain::RadarTerrainOptions& options,
                                           api::KeptRadarGrid::UpdateReport* report, std::string label) {
    return [this, &options, report, label](const RadarSensor& radar, const terrain::BodyPoseAt& pose,
                                           int64_t pose_end_t_ns, std::string* summary) {
      const api::ScanReader read = [&](size_t b, size_t e) { return radar_store.Range(radar, radar.scans, b, e); };
      terrain::Terrain t = pass_grid->Update(radar, read, pose, pose_end_t_ns, options, report);
      *summary = label + ": " + std::to_string(report->scans_gridded) + " scans (" +
                 std::to_string(report->scans_regridded) + " again), " + std::to_string(report->window_returns) +
                 " returns gridded now";
      return t;
    };
  }
#endif

  void RequireRunning(const char* call) const {
    if (!running || stopping) {
      throw OptionsError(std::string("Pipeline::") + call + ": no stream is running (call Start first)");
    }
  }

  // The preview worker and the extractor (Finish and the destructor).
  void StopWorker() {
    {
      std::lock_guard<std::mutex> lock(mu);
      stopping = true;
      stop_extractor = true;
    }
    cancel_preview = true;  // a preview in progress stops at its next frame load
    wake.notify_all();
    wake_extractor.notify_all();
    if (worker.joinable()) worker.join();
    if (extractor.joinable()) extractor.join();  // after the frame it is on (tens of ms)
  }

  // Waits until every spooled frame is written and appended, then stops the
  // spooler (Finish).
  void DrainSpooler() {
    {
      std::unique_lock<std::mutex> lock(mu);
      spool_space.wait(lock, [&] { return spool.empty() && !spool_busy; });
      stop_spooler = true;
    }
    wake_spooler.notify_all();
    if (spooler.joinable()) spooler.join();
  }

  // Everything, without waiting for due work (the destructor).
  void StopAll() {
    StopWorker();
    {
      std::lock_guard<std::mutex> lock(mu);
      stop_provisional = true;
      stop_spooler = true;
      spool.clear();
    }
    cancel_pass = true;
    wake_provisional.notify_all();
    wake_spooler.notify_all();
    spool_space.notify_all();
    if (provisional.joinable()) provisional.join();  // after the stage it is in
    if (spooler.joinable()) spooler.join();
  }

  void SpoolerLoop() {
    for (;;) {
      SpoolItem item;
      {
        std::unique_lock<std::mutex> lock(mu);
        wake_spooler.wait(lock, [&] { return stop_spooler || !spool.empty(); });
        if (spool.empty()) return;  // stop_spooler, all written
        item = std::move(spool.front());
        spool.pop_front();
        spool_busy = true;
      }
      spool_space.notify_all();
      const std::string dst = frames_dir + "/" + item.name;
      std::string error;
      try {
        const bool png = config.encode_png;
        std::vector<int> params;
        if (png) {
          params = {cv::IMWRITE_PNG_COMPRESSION, 1};  // fast; frames are transient
        } else {
          params = {cv::IMWRITE_JPEG_QUALITY, 95};
        }
        WriteFileAtomically(dst, [&](const std::string& tmp) {
          std::vector<uint8_t> bytes;
          if (!cv::imencode(png ? ".png" : ".jpg", item.pixels, bytes, params))
            throw std::runtime_error("cannot encode frame " + dst);
          std::FILE* f = std::fopen(tmp.c_str(), "wb");
          if (!f) throw std::runtime_error("cannot write " + tmp);
          const size_t n = std::fwrite(bytes.data(), 1, bytes.size(), f);
          if (std::fclose(f) != 0 || n != bytes.size()) throw std::runtime_error("cannot write " + tmp);
        });
      } catch (const std::exception& e) {
        error = e.what();
      }
      item.pixels.release();
      if (error.empty()) {
        AppendFrame(item.t_ns, item.name);
      }
      {
        std::lock_guard<std::mutex> lock(mu);
        if (!error.empty() && spool_error.empty()) spool_error = error;
        spool_busy = false;
      }
      spool_space.notify_all();
    }
  }

  // The extractor thread: frames in arrival order, one at a time on this
  // thread (one OpenMP thread), exactly as the batch "extract" stage would
  // extract them (feature::ExtractFlightFeatures on that one frame). A frame
  // that fails is left for Finish(), whose batch extraction reports it.
  void ExtractorLoop() {
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
    omp_set_num_threads(1);
    const feature::ExtractorOptions eopt = ToPipelineOptions(options).features;
    const double cpu0 = ThreadCpuSeconds();
    for (;;) {
      Flight one;
      size_t index = 0;
      {
        std::unique_lock<std::mutex> lock(mu);
        extract_cpu_s = ThreadCpuSeconds() - cpu0;
        wake_extractor.wait(lock, [&] { return stop_extractor || next_extract < flight.cam.frames.size(); });
        if (stop_extractor) return;
        index = next_extract++;
        one.cam = extract_cam;
        one.cam.frames.push_back(flight.cam.frames[index]);
      }
      FeatureSlot slot;
      std::string error;
      try {
        std::vector<feature::FeatureSet> f = feature::ExtractFlightFeatures(one, eopt);
        slot.features = std::move(f.at(0));
        slot.done = true;
      } catch (const std::exception& e) {
        error = e.what();
      }
      SpillBefore(index);  // first: at most resident_feature_frames frames in memory
      {
        std::lock_guard<std::mutex> lock(mu);
        if (index < features.size()) {
          frames_extracted += slot.done ? 1 : 0;
          AddResident(FeatureBytes(slot.features));
          features[index] = std::move(slot);
        }
        wake_provisional.notify_all();
        if (!error.empty()) last_extract_error = error;
      }
      if (decoded) DecodeAhead(std::move(one.cam), index);
    }
#endif
  }

#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  static size_t FeatureBytes(const feature::FeatureSet& f) { return api::FeatureBytes(f); }

  // Under `mu`: `bytes` more features in `features`.
  void AddResident(size_t bytes) {
    feature_bytes_resident += bytes;
    feature_bytes_resident_max = std::max(feature_bytes_resident_max, feature_bytes_resident);
  }

  // The extractor, before it stores frame `index`: appends the features of
  // the frames older than the window before it (index - resident_feature_frames
  // and earlier) to the spill file and drops them from memory. The record is
  // written from a copy taken under `mu` (`features` may grow meanwhile), the
  // slot switched to the file under `mu` once written: readers see either.
  // A frame whose extraction failed has no features (Finish extracts it). An
  // append that fails stops the spilling (the features stay in memory; the
  // result is the same) and becomes a Finish() warning naming the file.
  void SpillBefore(size_t index) {
    const size_t window = static_cast<size_t>(config.resident_feature_frames);
    if (window == 0 || !spill.is_open()) return;
    while (next_spill + window <= index) {
      const size_t j = next_spill++;
      feature::FeatureSet copy;
      {
        std::lock_guard<std::mutex> lock(mu);
        if (spill_failed) return;
        if (j >= features.size() || !features[j].done || features[j].spilled) continue;
        copy = features[j].features;
      }
      api::FeatureSpill::Entry entry;
      try {
        entry = spill.Append(copy);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mu);
        spill_failed = true;
        spill_error = std::string(e.what()) + " (the features of the later frames stayed in memory)";
        last_extract_error = spill_error;
        return;
      }
      std::lock_guard<std::mutex> lock(mu);
      FeatureSlot& slot = features[j];
      feature_bytes_resident -= FeatureBytes(slot.features);
      slot.features = feature::FeatureSet();
      slot.spilled = true;
      slot.entry = entry;
      ++frames_spilled;
    }
  }

  // The features of `frames` into (*out)[i] (a provisional pass's
  // pipeline::FeatureLoader): resident ones copied under `mu`, spilled ones
  // read from the file outside it. Adds the frames and bytes loaded to *info.
  void LoadFeatures(const std::vector<uint32_t>& frames, std::vector<feature::FeatureSet>* out,
                    Result::ProvisionalPass* info) {
    std::vector<std::pair<uint32_t, api::FeatureSpill::Entry>> from_file;
    {
      std::lock_guard<std::mutex> lock(mu);
      for (const uint32_t i : frames) {
        const FeatureSlot& slot = features.at(i);
        if (slot.spilled) {
          from_file.emplace_back(i, slot.entry);
        } else {
          (*out)[i] = slot.features;
        }
      }
    }
    for (const auto& [i, entry] : from_file) (*out)[i] = spill.Read(entry);
    info->frames_loaded += static_cast<int>(frames.size());
    for (const uint32_t i : frames) info->feature_bytes_loaded += FeatureBytes((*out)[i]);
  }

  // Decodes frame `index` (the only frame of `cam`) as Finish()'s ortho will
  // (ortho::FramesFromFlight: full and 1/8 reduced) into `decoded`, keeping
  // the latest decode_ahead_frames full frames (fewer when they would exceed
  // decode_ahead_max_mb; at least one) and 8x as many reduced ones (1/64 of
  // the bytes). A frame that fails is left to the ortho, which decodes it
  // again and reports the error naming the file.
  void DecodeAhead(CameraSensor cam, size_t index) {
    cam.mask_path.clear();  // the loaders do not use it: FramesFromFlight would read it per frame
    ortho::FrameImage full, reduced;
    try {
      const ortho::FrameSource src = ortho::FramesFromFlight(cam);
      full = src.load(0);
      if (src.load_reduced) reduced = src.load_reduced(0);
    } catch (const std::exception&) {
      return;
    }
    const size_t frame_bytes = std::max<size_t>(1, full.stride_bytes * static_cast<size_t>(full.height));
    const size_t keep =
        std::max<size_t>(1, std::min(static_cast<size_t>(config.decode_ahead_frames),
                                     (static_cast<size_t>(config.decode_ahead_max_mb) << 20) / frame_bytes));
    std::lock_guard<std::mutex> lock(decoded->mu);
    decoded->full[index] = std::move(full);
    if (!reduced.empty()) decoded->reduced[index] = std::move(reduced);
    decoded_order.push_back(index);
    if (decoded_order.size() > keep) decoded->full.erase(decoded_order[decoded_order.size() - keep - 1]);
    while (decoded_order.size() > 8 * keep) {
      decoded->reduced.erase(decoded_order.front());
      decoded_order.pop_front();
    }
  }
#endif

  // ---- Provisional passes -------------------------------------------------

  enum class Task { kNone, kConfirm, kCompute };

  // What the provisional worker can do now (under `mu`): use the pending
  // pass once settle_frames frames followed its checkpoint; compute the next
  // checkpoint once its frames, their features and the samples up to 0.5 s
  // after its last frame are in. When finishing, only what will be used
  // (checkpoint + settle_frames <= the frames pushed).
  Task NextTask() {
    const int frames = static_cast<int>(flight.cam.frames.size());
    const int settle = config.provisional_settle_frames;
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
    if (pending && frames >= pending->frames + settle) return Task::kConfirm;
    if (pending) return Task::kNone;  // (finishing: a pass that will not be used)
#endif
    const int n = next_checkpoint;
    if (n <= 0 || frames < n) return Task::kNone;
    if (finishing && n + settle > frames) return Task::kNone;
    for (int i = 0; i < n; ++i) {
      if (!features[i].done) return Task::kNone;  // Finish extracts the rest, then wakes the worker
    }
    const int64_t t_end = flight.cam.frames[n - 1].t_ns + kCheckpointMarginNs;
    const bool covered = (!imu_store.empty() && imu_store.last_t_ns() >= t_end) &&
                         (!flight.gnss.samples.empty() && flight.gnss.samples.back().t_ns >= t_end) &&
                         (!flight.radar || last_radar_t_ns >= t_end);
    if (!covered && !finishing) {
      provisional_wait_t_ns = t_end;  // the sample pushes wake the worker from then on
      return Task::kNone;
    }
    provisional_wait_t_ns = std::numeric_limits<int64_t>::max();
    return Task::kCompute;
  }

  // A sample at t_ns was pushed (under `mu`).
  void SamplePushed(int64_t t_ns) {
    if (t_ns >= provisional_wait_t_ns) wake_provisional.notify_all();
  }

  void ProvisionalLoop() {
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
    const int k = config.provisional_every_frames;
    const int settle = config.provisional_settle_frames;
    pipeline::PipelineOptions p = ToPipelineOptions(options);
    // One thread: the extractor and the preview share the other core, and
    // the pass's CPU time is this thread's.
    p.threads = 1;
    p.progress = nullptr;
    omp_set_num_threads(1);
    std::vector<std::optional<Rigid3d>> warm;  // the last computed pass's registered poses
    std::vector<Rigid3d> previous;             // the last computed pass's poses, all frames
    // The passes' radar terrain: a kept grid each pass updates with the
    // scans since the last (kept_radar_grid.h), so that a pass reads a
    // window of returns, not the flight's. Passes run in checkpoint order,
    // none skipped: the grid depends on the pushed data only. A pass's
    // terrain only guides its matching (a height error dh moves a predicted
    // match by ~f * baseline * dh / H^2: ~2.3 px per 0.1 m at 1080p, 50 m,
    // 40 m baseline, inside the blocks' 30 px padding), so scans are
    // gridded again only when the fusion moved them by 0.3 m at 60 m
    // (~0.3 deg), not at the preview's 0.1 m: early in a flight the smoothed
    // tilt moves by ~0.1 deg at every pass.
    //
    // With hold_fixed_recent_frames the grid is also Finish()'s terrain, the
    // one the ortho is draped on: scans are gridded again from 0.05 m
    // (PassGridPoseMovedM).
    api::KeptRadarGrid::UpdateReport ur;  // of the pass being computed
    const pipeline::RadarTerrainFn kept_terrain = PassGridTerrain(p.terrain, &ur, "kept radar grid");
    // The passes' fusion: a window of samples from a kept forward state
    // (fusion::WindowedFusion; all samples when resident_imu_seconds is 0).
    // With hold_fixed_recent_frames, all samples (read back from the IMU
    // store: resident memory stays bounded, a pass's fusion is O(flight)):
    // Finish() drapes the ortho on this grid with its full fusion, and the
    // windowed fusion's kept record of old scans' poses differs from that
    // by more than the 0.05 m the grid re-grids at (300-frame flight: 168
    // scans gridded again at Finish(), 46 more tiles rendered, 98 instead
    // of 143 reused).
    fusion::WindowedFusion fusion(config.hold_fixed_recent_frames > 0 ? 0.0 : config.resident_imu_seconds / 2);
    const pipeline::FuseFn fuse = [&](const Flight& f, const LocalFrame& frame, fusion::FusionReport* report) {
      pipeline::FusedPoses out;
      for (std::optional<fusion::PoseWithCovariance>& c : fusion.Fuse(f, frame, p.fusion, report)) {
        if (!c) throw std::runtime_error("a frame has no fused prior pose");
        out.camera_priors.push_back(std::move(*c));
      }
      out.body_pose = [&](int64_t t) { return fusion.BodyPose(t); };
      out.end_t_ns = fusion.end_t_ns();
      return out;
    };
    for (;;) {
      Task task = Task::kNone;
      Flight snapshot;
      int64_t snapshot_end_t_ns = 0;
      int n = 0;
      {
        std::unique_lock<std::mutex> lock(mu);
        wake_provisional.wait(lock, [&] {
          if (stop_provisional) return true;
          task = NextTask();
          return task != Task::kNone || finishing;
        });
        if (stop_provisional || task == Task::kNone) return;
        if (task == Task::kCompute) {
          n = next_checkpoint;
          snapshot_end_t_ns = flight.cam.frames[n - 1].t_ns + kCheckpointMarginNs;
          snapshot = CropFlight(flight, n, snapshot_end_t_ns);
          computing = n;
          cancel_pass = false;
        }
      }
      if (task == Task::kConfirm) {
        ConfirmPending(p);
        continue;
      }
      // Compute checkpoint n.
      const Timer wall;
      const double cpu0 = ThreadCpuSeconds();
      std::optional<PendingPass> result;
      std::string error;
      Result::ProvisionalPass loaded;  // features this pass loaded (it holds them until it returns)
      ur = api::KeptRadarGrid::UpdateReport();
      const size_t radar_scans = snapshot.radar ? snapshot.radar->scans.size() : 0;
      size_t imu_samples = 0;
      try {
        // The window of IMU samples its fusion needs (outside `mu`: older
        // ones may come from the spill file).
        snapshot.imu.samples = imu_store.Range(fusion.ImuNeededFrom(), snapshot_end_t_ns);
        imu_samples = snapshot.imu.samples.size();
        pipeline::PipelineReport rep;
        pipeline::Survey survey = pipeline::FlightSurvey(std::move(snapshot), p, &rep, kept_terrain, fuse);
        if (!cancel_pass) {
          // The features come from the loader: the frames of the pairs
          // matched now (matching only) or all (SfM), resident or spilled.
          survey.known_world_from_cam = warm;
          survey.hold_fixed_recent_frames = config.hold_fixed_recent_frames;
          survey.match_reuse_tolerance_px = config.match_reuse_tolerance_px;
          const pipeline::FeatureLoader load = [&](const std::vector<uint32_t>& frames,
                                                   std::vector<feature::FeatureSet>* out) {
            LoadFeatures(frames, out, &loaded);
          };
          PendingPass pp;
          pp.pass = pipeline::RunProvisionalPass(survey, p, match_cache, &rep, config.provisional_sfm, load);
          if (cancel_pass) throw std::runtime_error("cancelled: it would not be used");
          pp.frames = n;
          pp.cam = survey.flight.cam;
          pp.frame = survey.frame;
          Result::ProvisionalPass& info = pp.info;
          info.radar_scans_gridded = ur.scans_gridded;
          info.radar_scans = radar_scans;
          info.radar_scans_regridded = ur.scans_regridded;
          info.frames_loaded = loaded.frames_loaded;
          info.feature_bytes_loaded = loaded.feature_bytes_loaded;
          if (config.provisional_sfm) {
            // The next start: the settled frames only (a pose still moving
            // would be only partly corrected by the warm-started BA).
            pp.poses.assign(std::max(0, n - settle), std::nullopt);
            for (int i = 0; i + settle < n; ++i) {
              if (pp.pass.registered[i]) pp.poses[i] = pp.pass.world_from_cam[i];
            }
            pp.settled = SettledFrames(pp.pass, previous, pp.cam.model, n - settle);
            previous = pp.pass.world_from_cam;
            info.settled_frames = static_cast<int>(std::count(pp.settled.begin(), pp.settled.end(), true));
            info.registered = static_cast<int>(pp.pass.sfm.num_registered);
            info.warm_started = static_cast<int>(pp.pass.sfm.num_warm_started);
            info.held_fixed = static_cast<int>(pp.pass.sfm.num_held_fixed);
          }
          info.frames = n;
          info.imu_samples_fused = fusion.trajectory().samples().size();
          for (const fusion::PoseWithCovariance& c : survey.camera_priors)
            info.prior_world_from_cam.push_back(api::TransformFromRigid(c.world_from_x));
          info.pairs_matched = pp.pass.pairs_matched;
          info.pairs_reused = pp.pass.pairs_reused;
          for (const pipeline::StageReport& st : rep.stages) info.stages.push_back({st.name, st.wall_s, 0.0});
          for (const Rigid3d& r : pp.pass.world_from_cam)
            info.world_from_cam.push_back(api::TransformFromRigid(r));
          info.wall_s = wall.ElapsedSeconds();
          info.cpu_s = ThreadCpuSeconds() - cpu0;
          if (config.provisional_sfm) warm = pp.poses;
          result = std::move(pp);
        }
      } catch (const std::exception& e) {
        error = e.what();
      }
      std::lock_guard<std::mutex> lock(mu);
      feature_bytes_pass_max = std::max(feature_bytes_pass_max, loaded.feature_bytes_loaded);
      imu_pass_max = std::max(imu_pass_max, imu_samples);
      computing = 0;
      next_checkpoint = n + k;  // in order, none skipped (a failed pass is not retried)
      if (!error.empty()) {
        last_provisional_error = "provisional pass at " + std::to_string(n) + " frames: " + error;
      } else if (result) {
        ++provisional_done;
        last_provisional_error.clear();
        pending = std::move(result);
      }
    }
#endif
  }

#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  // Frames [0, old_frames) whose pose in `pass` is within tile_tolerance_gsd
  // output pixels of their pose in the previous pass (the ground shift of a
  // position change at the frame's GSD over the pass DTM, plus the rotation
  // change times the focal length): poses still moving (the first strip's
  // attitude before the next strip ties it: 2-6 px on the 84-frame flight)
  // would make the tiles rendered with them invalid at Finish.
  std::vector<bool> SettledFrames(const pipeline::ProvisionalPass& pass, const std::vector<Rigid3d>& previous,
                                  const CameraModel& cam, int old_frames) const {
    std::vector<bool> settled(pass.world_from_cam.size(), false);
    const double f = 0.5 * (cam.fx + cam.fy);
    for (int i = 0; i < old_frames && i < static_cast<int>(previous.size()); ++i) {
      if (!pass.registered[i]) continue;
      const Rigid3d& a = pass.world_from_cam[i];
      const Rigid3d& b = previous[i];
      const double ground = pass.dtm.Height(a.translation.x(), a.translation.y());
      const double h = std::isfinite(ground) ? a.translation.z() - ground : 0;
      if (!(h > 0)) continue;
      const double shift_px =
          (a.translation - b.translation).norm() / (h / f) + a.rotation.angularDistance(b.rotation) * f;
      settled[i] = shift_px < config.tile_tolerance_gsd;
    }
    return settled;
  }

  // The cache's peak is taken with the new pairs in; then the matches of
  // the pairs whose later frame is older than resident_pair_frames before
  // `frames` go to the spill file (an append that fails stops the spilling:
  // the pairs stay in memory, the result is the same, Finish() warns).
  void SpillOldPairs(int frames) {
    pair_cache_bytes_max = std::max(pair_cache_bytes_max, match_cache.ResidentBytes());
    const int window = config.resident_pair_frames;
    if (!pair_spill.is_open() || !pair_spill_error.empty() || window <= 0 || frames <= window) return;
    try {
      match_cache.SpillBefore(static_cast<uint32_t>(frames - window), [&](const matching::PairMatches& m) {
        const api::PairSpill::Entry e = pair_spill.Append(m);
        return pipeline::PairMatchCache::Place{e.offset, e.bytes};
      });
    } catch (const std::exception& e) {
      pair_spill_error = std::string(e.what()) + " (the later pairs stayed in memory)";
    }
  }

  // Uses the pending pass: its matched pairs join the pair cache (Finish
  // reuses them); with SfM, it renders the tiles its settled frames (older
  // than its checkpoint by settle_frames) alone touch into the tile cache and
  // its poses become Finish()'s warm start.
  void ConfirmPending(const pipeline::PipelineOptions& p) {
    PendingPass& pp = *pending;  // only this thread changes `pending` while running
    const Timer wall;
    const double cpu0 = ThreadCpuSeconds();
    std::string error;
    match_cache.Merge(std::move(pp.pass.new_pairs));
    SpillOldPairs(pp.frames);
    if (tile_cache && config.provisional_sfm) {
      try {
        const std::vector<bool>& settled = pp.settled;
        ortho::OrthoOptions oopt = p.ortho;
        oopt.threads = 1;
        oopt.tile_cache_tolerance_gsd = config.tile_tolerance_gsd;
        oopt.tile_cache_gain_tolerance = config.tile_gain_tolerance;
        const ortho::OrthoReport r =
            ortho::UpdateOrthoTileCache(ortho::FramesFromFlight(pp.cam), pp.cam.model, pp.pass.world_from_cam,
                                        pp.pass.dtm, pp.frame, oopt, settled, tile_cache.get());
        pp.info.tiles_rendered = r.tiles_rendered;
        pp.info.tiles_reused = r.tiles_reused;
        pp.info.tiles_skipped = r.tiles_skipped;
      } catch (const std::exception& e) {
        error = e.what();
      }
    }
    pp.info.tiles_wall_s = wall.ElapsedSeconds();
    pp.info.stages.push_back({"tiles", pp.info.tiles_wall_s, 0.0});
    pp.info.wall_s += pp.info.tiles_wall_s;
    pp.info.cpu_s += ThreadCpuSeconds() - cpu0;
    std::lock_guard<std::mutex> lock(mu);
    if (!error.empty())
      last_provisional_error = "tile cache at " + std::to_string(pp.frames) + " frames: " + error;
    used_passes.push_back(std::move(pp.info));
    used_poses = std::move(pp.poses);
    pending.reset();
  }
#endif

  void WorkerLoop() {
    int sequence = 0;
    api::IncrementalPreview preview;  // this stream's previews: each renders what changed since the last
    Flight snapshot;                  // the flight so far, extended by what arrived since (not copied whole)
    for (;;) {
      {
        std::unique_lock<std::mutex> lock(mu);
        wake.wait(lock, [&] {
          return stopping ||
                 (config.preview_every_frames > 0 && frames_since_preview >= config.preview_every_frames);
        });
        if (stopping) return;
        frames_since_preview = 0;
        snapshot.imu.samples.clear();  // (the stream's are in imu_store: the rest stays an extension)
        api::ExtendFlight(flight, &snapshot);
      }
      // The window of IMU samples the preview's fusion needs.
      try {
        snapshot.imu.samples = imu_store.Range(preview.ImuNeededFrom());
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mu);
        last_preview_error = e.what();
        continue;
      }
      const int frames = static_cast<int>(snapshot.cam.frames.size());
      const std::string out_tif = Absolute(config.output_dir) + "/preview.tif";
      Progress p;
      p.stage = "preview";
      p.stage_index = sequence++;
      p.frames_received = frames;
      try {
        const api::ScanReader read = [&](size_t b, size_t e) {
          return radar_store.Range(*snapshot.radar, snapshot.radar->scans, b, e);
        };
        const api::PreviewReport r =
            preview.Build(snapshot, config, out_tif, &cancel_preview, snapshot.radar ? read : api::ScanReader());
        {
          std::lock_guard<std::mutex> lock(mu);
          ++previews;
          last_preview_error.clear();
        }
        p.fraction = 1;
        p.preview_path = out_tif;
        p.message = std::to_string(r.frames_used) + " of " + std::to_string(frames) + " frames, " + r.Summary();
      } catch (const api::PreviewCancelled&) {
        return;  // Finish or the destructor: no callback for an abandoned preview
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mu);
        last_preview_error = e.what();
        p.message = std::string("no preview yet: ") + e.what();
      }
      p.elapsed_s = since_start.ElapsedSeconds();
      if (options.progress) {
        try {
          options.progress(p);
        } catch (...) {
          // A throwing callback must not kill the worker (std::terminate).
        }
      }
    }
  }

  // Appends a frame already placed at frames_dir/name (under frame_mu).
  void AppendFrame(int64_t t_common_ns, const std::string& name) {
    std::lock_guard<std::mutex> lock(mu);
    flight.cam.frames.push_back({t_common_ns, name});
    features.emplace_back();
    ++frames_since_preview;
    wake.notify_all();
    wake_extractor.notify_all();
    wake_provisional.notify_all();
  }

  // Validates the time of the next frame (under frame_mu); returns its
  // common-clock time and index.
  int64_t NextFrameTime(int64_t t_ns, size_t* index) {
    std::lock_guard<std::mutex> lock(mu);
    RequireRunning("PushFrame");
    if (!spool_error.empty())
      throw std::runtime_error("stream: an earlier frame was not written: " + spool_error);
    const int64_t t = t_ns + config.camera.time_offset_ns;
    if (frames_pushed > 0 && t <= last_frame_t_ns) {
      throw InputError("<stream>", 0,
                       "frame at t_ns " + std::to_string(t_ns) + " is not after the previous frame (t_ns " +
                           std::to_string(last_frame_t_ns - config.camera.time_offset_ns) + ")");
    }
    *index = frames_pushed;
    return t;
  }

  // The frame at t (from NextFrameTime) is accepted (under frame_mu).
  void FrameAccepted(int64_t t) {
    std::lock_guard<std::mutex> lock(mu);
    ++frames_pushed;
    last_frame_t_ns = t;
  }
};

Pipeline::Pipeline(Options options) : impl_(std::make_unique<Impl>()) {
  if (std::string e = options.Check(); !e.empty()) throw OptionsError(e);
  impl_->options = std::move(options);
}

Pipeline::~Pipeline() {
  if (impl_) impl_->StopAll();
}
Pipeline::Pipeline(Pipeline&&) noexcept = default;
Pipeline& Pipeline::operator=(Pipeline&& other) noexcept {
  if (this != &other) {
    if (impl_) impl_->StopAll();
    impl_ = std::move(other.impl_);
  }
  return *this;
}

const Options& Pipeline::options() const { return impl_->options; }

Result Pipeline::Run(const std::string& input_dir, const std::string& output_dir) {
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    if (impl_->running) throw OptionsError("Pipeline::Run: a stream is running (call Finish first)");
  }
  if (input_dir.empty()) throw OptionsError("Pipeline::Run: input_dir is empty");
  if (output_dir.empty()) throw OptionsError("Pipeline::Run: output_dir is empty");
  return RunBatch(impl_->options, input_dir, output_dir);
}

void Pipeline::Start(const StreamConfig& config) {
  Impl& s = *impl_;
  if (std::string e = config.Check(); !e.empty()) throw OptionsError(e);
  {
    std::lock_guard<std::mutex> lock(s.mu);
    if (s.running) throw OptionsError("Pipeline::Start: a stream is already running (call Finish first)");
  }
  s.StopAll();  // threads of an earlier stream (all stopped by its Finish; joined here)
  s.config = config;
  s.work_dir = Absolute(config.work_dir.empty() ? config.output_dir + "/stream" : config.work_dir);
  s.flight_dir = s.work_dir + "/flight";
  s.frames_dir = s.flight_dir + "/cam0/data";
  // A fresh work folder: frames of an earlier stream must not leak in.
  std::error_code ec;
  fs::remove_all(s.flight_dir, ec);
  if (ec)
    throw std::runtime_error("cannot clear the stream work folder " + s.flight_dir + ": " + ec.message());
  MakeDirectories(s.frames_dir);
  MakeDirectories(config.output_dir);
  if (!config.camera.mask_path.empty()) {
    const std::string mask_copy =
        s.flight_dir + "/cam0/" + fs::path(config.camera.mask_path).filename().string();
    fs::copy_file(config.camera.mask_path, mask_copy, fs::copy_options::overwrite_existing, ec);
    if (ec) throw InputError(config.camera.mask_path, 0, "cannot copy the camera mask: " + ec.message());
    s.config.camera.mask_path = mask_copy;
  }
  s.imu_store.Open(s.work_dir + "/imu.spill", s.config.resident_imu_seconds);  // throws naming it
  s.imu_pass_max = 0;
  s.radar_store.Remove();
  if (s.config.has_radar) s.radar_store.Open(s.work_dir + "/radar.spill", s.config.resident_radar_scans);  // throws naming it
  s.flight = api::EmptyFlightFromConfig(s.config, s.frames_dir);
  s.flight.root = s.flight_dir;
  s.frames_since_preview = 0;
  s.previews = 0;
  s.last_preview_error.clear();
  s.stopping = false;
  s.cancel_preview = false;
  s.extract_cam = s.flight.cam;
  s.extract_cam.frames.clear();
  s.next_extract = 0;
  s.features.clear();
  s.frames_extracted = 0;
  s.extract_cpu_s = 0;
  s.last_extract_error.clear();
  s.stop_extractor = !s.config.extract_while_streaming;
  s.frames_pushed = 0;
  s.last_frame_t_ns = std::numeric_limits<int64_t>::min();
  s.last_radar_t_ns = std::numeric_limits<int64_t>::min();
  s.spool.clear();
  s.spool_busy = false;
  s.stop_spooler = false;
  s.spool_error.clear();
  s.finishing = false;
  s.stop_provisional = false;
  s.cancel_pass = false;
  const bool provisional = s.config.extract_while_streaming && s.config.provisional_every_frames > 0;
  s.next_checkpoint = provisional ? s.config.provisional_every_frames : 0;
  s.computing = 0;
  s.provisional_wait_t_ns = std::numeric_limits<int64_t>::max();
  s.provisional_done = 0;
  s.last_provisional_error.clear();
  s.used_passes.clear();
  s.used_poses.clear();
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  s.pending.reset();
  s.match_cache.clear();
  s.pair_spill.Remove();
  s.pair_spill_error.clear();
  s.pair_cache_bytes_max = 0;
  s.pair_spill_read_s = 0;
  if (provisional && s.config.resident_pair_frames > 0) {
    s.pair_spill.Open(s.work_dir + "/pairs.spill");  // throws naming the file
    s.match_cache.set_reader([&s](const pipeline::PairMatchCache::Key& key,
                                  const pipeline::PairMatchCache::Place& place) {
      const Timer t;
      matching::PairMatches m = s.pair_spill.Read(key.first, key.second, {place.offset, place.bytes});
      s.pair_spill_read_s += t.ElapsedSeconds();  // the worker's, then Finish's (one at a time)
      return m;
    });
  }
  s.tile_cache.reset();
  if (provisional && s.config.ortho_tile_cache) s.tile_cache = std::make_unique<ortho::OrthoTileCache>();
  s.pass_grid = std::make_unique<api::KeptRadarGrid>(s.PassGridPoseMovedM());
  s.decoded.reset();
  s.decoded_order.clear();
  if (s.config.extract_while_streaming && s.config.decode_ahead_frames > 0) {
    s.decoded = std::make_shared<ortho::DecodedFrames>();
  }
  s.spill.Remove();
  s.next_spill = 0;
  s.spill_failed = false;
  s.spill_error.clear();
  s.feature_bytes_resident = 0;
  s.feature_bytes_resident_max = 0;
  s.feature_bytes_pass_max = 0;
  s.frames_spilled = 0;
  if (s.config.extract_while_streaming && s.config.resident_feature_frames > 0) {
    s.spill.Open(s.work_dir + "/features.spill");  // throws naming the file
  }
#endif
  s.running = true;
  s.since_start.Restart();
  s.worker = std::thread([&s] { s.WorkerLoop(); });
  s.spooler = std::thread([&s] { s.SpoolerLoop(); });
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  if (s.config.extract_while_streaming) s.extractor = std::thread([&s] { s.ExtractorLoop(); });
  if (provisional) s.provisional = std::thread([&s] { s.ProvisionalLoop(); });
#endif
}

void Pipeline::PushImu(const ImuReading& sample) {
  Impl& s = *impl_;
  CheckFinite(sample.gyro_radps, 3, "IMU sample", sample.t_ns);
  CheckFinite(sample.accel_mps2, 3, "IMU sample", sample.t_ns);
  std::lock_guard<std::mutex> lock(s.mu);
  s.RequireRunning("PushImu");
  if (!s.imu_store.empty() && sample.t_ns <= s.imu_store.last_t_ns()) {
    throw InputError("<stream>", 0,
                     "IMU sample at t_ns " + std::to_string(sample.t_ns) +
                         " is not after the previous one (t_ns " + std::to_string(s.imu_store.last_t_ns()) + ")");
  }
  ImuSample out;
  out.t_ns = sample.t_ns;
  out.gyro_radps = Eigen::Vector3d(sample.gyro_radps[0], sample.gyro_radps[1], sample.gyro_radps[2]);
  out.accel_mps2 = Eigen::Vector3d(sample.accel_mps2[0], sample.accel_mps2[1], sample.accel_mps2[2]);
  s.imu_store.Append(out);
  s.SamplePushed(sample.t_ns);
}

void Pipeline::PushGnss(const GnssReading& sample) {
  Impl& s = *impl_;
  const std::string at = "GNSS sample at t_ns " + std::to_string(sample.t_ns);
  if (sample.fix != 0 && sample.fix != 1 && sample.fix != 2 && sample.fix != 4 && sample.fix != 5) {
    throw InputError("<stream>", 0,
                     at + " has fix " + std::to_string(sample.fix) + " (expected 0, 1, 2, 4 or 5)");
  }
  if (sample.fix != 0) {
    const double pos[3] = {sample.latitude_deg, sample.longitude_deg, sample.height_m};
    CheckFinite(pos, 3, "GNSS sample", sample.t_ns);
    CheckFinite(sample.sigma_enu_m, 3, "GNSS sample", sample.t_ns);
    if (std::abs(sample.latitude_deg) > 90 || std::abs(sample.longitude_deg) > 180) {
      throw InputError("<stream>", 0, at + " has latitude/longitude out of range");
    }
    for (double sg : sample.sigma_enu_m) {
      if (sg <= 0) throw InputError("<stream>", 0, at + " has a sigma <= 0");
    }
  }
  std::lock_guard<std::mutex> lock(s.mu);
  s.RequireRunning("PushGnss");
  auto& v = s.flight.gnss.samples;
  if (!v.empty() && sample.t_ns <= v.back().t_ns) {
    throw InputError("<stream>", 0,
                     at + " is not after the previous one (t_ns " + std::to_string(v.back().t_ns) + ")");
  }
  GnssSample out;
  out.t_ns = sample.t_ns;
  out.fix = static_cast<GnssFix>(sample.fix);
  if (sample.fix != 0) {
    out.position = {sample.latitude_deg, sample.longitude_deg, sample.height_m};
    out.sigma_enu_m = Eigen::Vector3d(sample.sigma_enu_m[0], sample.sigma_enu_m[1], sample.sigma_enu_m[2]);
  }
  out.heading_deg = sample.heading_deg;
  out.sigma_heading_deg = sample.sigma_heading_deg;
  v.push_back(out);
  s.SamplePushed(sample.t_ns);
}

void Pipeline::PushRadarScan(int64_t t_ns, const RadarReturn* points, size_t num_points) {
  Impl& s = *impl_;
  if (num_points > 0 && points == nullptr) throw OptionsError("Pipeline::PushRadarScan: points is null");
  for (size_t i = 0; i < num_points; ++i) {
    const RadarReturn& p = points[i];
    if (!std::isfinite(p.x_m) || !std::isfinite(p.y_m) || !std::isfinite(p.z_m) ||
        !std::isfinite(p.doppler_mps) || !std::isfinite(p.snr_db)) {
      throw InputError("<stream>", 0,
                       "radar scan at t_ns " + std::to_string(t_ns) + ": return " + std::to_string(i) +
                           " has a non-finite value");
    }
  }
  std::lock_guard<std::mutex> lock(s.mu);
  s.RequireRunning("PushRadarScan");
  if (!s.flight.radar)
    throw OptionsError("Pipeline::PushRadarScan: the stream was started with has_radar = false");
  RadarSensor& r = *s.flight.radar;
  if (!r.scans.empty() && t_ns <= r.scans.back().t_ns) {
    throw InputError("<stream>", 0,
                     "radar scan at t_ns " + std::to_string(t_ns) + " is not after the previous one (t_ns " +
                         std::to_string(r.scans.back().t_ns) + ")");
  }
  s.last_radar_t_ns = t_ns;
  s.SamplePushed(t_ns);
  if (num_points == 0) return;  // nothing to record (the format has one row per return)
  const size_t stored = s.radar_store.num_points();
  if (stored + num_points > UINT32_MAX) throw InputError("<stream>", 0, "too many radar returns");
  std::vector<RadarPoint> returns(num_points);
  for (size_t i = 0; i < num_points; ++i) {
    const RadarReturn& p = points[i];
    returns[i] = {p.x_m, p.y_m, p.z_m, p.doppler_mps, p.snr_db};
  }
  RadarScan scan;
  scan.t_ns = t_ns;
  scan.begin = static_cast<uint32_t>(s.radar_store.Append(std::move(returns)));
  scan.end = static_cast<uint32_t>(scan.begin + num_points);
  r.scans.push_back(scan);
}

void Pipeline::PushFrame(int64_t t_ns, const std::string& image_path) {
  Impl& s = *impl_;
  std::lock_guard<std::mutex> frame_lock(s.frame_mu);
  size_t index = 0;
  const int64_t t = s.NextFrameTime(t_ns, &index);
  ImageHeader header;
  if (std::string e = ReadImageHeader(image_path, &header); !e.empty()) throw InputError(image_path, 0, e);
  if (header.width != s.config.camera.width || header.height != s.config.camera.height) {
    throw InputError(image_path, 0,
                     "frame is " + std::to_string(header.width) + "x" + std::to_string(header.height) +
                         ", the camera is " + std::to_string(s.config.camera.width) + "x" +
                         std::to_string(s.config.camera.height));
  }
  std::string ext = LowerExtension(image_path);
  if (ext == ".jpeg") ext = ".jpg";
  if (ext != ".jpg" && ext != ".png") ext = ".jpg";  // header said JPEG or PNG; keep a readable name
  const std::string name = FrameFileName(index, ext);
  const std::string dst = s.frames_dir + "/" + name;
  std::error_code ec;
  fs::remove(dst, ec);
  fs::create_hard_link(image_path, dst, ec);
  if (ec) {
    ec.clear();
    fs::copy_file(image_path, dst + ".tmp", fs::copy_options::overwrite_existing, ec);
    if (!ec) fs::rename(dst + ".tmp", dst, ec);
    if (ec)
      throw InputError(image_path, 0, "cannot copy the frame into " + s.frames_dir + ": " + ec.message());
  }
  s.FrameAccepted(t);
  {
    // Frames join the flight in push order: after the spooled pixel frames.
    std::unique_lock<std::mutex> lock(s.mu);
    s.spool_space.wait(lock, [&] { return s.spool.empty() && !s.spool_busy; });
  }
  s.AppendFrame(t, name);
}

void Pipeline::PushFramePixels(int64_t t_ns, const uint8_t* pixels, int width, int height,
                               size_t stride_bytes, PixelFormat format) {
  Impl& s = *impl_;
  if (pixels == nullptr) throw OptionsError("Pipeline::PushFramePixels: pixels is null");
  std::lock_guard<std::mutex> frame_lock(s.frame_mu);
  size_t index = 0;
  const int64_t t = s.NextFrameTime(t_ns, &index);
  if (width != s.config.camera.width || height != s.config.camera.height) {
    throw InputError("<stream>", 0,
                     "frame at t_ns " + std::to_string(t_ns) + " is " + std::to_string(width) + "x" +
                         std::to_string(height) + ", the camera is " + std::to_string(s.config.camera.width) +
                         "x" + std::to_string(s.config.camera.height));
  }
  int channels = 3, code = -1;
  switch (format) {
    case PixelFormat::kGray8:
      channels = 1;
      break;
    case PixelFormat::kBgr8:
      channels = 3;
      break;
    case PixelFormat::kRgb8:
      channels = 3;
      code = cv::COLOR_RGB2BGR;
      break;
    case PixelFormat::kRgba8:
      channels = 4;
      code = cv::COLOR_RGBA2BGR;
      break;
    case PixelFormat::kBgra8:
      channels = 4;
      code = cv::COLOR_BGRA2BGR;
      break;
  }
  if (stride_bytes < static_cast<size_t>(width) * channels) {
    throw OptionsError("Pipeline::PushFramePixels: stride_bytes " + std::to_string(stride_bytes) +
                       " < width * channels");
  }
  const cv::Mat view(height, width, CV_8UC(channels), const_cast<uint8_t*>(pixels), stride_bytes);
  cv::Mat out;  // a fresh buffer: never convert in place in the caller's pixels
  if (code >= 0) {
    cv::cvtColor(view, out, code);
  } else {
    out = view;
  }
  const std::string ext = s.config.encode_png ? ".png" : ".jpg";
  Impl::SpoolItem item;
  item.t_ns = t;
  item.name = FrameFileName(index, ext);
  // Our own copy (cvtColor made one); the spooler thread encodes it.
  item.pixels = code >= 0 ? out : out.clone();
  {
    std::unique_lock<std::mutex> lock(s.mu);
    s.spool_space.wait(lock, [&] { return s.spool.size() < Impl::kMaxSpooled || s.stop_spooler; });
    if (s.stop_spooler)
      throw OptionsError("Pipeline::PushFramePixels: no stream is running (call Start first)");
    s.spool.push_back(std::move(item));
  }
  s.FrameAccepted(t);
  s.wake_spooler.notify_all();
}

StreamStatus Pipeline::Status() const {
  const Impl& s = *impl_;
  std::lock_guard<std::mutex> lock(s.mu);
  StreamStatus st;
  st.running = s.running;
  st.frames = static_cast<int>(s.flight.cam.frames.size());
  st.imu_samples = s.imu_store.size();
  st.gnss_samples = s.flight.gnss.samples.size();
  if (s.flight.radar) {
    st.radar_scans = s.flight.radar->scans.size();
    st.radar_points = s.radar_store.num_points();
  }
  st.previews = s.previews;
  st.last_preview_error = s.last_preview_error;
  st.frames_extracted = s.frames_extracted;
  st.extract_cpu_s = s.extract_cpu_s;
  st.last_extract_error = s.last_extract_error;
  st.provisional_passes = s.provisional_done;
  st.last_provisional_error = s.last_provisional_error;
  return st;
}

Result Pipeline::Finish() {
  Impl& s = *impl_;
  Timer timer;
  {
    std::lock_guard<std::mutex> lock(s.mu);
    s.RequireRunning("Finish");
  }
  std::lock_guard<std::mutex> frame_lock(s.frame_mu);  // no frame half pushed
  // The spill files (and the radar returns in memory) go on every way out.
  // Each way out has joined the threads that use them by then: the
  // provisional worker (StopAll or the wait below) and the feature reader
  // (its guard is declared later, so destroyed first).
  struct RemoveSpillsOnExit {
    Impl& s;
    ~RemoveSpillsOnExit() {
      s.radar_store.Remove();
      s.imu_store.Remove();
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
      s.spill.Remove();
      s.pair_spill.Remove();
#endif
    }
  } spill_guard{s};
  s.StopWorker();  // preview and extractor; later pushes throw OptionsError
  s.DrainSpooler();
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  const pipeline::PipelineOptions p = ToPipelineOptions(s.options);
  if (std::string e = p.Validate(); !e.empty()) {
    s.StopAll();
    s.running = false;
    throw OptionsError(e);
  }
  // "assemble": the features of the frames the extractor did not reach,
  // extracted in parallel now (the flight itself is in memory: no folder is
  // written or read back).
  Timer assemble_timer;
  const double assemble_cpu0 = ProcessCpuSeconds();
  std::string spool_error;
  Flight rest;
  std::vector<size_t> missing;
  {
    std::lock_guard<std::mutex> lock(s.mu);
    spool_error = s.spool_error;
    rest.cam = s.flight.cam;
    rest.cam.frames.clear();
    if (s.config.extract_while_streaming) {
      for (size_t i = 0; i < s.features.size(); ++i) {
        if (!s.features[i].done) {
          missing.push_back(i);
          rest.cam.frames.push_back(s.flight.cam.frames[i]);
        }
      }
    }
  }
  std::vector<feature::FeatureSet> extracted;
  try {
    if (!spool_error.empty())
      throw std::runtime_error("stream: a frame could not be written: " + spool_error);
    if (!missing.empty()) {
      const int saved_threads = omp_get_max_threads();
      if (p.threads > 0) omp_set_num_threads(p.threads);
      try {
        extracted = feature::ExtractFlightFeatures(rest, p.features);
      } catch (...) {
        omp_set_num_threads(saved_threads);
        throw;
      }
      omp_set_num_threads(saved_threads);
    }
  } catch (...) {
    s.StopAll();
    std::lock_guard<std::mutex> lock(s.mu);
    s.running = false;
    throw;
  }
  const StageTiming assemble{"assemble", assemble_timer.ElapsedSeconds(),
                             ProcessCpuSeconds() - assemble_cpu0};

  // The provisional worker: the checkpoints this frame count makes due
  // (those with settle_frames frames after them), then it returns; a pass
  // that would not be used is abandoned.
  Timer wait_timer;
  const double wait_cpu0 = ProcessCpuSeconds();
  {
    std::lock_guard<std::mutex> lock(s.mu);
    for (size_t k = 0; k < missing.size(); ++k) {
      s.AddResident(Impl::FeatureBytes(extracted[k]));
      s.features[missing[k]].features = std::move(extracted[k]);
      s.features[missing[k]].done = true;
    }
    s.finishing = true;
    const int frames = static_cast<int>(s.flight.cam.frames.size());
    if (s.computing > 0 && s.computing + s.config.provisional_settle_frames > frames) s.cancel_pass = true;
  }
  s.wake_provisional.notify_all();
  if (s.provisional.joinable()) s.provisional.join();
  const StageTiming wait{"provisional", wait_timer.ElapsedSeconds(), ProcessCpuSeconds() - wait_cpu0};

  Flight flight;
  std::vector<FeatureSlot> slots;
  std::vector<Result::ProvisionalPass> passes;
  std::vector<std::optional<Rigid3d>> warm;
  int previews = 0;
  double extract_cpu_s = 0;
  int live = 0;
  size_t resident_max = 0, pass_max = 0;
  int spilled = 0;
  std::string spill_warning;
  pipeline::PairMatchCache matched_pairs;  // of the used passes
  {
    std::lock_guard<std::mutex> lock(s.mu);
    flight = std::move(s.flight);
    s.flight = Flight();
    slots = std::move(s.features);
    s.features.clear();
    previews = s.previews;
    extract_cpu_s = s.extract_cpu_s;
    live = s.frames_extracted;
    resident_max = s.feature_bytes_resident_max;
    pass_max = s.feature_bytes_pass_max;
    spilled = s.frames_spilled;
    spill_warning = s.spill_error;
    s.feature_bytes_resident = 0;
    passes = std::move(s.used_passes);
    warm = std::move(s.used_poses);
    s.pending.reset();
    matched_pairs = std::move(s.match_cache);
    s.match_cache.clear();
    s.running = false;
  }
  std::unique_ptr<ortho::OrthoTileCache> cache = std::move(s.tile_cache);
  if (flight.cam.frames.empty()) {
    throw InputError("<stream>", 0, "no frame was pushed");
  }
  // The radar returns: the resident scans' copied, the spilled ones' read
  // back (every thread has stopped), then the store emptied and its file
  // removed. The batch stages take the flight with all its returns, as a
  // flight folder's.
  const size_t radar_resident_max = s.radar_store.resident_points_max();
  const size_t radar_spilled = s.radar_store.spilled_scans();
  const std::string radar_spill_error = s.radar_store.spill_error();
  // Bounded (hold_fixed_recent_frames): the passes' kept grid, updated with
  // the final fusion, reads the scans it grids from the store instead.
  const bool bounded = s.config.hold_fixed_recent_frames > 0;
  const Timer radar_read_timer;
  if (flight.radar && !bounded) {
    flight.radar = s.radar_store.Range(*flight.radar, flight.radar->scans, 0, flight.radar->scans.size());
    s.radar_store.Remove();
  }
  const double radar_read_s = radar_read_timer.ElapsedSeconds();
  // The IMU samples: all of them (the resident ones and the spilled ones,
  // CRC checked) for the batch fusion, then the store emptied.
  const size_t imu_resident_max = s.imu_store.resident_max();
  const size_t imu_spilled = s.imu_store.spilled();
  const std::string imu_spill_error = s.imu_store.spill_error();
  const Timer imu_read_timer;
  flight.imu.samples = s.imu_store.Range();
  s.imu_store.Remove();
  const double imu_read_s = imu_read_timer.ElapsedSeconds();
  api::KeptRadarGrid::UpdateReport grid_report;
  const pipeline::RadarTerrainFn kept_terrain = bounded ? s.PassGridTerrain(p.terrain, &grid_report, "kept radar grid of the passes") : nullptr;
  // The features: resident ones moved, spilled ones read back (every
  // thread has stopped: the file is Finish's alone) on a helper thread while
  // this one builds the survey (fuse, terrain: no features needed), then the
  // file removed. A 300-frame road flight, 236 frames spilled: 69 ms of
  // reading at load 7, behind ~1 s of fuse + terrain.
  std::vector<feature::FeatureSet> features;
  double spill_read_s = 0;
  std::exception_ptr spill_read_error;
  std::thread spill_reader;
  struct JoinOnExit {
    std::thread& t;
    ~JoinOnExit() {
      if (t.joinable()) t.join();
    }
  } spill_reader_guard{spill_reader};
  if (s.config.extract_while_streaming) {
    features.resize(slots.size());
    auto unspill = [&] {
      const Timer t;
      try {
        for (size_t i = 0; i < slots.size(); ++i) {
          features[i] = slots[i].spilled ? s.spill.Read(slots[i].entry) : std::move(slots[i].features);
        }
      } catch (...) {
        spill_read_error = std::current_exception();
      }
      spill_read_s = t.ElapsedSeconds();
    };
    if (spilled > 0) {
      spill_reader = std::thread(unspill);
    } else {
      unspill();
    }
  }
  auto join_spill_reader = [&] {
    if (spill_reader.joinable()) spill_reader.join();
    s.spill.Remove();
    slots.clear();
    slots.shrink_to_fit();
  };

  pipeline::PipelineReport report;
  report.input = s.flight_dir;
  pipeline::PipelineOptions run = p;
  if (cache) {
    run.ortho.tile_cache = cache.get();
    run.ortho.tile_cache_tolerance_gsd = s.config.tile_tolerance_gsd;
    run.ortho.tile_cache_gain_tolerance = s.config.tile_gain_tolerance;
  }
  std::optional<Flight> recording;
  if (s.config.keep_flight_folder) recording = flight;
  pipeline::Survey survey = [&] {
    try {
      return pipeline::FlightSurvey(std::move(flight), run, &report, kept_terrain);
    } catch (...) {
      join_spill_reader();
      throw;
    }
  }();
  join_spill_reader();
  s.radar_store.Remove();
  if (spill_read_error) std::rethrow_exception(spill_read_error);
  if (spilled == 0) spill_read_s = 0;
  survey.precomputed_features = std::move(features);
  survey.known_world_from_cam = std::move(warm);
  survey.hold_fixed_recent_frames = s.config.hold_fixed_recent_frames;
  survey.decoded_frames = std::move(s.decoded);  // the extractor has stopped
  s.decoded_order.clear();
  if (!matched_pairs.empty()) {
    survey.matched_pairs = &matched_pairs;
    survey.match_reuse_tolerance_px = s.config.match_reuse_tolerance_px;
  }
  if (!spill_warning.empty()) report.warnings.push_back("stream: " + spill_warning);
  if (!radar_spill_error.empty()) report.warnings.push_back("stream: " + radar_spill_error);
  if (!imu_spill_error.empty()) report.warnings.push_back("stream: " + imu_spill_error);
  if (!s.pair_spill_error.empty()) report.warnings.push_back("stream: " + s.pair_spill_error);
  int warm_started = 0;
  for (const auto& k : survey.known_world_from_cam) warm_started += k ? 1 : 0;
  // The survey is given up: its features are freed once the SfM has them.
  Result r = ToResult(pipeline::RunSurvey(std::move(survey), s.config.output_dir, run, std::move(report)),
                      s.config.output_dir);
  if (recording) WriteFlight(*recording, s.flight_dir);  // StreamConfig::keep_flight_folder
  r.stages.insert(r.stages.begin(), wait);
  r.stages.insert(r.stages.begin(), assemble);
  r.frames_extracted_live = live;
  r.stream_extract_cpu_s = extract_cpu_s;
  r.provisional_passes = std::move(passes);
  r.finish_wait_s = wait.wall_s;
  r.stream_feature_bytes_resident_max = resident_max;
  r.stream_feature_bytes_pass_max = pass_max;
  r.stream_feature_frames_spilled = spilled;
  r.stream_feature_spill_read_s = spill_read_s;
  r.stream_radar_points_resident_max = radar_resident_max;
  r.stream_radar_scans_spilled = radar_spilled;
  r.stream_radar_read_s = radar_read_s;
  r.stream_imu_samples_resident_max = imu_resident_max;
  r.stream_imu_samples_spilled = imu_spilled;
  r.stream_imu_read_s = imu_read_s;
  r.stream_imu_samples_pass_max = s.imu_pass_max;
  r.stream_match_cache_bytes = matched_pairs.AllResidentBytes();
  r.stream_match_cache_bytes_resident_max = s.pair_cache_bytes_max;
  r.stream_match_pairs_spilled = matched_pairs.num_spilled();
  r.stream_match_spill_file_bytes = s.pair_spill.size();
  r.stream_match_spill_read_s = s.pair_spill_read_s;
  r.frames_warm_started = warm_started;
#else
  {
    std::lock_guard<std::mutex> lock(s.mu);
    s.running = false;
  }
  s.StopAll();
  Result r = RunBatch(s.options, s.flight_dir, s.config.output_dir);  // throws: no pipeline module
  int previews = 0;
#endif
  r.num_previews = previews;
  r.finish_wall_s = timer.ElapsedSeconds();
  return r;
}

}  // namespace orthofuse
