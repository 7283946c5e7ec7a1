// The terrain model (DTM) every later stage uses: prior-guided matching lifts
// keypoints onto it (depth of each keypoint), SfM uses it as a height prior,
// the ortho stage drapes images over it.
//
// A Terrain is a regular grid in the world frame W (ENU at the flight origin,
// metres) of bare-earth heights: world z, i.e. height above the tangent plane
// through the origin (NOT ellipsoidal height; see dtm_geotiff.h for that).
// Cells hold float heights, NaN = no data. It is built from radar returns
// (radar_terrain.h), from any other points (SfM points) with the same gridding
// (Terrain::FromPoints), or as a flat plane (Terrain::Plane) when nothing
// better exists, and answers queries the same way in each case.
//
//   terrain::Terrain t = terrain::Terrain::FromPoints(points_in_world, {});
//   double z = t.Height(x, y);                       // NaN outside / no data
//   Eigen::Vector3d hit;
//   if (t.IntersectRay(cam_center_in_world, ray_in_world, &hit)) { ... }
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace orthofuse {
namespace terrain {

// Axis-aligned rectangle in the world x-y (east-north) plane, metres.
struct Bounds2d {
  double x_min_m = 0, y_min_m = 0, x_max_m = 0, y_max_m = 0;
  bool Valid() const { return x_min_m <= x_max_m && y_min_m <= y_max_m; }
};

// Cell (col, row) is centred at (x0_m + col * cell_m, y0_m + row * cell_m);
// row 0 is the southernmost. Storage is row-major: index = row * cols + col.
struct GridGeometry {
  double x0_m = 0;    // world x of the centre of cell (0, 0)
  double y0_m = 0;    // world y of the centre of cell (0, 0)
  double cell_m = 1;  // cell side
  int cols = 0;
  int rows = 0;

  // The smallest grid whose cells cover `bounds`, with cell centres on
  // multiples of cell_m (grids of one flight line up whatever the data).
  static GridGeometry Covering(const Bounds2d& bounds, double cell_m);

  double CellX(int col) const { return x0_m + col * cell_m; }
  double CellY(int row) const { return y0_m + row * cell_m; }
  size_t NumCells() const { return static_cast<size_t>(cols) * static_cast<size_t>(rows); }
  size_t Index(int col, int row) const { return static_cast<size_t>(row) * cols + col; }
  // Cell containing (x, y); false if outside the grid.
  bool CellOf(double x, double y, int* col, int* row) const;
  // The area the cells cover (cell edges, not centres).
  Bounds2d Extent() const;
};

// How points become a grid (each step in Terrain::FromPoints, in order):
//  1. control values: per cell a low percentile of its points' heights
//     (ground, not canopy), taken a second time without the points lower
//     than the local ground level (median of the first-pass values around
//     the cell) by more than a margin: multipath and clutter that outlier
//     removal left would otherwise drag a cell with a few returns down;
//  2. spike check: a cell differing from the median of the measured cells
//     around it by more than spike_threshold_m is rejected (isolated canopy
//     or clutter cells);
//  3. ground filter: the progressive morphological filter of Zhang et al.,
//     "A progressive morphological filter for removing nonground measurements
//     from airborne LIDAR data", IEEE TGRS 41(4), 2003: openings of the
//     control surface with growing square windows; a cell higher than the
//     opening by more than dh_k = min(dh_0 + slope * (w_k - w_{k-1}) * cell,
//     dh_max) is non-ground (tree crowns, roofs) and rejected, and so are
//     cells on the rim of those objects (within ground_rim_cells) higher
//     by more than dh_0 than the final opening or the median of the ground
//     cells around them (their few returns mix ground and roof / canopy);
//  4. smoothing: 5x5 median of the measured cells, neighbours taken in
//     mirror pairs so that slopes are not biased at data edges (the plain
//     median where no pair is complete): with a few returns per cell one
//     stray return still moves a cell's percentile;
//  5. fill: empty and rejected cells get the inverse-distance weighted mean
//     (weights 1 / d^power) of the k nearest measured cells within
//     max_fill_distance_m; cells out of reach stay no data. Optionally each
//     neighbour contributes its value extrapolated along its local
//     least-squares plane gradient (Shepard's method with linear nodal
//     functions, Franke & Nielson, "Smooth interpolation of large sets of
//     scattered data", IJNME 15, 1980): exact on planes, without plain IDW's
//     plateaus (error = slope x distance) on steep smooth slopes, but it
//     extrapolates local features and noise: off by default (a 60 m hole in
//     the simulated road flight: max error 0.39 m plain, 1.25 m with it).
struct GridOptions {
  double cell_m = 1.0;  // grid cell side, m
  // Percentile (0 = lowest, 50 = median) of a cell's heights, %. Low to
  // prefer ground under crops and canopy, not the lowest: with height noise
  // sigma the 10th percentile sits 1.3 sigma low.
  double ground_percentile = 30.0;
  int min_points_per_cell = 1;  // cells with fewer points are empty (then filled)
  // Second pass of step 1: points lower than the local ground level by
  // more than the margin are dropped. Ground level = the reference
  // percentile of the first-pass values in a (2w+1)^2 window.
  double low_outlier_margin_m = 0.75;            // m; 0 disables the pass
  int low_outlier_window_cells = 2;              // half-width w, cells
  double low_outlier_reference_percentile = 50;  // %
  // Spike check over a (2w+1)^2 window.
  int spike_window_cells = 2;      // half-width w, cells; 0 disables the check
  double spike_threshold_m = 1.0;  // m
  int spike_min_neighbors = 4;     // measured neighbours needed to judge a cell
  // Progressive morphological filter. Windows 3, 5, 9, 17, ... cells (2^k + 1)
  // up to ground_max_window_m, which must exceed the largest object to remove.
  double ground_max_window_m = 12.0;        // m (windows 3, 5, 9 cells at 1 m); 0 disables the filter
  double ground_slope = 0.3;                // terrain slope allowed for, m/m
  double ground_initial_threshold_m = 0.5;  // dh_0, m
  double ground_max_threshold_m = 2.5;      // dh_max, m
  int ground_rim_cells = 2;                 // rim width checked around non-ground cells, cells
  int smooth_window_cells = 2;              // median window half-width, cells; 0 disables smoothing
  // Fill.
  int fill_neighbors = 5;             // k nearest measured cells
  double fill_power = 2.0;            // IDW exponent
  double max_fill_distance_m = 10.0;  // m; beyond it a cell stays no data
  // Half-width of the plane fit for the nodal gradients, cells; 0 = plain IDW.
  int fill_gradient_window_cells = 0;
  double fill_max_slope = 1.0;  // nodal gradients are clamped to this, m/m
  double margin_m = 0.0;        // grid extent beyond the points' bounding box, m
  // If valid (x_min < x_max, y_min < y_max) the grid covers these bounds
  // instead of the points' bounding box; points outside are ignored.
  Bounds2d bounds{0, 0, -1, -1};

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// What gridding did.
struct GridReport {
  size_t points_in = 0;            // points given
  size_t points_used = 0;          // points inside the grid with finite coordinates
  size_t points_below_ground = 0;  // dropped by the low-outlier pass
  size_t cells = 0;                // cells in the grid
  size_t cells_measured = 0;       // cells with a control value from their own points
  size_t cells_rejected = 0;       // measured cells rejected by the neighbourhood check
  size_t cells_filled = 0;         // empty cells given a value by interpolation
  size_t cells_nodata = 0;         // cells left without a value
};

class Terrain {
 public:
  Terrain() = default;  // an empty terrain: every query answers NaN / false
  // Takes the cell heights (row-major, NaN = no data); throws OptionsError if
  // heights_m.size() != geometry.NumCells() or the geometry is degenerate.
  Terrain(const GridGeometry& geometry, std::vector<float> heights_m);

  // Grids points (world frame) per `options`. Throws OptionsError on bad
  // options. Non-finite points are ignored. With no usable point the result
  // has an empty grid (empty() == true).
  static Terrain FromPoints(const std::vector<Eigen::Vector3d>& points_in_world, const GridOptions& options,
                            GridReport* report = nullptr);

  // A horizontal plane at world height `height_m` over `bounds` (e.g. the
  // ground height derived from GNSS minus the flight height above ground).
  static Terrain Plane(double height_m, const Bounds2d& bounds, double cell_m = 10.0);

  // Bilinear interpolation between cell centres. Corners without data are
  // left out and the weights renormalised, so the answer is defined up to
  // the edge of the data (and up to the grid edge, half a cell beyond the
  // outer centres). NaN outside the grid or where no corner has data.
  double Height(double x_m, double y_m) const;

  // First intersection of the ray origin + t * direction (t > 0) with the
  // terrain surface (bilinear, as Height). The direction need not be unit.
  // False if the ray misses (leaves the grid, crosses only no-data cells,
  // or never reaches the surface). Accuracy: 1e-4 of a cell in height.
  bool IntersectRay(const Eigen::Vector3d& origin_in_world, const Eigen::Vector3d& direction_in_world,
                    Eigen::Vector3d* hit_in_world) const;

  bool empty() const { return geometry_.NumCells() == 0; }
  const GridGeometry& geometry() const { return geometry_; }
  const std::vector<float>& heights() const { return heights_m_; }
  float CellHeight(int col, int row) const { return heights_m_[geometry_.Index(col, row)]; }
  size_t NumValidCells() const { return num_valid_; }
  // Range of the valid cell heights (NaN when there is none).
  double min_height_m() const { return min_height_m_; }
  double max_height_m() const { return max_height_m_; }

 private:
  GridGeometry geometry_;
  std::vector<float> heights_m_;
  size_t num_valid_ = 0;
  double min_height_m_ = std::numeric_limits<double>::quiet_NaN();
  double max_height_m_ = std::numeric_limits<double>::quiet_NaN();
};

}  // namespace terrain
}  // namespace orthofuse
