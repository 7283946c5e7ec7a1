// Reader tests: a small valid flight is written with WriteFlight, then each
// test breaks one thing and checks that the error names file, line, problem.
#include "orthofuse/sensor/flight_io.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "orthofuse/util/error.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr int64_t kSecond = 1000000000;

Flight MakeFlight(bool with_radar) {
  Flight f;
  f.name = "unit";
  f.origin_hint = GeodeticPoint{45.05, 7.6, 260.0};
  f.cam.model = {64, 48, 60, 60, 32, 24, -0.05, 0.01, 0, 0};
  f.cam.rate_hz = 1;
  f.cam.time_offset_ns = 1000;
  f.cam.body_from_cam = Rigid3d(Eigen::Quaterniond(0, 0.7071067811865476, -0.7071067811865476, 0),
                                Eigen::Vector3d(0.05, 0, -0.1));
  for (int i = 0; i < 3; ++i) f.cam.frames.push_back({(2 + i) * kSecond, "f" + std::to_string(i) + ".png"});
  f.imu.rate_hz = 100;
  for (int64_t t = 0; t <= 6 * kSecond; t += kSecond / 100) {
    ImuSample s;
    s.t_ns = t;
    s.gyro_radps = {0.001, -0.002, 0.003};
    s.accel_mps2 = {0.1, 0.0, 9.81};
    f.imu.samples.push_back(s);
  }
  f.gnss.rate_hz = 10;
  f.gnss.lever_arm_m = {0.0, 0.0, 0.15};
  f.gnss.antenna_baseline_m = 1.0;
  for (int64_t t = 0; t <= 6 * kSecond; t += kSecond / 10) {
    GnssSample s;
    s.t_ns = t;
    s.position = {45.05 + t * 1e-14, 7.6, 310.0};
    s.sigma_enu_m = {0.01, 0.01, 0.02};
    s.heading_deg = 90.0;
    s.sigma_heading_deg = 0.2;
    s.fix = t == 3 * kSecond ? GnssFix::kNone : GnssFix::kRtkFixed;
    f.gnss.samples.push_back(s);
  }
  if (with_radar) {
    RadarSensor r;
    r.rate_hz = 20;
    r.body_from_radar = Rigid3d(Eigen::Quaterniond(0, 1, 0, 0), Eigen::Vector3d(0.1, 0, -0.05));
    for (int64_t t = 0; t <= 6 * kSecond; t += kSecond / 20) {
      RadarScan s{t, static_cast<uint32_t>(r.points.size()), 0};
      for (int k = 0; k < 3; ++k) r.points.push_back({0.5f * k, -0.25f, 50.0f + k, -0.1f, 20.0f});
      s.end = static_cast<uint32_t>(r.points.size());
      r.scans.push_back(s);
    }
    f.radar = r;
  }
  return f;
}

class FlightIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir("flight");
    flight_ = MakeFlight(true);
    WriteFlight(flight_, dir_);
    for (const CameraFrame& fr : flight_.cam.frames) {
      cv::imwrite(dir_ + "/cam0/data/" + fr.filename, cv::Mat(48, 64, CV_8UC3, cv::Scalar(10, 20, 30)));
    }
  }
  std::string Path(const std::string& rel) const { return dir_ + "/" + rel; }
  // Replaces 1-based line `line` of a file.
  void ReplaceLine(const std::string& rel, int line, const std::string& text) {
    std::istringstream in(ReadTextFile(Path(rel)));
    std::ostringstream out;
    std::string l;
    for (int i = 1; std::getline(in, l); ++i) out << (i == line ? text : l) << "\n";
    std::ofstream(Path(rel), std::ios::trunc) << out.str();
  }
  // 1-based number of the first line starting with `prefix`.
  int LineOf(const std::string& rel, const std::string& prefix) {
    std::istringstream in(ReadTextFile(Path(rel)));
    std::string l;
    for (int i = 1; std::getline(in, l); ++i) {
      if (l.rfind(prefix, 0) == 0) return i;
    }
    ADD_FAILURE() << prefix << " not in " << rel;
    return 0;
  }
  void Append(const std::string& rel, const std::string& text) {
    std::ofstream(Path(rel), std::ios::app) << text;
  }
  // Reads and expects an InputError on `rel` at `line` whose problem has `what`.
  void ExpectRejected(const std::string& rel, int line, const std::string& what) {
    try {
      ReadFlight(dir_);
      ADD_FAILURE() << "accepted a flight with a problem in " << rel;
    } catch (const InputError& e) {
      EXPECT_EQ(fs::path(e.file()).lexically_normal(), fs::path(Path(rel)).lexically_normal()) << e.what();
      EXPECT_EQ(e.line(), line) << e.what();
      EXPECT_THAT(e.problem(), HasSubstr(what)) << e.what();
    }
  }
  std::string dir_;
  Flight flight_;
};

