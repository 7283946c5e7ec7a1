// report/html_report.h on a real output folder: the bundled road24 sample
// through `orthofuse fuse`, `terrain` and `ortho` (prior_trajectory.txt,
// dtm.tif, ortho.tif), plus a hand-made report.json, a refined trajectory
// (the priors moved by a known offset) and a sparse model with known errors.
#include "orthofuse/report/html_report.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/tum.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace report {
namespace {

namespace fs = std::filesystem;
using ::testing::Contains;
using ::testing::HasSubstr;
using ::testing::Not;

int RunShell(const std::string& cmd, std::string* output = nullptr) {
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return -1;
  std::array<char, 4096> buf;
  size_t n;
  std::string out;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int status = pclose(p);
  if (output) *output = out;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// Decodes the base64 payload of every data URI of `mime` in the page.
std::vector<cv::Mat> EmbeddedImages(const std::string& html, const std::string& mime) {
  std::vector<cv::Mat> images;
  const std::string prefix = "src=\"data:" + mime + ";base64,";
  for (size_t p = html.find(prefix); p != std::string::npos; p = html.find(prefix, p + 1)) {
    const size_t start = p + prefix.size(), end = html.find('"', start);
    std::vector<uchar> bytes;
    uint32_t acc = 0;
    int bits = 0;
    for (size_t i = start; i < end; ++i) {
      const char c = html[i];
      int v = c >= 'A' && c <= 'Z'   ? c - 'A'
              : c >= 'a' && c <= 'z' ? c - 'a' + 26
              : c >= '0' && c <= '9' ? c - '0' + 52
              : c == '+'             ? 62
              : c == '/'             ? 63
                                     : -1;
      if (v < 0) continue;  // padding
      acc = (acc << 6) | v;
      bits += 6;
      if (bits >= 8) {
        bits -= 8;
        bytes.push_back(static_cast<uchar>((acc >> bits) & 0xFF));
      }
    }
    images.push_back(cv::imdecode(bytes, cv::IMREAD_UNCHANGED));
  }
  return images;
}

std::string TableValue(const std::string& html, const std::string& name) {
  const std::string key = "<tr><th>" + name + "</th><td>";
  const size_t p = html.find(key);
  if (p == std::string::npos) return "(no row " + name + ")";
  const size_t s = p + key.size();
  return html.substr(s, html.find("</td>", s) - s);
}

// As pipeline::PipelineReport::ToJson writes it (NaN as null).
const char kReportJson[] = R"({
  "input": "data_samples/road24/flight", "kind": "flight", "output_dir": "out",
  "stages": [{"name": "fuse", "wall_s": 0.25, "cpu_s": 0.125, "summary": "EKF + RTS"},
             {"name": "ortho", "wall_s": 1.5, "cpu_s": 2.75, "summary": "1321 x 1514 px"}],
  "total_wall_s": 4.25, "total_cpu_s": 6.5,
  "frames": 24, "registered_frames": 23, "features": 48000, "pairs": 60, "verified_pairs": 58, "matches": 31000,
  "points3D": 10, "mean_track_length": 3, "reprojection_rmse_px": 0.6125, "gnss_residual_rms_m": 0.0213,
  "attitude_residual_rms_deg": null, "prior_position_change_rms_m": 0.05, "self_calibrated": false,
  "terrain_source": "radar", "ortho_terrain": "radar DTM + SfM points",
  "terrain_fusion": {"points_kept": 9, "offset_m": -0.031, "residual_rms_before_m": 0.12, "residual_rms_after_m": 0.08},
  "gnss_used": 310, "gnss_rejected": 2,
  "ortho": {"epsg": 32632, "gsd_m": 0.1064, "width": 1321, "height": 1514, "coverage": 0.5268},
  "warnings": ["frame 17 <not registered>"],
  "outputs": ["ortho.tif", "dtm.tif"]
})";

