// Photo-folder surveys: attitude conventions, intrinsics, folder handling on
// synthetic photos, and the real datasets of ../shared/datasets (skipped when
// absent): known values, and the priors' relative pose of two real photos vs
// the essential matrix of their verified matches (fails if a convention is
// wrong).
#include "orthofuse/photo/photo_survey.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <exiv2/exiv2.hpp>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/matching/match_flight.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace photo {
namespace {

namespace fs = std::filesystem;
using ::testing::Contains;
using ::testing::HasSubstr;

constexpr double kDeg = M_PI / 180.0;

std::string Dataset(const std::string& rel) {
  return (fs::path(testing::SourceDir()) / ".." / "shared" / "datasets" / rel).lexically_normal().string();
}

#define REQUIRE_DIR(path) \
  if (!fs::exists(path)) GTEST_SKIP() << "shared dataset not present: " << path

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) / kDeg;
}

size_t FrameIndex(const pipeline::Survey& s, const std::string& filename) {
  for (size_t i = 0; i < s.flight.cam.frames.size(); ++i) {
    if (s.flight.cam.frames[i].filename == filename) return i;
  }
  ADD_FAILURE() << filename << " not in the survey";
  return 0;
}

PhotoSurveyOptions NoHalfTurnCheck() {
  PhotoSurveyOptions o;
  o.check_half_turns = false;
  return o;
}

TEST(PhotoAttitude, DjiGimbalNadirLooksDownWithImageTopAlongYaw) {
  // Yaw 0 (north), pitch -90: optical axis down, image right east, image top north.
  Eigen::Matrix3d r = WorldFromCamDjiGimbal(0, -90, 0).toRotationMatrix();
  EXPECT_LT(AngleDeg(r.col(2), -Eigen::Vector3d::UnitZ()), 1e-9);
  EXPECT_LT(AngleDeg(r.col(0), Eigen::Vector3d::UnitX()), 1e-9);
  EXPECT_LT(AngleDeg(-r.col(1), Eigen::Vector3d::UnitY()), 1e-9);
  // Yaw 90 (east, clockwise from north): image top east, image right south.
  r = WorldFromCamDjiGimbal(90, -90, 0).toRotationMatrix();
  EXPECT_LT(AngleDeg(-r.col(1), Eigen::Vector3d::UnitX()), 1e-9);
  EXPECT_LT(AngleDeg(r.col(0), -Eigen::Vector3d::UnitY()), 1e-9);
  // Pitch 0: looking at the horizon along the yaw (here north).
  r = WorldFromCamDjiGimbal(0, 0, 0).toRotationMatrix();
  EXPECT_LT(AngleDeg(r.col(2), Eigen::Vector3d::UnitY()), 1e-9);
  // Pitch -80: 10 deg forward of nadir.
  r = WorldFromCamDjiGimbal(0, -80, 0).toRotationMatrix();
  EXPECT_NEAR(AngleDeg(r.col(2), -Eigen::Vector3d::UnitZ()), 10.0, 1e-9);
  EXPECT_GT(r.col(2).y(), 0);
}

TEST(PhotoAttitude, AirframeCameraFollowsPitchAndRoll) {
  Eigen::Matrix3d r = WorldFromCamAirframe(0, 0, 0).toRotationMatrix();
  EXPECT_LT(AngleDeg(r.col(2), -Eigen::Vector3d::UnitZ()), 1e-9);
  EXPECT_LT(AngleDeg(-r.col(1), Eigen::Vector3d::UnitY()), 1e-9);  // image top = nose = north
  // Nose up 10 deg: the belly (optical axis) tilts forwards (north at heading 0).
  r = WorldFromCamAirframe(0, 10, 0).toRotationMatrix();
  EXPECT_NEAR(AngleDeg(r.col(2), -Eigen::Vector3d::UnitZ()), 10.0, 1e-9);
  EXPECT_GT(r.col(2).y(), 0);
  // Right wing down 10 deg: the optical axis tilts left (west at heading 0).
  r = WorldFromCamAirframe(0, 0, 10).toRotationMatrix();
  EXPECT_LT(r.col(2).x(), 0);
  // Same as the DJI nadir gimbal at the same heading with no tilt.
  EXPECT_LT(RotationDistanceRad(WorldFromCamAirframe(61, 0, 0), WorldFromCamDjiGimbal(61, -90, 0)), 1e-12);
}

