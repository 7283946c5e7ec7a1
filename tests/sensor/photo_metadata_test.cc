// Metadata of real drone photos from ../shared/datasets (skipped when absent)
// and of photos with missing or malformed tags.
#include "orthofuse/sensor/photo_metadata.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <exiv2/exiv2.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

namespace fs = std::filesystem;

std::string Dataset(const std::string& rel) {
  return (fs::path(testing::SourceDir()) / ".." / "shared" / "datasets" / rel).lexically_normal().string();
}

#define REQUIRE_FILE(path) \
  if (!fs::exists(path)) GTEST_SKIP() << "shared dataset not present: " << path

TEST(PhotoMetadata, DjiRtkPhoto) {
  const std::string path = Dataset("mirafiori_p4m_rtk/images/DJI_0010.JPG");
  REQUIRE_FILE(path);
  const PhotoMetadata m = ReadPhotoMetadata(path);
  EXPECT_EQ(m.vendor, PhotoVendor::kDji);
  EXPECT_EQ(m.width, 1600);
  EXPECT_EQ(m.height, 1300);
  EXPECT_EQ(m.model, "FC6360");
  ASSERT_TRUE(m.has_gps);
  EXPECT_NEAR(m.latitude_deg, 45.0315956666667, 1e-10);
  EXPECT_NEAR(m.longitude_deg, 7.62046586111111, 1e-10);
  EXPECT_NEAR(m.gps_altitude_m, 349.583, 1e-9);
  EXPECT_DOUBLE_EQ(m.absolute_altitude_m, 349.58);
  EXPECT_DOUBLE_EQ(m.relative_altitude_m, 44.47);
  EXPECT_DOUBLE_EQ(m.gimbal_yaw_deg, 106.8);
  EXPECT_DOUBLE_EQ(m.gimbal_pitch_deg, -90.0);
  EXPECT_DOUBLE_EQ(m.flight_roll_deg, 0.8);
  EXPECT_DOUBLE_EQ(m.calibrated_focal_px, 1913.333374);
  EXPECT_DOUBLE_EQ(m.calibrated_cx_px, 800);
  EXPECT_EQ(m.rtk_flag, 50);
  EXPECT_DOUBLE_EQ(m.rtk_std_lon_m, 0.01053);
  EXPECT_DOUBLE_EQ(m.rtk_std_hgt_m, 0.02050);
  ASSERT_TRUE(m.dewarp.valid);
  EXPECT_EQ(m.dewarp.calibration_date, "2022-03-02");
  EXPECT_DOUBLE_EQ(m.dewarp.fx, 1973.0899658);
  EXPECT_DOUBLE_EQ(m.dewarp.k3, -0.2643060);
  EXPECT_DOUBLE_EQ(m.focal_length_mm, 5.74);
  EXPECT_DOUBLE_EQ(m.focal_length_35mm, 40);
  EXPECT_TRUE(m.HasCameraAttitude());
  EXPECT_TRUE(m.warnings.empty());
  // 2026:01:26 13:50:17 read as UTC.
  EXPECT_DOUBLE_EQ(m.capture_time_s, 1769435417.0);
}

TEST(PhotoMetadata, DjiPhotoWithoutRtkAndWesternLongitude) {
  const std::string path = Dataset("brighton_beach/images/DJI_0018.JPG");
  REQUIRE_FILE(path);
  const PhotoMetadata m = ReadPhotoMetadata(path);
  EXPECT_EQ(m.vendor, PhotoVendor::kDji);
  EXPECT_NEAR(m.latitude_deg, 46.8426070833333, 1e-10);
  EXPECT_NEAR(m.longitude_deg, -91.9945598888889, 1e-10);
  EXPECT_DOUBLE_EQ(m.gimbal_yaw_deg, 45.0);
  EXPECT_DOUBLE_EQ(m.gimbal_pitch_deg, -89.9);
  EXPECT_EQ(m.rtk_flag, -1);
  EXPECT_TRUE(std::isnan(m.calibrated_focal_px));
  EXPECT_FALSE(m.dewarp.valid);
  EXPECT_TRUE(m.has_makernote_attitude);  // the maker note is decoded too
}

