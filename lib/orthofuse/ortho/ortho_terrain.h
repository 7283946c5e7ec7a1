// The terrain under the orthophoto.
//
// Ortho geolocation at a view angle theta off nadir is only as good as the
// terrain height: a height error dz moves the cell by dz * tan(theta) (0.5 m
// at the edge of a 67 deg field of view for dz = 0.75 m). The radar DTM is
// complete but decimetre-noisy; on RTK flights the SfM points are
// centimetre-accurate but sparse and partly off the ground (tree crowns,
// roofs, mismatches). FuseTerrainWithPoints keeps the DTM's completeness and
// shape and takes its local level from the SfM points, where they exist:
//
//   r_k = z_k - DTM(x_k, y_k)                         residual of point k
//   m0  = median_k r_k;   keep |r_k - m0| <= max_residual_m   (gross outliers,
//                                                        canopy, roofs)
//   c_j = median of the kept r_k in cell j, n_j their count (n_j >= min_points)
//   C   = m0 + G*(w (c - m0)) / (G*w + w0),   w_j = n_j
//   fused(x) = DTM(x) + C(x)
//
// with G a Gaussian of smoothing_sigma_m and w0 = prior_weight: normalised
// convolution (Knutsson & Westin, "Normalized and differential convolution",
// CVPR 1993) with a prior pulling sparse areas to the global offset m0, so
// the correction is smooth, follows the points where they are dense, and
// fades to the DTM (plus its global offset) away from them. The per-cell
// median makes a few off-ground points harmless. Why not grid the union of
// both clouds (Terrain::FromPoints)? That mixes the radar's noise into cells
// where good SfM points exist, and its ground percentile would weigh the
// two densities arbitrarily; the correction keeps each source for what it
// is good at.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace ortho {

struct TerrainFusionOptions {
  double cell_m = 0.0;  // output grid cell, m; 0 = the DTM's cell
  double max_residual_m =
      1.5;  // points farther than this from the DTM (after the global offset) are off-ground
  int min_points_per_cell = 1;     // cells with fewer kept points give no correction
  double smoothing_sigma_m = 1.5;  // Gaussian of the correction field, m
  double prior_weight = 1.0;       // w0, in points: how fast the correction fades where points are sparse

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct TerrainFusionReport {
  size_t points_in = 0;      // points given
  size_t points_on_dtm = 0;  // with a DTM height under them
  size_t points_kept = 0;    // within max_residual_m of the global offset
  size_t cells_with_points = 0;
  double global_offset_m = 0;        // m0: median point height minus DTM height
  double rms_residual_before_m = 0;  // kept points vs the DTM
  double rms_residual_after_m = 0;   // kept points vs the fused terrain
};

// DTM + correction from the points (world frame). Throws OptionsError on bad
// options or an empty DTM. With no usable point the DTM is returned
// (resampled to cell_m).
terrain::Terrain FuseTerrainWithPoints(const terrain::Terrain& dtm,
                                       const std::vector<Eigen::Vector3d>& points_in_world,
                                       const TerrainFusionOptions& options,
                                       TerrainFusionReport* report = nullptr);

// A DTM GeoTIFF (float32, projected CRS, WGS84 ellipsoidal heights, as
// terrain::WriteDtmGeoTiff writes) as a world-frame Terrain of `frame` with
// cells of cell_m (0 = the raster's pixel size). Throws InputError naming the
// file for an unreadable or unsupported raster.
terrain::Terrain TerrainFromDtmGeoTiff(const std::string& path, const LocalFrame& frame, double cell_m = 0.0);

// Radar DTM of a flight when only camera poses are known (a TUM trajectory
// of world_from_cam at the frame times): body poses are interpolated
// between consecutive frames (world_from_body = world_from_cam *
// cam_from_body), and only scans between two frames less than max_gap_s
// apart are used (no extrapolation into turns without frames). Frames
// whose pose is not finite are left out. Throws OptionsError if the flight
// has no radar or too few scans lie between frames.
terrain::Terrain RadarTerrainFromCameraPoses(const Flight& flight, const std::vector<Rigid3d>& world_from_cam,
                                             const terrain::RadarTerrainOptions& options,
                                             double max_gap_s = 3.0,
                                             terrain::RadarTerrainReport* report = nullptr);

}  // namespace ortho
}  // namespace orthofuse