TEST(PhotoIntrinsics, FoldK3KeepsTheRadialProfile) {
  double err = 1;
  Eigen::Vector2d k = FoldK3(-0.1, 0.02, 0.0, 0.6, &err);
  EXPECT_NEAR(k[0], -0.1, 1e-12);
  EXPECT_NEAR(k[1], 0.02, 1e-12);
  EXPECT_LT(err, 1e-12);
  // The mirafiori lens (DewarpData k1 k2 k3) over its corner radius: the fit
  // must be far better than dropping k3.
  const double r = 0.52;
  k = FoldK3(-0.42275, 0.369101, -0.264306, r, &err);
  const double drop_k3_error = 0.264306 * std::pow(r, 7);
  EXPECT_LT(err, 0.2 * drop_k3_error);
}

PhotoMetadata GenericMeta(int w, int h) {
  PhotoMetadata m;
  m.width = w;
  m.height = h;
  return m;
}

TEST(PhotoIntrinsics, PrecedenceOfTheSources) {
  std::string src;
  // Focal plane resolution refers to the readout width, not the resized photo.
  PhotoMetadata m = GenericMeta(3600, 2700);
  m.focal_length_mm = 4.3;
  m.focal_plane_px_per_mm = 4000000.0 / 244 / 25.4;
  m.exif_pixel_x_dimension = 4000;
  CameraModel c = IntrinsicsFromMetadata(m, &src);
  EXPECT_NEAR(c.fx, 4.3 * 3600 / (4000 / m.focal_plane_px_per_mm), 1e-9);
  EXPECT_THAT(src, HasSubstr("FocalPlaneXResolution"));
  // Sensor table.
  m = GenericMeta(4000, 2250);
  m.model = "FC300S";
  m.focal_length_mm = 3.61;
  c = IntrinsicsFromMetadata(m, &src);
  EXPECT_NEAR(c.fx, 3.61 * 4000 / 6.17, 1e-9);
  EXPECT_DOUBLE_EQ(c.fy, c.fx);
  EXPECT_THAT(src, HasSubstr("sensor table (FC300S)"));
  // 35 mm equivalent.
  m = GenericMeta(3000, 2000);
  m.focal_length_35mm = 24;
  c = IntrinsicsFromMetadata(m, &src);
  EXPECT_NEAR(c.fx, 24.0 * std::hypot(3000, 2000) / std::hypot(36, 24), 1e-9);
  // Nothing: 60 deg horizontal field of view.
  m = GenericMeta(1000, 800);
  c = IntrinsicsFromMetadata(m, &src);
  EXPECT_NEAR(2 * std::atan(500.0 / c.fx) / kDeg, 60.0, 1e-9);
  EXPECT_NEAR(c.cx, 499.5, 1e-12);
  EXPECT_THAT(src, HasSubstr("60 deg"));
  // DJI calibrated focal beats EXIF; DewarpData beats both unless DewarpFlag = 1.
  m = GenericMeta(1600, 1300);
  m.focal_length_mm = 5.74;
  m.model = "FC300S";
  m.calibrated_focal_px = 1913.3;
  m.calibrated_cx_px = 800;
  m.calibrated_cy_px = 650;
  c = IntrinsicsFromMetadata(m, &src);
  EXPECT_DOUBLE_EQ(c.fx, 1913.3);
  EXPECT_DOUBLE_EQ(c.cx, 800);
  m.dewarp.valid = true;
  m.dewarp.fx = 1973.1;
  m.dewarp.fy = 1955.7;
  m.dewarp.cx_offset = -19.0;
  m.dewarp.cy_offset = -11.4;
  m.dewarp.k1 = -0.4;
  m.dewarp.p1 = 0.004;
  c = IntrinsicsFromMetadata(m, &src);
  EXPECT_DOUBLE_EQ(c.fx, 1973.1);
  EXPECT_DOUBLE_EQ(c.fy, 1955.7);
  EXPECT_DOUBLE_EQ(c.cx, 781.0);
  EXPECT_DOUBLE_EQ(c.cy, 638.6);
  EXPECT_NEAR(c.k1, -0.4, 1e-12);  // k3 = 0: nothing to fold
  EXPECT_NEAR(c.k2, 0.0, 1e-12);
  EXPECT_DOUBLE_EQ(c.p1, 0.004);
  m.dewarp_flag = 1;
  c = IntrinsicsFromMetadata(m, &src);
  EXPECT_DOUBLE_EQ(c.fx, 1913.3);
  EXPECT_DOUBLE_EQ(c.k1, 0.0);
}

