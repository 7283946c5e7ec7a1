/* The C API from C11: error codes and messages on every error path, and a
 * successful batch run and stream (when the pipeline module is built).
 *   c_api_test FLIGHT_DIR OUT_DIR        exit 0 = all checks passed */
#define _POSIX_C_SOURCE 199309L /* nanosleep */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "orthofuse/orthofuse_c.h"

static int g_failures = 0;

#define CHECK(cond)                                                            \
  do {                                                                         \
    if (!(cond)) {                                                             \
      fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond); \
      ++g_failures;                                                            \
    }                                                                          \
  } while (0)

/* The status is `want` and the message contains `needle`. */
#define CHECK_ERROR(call, want, needle)                                                       \
  do {                                                                                        \
    orthofuse_status st_ = (call);                                                            \
    const char* msg_ = orthofuse_last_error(p);                                               \
    if (st_ != (want) || strstr(msg_, (needle)) == NULL) {                                    \
      fprintf(stderr, "%s:%d: %s -> %s '%s', want %s with '%s'\n", __FILE__, __LINE__, #call, \
              orthofuse_status_name(st_), msg_, orthofuse_status_name(want), (needle));       \
      ++g_failures;                                                                           \
    }                                                                                         \
  } while (0)

static int g_progress_calls = 0;
static void OnProgress(void* user, const char* stage, double fraction, const char* message,
                       const char* preview_path) {
  (void)stage;
  (void)fraction;
  (void)message;
  (void)preview_path;
  ++*(int*)user;
}

static int FileExists(const char* path) {
  struct stat s;
  return stat(path, &s) == 0;
}

#ifdef ORTHOFUSE_API_HAVE_PIPELINE
/* Opens flight_dir/sensor/data.csv and skips its header line. */
static FILE* OpenCsv(const char* flight_dir, const char* sensor) {
  char path[4096], line[512];
  snprintf(path, sizeof path, "%s/%s/data.csv", flight_dir, sensor);
  FILE* f = fopen(path, "r");
  if (f != NULL && fgets(line, sizeof line, f) == NULL) {
    fclose(f);
    return NULL;
  }
  return f;
}

/* Pushes a flight folder's samples and frames into the running stream the
 * way a ground station would: every IMU, GNSS and radar sample (radar rows
 * grouped into scans by timestamp), then the frames by file path. Returns
 * the number of calls that failed (their messages printed). */
static int ReplayFlightFromC(orthofuse_pipeline* p, const char* flight_dir) {
  int failed = 0;
  char line[512];
  FILE* f = OpenCsv(flight_dir, "imu0");
  if (f == NULL) return 1;
  while (fgets(line, sizeof line, f)) {
    long long t;
    double g[3], a[3];
    if (sscanf(line, "%lld,%lf,%lf,%lf,%lf,%lf,%lf", &t, &g[0], &g[1], &g[2], &a[0], &a[1], &a[2]) != 7) continue;
    failed += orthofuse_push_imu(p, (int64_t)t, g, a) != ORTHOFUSE_OK;
  }
  fclose(f);
  if ((f = OpenCsv(flight_dir, "gnss0")) == NULL) return failed + 1;
  while (fgets(line, sizeof line, f)) {
    long long t;
    double lat, lon, h, sig[3], heading, sigma_heading;
    int fix;
    if (sscanf(line, "%lld,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%d", &t, &lat, &lon, &h, &sig[0], &sig[1], &sig[2], &heading,
               &sigma_heading, &fix) != 10)
      continue;
    failed += orthofuse_push_gnss(p, (int64_t)t, lat, lon, h, sig, heading, sigma_heading, fix) != ORTHOFUSE_OK;
  }
  fclose(f);
  if ((f = OpenCsv(flight_dir, "radar0")) == NULL) return failed + 1;
  float* scan = NULL;
  size_t n = 0, cap = 0;
  long long scan_t = -1;
  for (;;) {
    long long t = -1;
    float v[5];
    const int more = fgets(line, sizeof line, f) != NULL;
    if (more && sscanf(line, "%lld,%f,%f,%f,%f,%f", &t, &v[0], &v[1], &v[2], &v[3], &v[4]) != 6) continue;
    if ((!more || t != scan_t) && n > 0) {
      failed += orthofuse_push_radar_scan(p, (int64_t)scan_t, scan, n) != ORTHOFUSE_OK;
      n = 0;
    }
    if (!more) break;
    scan_t = t;
    if (n == cap) {
      cap = cap ? 2 * cap : 256;
      scan = (float*)realloc(scan, cap * 5 * sizeof(float));
      if (scan == NULL) return failed + 1;
    }
    memcpy(scan + 5 * n++, v, sizeof v);
  }
  free(scan);
  fclose(f);
  if ((f = OpenCsv(flight_dir, "cam0")) == NULL) return failed + 1;
  while (fgets(line, sizeof line, f)) {
    long long t;
    char name[256], path[4096];
    if (sscanf(line, "%lld,%255[^\r\n]", &t, name) != 2) continue;
    snprintf(path, sizeof path, "%s/cam0/data/%s", flight_dir, name);
    if (orthofuse_push_frame(p, (int64_t)t, path) != ORTHOFUSE_OK) {
      fprintf(stderr, "push_frame %s: %s\n", path, orthofuse_last_error(p));
      ++failed;
    }
  }
  fclose(f);
  return failed;
}
#endif

