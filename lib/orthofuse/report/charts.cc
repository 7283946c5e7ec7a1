#include "orthofuse/report/charts.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "orthofuse/report/json.h"

namespace orthofuse {
namespace report {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string Fmt(const char* format, double x) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), format, x);
  return buf;
}

// Coordinates in SVG user units with two decimals.
std::string C(double x) { return Fmt("%.2f", x); }

// A "nice" tick step (1, 2 or 5 times a power of ten) giving about n ticks.
double NiceStep(double range, int n) {
  if (!(range > 0)) return 1;
  const double raw = range / n;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

std::string TickLabel(double v, double step) {
  const int digits = step >= 1 ? 0 : std::min(6, static_cast<int>(std::ceil(-std::log10(step))));
  std::string s = FormatNumber(std::abs(v) < step * 1e-6 ? 0.0 : v, digits);
  return s;
}

std::string SvgOpen(int w, int h) {
  return "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(w) + "\" height=\"" +
         std::to_string(h) + "\" viewBox=\"0 0 " + std::to_string(w) + " " + std::to_string(h) +
         "\" font-family=\"sans-serif\" font-size=\"12\">\n";
}

std::string Text(double x, double y, const std::string& s, const char* anchor = "middle",
                 const char* extra = "") {
  return "<text x=\"" + C(x) + "\" y=\"" + C(y) + "\" text-anchor=\"" + anchor + "\"" + extra + ">" +
         HtmlEscape(s) + "</text>\n";
}

}  // namespace

int Histogram::Total() const {
  int n = below + above + invalid;
  for (const int c : counts) n += c;
  return n;
}

Histogram MakeHistogram(const std::vector<double>& values, int bins, double min, double max) {
  Histogram h;
  bins = std::max(1, bins);
  if (!(max > min) || !std::isfinite(min) || !std::isfinite(max)) {
    const double c = std::isfinite(min) ? min : 0.0;
    min = c - 0.5;
    max = c + 0.5;
    bins = 1;
  }
  h.min = min;
  h.max = max;
  h.counts.assign(bins, 0);
  const double w = (max - min) / bins;
  for (const double v : values) {
    if (!std::isfinite(v)) {
      ++h.invalid;
    } else if (v < min) {
      ++h.below;
    } else if (v > max) {
      ++h.above;
    } else {
      const int i = std::min(bins - 1, static_cast<int>((v - min) / w));
      ++h.counts[i];
    }
  }
  return h;
}

