// Streaming vs batch through the public API on the bundled 24-frame sample:
// the same flight pushed live from a producer thread (with previews running)
// gives the batch run's result.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <thread>

#include "orthofuse/api/convert.h"
#include "orthofuse/api/feature_spill.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/api/replay.h"
#include "orthofuse/feature/extractor.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/evaluate.h"
#include "orthofuse/ortho/tum.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"
#include "testing/synthetic_flight.h"

namespace orthofuse {
namespace {

// An integer field of report.json ("features": 4800), -1 when absent.
long ReportCount(const std::string& report_path, const std::string& key) {
  const std::string text = ReadTextFile(report_path);
  const std::string needle = "\"" + key + "\": ";
  const size_t at = text.find(needle);
  if (at == std::string::npos) return -1;
  return std::stol(text.substr(at + needle.size()));
}

// Waits (up to 30 s) until the background extractor has extracted `frames`
// frames.
void WaitForExtractor(const Pipeline& live, int frames) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (live.Status().frames_extracted < frames && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

// Streams `flight` from a producer thread into a new Pipeline started with
// `config` and returns Finish()'s result. Each of the first `paced_frames`
// frames waits for the extractor before the next is pushed; the others are
// pushed as fast as possible.
Result StreamFlight(const Options& options, const Flight& flight, const StreamConfig& config,
                    int paced_frames = 0) {
  Pipeline live(options);
  live.Start(config);
  api::ReplayOptions replay;
  replay.after_frame = [&](size_t frame) {
    if (static_cast<int>(frame) < paced_frames) WaitForExtractor(live, static_cast<int>(frame) + 1);
  };
  std::thread producer([&] { api::ReplayFlight(flight, live, replay); });
  producer.join();
  return live.Finish();
}

// Two runs that must give the same bytes: the trajectory (of the 24-frame
// sample at least), the DTM and the ortho's pixels.
void ExpectSameOutputs(const Result& expected, const Result& actual) {
  const std::string traj = ReadTextFile(expected.trajectory_path);
  EXPECT_GT(traj.size(), 24u * 40);
  EXPECT_EQ(ReadTextFile(actual.trajectory_path), traj);
  EXPECT_EQ(ReadTextFile(actual.dtm_path), ReadTextFile(expected.dtm_path));
  const io::GeoTiffRaster e = io::ReadGeoTiff(expected.ortho_path), a = io::ReadGeoTiff(actual.ortho_path);
  ASSERT_FALSE(e.uint8_pixels.empty());
  EXPECT_TRUE(e.uint8_pixels == a.uint8_pixels);
}

double StageCpu(const Result& r, const std::string& name) {
  for (const StageTiming& s : r.stages) {
    if (s.name == name) return s.cpu_s;
  }
  return -1;
}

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
  // Provisional passes at 6, 12, 18 frames (24 is not used: fewer than 3
  // frames follow it), each using its frames older than 3 from its checkpoint.
  config.provisional_every_frames = 6;
  config.provisional_settle_frames = 3;
  config.provisional_sfm = true;  // SfM in the passes: Finish() warm-starts
  // Finish() re-matches every pair whose priors moved at all since a pass
  // matched it (they all have, a little): the batch's matches exactly.
  // ApiStreamMatchOnly covers the reuse.
  config.match_reuse_tolerance_px = 0;
  live.Start(config);
  const Flight flight = ReadFlight(flight_dir);
  // The first half is paced by the background extractor (each frame's
  // features extracted before the next is pushed); the second half is pushed
  // as fast as possible, so Finish() extracts what the extractor had not
  // reached: both paths feed the same run.
  api::ReplayOptions replay;
  replay.after_frame = [&](size_t frame) {
    if (frame < 12) WaitForExtractor(live, static_cast<int>(frame) + 1);
  };
  std::thread producer([&] { api::ReplayFlight(flight, live, replay); });
  producer.join();
  EXPECT_EQ(live.Status().last_extract_error, "");
  const Result s = live.Finish();

  // Features extracted during the stream: at least the paced half, and
  // Finish() has an "assemble" stage first and an extract stage that only
  // copies (the batch one decodes and extracts 24 frames).
  EXPECT_GE(s.frames_extracted_live, 12);
  EXPECT_LE(s.frames_extracted_live, 24);
  EXPECT_GT(s.stream_extract_cpu_s, 0);
  ASSERT_FALSE(s.stages.empty());
  EXPECT_EQ(s.stages.front().name, "assemble");
  EXPECT_LT(StageCpu(s, "extract"), 0.5 * StageCpu(b, "extract"));
  // Same features and same matches as the batch run's own extraction.
  EXPECT_GT(ReportCount(b.report_path, "features"), 24 * 100);
  EXPECT_EQ(ReportCount(s.report_path, "features"), ReportCount(b.report_path, "features"));
  EXPECT_EQ(ReportCount(s.report_path, "matches"), ReportCount(b.report_path, "matches"));
  EXPECT_EQ(ReportCount(s.report_path, "verified_pairs"), ReportCount(b.report_path, "verified_pairs"));

  EXPECT_EQ(b.kind, "flight");
  EXPECT_EQ(s.num_frames, 24u);
  EXPECT_EQ(s.num_frames, b.num_frames);
  EXPECT_GE(b.num_registered, 20u);
  EXPECT_EQ(s.num_registered, b.num_registered);
  EXPECT_NEAR(static_cast<double>(s.num_points3D), static_cast<double>(b.num_points3D),
              0.02 * b.num_points3D);
  EXPECT_NEAR(s.reprojection_rmse_px, b.reprojection_rmse_px, 0.02);
  EXPECT_GT(s.finish_wall_s, 0);

  // Provisional passes: the three checkpoints used, in order, and Finish()'s
  // SfM warm-started from the last one's settled frames (18 - 3).
  ASSERT_EQ(s.provisional_passes.size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(s.provisional_passes[k].frames, 6 * static_cast<int>(k + 1));
    EXPECT_GE(s.provisional_passes[k].registered, 6 * static_cast<int>(k + 1) - 1);
  }
  EXPECT_GT(s.provisional_passes[2].warm_started, 0);
  EXPECT_GT(s.provisional_passes[2].pairs_matched, 0u);
  EXPECT_EQ(ReportCount(s.report_path, "pairs_reused"), 0);
  EXPECT_EQ(s.frames_warm_started, 15);

  // Trajectories: frame by frame within 1 cm / 0.015 deg (the warm-started
  // SfM's model differs from the cold one by its point set: 5-8 mm on a few
  // frames, with the same accuracy against the truth: sfm warm_start_test).
  const ortho::TumTrajectory tb = ortho::ReadTumTrajectory(b.trajectory_path);
  const ortho::TumTrajectory ts = ortho::ReadTumTrajectory(s.trajectory_path);
  ASSERT_EQ(ts.poses.size(), tb.poses.size());
  double max_dp = 0, max_dr = 0;
  for (size_t i = 0; i < tb.poses.size(); ++i) {
    EXPECT_EQ(ts.poses[i].t_ns, tb.poses[i].t_ns);
    EXPECT_THAT(ts.poses[i].world_from_x, testing::PoseNear(tb.poses[i].world_from_x, 0.01, 0.015)) << i;
    max_dp = std::max(max_dp,
                      (ts.poses[i].world_from_x.translation - tb.poses[i].world_from_x.translation).norm());
    max_dr = std::max(
        max_dr,
        ts.poses[i].world_from_x.rotation.angularDistance(tb.poses[i].world_from_x.rotation) * 180 / M_PI);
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
  // Pixels (no tile cache: the StreamConfig default): the batch ortho but for
  // the sub-centimetre pose differences (measured: 99.94 % of the covered
  // pixels within 2 DN, mean |difference| 0.07 DN).
  const ortho::RgbaDifference od = ortho::CompareRgba(os, ob);
  ASSERT_TRUE(od.comparable);
  EXPECT_GT(od.covered, size_t(os.width) * os.height / 4);
  EXPECT_GE(od.WithinTwoFraction(), 0.999);
  EXPECT_LE(od.mean_abs, 0.2);
  EXPECT_EQ(s.tiles_reused, 0u);  // no cache
  // With extract_while_streaming off, Finish() extracts every frame itself
  // (the "extract" stage does the batch's work) and the result is the same.
  Pipeline off(options);
  config.output_dir = dir + "/stream_off";
  config.preview_every_frames = 0;
  config.extract_while_streaming = false;
  off.Start(config);
  std::thread producer_off([&] { api::ReplayFlight(flight, off); });
  producer_off.join();
  EXPECT_EQ(off.Status().frames_extracted, 0);
  const Result o = off.Finish();
  EXPECT_EQ(o.frames_extracted_live, 0);
  EXPECT_GT(StageCpu(o, "extract"), 2 * StageCpu(s, "extract"));
  EXPECT_EQ(o.num_registered, b.num_registered);
  EXPECT_EQ(ReportCount(o.report_path, "features"), ReportCount(b.report_path, "features"));
  EXPECT_EQ(ReportCount(o.report_path, "matches"), ReportCount(b.report_path, "matches"));

  std::printf(
      "stream vs batch: %zu/%zu registered, Finish() %.2f s after the last frame (batch run %.2f s), %d "
      "previews, %d frames extracted live, %zu provisional passes; trajectory max difference %.4f m / %.4f "
      "deg; "
      "ortho tiles %zu reused / %zu rendered, covered pixels %.4f %% within 2 DN, mean "
      "|difference| %.3f DN\n",
      s.num_registered, s.num_frames, s.finish_wall_s, b.total_wall_s, s.num_previews,
      s.frames_extracted_live, s.provisional_passes.size(), max_dp, max_dr, s.tiles_reused, s.tiles_rendered,
      100 * od.WithinTwoFraction(), od.mean_abs);
}

// Two identical streams pushed as fast as possible (the worker lagging
// behind the pushes, so that Finish() runs the due passes itself) give the
// same result bit for bit: the checkpoints are taken in order, none skipped,
// and a pass is used only when settle_frames frames followed it. The tile
// cache is on (a fixed GSD: the native one changes by more than the cache's
// 2 % hysteresis as the flight grows, 0.1015 -> 0.1065 m here, and a new GSD
// is a new grid), so its contents are part of what must not depend on timing.
// (Finish() reused none of the passes' tiles here, even at 3 px: not done,
// docs/api.md.)
TEST(ApiStreamProvisional, DeterministicCheckpointsAndTileCache) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_determinism");
  const Flight flight = ReadFlight(flight_dir);
  Options options;
  options.seed = 3;
  options.gsd_m = 0.12;
  auto stream = [&](const std::string& out) {
    StreamConfig config = StreamConfigFromFlight(flight_dir);
    config.output_dir = out;
    config.preview_every_frames = 0;
    config.provisional_every_frames = 6;
    config.provisional_settle_frames = 3;
    config.provisional_sfm = true;
    config.ortho_tile_cache = true;
    config.tile_tolerance_gsd = 3.0;
    return StreamFlight(options, flight, config);
  };
  const Result a = stream(dir + "/a");
  const Result b = stream(dir + "/b");
  ASSERT_EQ(a.provisional_passes.size(), 3u);
  ASSERT_EQ(b.provisional_passes.size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(a.provisional_passes[k].frames, b.provisional_passes[k].frames);
    EXPECT_EQ(a.provisional_passes[k].registered, b.provisional_passes[k].registered);
    EXPECT_EQ(a.provisional_passes[k].tiles_rendered, b.provisional_passes[k].tiles_rendered);
  }
  EXPECT_EQ(a.frames_warm_started, 15);
  size_t pass_tiles = 0;
  for (const Result::ProvisionalPass& p : a.provisional_passes) pass_tiles += p.tiles_rendered;
  EXPECT_GT(pass_tiles, 0u);
  EXPECT_EQ(a.tiles_reused, b.tiles_reused);
  EXPECT_EQ(a.tiles_rendered, b.tiles_rendered);
  EXPECT_EQ(a.num_points3D, b.num_points3D);
  const std::string ta = ReadTextFile(a.trajectory_path);
  EXPECT_GT(ta.size(), 24u * 40);
  EXPECT_EQ(ta, ReadTextFile(b.trajectory_path));
  const io::GeoTiffRaster oa = io::ReadGeoTiff(a.ortho_path), ob = io::ReadGeoTiff(b.ortho_path);
  ASSERT_FALSE(oa.uint8_pixels.empty());
  EXPECT_EQ(oa.width, ob.width);
  EXPECT_TRUE(oa.uint8_pixels == ob.uint8_pixels);
  std::printf("two streams: %zu passes, Finish() %.2f / %.2f s, tiles %zu reused / %zu rendered\n",
              a.provisional_passes.size(), a.finish_wall_s, b.finish_wall_s, a.tiles_reused,
              a.tiles_rendered);
}

// Matching-only passes (provisional_sfm = false, the StreamConfig default):
// the passes match the pairs of the frames so far; Finish() takes those whose
// priors moved by at most match_reuse_tolerance_px since, and matches the
// rest. Two identical streams pushed as fast as possible (Finish() runs the
// due passes) give the same bits, and the result is the batch's but for the
// reused pairs' matches.
TEST(ApiStreamMatchOnly, FinishReusesThePassesPairsDeterministically) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_match_only");
  const Flight flight = ReadFlight(flight_dir);
  Options options;
  options.seed = 3;
  Pipeline batch(options);
  const Result b = batch.Run(flight_dir, dir + "/batch");
  auto stream = [&](const std::string& out, double tolerance_px) {
    StreamConfig config = StreamConfigFromFlight(flight_dir);
    config.output_dir = out;
    config.preview_every_frames = 0;
    config.provisional_every_frames = 6;
    config.provisional_settle_frames = 3;
    config.provisional_sfm = false;
    config.match_reuse_tolerance_px = tolerance_px;
    return StreamFlight(options, flight, config);
  };
  StreamConfig defaults;
  EXPECT_FALSE(defaults.provisional_sfm);
  const Result s1 = stream(dir + "/a", defaults.match_reuse_tolerance_px);
  const Result s2 = stream(dir + "/b", defaults.match_reuse_tolerance_px);
  // Checkpoints 6, 12, 18 used (24 has no 3 frames after it); no poses.
  ASSERT_EQ(s1.provisional_passes.size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(s1.provisional_passes[k].frames, 6 * static_cast<int>(k + 1));
    EXPECT_EQ(s1.provisional_passes[k].registered, 0);
    EXPECT_GT(s1.provisional_passes[k].pairs_matched, 0u);
  }
  EXPECT_EQ(s1.frames_warm_started, 0);
  const long pairs = ReportCount(b.report_path, "pairs");
  const long reused = ReportCount(s1.report_path, "pairs_reused");
  EXPECT_EQ(ReportCount(s1.report_path, "pairs"), pairs);
  EXPECT_GT(reused, pairs / 4);  // measured: see the printout
  EXPECT_LT(reused, pairs);      // the last frames' pairs are new
  EXPECT_EQ(ReportCount(s2.report_path, "pairs_reused"), reused);

