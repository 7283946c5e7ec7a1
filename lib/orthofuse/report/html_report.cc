#include "orthofuse/report/html_report.h"

#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <initializer_list>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/tum.h"
#include "orthofuse/report/charts.h"
#include "orthofuse/report/json.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/file.h"
#include "orthofuse/util/text.h"

namespace orthofuse {
namespace report {

std::string HtmlReportOptions::Validate() const {
  if (thumbnail_max_px < 64 || thumbnail_max_px > 8192) return "thumbnail_max_px must be in 64..8192";
  if (jpeg_quality < 1 || jpeg_quality > 100) return "jpeg_quality must be in 1..100";
  if (histogram_bins < 1 || histogram_bins > 1000) return "histogram_bins must be in 1..1000";
  if (file_name.empty() || file_name.find('/') != std::string::npos || file_name == "." ||
      file_name == "..") {
    return "file_name must be a plain file name";
  }
  return "";
}

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

bool IsFile(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

bool IsDirectory(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

std::string Join(const std::string& dir, const std::string& name) {
  return !dir.empty() && dir.back() == '/' ? dir + name : dir + "/" + name;
}

std::string NotAvailable(const std::string& what) {
  return "<p class=\"na\">not available (" + HtmlEscape(what) + ")</p>\n";
}

std::string Problem(const std::string& what) {
  return "<p class=\"err\">could not read: " + HtmlEscape(what) + "</p>\n";
}

std::string DataUri(const char* mime, const std::vector<uchar>& bytes) {
  return std::string("data:") + mime + ";base64," + Base64Encode(bytes.data(), bytes.size());
}

// Scale factor so the longer side fits max_px (never enlarges).
double FitScale(int w, int h, int max_px) {
  return std::min(1.0, static_cast<double>(max_px) / std::max(w, h));
}

cv::Mat Downscale(const cv::Mat& m, int max_px) {
  const double s = FitScale(m.cols, m.rows, max_px);
  if (s >= 1.0) return m;
  cv::Mat out;
  cv::resize(m, out,
             cv::Size(std::max(1, static_cast<int>(std::lround(m.cols * s))),
                      std::max(1, static_cast<int>(std::lround(m.rows * s)))),
             0, 0, cv::INTER_AREA);
  return out;
}

std::string Img(const std::string& uri, const std::string& alt, int w, int h) {
  return "<img src=\"" + uri + "\" alt=\"" + HtmlEscape(alt) + "\" width=\"" + std::to_string(w) +
         "\" height=\"" + std::to_string(h) + "\">\n";
}

// Colour ramp for heights: t in 0..1 -> BGR.
cv::Vec3b Ramp(double t) {
  static const double kStops[][3] = {
      // R, G, B
      {40, 90, 170}, {60, 160, 90}, {170, 200, 80}, {220, 180, 90}, {160, 110, 70}, {245, 245, 245}};
  constexpr int n = 6;
  t = std::clamp(t, 0.0, 1.0) * (n - 1);
  const int i = std::min(n - 2, static_cast<int>(t));
  const double f = t - i;
  cv::Vec3b out;
  for (int k = 0; k < 3; ++k) {
    out[2 - k] = cv::saturate_cast<uchar>(kStops[i][k] * (1 - f) + kStops[i + 1][k] * f);
  }
  return out;
}

struct Page {
  std::string body;
  HtmlReportResult* result;
  void Section(const std::string& id, const std::string& title) {
    body += "<section id=\"" + id + "\">\n<h2>" + HtmlEscape(title) + "</h2>\n";
  }
  void End() { body += "</section>\n"; }
  void Have(const std::string& id) { result->sections.push_back(id); }
  void Missing(const std::string& id, const std::string& what) {
    result->missing.push_back(id);
    body += NotAvailable(what);
  }
  void Failed(const std::string& what) {
    result->problems.push_back(what);
    body += Problem(what);
  }
};

void Row(std::string* t, const std::string& name, const std::string& value) {
  *t += "<tr><th>" + HtmlEscape(name) + "</th><td>" + HtmlEscape(value) + "</td></tr>\n";
}

std::string Int(const JsonValue& v) {
  return v.is_number() ? std::to_string(static_cast<long long>(std::llround(v.NumberOr(0)))) : "\u2014";
}

// The first of `keys` (a path "a.b" = member b of object a) that is present.
const JsonValue& Pick(const JsonValue& j, std::initializer_list<const char*> keys) {
  static const JsonValue kNull;
  for (const char* key : keys) {
    const std::string k = key;
    const size_t dot = k.find('.');
    const JsonValue& v = dot == std::string::npos ? j[k] : j[k.substr(0, dot)][k.substr(dot + 1)];
    if (!v.is_null()) return v;
  }
  return kNull;
}

void SummarySection(const std::optional<JsonValue>& json, const std::string& json_error, Page* page) {
  page->Section("summary", "Summary");
  if (!json) {
    if (json_error.empty()) {
      page->Missing("summary", "report.json");
    } else {
      page->Failed(json_error);
    }
    page->End();
    return;
  }
  const JsonValue& j = *json;
  auto num = [&](std::initializer_list<const char*> keys) { return Pick(j, keys).NumberOr(kNan); };
  std::string t = "<table class=\"kv\">\n";
  Row(&t, "input", j["input"].StringOr("\u2014") + " (" + j["kind"].StringOr("?") + ")");
  Row(&t, "frames registered",
      Int(Pick(j, {"registered_frames", "num_registered"})) + " of " +
          Int(Pick(j, {"frames", "num_frames"})));
  if (j.Has("features") || j.Has("pairs")) {
    Row(&t, "features / pairs / matches",
        Int(j["features"]) + " features, " + Int(j["verified_pairs"]) + " of " + Int(j["pairs"]) +
            " pairs verified, " + Int(j["matches"]) + " matches");
  }
  Row(&t, "3D points",
      Int(Pick(j, {"points3D", "num_points3D"})) +
          (j.Has("mean_track_length") ? ", mean track " + FormatNumber(num({"mean_track_length"}), 2)
                                      : std::string()));
  Row(&t, "reprojection RMSE", FormatNumber(num({"reprojection_rmse_px"}), 3) + " px");
  Row(&t, "GNSS residual RMS", FormatNumber(num({"gnss_residual_rms_m"}) * 100, 2) + " cm");
  if (j.Has("attitude_residual_rms_deg")) {
    Row(&t, "attitude residual RMS", FormatNumber(num({"attitude_residual_rms_deg"}), 3) + " deg");
  }
  if (j.Has("prior_position_change_rms_m")) {
    Row(&t, "SfM - prior position RMS", FormatNumber(num({"prior_position_change_rms_m"}) * 100, 2) + " cm");
  }
  if (j.Has("gnss_used"))
    Row(&t, "GNSS used / rejected", Int(j["gnss_used"]) + " / " + Int(j["gnss_rejected"]));
  if (j.Has("terrain_source")) {
    Row(&t, "terrain",
        j["terrain_source"].StringOr("?") + " (matching); ortho on " + j["ortho_terrain"].StringOr("?"));
  }
  if (j["terrain_fusion"].is_object()) {
    const JsonValue& f = j["terrain_fusion"];
    Row(&t, "terrain fusion",
        Int(f["points_kept"]) + " SfM points, offset " + FormatNumber(f["offset_m"].NumberOr(kNan), 3) +
            " m, residual RMS " + FormatNumber(f["residual_rms_before_m"].NumberOr(kNan), 3) + " \u2192 " +
            FormatNumber(f["residual_rms_after_m"].NumberOr(kNan), 3) + " m");
  }
  std::string ortho = Int(Pick(j, {"ortho.width", "ortho_width"})) + " x " +
                      Int(Pick(j, {"ortho.height", "ortho_height"})) + " px at " +
                      FormatNumber(num({"ortho.gsd_m", "ortho_gsd_m"}) * 100, 2) +
                      " cm, EPSG:" + Int(Pick(j, {"ortho.epsg", "ortho_epsg"}));
  if (j["ortho"].Has("coverage"))
    ortho += ", " + FormatNumber(j["ortho"]["coverage"].NumberOr(kNan) * 100, 1) + " % covered";
  Row(&t, "ortho", ortho);
  Row(&t, "total time",
      FormatNumber(num({"total_wall_s"}), 2) + " s wall, " + FormatNumber(num({"total_cpu_s"}), 2) +
          " s CPU");
  std::string outputs;
  for (const JsonValue& o : j["outputs"].items()) outputs += (outputs.empty() ? "" : ", ") + o.StringOr("?");
  Row(&t, "outputs", outputs.empty() ? "\u2014" : outputs);
  t += "</table>\n";
  page->body += t;
  page->Have("summary");
  page->End();
}

void TimingsSection(const std::optional<JsonValue>& json, Page* page) {
  page->Section("timings", "Stage timings");
  if (!json || (*json)["stages"].items().empty()) {
    page->Missing("timings", "report.json stages");
    page->End();
    return;
  }
  std::vector<std::string> names;
  std::vector<double> wall, cpu;
  std::string t =
      "<table class=\"grid\">\n<tr><th>stage</th><th>wall s</th><th>CPU s</th><th>summary</th></tr>\n";
  for (const JsonValue& s : (*json)["stages"].items()) {
    names.push_back(s["name"].StringOr("?"));
    wall.push_back(s["wall_s"].NumberOr(kNan));
    cpu.push_back(s["cpu_s"].NumberOr(kNan));
    t += "<tr><td>" + HtmlEscape(names.back()) + "</td><td>" + FormatNumber(wall.back(), 3) + "</td><td>" +
         FormatNumber(cpu.back(), 3) + "</td><td>" + HtmlEscape(s["summary"].StringOr("")) + "</td></tr>\n";
  }
  t += "</table>\n";
  page->body += SvgBarChart(names, wall, cpu, "wall", "CPU", "s");
  page->body += t;
  page->Have("timings");
  page->End();
}

void TrajectorySection(const std::string& dir, const HtmlReportOptions& options,
                       const std::optional<io::GeoTiffRaster>& ortho, Page* page) {
  page->Section("trajectory", "Trajectory (prior vs refined)");
  std::optional<ortho::TumTrajectory> prior, refined;
  for (const auto& [name, target] :
       {std::pair<const char*, std::optional<ortho::TumTrajectory>*>{"prior_trajectory.txt", &prior},
        {"trajectory.txt", &refined}}) {
    const std::string path = Join(dir, name);
    if (!IsFile(path)) continue;
    try {
      *target = ortho::ReadTumTrajectory(path);
    } catch (const InputError& e) {
      page->Failed(e.what());
    }
  }
  if (!prior && !refined) {
    page->Missing("trajectory", "prior_trajectory.txt, trajectory.txt");
    page->End();
    return;
  }
  std::vector<Series> series;
  // Ortho footprint in the world frame (when the raster is in the origin's UTM zone).
  const std::optional<GeodeticPoint> origin = refined && refined->origin ? refined->origin
                                              : prior                    ? prior->origin
                                                                         : std::nullopt;
  if (ortho && origin) {
    const LocalFrame frame(*origin);
    if (frame.utm_zone().Epsg() == ortho->geo.epsg) {
      Series box{"ortho extent", "#bbbbbb", false, false, {}, {}};
      const double x0 = ortho->geo.x_min_m, y1 = ortho->geo.y_max_m;
      const double x1 = x0 + ortho->width * ortho->geo.pixel_size_m;
      const double y0 = y1 - ortho->height * ortho->geo.pixel_size_m;
      for (const auto& [e, n] : {std::pair{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}, {x0, y0}}) {
        const Eigen::Vector3d p = frame.UtmToEnu(Eigen::Vector3d(e, n, origin->height_m));
        box.x.push_back(p.x());
        box.y.push_back(p.y());
      }
      series.push_back(box);
    }
  }
  auto to_series = [](const ortho::TumTrajectory& t, const char* name, const char* color, bool dashed) {
    Series s{name, color, dashed, !dashed, {}, {}};
    for (const ortho::TumPose& p : t.poses) {
      s.x.push_back(p.world_from_x.translation.x());
      s.y.push_back(p.world_from_x.translation.y());
    }
    return s;
  };
  if (prior) series.push_back(to_series(*prior, "prior (GNSS/IMU EKF)", "#777777", true));
  if (refined) series.push_back(to_series(*refined, "refined (SfM)", "#d62728", false));
  page->body += SvgXyPlot(series, "east (m)", "north (m)", true);
  std::string t = "<table class=\"kv\">\n";
  if (prior) Row(&t, "prior poses", std::to_string(prior->poses.size()));
  if (refined) Row(&t, "refined poses", std::to_string(refined->poses.size()));
  if (!refined) page->body += NotAvailable("trajectory.txt: no refined trajectory, the prior only");
  if (prior && refined) {
    std::vector<int64_t> times;
    for (const ortho::TumPose& p : refined->poses) times.push_back(p.t_ns);
    const std::vector<Rigid3d> at = ortho::PosesAtTimes(*prior, times);
    std::vector<double> horizontal_cm, vertical_cm;
    for (size_t i = 0; i < at.size(); ++i) {
      if (!at[i].translation.allFinite()) continue;
      const Eigen::Vector3d d = refined->poses[i].world_from_x.translation - at[i].translation;
      horizontal_cm.push_back(100 * d.head<2>().norm());
      vertical_cm.push_back(100 * d.z());
    }
    Row(&t, "frames in both", std::to_string(horizontal_cm.size()));
    if (!horizontal_cm.empty()) {
      double ss_h = 0, ss_v = 0;
      for (size_t i = 0; i < horizontal_cm.size(); ++i) {
        ss_h += horizontal_cm[i] * horizontal_cm[i];
        ss_v += vertical_cm[i] * vertical_cm[i];
      }
      Row(&t, "refined - prior, horizontal RMS",
          FormatNumber(std::sqrt(ss_h / horizontal_cm.size()), 2) + " cm");
      Row(&t, "refined - prior, vertical RMS", FormatNumber(std::sqrt(ss_v / vertical_cm.size()), 2) + " cm");
      const double hmax = std::max(1e-3, Quantile(horizontal_cm, 0.99) * 1.05);
      const double vabs = std::max(
          1e-3,
          std::max(std::abs(Quantile(vertical_cm, 0.005)), std::abs(Quantile(vertical_cm, 0.995))) * 1.05);
      page->body += "<div class=\"row\">\n";
      page->body += SvgHistogram(MakeHistogram(horizontal_cm, options.histogram_bins, 0, hmax),
                                 "|refined - prior| horizontal per frame", "cm");
      page->body += SvgHistogram(MakeHistogram(vertical_cm, options.histogram_bins, -vabs, vabs),
                                 "refined - prior vertical per frame", "cm");
      page->body += "</div>\n";
    }
  }
  t += "</table>\n";
  page->body += t;
  page->Have("trajectory");
  page->End();
}

void OrthoSection(const std::optional<io::GeoTiffRaster>& ortho, const std::string& error,
                  const HtmlReportOptions& options, Page* page) {
  page->Section("orthophoto", "Orthophoto and coverage");
  if (!ortho) {
    if (error.empty()) {
      page->Missing("orthophoto", "ortho.tif");
    } else {
      page->Failed(error);
    }
    page->End();
    return;
  }
  const io::GeoTiffRaster& r = *ortho;
  if (r.type != io::SampleType::kUint8 || (r.bands != 3 && r.bands != 4)) {
    page->Failed("ortho.tif: expected an RGB or RGBA uint8 raster, found " + std::to_string(r.bands) +
                 " bands");
    page->End();
    return;
  }
  const cv::Mat full(r.height, r.width, r.bands == 4 ? CV_8UC4 : CV_8UC3,
                     const_cast<uint8_t*>(r.uint8_pixels.data()));
  const cv::Mat small = Downscale(full, options.thumbnail_max_px);
  // Thumbnail: RGBA over a light grey, as BGR for the encoder.
  cv::Mat bgr(small.rows, small.cols, CV_8UC3);
  cv::Mat coverage(small.rows, small.cols, CV_8UC1);
  for (int y = 0; y < small.rows; ++y) {
    for (int x = 0; x < small.cols; ++x) {
      const uint8_t* p = small.ptr<uint8_t>(y) + x * small.channels();
      const double a = small.channels() == 4 ? p[3] / 255.0 : 1.0;
      cv::Vec3b& o = bgr.at<cv::Vec3b>(y, x);
      for (int k = 0; k < 3; ++k) o[2 - k] = cv::saturate_cast<uchar>(p[k] * a + 235 * (1 - a));
      coverage.at<uint8_t>(y, x) = small.channels() == 4 ? p[3] : 255;
    }
  }
  size_t covered = 0;
  if (r.bands == 4) {
    for (size_t i = 3; i < r.uint8_pixels.size(); i += 4) covered += r.uint8_pixels[i] > 0;
  } else {
    covered = static_cast<size_t>(r.width) * r.height;
  }
  std::vector<uchar> jpeg, png;
  cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, options.jpeg_quality});
  // Coverage: covered white, empty dark blue.
  cv::Mat cov_bgr(coverage.rows, coverage.cols, CV_8UC3);
  for (int y = 0; y < coverage.rows; ++y) {
    for (int x = 0; x < coverage.cols; ++x) {
      const double a = coverage.at<uint8_t>(y, x) / 255.0;
      cov_bgr.at<cv::Vec3b>(y, x) =
          cv::Vec3b(cv::saturate_cast<uchar>(90 + 165 * a), cv::saturate_cast<uchar>(40 + 215 * a),
                    cv::saturate_cast<uchar>(30 + 225 * a));
    }
  }
  cv::imencode(".png", cov_bgr, png);
  std::string t = "<table class=\"kv\">\n";
  Row(&t, "size",
      std::to_string(r.full_width) + " x " + std::to_string(r.full_height) + " px, " + std::to_string(r.bands) +
          " bands, " + std::to_string(r.num_overviews) + " overviews");
  Row(&t, "pixel size",
      FormatNumber(r.full_pixel_size_m * 100, 2) + " cm, EPSG:" + std::to_string(r.geo.epsg));
  Row(&t, "extent",
      FormatNumber(r.width * r.geo.pixel_size_m, 1) + " m x " +
          FormatNumber(r.height * r.geo.pixel_size_m, 1) + " m");
  Row(&t, "covered",
      FormatNumber(100.0 * covered / (static_cast<double>(r.width) * r.height), 2) + " % of the raster (" +
          FormatNumber(covered * r.geo.pixel_size_m * r.geo.pixel_size_m, 0) + " m\u00b2)");
  t += "</table>\n";
  page->body += t;
  page->body +=
      "<div class=\"row\">\n<figure>" + Img(DataUri("image/jpeg", jpeg), "orthophoto", bgr.cols, bgr.rows) +
      "<figcaption>orthophoto (downscaled " +
      FormatNumber(FitScale(r.width, r.height, options.thumbnail_max_px), 3) + "x)</figcaption></figure>\n";
  page->body += "<figure>" + Img(DataUri("image/png", png), "coverage", cov_bgr.cols, cov_bgr.rows) +
                "<figcaption>coverage (alpha): white = covered</figcaption></figure>\n</div>\n";
  page->Have("orthophoto");
  page->End();
}

void TerrainSection(const std::string& dir, const HtmlReportOptions& options, Page* page) {
  page->Section("terrain", "Terrain (DTM hillshade)");
  const std::string path = Join(dir, "dtm.tif");
  if (!IsFile(path)) {
    page->Missing("terrain", "dtm.tif");
    page->End();
    return;
  }
  io::GeoTiffRaster r;
  try {
    r = io::ReadGeoTiff(path);
  } catch (const InputError& e) {
    page->Failed(e.what());
    page->End();
    return;
  }
  if (r.type != io::SampleType::kFloat32 || r.bands < 1) {
    page->Failed(path + ": expected a float32 raster");
    page->End();
    return;
  }
  std::vector<float> heights(static_cast<size_t>(r.width) * r.height);
  for (size_t i = 0; i < heights.size(); ++i) heights[i] = r.float_pixels[i * r.bands];
  const double nodata = r.nodata.value_or(kNan);
  std::vector<uint8_t> valid;
  const std::vector<uint8_t> shade =
      Hillshade(heights, r.width, r.height, r.geo.pixel_size_m, nodata, 315, 45, &valid);
  std::vector<double> finite;
  for (size_t i = 0; i < heights.size(); ++i) {
    if (valid[i]) finite.push_back(heights[i]);
  }
  const double lo = Quantile(finite, 0.01), hi = Quantile(finite, 0.99);
  cv::Mat bgra(r.height, r.width, CV_8UC4, cv::Scalar(0, 0, 0, 0));
  for (int y = 0; y < r.height; ++y) {
    for (int x = 0; x < r.width; ++x) {
      const size_t i = static_cast<size_t>(y) * r.width + x;
      if (!valid[i]) continue;
      const cv::Vec3b c = Ramp(hi > lo ? (heights[i] - lo) / (hi - lo) : 0.5);
      const double s = 0.35 + 0.65 * shade[i] / 255.0;
      bgra.at<cv::Vec4b>(y, x) =
          cv::Vec4b(cv::saturate_cast<uchar>(c[0] * s), cv::saturate_cast<uchar>(c[1] * s),
                    cv::saturate_cast<uchar>(c[2] * s), 255);
    }
  }
  // Small DTMs (1 m cells) are enlarged so they are not a postage stamp.
  cv::Mat shown = Downscale(bgra, options.thumbnail_max_px);
  const int min_side = std::min(600, options.thumbnail_max_px);
  if (std::max(shown.cols, shown.rows) < min_side) {
    const double s = static_cast<double>(min_side) / std::max(shown.cols, shown.rows);
    cv::resize(bgra, shown, cv::Size(std::lround(bgra.cols * s), std::lround(bgra.rows * s)), 0, 0,
               cv::INTER_NEAREST);
  }
  std::vector<uchar> png;
  cv::imencode(".png", shown, png);
  std::string t = "<table class=\"kv\">\n";
  Row(&t, "size",
      std::to_string(r.width) + " x " + std::to_string(r.height) + " cells of " +
          FormatNumber(r.geo.pixel_size_m, 2) + " m, EPSG:" + std::to_string(r.geo.epsg));
  Row(&t, "cells with data",
      FormatNumber(100.0 * finite.size() / std::max<size_t>(1, heights.size()), 1) + " %");
  Row(&t, "height (1st..99th percentile)", FormatNumber(lo, 2) + " .. " + FormatNumber(hi, 2) + " m");
  t += "</table>\n";
  page->body += t;
  page->body += "<figure>" + Img(DataUri("image/png", png), "DTM hillshade", shown.cols, shown.rows) +
                "<figcaption>hillshade (sun azimuth 315\u00b0, altitude 45\u00b0) over height colours, " +
                FormatNumber(lo, 1) + " m (blue) .. " + FormatNumber(hi, 1) +
                " m (white)</figcaption></figure>\n";
  page->Have("terrain");
  page->End();
}

// COLMAP points3D.txt: POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)*.
void ReadPoints3D(const std::string& path, std::vector<double>* errors_px,
                  std::vector<double>* track_lengths) {
  const std::string text = ReadTextFile(path);
  std::istringstream in(text);
  std::string line;
  int line_number = 0;
  std::vector<std::string> fields;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string_view trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    fields.clear();
    std::istringstream ls{std::string(trimmed)};
    std::string f;
    while (ls >> f) fields.push_back(f);
    if (fields.size() < 8 || (fields.size() - 8) % 2 != 0) {
      throw InputError(path, line_number,
                       "expected POINT3D_ID X Y Z R G B ERROR and (IMAGE_ID POINT2D_IDX) pairs, found " +
                           std::to_string(fields.size()) + " fields");
    }
    double error = 0;
    if (!ParseDouble(fields[7], &error) || !std::isfinite(error) || error < 0) {
      throw InputError(path, line_number,
                       "ERROR (column 8) is not a non-negative number: '" + fields[7] + "'");
    }
    errors_px->push_back(error);
    track_lengths->push_back(static_cast<double>((fields.size() - 8) / 2));
  }
}

void ResidualsSection(const std::string& dir, const HtmlReportOptions& options, Page* page) {
  page->Section("residuals", "Residuals (SfM points)");
  const std::string path = Join(Join(dir, "sparse"), "points3D.txt");
  if (!IsFile(path)) {
    page->Missing("residuals", "sparse/points3D.txt");
    page->End();
    return;
  }
  std::vector<double> errors, tracks;
  try {
    ReadPoints3D(path, &errors, &tracks);
  } catch (const InputError& e) {
    page->Failed(e.what());
    page->End();
    return;
  }
  if (errors.empty()) {
    page->Missing("residuals", "sparse/points3D.txt has no points");
    page->End();
    return;
  }
  double sum_e = 0, sum_t = 0;
  for (size_t i = 0; i < errors.size(); ++i) sum_e += errors[i], sum_t += tracks[i];
  std::string t = "<table class=\"kv\">\n";
  Row(&t, "points", std::to_string(errors.size()));
  Row(&t, "mean reprojection error",
      FormatNumber(sum_e / errors.size(), 3) + " px (median " + FormatNumber(Quantile(errors, 0.5), 3) +
          " px)");
  Row(&t, "mean track length", FormatNumber(sum_t / tracks.size(), 2) + " observations");
  t += "</table>\n";
  page->body += t;
  const double emax = std::max(1e-3, Quantile(errors, 0.99) * 1.05);
  const double tmax = *std::max_element(tracks.begin(), tracks.end());
  const int tbins = std::clamp(static_cast<int>(tmax) - 1, 1, options.histogram_bins);
  page->body += "<div class=\"row\">\n";
  page->body += SvgHistogram(MakeHistogram(errors, options.histogram_bins, 0, emax),
                             "mean reprojection error per point", "px");
  page->body +=
      SvgHistogram(MakeHistogram(tracks, tbins, 2, std::max(3.0, tmax)), "track length", "observations");
  page->body += "</div>\n";
  page->Have("residuals");
  page->End();
}

void WarningsSection(const std::optional<JsonValue>& json, Page* page) {
  page->Section("warnings", "Warnings");
  if (!json) {
    page->Missing("warnings", "report.json");
  } else if ((*json)["warnings"].items().empty()) {
    page->body += "<p>none</p>\n";
    page->Have("warnings");
  } else {
    page->body += "<ul>\n";
    for (const JsonValue& w : (*json)["warnings"].items()) {
      page->body += "<li>" + HtmlEscape(w.StringOr("?")) + "</li>\n";
    }
    page->body += "</ul>\n";
    page->Have("warnings");
  }
  page->End();
}

const char kCss[] =
    "body{font-family:sans-serif;margin:24px auto;max-width:1200px;color:#222;background:#fff}"
    "h1{font-size:22px}h2{font-size:18px;border-bottom:1px solid #ccc;padding-bottom:4px;margin-top:28px}"
    "table{border-collapse:collapse;margin:8px 0}th,td{padding:3px 10px;text-align:left;vertical-align:top}"
    "table.kv th{color:#555;font-weight:normal}table.grid td,table.grid th{border:1px solid #ddd}"
    "figure{display:inline-block;margin:6px 12px 6px 0}figcaption{font-size:12px;color:#555}"
    "img{max-width:560px;height:auto;border:1px solid #ccc}.row{display:flex;flex-wrap:wrap;gap:12px}"
    ".na{color:#888;font-style:italic}.err{color:#b00020}nav a{margin-right:12px}";

}  // namespace