TEST(PhotoMetadata, MakerNoteFillsAttitudeWhenXmpIsAbsent) {
  const std::string src = Dataset("brighton_beach/images/DJI_0018.JPG");
  REQUIRE_FILE(src);
  const std::string path = testing::MakeTempDir("meta") + "/noxmp.jpg";
  fs::copy_file(src, path);
  {
    auto img = Exiv2::ImageFactory::open(path);
    img->readMetadata();
    img->xmpData().clear();
    img->writeMetadata();
  }
  const PhotoMetadata m = ReadPhotoMetadata(path);
  EXPECT_EQ(m.vendor, PhotoVendor::kDji);
  EXPECT_TRUE(std::isnan(m.relative_altitude_m));
  ASSERT_TRUE(m.has_makernote_attitude);
  // exiftool on the same file: CameraYaw 45, CameraPitch -89.9, Pitch 1.8, Yaw 46, Roll 3.
  EXPECT_NEAR(m.gimbal_yaw_deg, 45.0, 1e-5);
  EXPECT_NEAR(m.gimbal_pitch_deg, -89.9, 1e-5);
  EXPECT_NEAR(m.flight_pitch_deg, 1.8, 1e-5);
  EXPECT_NEAR(m.flight_yaw_deg, 46.0, 1e-5);
  EXPECT_NEAR(m.flight_roll_deg, 3.0, 1e-5);
  EXPECT_TRUE(m.HasCameraAttitude());
}

TEST(PhotoMetadata, SenseFlyPhoto) {
  const std::string path = Dataset("seneca_subset/images/IMG_0460.jpg");
  REQUIRE_FILE(path);
  const PhotoMetadata m = ReadPhotoMetadata(path);
  EXPECT_EQ(m.vendor, PhotoVendor::kSenseFly);
  EXPECT_EQ(m.width, 3600);
  EXPECT_NEAR(m.latitude_deg, 41.0351924, 1e-9);
  EXPECT_NEAR(m.longitude_deg, -83.3065655000222, 1e-9);
  EXPECT_DOUBLE_EQ(m.sensefly_heading_deg, 61.38069153);
  EXPECT_DOUBLE_EQ(m.sensefly_pitch_deg, -0.02882318385);
  EXPECT_DOUBLE_EQ(m.sensefly_roll_deg, -1.56163764);
  EXPECT_DOUBLE_EQ(m.sensefly_altitude_wgs84_m, 285.118988);
  EXPECT_DOUBLE_EQ(m.sensefly_height_agl_m, 68.38049316);
  EXPECT_DOUBLE_EQ(m.focal_length_mm, 4.3);
  EXPECT_TRUE(m.HasCameraAttitude());
}

TEST(PhotoMetadata, PhotoWithoutMetadataFallsBackCleanly) {
  const std::string path = testing::MakeTempDir("meta") + "/plain.jpg";
  cv::imwrite(path, cv::Mat(30, 40, CV_8UC3, cv::Scalar(1, 2, 3)));
  const PhotoMetadata m = ReadPhotoMetadata(path);
  EXPECT_EQ(m.vendor, PhotoVendor::kGeneric);
  EXPECT_EQ(m.width, 40);
  EXPECT_EQ(m.height, 30);
  EXPECT_FALSE(m.has_gps);
  EXPECT_FALSE(m.HasCameraAttitude());
  EXPECT_TRUE(std::isnan(m.capture_time_s));
}

TEST(PhotoMetadata, MalformedTagsAreWarnedAndIgnored) {
  const std::string path = testing::MakeTempDir("meta") + "/bad.jpg";
  cv::imwrite(path, cv::Mat(30, 40, CV_8UC3, cv::Scalar(1, 2, 3)));
  {
    Exiv2::XmpProperties::registerNs("http://www.dji.com/drone-dji/1.0/", "drone-dji");
    auto img = Exiv2::ImageFactory::open(path);
    img->readMetadata();
    img->exifData()["Exif.Image.Make"] = "DJI";
    img->exifData()["Exif.GPSInfo.GPSLatitude"] = "0/0 0/0 0/0";
    img->xmpData()["Xmp.drone-dji.GimbalYawDegree"] = "north-ish";
    img->xmpData()["Xmp.drone-dji.DewarpData"] = "2020-01-01;1,2,3";
    img->writeMetadata();
  }
  const PhotoMetadata m = ReadPhotoMetadata(path);
  EXPECT_EQ(m.vendor, PhotoVendor::kDji);
  EXPECT_FALSE(m.has_gps);
  EXPECT_TRUE(std::isnan(m.gimbal_yaw_deg));
  EXPECT_FALSE(m.dewarp.valid);
  EXPECT_THAT(m.warnings, ::testing::Contains(::testing::HasSubstr("GimbalYawDegree: 'north-ish' is not a number")));
  EXPECT_THAT(m.warnings, ::testing::Contains(::testing::HasSubstr("DewarpData")));
}

TEST(PhotoMetadata, NotAnImageIsAClearError) {
  const std::string path = testing::MakeTempDir("meta") + "/notes.jpg";
  std::ofstream(path) << "hello";
  try {
    ReadPhotoMetadata(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), path);
    EXPECT_THAT(e.problem(), ::testing::HasSubstr("cannot read image metadata"));
  }
  EXPECT_THROW(ReadPhotoMetadata(path + ".missing"), InputError);
}


