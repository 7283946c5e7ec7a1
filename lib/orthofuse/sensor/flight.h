// In-memory model of one flight in the input format (docs/flight_format.md).
// Timestamps are int64 nanoseconds on the common clock (camera time offsets
// already applied). Frames: body B = IMU; world W = ENU at the origin.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/camera.h"

namespace orthofuse {

struct CameraFrame {
  int64_t t_ns = 0;      // common clock (data.csv stamp + time_offset_ns)
  std::string filename;  // as in data.csv, relative to cam0/data/
};

struct CameraSensor {
  CameraModel model;
  Rigid3d body_from_cam;
  double rate_hz = 0;
  int64_t time_offset_ns = 0;   // added to data.csv stamps
  std::string mask_path;        // absolute path, empty when there is no mask
  std::string data_dir;         // absolute path of cam0/data
  std::vector<CameraFrame> frames;

  std::string FramePath(size_t i) const { return data_dir + "/" + frames[i].filename; }
};

// EuRoC / Kalibr noise parameters (continuous time).
struct ImuNoise {
  double gyro_noise_density = 1.7e-4;   // rad/s/sqrt(Hz)
  double gyro_random_walk = 2.0e-5;     // rad/s^2/sqrt(Hz)
  double accel_noise_density = 2.0e-3;  // m/s^2/sqrt(Hz)
  double accel_random_walk = 3.0e-3;    // m/s^3/sqrt(Hz)
};

struct ImuSample {
  int64_t t_ns = 0;
  Eigen::Vector3d gyro_radps = Eigen::Vector3d::Zero();   // body frame
  Eigen::Vector3d accel_mps2 = Eigen::Vector3d::Zero();   // specific force, body frame
};

struct ImuSensor {
  double rate_hz = 0;
  ImuNoise noise;
  std::vector<ImuSample> samples;
};

// NMEA GGA fix quality codes.
enum class GnssFix : int { kNone = 0, kSingle = 1, kDgps = 2, kRtkFixed = 4, kRtkFloat = 5 };
const char* GnssFixName(GnssFix fix);

struct GnssSample {
  int64_t t_ns = 0;
  GeodeticPoint position;             // antenna; undefined when fix == kNone
  Eigen::Vector3d sigma_enu_m = Eigen::Vector3d::Zero();
  double heading_deg = 0;             // body x axis, clockwise from north; NaN if none
  double sigma_heading_deg = 0;       // NaN if none
  GnssFix fix = GnssFix::kNone;

  bool has_position() const { return fix != GnssFix::kNone; }
  bool has_heading() const;
};

struct GnssSensor {
  double rate_hz = 0;
  Eigen::Vector3d lever_arm_m = Eigen::Vector3d::Zero();  // antenna position in body
  double antenna_baseline_m = 0;  // dual-antenna baseline; 0 when unknown
  std::vector<GnssSample> samples;
};

// One radar return, in the radar frame (float is ample at radar ranges).
struct RadarPoint {
  float x = 0, y = 0, z = 0;  // m
  float doppler_mps = 0;
  float snr_db = 0;
};

// Points [begin, end) of RadarSensor::points share one timestamp.
struct RadarScan {
  int64_t t_ns = 0;
  uint32_t begin = 0;
  uint32_t end = 0;
};

// Radar frame: z along the boresight. Azimuth is the angle of a return in
// the radar x-z plane (atan2(x, z)), elevation in the y-z plane (atan2(y, z)).
struct RadarSensor {
  Rigid3d body_from_radar;
  double rate_hz = 0;
  double fov_azimuth_deg = 120;    // full angle
  double fov_elevation_deg = 60;   // full angle
  double min_range_m = 0.5;
  double max_range_m = 200;
  std::vector<RadarPoint> points;
  std::vector<RadarScan> scans;
};

// The sensor's set-up (extrinsics, rate, field of view, range limits)
// without its returns and scans: the start of a sensor holding a subset of
// them (the stream's windows of scans).
RadarSensor RadarSettings(const RadarSensor& radar);

struct Flight {
  std::string name;
  std::string root;  // absolute path of the flight folder ("" for in-memory flights)
  std::optional<GeodeticPoint> origin_hint;  // from flight.yaml
  std::string notes;
  CameraSensor cam;
  ImuSensor imu;
  GnssSensor gnss;
  std::optional<RadarSensor> radar;  // radar0 is optional
  std::vector<std::string> warnings; // non-fatal problems found by the reader

  // The geodetic origin of the world frame: flight.yaml's, else the first
  // GNSS fix with a position. Throws std::runtime_error if neither exists.
  GeodeticPoint Origin() const;
  bool HasHeading() const;
};

}  // namespace orthofuse
