// The public C++ API: option checks, the stream's input checks, the flight a
// stream assembles, pixel frames, the preview ortho.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <thread>
#include <vector>

#include "orthofuse/api/preview.h"
#include "orthofuse/api/replay.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/evaluate.h"
#include "orthofuse/ortho/map_projection.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
#include "testing/pose_matchers.h"
#include "testing/synthetic_flight.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

std::string Road24() { return testing::SourceDir() + "/data_samples/road24/flight"; }

std::string CheckOf(void (*change)(Options&)) {
  Options o;
  change(o);
  return o.Check();
}

TEST(ApiOptions, DefaultsAreValidAndEachBadFieldIsNamed) {
  EXPECT_EQ(Options().Check(), "");
  EXPECT_THAT(CheckOf([](Options& o) { o.threads = -1; }), HasSubstr("threads"));
  EXPECT_THAT(CheckOf([](Options& o) { o.gsd_m = -0.1; }), HasSubstr("gsd_m"));
  EXPECT_THAT(CheckOf([](Options& o) { o.gsd_m = NAN; }), HasSubstr("gsd_m"));
  EXPECT_THAT(CheckOf([](Options& o) { o.epsg = -5; }), HasSubstr("epsg"));
  EXPECT_THAT(CheckOf([](Options& o) { o.matcher = "magic"; }), HasSubstr("matcher"));
  EXPECT_THAT(CheckOf([](Options& o) { o.max_features = 0; }), HasSubstr("max_features"));
  EXPECT_THAT(CheckOf([](Options& o) { o.features = "surf"; }), HasSubstr("features"));
  EXPECT_EQ(CheckOf([](Options& o) { o.matcher = "flann-noprior"; }), "");
  Options bad;
  bad.max_features = -3;
  EXPECT_THROW(Pipeline{bad}, OptionsError);
  EXPECT_STREQ(VersionString(), "0.1.0");
}

TEST(ApiStreamConfig, FromFlightReadsTheSensorFiles) {
  const StreamConfig c = StreamConfigFromFlight(Road24());
  EXPECT_EQ(c.camera.width, 640);
  EXPECT_EQ(c.camera.height, 360);
  EXPECT_DOUBLE_EQ(c.camera.fx, 476.66666666666663);
  EXPECT_DOUBLE_EQ(c.camera.k1, -0.08);
  EXPECT_NEAR(c.camera.body_from_cam.m[1], -0.9999502048319446, 1e-12);
  EXPECT_DOUBLE_EQ(c.camera.body_from_cam.m[3], 0.08);
  EXPECT_TRUE(c.has_origin);
  EXPECT_DOUBLE_EQ(c.origin_latitude_deg, 45.05);
  EXPECT_TRUE(c.has_radar);
  EXPECT_EQ(c.Check(), "StreamConfig.output_dir is empty");
  StreamConfig ok = c;
  ok.output_dir = "/tmp/x";
  EXPECT_EQ(ok.Check(), "");
  EXPECT_THROW(StreamConfigFromFlight(Road24() + "/missing"), InputError);
}

