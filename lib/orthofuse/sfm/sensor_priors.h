// Sensor priors of the images and the initial Reconstruction of a flight.
//
// GNSS: the antenna position at a frame time is interpolated linearly
// between the two nearest gnss0 rows with a (usable) fix that bracket the
// frame time, and its covariance from their reported sigmas (linear in
// time, diagonal ENU, scaled and floored). Frames with no bracketing pair
// closer than max_interpolation_gap_s (a GNSS gap) get no GNSS prior and are
// flagged kFlagNoGnssPrior. Attitude and the initial pose come from the
// fused camera priors (fusion::CameraPriors).
//
//   std::vector<sfm::ImagePrior> priors = sfm::MakeImagePriors(flight, frame, camera_priors, {});
//   sfm::Reconstruction rec = sfm::MakeReconstruction(flight, features, priors);
#pragma once

#include <string>
#include <vector>

#include "orthofuse/feature/types.h"
#include "orthofuse/fusion/types.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/sensor/flight.h"
#include "orthofuse/sfm/reconstruction.h"

namespace orthofuse {
namespace sfm {

struct GnssPriorOptions {
  // The two fixes bracketing a frame may be at most this far apart, s.
  double max_interpolation_gap_s = 0.5;  // s, > 0
  // Reported sigmas are multiplied by sigma_scale and floored at min_sigma_m.
  double sigma_scale = 1.0;    // > 0
  double min_sigma_m = 0.005;  // m, > 0
  // Fix types used as priors.
  bool use_single = true;
  bool use_dgps = true;
  bool use_rtk_float = true;
  bool use_rtk_fixed = true;

  std::string Validate() const;
};

// One ImagePrior per flight.cam.frames entry. camera_priors (world_from_cam
// at each frame time, fusion::CameraPriors) has one entry per frame, or is
// empty: then no frame has a pose prior (no attitude prior, no initial pose;
// the mapper then cannot start). Throws OptionsError on bad options,
// InputError when camera_priors has the wrong size, a time that does not
// match its frame, or a non-finite value.
std::vector<ImagePrior> MakeImagePriors(const Flight& flight, const LocalFrame& frame,
                                        const std::vector<fusion::PoseWithCovariance>& camera_priors,
                                        const GnssPriorOptions& options);

// The GNSS part alone: the antenna prior at t_ns (has_gnss false in a gap).
ImagePrior InterpolateGnssPrior(const GnssSensor& gnss, const std::vector<Eigen::Vector3d>& antenna_in_world,
                                int64_t t_ns, const GnssPriorOptions& options);

// A Reconstruction with one camera (flight.cam), one unregistered image per
// frame at its prior pose, its keypoints (features[i] for frame i) and
// priors, and the GNSS lever arm. Images without a GNSS prior get
// kFlagNoGnssPrior, without a pose prior kFlagNoPosePrior. Throws
// InputError if features or priors do not have one entry per frame.
Reconstruction MakeReconstruction(const Flight& flight, const std::vector<feature::FeatureSet>& features,
                                  const std::vector<ImagePrior>& priors);

}  // namespace sfm
}  // namespace orthofuse