  EXPECT_EQ(ReadTextFile(s1.trajectory_path), ReadTextFile(s2.trajectory_path));
  const io::GeoTiffRaster o1 = io::ReadGeoTiff(s1.ortho_path), o2 = io::ReadGeoTiff(s2.ortho_path);
  ASSERT_FALSE(o1.uint8_pixels.empty());
  EXPECT_TRUE(o1.uint8_pixels == o2.uint8_pixels);

  // Against the batch: the same registration, poses within 1 cm / 0.015 deg.
  EXPECT_EQ(s1.num_registered, b.num_registered);
  const ortho::TumTrajectory tb = ortho::ReadTumTrajectory(b.trajectory_path);
  const ortho::TumTrajectory ts = ortho::ReadTumTrajectory(s1.trajectory_path);
  ASSERT_EQ(ts.poses.size(), tb.poses.size());
  double max_dp = 0;
  for (size_t i = 0; i < tb.poses.size(); ++i) {
    EXPECT_THAT(ts.poses[i].world_from_x, testing::PoseNear(tb.poses[i].world_from_x, 0.01, 0.015)) << i;
    max_dp = std::max(max_dp,
                      (ts.poses[i].world_from_x.translation - tb.poses[i].world_from_x.translation).norm());
  }
  const io::GeoTiffRaster ob = io::ReadGeoTiff(b.ortho_path);
  const ortho::RgbaDifference od = ortho::CompareRgba(o1, ob);
  ASSERT_TRUE(od.comparable);
  EXPECT_GE(od.WithinTwoFraction(), 0.998);
  EXPECT_LE(od.mean_abs, 0.2);

