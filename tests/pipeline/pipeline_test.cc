// pipeline::Run end to end on a small rendered RTK road flight (the bundled
// sample's parameters: 24 frames of 640x360 in two strips, a 4 s RTK float
// stretch and a 2 s GNSS dropout), checked against the simulator's truth.
#include "orthofuse/pipeline/pipeline.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/evaluate.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/tum.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

sim::SimOptions SampleOptions() {
  sim::SimOptions o;  // scripts/make_sample.sh
  o.scene = sim::SceneKind::kRoad;
  o.seed = 7;
  o.num_frames = 24;
  o.frames_per_strip = 12;
  o.width = 640;
  o.height = 360;
  o.radar_points_per_scan = 60;
  o.rtk_float_s = 4;
  o.gnss_dropout_s = 2;
  o.jpeg_quality = 88;
  return o;
}

// The flight, rendered once per process, and one run of the pipeline on it
// (ctest runs every test in its own process: few tests use it, each checks
// many things).
struct Fixture {
  std::string dir;  // dir/flight, dir/truth, dir/out
  sim::SimulatedFlight sim;
  pipeline::PipelineReport report;
  std::vector<pipeline::Progress> progress;
  std::string out() const { return dir + "/out"; }
};

pipeline::PipelineOptions TestOptions() {
  pipeline::PipelineOptions o;
  o.threads = 2;
  return o;
}

Fixture* RenderedFlight() {
  static Fixture* f = [] {
    auto* x = new Fixture;
    x->dir = testing::MakeTempDir("pipeline");
    x->sim = sim::Simulate(SampleOptions());
    sim::WriteSimulation(x->sim, x->dir);
    return x;
  }();
  return f;
}

const Fixture& GetFixture() {
  static const Fixture* f = [] {
    Fixture* x = RenderedFlight();
    pipeline::PipelineOptions o = TestOptions();
    o.progress = [x](const pipeline::Progress& p) { x->progress.push_back(p); };
    x->report = pipeline::Run(x->dir + "/flight", x->out(), o);
    return x;
  }();
  return *f;
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool HasStagingLeft(const std::string& dir) {
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().filename().string().rfind(".orthofuse-run", 0) == 0) return true;
  }
  return false;
}

