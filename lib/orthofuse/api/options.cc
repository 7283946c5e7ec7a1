// Options / StreamConfig checks, the conversions of convert.h, and
// StreamConfigFromFlight.
#include <Eigen/Core>
#include <cmath>
#include <string>

#include "orthofuse/api/convert.h"
#include "orthofuse/matching/matcher.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight_io.h"

#ifndef ORTHOFUSE_VERSION_STRING
#define ORTHOFUSE_VERSION_STRING "unknown"
#endif

namespace orthofuse {

const char* VersionString() { return ORTHOFUSE_VERSION_STRING; }

std::string Options::Check() const {
  if (threads < 0) return "Options.threads must be >= 0 (0 = all cores), got " + std::to_string(threads);
  if (!std::isfinite(gsd_m) || gsd_m < 0) return "Options.gsd_m must be finite and >= 0 m (0 = native)";
  if (epsg < 0 || epsg > 32767)
    return "Options.epsg must be 0 (UTM of the origin) or an EPSG code, got " + std::to_string(epsg);
  matching::MatcherKind kind;
  if (!matching::ParseMatcherKind(matcher, &kind)) {
    return "Options.matcher must be one of bf, flann, bf-noprior, flann-noprior, got '" + matcher + "'";
  }
  if (max_features < 1) return "Options.max_features must be >= 1, got " + std::to_string(max_features);
  if (features != "orb" && features != "sift") {
    return "Options.features must be 'orb' or 'sift', got '" + features + "'";
  }
  return "";
}

namespace {

std::string CheckTransform(const Transform& t, const std::string& field) {
  for (double v : t.m) {
    if (!std::isfinite(v)) return field + " has a non-finite entry";
  }
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) m(r, c) = t.m[4 * r + c];
  }
  Rigid3d out;
  if (!Rigid3dFromMatrix(m, &out, 1e-6)) {
    return field + " is not a rigid transform (rotation block orthonormal with det +1, last row 0 0 0 1)";
  }
  return "";
}

bool Positive(double v) { return std::isfinite(v) && v > 0; }

}  // namespace

