// DTM output in geographic coordinates: the world-frame Terrain resampled on
// a north-up WGS84 / UTM grid (zone of the flight origin) with ellipsoidal
// heights, written as a float32 GeoTIFF (io/geotiff.h).
//
// Two corrections make this more than writing the ENU array:
//  - the UTM grid is rotated against ENU by the meridian convergence (about
//    1 deg at 45 N, 1.4 deg from the central meridian), so every UTM pixel
//    centre is mapped to ENU and the terrain sampled there (bilinear);
//  - world z is height above the tangent plane at the origin, which drops
//    below the ellipsoid with distance (d^2 / 2R: 8 cm at 1 km), so heights
//    are converted with LocalFrame::ToGeodetic, not by adding the origin's
//    height.
// The UTM -> ENU map and the height offset are evaluated exactly on a
// lattice every 16 pixels and interpolated bilinearly in between (both are
// smooth on the scale of the Earth radius: error < 1e-5 m for surveys).
#pragma once

#include <string>
#include <vector>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace terrain {

struct DtmExportOptions {
  double pixel_m = 0.0;     // UTM pixel side, m; 0 = the terrain's cell size
  double nodata = -9999.0;  // value written for cells without data
  io::GeoTiffOptions tiff;  // layout / compression

  std::string Validate() const;
};

// A DTM on a north-up UTM grid; heights are WGS84 ellipsoidal, NaN = no data.
struct UtmDtm {
  io::GeoTransform geo;
  int width = 0;
  int height = 0;
  std::vector<float> heights_m;  // row-major, north row first

  float At(int col, int row) const { return heights_m[static_cast<size_t>(row) * width + col]; }
};

// Resamples `terrain` (world frame of `frame`) onto the UTM grid, aligned to
// multiples of pixel_m, that covers the terrain's extent. Throws OptionsError
// if the terrain is empty or pixel_m <= 0.
UtmDtm ResampleToUtm(const Terrain& terrain, const LocalFrame& frame, double pixel_m);

// ResampleToUtm + WriteGeoTiff (atomic). Throws OptionsError on bad options,
// std::runtime_error if the file cannot be written.
void WriteDtmGeoTiff(const std::string& path, const Terrain& terrain, const LocalFrame& frame,
                     const DtmExportOptions& options = {});

}  // namespace terrain
}  // namespace orthofuse