class HtmlReportTest : public ::testing::Test {
 protected:
  // One output folder for the suite: the three CLI stages take ~3 s.
  static void SetUpTestSuite() {
    dir_ = new std::string(testing::MakeTempDir("html_report"));
    const std::string bin = ORTHOFUSE_BIN;
    const std::string flight = testing::SourceDir() + "/data_samples/road24/flight";
    for (const char* stage : {"fuse", "terrain", "ortho"}) {
      std::string out;
      ASSERT_EQ(RunShell(bin + " " + stage + " " + flight + " " + *dir_, &out), 0) << out;
    }
    WriteTextFileAtomically(*dir_ + "/report.json", kReportJson);
    // Refined = prior moved 3 cm east and 4 cm down (5 cm in all).
    ortho::TumTrajectory t = ortho::ReadTumTrajectory(*dir_ + "/prior_trajectory.txt");
    for (ortho::TumPose& p : t.poses) p.world_from_x.translation += Eigen::Vector3d(0.03, 0, -0.04);
    ortho::WriteTumTrajectory(*dir_ + "/trajectory.txt", t, "test: prior + (3, 0, -4) cm");
    // 10 points: errors 0.1 .. 1.0 px, track lengths 2 (5 points) and 4 (5 points).
    fs::create_directories(*dir_ + "/sparse");
    std::ostringstream pts;
    pts << "# 3D point list with one line of data per point:\n";
    for (int i = 1; i <= 10; ++i) {
      pts << i << " 1.0 2.0 3.0 128 128 128 " << 0.1 * i;
      for (int k = 0; k < (i <= 5 ? 2 : 4); ++k) pts << " " << k + 1 << " " << i;
      pts << "\n";
    }
    WriteTextFileAtomically(*dir_ + "/sparse/points3D.txt", pts.str());
  }
  static void TearDownTestSuite() { delete dir_; }
  static std::string* dir_;
};
std::string* HtmlReportTest::dir_ = nullptr;

