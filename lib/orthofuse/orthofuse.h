// orthofuse: the public C++ API. A survey flight (a flight folder, a folder
// of geotagged photos, or sensor samples and frames pushed live) to a
// georeferenced orthophoto GeoTIFF.
//
// This header and orthofuse/util/error.h (the exceptions) are the whole
// embedding interface: plain structs and a pimpl facade, only the standard
// library (no Eigen, Ceres or OpenCV types). Link orthofuse::orthofuse
// (find_package(orthofuse) after `cmake --install`, see docs/api.md).
// C callers: orthofuse/orthofuse_c.h.
//
// Errors: the entry points throw
//   orthofuse::OptionsError  bad options / config / a call out of order (what() names the field);
//   orthofuse::InputError    bad input data (what() is "FILE:LINE: PROBLEM");
//   std::runtime_error       anything else (I/O failure, a stage that cannot proceed).
// Options::Check() and StreamConfig::Check() return "" when valid, else the
// problem; the entry points call them and throw OptionsError with that text.
//
// Batch:
//   orthofuse::Options options;                  // options.Check() == ""
//   options.gsd_m = 0.05;
//   options.progress = [](const orthofuse::Progress& p) { std::printf("%s %.0f%%\n", p.stage.c_str(), 100 *
//   p.fraction); }; orthofuse::Pipeline pipeline(options); orthofuse::Result r = pipeline.Run("flight/",
//   "out/");   // r.ortho_path = "out/ortho.tif"
//
// Streaming (samples and frames as they arrive, from any thread):
//   orthofuse::StreamConfig config = orthofuse::StreamConfigFromFlight("flight/");  // or fill it in
//   config.output_dir = "out/";
//   pipeline.Start(config);
//   pipeline.PushImu({t_ns, {wx, wy, wz}, {ax, ay, az}});   // any order across sensors,
//   pipeline.PushGnss(gnss);                                  // time order within one sensor
//   pipeline.PushRadarScan(t_ns, points.data(), points.size());
//   pipeline.PushFrame(t_ns, "/camera/000123.jpg");         // or PushFramePixels(...)
//   ...                                                      // progress: "preview" with preview_path
//   orthofuse::Result r = pipeline.Finish();                 // same outputs as Run on the same data
//
// What streaming does (see docs/api.md): samples are kept in memory (they
// are small: ~100 bytes per IMU / GNSS sample, 20 bytes per radar return);
// frames are kept as files (hard-linked, copied or encoded into
// <work_dir>/flight/cam0/data), never as decoded images. A background worker
// refreshes a coarse preview ortho (preview.tif: prior poses from the fusion
// of the samples so far, the radar DTM so far) every preview_every_frames
// frames. A second background thread extracts each frame's features as it
// arrives (extract_while_streaming). Finish() writes the assembled flight
// folder, extracts the frames the extractor had not reached and runs the
// rest of the batch pipeline (fusion, terrain, matching, SfM, DTM, ortho) on
// it with those features, so its outputs are those of Run on the same data.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "orthofuse/util/error.h"

namespace orthofuse {

// "0.1.0"
const char* VersionString();

// Progress of a run, sent at the start and end of every stage. Batch: on the
// thread that called Run / Finish. Streaming previews ("preview"): on the
// background worker thread; keep the callback short and thread-safe.
struct Progress {
  std::string stage;         // "read", "fuse", "terrain", "extract", "match", "sfm", "dtm", "ortho",
                             // "report"; streaming also "preview"
  int stage_index = 0;       // 0-based (preview: the preview's sequence number)
  int num_stages = 0;        // 0 for previews
  double fraction = 0;       // of this stage, 0..1
  double elapsed_s = 0;      // since Run / Start, s
  std::string message;       // one line
  std::string preview_path;  // "preview": the preview GeoTIFF just written, else ""
  int frames_received = 0;   // streaming: frames pushed so far
};
using ProgressCallback = std::function<void(const Progress&)>;

// The most used options of the pipeline; everything else keeps the library
// defaults (docs/api.md).
struct Options {
  int threads = 0;               // worker threads of every stage; 0 = all cores
  uint64_t seed = 1;             // seed of every randomised stage (same input + seed = same output)
  double gsd_m = 0.0;            // ortho pixel side, m; 0 = native (median ground footprint of a pixel)
  int epsg = 0;                  // ortho CRS; 0 = WGS84 / UTM zone of the flight origin
  std::string matcher = "bf";    // "bf", "flann" (prior-guided), "bf-noprior", "flann-noprior"
  int max_features = 2000;       // keypoints per frame, >= 1
  std::string features = "orb";  // "orb" or "sift"
  bool write_ortho = true;       // false: stop after the DTM (no ortho.tif)
  ProgressCallback progress;     // may be empty