HtmlReportResult WriteHtmlReport(const std::string& out_dir, const HtmlReportOptions& options) {
  const std::string invalid = options.Validate();
  if (!invalid.empty()) throw OptionsError("HtmlReportOptions: " + invalid);
  if (!IsDirectory(out_dir))
    throw InputError(out_dir, 0, "not a directory (expected an orthofuse output folder)");
  HtmlReportResult result;
  result.path = Join(out_dir, options.file_name);
  Page page{"", &result};

  std::optional<JsonValue> json;
  std::string json_error;
  const std::string json_path = Join(out_dir, "report.json");
  if (IsFile(json_path)) {
    try {
      json = ParseJson(ReadTextFile(json_path), json_path);
      if (!json->is_object()) {
        json.reset();
        json_error = json_path + ": expected a JSON object";
      }
    } catch (const InputError& e) {
      json_error = e.what();
    }
  }
  std::optional<io::GeoTiffRaster> ortho;
  std::string ortho_error;
  const std::string ortho_path = Join(out_dir, "ortho.tif");
  if (IsFile(ortho_path)) {
    try {
      ortho = io::ReadGeoTiff(ortho_path, options.thumbnail_max_px);  // an overview, not the full raster
    } catch (const InputError& e) {
      ortho_error = e.what();
    }
  }

  SummarySection(json, json_error, &page);
  TimingsSection(json, &page);
  TrajectorySection(out_dir, options, ortho, &page);
  OrthoSection(ortho, ortho_error, options, &page);
  ortho.reset();  // free the raster before the DTM is read
  TerrainSection(out_dir, options, &page);
  ResidualsSection(out_dir, options, &page);
  WarningsSection(json, &page);

  const std::string folder = options.folder_label.empty() ? out_dir : options.folder_label;
  const std::string title = options.title.empty() ? "orthofuse report: " + folder : options.title;
  std::time_t now = std::time(nullptr);
  char when[64];
  std::strftime(when, sizeof(when), "%Y-%m-%d %H:%M:%S UTC", std::gmtime(&now));
  std::string html;
  html.reserve(page.body.size() + 4096);
  html += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>" +
          HtmlEscape(title) + "</title>\n<style>" + kCss + "</style>\n</head>\n<body>\n<h1>" +
          HtmlEscape(title) + "</h1>\n";
  html +=
      "<p>written " + std::string(when) + " by orthofuse report from " + HtmlEscape(folder) + "</p>\n<nav>";
  for (const char* id :
       {"summary", "timings", "trajectory", "orthophoto", "terrain", "residuals", "warnings"}) {
    html += "<a href=\"#" + std::string(id) + "\">" + id + "</a>";
  }
  html += "</nav>\n" + page.body + "</body>\n</html>\n";
  WriteTextFileAtomically(result.path, html);
  result.bytes = html.size();
  return result;
}

}  // namespace report
}  // namespace orthofuse