  // Tolerance 0: nothing reused (every prior moved a little), the batch's
  // matches.
  const Result exact = stream(dir + "/exact", 0);
  EXPECT_EQ(ReportCount(exact.report_path, "pairs_reused"), 0);
  EXPECT_EQ(ReportCount(exact.report_path, "matches"), ReportCount(b.report_path, "matches"));
  std::printf(
      "match-only passes: Finish() reused %ld of %ld pairs (%.2f s after the last frame), trajectory max "
      "difference to the batch %.4f m, ortho %.4f %% within 2 DN, mean |difference| %.3f DN\n",
      reused, pairs, s1.finish_wall_s, max_dp, 100 * od.WithinTwoFraction(), od.mean_abs);
}

// Frames decoded during the stream (decode_ahead_frames) are the ortho's own
// decodes: the same outputs as a stream that decodes none, and the ortho
// stage reports how many it took (the last 8 full frames, every reduced one:
// 8 x 8 >= 24; with decode_ahead_max_mb fewer).
TEST(ApiStream, FramesDecodedAheadGiveTheSameOrtho) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_decode_ahead");
  const Flight flight = ReadFlight(flight_dir);
  Options options;
  options.seed = 3;
  options.threads = 2;  // with the frame prefetch, which takes them too
  auto stream = [&](const std::string& out, int decode_ahead, int max_mb = 256) {
    StreamConfig config = StreamConfigFromFlight(flight_dir);
    config.output_dir = out;
    config.preview_every_frames = 0;
    config.decode_ahead_frames = decode_ahead;
    config.decode_ahead_max_mb = max_mb;
    // Paced by the extractor (it decodes a frame after extracting it), so
    // that it reaches every frame before Finish() and the count is exact.
    return StreamFlight(options, flight, config, static_cast<int>(flight.cam.frames.size()));
  };
  EXPECT_EQ(StreamConfig().decode_ahead_frames, 40);
  const Result none = stream(dir + "/none", 0);
  const Result ahead = stream(dir + "/ahead", 8);
  EXPECT_EQ(ReadTextFile(none.trajectory_path), ReadTextFile(ahead.trajectory_path));
  const io::GeoTiffRaster a = io::ReadGeoTiff(none.ortho_path), b = io::ReadGeoTiff(ahead.ortho_path);
  ASSERT_FALSE(a.uint8_pixels.empty());
  EXPECT_TRUE(a.uint8_pixels == b.uint8_pixels);
  const std::string report = ReadTextFile(ahead.report_path);
  EXPECT_NE(report.find("8 full and 24 reduced frames decoded during the stream"), std::string::npos)
      << report;
  EXPECT_EQ(ReadTextFile(none.report_path).find("decoded during the stream"), std::string::npos);
  // A 1 MB cap keeps one 640x360 frame (0.66 MB) and 8 reduced copies.
  const Result capped = stream(dir + "/capped", 8, 1);
  EXPECT_TRUE(io::ReadGeoTiff(capped.ortho_path).uint8_pixels == a.uint8_pixels);
  EXPECT_NE(ReadTextFile(capped.report_path).find("1 full and 8 reduced frames decoded during the stream"),
            std::string::npos);

  StreamConfig bad = StreamConfigFromFlight(flight_dir);
  bad.output_dir = dir + "/bad";
  bad.decode_ahead_frames = -1;
  EXPECT_THAT(bad.Check(), ::testing::HasSubstr("decode_ahead_frames"));
  bad.decode_ahead_frames = 40;
  bad.decode_ahead_max_mb = 0;
  EXPECT_THAT(bad.Check(), ::testing::HasSubstr("decode_ahead_max_mb"));
}

// The feature spill file: records read back are the bytes written (binary
// and float descriptors, an empty set), in any order; a record that does not
// match its entry, a file cut short and a folder that does not exist give
// errors naming the file; Remove() deletes it.
TEST(ApiFeatureSpill, RoundTripAndErrorsNameTheFile) {
  const std::string dir = testing::MakeTempDir("api_feature_spill");
  const std::string path = dir + "/features.spill";
  feature::FeatureSet orb, sift, empty;
  for (int i = 0; i < 300; ++i) {
    orb.keypoints.push_back({0.5f + i, 1.25f * i, 31.f, static_cast<float>(i % 360), 1e-3f * i, i % 2});
  }
  orb.descriptors.kind = feature::DescriptorKind::kBinary;
  orb.descriptors.dim = 32;
  for (int i = 0; i < 300 * 32; ++i) orb.descriptors.data.push_back(static_cast<uint8_t>(i * 7 + 3));
  sift.keypoints.assign(orb.keypoints.begin(), orb.keypoints.begin() + 5);
  sift.descriptors.kind = feature::DescriptorKind::kFloat32;
  sift.descriptors.dim = 128;
  sift.descriptors.data.resize(5 * 128 * sizeof(float));
  for (size_t i = 0; i < sift.descriptors.data.size(); ++i)
    sift.descriptors.data[i] = static_cast<uint8_t>(i);
  EXPECT_EQ(api::FeatureBytes(orb), 300u * (24 + 32));

  api::FeatureSpill spill;
  spill.Open(path);
  const api::FeatureSpill::Entry eo = spill.Append(orb);
  const api::FeatureSpill::Entry es = spill.Append(sift);
  const api::FeatureSpill::Entry ee = spill.Append(empty);
  EXPECT_EQ(eo.offset, 0u);
  EXPECT_EQ(eo.bytes, 24u + api::FeatureBytes(orb));
  EXPECT_EQ(es.offset, eo.bytes);
  EXPECT_EQ(spill.size(), eo.bytes + es.bytes + ee.bytes);
  EXPECT_EQ(std::filesystem::file_size(path), spill.size());
  auto same = [](const feature::FeatureSet& a, const feature::FeatureSet& b) {
    return a.keypoints.size() == b.keypoints.size() &&
           std::memcmp(a.keypoints.data(), b.keypoints.data(),
                       a.keypoints.size() * sizeof(feature::Keypoint)) == 0 &&
           a.descriptors.kind == b.descriptors.kind && a.descriptors.dim == b.descriptors.dim &&
           a.descriptors.data == b.descriptors.data;
  };
  EXPECT_TRUE(same(spill.Read(es), sift));
  EXPECT_TRUE(same(spill.Read(eo), orb));
  EXPECT_TRUE(same(spill.Read(ee), empty));
  EXPECT_FALSE(same(spill.Read(es), orb));

  api::FeatureSpill::Entry wrong = es;
  wrong.offset += 24;  // inside a record
  try {
    spill.Read(wrong);
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr(path));
    EXPECT_THAT(e.what(), ::testing::HasSubstr("corrupt"));
  }
  std::filesystem::resize_file(path, eo.bytes + 100);  // the second record cut short
  try {
    spill.Read(es);
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr(path));
    EXPECT_THAT(e.what(), ::testing::HasSubstr("record at offset " + std::to_string(es.offset)));
    EXPECT_THAT(e.what(), ::testing::HasSubstr("ends at byte " + std::to_string(eo.bytes + 100)));
  }
  spill.Remove();
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(spill.is_open());

  api::FeatureSpill nowhere;
  EXPECT_THAT(
      [&] { nowhere.Open(dir + "/missing/features.spill"); },
      ::testing::ThrowsMessage<std::runtime_error>(::testing::HasSubstr(dir + "/missing/features.spill")));
}

