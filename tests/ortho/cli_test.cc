// `orthofuse ortho` and `orthofuse evaluate` as a user runs them.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "io/gdal_cli.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/sim/simulator.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

struct Result {
  int exit_code = 0;
  std::string output;
};

Result RunCli(const std::string& args) {
  int status = 0;
  Result r;
  r.output = testing::RunCommand(std::string(ORTHOFUSE_BIN) + " " + args, &status);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// A small simulated flight written once per process: DIR/flight, DIR/truth.
const std::string& SimulatedDir() {
  static const std::string dir = [] {
    const std::string d = testing::MakeTempDir("ortho_cli");
    sim::SimOptions o;
    o.width = 320;  // GSD ~21 cm: fast to render, enough texture for the evaluation
    o.height = 180;
    o.num_frames = 16;
    o.frames_per_strip = 8;
    o.seed = 2;
    sim::WriteSimulation(sim::Simulate(o), d);
    return d;
  }();
  return dir;
}

double JsonNumber(const std::string& json, const std::string& key) {
  const size_t at = json.find("\"" + key + "\": ");
  if (at == std::string::npos) return std::nan("");
  return std::strtod(json.c_str() + at + key.size() + 4, nullptr);
}

TEST(OrthoCli, OrthoThenEvaluateOnASimulatedFlight) {
  const std::string dir = SimulatedDir(), out = dir + "/out";
  const Result r =
      RunCli("ortho " + dir + "/flight " + out + " --trajectory " + dir + "/truth/camera_poses.txt");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("16 of 16 frames with a pose"));
  EXPECT_THAT(r.output, HasSubstr("terrain radar"));
  const io::GeoTiffRaster tif = io::ReadGeoTiff(out + "/ortho.tif");
  EXPECT_EQ(tif.bands, 4);
  EXPECT_EQ(tif.geo.epsg, 32632);
  EXPECT_GT(tif.num_overviews, 0);

  const Result e = RunCli("evaluate --truth " + dir + "/truth " + out);
  ASSERT_EQ(e.exit_code, 0) << e.output;
  std::ifstream in(out + "/evaluation.json");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string json = ss.str();
  // Truth poses over the radar DTM (decimetre heights at up to 37 deg off nadir).
  EXPECT_LT(JsonNumber(json, "rms_gsd"), 1.0) << json;
  EXPECT_GT(JsonNumber(json, "patches_used"), 20) << json;
  EXPECT_GT(JsonNumber(json, "fraction"), 0.97) << json;
}

TEST(OrthoCli, OrthoRejectsBadInputWithClearMessages) {
  const std::string dir = SimulatedDir(), out = testing::MakeTempDir("ortho_cli_out");
  Result r = RunCli("ortho " + dir + "/flight " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("no camera poses: pass --trajectory"));

  const std::string bad = out + "/bad.txt";
  std::ofstream(bad) << "# t tx ty tz qx qy qz qw\n1 0 0 50 0 0 0 1\n2 0 0 50 0 0 0\n";
  r = RunCli("ortho " + dir + "/flight " + out + " --trajectory " + bad);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_THAT(r.output, HasSubstr(bad + ":3: expected 8 fields"));

  const std::string poses = dir + "/truth/camera_poses.txt";
  r = RunCli("ortho " + dir + "/flight " + out + " --trajectory " + poses + " --epsg 4326");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("not a projected CRS"));
  r = RunCli("ortho " + dir + "/flight " + out + " --trajectory " + poses + " --plane 10 --dtm x.tif");
  EXPECT_EQ(r.exit_code, 2);
  r = RunCli("ortho " + dir + "/flight " + out + " --trajectory " + poses + " --dtm " + out + "/missing.tif");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_THAT(r.output, HasSubstr(out + "/missing.tif"));
  r = RunCli("ortho " + dir + "/flight " + out + " --trajectory " + poses + " --gsd -1");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_FALSE(std::filesystem::exists(out + "/ortho.tif"));
}

TEST(OrthoCli, OrthoOnAPlaneWithAnotherCrs) {
  const std::string dir = SimulatedDir(), out = testing::MakeTempDir("ortho_cli_plane");
  const Result r = RunCli("ortho " + dir + "/flight " + out + " --trajectory " + dir +
                          "/truth/camera_poses.txt --plane-agl 50 --epsg 32631 --gsd 0.25 --no-overviews");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const io::GeoTiffRaster tif = io::ReadGeoTiff(out + "/ortho.tif");
  EXPECT_EQ(tif.geo.epsg, 32631);
  EXPECT_DOUBLE_EQ(tif.geo.pixel_size_m, 0.25);
  EXPECT_EQ(tif.num_overviews, 0);
}

TEST(OrthoCli, EvaluateNeedsTruthAndSomethingToEvaluate) {
  const std::string dir = SimulatedDir(), out = testing::MakeTempDir("ortho_cli_empty");
  Result r = RunCli("evaluate " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("--truth DIR is required"));
  r = RunCli("evaluate --truth " + dir + "/truth " + out);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_THAT(r.output, HasSubstr("nothing to evaluate"));
  // A trajectory alone is enough: ATE of the truth itself is zero.
  std::filesystem::copy_file(dir + "/truth/camera_poses.txt", out + "/trajectory.txt");
  r = RunCli("evaluate --truth " + dir + "/truth " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(out + "/evaluation.json");
  std::stringstream ss;
  ss << in.rdbuf();
  EXPECT_EQ(JsonNumber(ss.str(), "matched"), 16);
  EXPECT_LT(JsonNumber(ss.str(), "rms_m"), 1e-5);
}

}  // namespace
}  // namespace orthofuse