TEST_F(HtmlReportTest, EverySectionFromACompleteFolder) {
  HtmlReportOptions options;
  options.thumbnail_max_px = 600;
  const HtmlReportResult r = WriteHtmlReport(*dir_, options);
  EXPECT_EQ(r.path, *dir_ + "/report.html");
  EXPECT_THAT(r.problems, ::testing::IsEmpty());
  EXPECT_THAT(r.missing, ::testing::IsEmpty());
  EXPECT_EQ(r.sections, (std::vector<std::string>{"summary", "timings", "trajectory", "orthophoto", "terrain",
                                                  "residuals", "warnings"}));
  const std::string html = ReadTextFile(r.path);
  EXPECT_EQ(html.size(), r.bytes);
  EXPECT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  EXPECT_THAT(html, Not(HasSubstr("<script")));
  EXPECT_THAT(html, Not(HasSubstr("src=\"http")));
  // Summary and timings from report.json.
  EXPECT_EQ(TableValue(html, "frames registered"), "23 of 24");
  EXPECT_EQ(TableValue(html, "reprojection RMSE"), "0.613 px");  // 0.6125 rounded
  EXPECT_EQ(TableValue(html, "GNSS residual RMS"), "2.13 cm");
  EXPECT_EQ(TableValue(html, "ortho"), "1321 x 1514 px at 10.64 cm, EPSG:32632, 52.7 % covered");
  EXPECT_EQ(TableValue(html, "features / pairs / matches"),
            "48000 features, 58 of 60 pairs verified, 31000 matches");
  EXPECT_EQ(TableValue(html, "3D points"), "10, mean track 3.00");
  EXPECT_EQ(TableValue(html, "attitude residual RMS"), "\u2014 deg");  // null
  EXPECT_EQ(TableValue(html, "SfM - prior position RMS"), "5.00 cm");
  EXPECT_EQ(TableValue(html, "GNSS used / rejected"), "310 / 2");
  EXPECT_EQ(TableValue(html, "terrain"), "radar (matching); ortho on radar DTM + SfM points");
  EXPECT_EQ(TableValue(html, "terrain fusion"),
            "9 SfM points, offset -0.031 m, residual RMS 0.120 \u2192 0.080 m");
  EXPECT_EQ(TableValue(html, "total time"), "4.25 s wall, 6.50 s CPU");
  EXPECT_THAT(html, HasSubstr("<tr><td>ortho</td><td>1.500</td><td>2.750</td><td>1321 x 1514 px</td></tr>"));
  EXPECT_THAT(html, HasSubstr("<li>frame 17 &lt;not registered&gt;</li>"));
  // Trajectory: refined - prior is (3, 0, -4) cm on every frame.
  EXPECT_EQ(TableValue(html, "prior poses"), "24");
  EXPECT_EQ(TableValue(html, "frames in both"), "24");
  EXPECT_EQ(TableValue(html, "refined - prior, horizontal RMS"), "3.00 cm");
  EXPECT_EQ(TableValue(html, "refined - prior, vertical RMS"), "4.00 cm");
  // Residuals: mean of 0.1 .. 1.0 = 0.55, median 0.55; mean track (5 * 2 + 5 * 4) / 10 = 3.
  EXPECT_EQ(TableValue(html, "points"), "10");
  EXPECT_EQ(TableValue(html, "mean reprojection error"), "0.550 px (median 0.550 px)");
  EXPECT_EQ(TableValue(html, "mean track length"), "3.00 observations");

  // Images: the ortho thumbnail (JPEG) at the thumbnail size, the coverage
  // (PNG) matching the ortho's alpha, the DTM hillshade (PNG with alpha).
  const io::GeoTiffRaster ortho = io::ReadGeoTiff(*dir_ + "/ortho.tif");
  const double s = 600.0 / std::max(ortho.width, ortho.height);
  const std::vector<cv::Mat> jpegs = EmbeddedImages(html, "image/jpeg");
  ASSERT_EQ(jpegs.size(), 1u);
  // (Within a pixel: the thumbnail is scaled from an overview, whose size is
  // the full size halved and rounded up; the tile-lattice grid made it show.)
  EXPECT_NEAR(jpegs[0].cols, std::lround(ortho.width * s), 1);
  EXPECT_NEAR(jpegs[0].rows, std::lround(ortho.height * s), 1);
  const std::vector<cv::Mat> pngs = EmbeddedImages(html, "image/png");
  ASSERT_EQ(pngs.size(), 2u);
  const cv::Mat& coverage = pngs[0];
  ASSERT_EQ(coverage.size(), jpegs[0].size());
  // The page reads the smallest overview at least as large as the
  // thumbnail, and counts its covered share.
  const io::GeoTiffRaster level = io::ReadGeoTiff(*dir_ + "/ortho.tif", 600);
  EXPECT_GT(level.overview, 0);
  EXPECT_EQ(level.full_width, ortho.width);
  EXPECT_GE(std::max(level.width, level.height), 600);
  size_t covered = 0;
  for (size_t i = 3; i < level.uint8_pixels.size(); i += 4) covered += level.uint8_pixels[i] > 0;
  const double covered_fraction = static_cast<double>(covered) / (level.width * level.height);
  char expected[64];
  std::snprintf(expected, sizeof(expected), "%.2f %%", 100 * covered_fraction);
  EXPECT_THAT(TableValue(html, "covered"), HasSubstr(expected));
  // The coverage image is bright where the ortho has data: its bright share
  // is the covered share (downscaling blurs the edge a little).
  cv::Mat grey;
  cv::cvtColor(coverage, grey, cv::COLOR_BGR2GRAY);
  EXPECT_NEAR(cv::countNonZero(grey > 150) / static_cast<double>(grey.total()), covered_fraction, 0.01);
  const cv::Mat& dtm = pngs[1];
  const io::GeoTiffRaster dtm_tif = io::ReadGeoTiff(*dir_ + "/dtm.tif");
  ASSERT_EQ(dtm.channels(), 4);
  EXPECT_NEAR(static_cast<double>(dtm.cols) / dtm.rows, static_cast<double>(dtm_tif.width) / dtm_tif.height,
              0.01);                             // same aspect
  EXPECT_GE(std::max(dtm.cols, dtm.rows), 600);  // small DTMs are enlarged
  // Transparent exactly where the DTM is nodata (nearest-neighbour enlargement).
  size_t nodata = 0;
  for (float h : dtm_tif.float_pixels) nodata += !std::isfinite(h) || h == dtm_tif.nodata.value_or(-9999);
  std::vector<cv::Mat> ch;
  cv::split(dtm, ch);
  EXPECT_NEAR(1.0 - cv::countNonZero(ch[3]) / static_cast<double>(ch[3].total()),
              static_cast<double>(nodata) / dtm_tif.float_pixels.size(), 0.01);
  // Written atomically: no temp files left.
  for (const auto& e : fs::directory_iterator(*dir_)) EXPECT_THAT(e.path().string(), Not(HasSubstr(".tmp.")));
}