  // "" if valid, else what is wrong (names the field).
  std::string Check() const;
};

// A 4x4 row-major rigid transform (p_to = T * p_from), like the flight
// format's T_BS.
struct Transform {
  double m[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
};

struct StageTiming {
  std::string name;
  double wall_s = 0;  // s
  double cpu_s = 0;   // process CPU time, all threads, s
};

// What a run produced. Paths are absolute; a path is "" when the file was not
// written (e.g. ortho_path with write_ortho = false).
struct Result {
  std::string output_dir;
  std::string ortho_path;       // RGBA GeoTIFF
  std::string dtm_path;         // float32 GeoTIFF, ellipsoidal heights
  std::string trajectory_path;  // TUM world_from_cam after SfM (ENU at the origin)
  std::string report_path;      // report.json
  std::string kind;             // "flight" or "photos"
  size_t num_frames = 0;
  size_t num_registered = 0;
  size_t num_points3D = 0;
  double reprojection_rmse_px = 0;
  double ortho_gsd_m = 0;
  int ortho_epsg = 0;
  int ortho_width = 0, ortho_height = 0;  // px
  double total_wall_s = 0;                // s
  double total_cpu_s = 0;                 // s
  std::vector<StageTiming> stages;
  std::vector<std::string> warnings;
  std::vector<std::string> outputs;  // files written, relative to output_dir
  // Streaming only: wall time of Finish() (last frame pushed -> result), s,
  // and the previews written during the stream.
  double finish_wall_s = 0;
  int num_previews = 0;
  // Streaming with extract_while_streaming: frames whose features were
  // extracted during the stream (the rest were extracted in Finish(), stage
  // "assemble"), and the CPU time that background extraction took, s.
  int frames_extracted_live = 0;
  double stream_extract_cpu_s = 0;
  // Streaming with provisional passes (StreamConfig::provisional_every_frames):
  // the passes used, in order (a pass started but not yet used when Finish()
  // was called is abandoned and not listed).
  struct ProvisionalPass {
    int frames = 0;           // the checkpoint: frames [0, frames)
    double wall_s = 0;        // the pass on the worker thread (reconstruction + tiles), s
    double cpu_s = 0;         // its CPU time (one thread), s
    double tiles_wall_s = 0;  // of wall_s, filling the tile cache, s
    int registered = 0;       // frames registered by its SfM
    int warm_started = 0;     // of them, started from the previous pass's pose
    int held_fixed = 0;       // of those, held at that pose (hold_fixed_recent_frames)
    // Frames whose pose settled (older than settle_frames, moved less than
    // tile_tolerance_gsd output px since the previous pass): the tiles only
    // they touch were rendered into the cache.
    int settled_frames = 0;
    size_t pairs_matched = 0, pairs_reused = 0;
    // Features it loaded (resident or spilled, StreamConfig::resident_feature_frames):
    // matching only, the frames of the pairs it matched; with SfM, all frames.
    int frames_loaded = 0;
    size_t feature_bytes_loaded = 0;
    size_t tiles_rendered = 0, tiles_reused = 0, tiles_skipped = 0;
    // Its radar terrain: a kept grid updated with the scans since the last
    // pass and the last 80 m of path before them, and each run of scans
    // whose poses this pass's fusion moved (with its own overlap): the
    // scans whose returns it gridded (counted once per window), of
    // radar_scans so far, and the moved ones.
    size_t radar_scans_gridded = 0, radar_scans = 0, radar_scans_regridded = 0;
    std::vector<StageTiming> stages;        // fuse, terrain, match, sfm, dtm, tiles (wall only)
    std::vector<Transform> world_from_cam;  // per frame of the checkpoint: SfM, else the prior
    // Its fusion (StreamConfig::resident_imu_seconds): the IMU samples it
    // fused (a window from a kept forward state, or all so far) and the
    // camera prior of each frame it matched with (before the window: the
    // last earlier pass's that had the frame in its window).
    size_t imu_samples_fused = 0;
    std::vector<Transform> prior_world_from_cam;
  };
  std::vector<ProvisionalPass> provisional_passes;
  double finish_wait_s = 0;     // of finish_wall_s: waiting for the provisional worker, s
  int frames_warm_started = 0;  // Finish()'s SfM: frames started at the last pass's pose
  int frames_held_fixed = 0;    // of them, held there (StreamConfig::hold_fixed_recent_frames)
  // Finish()'s ortho with the tile cache: tiles copied from it / rendered.
  size_t tiles_reused = 0, tiles_rendered = 0;
  // Streaming with extract_while_streaming: the peak bytes of features
  // (keypoints + descriptors) the stream held in memory (the resident window,
  // StreamConfig::resident_feature_frames, plus what Finish() extracted
  // itself), and, separately, the peak a provisional pass loaded for itself
  // (matching-only: the frames of the pairs it matched; SfM: all frames).
  // Finish() itself then holds all frames' features (its matching and SfM).
  size_t stream_feature_bytes_resident_max = 0;
  size_t stream_feature_bytes_pass_max = 0;
  int stream_feature_frames_spilled = 0;   // frames whose features went to the spill file
  // Finish() reading them back, s, on a helper thread while it fuses and
  // builds the terrain (on its critical path only when longer than those).
  double stream_feature_spill_read_s = 0;
  // The pair cache (the pairs the used provisional passes matched, for the
  // later passes and Finish() to reuse; docs/api.md "Stream memory"):
  // its bytes at Finish() as if every pair's matches were in memory (what
  // resident_pair_frames = 0 holds), the peak it held in memory (keys,
  // priors and match counts of all pairs, the matches of the resident
  // window's), the pairs whose matches went to the spill file
  // (StreamConfig::resident_pair_frames), the file's size, and the time
  // reading spilled matches back (SfM passes and Finish()'s match stage), s.
  size_t stream_match_cache_bytes = 0;
  size_t stream_match_cache_bytes_resident_max = 0;
  size_t stream_match_pairs_spilled = 0;
  size_t stream_match_spill_file_bytes = 0;
  double stream_match_spill_read_s = 0;
  // Radar returns in memory during the stream (StreamConfig::resident_radar_scans):
  // the peak count (20 bytes each), and the scans whose returns went to the
  // spill file (Finish() reads them back once).
  size_t stream_radar_points_resident_max = 0;
  size_t stream_radar_scans_spilled = 0;
  double stream_radar_read_s = 0;  // Finish() collecting them all (memory + spill file, CRC checked), s
  // IMU samples in memory during the stream (StreamConfig::resident_imu_seconds):
  // the peak count (56 bytes each), the samples spilled, Finish() reading
  // them all back (s), and the most IMU samples a provisional pass fused.
  size_t stream_imu_samples_resident_max = 0;
  size_t stream_imu_samples_spilled = 0;
  double stream_imu_read_s = 0;
  size_t stream_imu_samples_pass_max = 0;
};

// Sensor set-up of a stream: what the sensor.yaml files of a flight folder
// hold (docs/flight_format.md). Body frame = IMU frame.
struct StreamConfig {
  std::string output_dir;  // required; created if missing
  // Where the flight folder is assembled (frames, data.csv files); "" =
  // output_dir + "/stream". Must not be inside an input frame folder.
  std::string work_dir;
  std::string name = "stream";  // flight name (report.json)

