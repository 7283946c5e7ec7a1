// Point-cloud filters for terrain building: voxel downsampling and
// statistical outlier removal (the filters of Rusu et al., "Towards 3D point
// cloud based object maps for household environments", RAS 56(11), 2008, as
// in PCL's VoxelGrid and StatisticalOutlierRemoval). Deterministic, OpenMP.
//
// The neighbour search buckets points in a uniform grid over x-y (points of a
// survey are 2.5-D) and searches rings of buckets outward with exact 3-D
// distances, which is faster than a k-d tree at these densities.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <vector>

namespace orthofuse {
namespace terrain {

// One point per occupied cube of side voxel_m (the centroid of its points;
// voxels at integer multiples of voxel_m). Output ordered by voxel (y, then
// x, then z index), independent of the input order. Non-finite points
// are dropped. voxel_m <= 0 returns the finite points unchanged.
std::vector<Eigen::Vector3d> VoxelDownsample(const std::vector<Eigen::Vector3d>& points_in_world,
                                             double voxel_m);

// Mean 3-D distance from each point to its k nearest other points (m).
// Neighbours farther than max_distance_m (> 0, finite) are not searched for:
// missing ones count as max_distance_m, which bounds the work per point.
std::vector<double> MeanNeighborDistances(const std::vector<Eigen::Vector3d>& points, int k,
                                          double max_distance_m);

struct OutlierOptions {
  int neighbors = 8;  // k of the k-nearest-neighbour mean distance
  // Outlier if mean distance > mean + std_multiplier * std (over all points).
  // 1.0 as PCL; radar multipath forms a sparse ghost layer below the ground
  // that 2.0 mostly keeps (72 % of it on the simulated road flight, 14 % at 1.0).
  double std_multiplier = 1.0;
  double max_distance_m = 5.0;  // neighbour search radius; farther neighbours count as this, m

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// Statistical outlier removal: keep[i] = false for outliers. Throws
// OptionsError on bad options.
std::vector<bool> StatisticalInliers(const std::vector<Eigen::Vector3d>& points,
                                     const OutlierOptions& options);

// Drops the statistical outliers from *points (order kept) when there are
// more points than options.neighbors (else keeps all); returns how many
// went. Throws OptionsError on bad options.
size_t RemoveStatisticalOutliers(std::vector<Eigen::Vector3d>* points, const OutlierOptions& options);

}  // namespace terrain
}  // namespace orthofuse