TEST(Pipeline, RunWritesEveryOutputAndTheyParse) {
  const Fixture& f = GetFixture();
  const pipeline::PipelineReport& r = f.report;
  EXPECT_EQ(r.kind, "flight");
  EXPECT_EQ(r.num_frames, 24u);
  EXPECT_EQ(r.num_registered, 24u);  // every frame, also the 2 s GNSS dropout
  EXPECT_GT(r.num_points3D, 1000u);
  EXPECT_GT(r.num_verified_pairs, 60u);
  EXPECT_LT(r.reprojection_rmse_px, 1.0);
  EXPECT_EQ(r.terrain_source, "radar");
  EXPECT_FALSE(HasStagingLeft(f.out()));

  const io::GeoTiffRaster ortho = io::ReadGeoTiff(f.out() + "/ortho.tif");
  EXPECT_EQ(ortho.bands, 4);
  EXPECT_EQ(ortho.geo.epsg, 32632);
  EXPECT_EQ(ortho.width, r.ortho_width);
  EXPECT_EQ(ortho.height, r.ortho_height);
  const io::GeoTiffRaster dtm = io::ReadGeoTiff(f.out() + "/dtm.tif");
  EXPECT_EQ(dtm.bands, 1);
  EXPECT_EQ(dtm.geo.epsg, 32632);

  const ortho::TumTrajectory traj = ortho::ReadTumTrajectory(f.out() + "/trajectory.txt");
  const ortho::TumTrajectory prior = ortho::ReadTumTrajectory(f.out() + "/prior_trajectory.txt");
  EXPECT_EQ(traj.poses.size(), 24u);
  EXPECT_EQ(prior.poses.size(), 24u);
  ASSERT_TRUE(traj.origin.has_value());
  EXPECT_NEAR(traj.origin->lat_deg, 45.05, 1e-9);
  EXPECT_TRUE(fs::exists(f.out() + "/prior_sigmas.csv"));

  // COLMAP text: 24 registered images (2 lines each), the points.
  size_t image_lines = 0, point_lines = 0;
  for (const auto& [file, count] : {std::pair<const char*, size_t*>{"images.txt", &image_lines},
                                    std::pair<const char*, size_t*>{"points3D.txt", &point_lines}}) {
    std::istringstream in(Slurp(f.out() + "/sparse/" + file));
    for (std::string line; std::getline(in, line);) *count += !line.empty() && line[0] != '#';
  }
  EXPECT_EQ(image_lines, 2u * 24u);
  EXPECT_EQ(point_lines, r.num_points3D);
  EXPECT_THAT(Slurp(f.out() + "/sparse/cameras.txt"), HasSubstr("OPENCV 640 360"));
  EXPECT_THAT(Slurp(f.out() + "/points.ply"),
              HasSubstr("element vertex " + std::to_string(r.num_points3D) + "\n"));

  // report.json: the fields, and what the report says was written.
  const std::string json = Slurp(f.out() + "/report.json");
  for (const char* key :
       {"\"stages\"", "\"total_wall_s\"", "\"total_cpu_s\"", "\"registered_frames\": 24,", "\"points3D\"",
        "\"reprojection_rmse_px\"", "\"gnss_residual_rms_m\"", "\"ortho\": {\"epsg\": 32632", "\"warnings\"",
        "\"outputs\"", "\"terrain_source\": \"radar\""}) {
    EXPECT_THAT(json, HasSubstr(key));
  }
  EXPECT_THAT(json, HasSubstr("GNSS gap"));  // the dropout is reported as a warning
  EXPECT_THAT(json,
              HasSubstr("\"terrain_fusion\": {\"points_kept\": " + std::to_string(r.terrain_points_kept)));
  EXPECT_GT(r.terrain_points_kept, 0.9 * r.num_points3D);
  // The SfM points lie closer to the fused DTM than to the radar one.
  EXPECT_LT(r.terrain_residual_after_m, r.terrain_residual_before_m);
  EXPECT_GT(r.gnss_used, 300);
  EXPECT_EQ(r.outputs.size(), 9u);  // + report.html
  for (const std::string& o : r.outputs) EXPECT_TRUE(fs::exists(f.out() + "/" + o)) << o;
  EXPECT_EQ(r.stages.size(), 9u);
  double wall = 0;
  for (const pipeline::StageReport& s : r.stages) {
    EXPECT_GE(s.wall_s, 0) << s.name;
    EXPECT_GE(s.cpu_s, 0) << s.name;
    wall += s.wall_s;
  }
  // The total is the run's clock: the stages plus the little between them.
  EXPECT_GE(r.total_wall_s, wall - 1e-6);
  EXPECT_LT(r.total_wall_s, 1.2 * wall + 0.5);
  double cpu = 0;
  for (const pipeline::StageReport& s : r.stages) cpu += s.cpu_s;
  EXPECT_GE(r.total_cpu_s, cpu - 1e-6);
  EXPECT_GT(r.total_cpu_s, 0.0);

  // Progress: every stage in order, one line each, on one clock.
  const std::vector<std::string> names = {"read", "fuse", "terrain", "extract", "match",
                                          "sfm",  "dtm",  "ortho",   "report"};
  std::vector<std::string> ended;
  double last_elapsed = 0;
  for (const pipeline::Progress& p : f.progress) {
    EXPECT_EQ(p.num_stages, 9);
    ASSERT_GE(p.stage_index, 0);
    ASSERT_LT(p.stage_index, 9);
    EXPECT_EQ(p.stage, names[p.stage_index]);
    EXPECT_GE(p.elapsed_s, last_elapsed - 1e-9);
    last_elapsed = p.elapsed_s;
    if (p.fraction == 1.0) ended.push_back(p.stage);
    EXPECT_EQ(p.message.find('\n'), std::string::npos) << p.message;
  }
  EXPECT_EQ(ended, names);
}

