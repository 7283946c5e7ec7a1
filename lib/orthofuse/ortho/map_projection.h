// The output map grid of the orthophoto and its relation to the world frame.
//
// The world frame W is ENU at the flight origin; the ortho is a north-up grid
// in a projected CRS (default WGS84 / UTM in the origin's zone). The two
// differ by the meridian convergence (a rotation of about 1 deg at 45 N, 1.4
// deg off the central meridian), the UTM scale factor (0.9996 on the central
// meridian) and the Earth's curvature, so every map cell must be mapped to
// the world exactly enough (0.1 GSD = 3 mm at native GSD) but not with
// GeographicLib per pixel (~1 us each, 30 M cells): TileWorldMap converts the
// four corners of an output tile exactly and interpolates bilinearly in
// between. The map is smooth on the scale of the Earth radius, so over a
// 512-pixel tile (18 m) the interpolation error is < 1e-6 m (tested).
//
//   ortho::MapProjection proj(frame, 0);                  // origin's UTM zone
//   Eigen::Vector2d en = proj.WorldToMap(p_in_world);     // easting, northing (m)
//   Eigen::Vector3d p = proj.MapToWorld(en, z);           // world point at height z
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/io/geotiff.h"

namespace orthofuse {
namespace ortho {

// World frame <-> projected map coordinates for one EPSG code.
// Supported: 0 (the origin's UTM zone), any WGS84 / UTM zone 32601..32660
// (north) and 32701..32760 (south), computed with GeographicLib; and any
// other projected CRS PROJ knows (e.g. 3857, 25832, 2056), through PROJ.
// Thread-safe (const methods may be called concurrently).
class MapProjection {
 public:
  // Throws OptionsError if the EPSG code is not a projected CRS we can use.
  MapProjection(const LocalFrame& frame, int epsg);
  ~MapProjection();
  MapProjection(const MapProjection& other);
  MapProjection& operator=(const MapProjection& other);

  int epsg() const { return epsg_; }
  const LocalFrame& frame() const { return frame_; }
  // Human-readable name ("WGS 84 / UTM zone 32N").
  const std::string& name() const { return name_; }

  // Easting and northing (m) of a world point (its horizontal position; the
  // height does not matter).
  Eigen::Vector2d WorldToMap(const Eigen::Vector3d& p_in_world) const;
  // The world point with world height `world_z_m` whose map position is
  // `en` (the point on the ellipsoid normal through en).
  Eigen::Vector3d MapToWorld(const Eigen::Vector2d& en, double world_z_m) const;

 private:
  LocalFrame frame_;
  int epsg_ = 0;
  std::string name_;
  UtmZone utm_;
  struct Proj;
  std::shared_ptr<Proj> proj_;  // non-UTM CRSs only
};

// World x, y of the centres of a block of map cells, from exact conversion
// of the block's corner cells and bilinear interpolation in between.
class TileWorldMap {
 public:
  // Cells [col0, col1] x [row0, row1] (inclusive) of the raster `geo`, at
  // world height world_z_m (the tile's mean terrain height: the horizontal
  // position of a map point depends on its height only by ~1e-4 m per m, a
  // millimetre for 10 m of relief, well below 0.1 GSD).
  TileWorldMap(const MapProjection& projection, const io::GeoTransform& geo, int col0, int row0, int col1,
               int row1, double world_z_m);

  // World x, y (m) of the centre of cell (col, row); fractional cells interpolate.
  void At(double col, double row, double* x_m, double* y_m) const {
    const double u = (col - col0_) * inv_w_, v = (row - row0_) * inv_h_;
    const double a = (1 - u) * (1 - v), b = u * (1 - v), c = (1 - u) * v, d = u * v;
    *x_m = a * x_[0] + b * x_[1] + c * x_[2] + d * x_[3];
    *y_m = a * y_[0] + b * y_[1] + c * y_[2] + d * y_[3];
  }

 private:
  int col0_, row0_;
  double inv_w_, inv_h_;
  double x_[4], y_[4];  // corners: (col0,row0), (col1,row0), (col0,row1), (col1,row1)
};

}  // namespace ortho
}  // namespace orthofuse
