// Simulate(): options, determinism, flight layout and truth consistency.
#include "orthofuse/sim/simulator.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>

#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"
#include "testing/synthetic_flight.h"

namespace orthofuse {
namespace sim {
namespace {

using ::testing::HasSubstr;
using orthofuse::testing::PoseNear;
using orthofuse::testing::SmallFlight;
using orthofuse::testing::SmallFlightSpec;

TEST(SimOptionsTest, ValidateNamesTheBadField) {
  EXPECT_EQ(SimOptions().Validate(), "");
  auto problem = [](auto mutate) {
    SimOptions o;
    mutate(o);
    return o.Validate();
  };
  EXPECT_THAT(problem([](SimOptions& o) { o.num_frames = 0; }), HasSubstr("num_frames"));
  EXPECT_THAT(problem([](SimOptions& o) { o.width = 8; }), HasSubstr("width"));
  EXPECT_THAT(problem([](SimOptions& o) { o.speed_mps = 0; }), HasSubstr("speed_mps"));
  EXPECT_THAT(problem([](SimOptions& o) { o.agl_m = std::nan(""); }), HasSubstr("agl_m"));
  EXPECT_THAT(problem([](SimOptions& o) { o.side_overlap = 1.0; }), HasSubstr("side_overlap"));
  EXPECT_THAT(problem([](SimOptions& o) { o.origin.lat_deg = 89; }), HasSubstr("origin"));
  EXPECT_THAT(problem([](SimOptions& o) { o.jpeg_quality = 0; }), HasSubstr("jpeg_quality"));
  EXPECT_THAT(problem([](SimOptions& o) { o.gnss_dropout_s = -1; }), HasSubstr("gnss_dropout_s"));
  SimOptions bad;
  bad.trigger_distance_m = -1;
  try {
    Simulate(bad);
    FAIL() << "Simulate accepted bad options";
  } catch (const OptionsError& e) {
    EXPECT_THAT(e.what(), HasSubstr("trigger_distance_m"));
  }
}

TEST(SceneKindTest, NamesRoundTrip) {
  for (SceneKind k : {SceneKind::kRoad, SceneKind::kHill, SceneKind::kFlat}) {
    SceneKind parsed;
    ASSERT_TRUE(ParseSceneKind(SceneKindName(k), &parsed));
    EXPECT_EQ(parsed, k);
  }
  SceneKind parsed;
  EXPECT_FALSE(ParseSceneKind("mountain", &parsed));
}

TEST(SimulateTest, SameSeedSameDataDifferentSeedDifferentData) {
  SmallFlightSpec spec;
  spec.frames = 6;
  spec.seed = 11;
  spec.gnss_dropout_s = 2.0;
  const SimulatedFlight a = SmallFlight(spec), b = SmallFlight(spec);
  spec.seed = 12;
  const SimulatedFlight c = SmallFlight(spec);
  ASSERT_EQ(a.flight.imu.samples.size(), b.flight.imu.samples.size());
  for (size_t i = 0; i < a.flight.imu.samples.size(); ++i) {
    ASSERT_EQ(a.flight.imu.samples[i].t_ns, b.flight.imu.samples[i].t_ns);
    ASSERT_EQ(a.flight.imu.samples[i].gyro_radps, b.flight.imu.samples[i].gyro_radps);
    ASSERT_EQ(a.flight.imu.samples[i].accel_mps2, b.flight.imu.samples[i].accel_mps2);
  }
  ASSERT_EQ(a.flight.gnss.samples.size(), b.flight.gnss.samples.size());
  for (size_t i = 0; i < a.flight.gnss.samples.size(); ++i) {
    const GnssSample &x = a.flight.gnss.samples[i], &y = b.flight.gnss.samples[i];
    ASSERT_EQ(x.fix, y.fix);
    if (x.has_position()) {
      ASSERT_EQ(x.position.lat_deg, y.position.lat_deg);
    }
  }
  ASSERT_TRUE(a.flight.radar && b.flight.radar);
  ASSERT_EQ(a.flight.radar->points.size(), b.flight.radar->points.size());
  for (size_t i = 0; i < a.flight.radar->points.size(); ++i) {
    ASSERT_EQ(a.flight.radar->points[i].x, b.flight.radar->points[i].x);
    ASSERT_EQ(a.flight.radar->points[i].doppler_mps, b.flight.radar->points[i].doppler_mps);
  }
  for (size_t i = 0; i < a.truth.world_from_cam.size(); ++i) {
    ASSERT_EQ(a.truth.world_from_cam[i].translation, b.truth.world_from_cam[i].translation);
  }
  EXPECT_NE(a.flight.imu.samples[10].accel_mps2, c.flight.imu.samples[10].accel_mps2);
  EXPECT_NE(a.truth.world_from_cam[0].translation, c.truth.world_from_cam[0].translation);
  EXPECT_NE(a.flight.radar->points[5].x, c.flight.radar->points[5].x);
}

// Parallel parts (radar scans, pixels) must not depend on the thread count.
TEST(SimulateTest, ResultsDoNotDependOnTheNumberOfThreads) {
  SmallFlightSpec spec;
  spec.frames = 4;
  spec.width = 160;
  spec.height = 90;
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const SimulatedFlight one = SmallFlight(spec);
  const cv::Mat img_one = RenderFrame(one, 2);
  omp_set_num_threads(std::max(2, threads));
  const SimulatedFlight many = SmallFlight(spec);
  const cv::Mat img_many = RenderFrame(many, 2);
  omp_set_num_threads(threads);
  ASSERT_EQ(one.flight.radar->points.size(), many.flight.radar->points.size());
  for (size_t i = 0; i < one.flight.radar->points.size(); ++i) {
    ASSERT_EQ(one.flight.radar->points[i].z, many.flight.radar->points[i].z);
  }
  EXPECT_EQ(one.truth.grid_height_m, many.truth.grid_height_m);
  EXPECT_EQ(cv::norm(img_one, img_many, cv::NORM_INF), 0.0);
}

// The default road flight: 84 frames on 2 strips, 8 m apart along track,
// 10 m/s, 40-60 m AGL, 60-70 % side overlap, sensors covering the frames.
TEST(SimulateTest, DefaultRoadFlightLayout) {
  SimOptions o;
  o.width = 320;
  o.height = 180;
  o.radar = false;
  const SimulatedFlight s = Simulate(o);
  const Truth& t = s.truth;
  ASSERT_EQ(t.world_from_cam.size(), 84u);
  ASSERT_EQ(s.flight.cam.frames.size(), 84u);
  EXPECT_EQ(std::count(t.frame_strip.begin(), t.frame_strip.end(), 0), 42);
  EXPECT_EQ(std::count(t.frame_strip.begin(), t.frame_strip.end(), 1), 42);
  const CameraModel& cam = s.flight.cam.model;
  EXPECT_NEAR(cam.fx, 1430.0 * 320 / 1920, 1e-9);
  const double footprint_w = cam.width / cam.fx * o.agl_m;
  for (size_t i = 0; i < 84; ++i) {
    const Eigen::Vector3d c = t.world_from_cam[i].translation;
    const double agl = c.z() - s.scene->GroundHeight(c.x(), c.y());
    EXPECT_GT(agl, 40.0);
    EXPECT_LT(agl, 60.0);
    // Nadir: optical axis within 10 deg of straight down.
    const Eigen::Vector3d axis = t.world_from_cam[i].rotation * Eigen::Vector3d::UnitZ();
    EXPECT_LT(std::acos(-axis.z()) * 180 / M_PI, 10.0);
    if (i > 0 && t.frame_strip[i] == t.frame_strip[i - 1]) {
      const Eigen::Vector3d d = c - t.world_from_cam[i - 1].translation;
      EXPECT_NEAR(d.head<2>().norm(), o.trigger_distance_m, 0.1);
      // Image top (camera -y) points along the flight direction.
      const Eigen::Vector3d up_in_image = t.world_from_cam[i].rotation * Eigen::Vector3d(0, -1, 0);
      EXPECT_GT(up_in_image.head<2>().normalized().dot(d.head<2>().normalized()), 0.98);
    }
  }
  // Side overlap from the strip spacing (frames 10 and 83 - 10 face each other).
  const Eigen::Vector3d a = t.world_from_cam[20].translation, b = t.world_from_cam[63].translation;
  const double spacing = (a - b).head<2>().norm();
  EXPECT_GT(1.0 - spacing / footprint_w, 0.6);
  EXPECT_LT(1.0 - spacing / footprint_w, 0.7);
  // Speed on the strips.
  for (size_t i = 0; i < t.body_t_ns.size(); ++i) {
    if (t.body_t_ns[i] > t.frame_t_ns[5] && t.body_t_ns[i] < t.frame_t_ns[35]) {
      ASSERT_NEAR(t.velocity_in_world[i].norm(), o.speed_mps, 0.15);
    }
  }
  // Sensor spans cover the frames with >= 2 s on both sides.
  const int64_t first = t.frame_t_ns.front(), last = t.frame_t_ns.back();
  EXPECT_LE(s.flight.imu.samples.front().t_ns, first - 2000000000);
  EXPECT_GE(s.flight.imu.samples.back().t_ns, last + 2000000000);
  EXPECT_LE(s.flight.gnss.samples.front().t_ns, first - 2000000000);
  EXPECT_GE(s.flight.gnss.samples.back().t_ns, last + 2000000000);
  EXPECT_FALSE(s.flight.radar.has_value());
  EXPECT_TRUE(s.flight.origin_hint.has_value());
}

TEST(SimulateTest, CameraTruthIsBodyTruthTimesMounting) {
  const SimulatedFlight s = SmallFlight(SceneKind::kHill, 3, 10);
  const Rigid3d& body_from_cam = s.flight.cam.body_from_cam;
  // Mounting: nominal nadir plus < 1 deg, offset a few cm.
  Eigen::Matrix3d nominal;
  nominal << 0, -1, 0, -1, 0, 0, 0, 0, -1;
  EXPECT_LT(RotationDistanceRad(body_from_cam.rotation, Eigen::Quaterniond(nominal)) * 180 / M_PI, 1.0);
  EXPECT_GT(body_from_cam.translation.norm(), 0.01);
  EXPECT_LT(body_from_cam.translation.norm(), 0.2);
  for (size_t i = 0; i < s.truth.frame_t_ns.size(); ++i) {
    EXPECT_EQ(s.flight.cam.frames[i].t_ns, s.truth.frame_t_ns[i]);
    const Rigid3d expected = s.truth.WorldFromBodyAt(s.truth.frame_t_ns[i]) * body_from_cam;
    EXPECT_THAT(s.truth.world_from_cam[i], PoseNear(expected, 1e-3, 1e-3));
  }
}

TEST(SimulateTest, TerrainGridCoversTheFootprintsAndMatchesTheScene) {
  const SimulatedFlight s = SmallFlight(SceneKind::kRoad, 2, 12);
  const Truth& t = s.truth;
  ASSERT_GT(t.grid_cols, 10);
  ASSERT_GT(t.grid_rows, 10);
  ASSERT_EQ(t.grid_height_m.size(), static_cast<size_t>(t.grid_cols) * t.grid_rows);
  const CameraModel& cam = s.flight.cam.model;
  for (size_t i = 0; i < t.world_from_cam.size(); ++i) {
    for (const Eigen::Vector2d& px : {Eigen::Vector2d(0, 0), Eigen::Vector2d(cam.width - 1, cam.height - 1),
                                      Eigen::Vector2d(0, cam.height - 1), Eigen::Vector2d(cam.width / 2, 10)}) {
      const Eigen::Vector3d ray = t.world_from_cam[i].rotation * cam.Unproject(px);
      double d;
      ASSERT_TRUE(s.scene->IntersectGround(t.world_from_cam[i].translation, ray, 1e3, &d));
      const Eigen::Vector3d p = t.world_from_cam[i].translation + d * ray;
      const double h = t.GridHeightAt(p.x(), p.y());
      ASSERT_TRUE(std::isfinite(h)) << "frame " << i << " corner outside the grid";
      EXPECT_NEAR(h, p.z(), 0.02);
    }
  }
  EXPECT_TRUE(std::isnan(t.GridHeightAt(t.grid_x0_m - 5, t.grid_y0_m)));
}

TEST(SimulateTest, FramesPerStripAndExposure) {
  SmallFlightSpec spec;
  spec.frames = 9;
  spec.strips = 3;
  const SimulatedFlight s = SmallFlight(spec);
  ASSERT_EQ(s.truth.frame_strip, (std::vector<int>{0, 0, 0, 1, 1, 1, 2, 2, 2}));
  // Alternate strips fly in opposite directions.
  const Eigen::Vector3d d0 = s.truth.world_from_cam[1].translation - s.truth.world_from_cam[0].translation;
  const Eigen::Vector3d d1 = s.truth.world_from_cam[4].translation - s.truth.world_from_cam[3].translation;
  EXPECT_LT(d0.head<2>().normalized().dot(d1.head<2>().normalized()), -0.98);
  ASSERT_EQ(s.truth.frame_exposure_gain.size(), 9u);
  bool varies = false;
  for (double g : s.truth.frame_exposure_gain) {
    EXPECT_GE(g, 0.85);
    EXPECT_LE(g, 1.15);
    varies |= std::abs(g - 1.0) > 0.01;
  }
  EXPECT_TRUE(varies);
}

}  // namespace
}  // namespace sim
}  // namespace orthofuse