  // Geodetic origin of the world frame (ENU); without one the first GNSS fix is used.
  bool has_origin = false;
  double origin_latitude_deg = 0, origin_longitude_deg = 0, origin_height_m = 0;  // WGS84, ellipsoidal

  struct Camera {
    int width = 0, height = 0;              // px
    double fx = 0, fy = 0, cx = 0, cy = 0;  // px
    double k1 = 0, k2 = 0, p1 = 0, p2 = 0;  // radial-tangential (OpenCV order)
    Transform body_from_cam;                // T_BS of cam0
    double rate_hz = 1.0;                   // nominal frame rate, Hz
    int64_t time_offset_ns = 0;             // added to PushFrame times, ns
    std::string mask_path;                  // 8-bit mask (0 = ignore pixel); "" = none
  } camera;
  struct Imu {
    double rate_hz = 200;                 // Hz
    double gyro_noise_density = 1.7e-4;   // rad/s/sqrt(Hz)
    double gyro_random_walk = 2.0e-5;     // rad/s^2/sqrt(Hz)
    double accel_noise_density = 2.0e-3;  // m/s^2/sqrt(Hz)
    double accel_random_walk = 3.0e-3;    // m/s^3/sqrt(Hz)
  } imu;
  struct Gnss {
    double rate_hz = 10;                // Hz
    double lever_arm_m[3] = {0, 0, 0};  // antenna position in the body frame, m
    double antenna_baseline_m = 0;      // dual-antenna baseline, m; 0 = unknown
  } gnss;
  bool has_radar = false;  // false: PushRadarScan is an error, the DTM is a plane
  struct Radar {
    Transform body_from_radar;      // T_BS of radar0
    double rate_hz = 10;            // Hz
    double fov_azimuth_deg = 120;   // full angle, deg
    double fov_elevation_deg = 60;  // full angle, deg
    double min_range_m = 0.5;       // m
    double max_range_m = 200;       // m
  } radar;

