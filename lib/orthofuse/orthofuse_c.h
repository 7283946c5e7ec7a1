/* orthofuse C API: the C++ facade (orthofuse/orthofuse.h) behind opaque
 * handles, for ground-station software written in C or bound from other
 * languages (ctypes, cgo, P/Invoke). C99/C11; no exception crosses this
 * boundary: every call returns an orthofuse_status, and on failure
 * orthofuse_last_error(p) returns the message (file, line and problem for
 * bad input; the field for bad options).
 *
 *   orthofuse_pipeline* p = orthofuse_pipeline_create();
 *   orthofuse_set_gsd_m(p, 0.05);
 *   if (orthofuse_run(p, "flight/", "out/") != ORTHOFUSE_OK)
 *     fprintf(stderr, "%s\n", orthofuse_last_error(p));
 *   orthofuse_result r;
 *   orthofuse_get_result(p, &r);   (r.ortho_path, r.num_registered, ...)
 *   orthofuse_pipeline_destroy(p);
 *
 * Streaming: orthofuse_stream_start_from_flight (the sensor set-up of a
 * flight folder's sensor.yaml files) or orthofuse_stream_start (a filled
 * orthofuse_stream_config), then orthofuse_push_imu / _gnss / _radar_scan /
 * _frame / _frame_pixels from any threads, then orthofuse_stream_finish.
 *
 * Threads: one pipeline handle may be pushed to from several threads. The
 * last-error message is thread-local (like errno): it is the message of the
 * last call made by the calling thread, on any handle, and "" after a call
 * that succeeded; a failing push on one thread never overwrites another
 * thread's message. Strings in an orthofuse_result are owned by the handle
 * and valid until the next run / finish on that handle, or its destroy. */
#ifndef ORTHOFUSE_ORTHOFUSE_C_H_
#define ORTHOFUSE_ORTHOFUSE_C_H_

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum orthofuse_status {
  ORTHOFUSE_OK = 0,
  ORTHOFUSE_ERROR_OPTIONS = 1, /* bad option / config value or a call out of order */
  ORTHOFUSE_ERROR_INPUT = 2,   /* bad input data (file, line, problem in the message) */
  ORTHOFUSE_ERROR_RUNTIME = 3, /* I/O failure or a stage that could not proceed */
  ORTHOFUSE_ERROR_NULL = 4,    /* a required pointer argument was NULL */
  ORTHOFUSE_ERROR_INTERNAL = 5 /* anything else (a bug: please report the message) */
} orthofuse_status;

/* "OK", "options error", ... (static strings). */
const char* orthofuse_status_name(orthofuse_status status);
/* "0.1.0" */
const char* orthofuse_version(void);

typedef struct orthofuse_pipeline orthofuse_pipeline;

/* NULL only when out of memory. Options start at the C++ defaults. */
orthofuse_pipeline* orthofuse_pipeline_create(void);
/* Stops a running stream's worker; NULL is ignored. */
void orthofuse_pipeline_destroy(orthofuse_pipeline* p);
/* The message of the calling thread's last call ("" if it succeeded). Never
 * NULL. p is unused (kept for bindings that expect a handle argument). */
const char* orthofuse_last_error(const orthofuse_pipeline* p);

/* Options (orthofuse::Options; see orthofuse.h for defaults and units).
 * Setters validate the value and reject a bad one with
 * ORTHOFUSE_ERROR_OPTIONS (the option keeps its previous value). */
orthofuse_status orthofuse_set_threads(orthofuse_pipeline* p, int threads);
orthofuse_status orthofuse_set_seed(orthofuse_pipeline* p, uint64_t seed);
orthofuse_status orthofuse_set_gsd_m(orthofuse_pipeline* p, double gsd_m);
orthofuse_status orthofuse_set_epsg(orthofuse_pipeline* p, int epsg);
orthofuse_status orthofuse_set_matcher(orthofuse_pipeline* p, const char* matcher);   /* "bf", "flann", ... */
orthofuse_status orthofuse_set_features(orthofuse_pipeline* p, const char* features); /* "orb", "sift" */
orthofuse_status orthofuse_set_max_features(orthofuse_pipeline* p, int max_features);
orthofuse_status orthofuse_set_write_ortho(orthofuse_pipeline* p, int write_ortho); /* 0 / 1 */