double Quantile(std::vector<double> values, double q) {
  values.erase(std::remove_if(values.begin(), values.end(), [](double v) { return !std::isfinite(v); }),
               values.end());
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(values.begin(), values.end());
  const double pos = std::clamp(q, 0.0, 1.0) * (values.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  if (i + 1 >= values.size()) return values.back();
  const double f = pos - i;
  return values[i] * (1 - f) + values[i + 1] * f;
}

std::string SvgHistogram(const Histogram& h, const std::string& title, const std::string& x_unit) {
  const int w = 520, ht = 300;
  const double left = 56, right = 16, top = 30, bottom = 48;
  const double pw = w - left - right, ph = ht - top - bottom;
  int max_count = 1;
  for (const int c : h.counts) max_count = std::max(max_count, c);
  std::string s = SvgOpen(w, ht);
  s += Text(w / 2.0, 18, title, "middle", " font-weight=\"bold\"");
  s += "<rect x=\"" + C(left) + "\" y=\"" + C(top) + "\" width=\"" + C(pw) + "\" height=\"" + C(ph) +
       "\" fill=\"#fafafa\" stroke=\"#999\"/>\n";
  const double bw = h.counts.empty() ? 0 : pw / h.counts.size();
  for (size_t i = 0; i < h.counts.size(); ++i) {
    if (h.counts[i] == 0) continue;
    const double bh = ph * h.counts[i] / max_count;
    s += "<rect x=\"" + C(left + i * bw) + "\" y=\"" + C(top + ph - bh) + "\" width=\"" +
         C(std::max(0.5, bw - 1)) + "\" height=\"" + C(bh) + "\" fill=\"#4c78a8\"><title>" +
         FormatNumber(h.min + i * h.BinWidth(), 3) + " .. " +
         FormatNumber(h.min + (i + 1) * h.BinWidth(), 3) + ": " + std::to_string(h.counts[i]) +
         "</title></rect>\n";
  }
  // x ticks
  const double step = NiceStep(h.max - h.min, 6);
  for (double v = std::ceil(h.min / step) * step; v <= h.max + step * 1e-9; v += step) {
    const double x = left + (v - h.min) / (h.max - h.min) * pw;
    s += "<line x1=\"" + C(x) + "\" y1=\"" + C(top + ph) + "\" x2=\"" + C(x) + "\" y2=\"" + C(top + ph + 4) +
         "\" stroke=\"#333\"/>\n";
    s += Text(x, top + ph + 16, TickLabel(v, step));
  }
  // y ticks
  const double ystep = std::max(1.0, NiceStep(max_count, 4));
  for (double v = 0; v <= max_count + 1e-9; v += ystep) {
    const double y = top + ph - ph * v / max_count;
    s += "<line x1=\"" + C(left - 4) + "\" y1=\"" + C(y) + "\" x2=\"" + C(left) + "\" y2=\"" + C(y) +
         "\" stroke=\"#333\"/>\n";
    s += Text(left - 6, y + 4, TickLabel(v, ystep), "end");
  }
  std::string note = x_unit;
  if (h.above + h.below + h.invalid > 0) {
    note += "   (" + std::to_string(h.below) + " below, " + std::to_string(h.above) + " above the range";
    if (h.invalid > 0) note += ", " + std::to_string(h.invalid) + " invalid";
    note += ")";
  }
  s += Text(left + pw / 2, ht - 10, note);
  s += "</svg>\n";
  return s;
}

std::string SvgXyPlot(const std::vector<Series>& series, const std::string& x_label,
                      const std::string& y_label, bool equal_aspect, int width_px, int height_px) {
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const Series& s : series) {
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]);
      y1 = std::max(y1, s.y[i]);
    }
  }
  if (!std::isfinite(x0)) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  if (!(x1 > x0)) x0 -= 0.5, x1 += 0.5;
  if (!(y1 > y0)) y0 -= 0.5, y1 += 0.5;
  // 4 % margin around the data.
  const double mx = 0.04 * (x1 - x0), my = 0.04 * (y1 - y0);
  x0 -= mx, x1 += mx, y0 -= my, y1 += my;
  const double left = 64, right = 16, top = 16, bottom = 60;
  double pw = width_px - left - right, ph = height_px - top - bottom;
  double sx = pw / (x1 - x0), sy = ph / (y1 - y0);
  if (equal_aspect) {
    const double s = std::min(sx, sy);
    // Grow the data range of the longer side so the plot keeps its size.
    const double cx = 0.5 * (x0 + x1), cy = 0.5 * (y0 + y1);
    x0 = cx - pw / s / 2, x1 = cx + pw / s / 2;
    y0 = cy - ph / s / 2, y1 = cy + ph / s / 2;
    sx = sy = s;
  }
  auto px = [&](double x) { return left + (x - x0) * sx; };
  auto py = [&](double y) { return top + ph - (y - y0) * sy; };
  std::string out = SvgOpen(width_px, height_px);
  out += "<rect x=\"" + C(left) + "\" y=\"" + C(top) + "\" width=\"" + C(pw) + "\" height=\"" + C(ph) +
         "\" fill=\"#fafafa\" stroke=\"#999\"/>\n";
  const double xs = NiceStep(x1 - x0, 7), ys = NiceStep(y1 - y0, 6);
  for (double v = std::ceil(x0 / xs) * xs; v <= x1; v += xs) {
    out += "<line x1=\"" + C(px(v)) + "\" y1=\"" + C(top) + "\" x2=\"" + C(px(v)) + "\" y2=\"" + C(top + ph) +
           "\" stroke=\"#e3e3e3\"/>\n";
    out += Text(px(v), top + ph + 16, TickLabel(v, xs));
  }
  for (double v = std::ceil(y0 / ys) * ys; v <= y1; v += ys) {
    out += "<line x1=\"" + C(left) + "\" y1=\"" + C(py(v)) + "\" x2=\"" + C(left + pw) + "\" y2=\"" +
           C(py(v)) + "\" stroke=\"#e3e3e3\"/>\n";
    out += Text(left - 6, py(v) + 4, TickLabel(v, ys), "end");
  }
  out += Text(left + pw / 2, height_px - 28, x_label);
  out += "<text x=\"14\" y=\"" + C(top + ph / 2) + "\" text-anchor=\"middle\" transform=\"rotate(-90 14 " +
         C(top + ph / 2) + ")\">" + HtmlEscape(y_label) + "</text>\n";
  double legend_x = left;
  for (const Series& s : series) {
    std::string d;
    bool pen_down = false;
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        pen_down = false;
        continue;
      }
      d += (pen_down ? "L" : "M") + C(px(s.x[i])) + " " + C(py(s.y[i])) + " ";
      pen_down = true;
    }
    const std::string dash = s.dashed ? " stroke-dasharray=\"6 4\"" : "";
    if (!d.empty()) {
      out += "<path d=\"" + d + "\" fill=\"none\" stroke=\"" + HtmlEscape(s.color) +
             "\" stroke-width=\"1.6\"" + dash + "/>\n";
    }
    if (s.markers) {
      for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
        out += "<circle cx=\"" + C(px(s.x[i])) + "\" cy=\"" + C(py(s.y[i])) + "\" r=\"2.2\" fill=\"" +
               HtmlEscape(s.color) + "\"/>\n";
      }
    }
    const double ly = height_px - 8;
    out += "<line x1=\"" + C(legend_x) + "\" y1=\"" + C(ly - 4) + "\" x2=\"" + C(legend_x + 24) + "\" y2=\"" +
           C(ly - 4) + "\" stroke=\"" + HtmlEscape(s.color) + "\" stroke-width=\"2\"" + dash + "/>\n";
    out += Text(legend_x + 30, ly, s.name, "start");
    legend_x += 40 + 7.0 * s.name.size();
  }
  out += "</svg>\n";
  return out;
}