  // Preview ortho: refreshed every this many new frames (0 = no preview), at
  // this GSD (coarse: it is a quick look), into output_dir/preview.tif.
  int preview_every_frames = 10;  // frames, >= 0
  double preview_gsd_m = 0.5;     // m, > 0
  // Preview terrain without radar (or before the radar covers the frames): a
  // plane this far below the median camera height, m, > 0.
  double preview_agl_m = 50;
  // Frames pushed as pixels are encoded as PNG (lossless) or JPEG (quality 95).
  bool encode_png = true;
  // Extract the features of each frame on a background thread as it
  // arrives (the batch extraction, frame by frame: same features), so that
  // Finish() does not extract them. false: Finish() extracts every frame.
  bool extract_while_streaming = true;
  // The extractor thread also decodes each frame as Finish()'s ortho will
  // (full and 1/8 reduced) and keeps the latest this many full frames (and
  // 8x as many reduced copies, 1/64 of the bytes each): Finish()'s ortho and
  // its frame prefetch take them instead of decoding them again (the same
  // pixels, so the same output). Memory: width x height x 3 bytes per frame
  // (6.2 MB at 1080p), at most decode_ahead_max_mb in all (fewer frames
  // of larger cameras: 4K keeps 10). On the 84-frame 1080p flight Finish()
  // then decodes only the frames before the last strip, during its SfM
  // (docs/api.md). 0 = off; only with extract_while_streaming. >= 0.
  int decode_ahead_frames = 40;
  int decode_ahead_max_mb = 256;  // MB (2^20 bytes) of full frames kept, >= 1
  // Radar returns of the latest this many scans stay in memory; older
  // scans' go to one append-only spill file in work_dir (radar.spill,
  // written by PushRadarScan, deleted by Finish() and the destructor), read
  // back (page cache) by the preview's and the provisional passes' kept
  // radar grids (a window of recent scans; older ones only when the fusion
  // moved their poses) and once by Finish(). ~5 kB per scan on the
  // simulated flights (250 returns at 20 bytes), ~50 kB per second at 10 Hz:
  // the bulk of a stream's samples (docs/api.md "Stream memory"). 600 =
  // 60 s at 10 Hz. The result is the same bit for bit. 0 = keep all in
  // memory. >= 0.
  int resident_radar_scans = 600;
  // IMU samples during the stream: those of the latest resident_imu_seconds
  // of flight stay in memory; older ones go to one append-only spill file in
  // work_dir (imu.spill, blocks of 200 samples with a CRC-32 each, deleted
  // by Finish() and the destructor), read back once by Finish() (its fusion
  // runs over all the samples: the same result bit for bit). ~12 kB per
  // second at 200 Hz. With it, the provisional passes and the previews fuse
  // a window (fusion::WindowedFusion: restarted from a kept forward state at
  // least resident_imu_seconds / 2 before their last sample whose attitude
  // has settled, i.e. after the first turn; bit-exact with the full fusion
  // there); the frames before that keep the priors of the last fusion that
  // had them in its window (300-frame flight: within 0.01 mm / 0.003 deg of
  // Finish()'s; passes' fuse stage 0.33x; docs/api.md "Stream memory").
  // 0 = keep all in memory and fuse all the samples every time. >= 0.
  // With hold_fixed_recent_frames the passes fuse all the samples (read
  // back from the spill file), the previews a window.
  double resident_imu_seconds = 120;
  // Features of the frames extracted during the stream: the latest this many
  // frames' stay in memory; older ones go to one append-only spill file in
  // work_dir (features.spill, written by the extractor thread, deleted by
  // Finish() and the destructor), read back (page cache) by the provisional
  // passes (a matching-only pass loads the frames of the pairs it matches
  // now; an SfM pass all) and by Finish(). ORB: ~105 kB per 1080p frame, so
  // 3000 frames hold ~6.7 MB instead of ~315 MB. The result is the same bit
  // for bit. 0 = keep all in memory. >= 0.
  int resident_feature_frames = 64;
  // The pair cache of the provisional passes (the pairs they matched, which
  // the later passes and Finish() reuse): the matches of the pairs whose
  // later frame is among the latest this many frames of the last used pass
  // stay in memory; older pairs' go to one append-only spill file in
  // work_dir (pairs.spill, written and read by the provisional worker, read
  // by Finish()'s match stage, deleted by Finish() and the destructor),
  // leaving in memory their keys, priors and match counts (what a pass's
  // reuse decision reads: 168 B per pair). 1080p road flights: 11.4 kB per
  // frame in all (84 frames, 2 strips) to 20 kB (300 frames, 8 strips;
  // ~60 MB at 3000 frames), of which ~1.4 kB per frame stays. The result is
  // the same bit for bit. 0 = keep all in memory. >= 0.
  int resident_pair_frames = 64;
  // Provisional passes (only with extract_while_streaming: they use the
  // features extracted during the flight; off without it): a background worker
  // processes the flight so far at every multiple of this many frames: fuse,
  // terrain and matching of the pairs not matched yet (and, with
  // provisional_sfm, SfM warm-started from the previous pass, DTM and the
  // ortho tile cache), so that Finish() matches only the pairs of the last
  // frames (and, with provisional_sfm, starts its SfM from the last pass's
  // poses and its ortho from the tiles those passes rendered). 0 = no passes
  // (Finish() does everything). Checkpoint N uses frames [0, N) and the
  // samples up to 0.5 s after frame N-1; it is used (its pairs join the cache,
  // its tiles rendered, its poses the next start) once settle_frames more
  // frames have arrived, and Finish() waits for every pass so used, so the
  // result depends on the pushed data only, not on thread timing.
  // Default 12, matching only: on the 84-frame 1080p flight (docs/api.md)
  // the passes take 0.15-0.5 s each on one thread (their fuse and terrain are
  // over the flight so far: O(flight) per pass, ~4 s at 1000 frames, within
  // the 12 s that 12 frames take at real time), and Finish()'s matching drops
  // from all 560 pairs to the 117 of its last frames. With SfM, passes every
  // 12 frames made Finish() ~1 s slower (the wait for the last pass) and
  // saved nothing: the tile cache reuses no tile yet on that flight (the first
  // strip's poses move until the last strip ties them) and the warm start
  // leaves the global BA's cost. 12 is the smallest interval at which SfM
  // passes keep up at 4x real time.
  int provisional_every_frames = 12;  // frames, 0 or >= 4
  // A pass renders the ortho tiles that only frames at least this many frames
  // older than its checkpoint touch (their poses have settled), and is used
  // once this many frames have arrived after its checkpoint. In [1, provisional_every_frames].
  int provisional_settle_frames = 6;
  // What a pass does: true = fuse, terrain, matching of the new pairs, SfM,
  // DTM (and the tile cache); false = fuse, terrain and matching only (no
  // poses: no warm start, no tiles), a fraction of the cost, so that the
  // passes keep up and Finish() matches only the pairs of the last frames.
  bool provisional_sfm = false;
  // Finish() (and every pass) takes a pair a pass matched when neither
  // frame's prior has since moved by more than this (image px: the prior's
  // position change over the ground footprint of a pixel plus its rotation
  // change times the focal length, pipeline::PriorShiftPx); others are
  // matched again with the final priors. 0: only pairs whose priors are
  // exactly the final ones (the batch's matches, bit for bit). >= 0.
  double match_reuse_tolerance_px = 1.0;
  // The ortho tile cache (ortho/tile_cache.h) the passes fill and Finish()'s
  // ortho reuses: a tile is re-rendered when its content would move by more
  // than this many output pixels (pose or terrain change), or its frames'
  // illumination gains changed by more than tile_gain_tolerance (relative).
  bool ortho_tile_cache = false;
  double tile_tolerance_gsd = 0.2;     // output px, > 0
  double tile_gain_tolerance = 0.005;  // relative, > 0
  // Bounded passes and Finish() (needs provisional_sfm; meant with
  // ortho_tile_cache): > 0 holds the frames no longer tied to the latest
  // this many frames at their poses of the last pass, through the passes'
  // and Finish()'s global BAs (pipeline::FramesToHoldFixed: a known pose,
  // older than the latest hold_fixed_recent_frames, no verified pair with
  // one of them), and Finish() drapes the ortho on the passes' kept radar
  // grid (with its final fusion) instead of gridding every return again. So
  // the BA of a pass and of Finish() covers the frames still tied to the
  // end of the flight (the last strip and the one beside it), the held
  // frames keep their poses exactly and the tiles only they touch are
  // reused: Finish()'s cost follows that window, not the flight. The
  // result is no longer the batch's: a held frame misses the corrections
  // later strips would have brought (docs/api.md "Bounded Finish" gives
  // the differences measured). Its passes fuse all the IMU samples (see
  // resident_imu_seconds). 0 (default): every BA adjusts every frame and
  // Finish() re-grids the radar: the batch result. >= 0.
  int hold_fixed_recent_frames = 0;