// StreamConfig::resident_feature_frames: a stream that keeps the features of
// its latest 8 frames in memory and spills the others gives the result of one
// that keeps them all, bit for bit (poses, ortho; matching-only passes, which
// load the frames of the pairs they match, and SfM passes, which load all),
// and its resident peak is at most 8 frames' features where the other's is
// the whole flight's. The spill file is gone after Finish().
TEST(ApiStreamSpill, BoundedResidentFeaturesSameResult) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_spill");
  const Flight flight = ReadFlight(flight_dir);
  const int frames = static_cast<int>(flight.cam.frames.size());
  Options options;
  options.seed = 3;
  // The per-frame feature bytes, extracted as the stream extracts them.
  feature::ExtractorOptions eopt;
  eopt.max_features = options.max_features;
  const std::vector<feature::FeatureSet> feats = feature::ExtractFlightFeatures(flight, eopt);
  ASSERT_EQ(static_cast<int>(feats.size()), frames);
  size_t total = 0, largest = 0, smallest = SIZE_MAX;
  for (const feature::FeatureSet& f : feats) {
    total += api::FeatureBytes(f);
    largest = std::max(largest, api::FeatureBytes(f));
    smallest = std::min(smallest, api::FeatureBytes(f));
  }
  ASSERT_GT(smallest, 1000u);

  auto stream = [&](const std::string& out, int window, bool pass_sfm) {
    StreamConfig config = StreamConfigFromFlight(flight_dir);
    config.output_dir = out;
    config.preview_every_frames = 0;
    config.provisional_every_frames = 6;
    config.provisional_settle_frames = 3;
    config.provisional_sfm = pass_sfm;
    config.resident_feature_frames = window;
    // Matching-only: a pass re-matches every pair whose priors moved by more
    // than the reuse tolerance since (at the default 1 px, on this short
    // flight, nearly all of them: every frame's features are then loaded);
    // at 1000 px it matches only the new frames' pairs and loads only the
    // frames in them.
    if (!pass_sfm) config.match_reuse_tolerance_px = 1000;
    // Paced by the extractor: every frame extracted (and the older ones
    // spilled) during the stream.
    return StreamFlight(options, flight, config, frames);
  };
  EXPECT_EQ(StreamConfig().resident_feature_frames, 64);
  for (const bool pass_sfm : {false, true}) {
    SCOPED_TRACE(pass_sfm ? "SfM passes" : "matching-only passes");
    const std::string tag = pass_sfm ? "sfm" : "match";
    const Result all = stream(dir + "/all_" + tag, 0, pass_sfm);
    const Result windowed = stream(dir + "/w8_" + tag, 8, pass_sfm);
    EXPECT_FALSE(std::filesystem::exists(dir + "/w8_" + tag + "/stream/features.spill"));
    EXPECT_EQ(all.frames_extracted_live, frames);
    EXPECT_EQ(windowed.frames_extracted_live, frames);
    EXPECT_EQ(all.stream_feature_frames_spilled, 0);
    EXPECT_EQ(windowed.stream_feature_frames_spilled, frames - 8);
    EXPECT_EQ(all.stream_feature_bytes_resident_max, total);
    EXPECT_LE(windowed.stream_feature_bytes_resident_max, 8 * largest);
    EXPECT_GE(windowed.stream_feature_bytes_resident_max, 8 * smallest);
    EXPECT_GT(windowed.stream_feature_spill_read_s, 0);
    EXPECT_EQ(all.stream_feature_spill_read_s, 0);
    // The passes loaded the same features either way: an SfM pass all its
    // frames, a matching-only pass those of the pairs it matched (the new
    // frames and their partners: fewer than all from the second pass on).
    ASSERT_EQ(windowed.provisional_passes.size(), all.provisional_passes.size());
    ASSERT_EQ(windowed.provisional_passes.size(), 3u);
    size_t pass_max = 0;
    for (size_t k = 0; k < all.provisional_passes.size(); ++k) {
      const Result::ProvisionalPass& w = windowed.provisional_passes[k];
      const Result::ProvisionalPass& a = all.provisional_passes[k];
      EXPECT_EQ(w.frames, 6 * static_cast<int>(k + 1));
      EXPECT_EQ(w.pairs_matched, a.pairs_matched);
      EXPECT_EQ(w.registered, a.registered);
      EXPECT_EQ(w.frames_loaded, a.frames_loaded);
      EXPECT_EQ(w.feature_bytes_loaded, a.feature_bytes_loaded);
      size_t first_n = 0;
      for (int i = 0; i < w.frames; ++i) first_n += api::FeatureBytes(feats[i]);
      if (pass_sfm) {
        EXPECT_EQ(w.frames_loaded, w.frames);
        EXPECT_EQ(w.feature_bytes_loaded, first_n);
      } else {
        EXPECT_GE(w.frames_loaded, 6);  // at least the new frames
        if (k > 0) {
          EXPECT_LT(w.frames_loaded, w.frames);
          EXPECT_LT(w.feature_bytes_loaded, first_n);
        }
      }
      pass_max = std::max(pass_max, w.feature_bytes_loaded);
    }
    // The peak also counts a pass started and abandoned by Finish().
    EXPECT_GE(windowed.stream_feature_bytes_pass_max, pass_max);
    EXPECT_LE(windowed.stream_feature_bytes_pass_max, total);
    EXPECT_EQ(ReportCount(windowed.report_path, "matches"), ReportCount(all.report_path, "matches"));
    EXPECT_EQ(ReportCount(windowed.report_path, "pairs_reused"),
              ReportCount(all.report_path, "pairs_reused"));
    EXPECT_GE(windowed.num_registered, 20u);
    ExpectSameOutputs(all, windowed);
    std::printf(
        "%s: resident feature peak %zu kB with 8 frames resident, %zu kB with all (largest frame %zu kB); "
        "passes loaded %d/%d/%d frames (at most %zu kB); %d frames spilled, read back in %.4f s\n",
        tag.c_str(), windowed.stream_feature_bytes_resident_max >> 10,
        all.stream_feature_bytes_resident_max >> 10, largest >> 10,
        windowed.provisional_passes[0].frames_loaded, windowed.provisional_passes[1].frames_loaded,
        windowed.provisional_passes[2].frames_loaded, windowed.stream_feature_bytes_pass_max >> 10,
        windowed.stream_feature_frames_spilled, windowed.stream_feature_spill_read_s);
  }

  StreamConfig bad = StreamConfigFromFlight(flight_dir);
  bad.output_dir = dir + "/bad";
  bad.resident_feature_frames = -1;
  EXPECT_THAT(bad.Check(), ::testing::HasSubstr("resident_feature_frames"));
}

