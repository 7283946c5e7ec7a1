// Ids of the SfM module. An image is one camera frame of the flight and its
// id is the frame index in Flight::cam.frames (so ids are dense, in flight
// order); points and tracks are numbered as they are created.
#pragma once

#include <cstdint>
#include <limits>

namespace orthofuse {
namespace sfm {

using camera_t = uint32_t;   // one intrinsic calibration + mounting
using image_t = uint32_t;    // == frame index in the flight
using point2D_t = uint32_t;  // keypoint index inside one image
using point3D_t = uint64_t;  // triangulated point, >= 1
using track_t = uint32_t;    // feature track (TrackSet index)

constexpr camera_t kInvalidCameraId = std::numeric_limits<camera_t>::max();
constexpr image_t kInvalidImageId = std::numeric_limits<image_t>::max();
constexpr point2D_t kInvalidPoint2DIdx = std::numeric_limits<point2D_t>::max();
constexpr point3D_t kInvalidPoint3DId = std::numeric_limits<point3D_t>::max();
constexpr track_t kInvalidTrackId = std::numeric_limits<track_t>::max();

// One observation: keypoint `point2D_idx` of image `image_id`.
struct TrackElement {
  image_t image_id = kInvalidImageId;
  point2D_t point2D_idx = kInvalidPoint2DIdx;
  bool operator==(const TrackElement& o) const {
    return image_id == o.image_id && point2D_idx == o.point2D_idx;
  }
};

}  // namespace sfm
}  // namespace orthofuse
