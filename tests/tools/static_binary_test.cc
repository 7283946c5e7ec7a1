// The static orthofuse binary of scripts/build_static.sh (docs/static.md):
// `ldd` calls it not a dynamic executable, it prints what the normal
// (dynamic) build prints, and the README demo (`orthofuse run
// data_samples/road24/flight`) gives the same outputs with both: decoded
// ortho / DTM pixels, trajectories, and single-threaded every file. Skipped
// when the static binary has not been built (it is not part of every build:
// OpenCV from source takes ~15 min). ~20 s (four demo runs of ~4 s).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <vector>
#include <cstdio>
#include <cstdlib>
#include <regex>
#include <string>

#include "orthofuse/io/geotiff.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

int RunShell(const std::string& cmd, std::string* output) {
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return -1;
  std::array<char, 4096> buf;
  size_t n;
  output->clear();
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) output->append(buf.data(), n);
  const int status = pclose(p);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// ORTHOFUSE_STATIC_BIN, else build-static/tools/orthofuse/orthofuse in the source tree.
std::string StaticBinaryPath() {
  if (const char* env = std::getenv("ORTHOFUSE_STATIC_BIN")) return env;
  return std::string(ORTHOFUSE_SOURCE) + "/build-static/tools/orthofuse/orthofuse";
}

// Both binaries must be built from the same commit (re-run
// scripts/build_static.sh after pulling): a difference then comes from the
// build (libraries, CPU kernels, flags), which these tests are about.
class StaticBinary : public ::testing::Test {
 protected:
  void SetUp() override {
    bin_ = StaticBinaryPath();
    struct stat st;
    if (::stat(bin_.c_str(), &st) != 0)
      GTEST_SKIP() << "no static binary at " << bin_ << " (scripts/build_static.sh)";
  }
  std::string bin_;
};

TEST_F(StaticBinary, LddSaysNotDynamic) {
  std::string out;
  const int rc = RunShell("ldd " + bin_, &out);
  EXPECT_NE(rc, 0) << out;  // ldd fails on a static executable
  EXPECT_THAT(out, HasSubstr("not a dynamic executable"));
  ASSERT_EQ(RunShell("file -b " + bin_ + " || true", &out), 0);
  if (!out.empty() && out.find("cannot open") == std::string::npos &&
      out.find("not found") == std::string::npos) {
    EXPECT_THAT(out, HasSubstr("statically linked"));
  }
}

TEST_F(StaticBinary, PrintsWhatTheDynamicBuildPrints) {
  std::string s, d;
  ASSERT_EQ(RunShell(bin_ + " --version", &s), 0) << s;
  ASSERT_EQ(RunShell(std::string(ORTHOFUSE_BIN) + " --version", &d), 0) << d;
  EXPECT_EQ(s, d);
  // `info` on the bundled sample: reader, camera model, GNSS / radar summaries.
  const std::string flight = std::string(ORTHOFUSE_SOURCE) + "/data_samples/road24/flight";
  ASSERT_EQ(RunShell(bin_ + " info " + flight, &s), 0) << s;
  ASSERT_EQ(RunShell(std::string(ORTHOFUSE_BIN) + " info " + flight, &d), 0) << d;
  const std::regex timing("\\(read in [0-9.]+ s\\)");  // the one timing field
  EXPECT_EQ(std::regex_replace(s, timing, "(read in T)"), std::regex_replace(d, timing, "(read in T)"));
  // A usage error exits 2 in both.
  EXPECT_EQ(RunShell(bin_ + " frobnicate", &s), 2);
}

// Decoded pixels of two GeoTIFFs (io::ReadGeoTiff: deflate streams may
// differ byte-wise between zlib / libdeflate builds without the pixels
// differing): "" when size, bands, sample type, georeferencing, nodata,
// overview count and every sample are the same, else what differs.
std::string CompareRasters(const std::string& a_path, const std::string& b_path) {
  const io::GeoTiffRaster a = io::ReadGeoTiff(a_path), b = io::ReadGeoTiff(b_path);
  std::ostringstream diff;
  if (a.width != b.width || a.height != b.height || a.bands != b.bands || a.type != b.type) {
    diff << "layout " << a.width << "x" << a.height << "x" << a.bands << " vs " << b.width << "x" << b.height
         << "x" << b.bands;
    return diff.str();
  }
  if (a.geo.epsg != b.geo.epsg || a.geo.x_min_m != b.geo.x_min_m || a.geo.y_max_m != b.geo.y_max_m ||
      a.geo.pixel_size_m != b.geo.pixel_size_m)
    diff << "georeferencing differs; ";
  if (a.nodata != b.nodata) diff << "nodata differs; ";
  if (a.num_overviews != b.num_overviews) diff << a.num_overviews << " vs " << b.num_overviews << " overviews; ";
  size_t differing = 0;
  double max_abs = 0;
  const size_t n = a.type == io::SampleType::kFloat32 ? a.float_pixels.size() : a.uint8_pixels.size();
  for (size_t i = 0; i < n; ++i) {
    double va, vb;
    if (a.type == io::SampleType::kFloat32) {
      va = a.float_pixels[i];
      vb = b.float_pixels[i];
      // Same bits (NaN = NaN), not just the same value.
      if (std::memcmp(&a.float_pixels[i], &b.float_pixels[i], sizeof(float)) == 0) continue;
    } else {
      va = a.uint8_pixels[i];
      vb = b.uint8_pixels[i];
      if (va == vb) continue;
    }
    ++differing;
    if (std::isfinite(va) && std::isfinite(vb)) max_abs = std::max(max_abs, std::abs(va - vb));
  }
  if (differing > 0) diff << differing << " of " << n << " samples differ (max |diff| " << max_abs << ")";
  return diff.str();
}