// A synthetic geotagged photo: a w x h JPEG with EXIF GPS, time, and DJI XMP.
void WritePhoto(const std::string& path, int w, int h, double lat, double lon, double alt,
                const std::string& time, bool gps = true) {
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(90, 120, 150));
  ASSERT_TRUE(cv::imwrite(path, img));
  Exiv2::XmpProperties::registerNs("http://www.dji.com/drone-dji/1.0/", "drone-dji");
  auto image = Exiv2::ImageFactory::open(path);
  image->readMetadata();
  Exiv2::ExifData& exif = image->exifData();
  exif["Exif.Image.Make"] = "DJI";
  exif["Exif.Image.Model"] = "FC300S";
  exif["Exif.Photo.FocalLength"] = Exiv2::Rational(361, 100);
  exif["Exif.Photo.DateTimeOriginal"] = time;
  auto dms = [](double deg) {
    deg = std::abs(deg);
    const int d = static_cast<int>(deg);
    const int m = static_cast<int>((deg - d) * 60);
    const double s = ((deg - d) * 60 - m) * 60;
    return std::to_string(d) + "/1 " + std::to_string(m) + "/1 " + std::to_string(std::llround(s * 10000)) +
           "/10000";
  };
  if (gps) {
    exif["Exif.GPSInfo.GPSLatitudeRef"] = lat < 0 ? "S" : "N";
    exif["Exif.GPSInfo.GPSLatitude"] = dms(lat);
    exif["Exif.GPSInfo.GPSLongitudeRef"] = lon < 0 ? "W" : "E";
    exif["Exif.GPSInfo.GPSLongitude"] = dms(lon);
    exif["Exif.GPSInfo.GPSAltitudeRef"] = uint16_t(0);
    exif["Exif.GPSInfo.GPSAltitude"] = Exiv2::Rational(static_cast<int>(alt * 1000), 1000);
  }
  Exiv2::XmpData& xmp = image->xmpData();
  xmp["Xmp.drone-dji.RelativeAltitude"] = "+40.00";
  xmp["Xmp.drone-dji.GimbalYawDegree"] = "+90.00";
  xmp["Xmp.drone-dji.GimbalPitchDegree"] = "-90.00";
  xmp["Xmp.drone-dji.GimbalRollDegree"] = "+0.00";
  image->writeMetadata();
}

