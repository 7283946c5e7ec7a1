#include "orthofuse/util/yaml.h"

#include <gtest/gtest.h>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace {

const char* kEurocCamera = R"(%YAML:1.0
# General sensor definitions.
sensor_type: camera
comment: "VI-Sensor cam0 # not a comment"
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
nested:
  list:
    - 1
    - 2.5
  inline: {a: 1, b: [2, 3]}
)";

TEST(YamlFile, ParsesEurocSensorYaml) {
  const YamlFile y = YamlFile::Parse("cam.yaml", kEurocCamera);
  EXPECT_EQ(y.StringOr("sensor_type", ""), "camera");
  EXPECT_EQ(y.StringOr("comment", ""), "VI-Sensor cam0 # not a comment");
  EXPECT_DOUBLE_EQ(y.Double("rate_hz"), 20);
  const std::vector<double> k = y.Doubles("intrinsics", 4);
  EXPECT_DOUBLE_EQ(k[3], 248.375);
  const Eigen::Matrix4d m = y.Matrix4("T_BS");
  EXPECT_DOUBLE_EQ(m(0, 1), -0.999880929698);
  EXPECT_DOUBLE_EQ(m(2, 3), 0.00981073058949);
  EXPECT_DOUBLE_EQ(m(3, 3), 1.0);
  const YamlNode* nested = y.root().Find("nested");
  ASSERT_NE(nested, nullptr);
  const YamlNode* list = nested->Find("list");
  ASSERT_NE(list, nullptr);
  EXPECT_EQ(y.NodeDoubles(*list, "list", 2)[1], 2.5);
  const YamlNode* inl = nested->Find("inline");
  ASSERT_NE(inl, nullptr);
  EXPECT_EQ(y.NodeDoubles(*inl->Find("b"), "b", 2)[0], 2);
  EXPECT_DOUBLE_EQ(y.DoubleOr("missing", 4.5), 4.5);
}

TEST(YamlFile, ErrorsNameTheLine) {
  try {
    YamlFile::Parse("s.yaml", "a: 1\nrate_hz: fast\n").Double("rate_hz");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 2);
    EXPECT_NE(e.problem().find("rate_hz"), std::string::npos);
  }
  try {
    YamlFile::Parse("s.yaml", "a: 1\nv: [1, 2\n").Double("a");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 2);
  }
  try {
    YamlFile::Parse("s.yaml", "a: 1\n").Double("rate_hz");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(e.problem().find("missing required key 'rate_hz'"), std::string::npos);
  }
  EXPECT_THROW(YamlFile::Parse("s.yaml", "a: 1\na: 2\n"), InputError);
  EXPECT_THROW(YamlFile::Parse("s.yaml", "a: [1, 2]\n").Doubles("a", 3), InputError);
  EXPECT_THROW(YamlFile::Parse("s.yaml", "just a line\n"), InputError);
  EXPECT_THROW(YamlFile::Parse("s.yaml", "a: nan\n").Double("a"), InputError);
}

}  // namespace
}  // namespace orthofuse