TEST(Pipeline, AccuracyAndSeamsAgainstTheTruth) {
  const Fixture& f = GetFixture();
  const LocalFrame frame(f.sim.flight.Origin());
  // Trajectory (no alignment: georeferencing is measured). The fused RTK
  // priors are ~1.5 cm / 0.09 deg here; SfM refines the attitude from the
  // images and keeps the position at the few-centimetre level (the RTK
  // float stretch pulls it by up to ~8 cm).
  const ortho::AteResult sfm =
      ortho::EvaluateTrajectory(ortho::ReadTumTrajectory(f.out() + "/trajectory.txt"), f.sim.truth, frame);
  const ortho::AteResult prior = ortho::EvaluateTrajectory(
      ortho::ReadTumTrajectory(f.out() + "/prior_trajectory.txt"), f.sim.truth, frame);
  EXPECT_EQ(sfm.matched, 24u);
  EXPECT_LT(sfm.rms_m, 0.06);
  EXPECT_LT(sfm.rms_vertical_m, 0.03);
  EXPECT_LT(sfm.rms_rotation_deg, prior.rms_rotation_deg);
  EXPECT_LT(sfm.rms_rotation_deg, 0.08);

  // Ortho at native GSD (~10.7 cm at 640x360): the targets.
  const std::string tif = f.out() + "/ortho.tif";
  const ortho::OrthoImage img = ortho::OrthoFromGeoTiff(io::ReadGeoTiff(tif), tif);
  const ortho::MapProjection proj(frame, img.geo.epsg);
  const ortho::GeolocationResult g = ortho::EvaluateGeolocation(img, proj, *f.sim.scene, {});
  EXPECT_GE(g.patches_used, 100u);
  EXPECT_LE(g.rms_px, 1.5 * 0.5);  // target 1.5 GSD; this flight does 0.37
  const ortho::CoverageResult c =
      ortho::EvaluateCoverage(img, proj, *f.sim.scene, f.sim.flight.cam.model, f.sim.truth.world_from_cam, 4);
  EXPECT_GE(c.fraction, 0.97);

  // The DTM under the ortho (radar fused with the SfM points).
  const ortho::DtmErrorResult d =
      ortho::EvaluateDtm(io::ReadGeoTiff(f.out() + "/dtm.tif"), proj, *f.sim.scene);
  EXPECT_GT(d.cells, 10000u);
  EXPECT_LT(d.rms_m, 0.2);
  EXPECT_LT(std::abs(d.mean_m), 0.1);

  // Seams: the run's own outputs (refined poses, fused DTM) through the
  // ortho stage again, keeping the source map that the seam measure needs.
  std::vector<int64_t> t_ns;
  for (const CameraFrame& cf : f.sim.flight.cam.frames) t_ns.push_back(cf.t_ns);
  const std::vector<Rigid3d> poses =
      ortho::PosesAtTimes(ortho::ReadTumTrajectory(f.out() + "/trajectory.txt"), t_ns);
  const terrain::Terrain dtm = ortho::TerrainFromDtmGeoTiff(f.out() + "/dtm.tif", frame);
  Flight flight = f.sim.flight;
  flight.cam.data_dir = f.dir + "/flight/cam0/data";
  ortho::OrthoOptions opt;
  opt.keep_source_map = true;
  opt.threads = 2;
  const ortho::OrthoImage seams_img =
      ortho::ComputeOrthophoto(ortho::FramesFromFlight(flight.cam), flight.cam.model, poses, dtm, frame, opt);
  const ortho::MapProjection proj_utm(frame, 0);
  const std::vector<float> truth =
      ortho::RenderTruthGrey(seams_img, proj_utm, *f.sim.scene, 0, 0, seams_img.width, seams_img.height);
  const ortho::SeamResult s = ortho::EvaluateSeams(seams_img, truth, {});
  EXPECT_GE(s.seams.size(), 15u);
  // The simulator's exposure differs by ~8 % between frames; with hard
  // seams and no normalisation the step is > 3 % (orthophoto_test).
  EXPECT_LT(s.rms_step, 0.015);
  EXPECT_LT(s.max_abs_step, 0.04);
}

