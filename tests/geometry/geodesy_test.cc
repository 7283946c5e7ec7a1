#include "orthofuse/geometry/geodesy.h"

#include <gtest/gtest.h>

namespace orthofuse {
namespace {

// Reference values published outside this project: the GeographicLib
// GeoConvert manual (33.3N 44.4E == 38n 444140.54 3684706.36) and an
// EPSG:32618 example (322190.223, 4306505.704 == 38.88944258N 77.05014581W).
TEST(Utm, MatchesPublishedCoordinates) {
  const UtmZone z = UtmZoneFor(33.3, 44.4);
  EXPECT_EQ(z.zone, 38);
  EXPECT_TRUE(z.north);
  EXPECT_EQ(z.Epsg(), 32638);
  const Eigen::Vector2d en = GeodeticToUtm(33.3, 44.4, z);
  EXPECT_NEAR(en.x(), 444140.54, 0.01);
  EXPECT_NEAR(en.y(), 3684706.36, 0.01);

  double lat, lon;
  UtmToGeodetic({322190.22339529654, 4306505.703879281}, {18, true}, &lat, &lon);
  EXPECT_NEAR(lat, 38.88944258, 1e-8);
  EXPECT_NEAR(lon, -77.05014581, 1e-8);
  EXPECT_EQ(UtmZoneFor(-33.9, 18.4).Epsg(), 32734);  // Cape Town, zone 34 south
  EXPECT_THROW(UtmZoneFor(85, 0), std::invalid_argument);
}

TEST(LocalFrame, EnuAxesAndScale) {
  const LocalFrame f({45.0, 7.6, 260.0});
  EXPECT_NEAR(f.ToEnu({45.0, 7.6, 260.0}).norm(), 0.0, 1e-9);
  // 0.001 deg of latitude at 45 deg is 111.132 m of meridian arc (WGS84).
  const Eigen::Vector3d north = f.ToEnu({45.001, 7.6, 260.0});
  EXPECT_NEAR(north.y(), 111.132, 0.01);
  EXPECT_NEAR(north.x(), 0.0, 1e-6);
  EXPECT_NEAR(north.z(), -0.00097, 0.0002);  // the tangent plane rises above the ellipsoid
  // 0.001 deg of longitude at 45 deg: 78.8463 m (parallel radius * rad).
  EXPECT_NEAR(f.ToEnu({45.0, 7.601, 260.0}).x(), 78.8463, 0.01);
  EXPECT_NEAR(f.ToEnu({45.0, 7.6, 300.0}).z(), 40.0, 1e-9);
}

TEST(LocalFrame, RoundTripsThroughGeodeticAndUtm) {
  const LocalFrame f({45.05, 7.6, 260.0});
  EXPECT_EQ(f.utm_zone().Epsg(), 32632);
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(812.3, -455.1, 37.2),
                                  Eigen::Vector3d(-2500, 3100, -12)}) {
    const GeodeticPoint g = f.ToGeodetic(p);
    EXPECT_LT((f.ToEnu(g) - p).norm(), 1e-8);
    const Eigen::Vector3d utm = f.EnuToUtm(p);
    EXPECT_LT((f.UtmToEnu(utm) - p).norm(), 1e-6);
    const Eigen::Vector2d en = GeodeticToUtm(g.lat_deg, g.lon_deg, f.utm_zone());
    EXPECT_NEAR(utm.x(), en.x(), 1e-9);
    EXPECT_NEAR(utm.z(), g.height_m, 1e-9);
  }
  // The UTM grid is rotated vs ENU by the meridian convergence: 1.4 deg west
  // of zone 32's central meridian (9E) at 45.05N, true north points at grid
  // azimuth atan(tan(1.4 deg) * sin(45.05 deg)) = 0.991 deg.
  const Eigen::Vector3d a = f.EnuToUtm({0, 0, 0}), b = f.EnuToUtm({0, 1000, 0});
  const double north_grid_azimuth_deg = std::atan2(b.x() - a.x(), b.y() - a.y()) * 180 / M_PI;
  EXPECT_NEAR(north_grid_azimuth_deg, 0.991, 0.003);
}

}  // namespace
}  // namespace orthofuse