std::string SvgBarChart(const std::vector<std::string>& labels, const std::vector<double>& a,
                        const std::vector<double>& b, const std::string& a_name, const std::string& b_name,
                        const std::string& unit) {
  const size_t n = labels.size();
  const int w = 760;
  const double left = 110, right = 90, top = 28, row = 34, bar = 12;
  const int ht = static_cast<int>(top + row * std::max<size_t>(n, 1) + 30);
  double vmax = 0;
  for (size_t i = 0; i < n; ++i) {
    if (i < a.size() && std::isfinite(a[i])) vmax = std::max(vmax, a[i]);
    if (i < b.size() && std::isfinite(b[i])) vmax = std::max(vmax, b[i]);
  }
  if (!(vmax > 0)) vmax = 1;
  const double pw = w - left - right;
  std::string s = SvgOpen(w, ht);
  s += "<rect x=\"" + C(left) + "\" y=\"8\" width=\"12\" height=\"10\" fill=\"#4c78a8\"/>\n";
  s += Text(left + 16, 17, a_name + " (" + unit + ")", "start");
  s += "<rect x=\"" + C(left + 150) + "\" y=\"8\" width=\"12\" height=\"10\" fill=\"#f58518\"/>\n";
  s += Text(left + 166, 17, b_name + " (" + unit + ")", "start");
  for (size_t i = 0; i < n; ++i) {
    const double y = top + row * i;
    s += Text(left - 8, y + bar + 4, labels[i], "end");
    const double va = i < a.size() ? a[i] : std::numeric_limits<double>::quiet_NaN();
    const double vb = i < b.size() ? b[i] : std::numeric_limits<double>::quiet_NaN();
    if (std::isfinite(va)) {
      s += "<rect x=\"" + C(left) + "\" y=\"" + C(y + 2) + "\" width=\"" + C(std::max(0.0, va) / vmax * pw) +
           "\" height=\"" + C(bar) + "\" fill=\"#4c78a8\"/>\n";
      s += Text(left + std::max(0.0, va) / vmax * pw + 4, y + bar, FormatNumber(va, 3), "start");
    }
    if (std::isfinite(vb)) {
      s += "<rect x=\"" + C(left) + "\" y=\"" + C(y + 2 + bar) + "\" width=\"" +
           C(std::max(0.0, vb) / vmax * pw) + "\" height=\"" + C(bar) + "\" fill=\"#f58518\"/>\n";
      s += Text(left + std::max(0.0, vb) / vmax * pw + 4, y + 2 * bar + 2, FormatNumber(vb, 3), "start");
    }
  }
  s += "</svg>\n";
  return s;
}

