#include "orthofuse/sfm/reconstruction_io.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <sstream>

#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace sfm {
namespace {

// Two registered images and one not, two points.
Reconstruction Small() {
  Reconstruction rec;
  Camera cam;
  cam.model = {640, 480, 500, 501, 319.5, 239.5, -0.1, 0.01, 1e-3, -1e-3};
  rec.AddCamera(cam);
  for (image_t i = 0; i < 3; ++i) {
    Image im;
    im.image_id = i;
    im.camera_id = 1;
    im.name = "00000" + std::to_string(i) + ".jpg";
    im.t_ns = 1700000000123456789 + i * 800000000LL;
    const Eigen::Quaterniond q(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
    im.cam_from_world = Rigid3d(q, Eigen::Vector3d(1.0 * i, 2, 3)).Inverse();
    im.points2D.resize(3);
    im.points2D[1].xy = Eigen::Vector2d(10.25, 20.5);
    rec.AddImage(im);
    if (i < 2) rec.RegisterImage(i);
  }
  rec.AddPoint3D({1, 2, -40}, {{0, 1}, {1, 1}});
  rec.AddPoint3D({3.5, -2, -41}, {{0, 2}, {1, 0}});
  rec.point3D(1).color = {{10, 20, 30}};
  rec.UpdateReprojectionErrors();
  return rec;
}

std::vector<std::string> DataLines(const std::string& path) {
  std::istringstream in(ReadTextFile(path));
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) {
    if (!l.empty() && l[0] != '#') lines.push_back(l);
  }
  return lines;
}

TEST(WriteTumTrajectory, EveryFrameCameraToWorld) {
  const std::string dir = orthofuse::testing::MakeTempDir("sfm_io");
  const Reconstruction rec = Small();
  const LocalFrame frame(GeodeticPoint{45.05, 7.6, 260.0});
  WriteTumTrajectory(rec, frame, dir + "/trajectory.txt");
  const std::string text = ReadTextFile(dir + "/trajectory.txt");
  EXPECT_THAT(text, ::testing::HasSubstr("lat 45.050000000 deg"));
  EXPECT_THAT(text, ::testing::HasSubstr("frames not registered (prior pose written): 1 2"));
  const std::vector<std::string> lines = DataLines(dir + "/trajectory.txt");
  ASSERT_EQ(lines.size(), 3u);
  std::istringstream l(lines[1]);
  std::string t;
  double x, y, z, qx, qy, qz, qw;
  l >> t >> x >> y >> z >> qx >> qy >> qz >> qw;
  EXPECT_EQ(t, "1700000000.923456789");
  EXPECT_NEAR(x, 1.0, 1e-9);
  EXPECT_NEAR(y, 2.0, 1e-9);
  EXPECT_NEAR(z, 3.0, 1e-9);
  EXPECT_NEAR(std::abs(qx), 1.0, 1e-9);  // 180 deg about x
  EXPECT_NEAR(qw, 0.0, 1e-9);
}

TEST(WriteColmapText, CamerasImagesPointsInColmapConventions) {
  const std::string dir = orthofuse::testing::MakeTempDir("sfm_io") + "/sparse";
  const Reconstruction rec = Small();
  WriteColmapText(rec, dir);
  const std::vector<std::string> cams = DataLines(dir + "/cameras.txt");
  ASSERT_EQ(cams.size(), 1u);
  // COLMAP's pixel origin is the corner of the first pixel: cx + 0.5.
  EXPECT_EQ(cams[0], "1 OPENCV 640 480 500 501 320 240 -0.1 0.01 0.001 -0.001");

  const std::vector<std::string> images = DataLines(dir + "/images.txt");
  ASSERT_EQ(images.size(), 4u);  // two registered images, two lines each
  std::istringstream h(images[2]);
  unsigned id, cam;
  double qw, qx, qy, qz, tx, ty, tz;
  std::string name;
  h >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> cam >> name;
  EXPECT_EQ(id, 2u);  // frame 1 + 1
  EXPECT_EQ(name, "000001.jpg");
  const Rigid3d& expected = rec.image(1).cam_from_world;
  EXPECT_NEAR(qw, expected.rotation.w(), 1e-12);
  EXPECT_NEAR(qx, expected.rotation.x(), 1e-12);
  EXPECT_NEAR(tx, expected.translation.x(), 1e-9);
  EXPECT_NEAR(tz, expected.translation.z(), 1e-9);
  // Keypoints +0.5 px, the point ids (or -1).
  EXPECT_EQ(images[3], "0.5000 0.5000 2 10.7500 21.0000 1 0.5000 0.5000 -1");

  const std::vector<std::string> points = DataLines(dir + "/points3D.txt");
  ASSERT_EQ(points.size(), 2u);
  EXPECT_THAT(points[0], ::testing::StartsWith("1 1.000000 2.000000 -40.000000 10 20 30 "));
  EXPECT_THAT(points[0], ::testing::EndsWith(" 1 1 2 1"));  // (IMAGE_ID, POINT2D_IDX) pairs
  EXPECT_THAT(points[1], ::testing::EndsWith(" 1 2 2 0"));
  EXPECT_THAT(ReadTextFile(dir + "/points3D.txt"),
              ::testing::HasSubstr("# Number of points: 2, mean track length: 2"));
}

TEST(WritePointsPly, BinaryLittleEndianDoubles) {
  const std::string dir = orthofuse::testing::MakeTempDir("sfm_io");
  const Reconstruction rec = Small();
  WritePointsPly(rec, LocalFrame(GeodeticPoint{45.05, 7.6, 260.0}), dir + "/points.ply");
  const std::string data = ReadTextFile(dir + "/points.ply");
  const std::string end = "end_header\n";
  const size_t body = data.find(end);
  ASSERT_NE(body, std::string::npos);
  EXPECT_THAT(data.substr(0, body), ::testing::HasSubstr("element vertex 2\nproperty double x"));
  ASSERT_EQ(data.size() - body - end.size(), 2u * 27u);
  double xyz[3];
  std::memcpy(xyz, data.data() + body + end.size() + 27, 24);
  EXPECT_EQ(xyz[0], 3.5);
  EXPECT_EQ(xyz[1], -2.0);
  EXPECT_EQ(xyz[2], -41.0);
  EXPECT_EQ(static_cast<uint8_t>(data[body + end.size() + 24]), 10);
}

}  // namespace
}  // namespace sfm
}  // namespace orthofuse