/* Progress: stage name, fraction of the stage (0..1), message, and the
 * preview GeoTIFF path for stage "preview" ("" otherwise). Called on the
 * thread that runs the stage (previews: the stream's worker thread). The
 * strings are valid during the call only. NULL callback = none. */
typedef void (*orthofuse_progress_fn)(void* user, const char* stage, double fraction, const char* message,
                                      const char* preview_path);
orthofuse_status orthofuse_set_progress(orthofuse_pipeline* p, orthofuse_progress_fn fn, void* user);

/* Batch run: a flight folder or a folder of geotagged photos. */
orthofuse_status orthofuse_run(orthofuse_pipeline* p, const char* input_dir, const char* output_dir);

/* The result of the last successful orthofuse_run / orthofuse_stream_finish
 * (zeros and "" before one). */
typedef struct orthofuse_result {
  const char* output_dir;
  const char* ortho_path; /* "" when not written */
  const char* dtm_path;
  const char* trajectory_path;
  const char* report_path;
  size_t num_frames;
  size_t num_registered;
  size_t num_points3D;
  double reprojection_rmse_px;
  double ortho_gsd_m;
  int ortho_epsg;
  int ortho_width, ortho_height; /* px */
  double total_wall_s, total_cpu_s;
  double finish_wall_s; /* streaming: wall time of orthofuse_stream_finish, s */
  int num_previews;
  int frames_extracted_live; /* streaming: frames whose features were extracted during the stream */
  int num_provisional_passes;          /* streaming: provisional passes used by finish */
  int frames_warm_started;             /* streaming: finish's SfM frames started at the last pass's pose */
  size_t tiles_reused, tiles_rendered; /* streaming with the tile cache: finish's ortho tiles */
  /* Streaming (orthofuse::Result, docs/api.md "Stream memory"): finish's wait
   * for the provisional worker, the background extractor's CPU time, and
   * what the stream held in memory: the peak of its features (bytes) and
   * radar returns (count, 20 bytes each), the frames / radar scans whose
   * features / returns went to the work folder's spill files, and the pair
   * cache's bytes (as if all in memory), its resident peak and the pairs
   * whose matches were spilled (resident_pair_frames). */
  double finish_wait_s, stream_extract_cpu_s;
  size_t stream_feature_bytes_resident_max;
  int stream_feature_frames_spilled;
  size_t stream_radar_points_resident_max, stream_radar_scans_spilled;
  size_t stream_match_cache_bytes;
  size_t stream_match_cache_bytes_resident_max, stream_match_pairs_spilled;
  size_t num_warnings; /* orthofuse_result_warning(p, i) */
} orthofuse_result;
orthofuse_status orthofuse_get_result(const orthofuse_pipeline* p, orthofuse_result* out);
/* Warning i of the last result; NULL when i is out of range. */
const char* orthofuse_result_warning(const orthofuse_pipeline* p, size_t i);

/* Streaming. The config mirrors orthofuse::StreamConfig (4x4 row-major T_BS)
 * except for the camera mask and the frame encoding (PNG): a stream that
 * needs a mask starts from a flight folder whose cam0/sensor.yaml names it
 * (orthofuse_stream_start_from_flight). */
