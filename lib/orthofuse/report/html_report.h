// report.html: one self-contained HTML file (no external resources, no
// scripts) summarising an orthofuse output folder, in the spirit of the ODM
// quality report. It reads whatever the folder holds (pipeline/pipeline.h
// lists the files) and writes <out_dir>/report.html atomically:
//
//   section     from                     shows
//   summary     report.json              input, frames registered, points, RMSEs, GSD, EPSG, totals
//   timings     report.json "stages"     wall and CPU seconds per stage (SVG bars)
//   trajectory  prior_trajectory.txt,    plan view east/north in the ENU world (SVG), prior vs refined,
//               trajectory.txt           histograms of |refined - prior| per frame (horizontal, vertical, cm)
//   orthophoto  ortho.tif                thumbnail (JPEG) and coverage map (alpha, PNG)
//   terrain     dtm.tif                  colour hillshade (PNG), height range
//   residuals   sparse/points3D.txt      histograms of the mean reprojection error per point (px) and of
//                                        the track length
//   warnings    report.json "warnings"
//
// A missing file makes its section say "not available"; a file that cannot
// be read (bad JSON, malformed line) makes it show the InputError message
// (file:line: problem), listed in HtmlReportResult::problems too; the report
// is still written. Images are embedded as base64 data URIs, charts as
// inline SVG. Rasters are read at full resolution and downscaled
// (memory: one ortho raster, width * height * 4 bytes, at a time).
//
// report.json members read (as pipeline::PipelineReport::ToJson writes
// them; all optional, null = not available): input, kind, frames,
// registered_frames, features, pairs, verified_pairs, matches, points3D,
// mean_track_length, reprojection_rmse_px, gnss_residual_rms_m,
// attitude_residual_rms_deg, prior_position_change_rms_m, gnss_used,
// gnss_rejected, terrain_source, ortho_terrain, terrain_fusion {points_kept,
// offset_m, residual_rms_before_m, residual_rms_after_m}, ortho {epsg, gsd_m,
// width, height, coverage}, total_wall_s, total_cpu_s, stages [{name,
// wall_s, cpu_s, summary}], warnings [string], outputs [string]. The struct
// member names (num_frames, num_registered, num_points3D, ortho_epsg,
// ortho_gsd_m, ortho_width, ortho_height) are accepted too.
//
//   report::HtmlReportResult r = report::WriteHtmlReport("out/");
//   for (const std::string& p : r.problems) ...   // r.path == "out/report.html"
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace orthofuse {
namespace report {

struct HtmlReportOptions {
  int thumbnail_max_px = 1200;  // longest side of the embedded ortho / coverage / DTM images, px (64..8192)
  int jpeg_quality = 85;        // ortho thumbnail JPEG quality (1..100)
  int histogram_bins = 40;      // bins of every histogram (1..1000)
  std::string file_name = "report.html";  // written into out_dir (a plain file name, no '/')
  std::string title;                      // page title; empty = "orthofuse report: <folder_label>"
  // The output folder as the page names it; empty = out_dir (the pipeline
  // writes into a staging folder and passes the final one here).
  std::string folder_label;

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct HtmlReportResult {
  std::string path;                   // the file written
  size_t bytes = 0;                   // its size
  std::vector<std::string> sections;  // sections with content, e.g. "summary", "orthophoto"
  std::vector<std::string> missing;   // sections without their input file ("not available")
  std::vector<std::string> problems;  // inputs that could not be read: "file:line: problem"
};

// Writes out_dir/<options.file_name>. Throws InputError(out_dir, 0, ...) when
// out_dir is not a directory, OptionsError for bad options,
// std::runtime_error when the file cannot be written.
HtmlReportResult WriteHtmlReport(const std::string& out_dir, const HtmlReportOptions& options = {});

}  // namespace report
}  // namespace orthofuse