// A spill file that went bad under the stream (here: cut to nothing) makes
// Finish() throw, naming the file; the file is removed all the same.
TEST(ApiStreamSpill, DamagedSpillFileFailsFinishNamingIt) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_spill_damaged");
  const Flight flight = ReadFlight(flight_dir);
  const int frames = static_cast<int>(flight.cam.frames.size());
  StreamConfig config = StreamConfigFromFlight(flight_dir);
  config.output_dir = dir + "/out";
  config.preview_every_frames = 0;
  config.provisional_every_frames = 0;
  config.resident_feature_frames = 4;
  Options options;
  Pipeline live(options);
  live.Start(config);
  api::ReplayOptions replay;
  replay.after_frame = [&](size_t frame) { WaitForExtractor(live, static_cast<int>(frame) + 1); };
  api::ReplayFlight(flight, live, replay);
  ASSERT_EQ(live.Status().frames_extracted, frames);
  const std::string spill = dir + "/out/stream/features.spill";
  ASSERT_TRUE(std::filesystem::exists(spill));
  // frames - 4 records of ~80 kB each (road24: 640x360 frames)
  EXPECT_GT(std::filesystem::file_size(spill), static_cast<uintmax_t>(frames - 4) * 10000);
  std::filesystem::resize_file(spill, 0);
  EXPECT_THAT([&] { live.Finish(); }, ::testing::ThrowsMessage<std::runtime_error>(::testing::HasSubstr(
                                          "cannot read the feature spill file " + spill)));
  EXPECT_FALSE(std::filesystem::exists(spill));
  EXPECT_FALSE(live.Status().running);
}

// The radar returns beyond a window of scans go to a spill file and are read
// back by the previews, the provisional passes' kept grid and Finish(): the
// same result, bit for bit, as with all of them in memory, and only a
// window of returns resident. The passes' terrain reads a window of scans.
TEST(ApiStreamSpill, BoundedResidentRadarSameResult) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_radar_spill");
  const Flight flight = ReadFlight(flight_dir);
  ASSERT_TRUE(flight.radar.has_value());
  const size_t scans = flight.radar->scans.size(), returns = flight.radar->points.size();
  ASSERT_GT(scans, 150u);
  size_t largest = 0;
  for (const RadarScan& sc : flight.radar->scans) largest = std::max<size_t>(largest, sc.end - sc.begin);
  Options options;
  options.seed = 3;
  auto stream = [&](const std::string& out, int window) {
    StreamConfig config = StreamConfigFromFlight(flight_dir);
    config.output_dir = out;
    config.preview_every_frames = 4;
    config.provisional_every_frames = 6;
    config.provisional_settle_frames = 3;
    config.resident_radar_scans = window;
    return StreamFlight(options, flight, config, static_cast<int>(flight.cam.frames.size()));
  };
  EXPECT_EQ(StreamConfig().resident_radar_scans, 600);
  const Result all = stream(dir + "/all", 0);
  const Result windowed = stream(dir + "/w16", 16);
  EXPECT_FALSE(std::filesystem::exists(dir + "/w16/stream/radar.spill"));
  EXPECT_EQ(all.stream_radar_scans_spilled, 0u);
  EXPECT_EQ(all.stream_radar_points_resident_max, returns);
  EXPECT_EQ(windowed.stream_radar_scans_spilled, scans - 16);
  EXPECT_LE(windowed.stream_radar_points_resident_max, 17 * largest);
  EXPECT_GT(windowed.stream_radar_points_resident_max, 0u);
  EXPECT_LT(windowed.stream_radar_points_resident_max * 5, returns);
  EXPECT_GE(windowed.num_previews, 1);

  // The passes gridded the same scans either way (on this short flight the
  // window's 80 m overlap reaches back to the start: see
  // PassesGridAWindowOfScans for a longer one).
  ASSERT_EQ(windowed.provisional_passes.size(), 3u);
  for (size_t k = 0; k < windowed.provisional_passes.size(); ++k) {
    const Result::ProvisionalPass& w = windowed.provisional_passes[k];
    const Result::ProvisionalPass& a = all.provisional_passes[k];
    EXPECT_EQ(w.radar_scans_gridded, a.radar_scans_gridded);
    EXPECT_EQ(w.radar_scans, a.radar_scans);
    EXPECT_EQ(w.pairs_matched, a.pairs_matched);
    EXPECT_GT(w.radar_scans_gridded, 0u);
  }
  EXPECT_EQ(ReportCount(windowed.report_path, "matches"), ReportCount(all.report_path, "matches"));
  ExpectSameOutputs(all, windowed);
  std::printf("radar: %zu returns in %zu scans; resident peak %zu with 16 scans resident; passes gridded %zu/%zu, "
              "%zu/%zu, %zu/%zu scans\n",
              returns, scans, windowed.stream_radar_points_resident_max,
              windowed.provisional_passes[0].radar_scans_gridded, windowed.provisional_passes[0].radar_scans,
              windowed.provisional_passes[1].radar_scans_gridded, windowed.provisional_passes[1].radar_scans,
              windowed.provisional_passes[2].radar_scans_gridded, windowed.provisional_passes[2].radar_scans);

  StreamConfig bad = StreamConfigFromFlight(flight_dir);
  bad.output_dir = dir + "/bad";
  bad.resident_radar_scans = -1;
  EXPECT_THAT(bad.Check(), ::testing::HasSubstr("resident_radar_scans"));
}

// A radar spill file that went bad under the stream makes Finish() throw,
// naming the file; the file is removed all the same.
TEST(ApiStreamSpill, DamagedRadarSpillFileFailsFinishNamingIt) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_radar_spill_damaged");
  const Flight flight = ReadFlight(flight_dir);
  StreamConfig config = StreamConfigFromFlight(flight_dir);
  config.output_dir = dir + "/out";
  config.preview_every_frames = 0;
  config.provisional_every_frames = 0;
  config.resident_radar_scans = 8;
  Pipeline live(Options{});
  live.Start(config);
  api::ReplayFlight(flight, live, api::ReplayOptions{});
  const std::string spill = dir + "/out/stream/radar.spill";
  ASSERT_TRUE(std::filesystem::exists(spill));
  // Every scan's returns but the last 8 scans'.
  EXPECT_EQ(std::filesystem::file_size(spill),
            flight.radar->scans[flight.radar->scans.size() - 8].begin * sizeof(RadarPoint));
  std::filesystem::resize_file(spill, 1000);
  EXPECT_THAT([&] { live.Finish(); }, ::testing::ThrowsMessage<std::runtime_error>(::testing::HasSubstr(
                                          "cannot read the radar spill file " + spill)));
  EXPECT_FALSE(std::filesystem::exists(spill));
  EXPECT_FALSE(live.Status().running);
}