TEST(ApiStreamConfig, CheckNamesTheBadField) {
  StreamConfig c = StreamConfigFromFlight(Road24());
  c.output_dir = testing::MakeTempDir("api_cfg");
  auto check = [&](void (*change)(StreamConfig&)) {
    StreamConfig x = c;
    change(x);
    return x.Check();
  };
  EXPECT_THAT(check([](StreamConfig& x) { x.camera.width = 0; }), HasSubstr("camera.width"));
  EXPECT_THAT(check([](StreamConfig& x) { x.camera.fx = -1; }), HasSubstr("camera.fx"));
  EXPECT_THAT(check([](StreamConfig& x) { x.camera.body_from_cam.m[0] = 2; }), HasSubstr("body_from_cam"));
  EXPECT_THAT(check([](StreamConfig& x) { x.radar.body_from_radar.m[12] = 1; }),
              HasSubstr("body_from_radar"));
  EXPECT_THAT(check([](StreamConfig& x) { x.imu.rate_hz = 0; }), HasSubstr("imu.rate_hz"));
  EXPECT_THAT(check([](StreamConfig& x) { x.origin_latitude_deg = 95; }), HasSubstr("origin_latitude_deg"));
  EXPECT_THAT(check([](StreamConfig& x) { x.preview_every_frames = -1; }), HasSubstr("preview_every_frames"));
  EXPECT_THAT(check([](StreamConfig& x) { x.preview_gsd_m = 0; }), HasSubstr("preview_gsd_m"));
  EXPECT_THAT(check([](StreamConfig& x) { x.provisional_every_frames = 2; }),
              HasSubstr("provisional_every_frames"));
  EXPECT_THAT(check([](StreamConfig& x) {
                x.provisional_every_frames = 12;
                x.provisional_settle_frames = 13;
              }),
              HasSubstr("provisional_settle_frames"));
  EXPECT_THAT(check([](StreamConfig& x) {
                x.provisional_every_frames = 12;
                x.provisional_settle_frames = 0;
              }),
              HasSubstr("provisional_settle_frames"));
  EXPECT_EQ(check([](StreamConfig& x) {
              x.provisional_every_frames = 0;
              x.provisional_settle_frames = 0;  // unused without passes
            }),
            "");
  EXPECT_THAT(check([](StreamConfig& x) { x.tile_tolerance_gsd = 0; }), HasSubstr("tile_tolerance_gsd"));
  EXPECT_THAT(check([](StreamConfig& x) { x.tile_gain_tolerance = -1; }), HasSubstr("tile_gain_tolerance"));
  Pipeline p;
  StreamConfig bad = c;
  bad.camera.height = -4;
  EXPECT_THROW(p.Start(bad), OptionsError);
}

TEST(ApiStream, RejectsCallsOutOfOrderAndBadSamples) {
  Pipeline p;
  ImuReading imu;
  imu.t_ns = 100;
  EXPECT_THROW(p.PushImu(imu), OptionsError);  // before Start
  EXPECT_THROW(p.Finish(), OptionsError);

  StreamConfig c = StreamConfigFromFlight(Road24());
  c.output_dir = testing::MakeTempDir("api_bad");
  c.preview_every_frames = 0;
  p.Start(c);
  EXPECT_THROW(p.Start(c), OptionsError);  // already running
  p.PushImu(imu);
  EXPECT_THROW(p.PushImu(imu), InputError);  // same time again
  imu.t_ns = 200;
  imu.accel_mps2[2] = NAN;
  EXPECT_THROW(p.PushImu(imu), InputError);
  GnssReading g;
  g.t_ns = 100;
  g.fix = 3;
  EXPECT_THROW(p.PushGnss(g), InputError);  // not a GGA code
  g.fix = 4;
  g.latitude_deg = 45;
  g.longitude_deg = 7;
  g.sigma_enu_m[0] = g.sigma_enu_m[1] = g.sigma_enu_m[2] = 0.02;
  p.PushGnss(g);
  g.sigma_enu_m[1] = 0;
  g.t_ns = 200;
  EXPECT_THROW(p.PushGnss(g), InputError);
  RadarReturn bad_return;
  bad_return.z_m = INFINITY;
  EXPECT_THROW(p.PushRadarScan(100, &bad_return, 1), InputError);
  EXPECT_THROW(p.PushRadarScan(100, nullptr, 3), OptionsError);

  // A frame that is missing / of the wrong size: InputError naming the file.
  try {
    p.PushFrame(1000, "/nonexistent/frame.jpg");
    FAIL() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "/nonexistent/frame.jpg");
  }
  const std::string small = c.output_dir + "/small.png";
  cv::imwrite(small, cv::Mat(10, 20, CV_8UC3, cv::Scalar(1, 2, 3)));
  try {
    p.PushFrame(1000, small);
    FAIL() << "no throw";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("20x10"));
    EXPECT_THAT(e.what(), HasSubstr("640x360"));
  }
  const Flight f = ReadFlight(Road24(), {false});
  p.PushFrame(2000, f.cam.FramePath(0));
  EXPECT_THROW(p.PushFrame(2000, f.cam.FramePath(1)), InputError);  // not after the previous frame
  const StreamStatus st = p.Status();
  EXPECT_TRUE(st.running);
  EXPECT_EQ(st.frames, 1);
  EXPECT_EQ(st.imu_samples, 1u);
  EXPECT_EQ(st.gnss_samples, 1u);
  EXPECT_EQ(st.radar_scans, 0u);
  // A stream without radar rejects radar scans.
  Pipeline q;
  StreamConfig no_radar = c;
  no_radar.has_radar = false;
  no_radar.output_dir = testing::MakeTempDir("api_noradar");
  q.Start(no_radar);
  RadarReturn ok_return;
  EXPECT_THROW(q.PushRadarScan(5, &ok_return, 1), OptionsError);
}