TEST(Pipeline, ARerunReplacesOutputsAndAFailedRunKeepsThePreviousOnes) {
  const Fixture& f = GetFixture();
  const std::string out = testing::MakeTempDir("pipeline_rerun");
  fs::copy(f.out(), out, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
  std::ofstream(out + "/unrelated.txt") << "keep me\n";
  // What a killed run leaves (pid 2^22 + 1 is above Linux's pid_max of 2^22).
  fs::create_directories(out + "/.orthofuse-run.4194305.tmp/sparse");
  const std::string ortho_before = Slurp(out + "/ortho.tif");
  const std::string json_before = Slurp(out + "/report.json");
  const std::string traj_before = Slurp(out + "/trajectory.txt");

  // Fails in the ortho stage, after the DTM and the model are staged.
  pipeline::PipelineOptions bad = TestOptions();
  bad.ortho.max_output_pixels = 1000;
  EXPECT_ANY_THROW(pipeline::Run(f.dir + "/flight", out, bad));
  EXPECT_EQ(Slurp(out + "/ortho.tif"), ortho_before);
  EXPECT_EQ(Slurp(out + "/report.json"), json_before);
  EXPECT_EQ(Slurp(out + "/trajectory.txt"), traj_before);
  EXPECT_FALSE(HasStagingLeft(out));

  // A good run without the ortho: everything replaced, the stale ortho.tif
  // removed (it would not match the new run), other files left alone. Same
  // input and seed, on 1 thread instead of 2: the same trajectory to the byte.
  pipeline::PipelineOptions no_ortho = TestOptions();
  no_ortho.write_ortho = false;
  no_ortho.threads = 1;
  const pipeline::PipelineReport r = pipeline::Run(f.dir + "/flight", out, no_ortho);
  EXPECT_FALSE(fs::exists(out + "/ortho.tif"));
  EXPECT_TRUE(fs::exists(out + "/unrelated.txt"));
  EXPECT_EQ(r.outputs.size(), 8u);
  EXPECT_EQ(Slurp(out + "/trajectory.txt"), traj_before);
  EXPECT_NE(Slurp(out + "/report.json"), json_before);
  EXPECT_THAT(Slurp(out + "/report.json"), HasSubstr("\"width\": 0"));
  EXPECT_TRUE(fs::exists(out + "/sparse/points3D.txt"));
  EXPECT_FALSE(HasStagingLeft(out));
}

// Same input and seed on 2 threads, twice: every output but the two report
// files (they hold timings) is the same to the byte (Ceres runs on one thread
// by default, CeresSolverOptions::deterministic; its multi-threaded sums
// differ in the last bits between runs).
TEST(Pipeline, TwoRunsOnTwoThreadsGiveTheSameBits) {
  const Fixture* f = RenderedFlight();
  pipeline::PipelineOptions o = TestOptions();
  o.write_html_report = false;
  const std::string dir = testing::MakeTempDir("pipeline_bits");
  pipeline::Run(f->dir + "/flight", dir + "/a", o);
  pipeline::Run(f->dir + "/flight", dir + "/b", o);
  int compared = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir + "/a")) {
    if (!e.is_regular_file() || e.path().filename() == "report.json") continue;
    const std::string rel = fs::relative(e.path(), dir + "/a").string();
    EXPECT_EQ(Slurp(e.path().string()), Slurp(dir + "/b/" + rel)) << rel;
    ++compared;
  }
  EXPECT_GE(compared, 9);  // ortho, dtm, 2 trajectories, sigmas, points.ply, sparse/ x3
}

// The ortho's frames decoded ahead during the SfM (two threads: the
// prefetch runs on the idle core) or by the ortho itself (one thread: no
// prefetch thread): the same bytes in every output.
TEST(Pipeline, FramesPrefetchedDuringTheSfmGiveTheSameBitsAsNoPrefetch) {
  const Fixture* f = RenderedFlight();
  pipeline::PipelineOptions o = TestOptions();
  o.write_html_report = false;
  const std::string dir = testing::MakeTempDir("pipeline_prefetch");
  auto ortho_summary = [](const pipeline::PipelineReport& r) {
    for (const pipeline::StageReport& s : r.stages) {
      if (s.name == "ortho") return s.summary;
    }
    return std::string();
  };
  o.threads = 2;
  const std::string two = ortho_summary(pipeline::Run(f->dir + "/flight", dir + "/two", o));
  o.threads = 1;
  const std::string one = ortho_summary(pipeline::Run(f->dir + "/flight", dir + "/one", o));
  EXPECT_THAT(two, HasSubstr("prefetched "));
  EXPECT_THAT(two, HasSubstr(" of 24 reduced decodes"));  // every frame's reduced load went through it
  EXPECT_THAT(one, Not(HasSubstr("prefetched")));
  int compared = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir + "/two")) {
    if (!e.is_regular_file() || e.path().filename() == "report.json") continue;
    const std::string rel = fs::relative(e.path(), dir + "/two").string();
    EXPECT_EQ(Slurp(e.path().string()), Slurp(dir + "/one/" + rel)) << rel;
    ++compared;
  }
  EXPECT_GE(compared, 9);
}