// The IMU samples beyond a window of seconds go to a spill file and are read
// back by Finish(): the same result, bit for bit, as with all of them in
// memory, and only a window of samples resident. The previews fuse a window.
TEST(ApiStreamSpill, BoundedResidentImuSameResult) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_imu_spill");
  const Flight flight = ReadFlight(flight_dir);
  const size_t samples = flight.imu.samples.size();
  ASSERT_GT(samples, 7000u);  // 37 s at 200 Hz
  Options options;
  options.seed = 3;
  auto stream = [&](const std::string& out, double window_s) {
    StreamConfig config = StreamConfigFromFlight(flight_dir);
    config.output_dir = out;
    config.preview_every_frames = 4;
    config.provisional_every_frames = 0;
    config.resident_imu_seconds = window_s;
    return StreamFlight(options, flight, config, static_cast<int>(flight.cam.frames.size()));
  };
  EXPECT_EQ(StreamConfig().resident_imu_seconds, 120);
  const Result all = stream(dir + "/all", 0);
  const Result windowed = stream(dir + "/w4", 4);
  EXPECT_FALSE(std::filesystem::exists(dir + "/w4/stream/imu.spill"));
  EXPECT_EQ(all.stream_imu_samples_spilled, 0u);
  EXPECT_EQ(all.stream_imu_samples_resident_max, samples);
  // Whole blocks of 200 older than 4 s (800 samples) before the latest sample.
  EXPECT_GE(windowed.stream_imu_samples_spilled, samples - 800 - 200);
  EXPECT_LE(windowed.stream_imu_samples_spilled, samples - 800);
  EXPECT_LE(windowed.stream_imu_samples_resident_max, 800u + 200u + 1u);
  EXPECT_GE(windowed.num_previews, 1);
  ExpectSameOutputs(all, windowed);
  EXPECT_EQ(ReadTextFile(dir + "/w4/prior_trajectory.txt"), ReadTextFile(dir + "/all/prior_trajectory.txt"));
  std::printf("IMU: %zu samples, resident peak %zu with a 4 s window, %zu spilled, read back in %.4f s\n", samples,
              windowed.stream_imu_samples_resident_max, windowed.stream_imu_samples_spilled, windowed.stream_imu_read_s);

  StreamConfig bad = StreamConfigFromFlight(flight_dir);
  bad.output_dir = dir + "/bad";
  bad.resident_imu_seconds = -1;
  EXPECT_THAT(bad.Check(), ::testing::HasSubstr("resident_imu_seconds"));
}

// An IMU spill file that went bad under the stream makes Finish() throw,
// naming the file; the file is removed all the same (and by the destructor
// of a stream never finished).
TEST(ApiStreamSpill, DamagedImuSpillFileFailsFinishNamingIt) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_imu_spill_damaged");
  const Flight flight = ReadFlight(flight_dir);
  StreamConfig config = StreamConfigFromFlight(flight_dir);
  config.output_dir = dir + "/out";
  config.preview_every_frames = 0;
  config.provisional_every_frames = 0;
  config.resident_imu_seconds = 2;
  const std::string spill = dir + "/out/stream/imu.spill";
  {
    // A stream abandoned without Finish(): the destructor removes the file.
    Pipeline abandoned(Options{});
    abandoned.Start(config);
    api::ReplayFlight(flight, abandoned, api::ReplayOptions{});
    ASSERT_TRUE(std::filesystem::exists(spill));
  }
  EXPECT_FALSE(std::filesystem::exists(spill));
  Pipeline live(Options{});
  live.Start(config);
  api::ReplayFlight(flight, live, api::ReplayOptions{});
  ASSERT_TRUE(std::filesystem::exists(spill));
  EXPECT_GT(std::filesystem::file_size(spill), (flight.imu.samples.size() - 600) * 56);
  std::filesystem::resize_file(spill, 1000);
  EXPECT_THAT([&] { live.Finish(); }, ::testing::ThrowsMessage<std::runtime_error>(::testing::HasSubstr(
                                          "cannot read the IMU spill file " + spill)));
  EXPECT_FALSE(std::filesystem::exists(spill));
  EXPECT_FALSE(live.Status().running);
}

// Provisional passes with an IMU window shorter than the flight: each pass
// fuses a window of samples (from a kept forward state), not the flight;
// the priors it matched with equal, bit for bit, the full fusion's over the
// same samples for the frames in its window, and stay within 5 mm / 0.05
// deg of them before it (measured 0.23 mm, 0.014 deg); the stream's result
// still matches the batch's.
TEST(ApiStreamProvisional, PassesFuseAWindowOfSamples) {
  testing::SmallFlightSpec spec;
  spec.seed = 5;
  spec.frames = 40;
  spec.strips = 2;
  spec.width = 640;
  spec.height = 360;
  spec.radar_points_per_scan = 100;
  const std::string root = testing::WriteSmallFlight(testing::SmallFlight(spec), "api_stream_pass_imu_window");
  const std::string flight_dir = root + "/flight";
  const Flight flight = ReadFlight(flight_dir);
  Options options;
  options.seed = 3;
  StreamConfig config = StreamConfigFromFlight(flight_dir);
  config.output_dir = root + "/stream";
  config.preview_every_frames = 0;
  config.provisional_every_frames = 6;
  config.provisional_settle_frames = 3;
  config.resident_imu_seconds = 20;  // the passes fuse from >= 10 s before their last sample
  const Result r = StreamFlight(options, flight, config, static_cast<int>(flight.cam.frames.size()));
  ASSERT_EQ(r.provisional_passes.size(), 6u);
  EXPECT_EQ(r.num_registered, 40u);
  EXPECT_GT(r.stream_imu_samples_spilled, 0u);
  // Until the first turn settles the attitude the passes fuse from the start
  // (windowed_fusion.h), then a window: the last passes fuse under 60 %.
  for (const Result::ProvisionalPass& p : r.provisional_passes) std::printf("pass at %d frames fused %zu IMU samples\n", p.frames, p.imu_samples_fused);
  EXPECT_LE(r.stream_imu_samples_pass_max, flight.imu.samples.size());
  EXPECT_LT(r.provisional_passes.back().imu_samples_fused * 10, flight.imu.samples.size() * 6);
  double in_window_m = 0, before_m = 0, before_deg = 0;
  size_t before_frames = 0;
  for (const Result::ProvisionalPass& p : r.provisional_passes) {
    SCOPED_TRACE("pass at " + std::to_string(p.frames) + " frames");
    // The pass's input: the frames so far and the samples up to 0.5 s after the last.
    Flight crop = flight;
    const int64_t t_end = flight.cam.frames[p.frames - 1].t_ns + 500'000'000;
    crop.cam.frames.resize(p.frames);
    crop.imu.samples.erase(std::upper_bound(crop.imu.samples.begin(), crop.imu.samples.end(), t_end,
                                            [](int64_t t, const ImuSample& s) { return t < s.t_ns; }),
                           crop.imu.samples.end());
    crop.gnss.samples.erase(std::upper_bound(crop.gnss.samples.begin(), crop.gnss.samples.end(), t_end,
                                             [](int64_t t, const GnssSample& s) { return t < s.t_ns; }),
                            crop.gnss.samples.end());
    const LocalFrame frame(crop.Origin());
    const fusion::FusedTrajectory full = fusion::FuseFlight(crop, frame, fusion::FusionOptions(), nullptr);
    const std::vector<fusion::PoseWithCovariance> cams = fusion::CameraPriors(crop, full);
    ASSERT_EQ(p.prior_world_from_cam.size(), cams.size());
    EXPECT_LE(p.imu_samples_fused, crop.imu.samples.size());
    const int64_t window_start = t_end - 10'000'000'000LL;
    for (size_t i = 0; i < cams.size(); ++i) {
      const Rigid3d got = api::RigidFromTransform(p.prior_world_from_cam[i], "pass");
      const double dm = (got.translation - cams[i].world_from_x.translation).norm();
      if (crop.cam.frames[i].t_ns >= window_start) {
        in_window_m = std::max(in_window_m, dm);
      } else {
        ++before_frames;
        before_m = std::max(before_m, dm);
        before_deg = std::max(before_deg, got.rotation.angularDistance(cams[i].world_from_x.rotation) * 180 / M_PI);
      }
    }
  }
  std::printf("pass priors vs the full fusion: in the window %.2g m; before it (%zu frame-passes) %.2f mm, %.3f deg; "
              "at most %zu of %zu IMU samples fused by a pass\n",
              in_window_m, before_frames, 1e3 * before_m, before_deg, r.stream_imu_samples_pass_max,
              flight.imu.samples.size());
  EXPECT_LT(in_window_m, 1e-9);  // (Transform round trip: the same to rounding)
  EXPECT_GT(before_frames, 20u);
  EXPECT_LT(before_m, 0.005);
  EXPECT_LT(before_deg, 0.05);

  Pipeline batch(options);
  const Result b = batch.Run(flight_dir, root + "/batch");
  EXPECT_EQ(ReadTextFile(root + "/stream/prior_trajectory.txt"), ReadTextFile(root + "/batch/prior_trajectory.txt"));
  const ortho::TumTrajectory bt = ortho::ReadTumTrajectory(b.trajectory_path);
  const ortho::TumTrajectory st = ortho::ReadTumTrajectory(r.trajectory_path);
  ASSERT_EQ(bt.poses.size(), st.poses.size());
  double worst = 0;
  for (size_t i = 0; i < bt.poses.size(); ++i) {
    worst = std::max(worst, (bt.poses[i].world_from_x.translation - st.poses[i].world_from_x.translation).norm());
  }
  EXPECT_LT(worst, 0.01);
}