TEST_F(FlightIoTest, RoundTripsEverySensor) {
  const Flight f = ReadFlight(dir_);
  EXPECT_EQ(f.name, "unit");
  ASSERT_TRUE(f.origin_hint);
  EXPECT_DOUBLE_EQ(f.origin_hint->lat_deg, 45.05);
  EXPECT_EQ(f.cam.model.width, 64);
  EXPECT_DOUBLE_EQ(f.cam.model.k1, -0.05);
  ASSERT_EQ(f.cam.frames.size(), 3u);
  EXPECT_EQ(f.cam.frames[1].t_ns, 3 * kSecond);  // time offset applied once on read, removed on write
  EXPECT_EQ(f.cam.time_offset_ns, 1000);
  EXPECT_THAT(f.cam.body_from_cam, testing::PoseNear(flight_.cam.body_from_cam, 1e-12, 1e-9));
  EXPECT_EQ(f.cam.FramePath(0), fs::path(dir_).lexically_normal().string() + "/cam0/data/f0.png");
  ASSERT_EQ(f.imu.samples.size(), flight_.imu.samples.size());
  EXPECT_EQ(f.imu.samples[10].gyro_radps, flight_.imu.samples[10].gyro_radps);
  ASSERT_EQ(f.gnss.samples.size(), flight_.gnss.samples.size());
  EXPECT_DOUBLE_EQ(f.gnss.samples[5].position.lat_deg, flight_.gnss.samples[5].position.lat_deg);
  EXPECT_FALSE(f.gnss.samples[30].has_position());
  EXPECT_EQ(f.gnss.lever_arm_m.z(), 0.15);
  EXPECT_TRUE(f.HasHeading());
  ASSERT_TRUE(f.radar);
  EXPECT_EQ(f.radar->scans.size(), flight_.radar->scans.size());
  EXPECT_EQ(f.radar->scans[4].end - f.radar->scans[4].begin, 3u);
  EXPECT_FLOAT_EQ(f.radar->points[5].z, 52.0f);
  EXPECT_TRUE(f.warnings.empty());
}

TEST_F(FlightIoTest, RadarIsOptionalAndSaysWhatItFallsBackTo) {
  fs::remove_all(Path("radar0"));
  const Flight f = ReadFlight(dir_);
  EXPECT_FALSE(f.radar);
  ASSERT_EQ(f.warnings.size(), 1u);
  EXPECT_THAT(f.warnings[0], HasSubstr("no radar0"));
}

TEST_F(FlightIoTest, MissingHeadingIsAWarning) {
  Flight f = MakeFlight(false);
  for (GnssSample& s : f.gnss.samples) s.heading_deg = s.sigma_heading_deg = NAN;
  WriteFlight(f, dir_);
  fs::remove_all(Path("radar0"));
  const Flight back = ReadFlight(dir_);
  EXPECT_FALSE(back.HasHeading());
  EXPECT_THAT(back.warnings.back(), HasSubstr("no heading"));
}

TEST_F(FlightIoTest, RejectsMissingFolders) {
  fs::remove_all(Path("imu0"));
  ExpectRejected("imu0", 0, "missing folder");
}

TEST_F(FlightIoTest, RejectsMissingFlightFolder) {
  EXPECT_THROW(ReadFlight(dir_ + "/nope"), InputError);
}

TEST_F(FlightIoTest, RejectsMissingColumn) {
  ReplaceLine("imu0/data.csv", 4, "20000000,0.001,-0.002,0.003,0.1,0.0");
  ExpectRejected("imu0/data.csv", 4, "expected 7 comma-separated columns, found 6");
}

TEST_F(FlightIoTest, RejectsHeaderWithMissingColumn) {
  ReplaceLine("gnss0/data.csv", 1, "#timestamp [ns],latitude [deg],longitude [deg]");
  ExpectRejected("gnss0/data.csv", 0, "missing column");
}

TEST_F(FlightIoTest, RejectsNonMonotonicTimestamps) {
  ReplaceLine("imu0/data.csv", 6, "20000000,0.001,-0.002,0.003,0.1,0.0,9.81");
  ExpectRejected("imu0/data.csv", 6, "non-monotonic timestamp");
}

TEST_F(FlightIoTest, RejectsNonMonotonicCameraAndRadarTimestamps) {
  ReplaceLine("cam0/data.csv", 3, "1999999000,f1.png");
  ExpectRejected("cam0/data.csv", 3, "non-monotonic timestamp");
  SetUp();
  Append("radar0/data.csv", "0,1,2,3,0,10\n");
  ExpectRejected("radar0/data.csv", 2 + static_cast<int>(flight_.radar->points.size()), "non-monotonic timestamp");
}

TEST_F(FlightIoTest, RejectsMissingFrame) {
  fs::remove(Path("cam0/data/f1.png"));
  ExpectRejected("cam0/data.csv", 3, "frame 'f1.png' is missing");
}