// Too few frames registered with the first descriptor: extraction, matching
// and SfM are redone once with the fallback descriptor and its model is kept.
// Here the first attempt is made to fail (SIFT capped at 8 keypoints per
// frame: no pair verifies) and the fallback is ORB 2000 (every frame
// registers), so the test does not depend on which descriptor is stronger.
TEST(Pipeline, FeatureFallbackRedoesTheSfmWhenTooFewFramesRegister) {
  const Fixture* f = RenderedFlight();
  pipeline::PipelineOptions o = TestOptions();
  o.write_ortho = false;
  o.write_html_report = false;
  o.features.kind = feature::FeatureKind::kSift;
  o.features.max_features = 8;
  o.fallback_features = feature::ExtractorOptions();  // ORB 2000
  auto extract_stages = [](const pipeline::PipelineReport& r) {
    int n = 0;
    for (const pipeline::StageReport& s : r.stages) n += s.name == "extract";
    return n;
  };

  o.feature_fallback_below_registered = 0;  // off
  const std::string dir = testing::MakeTempDir("pipeline_fallback");
  const pipeline::PipelineReport off = pipeline::Run(f->dir + "/flight", dir + "/off", o);
  ASSERT_EQ(off.num_frames, 24u);
  EXPECT_LT(off.num_registered, 23u);
  EXPECT_EQ(extract_stages(off), 1);

  o.feature_fallback_below_registered = 0.95;
  const pipeline::PipelineReport on = pipeline::Run(f->dir + "/flight", dir + "/on", o);
  EXPECT_EQ(on.num_registered, 24u);
  EXPECT_LT(on.reprojection_rmse_px, 1.0);
  EXPECT_EQ(extract_stages(on), 2);
  EXPECT_GT(on.num_features, 24u * 8u);  // the kept model's features, not the first attempt's
  const std::string kept = "sift 8 registered " + std::to_string(off.num_registered) +
                           " / 24 frames; extraction, matching and SfM redone with orb 2000: kept (24 / 24)";
  EXPECT_THAT(on.warnings, ::testing::Contains(HasSubstr(kept)));
  EXPECT_THAT(Slurp(dir + "/on/report.json"), HasSubstr("redone with orb 2000: kept"));

  o.feature_fallback_below_registered = 1.5;
  EXPECT_THAT(o.Validate(), HasSubstr("feature_fallback_below_registered"));
}

// Without radar0 the terrain is a plane under the GNSS heights; the SfM
// points then give the ortho its terrain level.
TEST(Pipeline, WithoutRadarAPlaneAndTheSfmPointsCarryTheOrtho) {
  sim::SimOptions o = SampleOptions();
  o.radar = false;
  o.num_frames = 12;
  o.frames_per_strip = 12;
  o.rtk_float_s = 0;
  o.gnss_dropout_s = 0;
  o.seed = 3;
  const std::string dir = testing::MakeTempDir("pipeline_noradar");
  const sim::SimulatedFlight s = sim::Simulate(o);
  sim::WriteSimulation(s, dir);
  const pipeline::PipelineReport r = pipeline::Run(dir + "/flight", dir + "/out", TestOptions());
  EXPECT_EQ(r.terrain_source, "plane");
  EXPECT_THAT(r.warnings, ::testing::Contains(HasSubstr("no radar0")));
  EXPECT_THAT(r.ortho_terrain, HasSubstr("SfM points gridded"));
  EXPECT_EQ(r.num_registered, 12u);

  const LocalFrame frame(s.flight.Origin());
  const std::string tif = dir + "/out/ortho.tif";
  const ortho::OrthoImage img = ortho::OrthoFromGeoTiff(io::ReadGeoTiff(tif), tif);
  const ortho::MapProjection proj(frame, img.geo.epsg);
  const ortho::GeolocationResult g = ortho::EvaluateGeolocation(img, proj, *s.scene, {});
  EXPECT_GE(g.patches_used, 40u);
  // 2.4 GSD (0.24 m): the attitude error (0.25 deg ATE, SfM on ~1000
  // matches does not improve the priors' 0.28 deg here) times 50 m AGL.
  EXPECT_LE(g.rms_px, 3.0);
  const ortho::CoverageResult c =
      ortho::EvaluateCoverage(img, proj, *s.scene, s.flight.cam.model, s.truth.world_from_cam, 4);
  EXPECT_GE(c.fraction, 0.97);
  const ortho::AteResult a =
      ortho::EvaluateTrajectory(ortho::ReadTumTrajectory(dir + "/out/trajectory.txt"), s.truth, frame);
  EXPECT_LT(a.rms_m, 0.05);
  // The SfM-point DTM (wrong 2-view points 10-150 m off removed before
  // gridding; with them the RMS was 23 m): 0.34 m.
  const ortho::DtmErrorResult d = ortho::EvaluateDtm(io::ReadGeoTiff(dir + "/out/dtm.tif"), proj, *s.scene);
  EXPECT_GT(d.cells, 10000u);
  EXPECT_LT(d.rms_m, 0.5);
  EXPECT_LT(d.max_abs_m, 5.0);
}

