// Photos whose pixels are turned by 180 deg relative to their metadata
// attitude, found from the images themselves.
//
// Real folders contain them: in brighton_beach the six photos of the second
// strip were rotated in Windows Photo Viewer (XMP CreatorTool says so; the
// pixels are turned losslessly, EXIF Orientation reset to 1), so their DJI
// gimbal yaw is 180 deg off what the pixels show and prior-guided matching
// across the strips would find nothing. Metadata cannot tell (a 180 deg turn
// keeps the image size), so:
//  1. every photo is decoded at reduced size (libjpeg DCT scaling to a width
//     >= min_decode_width_px) and gets features (ORB or SIFT);
//  2. each photo is matched with the next `window` photos by unguided
//     brute-force matching and 5-point RANSAC (no prior used), seeded;
//  3. for a verified pair (>= min_inliers) the measured relative rotation is
//     compared with the priors' relative rotation with 0 or 180 deg turns of
//     one photo about its optical axis; the better one, if within
//     max_error_deg and clearly better than the other, says whether the pair
//     has the same or the opposite turn parity;
//  4. each verified pair also votes per photo, absolutely: the baseline
//     direction of the matches in the photo's camera frame against the GPS
//     baseline seen with the prior attitude (opposite x-y directions = turned;
//     only baselines longer than 3 GPS sigmas vote);
//  5. parities are propagated over the pair graph (breadth first; a
//     contradiction is a warning, the first assignment stays), and in each
//     connected component the side the absolute votes call turned is turned
//     (on a tie the side with fewer photos: most metadata is trusted).
// Turned photos get world_from_cam * Rz(180 deg) (about the optical axis).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/pipeline/pipeline.h"

namespace orthofuse {
namespace photo {

struct HalfTurnCheckOptions {
  // Photos are decoded at 1/1, 1/2, 1/4 or 1/8 size, at least this wide, px (>= 100).
  int min_decode_width_px = 800;
  // Features per photo: ORB by default (on the three shared sets it finds the
  // same turned photos as SIFT at a fraction of the CPU time).
  feature::FeatureKind kind = feature::FeatureKind::kOrb;
  int max_features = 1000;       // features per photo (>= 50)
  int window = 2;                // pairs with the next N photos in capture order (>= 1)
  int min_inliers = 30;          // verified inliers for a pair to vote (>= 8)
  double max_error_deg = 25.0;   // rotation misfit of the accepted hypothesis, deg (> 0)
  double min_margin_deg = 30.0;  // the other hypothesis must be worse by this much, deg (>= 0)
  uint64_t seed = 1;             // RANSAC seed (threads: the caller's OpenMP setting)

  std::string Validate() const;
};

struct HalfTurnCheckResult {
  std::vector<bool> turned;  // per frame: the prior was turned by 180 deg
  size_t num_pairs = 0;      // pairs matched
  size_t num_votes = 0;      // pairs that decided a parity
  size_t num_conflicts = 0;  // votes contradicting the propagated parities
  double wall_s = 0;
  double cpu_s = 0;
  std::vector<std::string> warnings;
};

// Checks survey->camera_priors against the photos on disk and turns the
// priors of the photos found turned (see the file comment). Throws
// OptionsError on bad options, InputError naming a photo that cannot be
// decoded.
HalfTurnCheckResult CheckHalfTurns(pipeline::Survey* survey, const HalfTurnCheckOptions& options = {});

}  // namespace photo
}  // namespace orthofuse
