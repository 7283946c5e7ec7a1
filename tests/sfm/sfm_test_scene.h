// Shared fixture of the SfM tests: a simulated flight (sim::Simulate), its
// fused GNSS/IMU priors (fusion::FuseFlight), synthetic keypoints and
// matches from the true camera poses (sfm/synthetic.h), and the error
// metrics against the truth.
#pragma once

#include <memory>
#include <vector>

#include "orthofuse/fusion/types.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/sfm/reconstruction.h"
#include "orthofuse/sfm/synthetic.h"
#include "orthofuse/sfm/terrain_prior.h"
#include "orthofuse/sim/simulator.h"

namespace orthofuse {
namespace sfm {
namespace testing {

struct SfmSceneOptions {
  sim::SimOptions sim;  // radar off by default (not needed here)
  SyntheticObservationOptions observations;
  SfmSceneOptions() { sim.radar = false; }
};

struct SfmScene {
  sim::SimulatedFlight sim;
  std::unique_ptr<LocalFrame> frame;
  SyntheticObservations obs;
  std::vector<fusion::PoseWithCovariance> camera_priors;  // EKF, world_from_cam
  TerrainHeightFn terrain;                                // the truth DTM grid (1 m, bilinear)

  // A fresh Reconstruction: images at the EKF priors with GNSS priors.
  Reconstruction MakeReconstruction() const;
};

SfmScene MakeSfmScene(const SfmSceneOptions& options);

// Errors of the registered images of `rec` against the truth camera poses.
struct PoseErrors {
  size_t n = 0;
  double position_rmse_m = 0;  // no alignment (the model is georeferenced)
  double rotation_rmse_deg = 0;
  double max_position_m = 0;
  double max_rotation_deg = 0;
};
PoseErrors ComputePoseErrors(const Reconstruction& rec, const std::vector<Rigid3d>& truth_world_from_cam);
// The same for a list of poses (e.g. the priors), all frames.
PoseErrors ComputePoseErrors(const std::vector<Rigid3d>& world_from_cam,
                             const std::vector<Rigid3d>& truth_world_from_cam);
// Camera centre RMSE after the best-fit similarity (Umeyama, PAMI 13(4),
// 1991) of the registered images' centres onto the truth.
double AlignedPositionRmse(const Reconstruction& rec, const std::vector<Rigid3d>& truth_world_from_cam);

}  // namespace testing
}  // namespace sfm
}  // namespace orthofuse