TEST(PhotoSurvey, SyntheticFolderSkipsDropsAndOrders) {
  const std::string dir = testing::MakeTempDir("photos");
  // Written out of time order; one without GPS, one of another size, a text
  // file and a broken "JPEG".
  WritePhoto(dir + "/c.jpg", 400, 300, 45.0002, 7.0, 300.0, "2024:05:01 10:00:04");
  WritePhoto(dir + "/a.JPG", 400, 300, 45.0, 7.0, 300.0, "2024:05:01 10:00:00");
  WritePhoto(dir + "/b.jpg", 400, 300, 45.0001, 7.0, 300.0, "2024:05:01 10:00:02");
  WritePhoto(dir + "/d.jpg", 400, 300, 45.0003, 7.0, 300.0, "2024:05:01 10:00:06", /*gps=*/false);
  WritePhoto(dir + "/e.jpg", 200, 150, 45.0004, 7.0, 300.0, "2024:05:01 10:00:08");
  std::ofstream(dir + "/notes.txt") << "not a photo\n";
  std::ofstream(dir + "/broken.jpg") << "not a jpeg";

  EXPECT_TRUE(IsPhotoFolder(dir));
  const pipeline::Survey s = LoadPhotoSurvey(dir, {});
  EXPECT_EQ(s.kind, "photos");
  ASSERT_EQ(s.flight.cam.frames.size(), 3u);
  EXPECT_EQ(s.flight.cam.frames[0].filename, "a.JPG");
  EXPECT_EQ(s.flight.cam.frames[1].filename, "b.jpg");
  EXPECT_EQ(s.flight.cam.frames[2].filename, "c.jpg");
  EXPECT_EQ(s.flight.cam.frames[1].t_ns - s.flight.cam.frames[0].t_ns, 2000000000);
  EXPECT_EQ(s.flight.cam.data_dir, fs::path(dir).lexically_normal().string());
  EXPECT_THAT(s.warnings, Contains(HasSubstr("d.jpg: no usable GPS position")));
  EXPECT_THAT(s.warnings, Contains(HasSubstr("e.jpg: camera 'FC300S' 200x150 differs")));
  EXPECT_THAT(s.warnings, Contains(HasSubstr("broken.jpg")));
  EXPECT_THAT(s.warnings, Contains(HasSubstr("sensor table (FC300S)")));
  // GNSS: one sample per photo, plain GPS sigmas; priors at the GPS positions.
  ASSERT_EQ(s.flight.gnss.samples.size(), 3u);
  EXPECT_EQ(s.flight.gnss.samples[2].fix, GnssFix::kSingle);
  EXPECT_DOUBLE_EQ(s.flight.gnss.samples[2].sigma_enu_m.x(), 3.0);
  EXPECT_DOUBLE_EQ(s.flight.gnss.samples[2].sigma_enu_m.z(), 5.0);
  ASSERT_EQ(s.camera_priors.size(), 3u);
  EXPECT_NEAR(s.camera_priors[2].world_from_x.translation.y(), 0.0002 * 111132, 1.0);  // ~22 m north
  EXPECT_NEAR(s.camera_priors[2].world_from_x.translation.x(), 0.0, 0.01);
  EXPECT_NEAR(std::sqrt(s.camera_priors[2].covariance(3, 3)), 3.0, 1e-12);
  EXPECT_NEAR(std::sqrt(s.camera_priors[2].covariance(2, 2)) / kDeg, 5.0, 1e-9);
  EXPECT_NEAR(s.camera_priors[1].velocity_in_world.y(), 0.0002 * 111132 / 4, 0.3);
  // Gimbal yaw 90: image top east.
  const Eigen::Matrix3d r = s.camera_priors[0].world_from_x.rotation.toRotationMatrix();
  EXPECT_LT(AngleDeg(-r.col(1), Eigen::Vector3d::UnitX()), 1e-6);
  // Ground 40 m (RelativeAltitude) below the cameras.
  EXPECT_NEAR(s.ground_height_m, -40.0, 0.01);
  EXPECT_NEAR(s.terrain.Height(0, 10), -40.0, 1e-3);
  EXPECT_EQ(s.terrain_source, pipeline::TerrainSource::kPlane);
  EXPECT_TRUE(s.terrain_from_sfm);
  EXPECT_TRUE(s.self_calibrate);
  EXPECT_EQ(s.extraction_width_px, 400);
  EXPECT_TRUE(s.flight.imu.samples.empty());
  EXPECT_FALSE(s.flight.radar.has_value());
}

TEST(PhotoSurvey, TooFewPhotosAndBadInputAreClearErrors) {
  const std::string dir = testing::MakeTempDir("photos");
  WritePhoto(dir + "/a.jpg", 64, 48, 45.0, 7.0, 300.0, "2024:05:01 10:00:00");
  WritePhoto(dir + "/b.jpg", 64, 48, 45.0001, 7.0, 300.0, "2024:05:01 10:00:02");
  WritePhoto(dir + "/c.jpg", 64, 48, 45.0002, 7.0, 300.0, "2024:05:01 10:00:04", /*gps=*/false);
  try {
    LoadPhotoSurvey(dir, {});
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("2 usable photos, need at least 3"));
    EXPECT_THAT(e.what(), HasSubstr("1 without GPS"));
    EXPECT_EQ(e.file(), fs::path(dir).lexically_normal().string());
  }
  EXPECT_THROW(LoadPhotoSurvey(dir + "/missing", {}), InputError);
  EXPECT_FALSE(IsPhotoFolder(dir + "/missing"));
  PhotoSurveyOptions bad;
  bad.gps_sigma_horizontal_m = 0;
  EXPECT_THAT(bad.Validate(), HasSubstr("gps_sigma_horizontal_m"));
  EXPECT_THROW(LoadPhotoSurvey(dir, bad), OptionsError);
  // A flight folder (cam0/) is not a photo folder.
  fs::create_directory(dir + "/cam0");
  EXPECT_FALSE(IsPhotoFolder(dir));
}

