#include "orthofuse/ortho/map_projection.h"

#include <gtest/gtest.h>

#include <random>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace {

const GeodeticPoint kOrigin{45.05, 7.60, 260.0};

// The origin's zone through MapProjection agrees with LocalFrame's own UTM
// conversion, and MapToWorld inverts WorldToMap at the given height.
TEST(MapProjection, UtmRoundTripAndAgreesWithLocalFrame) {
  const LocalFrame frame(kOrigin);
  const ortho::MapProjection proj(frame, 0);
  EXPECT_EQ(proj.epsg(), 32632);
  EXPECT_EQ(proj.name(), "WGS 84 / UTM zone 32N");
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> xy(-2000, 2000), z(-50, 150);
  for (int k = 0; k < 200; ++k) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    const Eigen::Vector2d en = proj.WorldToMap(p);
    const Eigen::Vector3d utm = frame.EnuToUtm(p);
    EXPECT_NEAR(en.x(), utm.x(), 1e-6);
    EXPECT_NEAR(en.y(), utm.y(), 1e-6);
    const Eigen::Vector3d back = proj.MapToWorld(en, p.z());
    EXPECT_NEAR((back - p).norm(), 0.0, 1e-6) << p.transpose();
  }
}

// Bilinear interpolation inside a tile from its exact corners: within 1e-5 m
// of the exact conversion (the target is 0.1 GSD = 3.5 mm) for a 512-px tile
// at 3.5 cm, and still within 1e-4 m for a 4096-px one (143 m), 1.5 km from
// the origin.
TEST(MapProjection, TileInterpolationMatchesExactConversion) {
  const LocalFrame frame(kOrigin);
  const ortho::MapProjection proj(frame, 0);
  const Eigen::Vector2d far = proj.WorldToMap({1500.0, -1200.0, 0.0});
  for (const auto& [tile_px, tol] : {std::pair<int, double>{512, 1e-5}, {4096, 1e-4}}) {
    io::GeoTransform geo{32632, std::floor(far.x()), std::ceil(far.y()), 0.035};
    const double z = 20.0;
    const ortho::TileWorldMap map(proj, geo, 0, 0, tile_px - 1, tile_px - 1, z);
    double worst = 0;
    for (int r = 0; r < tile_px; r += tile_px / 16) {
      for (int c = 0; c < tile_px; c += tile_px / 16) {
        double x, y;
        map.At(c, r, &x, &y);
        const Eigen::Vector3d exact = proj.MapToWorld({geo.CenterX(c), geo.CenterY(r)}, z);
        worst = std::max(worst, std::hypot(x - exact.x(), y - exact.y()));
      }
    }
    EXPECT_LT(worst, tol) << tile_px;
  }
}

// The map grid is rotated against ENU by the meridian convergence
// (gamma ~ (lon - lon0) sin(lat) = (7.6 - 9) * sin(45.05) = -0.99 deg) and
// scaled by k ~ 0.9996: a 100 m east step in the map is not 100 m east.
TEST(MapProjection, ConvergenceAndScaleAreAccountedFor) {
  const LocalFrame frame(kOrigin);
  const ortho::MapProjection proj(frame, 0);
  const Eigen::Vector2d o = proj.WorldToMap(Eigen::Vector3d::Zero());
  const Eigen::Vector3d a = proj.MapToWorld(o, 0), b = proj.MapToWorld(o + Eigen::Vector2d(100, 0), 0);
  const Eigen::Vector3d d = b - a;
  const double angle_deg = std::atan2(d.y(), d.x()) * 180 / M_PI;
  EXPECT_NEAR(angle_deg, 0.99, 0.05);                      // map east points slightly north of ENU east here
  EXPECT_NEAR(d.head<2>().norm(), 100.0 / 0.99962, 0.01);  // 1 / k, k at 110 km from the meridian
}

TEST(MapProjection, OtherZonesAndProjCrs) {
  const LocalFrame frame(kOrigin);
  const ortho::MapProjection west(frame, 32631);
  EXPECT_EQ(west.name(), "WGS 84 / UTM zone 31N");
  const Eigen::Vector2d en = west.WorldToMap({10, 20, 0});
  EXPECT_GT(en.x(), 500000.0 + 300000.0);  // well east of zone 31's central meridian
  // 4.6 deg from its central meridian the series are still good to 0.1 mm.
  EXPECT_NEAR((west.MapToWorld(en, 5.0) - Eigen::Vector3d(10, 20, 5)).norm(), 0.0, 1e-4);
  const ortho::MapProjection south(frame, 32732);  // same zone, southern false northing
  EXPECT_NEAR(south.WorldToMap({0, 0, 0}).y() - ortho::MapProjection(frame, 32632).WorldToMap({0, 0, 0}).y(),
              10000000.0, 1e-6);
  // PROJ: web mercator (EPSG:3857): x = R lon, y = R ln tan(pi/4 + lat/2).
  const ortho::MapProjection merc(frame, 3857);
  const Eigen::Vector2d m = merc.WorldToMap(Eigen::Vector3d::Zero());
  const double R = 6378137.0, lat = kOrigin.lat_deg * M_PI / 180;
  EXPECT_NEAR(m.x(), R * kOrigin.lon_deg * M_PI / 180, 1e-3);
  EXPECT_NEAR(m.y(), R * std::log(std::tan(M_PI / 4 + lat / 2)), 1e-3);
  EXPECT_NEAR((merc.MapToWorld(m, 0) - Eigen::Vector3d::Zero()).norm(), 0.0, 1e-6);
}

TEST(MapProjection, RejectsUnusableCodes) {
  const LocalFrame frame(kOrigin);
  EXPECT_THROW(ortho::MapProjection(frame, 4326), OptionsError);    // geographic
  EXPECT_THROW(ortho::MapProjection(frame, 999999), OptionsError);  // unknown
  EXPECT_THROW(ortho::MapProjection(frame, 2225), OptionsError);    // US survey feet
  EXPECT_THROW(ortho::MapProjection(frame, 32640), OptionsError);   // zone 40 cannot reach 7.6 E
}

}  // namespace
}  // namespace orthofuse
