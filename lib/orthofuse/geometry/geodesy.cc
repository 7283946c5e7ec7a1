#include "orthofuse/geometry/geodesy.h"

#include <GeographicLib/LocalCartesian.hpp>
#include <GeographicLib/UTMUPS.hpp>
#include <stdexcept>
#include <string>

namespace orthofuse {

UtmZone UtmZoneFor(double lat_deg, double lon_deg) {
  if (!(lat_deg >= -80 && lat_deg <= 84)) {
    throw std::invalid_argument("latitude " + std::to_string(lat_deg) + " is outside the UTM range [-80, 84]");
  }
  UtmZone z;
  z.zone = GeographicLib::UTMUPS::StandardZone(lat_deg, lon_deg);
  z.north = lat_deg >= 0;
  return z;
}

Eigen::Vector2d GeodeticToUtm(double lat_deg, double lon_deg, const UtmZone& zone) {
  int out_zone;
  bool out_north;
  double x, y;
  GeographicLib::UTMUPS::Forward(lat_deg, lon_deg, out_zone, out_north, x, y, zone.zone);
  // Forward picks the hemisphere from the latitude; express in the requested one.
  if (out_north != zone.north) y += zone.north ? -10000000.0 : 10000000.0;
  return {x, y};
}

void UtmToGeodetic(const Eigen::Vector2d& en, const UtmZone& zone, double* lat_deg, double* lon_deg) {
  GeographicLib::UTMUPS::Reverse(zone.zone, zone.north, en.x(), en.y(), *lat_deg, *lon_deg);
}

struct LocalFrame::Impl {
  GeographicLib::LocalCartesian enu;
};

LocalFrame::LocalFrame(const GeodeticPoint& origin)
    : origin_(origin), zone_(UtmZoneFor(origin.lat_deg, origin.lon_deg)), impl_(new Impl) {
  impl_->enu.Reset(origin.lat_deg, origin.lon_deg, origin.height_m);
}
LocalFrame::~LocalFrame() = default;
LocalFrame::LocalFrame(const LocalFrame& other)
    : origin_(other.origin_), zone_(other.zone_), impl_(new Impl(*other.impl_)) {}
LocalFrame& LocalFrame::operator=(const LocalFrame& other) {
  origin_ = other.origin_;
  zone_ = other.zone_;
  impl_.reset(new Impl(*other.impl_));
  return *this;
}

Eigen::Vector3d LocalFrame::ToEnu(const GeodeticPoint& p) const {
  Eigen::Vector3d out;
  impl_->enu.Forward(p.lat_deg, p.lon_deg, p.height_m, out.x(), out.y(), out.z());
  return out;
}

GeodeticPoint LocalFrame::ToGeodetic(const Eigen::Vector3d& p_in_world) const {
  GeodeticPoint g;
  impl_->enu.Reverse(p_in_world.x(), p_in_world.y(), p_in_world.z(), g.lat_deg, g.lon_deg, g.height_m);
  return g;
}

Eigen::Vector3d LocalFrame::EnuToUtm(const Eigen::Vector3d& p_in_world) const {
  const GeodeticPoint g = ToGeodetic(p_in_world);
  const Eigen::Vector2d en = GeodeticToUtm(g.lat_deg, g.lon_deg, zone_);
  return {en.x(), en.y(), g.height_m};
}

Eigen::Vector3d LocalFrame::UtmToEnu(const Eigen::Vector3d& utm) const {
  GeodeticPoint g;
  UtmToGeodetic(utm.head<2>(), zone_, &g.lat_deg, &g.lon_deg);
  g.height_m = utm.z();
  return ToEnu(g);
}

}  // namespace orthofuse
