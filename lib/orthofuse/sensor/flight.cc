#include "orthofuse/sensor/flight.h"

#include <cmath>
#include <stdexcept>

namespace orthofuse {

const char* GnssFixName(GnssFix fix) {
  switch (fix) {
    case GnssFix::kNone: return "none";
    case GnssFix::kSingle: return "single";
    case GnssFix::kDgps: return "dgps";
    case GnssFix::kRtkFixed: return "rtk-fixed";
    case GnssFix::kRtkFloat: return "rtk-float";
  }
  return "unknown";
}

bool GnssSample::has_heading() const { return std::isfinite(heading_deg) && std::isfinite(sigma_heading_deg); }

RadarSensor RadarSettings(const RadarSensor& radar) {
  RadarSensor s;
  s.body_from_radar = radar.body_from_radar;
  s.rate_hz = radar.rate_hz;
  s.fov_azimuth_deg = radar.fov_azimuth_deg;
  s.fov_elevation_deg = radar.fov_elevation_deg;
  s.min_range_m = radar.min_range_m;
  s.max_range_m = radar.max_range_m;
  return s;
}

GeodeticPoint Flight::Origin() const {
  if (origin_hint) return *origin_hint;
  for (const GnssSample& s : gnss.samples) {
    if (s.has_position()) return s.position;
  }
  throw std::runtime_error("flight '" + name + "' has no origin in flight.yaml and no valid GNSS fix");
}

bool Flight::HasHeading() const {
  for (const GnssSample& s : gnss.samples) {
    if (s.has_heading()) return true;
  }
  return false;
}

}  // namespace orthofuse