// The tests below need no CLI run (each test is its own process under ctest).
TEST(HtmlReport, MissingPiecesSayNotAvailable) {
  const std::string dir = testing::MakeTempDir("html_report_partial");
  // A 40 x 30 DTM of 2 m cells, a slope with a nodata corner.
  std::vector<float> heights(40 * 30);
  for (int r = 0; r < 30; ++r) {
    for (int c = 0; c < 40; ++c) heights[r * 40 + c] = r < 5 && c < 5 ? -9999.0f : 100.0f + 0.5f * c;
  }
  io::WriteGeoTiff(dir + "/dtm.tif", io::RasterView::Float32(40, 30, heights.data()),
                   io::GeoTransform{32632, 395000, 4990000, 2.0}, -9999.0);
  const HtmlReportResult r = WriteHtmlReport(dir);
  EXPECT_THAT(r.problems, ::testing::IsEmpty());
  EXPECT_EQ(r.sections, std::vector<std::string>{"terrain"});
  EXPECT_EQ(r.missing, (std::vector<std::string>{"summary", "timings", "trajectory", "orthophoto",
                                                 "residuals", "warnings"}));
  const std::string html = ReadTextFile(r.path);
  EXPECT_THAT(html, HasSubstr("not available (ortho.tif)"));
  EXPECT_THAT(html, HasSubstr("not available (report.json)"));
  EXPECT_THAT(html, HasSubstr("not available (sparse/points3D.txt)"));
  const std::vector<cv::Mat> pngs = EmbeddedImages(html, "image/png");
  ASSERT_EQ(pngs.size(), 1u);
  EXPECT_EQ(pngs[0].cols, 600);  // enlarged 15x (nearest) to the 600 px minimum
  EXPECT_EQ(pngs[0].rows, 450);
  EXPECT_EQ(TableValue(html, "cells with data"), "97.9 %");  // 25 of 1200 cells are nodata
  EXPECT_EQ(TableValue(html, "size"), "40 x 30 cells of 2.00 m, EPSG:32632");
  // An empty folder still gets a (mostly empty) report.
  const std::string empty = testing::MakeTempDir("html_report_empty");
  EXPECT_THAT(WriteHtmlReport(empty).sections, ::testing::IsEmpty());
}

TEST(HtmlReport, UnreadableInputsAreReportedWithFileAndLine) {
  const std::string dir = testing::MakeTempDir("html_report_bad");
  WriteTextFileAtomically(dir + "/report.json", "{\n  \"num_frames\": 24,\n  \"stages\": [1,,]\n}\n");
  fs::create_directories(dir + "/sparse");
  WriteTextFileAtomically(dir + "/sparse/points3D.txt",
                          "# header\n1 0 0 0 1 2 3 0.5 1 1 2 2\n2 0 0 0 1 2 3 abc 1 1\n");
  WriteTextFileAtomically(dir + "/ortho.tif", "not a tiff");
  const HtmlReportResult r = WriteHtmlReport(dir);
  ASSERT_EQ(r.problems.size(), 3u);
  EXPECT_THAT(r.problems[0], HasSubstr(dir + "/report.json:3: expected a value at column 16"));
  EXPECT_THAT(r.problems[1], HasSubstr(dir + "/ortho.tif"));
  EXPECT_THAT(r.problems[2],
              HasSubstr(dir + "/sparse/points3D.txt:3: ERROR (column 8) is not a non-negative number"));
  const std::string html = ReadTextFile(r.path);
  EXPECT_THAT(html, HasSubstr("could not read: " + dir + "/report.json:3:"));
  EXPECT_THAT(html, HasSubstr("could not read: " + dir + "/sparse/points3D.txt:3:"));
}

TEST(HtmlReport, AcceptsTheStructMemberNames) {
  const std::string dir = testing::MakeTempDir("html_report_names");
  WriteTextFileAtomically(dir + "/report.json",
                          R"({"num_frames": 12, "num_registered": 11, "num_points3D": 500,
    "ortho_epsg": 32633, "ortho_gsd_m": 0.05, "ortho_width": 800, "ortho_height": 600})");
  const std::string html = ReadTextFile(WriteHtmlReport(dir).path);
  EXPECT_EQ(TableValue(html, "frames registered"), "11 of 12");
  EXPECT_EQ(TableValue(html, "3D points"), "500");
  EXPECT_EQ(TableValue(html, "ortho"), "800 x 600 px at 5.00 cm, EPSG:32633");
  EXPECT_EQ(TableValue(html, "reprojection RMSE"), "\u2014 px");
  // The folder the page names (the pipeline writes into a staging folder).
  HtmlReportOptions o;
  o.folder_label = "final/out";
  const std::string labelled = ReadTextFile(WriteHtmlReport(dir, o).path);
  EXPECT_THAT(labelled, HasSubstr("<title>orthofuse report: final/out</title>"));
  EXPECT_THAT(labelled, HasSubstr("by orthofuse report from final/out</p>"));
  EXPECT_THAT(labelled, Not(HasSubstr(dir)));
}

