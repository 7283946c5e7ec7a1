// The sparse model the mapper builds and bundle adjustment refines: cameras
// (intrinsics + mounting on the body), images (one per flight frame, with
// keypoints, sensor priors and the estimated pose) and 3D points with their
// tracks. Everything is in the world frame W of the flight (ENU at the
// origin, metres): the sensor priors are georeferenced, so the model needs no
// separate alignment.
//
// Pixel convention: keypoints are in the *distorted* image, origin at the
// centre of the top-left pixel (feature::Keypoint). The COLMAP writer shifts
// by +0.5 px to COLMAP's corner origin.
//
//   sfm::Reconstruction rec;
//   camera_t cam = rec.AddCamera({kInvalidCameraId, flight.cam.model, flight.cam.body_from_cam});
//   for (...) rec.AddImage(image);            // ids 0, 1, 2, ... in flight order
//   point3D_t id = rec.AddPoint3D(xyz, {{0, 17}, {1, 4}});
//   rec.AddObservation(id, {2, 9});
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/camera.h"
#include "orthofuse/sensor/flight.h"
#include "orthofuse/sfm/types.h"

namespace orthofuse {
namespace sfm {

struct Camera {
  camera_t camera_id = kInvalidCameraId;  // assigned by Reconstruction::AddCamera
  CameraModel model;                      // intrinsics + radial-tangential distortion, pixels
  Rigid3d body_from_cam;                  // mounting (p_body = body_from_cam * p_cam)
};

// What the sensors say about an image, in W.
struct ImagePrior {
  // Fused GNSS/IMU pose of the camera (fusion::CameraPriors): the initial
  // pose of the image and the attitude prior. `covariance` is the 6x6 of
  // [rotation error (rad, world frame, left perturbation:
  // R_true = Exp(dtheta) * R), position (m)], as fusion::PoseWithCovariance.
  bool has_pose = false;
  Rigid3d world_from_cam;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();

  // GNSS antenna position at the frame time, interpolated between the two
  // nearest fixes (sfm/priors.h); its 3x3 covariance (m^2, ENU). Absent in a
  // GNSS gap.
  bool has_gnss = false;
  Eigen::Vector3d antenna_in_world = Eigen::Vector3d::Zero();
  Eigen::Matrix3d antenna_covariance = Eigen::Matrix3d::Identity();
  GnssFix fix = GnssFix::kNone;  // the worse of the two interpolated fixes
};

// Why an image is flagged (bits of Image::flags).
enum ImageFlag : uint32_t {
  kFlagNone = 0,
  kFlagNoGnssPrior = 1u << 0,    // in a GNSS gap: no position prior
  kFlagNoPosePrior = 1u << 1,    // no fused pose: no attitude prior
  kFlagSeededAtPrior = 1u << 2,  // registered at its prior pose (start, or PnP failed), then refined by BA
  kFlagNotRegistered = 1u << 3,  // could not be registered: pose = prior, not in the model
};

// Keypoint of an image and, once triangulated, its 3D point.
struct Point2D {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // distorted pixels
  track_t track_id = kInvalidTrackId;            // feature track (TrackSet), if any
  point3D_t point3D_id = kInvalidPoint3DId;      // observed 3D point, if any
  bool HasPoint3D() const { return point3D_id != kInvalidPoint3DId; }
};

struct Image {
  image_t image_id = kInvalidImageId;  // == frame index
  camera_t camera_id = kInvalidCameraId;
  std::string name;        // frame file name
  int64_t t_ns = 0;        // frame time, common clock
  Rigid3d cam_from_world;  // the estimate (prior until registered)
  bool registered = false;
  uint32_t flags = kFlagNone;  // ImageFlag bits
  ImagePrior prior;
  std::vector<Point2D> points2D;

  Rigid3d world_from_cam() const { return cam_from_world.Inverse(); }
  Eigen::Vector3d ProjectionCenter() const {
    return cam_from_world.rotation.conjugate() * -cam_from_world.translation;
  }
  uint32_t num_points3D() const { return num_points3D_; }