TEST(PhotoSurvey, MirafioriDjiRtk) {
  const std::string dir = Dataset("mirafiori_p4m_rtk/images");
  REQUIRE_DIR(dir);
  const pipeline::Survey s = LoadPhotoSurvey(dir, NoHalfTurnCheck());
  ASSERT_EQ(s.flight.cam.frames.size(), 33u);
  EXPECT_EQ(s.flight.cam.frames.front().filename, "DJI_0010.JPG");
  EXPECT_EQ(s.flight.cam.frames[29].filename, "DJI_0300.JPG");  // time order = name order here
  EXPECT_EQ(s.flight.cam.frames.back().filename, "DJI_0330.JPG");
  EXPECT_EQ(s.flight.cam.frames.front().t_ns, 1769435417000000000);  // 2026:01:26 13:50:17
  const GnssSample& g = s.flight.gnss.samples.front();
  EXPECT_EQ(g.fix, GnssFix::kRtkFixed);
  EXPECT_DOUBLE_EQ(g.sigma_enu_m.x(), 0.02);    // RtkStdLon 0.01053, floored
  EXPECT_DOUBLE_EQ(g.sigma_enu_m.z(), 0.0205);  // RtkStdHgt
  EXPECT_NEAR(g.position.lat_deg, 45.0315956666667, 1e-10);
  EXPECT_NEAR(g.position.height_m, 349.583, 1e-9);
  // DewarpData intrinsics.
  const CameraModel& c = s.flight.cam.model;
  EXPECT_EQ(c.width, 1600);
  EXPECT_DOUBLE_EQ(c.fx, 1973.0899658);
  EXPECT_NEAR(c.cx, 800 - 19.0419922, 1e-9);
  EXPECT_THAT(s.warnings, Contains(HasSubstr("DJI DewarpData (2022-03-02)")));
  // Ground: camera 0 at the origin, 44.47 m above take-off; median over the flight.
  EXPECT_NEAR(s.ground_height_m, -44.47, 0.1);
  // First photo: gimbal yaw 106.8, pitch -90.
  const Eigen::Matrix3d r = s.camera_priors.front().world_from_x.rotation.toRotationMatrix();
  EXPECT_LT(AngleDeg(r.col(2), -Eigen::Vector3d::UnitZ()), 0.01);
  EXPECT_NEAR(std::atan2(-r.col(1).x(), -r.col(1).y()) / kDeg, 106.8, 1e-6);
  EXPECT_EQ(s.extraction_width_px, 1600);
}

TEST(PhotoSurvey, BrightonDjiPlainGps) {
  const std::string dir = Dataset("brighton_beach/images");
  REQUIRE_DIR(dir);
  const pipeline::Survey s = LoadPhotoSurvey(dir, NoHalfTurnCheck());
  ASSERT_EQ(s.flight.cam.frames.size(), 18u);
  EXPECT_EQ(s.flight.gnss.samples[3].fix, GnssFix::kSingle);
  EXPECT_DOUBLE_EQ(s.flight.gnss.samples[3].sigma_enu_m.y(), 3.0);
  EXPECT_NEAR(s.flight.cam.model.fx, 3.61 * 4000 / 6.17, 1e-6);
  EXPECT_EQ(s.extraction_width_px, 1600);
  // 2016:06:23 16:31:59 -> 16:32:06 (DJI_0018 -> DJI_0019).
  EXPECT_EQ(s.flight.cam.frames[1].t_ns - s.flight.cam.frames[0].t_ns, 7000000000);
  EXPECT_NEAR(s.ground_height_m, -39.8, 0.5);
}

TEST(PhotoSurvey, SenecaSenseFly) {
  const std::string dir = Dataset("seneca_subset/images");
  REQUIRE_DIR(dir);
  const pipeline::Survey s = LoadPhotoSurvey(dir, NoHalfTurnCheck());
  ASSERT_EQ(s.flight.cam.frames.size(), 35u);
  // AltitudeWGS84 (ellipsoidal): no geoid warning.
  EXPECT_NEAR(s.flight.gnss.samples[0].position.height_m, 285.118988, 1e-9);
  EXPECT_THAT(s.warnings, ::testing::Not(Contains(HasSubstr("geoid"))));
  // FocalPlaneXResolution 4000000/244 px/inch at the 4000 px readout, photo 3600 px.
  EXPECT_NEAR(s.flight.cam.model.fx, 4.3 * 3600 / (4000 / (4000000.0 / 244 / 25.4)), 1e-6);
  // Ground: median over photos of AltitudeWGS84 - Height - 285.118988 (the
  // origin) = -73.7465 from metadata_exiftool.csv (ENU z differs from the
  // height difference by < 1 cm over this area).
  EXPECT_NEAR(s.ground_height_m, -73.7465, 0.02);
  const Eigen::Matrix3d r = s.camera_priors.front().world_from_x.rotation.toRotationMatrix();
  EXPECT_NEAR(std::atan2(-r.col(1).x(), -r.col(1).y()) / kDeg, 61.38, 0.1);
}