// Every photo of the three shared sets against exiftool's dump
// (metadata_exiftool.csv, `exiftool -csv -n`).
namespace csv_check {

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> out(1);
  bool quoted = false;
  for (char c : line) {
    if (c == '"') {
      quoted = !quoted;
    } else if (c == ',' && !quoted) {
      out.emplace_back();
    } else if (c != '\r') {
      out.back() += c;
    }
  }
  return out;
}

std::vector<std::map<std::string, std::string>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> header = SplitCsvLine(line);
  std::vector<std::map<std::string, std::string>> rows;
  while (std::getline(in, line)) {
    const std::vector<std::string> f = SplitCsvLine(line);
    std::map<std::string, std::string> row;
    for (size_t i = 0; i < header.size() && i < f.size(); ++i) row[header[i]] = f[i];
    rows.push_back(row);
  }
  return rows;
}

void ExpectField(const std::map<std::string, std::string>& row, const std::string& key, double value, double tol) {
  auto it = row.find(key);
  ASSERT_NE(it, row.end()) << key;
  EXPECT_NEAR(value, std::stod(it->second), tol) << row.at("FileName") << " " << key;
}

}  // namespace csv_check

TEST(PhotoMetadata, EveryPhotoAgreesWithExiftool) {
  using csv_check::ExpectField;
  for (const char* set : {"mirafiori_p4m_rtk", "brighton_beach", "seneca_subset"}) {
    const std::string csv = Dataset(std::string(set) + "/metadata_exiftool.csv");
    if (!fs::exists(csv)) GTEST_SKIP() << "shared dataset not present: " << csv;
    const auto rows = csv_check::ReadCsv(csv);
    ASSERT_GE(rows.size(), 18u) << set;
    for (const auto& row : rows) {
      const PhotoMetadata m = ReadPhotoMetadata(Dataset(std::string(set) + "/" + row.at("SourceFile")));
      SCOPED_TRACE(m.filename);
      EXPECT_EQ(m.width, std::stoi(row.at("ImageWidth")));
      EXPECT_EQ(m.height, std::stoi(row.at("ImageHeight")));
      EXPECT_EQ(m.model, row.at("Model"));
      ASSERT_TRUE(m.has_gps);
      ExpectField(row, "GPSLatitude", m.latitude_deg, 1e-9);
      ExpectField(row, "GPSLongitude", m.longitude_deg, 1e-9);
      ExpectField(row, "GPSAltitude", m.gps_altitude_m, 1e-6);
      ExpectField(row, "FocalLength", m.focal_length_mm, 1e-9);
      EXPECT_TRUE(std::isfinite(m.capture_time_s));
      if (m.vendor == PhotoVendor::kDji) {
        ExpectField(row, "RelativeAltitude", m.relative_altitude_m, 1e-9);
        ExpectField(row, "AbsoluteAltitude", m.absolute_altitude_m, 1e-9);
        ExpectField(row, "GimbalYawDegree", m.gimbal_yaw_deg, 1e-9);
        ExpectField(row, "GimbalPitchDegree", m.gimbal_pitch_deg, 1e-9);
        ExpectField(row, "FlightYawDegree", m.flight_yaw_deg, 1e-9);
        EXPECT_TRUE(m.has_makernote_attitude);
        if (row.count("RtkFlag")) {
          EXPECT_EQ(m.rtk_flag, std::stoi(row.at("RtkFlag")));
          ExpectField(row, "RtkStdLat", m.rtk_std_lat_m, 1e-9);
          EXPECT_EQ(m.dewarp_flag, 0);
        }
      } else {
        EXPECT_EQ(m.vendor, PhotoVendor::kSenseFly);
        ExpectField(row, "Heading", m.sensefly_heading_deg, 1e-9);
        ExpectField(row, "PitchAngle", m.sensefly_pitch_deg, 1e-9);
        ExpectField(row, "RollAngle", m.sensefly_roll_deg, 1e-9);
        ExpectField(row, "Height", m.sensefly_height_agl_m, 1e-9);
        ExpectField(row, "AltitudeWGS84", m.sensefly_altitude_wgs84_m, 1e-9);
        // Canon EXIF: FocalPlaneXResolution 4000000/244 per inch at the 4000 px readout.
        EXPECT_NEAR(m.focal_plane_px_per_mm, 4000000.0 / 244 / 25.4, 1e-9);
        EXPECT_EQ(m.exif_pixel_x_dimension, 4000);
      }
      EXPECT_EQ(m.orientation, 1);
    }
  }
}

}  // namespace
}  // namespace orthofuse