// On a longer strip, each provisional pass's terrain reads the scans since
// the last pass and ~80 m of path before them, not every scan so far: the
// pass cost stays flat as the flight grows. The stream's result still
// matches the batch's.
TEST(ApiStreamProvisional, PassesGridAWindowOfScans) {
  testing::SmallFlightSpec spec;
  spec.seed = 5;
  spec.frames = 40;
  spec.width = 640;  // ORB's defaults find too few keypoints in 320x180 frames
  spec.height = 360;
  spec.radar_points_per_scan = 100;
  const std::string root = testing::WriteSmallFlight(testing::SmallFlight(spec), "api_stream_pass_window");
  const std::string flight_dir = root + "/flight";
  const Flight flight = ReadFlight(flight_dir);
  Options options;
  options.seed = 3;
  StreamConfig config = StreamConfigFromFlight(flight_dir);
  config.output_dir = root + "/stream";
  config.preview_every_frames = 0;
  config.provisional_every_frames = 6;
  config.provisional_settle_frames = 3;
  config.resident_radar_scans = 32;
  const Result r = StreamFlight(options, flight, config, static_cast<int>(flight.cam.frames.size()));
  ASSERT_EQ(r.provisional_passes.size(), 6u);  // 6 ... 36 (the pass at 36 has 4 frames after it)
  EXPECT_EQ(r.num_registered, 40u);
  size_t gridded = 0, scans = 0;
  for (size_t k = 0; k < r.provisional_passes.size(); ++k) {
    const Result::ProvisionalPass& p = r.provisional_passes[k];
    SCOPED_TRACE("pass at " + std::to_string(p.frames) + " frames");
    EXPECT_GT(p.radar_scans_gridded, 0u);
    if (k == 0) {
      EXPECT_EQ(p.radar_scans_gridded, p.radar_scans);
      continue;
    }
    const size_t fresh = p.radar_scans - r.provisional_passes[k - 1].radar_scans;
    EXPECT_GT(fresh, 0u);
    // The new scans with an overlap of at most max(64, 2 x new) scans, and
    // the scans gridded again because the fusion moved them, each run with
    // its overlap.
    EXPECT_LE(p.radar_scans_gridded, fresh + std::max<size_t>(64, 2 * fresh) + 3 * p.radar_scans_regridded + 64);
    gridded += p.radar_scans_gridded;
    scans += p.radar_scans;
  }
  // Flat: the last pass reads no more scans than the third did, while the
  // scans so far doubled; under half of them.
  const Result::ProvisionalPass &third = r.provisional_passes[2], &last = r.provisional_passes.back();
  EXPECT_GT(last.radar_scans, 2 * third.radar_scans - 100);
  EXPECT_LE(last.radar_scans_gridded, third.radar_scans_gridded + third.radar_scans_gridded / 10);
  EXPECT_LT(2 * last.radar_scans_gridded, last.radar_scans);
  EXPECT_GT(r.stream_radar_scans_spilled, 0u);
  std::printf("passes after the first gridded %zu scans where all scans each time would be %zu\n", gridded, scans);

  Pipeline batch(options);
  const Result b = batch.Run(flight_dir, root + "/batch");
  EXPECT_EQ(ReadTextFile(r.dtm_path), ReadTextFile(b.dtm_path));  // Finish's terrain: all the returns
  const ortho::TumTrajectory bt = ortho::ReadTumTrajectory(b.trajectory_path);
  const ortho::TumTrajectory st = ortho::ReadTumTrajectory(r.trajectory_path);
  ASSERT_EQ(bt.poses.size(), st.poses.size());
  ASSERT_EQ(bt.poses.size(), 40u);
  double worst = 0;
  for (size_t i = 0; i < bt.poses.size(); ++i) {
    worst = std::max(worst, (bt.poses[i].world_from_x.translation - st.poses[i].world_from_x.translation).norm());
  }
  EXPECT_LT(worst, 0.01);  // m: the passes' matches (kept-grid terrain) vs the batch's
}