// The priors' relative pose of two real photos vs the verified essential
// matrix (RANSAC alone: the prior is not used by the matcher or verifier).
struct PairCheck {
  size_t num_inliers = 0;
  double rotation_error_deg = 180;
  double direction_error_deg = 180;
};

PairCheck CheckPair(const pipeline::Survey& s, const std::string& file_a, const std::string& file_b) {
  PairCheck out;
  const size_t ia = FrameIndex(s, file_a), ib = FrameIndex(s, file_b);
  const CameraModel& cam = s.flight.cam.model;
  feature::ExtractorOptions fo;
  fo.kind = feature::FeatureKind::kSift;
  fo.max_features = 4000;
  fo.grid_cell_px = 0;
  const int reduce = cam.width > 2000 ? 4 : 2;
  fo.sift.max_working_width_px = cam.width / reduce;  // work at the decoded size
  std::vector<feature::FeatureSet> features;
  for (size_t i : {ia, ib}) {
    // Decoded at 1/2 or 1/4 size (libjpeg DCT scaling) to keep the test fast.
    const int flag = reduce == 4 ? cv::IMREAD_REDUCED_GRAYSCALE_4 : cv::IMREAD_REDUCED_GRAYSCALE_2;
    const cv::Mat img = cv::imread(s.flight.cam.FramePath(i), flag);
    EXPECT_FALSE(img.empty());
    features.push_back(feature::ExtractFeaturesFromReduced(img, cam.width, cam.height, cv::Mat(), fo));
  }
  std::vector<matching::CameraPrior> priors;
  for (size_t i : {ia, ib})
    priors.push_back({s.camera_priors[i].world_from_x, s.camera_priors[i].covariance});
  matching::MatchFlightOptions mo;
  mo.matcher.kind = matching::MatcherKind::kBruteForce;
  mo.verify.use_prior = false;
  mo.verify.max_error_px = 4.0;  // features from a 1/2-1/4 size image, full-resolution pixels
  const matching::Ground ground{&s.terrain, s.ground_height_m};
  const std::vector<matching::PairMatches> m =
      matching::MatchFlight(features, priors, cam, ground, {{0, 1, true, 0}}, mo);
  if (m.size() != 1 || !m[0].verified) return out;
  out.num_inliers = m[0].matches.size();
  const Rigid3d b_from_a = priors[1].world_from_cam.Inverse() * priors[0].world_from_cam;
  out.rotation_error_deg =
      RotationDistanceRad(Eigen::Quaterniond(m[0].b_from_a_rotation), b_from_a.rotation) / kDeg;
  out.direction_error_deg = AngleDeg(m[0].b_from_a_direction, b_from_a.translation);
  return out;
}

TEST(PhotoConvention, DjiGimbalMatchesTheEssentialMatrix) {
  const std::string dir = Dataset("mirafiori_p4m_rtk/images");
  REQUIRE_DIR(dir);
  const pipeline::Survey s = LoadPhotoSurvey(dir, NoHalfTurnCheck());
  // Along the strip (3 m apart, RTK) and across strips (yaw +107 vs -73: a
  // wrong yaw sign or a 90 / 180 deg error of the camera axes fails these).
  for (const auto& [a, b] : {std::pair<const char*, const char*>{"DJI_0010.JPG", "DJI_0020.JPG"},
                             {"DJI_0130.JPG", "DJI_0140.JPG"}}) {
    SCOPED_TRACE(std::string(a) + " - " + b);
    const PairCheck c = CheckPair(s, a, b);
    EXPECT_GE(c.num_inliers, 100u);
    EXPECT_LT(c.rotation_error_deg, 3.0);
    EXPECT_LT(c.direction_error_deg, 10.0);
  }
}