std::vector<uint8_t> Hillshade(const std::vector<float>& heights_m, int width, int height,
                               double pixel_size_m, double nodata, double azimuth_deg, double altitude_deg,
                               std::vector<uint8_t>* valid) {
  const size_t n = static_cast<size_t>(width) * height;
  std::vector<uint8_t> shade(n, 0);
  if (valid) valid->assign(n, 0);
  if (width <= 0 || height <= 0 || heights_m.size() < n || !(pixel_size_m > 0)) return shade;
  auto ok = [&](int c, int r) {
    const float z = heights_m[static_cast<size_t>(r) * width + c];
    return std::isfinite(z) && z != nodata;
  };
  auto z = [&](int c, int r) { return static_cast<double>(heights_m[static_cast<size_t>(r) * width + c]); };
  const double az = azimuth_deg * kPi / 180, alt = altitude_deg * kPi / 180;
  // Light direction in (east, north, up).
  const double le = std::sin(az) * std::cos(alt), ln = std::cos(az) * std::cos(alt), lu = std::sin(alt);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      if (!ok(c, r)) continue;
      // dz/dcol from the neighbours that have data.
      const bool w_ok = c > 0 && ok(c - 1, r), e_ok = c + 1 < width && ok(c + 1, r);
      const bool n_ok = r > 0 && ok(c, r - 1), s_ok = r + 1 < height && ok(c, r + 1);
      double dz_dcol = 0, dz_drow = 0;
      if (w_ok && e_ok) {
        dz_dcol = (z(c + 1, r) - z(c - 1, r)) / 2;
      } else if (e_ok) {
        dz_dcol = z(c + 1, r) - z(c, r);
      } else if (w_ok) {
        dz_dcol = z(c, r) - z(c - 1, r);
      }
      if (n_ok && s_ok) {
        dz_drow = (z(c, r + 1) - z(c, r - 1)) / 2;
      } else if (s_ok) {
        dz_drow = z(c, r + 1) - z(c, r);
      } else if (n_ok) {
        dz_drow = z(c, r) - z(c, r - 1);
      }
      const double dz_de = dz_dcol / pixel_size_m;
      const double dz_dn = -dz_drow / pixel_size_m;  // rows run south
      const double norm = std::sqrt(dz_de * dz_de + dz_dn * dz_dn + 1);
      const double dot = (-dz_de * le - dz_dn * ln + lu) / norm;
      shade[static_cast<size_t>(r) * width + c] =
          static_cast<uint8_t>(std::lround(255 * std::clamp(dot, 0.0, 1.0)));
      if (valid) (*valid)[static_cast<size_t>(r) * width + c] = 255;
    }
  }
  return shade;
}

std::string Base64Encode(const uint8_t* data, size_t size) {
  static const char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((size + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 3 <= size; i += 3) {
    const uint32_t v = (uint32_t{data[i]} << 16) | (uint32_t{data[i + 1]} << 8) | data[i + 2];
    out.push_back(kAlphabet[(v >> 18) & 63]);
    out.push_back(kAlphabet[(v >> 12) & 63]);
    out.push_back(kAlphabet[(v >> 6) & 63]);
    out.push_back(kAlphabet[v & 63]);
  }
  if (i + 1 == size) {
    const uint32_t v = uint32_t{data[i]} << 16;
    out.push_back(kAlphabet[(v >> 18) & 63]);
    out.push_back(kAlphabet[(v >> 12) & 63]);
    out += "==";
  } else if (i + 2 == size) {
    const uint32_t v = (uint32_t{data[i]} << 16) | (uint32_t{data[i + 1]} << 8);
    out.push_back(kAlphabet[(v >> 18) & 63]);
    out.push_back(kAlphabet[(v >> 12) & 63]);
    out.push_back(kAlphabet[(v >> 6) & 63]);
    out.push_back('=');
  }
  return out;
}

std::string FormatNumber(double x, int digits) {
  if (!std::isfinite(x)) return "\u2014";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", std::clamp(digits, 0, 12), x);
  return buf;
}

}  // namespace report
}  // namespace orthofuse
