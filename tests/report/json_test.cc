// report/json.h: the strict JSON reader of report.json and the escapers.
#include "orthofuse/report/json.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace report {
namespace {

using ::testing::HasSubstr;

TEST(Json, ParsesNestedDocument) {
  const JsonValue v = ParseJson(R"({"a": 1.5e3, "b": [true, false, null, -0.25], "c": {"d": "x\ty\u00e9"},
    "e": [], "f": {}})",
                                "doc.json");
  ASSERT_TRUE(v.is_object());
  EXPECT_DOUBLE_EQ(v["a"].NumberOr(0), 1500.0);
  ASSERT_EQ(v["b"].items().size(), 4u);
  EXPECT_TRUE(v["b"].items()[0].BoolOr(false));
  EXPECT_FALSE(v["b"].items()[1].BoolOr(true));
  EXPECT_TRUE(v["b"].items()[2].is_null());
  EXPECT_DOUBLE_EQ(v["b"].items()[3].NumberOr(0), -0.25);
  EXPECT_EQ(v["c"]["d"].StringOr(""), "x\ty\xc3\xa9");
  EXPECT_TRUE(v["e"].is_array());
  EXPECT_TRUE(v["e"].items().empty());
  EXPECT_TRUE(v["f"].is_object());
  // Missing members and wrong types fall back.
  EXPECT_TRUE(v["zz"].is_null());
  EXPECT_TRUE(v["a"]["x"].is_null());
  EXPECT_TRUE(std::isnan(v["c"].NumberOr(NAN)));
  EXPECT_EQ(v["a"].StringOr("fallback"), "fallback");
  EXPECT_TRUE(v.Has("e"));
  EXPECT_FALSE(v.Has("zz"));
}

TEST(Json, DecodesSurrogatePairs) {
  const JsonValue v = ParseJson(R"("\ud83d\ude00")", "s");
  EXPECT_EQ(v.StringOr(""), "\xf0\x9f\x98\x80");
}

void ExpectError(const std::string& text, const std::string& what) {
  try {
    ParseJson(text, "r.json");
    ADD_FAILURE() << "no error for " << text;
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr(what)) << text;
  }
}

TEST(Json, ErrorsNameFileLineAndColumn) {
  ExpectError("{\"a\": 1,\n  \"b\": }", "r.json:2: expected a value at column 8");
  ExpectError("{\"a\" 1}", "r.json:1: expected ':' after member \"a\"");
  ExpectError("[1, 2", "expected ',' or ']' in an array");
  ExpectError("{\"a\": 1} x", "expected the end of the document");
  ExpectError("\"abc", "unterminated string");
  ExpectError("01", "expected the end of the document");
  ExpectError("1.", "expected digits after '.'");
  ExpectError("\"\\q\"", "unknown escape");
  ExpectError("nul", "expected a value");
  ExpectError("", "expected a value");
  ExpectError(std::string(201, '[') + std::string(201, ']'), "nesting deeper than 200 levels");
  EXPECT_NO_THROW(ParseJson(std::string(200, '[') + std::string(200, ']'), "ok"));
}

TEST(Json, QuoteRoundTripsAndHtmlEscapes) {
  const std::string s = "a\"b\\c\nd\x01";
  EXPECT_EQ(JsonQuote(s), "\"a\\\"b\\\\c\\nd\\u0001\"");
  EXPECT_EQ(ParseJson(JsonQuote(s), "q").StringOr(""), s);
  EXPECT_EQ(HtmlEscape("<a href=\"x\">&'</a>"), "&lt;a href=&quot;x&quot;&gt;&amp;&#39;&lt;/a&gt;");
}

}  // namespace
}  // namespace report
}  // namespace orthofuse
