// WriteSimulation / LoadTruth round trips, and LoadTruth's errors.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"
#include "testing/synthetic_flight.h"

namespace orthofuse {
namespace sim {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using orthofuse::testing::SmallFlight;
using orthofuse::testing::SmallFlightSpec;
using orthofuse::testing::WriteSmallFlight;

SimulatedFlight TestFlight() {
  SmallFlightSpec spec;
  spec.frames = 5;
  spec.width = 96;
  spec.height = 54;
  spec.gnss_dropout_s = 1.0;
  spec.radar_points_per_scan = 40;
  return SmallFlight(spec);
}

TEST(SimIoTest, WrittenFlightReadsBackWithTheSameData) {
  const SimulatedFlight s = TestFlight();
  const std::string dir = WriteSmallFlight(s, "sim_io");
  const Flight f = ReadFlight(dir + "/flight");  // checks every frame's header
  EXPECT_EQ(f.name, s.flight.name);
  ASSERT_EQ(f.cam.frames.size(), s.flight.cam.frames.size());
  for (size_t i = 0; i < f.cam.frames.size(); ++i) {
    EXPECT_EQ(f.cam.frames[i].t_ns, s.flight.cam.frames[i].t_ns);
    const cv::Mat img = cv::imread(f.cam.FramePath(i), cv::IMREAD_COLOR);
    ASSERT_FALSE(img.empty());
    // The JPEG is the rendered frame up to compression.
    const cv::Mat rendered = RenderFrame(s, i);
    EXPECT_LT(cv::norm(img, rendered, cv::NORM_L1) / img.total() / 3, 3.0) << "frame " << i;
  }
  EXPECT_EQ(f.cam.model.fx, s.flight.cam.model.fx);
  EXPECT_EQ(f.cam.model.k1, s.flight.cam.model.k1);
  EXPECT_THAT(f.cam.body_from_cam, orthofuse::testing::PoseNear(s.flight.cam.body_from_cam, 1e-9, 1e-7));
  ASSERT_EQ(f.imu.samples.size(), s.flight.imu.samples.size());
  EXPECT_EQ(f.imu.samples[7].accel_mps2, s.flight.imu.samples[7].accel_mps2);
  ASSERT_EQ(f.gnss.samples.size(), s.flight.gnss.samples.size());
  EXPECT_EQ(f.gnss.lever_arm_m, s.flight.gnss.lever_arm_m);
  EXPECT_TRUE(f.HasHeading());
  ASSERT_TRUE(f.radar.has_value());
  EXPECT_EQ(f.radar->points.size(), s.flight.radar->points.size());
  EXPECT_EQ(f.radar->scans.size(), s.flight.radar->scans.size());
  ASSERT_TRUE(f.origin_hint.has_value());
  EXPECT_EQ(f.origin_hint->lat_deg, s.options.origin.lat_deg);
  // No temporary files are left behind.
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  }
}

TEST(SimIoTest, LoadTruthReturnsExactlyWhatWasSimulated) {
  const SimulatedFlight s = TestFlight();
  const std::string dir = WriteSmallFlight(s, "sim_truth");
  const LoadedTruth l = LoadTruth(dir + "/truth");
  EXPECT_EQ(l.options.scene, s.options.scene);
  EXPECT_EQ(l.options.seed, s.options.seed);
  EXPECT_EQ(l.options.num_frames, s.options.num_frames);
  EXPECT_EQ(l.options.width, s.options.width);
  EXPECT_EQ(l.options.gnss_dropout_s, s.options.gnss_dropout_s);
  EXPECT_EQ(l.options.origin.lon_deg, s.options.origin.lon_deg);
  const Truth &a = s.truth, &b = l.truth;
  EXPECT_EQ(b.frame_t_ns, a.frame_t_ns);
  ASSERT_EQ(b.world_from_cam.size(), a.world_from_cam.size());
  for (size_t i = 0; i < a.world_from_cam.size(); ++i) {
    EXPECT_EQ(b.world_from_cam[i].translation, a.world_from_cam[i].translation);
    // Rigid3d re-normalises the quaternion: equal up to the last bits.
    EXPECT_LT((b.world_from_cam[i].rotation.coeffs() - a.world_from_cam[i].rotation.coeffs()).norm(), 1e-15);
  }
  EXPECT_EQ(b.body_t_ns, a.body_t_ns);
  ASSERT_EQ(b.world_from_body.size(), a.world_from_body.size());
  for (size_t i = 0; i < a.world_from_body.size(); i += 37) {
    EXPECT_EQ(b.world_from_body[i].translation, a.world_from_body[i].translation);
    EXPECT_LT((b.world_from_body[i].rotation.coeffs() - a.world_from_body[i].rotation.coeffs()).norm(), 1e-15);
    EXPECT_EQ(b.velocity_in_world[i], a.velocity_in_world[i]);
    EXPECT_EQ(b.gyro_bias[i], a.gyro_bias[i]);
    EXPECT_EQ(b.accel_bias[i], a.accel_bias[i]);
  }
  EXPECT_EQ(b.grid_cols, a.grid_cols);
  EXPECT_EQ(b.grid_rows, a.grid_rows);
  EXPECT_EQ(b.grid_x0_m, a.grid_x0_m);
  EXPECT_EQ(b.grid_y0_m, a.grid_y0_m);
  EXPECT_EQ(b.grid_height_m, a.grid_height_m);
  EXPECT_EQ(b.frame_exposure_gain, a.frame_exposure_gain);
  EXPECT_EQ(b.frame_strip, a.frame_strip);
  EXPECT_EQ(b.gnss_dropout_begin_ns, a.gnss_dropout_begin_ns);
  EXPECT_EQ(b.gnss_dropout_end_ns, a.gnss_dropout_end_ns);
  EXPECT_EQ(b.radar_return, a.radar_return);
  ASSERT_EQ(b.gnss_error_enu_m.size(), a.gnss_error_enu_m.size());
  // The scene is rebuilt from (kind, seed).
  EXPECT_EQ(l.scene->Albedo(12.5, -3.25, 0.1), s.scene->Albedo(12.5, -3.25, 0.1));
  EXPECT_EQ(l.scene->GroundHeight(40, 40), s.scene->GroundHeight(40, 40));
}

TEST(SimIoTest, LoadTruthNamesFileAndLineOfBadContent) {
  const SimulatedFlight s = TestFlight();
  const std::string dir = WriteSmallFlight(s, "sim_bad");
  const std::string poses = dir + "/truth/camera_poses.txt";
  std::string text = ReadTextFile(poses);
  // Line 3 (second pose): drop its last field.
  const size_t line2 = text.find('\n') + 1, line3 = text.find('\n', line2) + 1;
  const size_t end3 = text.find('\n', line3);
  const size_t last_space = text.rfind(' ', end3);
  text.erase(last_space, end3 - last_space);
  std::ofstream(poses, std::ios::trunc) << text;
  try {
    LoadTruth(dir + "/truth");
    FAIL() << "accepted a pose line with 7 fields";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), poses);
    EXPECT_EQ(e.line(), 3);
    EXPECT_THAT(e.problem(), HasSubstr("8 fields"));
  }
  EXPECT_THROW(LoadTruth(dir + "/missing"), InputError);
}

TEST(SimIoTest, WriteWithoutRadarWritesNoRadarFolder) {
  SmallFlightSpec spec;
  spec.frames = 2;
  spec.width = 32;
  spec.height = 18;
  spec.radar = false;
  const std::string dir = WriteSmallFlight(SmallFlight(spec), "sim_noradar");
  EXPECT_FALSE(fs::exists(dir + "/flight/radar0"));
  EXPECT_FALSE(fs::exists(dir + "/truth/radar_labels.csv"));
  const Flight f = ReadFlight(dir + "/flight");
  EXPECT_FALSE(f.radar.has_value());
}

}  // namespace
}  // namespace sim
}  // namespace orthofuse