typedef struct orthofuse_stream_config {
  const char* output_dir; /* required */
  const char* work_dir;   /* NULL or "" = output_dir/stream */
  int has_origin;
  double origin_latitude_deg, origin_longitude_deg, origin_height_m;
  int width, height;
  double fx, fy, cx, cy, k1, k2, p1, p2;
  double body_from_cam[16];
  double camera_rate_hz;
  int64_t camera_time_offset_ns;
  double imu_rate_hz;
  double gyro_noise_density, gyro_random_walk, accel_noise_density, accel_random_walk;
  double gnss_rate_hz;
  double lever_arm_m[3];
  double antenna_baseline_m;
  int has_radar;
  double body_from_radar[16];
  double radar_rate_hz, fov_azimuth_deg, fov_elevation_deg, min_range_m, max_range_m;
  int resident_radar_scans; /* radar returns of the latest scans kept in memory, older spilled (default 600; 0 = all) */
  double resident_imu_seconds; /* IMU samples of the latest seconds kept in memory, older spilled; the passes fuse half of it (default 120; 0 = all) */
  int preview_every_frames; /* 0 = no preview */
  double preview_gsd_m;
  double preview_agl_m;
  int extract_while_streaming; /* 1 (default): features extracted as frames arrive; 0: in finish */
  int decode_ahead_frames;     /* the latest frames kept decoded for finish's ortho (default 40; 0 = off) */
  int decode_ahead_max_mb;     /* ... at most this many MB of them (default 256, >= 1) */
  int resident_feature_frames; /* features of the latest frames kept in memory, older spilled (default 64; 0 = all) */
  int resident_pair_frames;    /* the pair cache's matches of the latest frames kept in memory (default 64; 0 = all) */
  /* Provisional passes during the stream (StreamConfig::provisional_every_frames; 0 = none, else >= 4;
     only with extract_while_streaming), their settle lag (in [1, provisional_every_frames]), and the
     ortho tile cache they fill for finish (1 = on) with its tolerances (> 0). */
  int provisional_every_frames;
  int provisional_settle_frames;
  int provisional_sfm;             /* 0 (default): passes fuse, build the terrain and match only; 1: also SfM */
  double match_reuse_tolerance_px; /* finish reuses a pass's pair matches within this prior shift, >= 0 */
  int ortho_tile_cache;
  double tile_tolerance_gsd;  /* output px */
  double tile_gain_tolerance; /* relative */
  int hold_fixed_recent_frames; /* bounded finish: frames not tied to the latest N held at their pass poses (0 = off) */
  int keep_flight_folder;     /* 1: finish also writes the pushed samples as a flight folder in work_dir */
} orthofuse_stream_config;
/* Fills *config with the C++ defaults (identity transforms, no radar). */
void orthofuse_stream_config_init(orthofuse_stream_config* config);
orthofuse_status orthofuse_stream_start(orthofuse_pipeline* p, const orthofuse_stream_config* config);
/* The sensor set-up of flight_dir's sensor.yaml files, output to output_dir. */
orthofuse_status orthofuse_stream_start_from_flight(orthofuse_pipeline* p, const char* flight_dir,
                                                    const char* output_dir);
orthofuse_status orthofuse_push_imu(orthofuse_pipeline* p, int64_t t_ns, const double gyro_radps[3],
                                    const double accel_mps2[3]);
/* heading_deg / sigma_heading_deg: NAN when there is none; fix: NMEA GGA code. */
orthofuse_status orthofuse_push_gnss(orthofuse_pipeline* p, int64_t t_ns, double latitude_deg,
                                     double longitude_deg, double height_m, const double sigma_enu_m[3],
                                     double heading_deg, double sigma_heading_deg, int fix);
/* points: num_points x 5 floats (x, y, z [m, radar frame], doppler [m/s], snr [dB]). */
orthofuse_status orthofuse_push_radar_scan(orthofuse_pipeline* p, int64_t t_ns, const float* points,
                                           size_t num_points);
orthofuse_status orthofuse_push_frame(orthofuse_pipeline* p, int64_t t_ns, const char* image_path);
/* channels: 1 (grey), 3 (RGB) or 4 (RGBA); stride_bytes per row. */
orthofuse_status orthofuse_push_frame_pixels(orthofuse_pipeline* p, int64_t t_ns, const uint8_t* pixels,
                                             int width, int height, size_t stride_bytes, int channels);
/* Frames pushed so far (or -1 with p == NULL). */
int orthofuse_stream_frames(const orthofuse_pipeline* p);
orthofuse_status orthofuse_stream_finish(orthofuse_pipeline* p);

#ifdef __cplusplus
}
#endif

#endif /* ORTHOFUSE_ORTHOFUSE_C_H_ */
