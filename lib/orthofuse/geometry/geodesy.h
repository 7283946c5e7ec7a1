// Geodesy: WGS84 geodetic <-> world frame (local East-North-Up tangent plane
// at a geodetic origin) <-> UTM, on GeographicLib.
#pragma once

#include <Eigen/Core>
#include <memory>

namespace orthofuse {

struct GeodeticPoint {
  double lat_deg = 0;
  double lon_deg = 0;
  double height_m = 0;  // WGS84 ellipsoidal height
};

// A UTM zone; EPSG is 32600 + zone (north) or 32700 + zone (south).
struct UtmZone {
  int zone = 0;  // 1..60
  bool north = true;
  int Epsg() const { return (north ? 32600 : 32700) + zone; }
};

// UTM zone of a geodetic position (standard zoning incl. Norway / Svalbard).
UtmZone UtmZoneFor(double lat_deg, double lon_deg);

// The world frame W of a flight: ENU at `origin`, plus the UTM zone of the
// origin that every geographic output uses.
class LocalFrame {
 public:
  explicit LocalFrame(const GeodeticPoint& origin);
  ~LocalFrame();
  LocalFrame(const LocalFrame& other);
  LocalFrame& operator=(const LocalFrame& other);

  const GeodeticPoint& origin() const { return origin_; }
  const UtmZone& utm_zone() const { return zone_; }

  Eigen::Vector3d ToEnu(const GeodeticPoint& p) const;
  GeodeticPoint ToGeodetic(const Eigen::Vector3d& p_in_world) const;

  // UTM easting/northing (m) and ellipsoidal height of a world point, in
  // the origin's zone (even if the point lies across a zone border).
  Eigen::Vector3d EnuToUtm(const Eigen::Vector3d& p_in_world) const;
  Eigen::Vector3d UtmToEnu(const Eigen::Vector3d& utm) const;

 private:
  GeodeticPoint origin_;
  UtmZone zone_;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Geodetic -> UTM (easting, northing) in a given zone, and back.
Eigen::Vector2d GeodeticToUtm(double lat_deg, double lon_deg, const UtmZone& zone);
void UtmToGeodetic(const Eigen::Vector2d& en, const UtmZone& zone, double* lat_deg, double* lon_deg);

}  // namespace orthofuse