// Replaying a flight from a producer thread assembles exactly that flight.
TEST(ApiStream, AssemblesTheFlightThatWasPushed) {
  const Flight original = ReadFlight(Road24());
  StreamConfig c = StreamConfigFromFlight(Road24());
  c.output_dir = testing::MakeTempDir("api_assemble");
  c.preview_every_frames = 0;
  c.keep_flight_folder = true;
  Pipeline p;
  p.Start(c);
  std::thread producer([&] { api::ReplayFlight(original, p); });
  producer.join();
  EXPECT_EQ(p.Status().frames, 24);
#ifdef ORTHOFUSE_API_HAVE_PIPELINE
  p.Finish();
#else
  EXPECT_THROW(p.Finish(), std::runtime_error);  // no pipeline module in this build
#endif
  EXPECT_THROW(p.PushImu({}), OptionsError);  // the stream is over
  const Flight a = ReadFlight(c.output_dir + "/stream/flight");
  EXPECT_EQ(a.name, original.name);
  ASSERT_TRUE(a.origin_hint.has_value());
  EXPECT_EQ(a.origin_hint->lat_deg, original.origin_hint->lat_deg);
  EXPECT_THAT(a.cam.body_from_cam, testing::PoseNear(original.cam.body_from_cam, 1e-12, 1e-10));
  EXPECT_EQ(a.cam.model.fx, original.cam.model.fx);
  EXPECT_EQ(a.cam.model.p2, original.cam.model.p2);
  ASSERT_EQ(a.cam.frames.size(), original.cam.frames.size());
  for (size_t i = 0; i < a.cam.frames.size(); ++i) {
    EXPECT_EQ(a.cam.frames[i].t_ns, original.cam.frames[i].t_ns);
    EXPECT_EQ(std::filesystem::file_size(a.cam.FramePath(i)),
              std::filesystem::file_size(original.cam.FramePath(i)));
  }
  ASSERT_EQ(a.imu.samples.size(), original.imu.samples.size());
  for (size_t i = 0; i < a.imu.samples.size(); ++i) {
    ASSERT_EQ(a.imu.samples[i].t_ns, original.imu.samples[i].t_ns);
    ASSERT_EQ(a.imu.samples[i].gyro_radps, original.imu.samples[i].gyro_radps);
    ASSERT_EQ(a.imu.samples[i].accel_mps2, original.imu.samples[i].accel_mps2);
  }
  ASSERT_EQ(a.gnss.samples.size(), original.gnss.samples.size());
  for (size_t i = 0; i < a.gnss.samples.size(); ++i) {
    ASSERT_EQ(a.gnss.samples[i].t_ns, original.gnss.samples[i].t_ns);
    ASSERT_EQ(a.gnss.samples[i].fix, original.gnss.samples[i].fix);
    if (!original.gnss.samples[i].has_position()) continue;
    ASSERT_EQ(a.gnss.samples[i].position.lat_deg, original.gnss.samples[i].position.lat_deg);
    ASSERT_EQ(a.gnss.samples[i].position.height_m, original.gnss.samples[i].position.height_m);
    ASSERT_EQ(a.gnss.samples[i].sigma_enu_m, original.gnss.samples[i].sigma_enu_m);
  }
  EXPECT_EQ(a.gnss.lever_arm_m, original.gnss.lever_arm_m);
  ASSERT_TRUE(a.radar.has_value());
  ASSERT_EQ(a.radar->scans.size(), original.radar->scans.size());
  ASSERT_EQ(a.radar->points.size(), original.radar->points.size());
  for (size_t i = 0; i < a.radar->points.size(); i += 97) {
    ASSERT_EQ(a.radar->points[i].x, original.radar->points[i].x);
    ASSERT_EQ(a.radar->points[i].snr_db, original.radar->points[i].snr_db);
  }
  EXPECT_THAT(a.radar->body_from_radar, testing::PoseNear(original.radar->body_from_radar, 1e-12, 1e-10));
}