TEST(PhotoConvention, HalfTurnedBrightonStripIsFoundAndTurned) {
  // DJI_0024 ... DJI_0029 were rotated by 180 deg in Windows Photo Viewer
  // (XMP CreatorTool); their gimbal yaw is the aircraft's.
  const std::string dir = Dataset("brighton_beach/images");
  REQUIRE_DIR(dir);
  const pipeline::Survey raw = LoadPhotoSurvey(dir, NoHalfTurnCheck());
  PairCheck c = CheckPair(raw, "DJI_0023.JPG", "DJI_0024.JPG");
  EXPECT_GE(c.num_inliers, 50u);
  EXPECT_GT(c.rotation_error_deg, 170.0);  // the metadata is off by a half turn
  const pipeline::Survey s = LoadPhotoSurvey(dir, {});
  ASSERT_EQ(s.camera_priors.size(), raw.camera_priors.size());
  for (size_t i = 0; i < s.camera_priors.size(); ++i) {
    const std::string& name = s.flight.cam.frames[i].filename;
    const bool turned = name >= "DJI_0024.JPG" && name <= "DJI_0029.JPG";
    EXPECT_NEAR(RotationDistanceRad(s.camera_priors[i].world_from_x.rotation,
                                    raw.camera_priors[i].world_from_x.rotation) /
                    kDeg,
                turned ? 180.0 : 0.0, 1e-6)
        << name;
  }
  EXPECT_THAT(s.warnings, Contains(HasSubstr("6 photos show pixels turned by 180 deg")));
  for (const auto& [a, b] : {std::pair<const char*, const char*>{"DJI_0023.JPG", "DJI_0024.JPG"},
                             {"DJI_0029.JPG", "DJI_0030.JPG"}}) {
    SCOPED_TRACE(std::string(a) + " - " + b);
    c = CheckPair(s, a, b);
    EXPECT_GE(c.num_inliers, 50u);
    EXPECT_LT(c.rotation_error_deg, 5.0);
    EXPECT_LT(c.direction_error_deg, 20.0);
  }
}

TEST(PhotoConvention, SenseFlyAirframeMatchesTheEssentialMatrix) {
  const std::string dir = Dataset("seneca_subset/images");
  REQUIRE_DIR(dir);
  const pipeline::Survey s = LoadPhotoSurvey(dir, NoHalfTurnCheck());
  // Consecutive photos of the first strip. The autopilot's pitch / roll are
  // noisy (photo_survey.h), so medians over pairs: with the image top along
  // the nose the baseline direction is within ~15 deg; a 90 deg mount error
  // puts it ~80 deg off, a 180 deg one ~180.
  std::vector<double> rot, dir_err;
  for (int i = 460; i < 465; ++i) {
    const PairCheck c =
        CheckPair(s, "IMG_0" + std::to_string(i) + ".jpg", "IMG_0" + std::to_string(i + 1) + ".jpg");
    rot.push_back(c.rotation_error_deg);
    dir_err.push_back(c.direction_error_deg);
  }
  std::sort(rot.begin(), rot.end());
  std::sort(dir_err.begin(), dir_err.end());
  EXPECT_LT(rot[2], 20.0);
  EXPECT_LT(dir_err[2], 30.0);
}

// pipeline::Run on a folder of 5 real RTK photos (mirafiori, 1600x1300, along
// one strip): the photo hook, registration, accuracy vs the RTK positions.
TEST(PhotoPipeline, RunOnFiveRtkPhotos) {
  const std::string src = Dataset("mirafiori_p4m_rtk/images");
  REQUIRE_DIR(src);
  const std::string dir = testing::MakeTempDir("photos") + "/images";
  fs::create_directory(dir);
  for (const char* f : {"DJI_0030.JPG", "DJI_0040.JPG", "DJI_0050.JPG", "DJI_0060.JPG", "DJI_0070.JPG"}) {
    fs::copy_file(fs::path(src) / f, fs::path(dir) / f);
  }
  std::ofstream(dir + "/README.txt") << "not a photo\n";
  pipeline::PipelineOptions options;
  options.ortho.gsd_m = 0.10;  // coarse: the test checks the run, not the ortho detail
  options.sfm.global_ba.min_images_for_self_calibration = 100;  // 5 frames cannot self-calibrate
  const std::string out = testing::MakeTempDir("photos_out");
  const pipeline::PipelineReport r = pipeline::Run(dir, out, options);
  EXPECT_EQ(r.kind, "photos");
  EXPECT_EQ(r.num_frames, 5u);
  EXPECT_EQ(r.num_registered, 5u);
  EXPECT_LT(r.reprojection_rmse_px, 1.0);
  EXPECT_LT(r.gnss_residual_rms_m, 0.05);  // RtkStd 1-2 cm
  EXPECT_TRUE(fs::exists(out + "/ortho.tif"));
  EXPECT_EQ(r.ortho_epsg, 32632);
}