std::string StreamConfig::Check() const {
  if (output_dir.empty()) return "StreamConfig.output_dir is empty";
  if (has_origin) {
    if (!std::isfinite(origin_latitude_deg) || std::abs(origin_latitude_deg) > 90) {
      return "StreamConfig.origin_latitude_deg must be within [-90, 90] deg";
    }
    if (!std::isfinite(origin_longitude_deg) || std::abs(origin_longitude_deg) > 180) {
      return "StreamConfig.origin_longitude_deg must be within [-180, 180] deg";
    }
    if (!std::isfinite(origin_height_m)) return "StreamConfig.origin_height_m is not finite";
  }
  const Camera& c = camera;
  if (c.width <= 0 || c.height <= 0) {
    return "StreamConfig.camera.width/height must be > 0 px, got " + std::to_string(c.width) + "x" +
           std::to_string(c.height);
  }
  if (!Positive(c.fx) || !Positive(c.fy)) return "StreamConfig.camera.fx/fy must be > 0 px";
  if (!std::isfinite(c.cx) || !std::isfinite(c.cy)) return "StreamConfig.camera.cx/cy must be finite";
  for (double k : {c.k1, c.k2, c.p1, c.p2}) {
    if (!std::isfinite(k)) return "StreamConfig.camera.k1/k2/p1/p2 must be finite";
  }
  if (!Positive(c.rate_hz)) return "StreamConfig.camera.rate_hz must be > 0 Hz";
  if (std::string e = CheckTransform(c.body_from_cam, "StreamConfig.camera.body_from_cam"); !e.empty())
    return e;
  if (!Positive(imu.rate_hz)) return "StreamConfig.imu.rate_hz must be > 0 Hz";
  for (double v :
       {imu.gyro_noise_density, imu.gyro_random_walk, imu.accel_noise_density, imu.accel_random_walk}) {
    if (!Positive(v)) return "StreamConfig.imu noise densities and random walks must be > 0";
  }
  if (!Positive(gnss.rate_hz)) return "StreamConfig.gnss.rate_hz must be > 0 Hz";
  for (double v : gnss.lever_arm_m) {
    if (!std::isfinite(v)) return "StreamConfig.gnss.lever_arm_m must be finite";
  }
  if (!std::isfinite(gnss.antenna_baseline_m) || gnss.antenna_baseline_m < 0) {
    return "StreamConfig.gnss.antenna_baseline_m must be >= 0 m";
  }
  if (has_radar) {
    if (std::string e = CheckTransform(radar.body_from_radar, "StreamConfig.radar.body_from_radar");
        !e.empty()) {
      return e;
    }
    if (!Positive(radar.rate_hz)) return "StreamConfig.radar.rate_hz must be > 0 Hz";
    if (!Positive(radar.fov_azimuth_deg) || radar.fov_azimuth_deg > 180 ||
        !Positive(radar.fov_elevation_deg) || radar.fov_elevation_deg > 180) {
      return "StreamConfig.radar.fov_azimuth_deg/fov_elevation_deg must be within (0, 180] deg";
    }
    if (!std::isfinite(radar.min_range_m) || radar.min_range_m < 0 || !std::isfinite(radar.max_range_m) ||
        radar.max_range_m <= radar.min_range_m) {
      return "StreamConfig.radar ranges must satisfy 0 <= min_range_m < max_range_m";
    }
  }
  if (preview_every_frames < 0) return "StreamConfig.preview_every_frames must be >= 0 (0 = no preview)";
  if (resident_radar_scans < 0) {
    return "StreamConfig.resident_radar_scans must be >= 0 (0 = keep all in memory), got " +
           std::to_string(resident_radar_scans);
  }
  if (!std::isfinite(resident_imu_seconds) || resident_imu_seconds < 0) {
    return "StreamConfig.resident_imu_seconds must be >= 0 (0 = keep all in memory), got " +
           std::to_string(resident_imu_seconds);
  }
  if (decode_ahead_frames < 0) {
    return "StreamConfig.decode_ahead_frames must be >= 0 (0 = off), got " +
           std::to_string(decode_ahead_frames);
  }
  if (decode_ahead_max_mb < 1) {
    return "StreamConfig.decode_ahead_max_mb must be >= 1 MB, got " + std::to_string(decode_ahead_max_mb);
  }
  if (resident_feature_frames < 0) {
    return "StreamConfig.resident_feature_frames must be >= 0 (0 = keep all in memory), got " +
           std::to_string(resident_feature_frames);
  }
  if (resident_pair_frames < 0) {
    return "StreamConfig.resident_pair_frames must be >= 0 (0 = keep all in memory), got " +
           std::to_string(resident_pair_frames);
  }
  if (!Positive(preview_gsd_m)) return "StreamConfig.preview_gsd_m must be > 0 m";
  if (!Positive(preview_agl_m)) return "StreamConfig.preview_agl_m must be > 0 m";
  if (provisional_every_frames != 0 && provisional_every_frames < 4) {
    return "StreamConfig.provisional_every_frames must be 0 (no provisional passes) or >= 4, got " +
           std::to_string(provisional_every_frames);
  }
  if (provisional_every_frames > 0 &&
      (provisional_settle_frames < 1 || provisional_settle_frames > provisional_every_frames)) {
    return "StreamConfig.provisional_settle_frames must be within [1, provisional_every_frames], got " +
           std::to_string(provisional_settle_frames);
  }
  if (!Positive(tile_tolerance_gsd)) return "StreamConfig.tile_tolerance_gsd must be > 0 output px";
  if (hold_fixed_recent_frames < 0) {
    return "StreamConfig.hold_fixed_recent_frames must be >= 0 (0 = off), got " +
           std::to_string(hold_fixed_recent_frames);
  }
  if (hold_fixed_recent_frames > 0 && (!provisional_sfm || provisional_every_frames == 0 || !extract_while_streaming)) {
    return "StreamConfig.hold_fixed_recent_frames needs provisional passes with SfM (provisional_sfm, "
           "provisional_every_frames > 0, extract_while_streaming)";
  }
  if (!(match_reuse_tolerance_px >= 0) || !std::isfinite(match_reuse_tolerance_px)) {
    return "StreamConfig.match_reuse_tolerance_px must be >= 0 px (0 = reuse only unchanged pairs)";
  }
  if (!Positive(tile_gain_tolerance)) return "StreamConfig.tile_gain_tolerance must be > 0";
  return "";
}

namespace api {

Rigid3d RigidFromTransform(const Transform& t, const std::string& field) {
  if (std::string e = CheckTransform(t, field); !e.empty()) throw OptionsError(e);
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) m(r, c) = t.m[4 * r + c];
  }
  Rigid3d out;
  Rigid3dFromMatrix(m, &out, 1e-6);
  return out;
}

Transform TransformFromRigid(const Rigid3d& r) {
  const Eigen::Matrix4d m = r.ToMatrix();
  Transform t;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) t.m[4 * i + j] = m(i, j);
  }
  return t;
}

