#include "orthofuse/sfm/reconstruction.h"

#include <gtest/gtest.h>

namespace orthofuse {
namespace sfm {
namespace {

Reconstruction ThreeImages() {
  Reconstruction rec;
  Camera cam;
  cam.model = {640, 480, 500, 500, 319.5, 239.5, 0, 0, 0, 0};
  EXPECT_EQ(rec.AddCamera(cam), 1u);
  for (image_t i = 0; i < 3; ++i) {
    Image im;
    im.image_id = i;
    im.camera_id = 1;
    // Nadir-free simple geometry: cameras on the x axis looking along +z.
    im.cam_from_world = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-1.0 * i, 0, 0));
    im.points2D.resize(4);
    rec.AddImage(im);
    rec.RegisterImage(i);
  }
  return rec;
}

TEST(Reconstruction, ObservationsKeepTracksAndCountsConsistent) {
  Reconstruction rec = ThreeImages();
  const point3D_t a = rec.AddPoint3D({0, 0, 10}, {{0, 1}, {1, 2}});
  EXPECT_EQ(a, 1u);
  rec.AddObservation(a, {2, 3});
  EXPECT_EQ(rec.point3D(a).track.size(), 3u);
  EXPECT_EQ(rec.image(2).points2D[3].point3D_id, a);
  EXPECT_EQ(rec.image(2).num_points3D(), 1u);
  const point3D_t b = rec.AddPoint3D({1, 1, 10}, {{0, 0}, {2, 0}});
  EXPECT_EQ(b, 2u);
  EXPECT_EQ(rec.ComputeNumObservations(), 5u);
  EXPECT_DOUBLE_EQ(rec.ComputeMeanTrackLength(), 2.5);

  // Removing one of three observations keeps the point ...
  EXPECT_FALSE(rec.DeleteObservation(1, 2));
  EXPECT_EQ(rec.point3D(a).track.size(), 2u);
  EXPECT_FALSE(rec.image(1).points2D[2].HasPoint3D());
  // ... removing one of two deletes it and frees the other keypoint.
  EXPECT_TRUE(rec.DeleteObservation(2, 0));
  EXPECT_FALSE(rec.ExistsPoint3D(b));
  EXPECT_FALSE(rec.image(0).points2D[0].HasPoint3D());
  EXPECT_EQ(rec.image(0).num_points3D(), 1u);

  rec.DeRegisterImage(2);
  EXPECT_FALSE(rec.ExistsPoint3D(a));
  EXPECT_EQ(rec.NumRegisteredImages(), 2u);
  EXPECT_EQ(rec.image(0).num_points3D(), 0u);
  EXPECT_EQ(rec.Point3DIds().size(), 0u);
}

TEST(Reconstruction, ReprojectionErrors) {
  Reconstruction rec = ThreeImages();
  // X = (0.5, 0, 10): in image i at x = (0.5 - i) / 10 * 500 + 319.5.
  for (image_t i = 0; i < 3; ++i)
    rec.image(i).points2D[0].xy = Eigen::Vector2d((0.5 - i) * 50 + 319.5, 239.5);
  rec.image(2).points2D[0].xy.y() += 3.0;  // 3 px off
  const point3D_t id = rec.AddPoint3D({0.5, 0, 10}, {{0, 0}, {1, 0}, {2, 0}});
  double e = 0;
  ASSERT_TRUE(rec.ReprojectionError(rec.point3D(id), {2, 0}, &e));
  EXPECT_NEAR(e, 3.0, 1e-9);
  EXPECT_NEAR(rec.UpdateReprojectionErrors(), std::sqrt(9.0 / 3.0), 1e-9);
  EXPECT_NEAR(rec.point3D(id).error_px, 1.0, 1e-9);
  EXPECT_EQ(rec.image(1).ProjectionCenter(), Eigen::Vector3d(1, 0, 0));
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