// pipeline::Run on 12 real plain-GPS photos (brighton, 4000x2250, two strips,
// the second half-turned after capture): the two-view relative-pose seeding
// of the SfM (no RTK) registers every frame at < 1 px, and the cameras agree
// with the EXIF GPS within its stated 3 m (horizontal) / 5 m (vertical).
// Seeded at the plain-GPS priors with the normal 3 px triangulation check,
// 3 of the 18 photos of the set registered (docs/photos.md).
TEST(PhotoPipeline, RunOnTwelvePlainGpsPhotos) {
  const std::string src = Dataset("brighton_beach/images");
  REQUIRE_DIR(src);
  const std::string dir = testing::MakeTempDir("photos_gps") + "/images";
  fs::create_directory(dir);
  for (int i = 18; i <= 29; ++i) {
    const std::string f = "DJI_00" + std::to_string(i) + ".JPG";
    fs::copy_file(fs::path(src) / f, fs::path(dir) / f);
  }
  pipeline::PipelineOptions options;
  options.ortho.gsd_m = 0.25;  // coarse: the test checks the registration, not the ortho detail
  const std::string out = testing::MakeTempDir("photos_gps_out");
  const pipeline::PipelineReport r = pipeline::Run(dir, out, options);
  EXPECT_EQ(r.kind, "photos");
  EXPECT_EQ(r.num_frames, 12u);
  EXPECT_EQ(r.num_registered, 12u);
  EXPECT_LT(r.reprojection_rmse_px, 1.0);
  EXPECT_LT(r.gnss_residual_rms_m, 3.0);
  EXPECT_THAT(r.warnings, Contains(HasSubstr("two-view relative poses")));
  // Per camera, against its own EXIF GPS (trajectory.txt vs prior_trajectory.txt: camera centres).
  auto read = [](const std::string& path) {
    std::vector<Eigen::Vector3d> c;
    std::ifstream in(path);
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream is(line);
      double t;
      Eigen::Vector3d p;
      is >> t >> p.x() >> p.y() >> p.z();
      c.push_back(p);
    }
    return c;
  };
  const std::vector<Eigen::Vector3d> sfm = read(out + "/trajectory.txt"),
                                     prior = read(out + "/prior_trajectory.txt");
  ASSERT_EQ(sfm.size(), 12u);
  ASSERT_EQ(prior.size(), 12u);
  for (size_t i = 0; i < sfm.size(); ++i) {
    EXPECT_LT((sfm[i] - prior[i]).head<2>().norm(), 2 * 3.0 * std::sqrt(2.0)) << "frame " << i;  // 2 sigma
    EXPECT_LT(std::abs(sfm[i].z() - prior[i].z()), 2 * 5.0) << "frame " << i;
  }
}

// The same on the first 8 senseFly photos of seneca (NIR farmland, plain
// GPS, a fixed-wing crabbing ~13 deg against its recorded heading), with the
// features the full set needs (SIFT 4000, docs/photos.md): all registered,
// < 1 px, within the GPS's stated accuracy.
TEST(PhotoPipeline, RunOnEightSenseFlyPhotos) {
  const std::string src = Dataset("seneca_subset/images");
  REQUIRE_DIR(src);
  const std::string dir = testing::MakeTempDir("photos_sensefly") + "/images";
  fs::create_directory(dir);
  for (int i = 460; i <= 467; ++i) {
    const std::string f = "IMG_0" + std::to_string(i) + ".jpg";
    fs::copy_file(fs::path(src) / f, fs::path(dir) / f);
  }
  pipeline::PipelineOptions options;
  options.features.kind = feature::FeatureKind::kSift;
  options.features.max_features = 4000;
  options.ortho.gsd_m = 0.25;  // coarse: the test checks the registration, not the ortho detail
  const std::string out = testing::MakeTempDir("photos_sensefly_out");
  const pipeline::PipelineReport r = pipeline::Run(dir, out, options);
  EXPECT_EQ(r.num_frames, 8u);
  EXPECT_EQ(r.num_registered, 8u);
  EXPECT_LT(r.reprojection_rmse_px, 1.0);
  EXPECT_LT(r.gnss_residual_rms_m, 5.0);  // 3 m horizontal, 5 m vertical stated
}

}  // namespace
}  // namespace photo
}  // namespace orthofuse
