// A small YAML reader for the sensor.yaml / flight.yaml files of the flight
// format (docs/flight_format.md). It supports the subset those files use:
// block maps by indentation, block sequences ("- x"), flow sequences
// ("[1, 2, 3]", may span lines, may nest), flow maps ("{a: 1}"), quoted and
// plain scalars, '#' comments, "%YAML" directives, "---" and "!!tags".
// Every node keeps its line so that errors name file and line.
#pragma once

#include <Eigen/Core>
#include <string>
#include <utility>
#include <vector>

namespace orthofuse {

struct YamlNode {
  enum class Kind { kNull, kScalar, kSequence, kMap };
  Kind kind = Kind::kNull;
  int line = 0;
  std::string scalar;                                  // kScalar
  std::vector<YamlNode> items;                         // kSequence
  std::vector<std::pair<std::string, YamlNode>> map;  // kMap (document order)

  const YamlNode* Find(const std::string& key) const;
};

// A parsed file with typed accessors that throw InputError(file, line, ...).
class YamlFile {
 public:
  static YamlFile Load(const std::string& path);
  static YamlFile Parse(std::string name, const std::string& text);

  const std::string& path() const { return path_; }
  const YamlNode& root() const { return root_; }
  bool Has(const std::string& key) const { return root_.Find(key) != nullptr; }

  // Top-level keys. Missing required keys fail naming the key.
  double Double(const std::string& key) const;
  double DoubleOr(const std::string& key, double fallback) const;
  int64_t Int(const std::string& key) const;
  int64_t IntOr(const std::string& key, int64_t fallback) const;
  std::string StringOr(const std::string& key, const std::string& fallback) const;
  // A flow or block sequence of numbers; expected_size 0 accepts any size.
  std::vector<double> Doubles(const std::string& key, size_t expected_size) const;
  // A 4x4 matrix given as {rows: 4, cols: 4, data: [16 numbers]} (EuRoC) or
  // as a flat list of 16 numbers; row-major.
  Eigen::Matrix4d Matrix4(const std::string& key) const;

  // Node-level helpers (for nested maps).
  double NodeDouble(const YamlNode& node, const std::string& what) const;
  std::vector<double> NodeDoubles(const YamlNode& node, const std::string& what,
                                  size_t expected_size) const;
  [[noreturn]] void Fail(int line, const std::string& problem) const;

 private:
  const YamlNode& Require(const std::string& key) const;
  std::string path_;
  YamlNode root_;
};

}  // namespace orthofuse