  // Finish() also writes the pushed samples into work_dir/flight (the
  // flight folder format, next to the frames already there), after the
  // outputs: a recording of the stream. Off: the run uses the data in memory
  // and writes no sensor file.
  bool keep_flight_folder = false;

  // "" if valid, else what is wrong (names the field).
  std::string Check() const;
};

// The sensor set-up of a flight folder's sensor.yaml files (cam0, imu0,
// gnss0, radar0 if present; the origin of flight.yaml), output_dir empty.
// For replaying a recorded flight as a stream, and for tests. Throws
// InputError on a bad flight folder.
StreamConfig StreamConfigFromFlight(const std::string& flight_dir);

struct ImuReading {
  int64_t t_ns = 0;                  // common clock, ns
  double gyro_radps[3] = {0, 0, 0};  // angular rate, body frame, rad/s
  double accel_mps2[3] = {0, 0, 0};  // specific force, body frame, m/s^2
};

struct GnssReading {
  int64_t t_ns = 0;                                          // common clock, ns
  double latitude_deg = 0, longitude_deg = 0, height_m = 0;  // antenna, WGS84 ellipsoidal
  double sigma_enu_m[3] = {0, 0, 0};                         // 1-sigma east, north, up, m
  double heading_deg = 0;                                    // body x axis clockwise from north; NaN = none
  double sigma_heading_deg = 0;                              // deg; NaN = none
  int fix = 0;  // NMEA GGA: 0 none, 1 single, 2 DGPS, 4 RTK fixed, 5 RTK float
};

struct RadarReturn {
  float x_m = 0, y_m = 0, z_m = 0;  // radar frame (z = boresight), m
  float doppler_mps = 0;            // m/s
  float snr_db = 0;                 // dB
};

// Pixel layouts accepted by PushFramePixels (8 bits per channel).
enum class PixelFormat { kGray8, kRgb8, kBgr8, kRgba8, kBgra8 };

// Counters of a running stream (thread-safe snapshot).
struct StreamStatus {
  bool running = false;
  int frames = 0;
  size_t imu_samples = 0, gnss_samples = 0, radar_scans = 0, radar_points = 0;
  int previews = 0;                // previews written
  std::string last_preview_error;  // why the last preview attempt failed ("" = none)
  int frames_extracted = 0;        // frames whose features the background extractor has
  double extract_cpu_s = 0;        // CPU time of the background extractor so far, s
  std::string last_extract_error;  // the last frame it could not extract (Finish() retries it)
  int provisional_passes = 0;      // provisional passes completed (used or not yet)
  std::string last_provisional_error;  // why the last pass failed ("" = none; Finish() does not need it)
};

// The pipeline facade. One Pipeline runs one batch job or one stream at a
// time; Run / Start / Finish from one thread, Push* from any threads
// (serialised internally). Not copyable; movable.
class Pipeline {
 public:
  // Throws OptionsError if options.Check() fails.
  explicit Pipeline(Options options = {});
  ~Pipeline();  // a running stream is abandoned (its worker stopped), no outputs finalised
  Pipeline(Pipeline&&) noexcept;
  Pipeline& operator=(Pipeline&&) noexcept;
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  const Options& options() const;

