#include "orthofuse/util/text.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace {

TEST(ParseDouble, StrictWholeField) {
  double v = 0;
  EXPECT_TRUE(ParseDouble(" 1.25 ", &v));
  EXPECT_DOUBLE_EQ(v, 1.25);
  EXPECT_TRUE(ParseDouble("-3e-2", &v));
  EXPECT_DOUBLE_EQ(v, -0.03);
  EXPECT_TRUE(ParseDouble("+7", &v));
  EXPECT_DOUBLE_EQ(v, 7);
  EXPECT_TRUE(ParseDouble("NaN", &v));
  EXPECT_TRUE(std::isnan(v));
  EXPECT_FALSE(ParseDouble("1.2x", &v));
  EXPECT_FALSE(ParseDouble("", &v));
  EXPECT_FALSE(ParseDouble("inf", &v));
  EXPECT_FALSE(ParseDouble("1,2", &v));
}

TEST(ParseInt64, RejectsFractionsAndGarbage) {
  int64_t v = 0;
  EXPECT_TRUE(ParseInt64("1403636579763555584", &v));
  EXPECT_EQ(v, 1403636579763555584LL);
  EXPECT_FALSE(ParseInt64("12.5", &v));
  EXPECT_FALSE(ParseInt64("99999999999999999999", &v));
  EXPECT_FALSE(ParseInt64("abc", &v));
}

TEST(CsvFile, SkipsCommentsAndBlankLinesAndCountsLines) {
  CsvFile csv = CsvFile::FromText("mem.csv", "#t [ns], a , b\n\n1,2,3\n# comment\n4, 5 ,6\r\n");
  ASSERT_TRUE(csv.Next());
  EXPECT_EQ(csv.line_number(), 3);
  EXPECT_EQ(csv.Int64(0), 1);
  ASSERT_TRUE(csv.Next());
  EXPECT_EQ(csv.line_number(), 5);
  EXPECT_DOUBLE_EQ(csv.Double(1), 5);
  EXPECT_EQ(csv.Field(2), "6");
  EXPECT_FALSE(csv.Next());
  ASSERT_EQ(csv.header().size(), 3u);
  EXPECT_EQ(csv.header()[1], "a");
}

TEST(CsvFile, ErrorsNameFileLineAndColumn) {
  CsvFile csv = CsvFile::FromText("mem.csv", "#t,x\n1,2\n2,nan\n3,abc\n");
  ASSERT_TRUE(csv.Next());
  ASSERT_TRUE(csv.Next());
  try {
    csv.Double(1);
    FAIL() << "NaN accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "mem.csv");
    EXPECT_EQ(e.line(), 3);
    EXPECT_NE(e.problem().find("NaN"), std::string::npos) << e.what();
    EXPECT_NE(e.problem().find("'x'"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(std::isnan(csv.DoubleOrNan(1)));
  ASSERT_TRUE(csv.Next());
  EXPECT_THROW(csv.Double(1), InputError);
  EXPECT_THROW(csv.ExpectFields(3), InputError);
  EXPECT_STREQ(InputError("f", 4, "bad").what(), "f:4: bad");
  EXPECT_STREQ(InputError("f", 0, "bad").what(), "f: bad");
}

}  // namespace
}  // namespace orthofuse

namespace orthofuse {
namespace {

// AppendFixed / AppendInt write what printf writes, digit for digit: the
// COLMAP text outputs changed from printf to them and must not change.
TEST(AppendFixed, WritesWhatPrintfWrites) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::vector<double> values = {0.0,      -0.0,     0.5,         1.5,     2.5,       0.00005, -0.00005,
                                0.000049, 1e-300,   -1e-300,     1e300,   -123.45675, 1919.99995,
                                359.5,    0.123456, 1234567.0625, 1e-5,   99999.99995};
  for (int i = 0; i < 20000; ++i) values.push_back(unit(rng) * std::pow(10.0, (i % 12) - 3));
  for (int i = 0; i < 2000; ++i) values.push_back(std::round(unit(rng) * 1e6) / 1e4 + 0.00005);  // ties
  values.push_back(std::numeric_limits<double>::infinity());
  values.push_back(-std::numeric_limits<double>::infinity());
  values.push_back(std::numeric_limits<double>::quiet_NaN());
  values.push_back(std::numeric_limits<double>::max());
  for (int decimals : {0, 4, 6, 10, 17}) {
    for (double v : values) {
      std::string got = "x";
      AppendFixed(&got, v, decimals);
      char want[512];
      std::snprintf(want, sizeof(want), "x%.*f", decimals, v);
      ASSERT_EQ(got, want) << "decimals " << decimals;
    }
  }
  for (long long v : {0LL, -1LL, 1LL, 26248LL, -9223372036854775807LL - 1, 9223372036854775807LL}) {
    std::string got;
    AppendInt(&got, v);
    EXPECT_EQ(got, std::to_string(v));
  }
  std::string u;
  AppendUint(&u, 18446744073709551615ULL);
  EXPECT_EQ(u, "18446744073709551615");
}

}  // namespace
}  // namespace orthofuse
