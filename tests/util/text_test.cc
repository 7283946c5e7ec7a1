#include "orthofuse/util/text.h"

#include <gtest/gtest.h>

#include <cmath>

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