  // Batch: a flight folder (has cam0/) or a folder of geotagged photos ->
  // output_dir (created). Throws OptionsError while a stream is running.
  Result Run(const std::string& input_dir, const std::string& output_dir);

  // Streaming. Start throws OptionsError on a bad config or if a stream is
  // running. Push* throw OptionsError before Start / after Finish, InputError
  // on a bad sample (non-finite value, time going backwards within the
  // sensor, a frame that is missing or has the wrong size).
  void Start(const StreamConfig& config);
  void PushImu(const ImuReading& sample);
  void PushGnss(const GnssReading& sample);
  void PushRadarScan(int64_t t_ns, const RadarReturn* points, size_t num_points);
  // A frame already on disk (JPEG / PNG of the configured size): hard-linked
  // (else copied) into the work folder; the caller may delete it afterwards.
  void PushFrame(int64_t t_ns, const std::string& image_path);
  // A frame in memory (width x height of the config, stride_bytes per row):
  // encoded on the calling thread into the work folder; not kept in memory.
  void PushFramePixels(int64_t t_ns, const uint8_t* pixels, int width, int height, size_t stride_bytes,
                       PixelFormat format);
  StreamStatus Status() const;
  // Stops the preview worker and the extractor (after its current frame),
  // writes the flight folder, extracts the frames not yet extracted and runs
  // the pipeline on it with the streamed features. Result::stages starts
  // with "assemble" (that folder + the remaining extraction). The stream is
  // over afterwards (also when this throws).
  Result Finish();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace orthofuse
