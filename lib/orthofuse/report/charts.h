// Building blocks of report.html: histograms, inline SVG charts, hillshade
// and base64. Plain data in, text or pixels out (no OpenCV in this header).
//
//   report::Histogram h = report::MakeHistogram(errors_px, 30, 0.0, 4.0);
//   std::string svg = report::SvgHistogram(h, "reprojection error", "px");
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace orthofuse {
namespace report {

// Counts of values in `bins` equal bins over [min, max]; values outside go
// to `below` / `above` (and are not drawn), NaN / inf to `invalid`.
struct Histogram {
  double min = 0;
  double max = 1;
  std::vector<int> counts;  // bin i covers [min + i * w, min + (i + 1) * w), the last one includes max
  int below = 0;
  int above = 0;
  int invalid = 0;
  double BinWidth() const { return counts.empty() ? 0 : (max - min) / counts.size(); }
  int Total() const;  // all values, including below, above and invalid
};

// bins >= 1 and max > min (else a single bin around min).
Histogram MakeHistogram(const std::vector<double>& values, int bins, double min, double max);

// The q-quantile (0..1) of the finite values (linear interpolation between
// order statistics); NaN when there are none.
double Quantile(std::vector<double> values, double q);

// An SVG bar chart of the histogram with axis ticks, the title and the unit
// of the x axis, and a note of the values outside the range.
std::string SvgHistogram(const Histogram& histogram, const std::string& title, const std::string& x_unit);

// A line of (x, y) points in an XY plot.
struct Series {
  std::string name;   // legend text
  std::string color;  // CSS colour, e.g. "#1f77b4"
  bool dashed = false;
  bool markers = false;  // small circles at the points
  std::vector<double> x, y;
};

// An SVG XY plot of the series (non-finite points are gaps). equal_aspect:
// one unit on x is as long as one on y (maps, trajectories).
std::string SvgXyPlot(const std::vector<Series>& series, const std::string& x_label,
                      const std::string& y_label, bool equal_aspect, int width_px = 760, int height_px = 520);

// Horizontal bars, two per label (e.g. wall and CPU seconds), with values.
std::string SvgBarChart(const std::vector<std::string>& labels, const std::vector<double>& a,
                        const std::vector<double>& b, const std::string& a_name, const std::string& b_name,
                        const std::string& unit);

// Hillshade of a north-up height grid (row 0 = north), 0..255: 255 *
// max(0, n . l) with n the surface normal from central differences
// (one-sided at edges and next to no-data cells) and l the light from
// azimuth_deg (clockwise from north) at altitude_deg above the horizon.
// A flat cell is 255 * sin(altitude). No-data cells (NaN or == nodata) are 0
// and set `valid` to 0 when valid != nullptr (else 255).
std::vector<uint8_t> Hillshade(const std::vector<float>& heights_m, int width, int height,
                               double pixel_size_m, double nodata, double azimuth_deg = 315,
                               double altitude_deg = 45, std::vector<uint8_t>* valid = nullptr);

// RFC 4648 base64 (with padding).
std::string Base64Encode(const uint8_t* data, size_t size);
inline std::string Base64Encode(const std::vector<uint8_t>& data) {
  return Base64Encode(data.data(), data.size());
}

// Number formatting for the report: `digits` after the point, "—" for NaN.
std::string FormatNumber(double x, int digits);

}  // namespace report
}  // namespace orthofuse
