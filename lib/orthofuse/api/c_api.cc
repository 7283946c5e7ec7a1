// The C API (orthofuse/orthofuse_c.h) over orthofuse::Pipeline. Every entry
// point catches every exception (Guard) and turns it into a status code and
// the thread-local last-error message.
#include <cmath>
#include <exception>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "orthofuse/orthofuse.h"
#include "orthofuse/orthofuse_c.h"
#include "orthofuse/util/error.h"

struct orthofuse_pipeline {
  orthofuse::Options options;
  orthofuse_progress_fn progress_fn = nullptr;
  void* progress_user = nullptr;
  std::unique_ptr<orthofuse::Pipeline> stream;  // the running stream, if any
  bool has_result = false;
  orthofuse::Result result;
};

namespace {

thread_local std::string g_last_error;

orthofuse_status Fail(orthofuse_status status, const std::string& message) {
  g_last_error = message;
  return status;
}

template <typename F>
orthofuse_status Guard(F&& body) {
  try {
    body();
    g_last_error.clear();
    return ORTHOFUSE_OK;
  } catch (const orthofuse::OptionsError& e) {
    return Fail(ORTHOFUSE_ERROR_OPTIONS, e.what());
  } catch (const orthofuse::InputError& e) {
    return Fail(ORTHOFUSE_ERROR_INPUT, e.what());
  } catch (const std::bad_alloc&) {
    return Fail(ORTHOFUSE_ERROR_RUNTIME, "out of memory");
  } catch (const std::exception& e) {
    return Fail(ORTHOFUSE_ERROR_RUNTIME, e.what());
  } catch (...) {
    return Fail(ORTHOFUSE_ERROR_INTERNAL, "unknown exception");
  }
}

#define ORTHOFUSE_C_REQUIRE(ptr) \
  if ((ptr) == nullptr) return Fail(ORTHOFUSE_ERROR_NULL, std::string(__func__) + ": " #ptr " is NULL")

// Applies a changed option if the whole set still checks.
template <typename F>
orthofuse_status SetOption(orthofuse_pipeline* p, const char* func, F&& change) {
  ORTHOFUSE_C_REQUIRE(p);
  if (p->stream) return Fail(ORTHOFUSE_ERROR_OPTIONS, std::string(func) + ": a stream is running");
  orthofuse::Options o = p->options;
  change(o);
  if (std::string e = o.Check(); !e.empty())
    return Fail(ORTHOFUSE_ERROR_OPTIONS, std::string(func) + ": " + e);
  p->options = o;
  g_last_error.clear();
  return ORTHOFUSE_OK;
}

orthofuse::Options OptionsWithProgress(const orthofuse_pipeline* p) {
  orthofuse::Options o = p->options;
  if (p->progress_fn) {
    const orthofuse_progress_fn fn = p->progress_fn;
    void* user = p->progress_user;
    o.progress = [fn, user](const orthofuse::Progress& pr) {
      fn(user, pr.stage.c_str(), pr.fraction, pr.message.c_str(), pr.preview_path.c_str());
    };
  }
  return o;
}

orthofuse::Transform ToTransform(const double m[16]) {
  orthofuse::Transform t;
  for (int i = 0; i < 16; ++i) t.m[i] = m[i];
  return t;
}

}  // namespace

extern "C" {

const char* orthofuse_status_name(orthofuse_status status) {
  switch (status) {
    case ORTHOFUSE_OK:
      return "OK";
    case ORTHOFUSE_ERROR_OPTIONS:
      return "options error";
    case ORTHOFUSE_ERROR_INPUT:
      return "input error";
    case ORTHOFUSE_ERROR_RUNTIME:
      return "runtime error";
    case ORTHOFUSE_ERROR_NULL:
      return "null argument";
    case ORTHOFUSE_ERROR_INTERNAL:
      return "internal error";
  }
  return "unknown status";
}

const char* orthofuse_version(void) { return orthofuse::VersionString(); }

orthofuse_pipeline* orthofuse_pipeline_create(void) {
  try {
    return new orthofuse_pipeline();
  } catch (...) {
    g_last_error = "out of memory";
    return nullptr;
  }
}

void orthofuse_pipeline_destroy(orthofuse_pipeline* p) {
  try {
    delete p;  // ~Pipeline stops a running stream's worker
  } catch (...) {
  }
}

const char* orthofuse_last_error(const orthofuse_pipeline*) { return g_last_error.c_str(); }

orthofuse_status orthofuse_set_threads(orthofuse_pipeline* p, int threads) {
  return SetOption(p, __func__, [&](orthofuse::Options& o) { o.threads = threads; });
}
orthofuse_status orthofuse_set_seed(orthofuse_pipeline* p, uint64_t seed) {
  return SetOption(p, __func__, [&](orthofuse::Options& o) { o.seed = seed; });
}
orthofuse_status orthofuse_set_gsd_m(orthofuse_pipeline* p, double gsd_m) {
  return SetOption(p, __func__, [&](orthofuse::Options& o) { o.gsd_m = gsd_m; });
}
orthofuse_status orthofuse_set_epsg(orthofuse_pipeline* p, int epsg) {
  return SetOption(p, __func__, [&](orthofuse::Options& o) { o.epsg = epsg; });
}
orthofuse_status orthofuse_set_matcher(orthofuse_pipeline* p, const char* matcher) {
  ORTHOFUSE_C_REQUIRE(matcher);
  return SetOption(p, __func__, [&](orthofuse::Options& o) { o.matcher = matcher; });
}
orthofuse_status orthofuse_set_features(orthofuse_pipeline* p, const char* features) {
  ORTHOFUSE_C_REQUIRE(features);
  return SetOption(p, __func__, [&](orthofuse::Options& o) { o.features = features; });
}
orthofuse_status orthofuse_set_max_features(orthofuse_pipeline* p, int max_features) {
  return SetOption(p, __func__, [&](orthofuse::Options& o) { o.max_features = max_features; });
}
orthofuse_status orthofuse_set_write_ortho(orthofuse_pipeline* p, int write_ortho) {
  return SetOption(p, __func__, [&](orthofuse::Options& o) { o.write_ortho = write_ortho != 0; });
}
orthofuse_status orthofuse_set_progress(orthofuse_pipeline* p, orthofuse_progress_fn fn, void* user) {
  ORTHOFUSE_C_REQUIRE(p);
  if (p->stream) return Fail(ORTHOFUSE_ERROR_OPTIONS, "orthofuse_set_progress: a stream is running");
  p->progress_fn = fn;
  p->progress_user = user;
  g_last_error.clear();
  return ORTHOFUSE_OK;
}

orthofuse_status orthofuse_run(orthofuse_pipeline* p, const char* input_dir, const char* output_dir) {
  ORTHOFUSE_C_REQUIRE(p);
  ORTHOFUSE_C_REQUIRE(input_dir);
  ORTHOFUSE_C_REQUIRE(output_dir);
  if (p->stream) return Fail(ORTHOFUSE_ERROR_OPTIONS, "orthofuse_run: a stream is running (finish it first)");
  return Guard([&] {
    orthofuse::Pipeline pipeline(OptionsWithProgress(p));
    orthofuse::Result r = pipeline.Run(input_dir, output_dir);
    p->result = std::move(r);
    p->has_result = true;
  });
}

orthofuse_status orthofuse_get_result(const orthofuse_pipeline* p, orthofuse_result* out) {
  ORTHOFUSE_C_REQUIRE(p);
  ORTHOFUSE_C_REQUIRE(out);
  static const orthofuse::Result kEmpty;
  const orthofuse::Result& r = p->has_result ? p->result : kEmpty;
  out->output_dir = r.output_dir.c_str();
  out->ortho_path = r.ortho_path.c_str();
  out->dtm_path = r.dtm_path.c_str();
  out->trajectory_path = r.trajectory_path.c_str();
  out->report_path = r.report_path.c_str();
  out->num_frames = r.num_frames;
  out->num_registered = r.num_registered;
  out->num_points3D = r.num_points3D;
  out->reprojection_rmse_px = r.reprojection_rmse_px;
  out->ortho_gsd_m = r.ortho_gsd_m;
  out->ortho_epsg = r.ortho_epsg;
  out->ortho_width = r.ortho_width;
  out->ortho_height = r.ortho_height;
  out->total_wall_s = r.total_wall_s;
  out->total_cpu_s = r.total_cpu_s;
  out->finish_wall_s = r.finish_wall_s;
  out->num_previews = r.num_previews;
  out->frames_extracted_live = r.frames_extracted_live;
  out->num_provisional_passes = static_cast<int>(r.provisional_passes.size());
  out->frames_warm_started = r.frames_warm_started;
  out->tiles_reused = r.tiles_reused;
  out->tiles_rendered = r.tiles_rendered;
  out->finish_wait_s = r.finish_wait_s;
  out->stream_extract_cpu_s = r.stream_extract_cpu_s;
  out->stream_feature_bytes_resident_max = r.stream_feature_bytes_resident_max;
  out->stream_feature_frames_spilled = r.stream_feature_frames_spilled;
  out->stream_radar_points_resident_max = r.stream_radar_points_resident_max;
  out->stream_radar_scans_spilled = r.stream_radar_scans_spilled;
  out->stream_match_cache_bytes = r.stream_match_cache_bytes;
  out->stream_match_cache_bytes_resident_max = r.stream_match_cache_bytes_resident_max;
  out->stream_match_pairs_spilled = r.stream_match_pairs_spilled;
  out->num_warnings = r.warnings.size();
  g_last_error.clear();
  return ORTHOFUSE_OK;
}

const char* orthofuse_result_warning(const orthofuse_pipeline* p, size_t i) {
  if (p == nullptr || !p->has_result || i >= p->result.warnings.size()) return nullptr;
  return p->result.warnings[i].c_str();
}

void orthofuse_stream_config_init(orthofuse_stream_config* config) {
  if (config == nullptr) return;
  const orthofuse::StreamConfig d;
  *config = orthofuse_stream_config{};
  config->output_dir = nullptr;
  config->work_dir = nullptr;
  config->has_origin = 0;
  for (int i = 0; i < 16; ++i) {
    config->body_from_cam[i] = d.camera.body_from_cam.m[i];
    config->body_from_radar[i] = d.radar.body_from_radar.m[i];
  }
  config->camera_rate_hz = d.camera.rate_hz;
  config->camera_time_offset_ns = d.camera.time_offset_ns;
  config->imu_rate_hz = d.imu.rate_hz;
  config->gyro_noise_density = d.imu.gyro_noise_density;
  config->gyro_random_walk = d.imu.gyro_random_walk;
  config->accel_noise_density = d.imu.accel_noise_density;
  config->accel_random_walk = d.imu.accel_random_walk;
  config->gnss_rate_hz = d.gnss.rate_hz;
  config->antenna_baseline_m = d.gnss.antenna_baseline_m;
  config->has_radar = 0;
  config->radar_rate_hz = d.radar.rate_hz;
  config->fov_azimuth_deg = d.radar.fov_azimuth_deg;
  config->fov_elevation_deg = d.radar.fov_elevation_deg;
  config->min_range_m = d.radar.min_range_m;
  config->max_range_m = d.radar.max_range_m;
  config->resident_radar_scans = d.resident_radar_scans;
  config->resident_imu_seconds = d.resident_imu_seconds;
  config->preview_every_frames = d.preview_every_frames;
  config->preview_gsd_m = d.preview_gsd_m;
  config->preview_agl_m = d.preview_agl_m;
  config->extract_while_streaming = d.extract_while_streaming ? 1 : 0;
  config->provisional_every_frames = d.provisional_every_frames;
  config->provisional_settle_frames = d.provisional_settle_frames;
  config->provisional_sfm = d.provisional_sfm ? 1 : 0;
  config->decode_ahead_frames = d.decode_ahead_frames;
  config->decode_ahead_max_mb = d.decode_ahead_max_mb;
  config->resident_feature_frames = d.resident_feature_frames;
  config->resident_pair_frames = d.resident_pair_frames;
  config->match_reuse_tolerance_px = d.match_reuse_tolerance_px;
  config->ortho_tile_cache = d.ortho_tile_cache ? 1 : 0;
  config->tile_tolerance_gsd = d.tile_tolerance_gsd;
  config->tile_gain_tolerance = d.tile_gain_tolerance;
  config->hold_fixed_recent_frames = d.hold_fixed_recent_frames;
  config->keep_flight_folder = d.keep_flight_folder ? 1 : 0;
}

static orthofuse_status StartStream(orthofuse_pipeline* p, const orthofuse::StreamConfig& config) {
  if (p->stream) return Fail(ORTHOFUSE_ERROR_OPTIONS, "orthofuse_stream_start: a stream is already running");
  return Guard([&] {
    auto pipeline = std::make_unique<orthofuse::Pipeline>(OptionsWithProgress(p));
    pipeline->Start(config);
    p->stream = std::move(pipeline);
  });
}

orthofuse_status orthofuse_stream_start(orthofuse_pipeline* p, const orthofuse_stream_config* c) {
  ORTHOFUSE_C_REQUIRE(p);
  ORTHOFUSE_C_REQUIRE(c);
  ORTHOFUSE_C_REQUIRE(c->output_dir);
  orthofuse::StreamConfig s;
  s.output_dir = c->output_dir;
  s.work_dir = c->work_dir ? c->work_dir : "";
  s.has_origin = c->has_origin != 0;
  s.origin_latitude_deg = c->origin_latitude_deg;
  s.origin_longitude_deg = c->origin_longitude_deg;
  s.origin_height_m = c->origin_height_m;
  s.camera.width = c->width;
  s.camera.height = c->height;
  s.camera.fx = c->fx;
  s.camera.fy = c->fy;
  s.camera.cx = c->cx;
  s.camera.cy = c->cy;
  s.camera.k1 = c->k1;
  s.camera.k2 = c->k2;
  s.camera.p1 = c->p1;
  s.camera.p2 = c->p2;
  s.camera.body_from_cam = ToTransform(c->body_from_cam);
  s.camera.rate_hz = c->camera_rate_hz;
  s.camera.time_offset_ns = c->camera_time_offset_ns;
  s.imu.rate_hz = c->imu_rate_hz;
  s.imu.gyro_noise_density = c->gyro_noise_density;
  s.imu.gyro_random_walk = c->gyro_random_walk;
  s.imu.accel_noise_density = c->accel_noise_density;
  s.imu.accel_random_walk = c->accel_random_walk;
  s.gnss.rate_hz = c->gnss_rate_hz;
  for (int i = 0; i < 3; ++i) s.gnss.lever_arm_m[i] = c->lever_arm_m[i];
  s.gnss.antenna_baseline_m = c->antenna_baseline_m;
  s.has_radar = c->has_radar != 0;
  s.radar.body_from_radar = ToTransform(c->body_from_radar);
  s.radar.rate_hz = c->radar_rate_hz;
  s.radar.fov_azimuth_deg = c->fov_azimuth_deg;
  s.radar.fov_elevation_deg = c->fov_elevation_deg;
  s.radar.min_range_m = c->min_range_m;
  s.radar.max_range_m = c->max_range_m;
  s.resident_radar_scans = c->resident_radar_scans;
  s.resident_imu_seconds = c->resident_imu_seconds;
  s.preview_every_frames = c->preview_every_frames;
  s.preview_gsd_m = c->preview_gsd_m;
  s.preview_agl_m = c->preview_agl_m;
  s.extract_while_streaming = c->extract_while_streaming != 0;
  s.provisional_every_frames = c->provisional_every_frames;
  s.provisional_settle_frames = c->provisional_settle_frames;
  s.provisional_sfm = c->provisional_sfm != 0;
  s.decode_ahead_frames = c->decode_ahead_frames;
  s.decode_ahead_max_mb = c->decode_ahead_max_mb;
  s.resident_feature_frames = c->resident_feature_frames;
  s.resident_pair_frames = c->resident_pair_frames;
  s.match_reuse_tolerance_px = c->match_reuse_tolerance_px;
  s.ortho_tile_cache = c->ortho_tile_cache != 0;
  s.tile_tolerance_gsd = c->tile_tolerance_gsd;
  s.tile_gain_tolerance = c->tile_gain_tolerance;
  s.hold_fixed_recent_frames = c->hold_fixed_recent_frames;
  s.keep_flight_folder = c->keep_flight_folder != 0;
  return StartStream(p, s);
}

orthofuse_status orthofuse_stream_start_from_flight(orthofuse_pipeline* p, const char* flight_dir,
                                                    const char* output_dir) {
  ORTHOFUSE_C_REQUIRE(p);
  ORTHOFUSE_C_REQUIRE(flight_dir);
  ORTHOFUSE_C_REQUIRE(output_dir);
  orthofuse::StreamConfig s;
  if (orthofuse_status st = Guard([&] { s = orthofuse::StreamConfigFromFlight(flight_dir); });
      st != ORTHOFUSE_OK) {
    return st;
  }
  s.output_dir = output_dir;
  return StartStream(p, s);
}

#define ORTHOFUSE_C_REQUIRE_STREAM(p) \
  ORTHOFUSE_C_REQUIRE(p);             \
  if (!(p)->stream) return Fail(ORTHOFUSE_ERROR_OPTIONS, std::string(__func__) + ": no stream is running")

orthofuse_status orthofuse_push_imu(orthofuse_pipeline* p, int64_t t_ns, const double gyro_radps[3],
                                    const double accel_mps2[3]) {
  ORTHOFUSE_C_REQUIRE_STREAM(p);
  ORTHOFUSE_C_REQUIRE(gyro_radps);
  ORTHOFUSE_C_REQUIRE(accel_mps2);
  orthofuse::ImuReading r;
  r.t_ns = t_ns;
  for (int i = 0; i < 3; ++i) {
    r.gyro_radps[i] = gyro_radps[i];
    r.accel_mps2[i] = accel_mps2[i];
  }
  return Guard([&] { p->stream->PushImu(r); });
}

orthofuse_status orthofuse_push_gnss(orthofuse_pipeline* p, int64_t t_ns, double latitude_deg,
                                     double longitude_deg, double height_m, const double sigma_enu_m[3],
                                     double heading_deg, double sigma_heading_deg, int fix) {
  ORTHOFUSE_C_REQUIRE_STREAM(p);
  ORTHOFUSE_C_REQUIRE(sigma_enu_m);
  orthofuse::GnssReading g;
  g.t_ns = t_ns;
  g.latitude_deg = latitude_deg;
  g.longitude_deg = longitude_deg;
  g.height_m = height_m;
  for (int i = 0; i < 3; ++i) g.sigma_enu_m[i] = sigma_enu_m[i];
  g.heading_deg = heading_deg;
  g.sigma_heading_deg = sigma_heading_deg;
  g.fix = fix;
  return Guard([&] { p->stream->PushGnss(g); });
}

orthofuse_status orthofuse_push_radar_scan(orthofuse_pipeline* p, int64_t t_ns, const float* points,
                                           size_t num_points) {
  ORTHOFUSE_C_REQUIRE_STREAM(p);
  if (num_points > 0) ORTHOFUSE_C_REQUIRE(points);
  return Guard([&] {
    std::vector<orthofuse::RadarReturn> returns(num_points);
    for (size_t i = 0; i < num_points; ++i) {
      const float* v = points + 5 * i;
      returns[i] = {v[0], v[1], v[2], v[3], v[4]};
    }
    p->stream->PushRadarScan(t_ns, returns.data(), returns.size());
  });
}

orthofuse_status orthofuse_push_frame(orthofuse_pipeline* p, int64_t t_ns, const char* image_path) {
  ORTHOFUSE_C_REQUIRE_STREAM(p);
  ORTHOFUSE_C_REQUIRE(image_path);
  return Guard([&] { p->stream->PushFrame(t_ns, image_path); });
}

orthofuse_status orthofuse_push_frame_pixels(orthofuse_pipeline* p, int64_t t_ns, const uint8_t* pixels,
                                             int width, int height, size_t stride_bytes, int channels) {
  ORTHOFUSE_C_REQUIRE_STREAM(p);
  ORTHOFUSE_C_REQUIRE(pixels);
  orthofuse::PixelFormat format;
  switch (channels) {
    case 1:
      format = orthofuse::PixelFormat::kGray8;
      break;
    case 3:
      format = orthofuse::PixelFormat::kRgb8;
      break;
    case 4:
      format = orthofuse::PixelFormat::kRgba8;
      break;
    default:
      return Fail(ORTHOFUSE_ERROR_OPTIONS,
                  "orthofuse_push_frame_pixels: channels must be 1, 3 or 4, got " + std::to_string(channels));
  }
  return Guard([&] { p->stream->PushFramePixels(t_ns, pixels, width, height, stride_bytes, format); });
}

int orthofuse_stream_frames(const orthofuse_pipeline* p) {
  if (p == nullptr) return -1;
  if (!p->stream) return 0;
  try {
    return p->stream->Status().frames;
  } catch (...) {
    return -1;
  }
}

orthofuse_status orthofuse_stream_finish(orthofuse_pipeline* p) {
  ORTHOFUSE_C_REQUIRE_STREAM(p);
  std::unique_ptr<orthofuse::Pipeline> stream = std::move(p->stream);  // the stream is over either way
  return Guard([&] {
    orthofuse::Result r = stream->Finish();
    p->result = std::move(r);
    p->has_result = true;
  });
}

}  // extern "C"