 private:
  friend class Reconstruction;
  uint32_t num_points3D_ = 0;  // points2D with a 3D point
};

struct Point3D {
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();  // world, m
  std::vector<TrackElement> track;                // observations (>= 2 in a model)
  double error_px = -1;                           // mean reprojection error, -1 = not computed
  std::array<uint8_t, 3> color{{128, 128, 128}};  // RGB for the PLY / COLMAP outputs
  track_t track_id = kInvalidTrackId;             // the feature track it was triangulated from
};

class Reconstruction {
 public:
  // Assigns ids 1, 2, ...; returns the id.
  camera_t AddCamera(Camera camera);
  // image.image_id must be NumImages() (ids are dense frame indices) and
  // image.camera_id an existing camera; points2D must not carry 3D points.
  void AddImage(Image image);

  // New point with the given observations (each keypoint must be free and
  // its image registered). Ids start at 1.
  point3D_t AddPoint3D(const Eigen::Vector3d& xyz, std::vector<TrackElement> track,
                       track_t track_id = kInvalidTrackId);
  // Adds one observation to an existing point (keypoint must be free).
  void AddObservation(point3D_t point3D_id, const TrackElement& element);
  // Removes one observation; a point left with fewer than 2 observations is
  // deleted. Returns true if the point was deleted.
  bool DeleteObservation(image_t image_id, point2D_t point2D_idx);
  void DeletePoint3D(point3D_t point3D_id);

  void RegisterImage(image_t image_id);
  // Unregisters and removes all its observations (and the points left with
  // fewer than 2).
  void DeRegisterImage(image_t image_id);

  size_t NumCameras() const { return cameras_.size(); }
  size_t NumImages() const { return images_.size(); }
  size_t NumPoints3D() const { return points3D_.size(); }
  size_t NumRegisteredImages() const;
  std::vector<image_t> RegisteredImageIds() const;

  const Camera& camera(camera_t id) const;
  Camera& camera(camera_t id);
  const Image& image(image_t id) const;
  Image& image(image_t id);
  const Point3D& point3D(point3D_t id) const;
  Point3D& point3D(point3D_t id);
  bool ExistsPoint3D(point3D_t id) const { return points3D_.count(id) != 0; }

  const std::vector<Camera>& cameras() const { return cameras_; }
  const std::vector<Image>& images() const { return images_; }
  const std::unordered_map<point3D_t, Point3D>& points3D() const { return points3D_; }
  // Point ids in increasing order (deterministic iteration).
  std::vector<point3D_t> Point3DIds() const;

  // Lever arm of the GNSS antenna in the body frame, m (Flight::gnss).
  const Eigen::Vector3d& gnss_lever_arm_in_body() const { return gnss_lever_arm_in_body_; }
  void set_gnss_lever_arm_in_body(const Eigen::Vector3d& lever) { gnss_lever_arm_in_body_ = lever; }

  size_t ComputeNumObservations() const;
  double ComputeMeanTrackLength() const;
  // Pixel residual of one observation; false if the point is behind the camera.
  bool ReprojectionError(const Point3D& point, const TrackElement& element, double* error_px) const;
  // Updates every point's error_px and returns the RMS over all observations, px.
  double UpdateReprojectionErrors();

 private:
  std::vector<Camera> cameras_;  // camera_id = index + 1
  std::vector<Image> images_;
  std::unordered_map<point3D_t, Point3D> points3D_;
  point3D_t next_point3D_id_ = 1;
  Eigen::Vector3d gnss_lever_arm_in_body_ = Eigen::Vector3d::Zero();
};

// Pixel of a world point in an image (distorted); false if behind the camera.
bool ProjectToImage(const CameraModel& camera, const Rigid3d& cam_from_world,
                    const Eigen::Vector3d& p_in_world, Eigen::Vector2d* pixel);

}  // namespace sfm
}  // namespace orthofuse
