// Streaming vs batch through the public API on the bundled 24-frame sample:
// the same flight pushed live from a producer thread (with previews running)
// gives the batch run's result.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "orthofuse/api/replay.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/tum.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight_io.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

TEST(ApiStreamVsBatch, SameRegistrationTrajectoryAndOrtho) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_batch");
  Options options;
  options.seed = 3;
  int stages = 0;
  options.progress = [&](const Progress& p) {
    if (p.stage != "preview") ++stages;
  };

  Pipeline batch(options);
  const Result b = batch.Run(flight_dir, dir + "/batch");
  EXPECT_GT(stages, 0);

  Pipeline live(options);
  StreamConfig config = StreamConfigFromFlight(flight_dir);
  config.output_dir = dir + "/stream";
  config.preview_every_frames = 8;
  live.Start(config);
  const Flight flight = ReadFlight(flight_dir);
  std::thread producer([&] { api::ReplayFlight(flight, live); });
  producer.join();
  const Result s = live.Finish();

  EXPECT_EQ(b.kind, "flight");
  EXPECT_EQ(s.num_frames, 24u);
  EXPECT_EQ(s.num_frames, b.num_frames);
  EXPECT_GE(b.num_registered, 20u);
  EXPECT_EQ(s.num_registered, b.num_registered);
  EXPECT_NEAR(static_cast<double>(s.num_points3D), static_cast<double>(b.num_points3D),
              0.02 * b.num_points3D);
  EXPECT_NEAR(s.reprojection_rmse_px, b.reprojection_rmse_px, 0.02);
  EXPECT_GT(s.finish_wall_s, 0);

  // Trajectories: frame by frame within 5 mm / 0.01 deg.
  const ortho::TumTrajectory tb = ortho::ReadTumTrajectory(b.trajectory_path);
  const ortho::TumTrajectory ts = ortho::ReadTumTrajectory(s.trajectory_path);
  ASSERT_EQ(ts.poses.size(), tb.poses.size());
  for (size_t i = 0; i < tb.poses.size(); ++i) {
    EXPECT_EQ(ts.poses[i].t_ns, tb.poses[i].t_ns);
    EXPECT_THAT(ts.poses[i].world_from_x, testing::PoseNear(tb.poses[i].world_from_x, 0.005, 0.01)) << i;
  }

  // Orthos: same grid and georeferencing.
  ASSERT_FALSE(b.ortho_path.empty());
  ASSERT_FALSE(s.ortho_path.empty());
  const io::GeoTiffRaster ob = io::ReadGeoTiff(b.ortho_path), os = io::ReadGeoTiff(s.ortho_path);
  EXPECT_EQ(os.width, ob.width);
  EXPECT_EQ(os.height, ob.height);
  EXPECT_EQ(os.geo.epsg, ob.geo.epsg);
  EXPECT_EQ(os.geo.epsg, 32632);
  EXPECT_NEAR(os.geo.x_min_m, ob.geo.x_min_m, 1e-6);
  EXPECT_NEAR(os.geo.y_max_m, ob.geo.y_max_m, 1e-6);
  EXPECT_DOUBLE_EQ(os.geo.pixel_size_m, ob.geo.pixel_size_m);
  EXPECT_EQ(s.ortho_width, b.ortho_width);
  std::printf(
      "stream vs batch: %zu/%zu registered, Finish() %.2f s after the last frame (batch run %.2f s), %d "
      "previews\n",
      s.num_registered, s.num_frames, s.finish_wall_s, b.total_wall_s, s.num_previews);
}

}  // namespace
}  // namespace orthofuse