TEST_F(FlightIoTest, RejectsUnreadableFrame) {
  std::ofstream(Path("cam0/data/f2.png"), std::ios::trunc) << "this is not an image";
  ExpectRejected("cam0/data.csv", 4, "frame 'f2.png' is unreadable");
}

TEST_F(FlightIoTest, RejectsFrameOfWrongSize) {
  cv::imwrite(Path("cam0/data/f0.png"), cv::Mat(40, 64, CV_8UC1, cv::Scalar(1)));
  ExpectRejected("cam0/data.csv", 2, "64x40, sensor.yaml says 64x48");
}

TEST_F(FlightIoTest, RejectsNonRigidTbs) {
  const std::string y = ReadTextFile(Path("cam0/sensor.yaml"));
  std::string broken = y;
  const size_t pos = broken.find("data: [");
  ASSERT_NE(pos, std::string::npos);
  broken.replace(pos, 7, "data: [2.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]\n  old: [");
  std::ofstream(Path("cam0/sensor.yaml"), std::ios::trunc) << broken;
  ExpectRejected("cam0/sensor.yaml", LineOf("cam0/sensor.yaml", "T_BS:"), "T_BS is not a rigid transform");
}

TEST_F(FlightIoTest, RejectsNanWhereANumberIsRequired) {
  ReplaceLine("imu0/data.csv", 3, "10000000,0.001,nan,0.003,0.1,0.0,9.81");
  ExpectRejected("imu0/data.csv", 3, "NaN where a number is required");
}

TEST_F(FlightIoTest, RejectsNanPositionOnAFix) {
  ReplaceLine("gnss0/data.csv", 2, "0,nan,7.6,310,0.01,0.01,0.02,90,0.2,4");
  ExpectRejected("gnss0/data.csv", 2, "NaN where a number is required");
}

TEST_F(FlightIoTest, RejectsUnknownFixCode) {
  ReplaceLine("gnss0/data.csv", 2, "0,45.05,7.6,310,0.01,0.01,0.02,90,0.2,3");
  ExpectRejected("gnss0/data.csv", 2, "not a known fix code");
}

TEST_F(FlightIoTest, RejectsGnssWithoutAnyFix) {
  Flight f = MakeFlight(true);
  for (GnssSample& s : f.gnss.samples) s.fix = GnssFix::kNone;
  WriteFlight(f, dir_);
  ExpectRejected("gnss0/data.csv", 0, "no GNSS row has a position fix");
}

TEST_F(FlightIoTest, RejectsSensorNotCoveringTheImages) {
  Flight f = MakeFlight(true);
  f.imu.samples.resize(350);  // ends at 3.49 s, the last frame is at 4 s
  WriteFlight(f, dir_);
  ExpectRejected("imu0/data.csv", 0, "does not cover the images");
}

TEST_F(FlightIoTest, RejectsBadSensorYaml) {
  const int line = LineOf("cam0/sensor.yaml", "intrinsics:");
  ReplaceLine("cam0/sensor.yaml", line, "intrinsics: [60, 60, 32]");
  ExpectRejected("cam0/sensor.yaml", line, "'intrinsics' must have 4 numbers, found 3");
}

TEST_F(FlightIoTest, RejectsNonIdentityImuExtrinsics) {
  std::string y = ReadTextFile(Path("imu0/sensor.yaml"));
  const size_t pos = y.find("data: [1, 0, 0, 0");
  ASSERT_NE(pos, std::string::npos) << y;
  y.replace(pos, 18, "data: [1, 0, 0, 0.5,");
  std::ofstream(Path("imu0/sensor.yaml"), std::ios::trunc) << y;
  ExpectRejected("imu0/sensor.yaml", LineOf("imu0/sensor.yaml", "T_BS:"), "must be the identity");
}

TEST_F(FlightIoTest, RejectsMaskOfWrongSize) {
  cv::imwrite(Path("cam0/mask.png"), cv::Mat(10, 10, CV_8UC1, cv::Scalar(255)));
  std::string y = ReadTextFile(Path("cam0/sensor.yaml"));
  const size_t pos = y.find("mask: \"\"");
  ASSERT_NE(pos, std::string::npos);
  y.replace(pos, 8, "mask: mask.png");
  std::ofstream(Path("cam0/sensor.yaml"), std::ios::trunc) << y;
  ExpectRejected("cam0/sensor.yaml", LineOf("cam0/sensor.yaml", "mask:"), "mask image is 10x10");
  cv::imwrite(Path("cam0/mask.png"), cv::Mat(48, 64, CV_8UC1, cv::Scalar(255)));
  EXPECT_EQ(ReadFlight(dir_).cam.mask_path, fs::path(dir_).lexically_normal().string() + "/cam0/mask.png");
}

}  // namespace
}  // namespace orthofuse
