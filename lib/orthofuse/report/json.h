// A small strict JSON reader (RFC 8259) for the report.json files the
// pipeline writes, and a string escaper for writing JSON / HTML.
//
//   report::JsonValue v = report::ParseJson(ReadTextFile(path), path);
//   double wall_s = v["total_wall_s"].NumberOr(NAN);
//   for (const report::JsonValue& s : v["stages"].items()) ...
//
// Missing members and wrong types are not errors for the reader: operator[]
// on anything that is not an object returns a null value, NumberOr / StringOr
// return the fallback. Malformed text is: ParseJson throws InputError naming
// the file, the line and what was expected.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

namespace orthofuse {
namespace report {

class JsonValue {
 public:
  enum class Type { kNull, kBool, kNumber, kString, kArray, kObject };

  JsonValue() = default;
  static JsonValue Bool(bool b);
  static JsonValue Number(double x);
  static JsonValue String(std::string s);
  static JsonValue Array(std::vector<JsonValue> items);
  static JsonValue Object(std::map<std::string, JsonValue> members);

  Type type() const { return type_; }
  bool is_null() const { return type_ == Type::kNull; }
  bool is_number() const { return type_ == Type::kNumber; }
  bool is_string() const { return type_ == Type::kString; }
  bool is_array() const { return type_ == Type::kArray; }
  bool is_object() const { return type_ == Type::kObject; }

  // Member `key` of an object; a null value when absent or not an object.
  const JsonValue& operator[](const std::string& key) const;
  bool Has(const std::string& key) const;
  // Elements of an array (empty for anything else).
  const std::vector<JsonValue>& items() const { return items_; }
  // Members of an object in key order (empty for anything else).
  const std::map<std::string, JsonValue>& members() const { return members_; }

  double NumberOr(double fallback) const { return type_ == Type::kNumber ? number_ : fallback; }
  std::string StringOr(const std::string& fallback) const {
    return type_ == Type::kString ? string_ : fallback;
  }
  bool BoolOr(bool fallback) const { return type_ == Type::kBool ? bool_ : fallback; }

 private:
  Type type_ = Type::kNull;
  bool bool_ = false;
  double number_ = 0;
  std::string string_;
  std::vector<JsonValue> items_;
  std::map<std::string, JsonValue> members_;
};

// Parses a whole JSON document (one value, surrounding white space allowed).
// `name` (usually the file path) is used in errors: InputError(name, line,
// "expected ... at column C"). Nesting deeper than 200 levels is rejected.
JsonValue ParseJson(const std::string& text, const std::string& name);

// `s` as a JSON string literal with quotes ("a\"b\n" -> "\"a\\\"b\\n\"").
std::string JsonQuote(const std::string& s);

// `s` with & < > " ' replaced by HTML entities.
std::string HtmlEscape(const std::string& s);

}  // namespace report
}  // namespace orthofuse
