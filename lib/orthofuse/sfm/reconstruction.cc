#include "orthofuse/sfm/reconstruction.h"

#include <algorithm>
#include <cmath>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace sfm {

camera_t Reconstruction::AddCamera(Camera camera) {
  camera.camera_id = static_cast<camera_t>(cameras_.size() + 1);
  cameras_.push_back(std::move(camera));
  return cameras_.back().camera_id;
}

void Reconstruction::AddImage(Image image) {
  ORTHOFUSE_CHECK(image.image_id == images_.size(), "image ids must be dense frame indices");
  ORTHOFUSE_CHECK(image.camera_id >= 1 && image.camera_id <= cameras_.size(), "unknown camera");
  for (const Point2D& p : image.points2D) ORTHOFUSE_CHECK(!p.HasPoint3D(), "new image with 3D points");
  image.num_points3D_ = 0;
  image.registered = false;
  images_.push_back(std::move(image));
}

const Camera& Reconstruction::camera(camera_t id) const {
  ORTHOFUSE_CHECK(id >= 1 && id <= cameras_.size(), "unknown camera id");
  return cameras_[id - 1];
}
Camera& Reconstruction::camera(camera_t id) {
  ORTHOFUSE_CHECK(id >= 1 && id <= cameras_.size(), "unknown camera id");
  return cameras_[id - 1];
}
const Image& Reconstruction::image(image_t id) const {
  ORTHOFUSE_CHECK(id < images_.size(), "unknown image id");
  return images_[id];
}
Image& Reconstruction::image(image_t id) {
  ORTHOFUSE_CHECK(id < images_.size(), "unknown image id");
  return images_[id];
}
const Point3D& Reconstruction::point3D(point3D_t id) const {
  auto it = points3D_.find(id);
  ORTHOFUSE_CHECK(it != points3D_.end(), "unknown point3D id");
  return it->second;
}
Point3D& Reconstruction::point3D(point3D_t id) {
  auto it = points3D_.find(id);
  ORTHOFUSE_CHECK(it != points3D_.end(), "unknown point3D id");
  return it->second;
}

point3D_t Reconstruction::AddPoint3D(const Eigen::Vector3d& xyz, std::vector<TrackElement> track,
                                     track_t track_id) {
  const point3D_t id = next_point3D_id_++;
  for (const TrackElement& e : track) {
    Image& im = image(e.image_id);
    ORTHOFUSE_CHECK(im.registered, "observation in an unregistered image");
    ORTHOFUSE_CHECK(e.point2D_idx < im.points2D.size(), "point2D index out of range");
    Point2D& p = im.points2D[e.point2D_idx];
    ORTHOFUSE_CHECK(!p.HasPoint3D(), "keypoint already observes a point");
    p.point3D_id = id;
    ++im.num_points3D_;
  }
  Point3D& point = points3D_[id];
  point.xyz = xyz;
  point.track = std::move(track);
  point.track_id = track_id;
  return id;
}

void Reconstruction::AddObservation(point3D_t point3D_id, const TrackElement& e) {
  Point3D& point = this->point3D(point3D_id);
  Image& im = image(e.image_id);
  ORTHOFUSE_CHECK(im.registered, "observation in an unregistered image");
  ORTHOFUSE_CHECK(e.point2D_idx < im.points2D.size(), "point2D index out of range");
  Point2D& p = im.points2D[e.point2D_idx];
  ORTHOFUSE_CHECK(!p.HasPoint3D(), "keypoint already observes a point");
  p.point3D_id = point3D_id;
  ++im.num_points3D_;
  point.track.push_back(e);
}

bool Reconstruction::DeleteObservation(image_t image_id, point2D_t point2D_idx) {
  Image& im = image(image_id);
  ORTHOFUSE_CHECK(point2D_idx < im.points2D.size(), "point2D index out of range");
  Point2D& p = im.points2D[point2D_idx];
  if (!p.HasPoint3D()) return false;
  const point3D_t id = p.point3D_id;
  Point3D& point = this->point3D(id);
  if (point.track.size() <= 2) {
    DeletePoint3D(id);
    return true;
  }
  auto& track = point.track;
  track.erase(std::remove(track.begin(), track.end(), TrackElement{image_id, point2D_idx}), track.end());
  p.point3D_id = kInvalidPoint3DId;
  --im.num_points3D_;
  return false;
}

void Reconstruction::DeletePoint3D(point3D_t point3D_id) {
  auto it = points3D_.find(point3D_id);
  ORTHOFUSE_CHECK(it != points3D_.end(), "unknown point3D id");
  for (const TrackElement& e : it->second.track) {
    Image& im = images_[e.image_id];
    im.points2D[e.point2D_idx].point3D_id = kInvalidPoint3DId;
    --im.num_points3D_;
  }
  points3D_.erase(it);
}

void Reconstruction::RegisterImage(image_t image_id) { image(image_id).registered = true; }

void Reconstruction::DeRegisterImage(image_t image_id) {
  Image& im = image(image_id);
  for (point2D_t i = 0; i < im.points2D.size(); ++i) {
    if (im.points2D[i].HasPoint3D()) DeleteObservation(image_id, i);
  }
  im.registered = false;
}

size_t Reconstruction::NumRegisteredImages() const {
  size_t n = 0;
  for (const Image& im : images_) n += im.registered ? 1 : 0;
  return n;
}

std::vector<image_t> Reconstruction::RegisteredImageIds() const {
  std::vector<image_t> ids;
  for (const Image& im : images_) {
    if (im.registered) ids.push_back(im.image_id);
  }
  return ids;
}

std::vector<point3D_t> Reconstruction::Point3DIds() const {
  std::vector<point3D_t> ids;
  ids.reserve(points3D_.size());
  for (const auto& [id, p] : points3D_) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  return ids;
}

size_t Reconstruction::ComputeNumObservations() const {
  size_t n = 0;
  for (const auto& [id, p] : points3D_) n += p.track.size();
  return n;
}

double Reconstruction::ComputeMeanTrackLength() const {
  return points3D_.empty() ? 0.0 : static_cast<double>(ComputeNumObservations()) / points3D_.size();
}

bool ProjectToImage(const CameraModel& camera, const Rigid3d& cam_from_world,
                    const Eigen::Vector3d& p_in_world, Eigen::Vector2d* pixel) {
  return camera.Project(cam_from_world * p_in_world, pixel);
}

bool Reconstruction::ReprojectionError(const Point3D& point, const TrackElement& e, double* error_px) const {
  const Image& im = images_[e.image_id];
  Eigen::Vector2d px;
  if (!ProjectToImage(camera(im.camera_id).model, im.cam_from_world, point.xyz, &px)) return false;
  *error_px = (px - im.points2D[e.point2D_idx].xy).norm();
  return true;
}

double Reconstruction::UpdateReprojectionErrors() {
  double sum_sq = 0;
  size_t n = 0;
  for (auto& [id, point] : points3D_) {
    double sum = 0;
    for (const TrackElement& e : point.track) {
      double err = 0;
      if (!ReprojectionError(point, e, &err)) err = 1e6;  // behind the camera: counted as huge
      sum += err;
      sum_sq += err * err;
      ++n;
    }
    point.error_px = point.track.empty() ? -1 : sum / point.track.size();
  }
  return n == 0 ? 0.0 : std::sqrt(sum_sq / n);
}

}  // namespace sfm
}  // namespace orthofuse