#ifdef ORTHOFUSE_API_HAVE_PIPELINE
// A frame whose header is fine but whose pixels cannot be decoded (PNG data
// corrupted after the header): the background extractor records it, and
// Finish() reports it as an InputError naming the frame file.
TEST(ApiStream, UndecodableFrameIsReportedByTheExtractorAndFinish) {
  const std::string dir = testing::MakeTempDir("api_bad_frame");
  StreamConfig c = StreamConfigFromFlight(Road24());
  c.output_dir = dir + "/out";
  c.preview_every_frames = 0;
  cv::Mat image(c.camera.height, c.camera.width, CV_8UC3);
  cv::randu(image, 0, 255);
  std::vector<uint8_t> bytes;
  ASSERT_TRUE(cv::imencode(".png", image, bytes));
  ASSERT_GT(bytes.size(), 4096u);
  for (size_t i = bytes.size() / 2; i < bytes.size() / 2 + 64; ++i) bytes[i] ^= 0x5a;  // IDAT data + CRC
  const std::string bad = dir + "/bad.png";
  {
    std::FILE* f = std::fopen(bad.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    ASSERT_EQ(std::fwrite(bytes.data(), 1, bytes.size(), f), bytes.size());
    std::fclose(f);
  }
  ASSERT_TRUE(cv::imread(bad).empty());

  Pipeline p;
  p.Start(c);
  p.PushFrame(1700000000000000000, bad);  // the header check passes
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (p.Status().last_extract_error.empty() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const StreamStatus st = p.Status();
  EXPECT_THAT(st.last_extract_error, HasSubstr("000000.png"));
  EXPECT_EQ(st.frames_extracted, 0);
  try {
    p.Finish();
    FAIL() << "Finish() accepted an undecodable frame";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("000000.png"));
    EXPECT_THAT(e.what(), HasSubstr("cannot decode"));
  }
}
#endif

// Sensors from one thread, frames from another, previews running: every
// sample arrives, in order, and a pipeline destroyed mid-stream stops cleanly.
TEST(ApiStream, ConcurrentProducers) {
  const Flight original = ReadFlight(Road24());
  StreamConfig c = StreamConfigFromFlight(Road24());
  c.output_dir = testing::MakeTempDir("api_concurrent");
  c.preview_every_frames = 3;
  auto p = std::make_unique<Pipeline>();
  p->Start(c);
  Flight sensors = original, frames = original;
  sensors.cam.frames.clear();
  frames.imu.samples.clear();
  frames.gnss.samples.clear();
  frames.radar.reset();
  std::thread a([&] { api::ReplayFlight(sensors, *p); });
  std::thread b([&] { api::ReplayFlight(frames, *p); });
  a.join();
  b.join();
  const StreamStatus st = p->Status();
  EXPECT_EQ(st.frames, 24);
  EXPECT_EQ(st.imu_samples, original.imu.samples.size());
  EXPECT_EQ(st.gnss_samples, original.gnss.samples.size());
  EXPECT_EQ(st.radar_scans, original.radar->scans.size());
  EXPECT_EQ(st.radar_points, original.radar->points.size());
  p.reset();  // running stream abandoned: the worker is stopped and joined
}

TEST(ApiStream, PixelFramesAreEncodedLosslessly) {
  StreamConfig c = StreamConfigFromFlight(Road24());
  c.output_dir = testing::MakeTempDir("api_pixels");
  c.preview_every_frames = 0;
  Pipeline p;
  p.Start(c);
  cv::Mat rgb(360, 640, CV_8UC3);
  cv::randu(rgb, 0, 255);
  const cv::Mat kept = rgb.clone();
  p.PushFramePixels(5, rgb.data, 640, 360, rgb.step[0], PixelFormat::kRgb8);
  EXPECT_THROW(p.PushFramePixels(6, rgb.data, 320, 360, rgb.step[0], PixelFormat::kRgb8), InputError);
  EXPECT_THROW(p.PushFramePixels(6, rgb.data, 640, 360, 100, PixelFormat::kRgb8), OptionsError);
  // The spooler thread writes the frame; Status().frames counts it once written.
  for (int i = 0; i < 3000 && p.Status().frames < 1; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_EQ(p.Status().frames, 1);
  const cv::Mat back = cv::imread(c.output_dir + "/stream/flight/cam0/data/000000.png", cv::IMREAD_COLOR);
  ASSERT_EQ(back.size(), rgb.size());
  for (int y = 0; y < 360; y += 7) {
    for (int x = 0; x < 640; x += 5) {
      const cv::Vec3b a = rgb.at<cv::Vec3b>(y, x), b = back.at<cv::Vec3b>(y, x);
      ASSERT_EQ(a, kept.at<cv::Vec3b>(y, x));  // the caller's buffer is untouched
      ASSERT_EQ(a[0], b[2]);                   // RGB in, BGR file
      ASSERT_EQ(a[1], b[1]);
      ASSERT_EQ(a[2], b[0]);
    }
  }
}

// The preview grows with the frames and sits where the truth says, within
// a fraction of its (coarse) pixel: it is built from the fused priors.
TEST(ApiStream, PreviewGrowsAndIsGeoreferenced) {
  testing::SmallFlightSpec spec;
  spec.seed = 5;
  spec.frames = 12;
  const sim::SimulatedFlight s = testing::SmallFlight(spec);
  const std::string dir = testing::WriteSmallFlight(s, "api_preview");
  const Flight flight = ReadFlight(dir + "/flight");

  std::mutex mu;
  std::vector<std::string> preview_paths;
  std::vector<int> preview_frames;
  Options o;
  o.progress = [&](const Progress& pr) {
    if (pr.stage != "preview" || pr.preview_path.empty()) return;
    std::lock_guard<std::mutex> lock(mu);
    preview_paths.push_back(pr.preview_path);
    preview_frames.push_back(pr.frames_received);
  };
  Pipeline p(o);
  StreamConfig c = StreamConfigFromFlight(dir + "/flight");
  c.output_dir = dir + "/out";
  c.preview_every_frames = 4;
  c.preview_gsd_m = 0.4;
  p.Start(c);
  std::vector<int> widths;
  api::ReplayOptions replay;
  replay.after_frame = [&](size_t f) {
    if ((f + 1) % 4 != 0) return;
    // Wait for this batch's preview (the worker runs it in the background).
    const int want = static_cast<int>((f + 1) / 4);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (p.Status().previews + (p.Status().last_preview_error.empty() ? 0 : 1) < want &&
           std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    const StreamStatus st = p.Status();
    ASSERT_EQ(st.previews, want) << st.last_preview_error;
    // Covered pixels (the raster's size moves in steps of the ortho's
    // processing-tile lattice, so it may not grow with every batch).
    const io::GeoTiffRaster pr = io::ReadGeoTiff(c.output_dir + "/preview.tif");
    int covered = 0;
    for (size_t i = 3; pr.bands == 4 && i < pr.uint8_pixels.size(); i += 4) covered += pr.uint8_pixels[i] > 0;
    widths.push_back(covered);
  };
  api::ReplayFlight(flight, p, replay);
  ASSERT_EQ(widths.size(), 3u);
  EXPECT_GT(widths[1], widths[0]);  // the strip grows with the frames
  EXPECT_GT(widths[2], widths[1]);
  {
    std::lock_guard<std::mutex> lock(mu);
    ASSERT_EQ(preview_paths.size(), 3u);
    EXPECT_EQ(preview_paths[2],
              std::filesystem::absolute(c.output_dir + "/preview.tif").lexically_normal().string());
    EXPECT_EQ(preview_frames[2], 12);
  }

  const io::GeoTiffRaster raster = io::ReadGeoTiff(c.output_dir + "/preview.tif");
  EXPECT_DOUBLE_EQ(raster.geo.pixel_size_m, 0.4);
  EXPECT_EQ(raster.geo.epsg, 32632);  // UTM 32N at 7.6 E
  const ortho::OrthoImage img = ortho::OrthoFromGeoTiff(raster, "preview.tif");
  const LocalFrame truth_frame(s.options.origin);
  const ortho::MapProjection proj(truth_frame, 0);
  ortho::GeolocationOptions g;
  g.patch_px = 24;
  g.search_px = 4;
  const ortho::GeolocationResult geo = ortho::EvaluateGeolocation(img, proj, *s.scene, g);
  EXPECT_GE(geo.patches_used, 10u);
  // The preview is built from the fused priors, whose rotation error on this
  // short 12-frame flight is 0.65 deg RMS (orthofuse evaluate on the same
  // flight: ATE 1.6 cm, rotation 0.65 deg), i.e. ~0.55 m on the ground at
  // 50 m AGL; the SfM of Finish() removes it. A wrong frame, axis or GSD
  // would be metres off.
  EXPECT_LT(geo.rms_m, 0.8);

  // Frames decoded reduced (preview GSD 0.8 m: 1/2 decode) land where the
  // full-resolution ones do (a half-pixel slip in the reduced camera model
  // would move it by >= 0.1 m).
  const auto bias = [&](double gsd_m, int want_reduction) {
    StreamConfig cc = c;
    cc.preview_gsd_m = gsd_m;
    const std::string tif = dir + "/preview_" + std::to_string(want_reduction) + ".tif";
    const api::PreviewReport r = api::BuildPreview(flight, cc, tif);
    EXPECT_EQ(r.reduction, want_reduction);
    EXPECT_EQ(r.frames_used, 12);
    ortho::GeolocationOptions go = g;
    go.patch_px = gsd_m > 0.5 ? 16 : 24;
    const ortho::GeolocationResult e =
        ortho::EvaluateGeolocation(ortho::OrthoFromGeoTiff(io::ReadGeoTiff(tif), tif), proj, *s.scene, go);
    EXPECT_GE(e.patches_used, 5u);
    return std::make_pair(e.mean_east_m, e.mean_north_m);
  };
  const auto full = bias(0.4, 1), reduced = bias(0.8, 2);
  EXPECT_NEAR(reduced.first, full.first, 0.1);
  EXPECT_NEAR(reduced.second, full.second, 0.1);

  // A cancelled preview (Finish() while it runs) throws and writes nothing.
  const std::atomic<bool> cancel{true};
  EXPECT_THROW(api::BuildPreview(flight, c, dir + "/cancelled.tif", &cancel), api::PreviewCancelled);
  EXPECT_FALSE(std::filesystem::exists(dir + "/cancelled.tif"));
}

}  // namespace
}  // namespace orthofuse
