// The terrain (radar DTM) as SfM sees it: a height function of the world
// x-y position. The terrain module's terrain::Terrain::Height fits it
// directly: [&dtm](double x, double y) { return dtm.Height(x, y); }.
#pragma once

#include <Eigen/Core>
#include <functional>

namespace orthofuse {
namespace sfm {

// World z (m) of the bare earth at world (x, y) (m); NaN where unknown.
using TerrainHeightFn = std::function<double(double x_m, double y_m)>;

// Height and gradient (dz/dx, dz/dy) at (x, y) by central differences over
// +-step_m. False if any sample is NaN.
bool TerrainPlaneAt(const TerrainHeightFn& terrain, double x_m, double y_m, double step_m, double* height_m,
                    Eigen::Vector2d* gradient);

// First intersection of origin + t * direction (0 < t, |direction| any,
// pointing down) with the terrain: the flat-terrain step
// t += f(t) / -d_z on f(t) = z(t) - h(x(t), y(t)) until f changes sign,
// then Illinois regula falsi inside the bracket (|f| < 1e-6 m). False if
// the ray is not downward, meets unknown terrain (NaN) or does not reach it
// within t * |direction| <= max_range_m.
bool IntersectTerrain(const TerrainHeightFn& terrain, const Eigen::Vector3d& origin_in_world,
                      const Eigen::Vector3d& direction_in_world, double max_range_m,
                      Eigen::Vector3d* hit_in_world);

}  // namespace sfm
}  // namespace orthofuse