// The bounded Finish (StreamConfig::hold_fixed_recent_frames) on a 3-strip
// flight: the passes and Finish() hold the frames tied across strips and no
// longer paired with the latest 12 at their last pass's poses (bit for bit),
// Finish() reuses the tiles only those touch, and the result stays as
// accurate as the batch's against the truth (it is not the batch's: the held
// frames miss what the later frames would have corrected).
TEST(ApiStreamBounded, HeldFramesKeepThePassPosesAndTheirTilesAreReused) {
  testing::SmallFlightSpec spec;
  spec.seed = 5;
  spec.frames = 60;
  spec.strips = 3;
  spec.width = 640;
  spec.height = 360;
  spec.radar_points_per_scan = 100;
  const sim::SimulatedFlight sim = testing::SmallFlight(spec);
  const std::string root = testing::WriteSmallFlight(sim, "api_stream_bounded");
  const std::string flight_dir = root + "/flight";
  const Flight flight = ReadFlight(flight_dir);
  Options options;
  options.seed = 3;
  options.gsd_m = 0.12;  // fixed: the tile cache's grid (see DeterministicCheckpointsAndTileCache)
  StreamConfig config = StreamConfigFromFlight(flight_dir);
  config.output_dir = root + "/stream";
  config.preview_every_frames = 0;
  config.provisional_every_frames = 6;
  config.provisional_settle_frames = 3;
  config.provisional_sfm = true;
  config.ortho_tile_cache = true;
  config.hold_fixed_recent_frames = 12;
  // The illumination solve is global: on this short flight the last strip
  // moves the first strip's gains by 2-5 % (at the default 0.5 % no tile
  // would be reused; on the 300-frame flight of docs/api.md none moved).
  config.tile_gain_tolerance = 0.05;
  {
    StreamConfig bad = config;
    bad.hold_fixed_recent_frames = -1;
    EXPECT_THAT(bad.Check(), ::testing::HasSubstr("hold_fixed_recent_frames must be >= 0"));
    bad.hold_fixed_recent_frames = 12;
    bad.provisional_sfm = false;
    EXPECT_THAT(bad.Check(), ::testing::HasSubstr("hold_fixed_recent_frames needs provisional passes with SfM"));
    EXPECT_EQ(config.Check(), "");
    EXPECT_EQ(StreamConfig().hold_fixed_recent_frames, 0);  // off: the batch result
  }
  const Result r = StreamFlight(options, flight, config, static_cast<int>(flight.cam.frames.size()));
  ASSERT_EQ(r.num_registered, 60u);
  ASSERT_GE(r.provisional_passes.size(), 8u);
  const Result::ProvisionalPass& last = r.provisional_passes.back();
  EXPECT_GT(last.held_fixed, 0);
  // Finish(): the first strip and part of the second held, the last strip free.
  EXPECT_GE(r.frames_held_fixed, 20);
  EXPECT_LE(r.frames_held_fixed, 40);
  EXPECT_LE(r.frames_held_fixed, r.frames_warm_started);
  EXPECT_GT(r.tiles_reused, 0u);
  EXPECT_GT(4 * r.tiles_reused, r.tiles_rendered);  // over a fifth of the tiles
  // A frame held at Finish() is where the last used pass put it (to the
  // trajectory file's micrometres); the free ones moved.
  const ortho::TumTrajectory st = ortho::ReadTumTrajectory(r.trajectory_path);
  ASSERT_EQ(st.poses.size(), 60u);
  int at_pass_pose = 0;
  for (size_t i = 0; i < last.world_from_cam.size(); ++i) {
    const double* m = last.world_from_cam[i].m;  // 4x4 row-major
    const Eigen::Vector3d t(m[3], m[7], m[11]);
    if ((t - st.poses[i].world_from_x.translation).cwiseAbs().maxCoeff() <= 1e-6) ++at_pass_pose;
  }
  EXPECT_GE(at_pass_pose, r.frames_held_fixed);
  EXPECT_LT(at_pass_pose, static_cast<int>(last.world_from_cam.size()));

  Pipeline batch(options);
  const Result b = batch.Run(flight_dir, root + "/batch");
  ASSERT_EQ(b.num_registered, 60u);
  EXPECT_EQ(b.frames_held_fixed, 0);
  const LocalFrame frame(sim.flight.Origin());
  const ortho::AteResult as = ortho::EvaluateTrajectory(st, sim.truth, frame);
  const ortho::AteResult ab = ortho::EvaluateTrajectory(ortho::ReadTumTrajectory(b.trajectory_path), sim.truth, frame);
  ASSERT_EQ(as.matched, 60u);
  EXPECT_LE(as.rms_m, 0.03);
  EXPECT_LE(as.rms_m, ab.rms_m + 0.005);
  EXPECT_LE(as.rms_rotation_deg, ab.rms_rotation_deg + 0.01);
  // The orthos against the truth texture (their grids differ: the kept
  // grid's DTM has another extent than the batch's).
  struct Quality {
    ortho::GeolocationResult g;
    ortho::CoverageResult c;
  };
  auto quality = [&](const std::string& tif) {
    const ortho::OrthoImage img = ortho::OrthoFromGeoTiff(io::ReadGeoTiff(tif), tif);
    const ortho::MapProjection proj(frame, img.geo.epsg);
    return Quality{ortho::EvaluateGeolocation(img, proj, *sim.scene, {}),
                   ortho::EvaluateCoverage(img, proj, *sim.scene, sim.flight.cam.model, sim.truth.world_from_cam, 4)};
  };
  const Quality qs = quality(r.ortho_path), qb = quality(b.ortho_path);
  const std::vector<uint8_t> os_pixels = io::ReadGeoTiff(r.ortho_path).uint8_pixels;
  ASSERT_FALSE(os_pixels.empty());
  EXPECT_GE(qs.g.patches_used, 100u);
  EXPECT_LE(qs.g.rms_px, qb.g.rms_px + 0.3);
  EXPECT_GE(qs.c.fraction, qb.c.fraction - 0.01);
  std::printf(
      "bounded Finish: %d of %d warm-started frames held, tiles %zu reused / %zu rendered, Finish() %.2f s; "
      "ATE %.4f m / %.4f deg (batch %.4f m / %.4f deg); ortho geolocation %.3f GSD (batch %.3f), coverage "
      "%.4f (batch %.4f)\n",
      r.frames_held_fixed, r.frames_warm_started, r.tiles_reused, r.tiles_rendered, r.finish_wall_s, as.rms_m,
      as.rms_rotation_deg, ab.rms_m, ab.rms_rotation_deg, qs.g.rms_px, qb.g.rms_px, qs.c.fraction, qb.c.fraction);

  // The same stream pushed as fast as possible (the extractor and the
  // passes lag behind, Finish() waits for the due ones): the same bytes.
  // What is held depends on the pushed data only.
  config.output_dir = root + "/stream_fast";
  const Result f = StreamFlight(options, flight, config);
  EXPECT_EQ(f.frames_held_fixed, r.frames_held_fixed);
  EXPECT_EQ(f.tiles_reused, r.tiles_reused);
  EXPECT_EQ(ReadTextFile(f.trajectory_path), ReadTextFile(r.trajectory_path));
  EXPECT_TRUE(io::ReadGeoTiff(f.ortho_path).uint8_pixels == os_pixels);
}

// Too few frames registered with the first descriptor: the batch redoes
// extraction, matching and SfM with the fallback descriptor
// (PipelineOptions::feature_fallback_below_registered, SIFT 4000); Finish()
// does the same from the stream's frames, although its features were
// extracted during the stream and the passes matched pairs with them. Before
// session 8 a stream skipped the fallback (its features were precomputed)
// and kept the failed model. Here the first attempt is made to fail: ORB
// capped at 8 keypoints per frame, no pair verifies.
TEST(ApiStreamVsBatch, FinishFallsBackToTheSecondDescriptorAsTheBatchDoes) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_fallback");
  const Flight flight = ReadFlight(flight_dir);
  Options options;
  options.seed = 3;
  options.max_features = 8;
  Pipeline batch(options);
  const Result b = batch.Run(flight_dir, dir + "/batch");
  StreamConfig config = StreamConfigFromFlight(flight_dir);
  config.output_dir = dir + "/stream";
  config.preview_every_frames = 0;
  config.provisional_every_frames = 6;
  config.provisional_settle_frames = 3;
  const Result r = StreamFlight(options, flight, config, static_cast<int>(flight.cam.frames.size()));
  EXPECT_EQ(b.num_registered, 24u);
  EXPECT_EQ(r.num_registered, b.num_registered);
  const std::string kept = "orb 8 registered ";
  const std::string redone = "extraction, matching and SfM redone with sift 4000: kept (24 / 24)";
  for (const Result* res : {&b, &r}) {
    EXPECT_THAT(res->warnings, ::testing::Contains(::testing::AllOf(::testing::HasSubstr(kept), ::testing::HasSubstr(redone))));
  }
  EXPECT_EQ(r.frames_extracted_live, 24);  // the ORB features it extracted during the stream
  const ortho::TumTrajectory bt = ortho::ReadTumTrajectory(b.trajectory_path);
  const ortho::TumTrajectory st = ortho::ReadTumTrajectory(r.trajectory_path);
  ASSERT_EQ(bt.poses.size(), st.poses.size());
  double worst = 0;
  for (size_t i = 0; i < bt.poses.size(); ++i) {
    worst = std::max(worst, (bt.poses[i].world_from_x.translation - st.poses[i].world_from_x.translation).norm());
  }
  EXPECT_LT(worst, 0.01);  // m
  std::printf("ORB 8 -> SIFT 4000: batch %zu / 24, stream %zu / 24 registered; cameras within %.4f m\n",
              b.num_registered, r.num_registered, worst);
}

}  // namespace
}  // namespace orthofuse