int main(int argc, char** argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: c_api_test FLIGHT_DIR OUT_DIR\n");
    return 2;
  }
  const char* flight = argv[1];
  const char* out = argv[2];
  char path[4096];

  CHECK(strcmp(orthofuse_version(), "0.1.0") == 0);
  CHECK(strcmp(orthofuse_status_name(ORTHOFUSE_ERROR_INPUT), "input error") == 0);

  /* NULL handles and arguments. */
  orthofuse_pipeline* p = NULL;
  CHECK_ERROR(orthofuse_set_threads(NULL, 1), ORTHOFUSE_ERROR_NULL, "NULL");
  CHECK_ERROR(orthofuse_run(NULL, flight, out), ORTHOFUSE_ERROR_NULL, "p is NULL");
  orthofuse_pipeline_destroy(NULL);

  p = orthofuse_pipeline_create();
  CHECK(p != NULL);
  CHECK_ERROR(orthofuse_run(p, NULL, out), ORTHOFUSE_ERROR_NULL, "input_dir");

  /* Options: bad values rejected by name, good ones accepted. */
  CHECK_ERROR(orthofuse_set_threads(p, -2), ORTHOFUSE_ERROR_OPTIONS, "threads");
  CHECK_ERROR(orthofuse_set_gsd_m(p, -1.0), ORTHOFUSE_ERROR_OPTIONS, "gsd_m");
  CHECK_ERROR(orthofuse_set_matcher(p, "magic"), ORTHOFUSE_ERROR_OPTIONS, "matcher");
  CHECK_ERROR(orthofuse_set_features(p, "surf"), ORTHOFUSE_ERROR_OPTIONS, "features");
  CHECK_ERROR(orthofuse_set_max_features(p, 0), ORTHOFUSE_ERROR_OPTIONS, "max_features");
  CHECK(orthofuse_set_threads(p, 0) == ORTHOFUSE_OK);
  CHECK(strcmp(orthofuse_last_error(p), "") == 0); /* cleared by a success */
  CHECK(orthofuse_set_seed(p, 7) == ORTHOFUSE_OK);
  CHECK(orthofuse_set_matcher(p, "bf") == ORTHOFUSE_OK);
  CHECK(orthofuse_set_max_features(p, 1500) == ORTHOFUSE_OK);
  CHECK(orthofuse_set_progress(p, OnProgress, &g_progress_calls) == ORTHOFUSE_OK);

  /* Bad input: a missing flight folder is an error, not a crash. */
  snprintf(path, sizeof path, "%s/no_such_flight", out);
  CHECK(orthofuse_run(p, path, out) != ORTHOFUSE_OK);
  CHECK(strlen(orthofuse_last_error(p)) > 0);

  /* Streaming: calls out of order, bad config, bad samples. */
  const double gyro[3] = {0, 0, 0}, accel[3] = {0, 0, 9.81}, sigma[3] = {0.02, 0.02, 0.03};
  CHECK_ERROR(orthofuse_push_imu(p, 1, gyro, accel), ORTHOFUSE_ERROR_OPTIONS, "no stream");
  CHECK_ERROR(orthofuse_stream_finish(p), ORTHOFUSE_ERROR_OPTIONS, "no stream");
  orthofuse_stream_config config;
  orthofuse_stream_config_init(&config);
  CHECK(config.body_from_cam[0] == 1.0 && config.body_from_cam[1] == 0.0 && config.imu_rate_hz == 200);
  CHECK(config.decode_ahead_frames == 40 && config.decode_ahead_max_mb == 256 && config.provisional_sfm == 0 && config.provisional_every_frames == 12 &&
        config.resident_feature_frames == 64 && config.resident_pair_frames == 64 &&
        config.hold_fixed_recent_frames == 0);
  CHECK_ERROR(orthofuse_stream_start(p, &config), ORTHOFUSE_ERROR_NULL, "output_dir");
  config.output_dir = out;
  CHECK_ERROR(orthofuse_stream_start(p, &config), ORTHOFUSE_ERROR_OPTIONS, "camera.width");
  snprintf(path, sizeof path, "%s/no_such_flight", out);
  CHECK_ERROR(orthofuse_stream_start_from_flight(p, path, out), ORTHOFUSE_ERROR_INPUT, "no_such_flight");

  snprintf(path, sizeof path, "%s/stream_c", out);
  CHECK(orthofuse_stream_start_from_flight(p, flight, path) == ORTHOFUSE_OK);
  CHECK_ERROR(orthofuse_stream_start_from_flight(p, flight, path), ORTHOFUSE_ERROR_OPTIONS,
              "already running");
  CHECK_ERROR(orthofuse_set_threads(p, 1), ORTHOFUSE_ERROR_OPTIONS, "stream is running");
  CHECK(orthofuse_push_imu(p, 1000, gyro, accel) == ORTHOFUSE_OK);
  CHECK_ERROR(orthofuse_push_imu(p, 1000, gyro, accel), ORTHOFUSE_ERROR_INPUT, "not after");
  const double bad_accel[3] = {0, NAN, 9.81};
  CHECK_ERROR(orthofuse_push_imu(p, 2000, gyro, bad_accel), ORTHOFUSE_ERROR_INPUT, "non-finite");
  CHECK(orthofuse_push_gnss(p, 1000, 45.05, 7.6, 320.0, sigma, NAN, NAN, 4) == ORTHOFUSE_OK);
  CHECK_ERROR(orthofuse_push_gnss(p, 2000, 45.05, 7.6, 320.0, sigma, NAN, NAN, 9), ORTHOFUSE_ERROR_INPUT,
              "fix 9");
  const float radar[10] = {1, 2, 40, 0.5f, 20, -1, 3, 41, 0.2f, 18};
  CHECK(orthofuse_push_radar_scan(p, 1500, radar, 2) == ORTHOFUSE_OK);
  CHECK_ERROR(orthofuse_push_radar_scan(p, 1500, radar, 2), ORTHOFUSE_ERROR_INPUT, "not after");
  CHECK_ERROR(orthofuse_push_frame(p, 3000, "/nonexistent.jpg"), ORTHOFUSE_ERROR_INPUT, "/nonexistent.jpg");
  {
    static uint8_t pixels[360 * 640 * 3];
    memset(pixels, 128, sizeof pixels);
    CHECK_ERROR(orthofuse_push_frame_pixels(p, 3000, pixels, 640, 360, 640 * 3, 2), ORTHOFUSE_ERROR_OPTIONS,
                "channels");
    CHECK(orthofuse_push_frame_pixels(p, 3000, pixels, 640, 360, 640 * 3, 3) == ORTHOFUSE_OK);
    CHECK_ERROR(orthofuse_push_frame_pixels(p, 4000, pixels, 320, 360, 640 * 3, 3), ORTHOFUSE_ERROR_INPUT,
                "320x360");
  }
  /* The pixel frame is written by the stream's spooler thread; it counts once written. */
  for (int i = 0; i < 3000 && orthofuse_stream_frames(p) < 1; ++i) {
    const struct timespec ms = {0, 1000000};
    nanosleep(&ms, NULL);
  }
  CHECK(orthofuse_stream_frames(p) == 1);
  snprintf(path, sizeof path, "%s/stream_c/stream/flight/cam0/data/000000.png", out);
  CHECK(FileExists(path));
  /* Far too little data: finish fails with a message (and the stream is over). */
  CHECK(orthofuse_stream_finish(p) != ORTHOFUSE_OK);
  CHECK(strlen(orthofuse_last_error(p)) > 0);
  CHECK_ERROR(orthofuse_push_imu(p, 5000, gyro, accel), ORTHOFUSE_ERROR_OPTIONS, "no stream");

  /* A successful batch run on the sample flight. */
  orthofuse_result r;
  CHECK(orthofuse_get_result(p, &r) == ORTHOFUSE_OK);
  CHECK(r.num_frames == 0 && strcmp(r.ortho_path, "") == 0); /* none yet */
  snprintf(path, sizeof path, "%s/batch", out);
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  g_progress_calls = 0;
  if (orthofuse_run(p, flight, path) != ORTHOFUSE_OK) {
    fprintf(stderr, "run failed: %s\n", orthofuse_last_error(p));
    ++g_failures;
  } else {
    CHECK(orthofuse_get_result(p, &r) == ORTHOFUSE_OK);
    CHECK(r.num_frames == 24);
    CHECK(r.num_registered >= 20);
    CHECK(r.ortho_width > 0 && r.ortho_height > 0);
    CHECK(r.ortho_epsg == 32632);
    CHECK(FileExists(r.ortho_path));
    CHECK(g_progress_calls > 0);
    printf("c_api_test: batch run: %zu of %zu frames registered, ortho %dx%d px, %.2f s\n", r.num_registered,
           r.num_frames, r.ortho_width, r.ortho_height, r.total_wall_s);
  }

  /* The same flight streamed from C: the batch's registration, and the
   * stream's figures (the sample's 742 radar scans exceed the default
   * window of 600: the oldest went to the spill file). */
  const size_t batch_registered = r.num_registered;
  snprintf(path, sizeof path, "%s/stream_ok", out);
  CHECK(orthofuse_stream_start_from_flight(p, flight, path) == ORTHOFUSE_OK);
  CHECK(ReplayFlightFromC(p, flight) == 0);
  CHECK(orthofuse_stream_frames(p) == 24);
  if (orthofuse_stream_finish(p) != ORTHOFUSE_OK) {
    fprintf(stderr, "stream finish failed: %s\n", orthofuse_last_error(p));
    ++g_failures;
  } else {
    CHECK(orthofuse_get_result(p, &r) == ORTHOFUSE_OK);
    CHECK(r.num_frames == 24);
    CHECK(r.num_registered == batch_registered);
    CHECK(FileExists(r.ortho_path));
    CHECK(r.finish_wall_s > 0);
    CHECK(r.finish_wait_s >= 0 && r.finish_wait_s <= r.finish_wall_s);
    CHECK(r.frames_extracted_live >= 0 && r.frames_extracted_live <= 24);
    CHECK(r.stream_feature_bytes_resident_max > 24 * 1000);
    CHECK(r.stream_feature_frames_spilled == 0); /* 24 frames: within the default window of 64 */
    CHECK(r.stream_radar_scans_spilled == 742 - 600);
    CHECK(r.stream_radar_points_resident_max > 0 && r.stream_radar_points_resident_max < 43911);
    /* The pass at 12 frames used (at 18): its pairs cached, none older than the default 64 frames. */
    CHECK(r.stream_match_cache_bytes > 0 && r.stream_match_pairs_spilled == 0);
    CHECK(r.stream_match_cache_bytes_resident_max == r.stream_match_cache_bytes);
    snprintf(path, sizeof path, "%s/stream_ok/stream/radar.spill", out);
    CHECK(!FileExists(path)); /* removed by finish */
    printf("c_api_test: stream: %zu of %zu frames registered (batch %zu), finish %.2f s, radar %zu returns resident "
           "at most, %zu scans spilled\n",
           r.num_registered, r.num_frames, batch_registered, r.finish_wall_s, r.stream_radar_points_resident_max,
           r.stream_radar_scans_spilled);
  }
#else
  CHECK_ERROR(orthofuse_run(p, flight, path), ORTHOFUSE_ERROR_RUNTIME, "without the pipeline");
#endif
  orthofuse_pipeline_destroy(p);

  if (g_failures) {
    fprintf(stderr, "c_api_test: %d check(s) failed\n", g_failures);
    return 1;
  }
  printf("c_api_test: all checks passed\n");
  return 0;
}