TEST(Pipeline, BadInputNamesTheFile) {
  // A tiny flight: every case fails before extraction.
  const std::string tmp = testing::MakeTempDir("pipeline_bad");
  sim::SimOptions so = SampleOptions();
  so.num_frames = 6;
  so.frames_per_strip = 6;
  so.width = 160;
  so.height = 90;
  const sim::SimulatedFlight small = sim::Simulate(so);
  sim::WriteSimulation(small, tmp + "/good");
  const pipeline::PipelineOptions o = TestOptions();
  try {
    pipeline::Run(tmp + "/missing", tmp + "/out", o);
    ADD_FAILURE() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), tmp + "/missing");
    EXPECT_THAT(e.problem(), HasSubstr("no such folder"));
  }
  // A folder without cam0/ (photos): the photo module's job, refused while
  // no photo loader is installed, handed to it when one is.
  fs::create_directories(tmp + "/photos");
  try {
    pipeline::Run(tmp + "/photos", tmp + "/out", o);
    ADD_FAILURE() << "no exception";
  } catch (const InputError& e) {
    EXPECT_THAT(e.problem(), HasSubstr("no cam0/"));
  }
  std::string asked;
  pipeline::SetPhotoSurveyLoader(
      [&asked](const std::string& dir, const pipeline::PipelineOptions&, pipeline::PipelineReport*) {
        asked = dir;
        throw InputError(dir + "/IMG_0001.JPG", 0, "no GPS position in the EXIF");
        return pipeline::Survey();
      });
  try {
    pipeline::Run(tmp + "/photos", tmp + "/out", o);
    ADD_FAILURE() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), tmp + "/photos/IMG_0001.JPG");
  }
  EXPECT_EQ(asked, tmp + "/photos");
  pipeline::SetPhotoSurveyLoader(nullptr);
  // A corrupt IMU row.
  fs::copy(tmp + "/good/flight", tmp + "/flight", fs::copy_options::recursive);
  {
    std::string imu = Slurp(tmp + "/flight/imu0/data.csv");
    const size_t line3 = imu.find('\n', imu.find('\n', imu.find('\n') + 1) + 1);
    imu.insert(line3 + 1, "1700000001007000000,not_a_number,0,0,0,0,9.8\n");
    std::ofstream(tmp + "/flight/imu0/data.csv", std::ios::binary) << imu;
  }
  try {
    pipeline::Run(tmp + "/flight", tmp + "/out", o);
    ADD_FAILURE() << "no exception";
  } catch (const InputError& e) {
    EXPECT_THAT(e.file(), HasSubstr("imu0/data.csv"));
    EXPECT_EQ(e.line(), 4);
  }
  // A frame that is not a JPEG.
  fs::remove_all(tmp + "/flight");
  fs::copy(tmp + "/good/flight", tmp + "/flight", fs::copy_options::recursive);
  const std::string frame3 = tmp + "/flight/cam0/data/" + small.flight.cam.frames[3].filename;
  std::ofstream(frame3, std::ios::binary | std::ios::trunc) << "garbage";
  try {
    pipeline::Run(tmp + "/flight", tmp + "/out", o);
    ADD_FAILURE() << "no exception";
  } catch (const InputError& e) {
    EXPECT_THAT(e.file(), HasSubstr("/flight/cam0/data.csv"));
    EXPECT_EQ(e.line(), 5);  // header + frames 0..3
    EXPECT_THAT(e.problem(), HasSubstr(small.flight.cam.frames[3].filename + "' is unreadable"));
  }
  EXPECT_FALSE(fs::exists(tmp + "/out/report.json"));
  // Bad options.
  pipeline::PipelineOptions bad = o;
  bad.threads = -1;
  EXPECT_THAT(bad.Validate(), HasSubstr("threads"));
  EXPECT_THROW(pipeline::Run(tmp + "/good/flight", tmp + "/out", bad), OptionsError);
  bad = o;
  bad.features.max_features = 0;
  EXPECT_THAT(bad.Validate(), HasSubstr("features: "));
  bad = o;
  bad.plane_agl_m = 0;
  EXPECT_THAT(bad.Validate(), HasSubstr("plane_agl_m"));
  EXPECT_EQ(o.Validate(), "");
}

}  // namespace
}  // namespace orthofuse
