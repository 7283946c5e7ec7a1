// orthofuse report OUT: OUT/report.html from whatever the output folder holds.
#include <cstdio>
#include <string>

#include "args.h"
#include "commands.h"
#include "orthofuse/report/html_report.h"

namespace orthofuse {
namespace cli {

int RunReport(int argc, char** argv) {
  ArgParser p("orthofuse report OUT [options]",
              "Writes OUT/report.html: one self-contained HTML file (embedded images, inline SVG, no\n"
              "scripts) with the run summary and stage timings (report.json), the trajectory prior vs\n"
              "refined (prior_trajectory.txt, trajectory.txt), the ortho thumbnail and coverage map\n"
              "(ortho.tif), the DTM hillshade (dtm.tif) and residual histograms (sparse/points3D.txt).\n"
              "Missing files make their section say 'not available'. Docs: docs/report.md.");
  p.Positional("OUT", "an orthofuse output folder");
  p.Option("--thumbnail", "PX", "longest side of the embedded images, px", "1200");
  p.Option("--bins", "N", "histogram bins", "40");
  p.Option("--name", "FILE", "file name written in OUT", "report.html");
  p.Flag("--quiet", "print nothing but errors");
  if (!p.Parse(argc, argv)) return p.exit_code();
  report::HtmlReportOptions options;
  options.thumbnail_max_px = static_cast<int>(p.GetInt("--thumbnail", 64, 8192));
  options.histogram_bins = static_cast<int>(p.GetInt("--bins", 1, 1000));
  options.file_name = p.Get("--name");
  const report::HtmlReportResult r = report::WriteHtmlReport(p.Get("OUT"), options);
  for (const std::string& problem : r.problems)
    std::fprintf(stderr, "orthofuse report: warning: %s\n", problem.c_str());
  if (!p.Has("--quiet")) {
    std::string sections, missing;
    for (const std::string& s : r.sections) sections += " " + s;
    for (const std::string& s : r.missing) missing += " " + s;
    std::printf("wrote %s (%zu bytes); sections:%s%s%s\n", r.path.c_str(), r.bytes, sections.c_str(),
                missing.empty() ? "" : "; not available:", missing.c_str());
  }
  return r.problems.empty() ? kOk : kBadInput;
}

}  // namespace cli
}  // namespace orthofuse
