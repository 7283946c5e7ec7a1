// `orthofuse run` as a user runs it: the README demo on the bundled sample
// flight (data_samples/road24/flight), read back with the GDAL tools.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "io/gdal_cli.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

struct Result {
  int exit_code = 0;
  std::string output;  // stdout (+ stderr unless split)
};

// stderr goes to `stderr_path` when given, else merged into the output.
Result RunCli(const std::string& args, const std::string& stderr_path = "") {
  int status = 0;
  Result r;
  const std::string cmd = std::string(ORTHOFUSE_BIN) + " " + args;
  if (stderr_path.empty()) {
    r.output = testing::RunCommand(cmd, &status);
  } else {
    FILE* p = popen((cmd + " 2>'" + stderr_path + "'").c_str(), "r");
    char buf[4096];
    size_t n;
    while (p && (n = fread(buf, 1, sizeof(buf), p)) > 0) r.output.append(buf, n);
    status = p ? pclose(p) : -1;
  }
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string SampleFlight() {
  const char* src = std::getenv("ORTHOFUSE_SOURCE_DIR");
  return std::string(src ? src : ".") + "/data_samples/road24/flight";
}

double JsonNumber(const std::string& json, const std::string& key) {
  const size_t at = json.find("\"" + key + "\": ");
  if (at == std::string::npos) return std::nan("");
  return std::strtod(json.c_str() + at + key.size() + 4, nullptr);
}

TEST(RunCli, TheReadmeDemoWritesAGeoreferencedOrthoOnTheSampleFlight) {
  const std::string out = testing::MakeTempDir("run_cli") + "/out";
  const std::string err_path = out + ".stderr";
  const Result r = RunCli("run " + SampleFlight() + " " + out + " --json --threads 2", err_path);
  const std::string err = ReadTextFile(err_path);
  ASSERT_EQ(r.exit_code, 0) << r.output << err;
  // stdout is report.json alone; the progress lines went to stderr.
  ASSERT_FALSE(r.output.empty());
  EXPECT_EQ(r.output.front(), '{');
  EXPECT_EQ(r.output, ReadTextFile(out + "/report.json"));
  EXPECT_EQ(JsonNumber(r.output, "registered_frames"), 24);
  EXPECT_GT(JsonNumber(r.output, "points3D"), 1000);
  for (const char* line : {"[1/9] read", "[4/9] extract", "[6/9] sfm", "[8/9] ortho", "[9/9] report"}) {
    EXPECT_THAT(err, HasSubstr(line));
  }

  if (!testing::HaveGdalTools()) GTEST_SKIP() << "gdalinfo / gdallocationinfo not on PATH";
  const std::string tif = out + "/ortho.tif";
  const std::string info = testing::GdalInfo(tif);
  EXPECT_THAT(info, HasSubstr("ID[\"EPSG\",32632]"));  // WGS 84 / UTM 32N, the zone of 45.05 N 7.6 E
  const int width = static_cast<int>(JsonNumber(r.output, "width"));
  const int height = static_cast<int>(JsonNumber(r.output, "height"));
  EXPECT_THAT(info, HasSubstr("Size is " + std::to_string(width) + ", " + std::to_string(height)));
  EXPECT_THAT(info, HasSubstr("Band 4 Block=256x256 Type=Byte, ColorInterp=Alpha"));
  double ox = 0, oy = 0, px = 1, py = -1;
  ASSERT_TRUE(testing::ParseGdalPair(info, "Origin", &ox, &oy)) << info;
  ASSERT_TRUE(testing::ParseGdalPair(info, "Pixel Size", &px, &py)) << info;
  EXPECT_NEAR(px, JsonNumber(r.output, "gsd_m"), 1e-6);
  EXPECT_NEAR(py, -px, 1e-12);

  // A known point: the flight origin (flight.yaml: 45.05 N, 7.6 E), which
  // the first strip flies over. GDAL maps its WGS84 coordinates to a pixel
  // of the ortho; the same pixel from GeographicLib's UTM and the origin /
  // pixel size gdalinfo printed; there the ortho has data.
  const UtmZone zone{32, true};
  const Eigen::Vector2d en = GeodeticToUtm(45.05, 7.6, zone);
  int status = 0;
  const std::string loc = testing::RunCommand("gdallocationinfo -wgs84 '" + tif + "' 7.6 45.05", &status);
  ASSERT_EQ(status, 0) << loc;
  int col = -1, row = -1;
  const size_t at = loc.find("Location: (");
  ASSERT_NE(at, std::string::npos) << loc;
  ASSERT_EQ(std::sscanf(loc.c_str() + at, "Location: (%dP,%dL)", &col, &row), 2) << loc;
  EXPECT_EQ(col, static_cast<int>(std::floor((en.x() - ox) / px)));
  EXPECT_EQ(row, static_cast<int>(std::floor((en.y() - oy) / py)));
  EXPECT_GT(col, 0);
  EXPECT_LT(col, width);
  EXPECT_GT(row, 0);
  EXPECT_LT(row, height);
  const size_t band4 = loc.find("Band 4:");
  ASSERT_NE(band4, std::string::npos) << loc;
  EXPECT_THAT(loc.substr(band4), HasSubstr("Value: 255")) << loc;  // covered

  // The DTM: same CRS, an ellipsoidal height near the ground's (origin at 260 m).
  const double h = testing::GdalValueAt(out + "/dtm.tif", en.x(), en.y());
  EXPECT_GT(h, 255.0);
  EXPECT_LT(h, 275.0);
}

TEST(RunCli, QuietPrintsNothingAndNoOrthoSkipsTheOrtho) {
  const std::string out = testing::MakeTempDir("run_cli_quiet") + "/out";
  const Result r = RunCli("run " + SampleFlight() + " " + out + " --quiet --no-ortho --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output, "");  // stdout and stderr
  EXPECT_FALSE(fs::exists(out + "/ortho.tif"));
  for (const char* f : {"dtm.tif", "trajectory.txt", "sparse/points3D.txt", "points.ply", "report.json"}) {
    EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
  }
  EXPECT_THAT(ReadTextFile(out + "/report.json"), Not(HasSubstr("\"ortho.tif\"")));
}

TEST(RunCli, ExitCodesQuietAndErrors) {
  const std::string tmp = testing::MakeTempDir("run_cli_codes");
  Result r = RunCli("run /nonexistent/flight " + tmp + "/out");
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output, HasSubstr("/nonexistent/flight: no such folder"));
  fs::create_directories(tmp + "/photos");
  r = RunCli("run " + tmp + "/photos " + tmp + "/out");
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output, HasSubstr("no cam0/"));
  r = RunCli("run a b --threads -1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = RunCli("run a b --features surf");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = RunCli("run a");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = RunCli("run --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* opt : {"--threads", "--quiet", "--json", "--seed", "--gsd"}) {
    EXPECT_THAT(r.output, HasSubstr(opt));
  }
  EXPECT_FALSE(fs::exists(tmp + "/out/report.json"));
  // --quiet: no progress lines (the error itself is still printed).
  r = RunCli("run /nonexistent/flight " + tmp + "/out --quiet");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_THAT(r.output, Not(HasSubstr("[1/9]")));
}

}  // namespace
}  // namespace orthofuse
