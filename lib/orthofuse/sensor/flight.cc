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