Flight EmptyFlightFromConfig(const StreamConfig& config, const std::string& frames_dir) {
  Flight f;
  f.name = config.name;
  if (config.has_origin) {
    f.origin_hint =
        GeodeticPoint{config.origin_latitude_deg, config.origin_longitude_deg, config.origin_height_m};
  }
  f.notes = "assembled from a stream (orthofuse::Pipeline::Start / Push*)";
  const StreamConfig::Camera& c = config.camera;
  f.cam.model.width = c.width;
  f.cam.model.height = c.height;
  f.cam.model.fx = c.fx;
  f.cam.model.fy = c.fy;
  f.cam.model.cx = c.cx;
  f.cam.model.cy = c.cy;
  f.cam.model.k1 = c.k1;
  f.cam.model.k2 = c.k2;
  f.cam.model.p1 = c.p1;
  f.cam.model.p2 = c.p2;
  f.cam.body_from_cam = RigidFromTransform(c.body_from_cam, "StreamConfig.camera.body_from_cam");
  f.cam.rate_hz = c.rate_hz;
  f.cam.time_offset_ns = c.time_offset_ns;
  f.cam.mask_path = c.mask_path;
  f.cam.data_dir = frames_dir;
  f.imu.rate_hz = config.imu.rate_hz;
  f.imu.noise = {config.imu.gyro_noise_density, config.imu.gyro_random_walk, config.imu.accel_noise_density,
                 config.imu.accel_random_walk};
  f.gnss.rate_hz = config.gnss.rate_hz;
  f.gnss.lever_arm_m =
      Eigen::Vector3d(config.gnss.lever_arm_m[0], config.gnss.lever_arm_m[1], config.gnss.lever_arm_m[2]);
  f.gnss.antenna_baseline_m = config.gnss.antenna_baseline_m;
  if (config.has_radar) {
    RadarSensor r;
    r.body_from_radar =
        RigidFromTransform(config.radar.body_from_radar, "StreamConfig.radar.body_from_radar");
    r.rate_hz = config.radar.rate_hz;
    r.fov_azimuth_deg = config.radar.fov_azimuth_deg;
    r.fov_elevation_deg = config.radar.fov_elevation_deg;
    r.min_range_m = config.radar.min_range_m;
    r.max_range_m = config.radar.max_range_m;
    f.radar = std::move(r);
  }
  return f;
}

}  // namespace api

StreamConfig StreamConfigFromFlight(const std::string& flight_dir) {
  FlightReadOptions read;
  read.check_frames = false;
  const Flight f = ReadFlight(flight_dir, read);
  StreamConfig s;
  s.name = f.name;
  if (f.origin_hint) {
    s.has_origin = true;
    s.origin_latitude_deg = f.origin_hint->lat_deg;
    s.origin_longitude_deg = f.origin_hint->lon_deg;
    s.origin_height_m = f.origin_hint->height_m;
  }
  const CameraModel& m = f.cam.model;
  s.camera.width = m.width;
  s.camera.height = m.height;
  s.camera.fx = m.fx;
  s.camera.fy = m.fy;
  s.camera.cx = m.cx;
  s.camera.cy = m.cy;
  s.camera.k1 = m.k1;
  s.camera.k2 = m.k2;
  s.camera.p1 = m.p1;
  s.camera.p2 = m.p2;
  s.camera.body_from_cam = api::TransformFromRigid(f.cam.body_from_cam);
  s.camera.rate_hz = f.cam.rate_hz;
  s.camera.time_offset_ns = f.cam.time_offset_ns;
  s.camera.mask_path = f.cam.mask_path;
  s.imu.rate_hz = f.imu.rate_hz;
  s.imu.gyro_noise_density = f.imu.noise.gyro_noise_density;
  s.imu.gyro_random_walk = f.imu.noise.gyro_random_walk;
  s.imu.accel_noise_density = f.imu.noise.accel_noise_density;
  s.imu.accel_random_walk = f.imu.noise.accel_random_walk;
  s.gnss.rate_hz = f.gnss.rate_hz;
  for (int i = 0; i < 3; ++i) s.gnss.lever_arm_m[i] = f.gnss.lever_arm_m[i];
  s.gnss.antenna_baseline_m = f.gnss.antenna_baseline_m;
  s.has_radar = f.radar.has_value();
  if (f.radar) {
    s.radar.body_from_radar = api::TransformFromRigid(f.radar->body_from_radar);
    s.radar.rate_hz = f.radar->rate_hz;
    s.radar.fov_azimuth_deg = f.radar->fov_azimuth_deg;
    s.radar.fov_elevation_deg = f.radar->fov_elevation_deg;
    s.radar.min_range_m = f.radar->min_range_m;
    s.radar.max_range_m = f.radar->max_range_m;
  }
  return s;
}

}  // namespace orthofuse
