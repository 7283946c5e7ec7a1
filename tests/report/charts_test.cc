// report/charts.h: histograms, SVG charts, hillshade, base64.
#include "orthofuse/report/charts.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <regex>
#include <string>
#include <vector>

namespace orthofuse {
namespace report {
namespace {

TEST(Histogram, CountsBinsAndOutliers) {
  const Histogram h = MakeHistogram({0, 0.5, 0.99, 1, 1.5, 2, -1, 3, NAN}, 2, 0, 2);
  ASSERT_EQ(h.counts.size(), 2u);
  EXPECT_EQ(h.counts[0], 3);  // 0, 0.5, 0.99
  EXPECT_EQ(h.counts[1], 3);  // 1, 1.5 and max itself
  EXPECT_EQ(h.below, 1);
  EXPECT_EQ(h.above, 1);
  EXPECT_EQ(h.invalid, 1);
  EXPECT_EQ(h.Total(), 9);
  EXPECT_DOUBLE_EQ(h.BinWidth(), 1.0);
  // Degenerate range: one bin around min.
  const Histogram d = MakeHistogram({5, 5}, 10, 5, 5);
  ASSERT_EQ(d.counts.size(), 1u);
  EXPECT_EQ(d.counts[0], 2);
}

TEST(Histogram, Quantile) {
  EXPECT_DOUBLE_EQ(Quantile({4, 1, 3, 2, NAN}, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(Quantile({4, 1, 3, 2}, 0), 1);
  EXPECT_DOUBLE_EQ(Quantile({4, 1, 3, 2}, 1), 4);
  EXPECT_DOUBLE_EQ(Quantile({0, 10}, 0.25), 2.5);
  EXPECT_TRUE(std::isnan(Quantile({NAN}, 0.5)));
}

int Count(const std::string& s, const std::string& what) {
  int n = 0;
  for (size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

TEST(Svg, HistogramDrawsOneBarPerNonEmptyBin) {
  const Histogram h = MakeHistogram({0.1, 0.2, 3.5, 9}, 10, 0, 4);
  const std::string svg = SvgHistogram(h, "err <x>", "px");
  EXPECT_EQ(Count(svg, "fill=\"#4c78a8\""), 2);
  EXPECT_THAT(svg, ::testing::HasSubstr("err &lt;x&gt;"));
  EXPECT_THAT(svg, ::testing::HasSubstr("(0 below, 1 above the range)"));
  EXPECT_EQ(svg.rfind("<svg", 0), 0u);
  EXPECT_EQ(Count(svg, "<svg"), Count(svg, "</svg>"));
}

// Pixel span (x, y) of the first path of an SVG.
std::pair<double, double> FirstPathSpan(const std::string& svg) {
  std::smatch m;
  EXPECT_TRUE(std::regex_search(svg, m, std::regex("d=\"M([0-9.]+) ([0-9.]+) L([0-9.]+) ([0-9.]+) \"")));
  if (m.size() < 5) return {0, 0};
  return {std::abs(std::stod(m[3]) - std::stod(m[1])), std::abs(std::stod(m[4]) - std::stod(m[2]))};
}

TEST(Svg, XyPlotEqualAspectKeepsUnitsSquare) {
  const Series diagonal{"d", "#000", false, false, {0, 10}, {0, 20}};
  const auto [ex, ey] = FirstPathSpan(SvgXyPlot({diagonal}, "e", "n", true));
  EXPECT_NEAR(ey / ex, 2.0, 0.01);
  const auto [fx, fy] = FirstPathSpan(SvgXyPlot({diagonal}, "e", "n", false));
  // Free aspect: each axis fills its side (680 x 444 px plot area, 4 % margins).
  EXPECT_NEAR(fx, 680 / 1.08, 0.02);
  EXPECT_NEAR(fy, 444 / 1.08, 0.02);
}

TEST(Svg, BarChartShowsValues) {
  const std::string svg = SvgBarChart({"fuse", "ortho"}, {0.5, 2}, {0.25, NAN}, "wall", "CPU", "s");
  EXPECT_THAT(svg, ::testing::HasSubstr(">0.500<"));
  EXPECT_THAT(svg, ::testing::HasSubstr(">2.000<"));
  EXPECT_THAT(svg, ::testing::HasSubstr(">0.250<"));
  EXPECT_EQ(Count(svg, "fill=\"#f58518\""), 2);  // the legend and one CPU bar (NaN has none)
}

TEST(Hillshade, PlanesGetTheLambertianShade) {
  const int w = 5, h = 4;
  const double p = 2.0;  // m per cell
  std::vector<float> flat(w * h, 12.0f), east_up(w * h), north_up(w * h);
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      east_up[r * w + c] = static_cast<float>(c * p);         // slope 1 rising east
      north_up[r * w + c] = static_cast<float>((h - r) * p);  // slope 1 rising north
    }
  }
  // Light from the north-west at 45 deg: l = (-0.5, 0.5, 0.7071).
  const std::vector<uint8_t> s_flat = Hillshade(flat, w, h, p, -9999);
  const std::vector<uint8_t> s_east = Hillshade(east_up, w, h, p, -9999);
  const std::vector<uint8_t> s_north = Hillshade(north_up, w, h, p, -9999);
  for (int i = 0; i < w * h; ++i) {
    EXPECT_EQ(s_flat[i], 180);  // 255 sin 45
    EXPECT_EQ(s_east[i], 218);  // 255 (0.5 + 0.7071) / sqrt 2 (faces west, towards the light)
    EXPECT_EQ(s_north[i], 37);  // 255 (-0.5 + 0.7071) / sqrt 2 (faces south)
  }
  // No data: 0 and not valid; its neighbours use one-sided differences.
  std::vector<float> holes = east_up;
  holes[1 * w + 2] = -9999;
  holes[2 * w + 2] = NAN;
  std::vector<uint8_t> valid;
  const std::vector<uint8_t> s = Hillshade(holes, w, h, p, -9999, 315, 45, &valid);
  EXPECT_EQ(s[1 * w + 2], 0);
  EXPECT_EQ(valid[1 * w + 2], 0);
  EXPECT_EQ(valid[2 * w + 2], 0);
  EXPECT_EQ(valid[0], 255);
  EXPECT_EQ(s[1 * w + 1], 218);
  EXPECT_EQ(s[1 * w + 3], 218);
}

TEST(Base64, Rfc4648Vectors) {
  auto enc = [](const std::string& s) {
    return Base64Encode(reinterpret_cast<const uint8_t*>(s.data()), s.size());
  };
  EXPECT_EQ(enc(""), "");
  EXPECT_EQ(enc("f"), "Zg==");
  EXPECT_EQ(enc("fo"), "Zm8=");
  EXPECT_EQ(enc("foo"), "Zm9v");
  EXPECT_EQ(enc("foob"), "Zm9vYg==");
  EXPECT_EQ(enc("fooba"), "Zm9vYmE=");
  EXPECT_EQ(enc("foobar"), "Zm9vYmFy");
  EXPECT_EQ(Base64Encode(std::vector<uint8_t>{0xff, 0xfe, 0x00}), "//4A");
}

TEST(Format, NumberAndNan) {
  EXPECT_EQ(FormatNumber(1.23456, 2), "1.23");
  EXPECT_EQ(FormatNumber(NAN, 2), "\u2014");
}

}  // namespace
}  // namespace report
}  // namespace orthofuse