TEST(HtmlReport, RejectsBadOptionsAndMissingFolder) {
  const std::string dir = testing::MakeTempDir("html_report_options");
  WriteTextFileAtomically(dir + "/file.txt", "x");
  EXPECT_THROW(WriteHtmlReport(dir + "/no_such_dir"), InputError);
  EXPECT_THROW(WriteHtmlReport(dir + "/file.txt"), InputError);
  HtmlReportOptions o;
  o.file_name = "../x.html";
  EXPECT_THROW(WriteHtmlReport(dir, o), OptionsError);
  o = {};
  o.thumbnail_max_px = 10;
  EXPECT_THAT(o.Validate(), HasSubstr("thumbnail_max_px"));
  o = {};
  o.jpeg_quality = 0;
  EXPECT_THAT(o.Validate(), HasSubstr("jpeg_quality"));
  o = {};
  o.histogram_bins = 0;
  EXPECT_THAT(o.Validate(), HasSubstr("histogram_bins"));
  EXPECT_EQ(HtmlReportOptions().Validate(), "");
}

TEST_F(HtmlReportTest, CliWritesTheReport) {
  std::string out;
  ASSERT_EQ(
      RunShell(std::string(ORTHOFUSE_BIN) + " report " + *dir_ + " --name cli.html --thumbnail 300", &out), 0)
      << out;
  EXPECT_THAT(out, HasSubstr("wrote " + *dir_ + "/cli.html"));
  EXPECT_THAT(out, HasSubstr("sections: summary timings trajectory orthophoto terrain residuals warnings"));
  const std::vector<cv::Mat> jpegs = EmbeddedImages(ReadTextFile(*dir_ + "/cli.html"), "image/jpeg");
  ASSERT_EQ(jpegs.size(), 1u);
  EXPECT_EQ(std::max(jpegs[0].cols, jpegs[0].rows), 300);
  EXPECT_EQ(RunShell(std::string(ORTHOFUSE_BIN) + " report " + *dir_ + "/nope", &out), 3) << out;
  EXPECT_THAT(out, HasSubstr("not a directory"));
}

// Opens the report in headless Chromium: exit 0, a screenshot that is not
// blank, and no console errors (the page has no scripts; a broken data URI
// or markup would log). Skipped when chromium is not installed.
TEST_F(HtmlReportTest, OpensInHeadlessChromium) {
  std::string which;
  if (RunShell("command -v chromium", &which) != 0)
    GTEST_SKIP() << "chromium not installed (apt-get install chromium)";
  const HtmlReportResult r = WriteHtmlReport(*dir_);
  const std::string shot = testing::MakeTempDir("html_report_shot") + "/shot.png";
  std::string log;
  const int rc = RunShell(
      // 4000 px tall: the ortho thumbnail starts ~2000 px down and must be
      // whole in the shot (at 2400 px only its top was, and a few px of
      // layout shift once left 21499 green pixels). --virtual-time-budget:
      // the shot waits until the page and its embedded images have settled.
      "timeout 120 chromium --headless --no-sandbox --disable-gpu --hide-scrollbars "
      "--run-all-compositor-stages-before-draw --virtual-time-budget=10000 "
      "--enable-logging=stderr --v=0 --user-data-dir=" +
          fs::path(shot).parent_path().string() + "/profile --screenshot=" + shot +
          " --window-size=1200,4000 file://" + fs::absolute(r.path).string(),
      &log);
  ASSERT_EQ(rc, 0) << log;
  EXPECT_THAT(log, Not(HasSubstr("Uncaught")));
  EXPECT_THAT(log, Not(HasSubstr("CONSOLE")));
  EXPECT_THAT(log, Not(HasSubstr("Not allowed to load")));
  const cv::Mat img = cv::imread(shot, cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty()) << log;
  EXPECT_EQ(img.cols, 1200);
  EXPECT_EQ(img.rows, 4000);
  cv::Scalar mean, stddev;
  cv::meanStdDev(img, mean, stddev);
  EXPECT_GT(stddev[1], 20.0);  // text, charts and the ortho: far from a blank page
  // The ortho thumbnail is rendered: many green vegetation pixels (g > r, g > b).
  int green = 0;
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      green += p[1] > p[2] + 10 && p[1] > p[0] + 10;
    }
  }
  // (168707 measured with the whole thumbnail in the shot; it holds up to a
  // tile of empty margin west and north since the ortho grid's corner sits
  // on the tile lattice.)
  EXPECT_GT(green, 100000) << "screenshot " << shot;
  if (std::getenv("ORTHOFUSE_KEEP_TEST_DIRS")) std::printf("screenshot: %s\n", shot.c_str());
}

}  // namespace
}  // namespace report
}  // namespace orthofuse