std::vector<std::string> FilesUnder(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir))
    if (e.is_regular_file()) names.push_back(std::filesystem::relative(e.path(), dir).string());
  std::sort(names.begin(), names.end());
  return names;
}

// Runs `bin run data_samples/road24/flight OUT [extra]` into a fresh OUT.
std::string RunDemo(const std::string& bin, const std::string& tag, const std::string& extra) {
  const std::string flight = std::string(ORTHOFUSE_SOURCE) + "/data_samples/road24/flight";
  const std::string out = testing::MakeTempDir(tag) + "/out";
  std::string log;
  const int rc = RunShell(bin + " run " + extra + " " + flight + " " + out, &log);
  EXPECT_EQ(rc, 0) << bin << ": " << log;
  return out;
}

// The README demo as scripts/demo.sh runs it (`orthofuse run
// data_samples/road24/flight OUT`, all cores) with both binaries: identical
// decoded ortho.tif and dtm.tif pixels and identical trajectory files.
// (sparse/images.txt and points.ply are not compared here: with several
// threads the normal build itself differs between two runs in their last
// digits, SingleThreadedRunIsByteIdentical compares them.)
TEST_F(StaticBinary, ReadmeDemoOutputsAreIdentical) {
  const std::string out_static = RunDemo(bin_, "static_demo", ""),
                    out_dynamic = RunDemo(ORTHOFUSE_BIN, "dynamic_demo", "");
  for (const char* raster : {"ortho.tif", "dtm.tif"}) {
    EXPECT_EQ(CompareRasters(out_static + "/" + raster, out_dynamic + "/" + raster), "") << raster;
  }
  for (const char* file : {"trajectory.txt", "prior_trajectory.txt", "prior_sigmas.csv"}) {
    const std::string a = ReadTextFile(out_static + "/" + file), b = ReadTextFile(out_dynamic + "/" + file);
    EXPECT_GT(a.size(), 100u) << file;
    EXPECT_TRUE(a == b) << file << " differs: " << a.size() << " vs " << b.size() << " bytes";
  }
}

// `run --threads 1` (deterministic run to run): the same files in both
// output folders, and every one but the report (timings, paths) byte for
// byte the same, sparse/ model and points.ply included; rasters also pixel
// for pixel.
TEST_F(StaticBinary, SingleThreadedRunIsByteIdentical) {
  const std::string out_static = RunDemo(bin_, "static_demo1", "--threads 1"),
                    out_dynamic = RunDemo(ORTHOFUSE_BIN, "dynamic_demo1", "--threads 1");
  const std::vector<std::string> files = FilesUnder(out_dynamic);
  EXPECT_EQ(FilesUnder(out_static), files);
  for (const char* file : {"ortho.tif", "dtm.tif", "trajectory.txt", "points.ply", "sparse/images.txt"}) {
    EXPECT_THAT(files, ::testing::Contains(file));
  }
  int compared = 0;
  for (const std::string& file : files) {
    if (file == "report.html" || file == "report.json") continue;
    if (file == "ortho.tif" || file == "dtm.tif") {
      EXPECT_EQ(CompareRasters(out_static + "/" + file, out_dynamic + "/" + file), "") << file;
    }
    const std::string a = ReadTextFile(out_static + "/" + file), b = ReadTextFile(out_dynamic + "/" + file);
    EXPECT_TRUE(a == b) << file << " differs: " << a.size() << " vs " << b.size() << " bytes";
    ++compared;
  }
  EXPECT_GE(compared, 9);
}

}  // namespace
}  // namespace orthofuse
