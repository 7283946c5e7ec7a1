#include "orthofuse/util/yaml.h"

#include <cmath>

#include "orthofuse/util/error.h"
#include "orthofuse/util/text.h"

namespace orthofuse {
namespace {

struct Line {
  int number;
  int indent;
  std::string text;  // without indentation and comment
};

// Removes a trailing comment: '#' at the start or after whitespace, outside quotes.
std::string StripComment(const std::string& s) {
  char quote = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (quote) {
      if (c == quote) quote = 0;
    } else if (c == '"' || c == '\'') {
      quote = c;
    } else if (c == '#' && (i == 0 || s[i - 1] == ' ' || s[i - 1] == '\t')) {
      return s.substr(0, i);
    }
  }
  return s;
}

std::string Unquote(std::string_view s) {
  s = Trim(s);
  if (s.size() >= 2 && ((s.front() == '"' && s.back() == '"') || (s.front() == '\'' && s.back() == '\''))) {
    return std::string(s.substr(1, s.size() - 2));
  }
  return std::string(s);
}

// Drops a leading "!!tag" (e.g. OpenCV's !!opencv-matrix).
std::string_view StripTag(std::string_view s) {
  s = Trim(s);
  if (s.substr(0, 2) == "!!") {
    const size_t sp = s.find_first_of(" \t");
    return sp == std::string_view::npos ? std::string_view() : Trim(s.substr(sp));
  }
  return s;
}

// Finds "key:" at depth 0 of a plain line; returns npos if none.
size_t FindKeyColon(const std::string& s) {
  char quote = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (quote) {
      if (c == quote) quote = 0;
      continue;
    }
    if (c == '"' || c == '\'') quote = c;
    else if (c == '[' || c == '{') return std::string::npos;
    else if (c == ':' && (i + 1 == s.size() || s[i + 1] == ' ' || s[i + 1] == '\t')) return i;
  }
  return std::string::npos;
}

class Parser {
 public:
  Parser(std::string name, const std::string& text) : name_(std::move(name)) {
    int number = 0;
    size_t pos = 0;
    while (pos <= text.size()) {
      size_t eol = text.find('\n', pos);
      if (eol == std::string::npos) eol = text.size();
      std::string raw = text.substr(pos, eol - pos);
      pos = eol + 1;
      ++number;
      if (!raw.empty() && raw.back() == '\r') raw.pop_back();
      for (char c : raw) {
        if (c == '\t') Fail(number, "tab characters are not allowed for indentation in YAML");
        if (c != ' ') break;
      }
      std::string body = StripComment(raw);
      std::string_view t = Trim(body);
      if (t.empty() || t[0] == '%' || t == "---" || t == "...") continue;
      int indent = 0;
      while (indent < static_cast<int>(body.size()) && body[indent] == ' ') ++indent;
      lines_.push_back({number, indent, std::string(t)});
      if (eol == text.size()) break;
    }
  }

  YamlNode ParseDocument() {
    if (lines_.empty()) {
      YamlNode n;
      n.kind = YamlNode::Kind::kMap;
      n.line = 1;
      return n;
    }
    YamlNode root = ParseBlock(lines_[0].indent);
    if (i_ < lines_.size()) Fail(lines_[i_].number, "unexpected indentation or content");
    return root;
  }

 private:
  [[noreturn]] void Fail(int line, const std::string& problem) const {
    throw InputError(name_, line, "YAML: " + problem);
  }

  YamlNode ParseBlock(int indent) {
    if (lines_[i_].text.rfind("- ", 0) == 0 || lines_[i_].text == "-") return ParseBlockSequence(indent);
    return ParseBlockMap(indent);
  }

  YamlNode ParseBlockSequence(int indent) {
    YamlNode seq;
    seq.kind = YamlNode::Kind::kSequence;
    seq.line = lines_[i_].number;
    while (i_ < lines_.size() && lines_[i_].indent == indent &&
           (lines_[i_].text.rfind("- ", 0) == 0 || lines_[i_].text == "-")) {
      const Line& l = lines_[i_];
      std::string rest = l.text == "-" ? std::string() : std::string(Trim(l.text.substr(2)));
      if (rest.empty()) {
        ++i_;
        if (i_ < lines_.size() && lines_[i_].indent > indent) seq.items.push_back(ParseBlock(lines_[i_].indent));
        else seq.items.push_back(YamlNode{YamlNode::Kind::kNull, l.number, "", {}, {}});
      } else {
        ++i_;
        seq.items.push_back(ParseInlineValue(rest, l.number));
      }
    }
    return seq;
  }

  YamlNode ParseBlockMap(int indent) {
    YamlNode map;
    map.kind = YamlNode::Kind::kMap;
    map.line = lines_[i_].number;
    while (i_ < lines_.size() && lines_[i_].indent == indent) {
      const Line l = lines_[i_];
      const size_t colon = FindKeyColon(l.text);
      if (colon == std::string::npos) Fail(l.number, "expected 'key: value', found '" + l.text + "'");
      std::string key = Unquote(l.text.substr(0, colon));
      if (map.Find(key)) Fail(l.number, "duplicate key '" + key + "'");
      std::string rest(StripTag(l.text.substr(colon + 1)));
      ++i_;
      if (rest.empty()) {
        if (i_ < lines_.size() && lines_[i_].indent > indent) {
          map.map.emplace_back(key, ParseBlock(lines_[i_].indent));
        } else if (i_ < lines_.size() && lines_[i_].indent == indent &&
                   lines_[i_].text.rfind("- ", 0) == 0) {
          map.map.emplace_back(key, ParseBlockSequence(indent));  // "key:\n- a" style
        } else {
          map.map.emplace_back(key, YamlNode{YamlNode::Kind::kNull, l.number, "", {}, {}});
        }
      } else {
        map.map.emplace_back(key, ParseInlineValue(rest, l.number));
      }
      map.map.back().second.line = l.number;
    }
    if (i_ < lines_.size() && lines_[i_].indent > indent) {
      Fail(lines_[i_].number, "unexpected indentation");
    }
    return map;
  }

  // A value on the rest of a line; flow collections may continue on the next lines.
  YamlNode ParseInlineValue(std::string text, int line) {
    if (!text.empty() && (text[0] == '[' || text[0] == '{')) {
      while (!Balanced(text)) {
        if (i_ >= lines_.size()) Fail(line, "unterminated flow collection");
        text += " " + lines_[i_].text;
        ++i_;
      }
      size_t pos = 0;
      YamlNode n = ParseFlow(text, &pos, line);
      if (!Trim(std::string_view(text).substr(pos)).empty()) Fail(line, "unexpected text after ']' or '}'");
      return n;
    }
    YamlNode n;
    n.kind = YamlNode::Kind::kScalar;
    n.line = line;
    n.scalar = Unquote(text);
    return n;
  }

  static bool Balanced(const std::string& s) {
    int depth = 0;
    char quote = 0;
    for (char c : s) {
      if (quote) {
        if (c == quote) quote = 0;
      } else if (c == '"' || c == '\'') {
        quote = c;
      } else if (c == '[' || c == '{') {
        ++depth;
      } else if (c == ']' || c == '}') {
        --depth;
      }
    }
    return depth <= 0;
  }

  YamlNode ParseFlow(const std::string& s, size_t* pos, int line) {
    auto skip_ws = [&] {
      while (*pos < s.size() && (s[*pos] == ' ' || s[*pos] == '\t')) ++*pos;
    };
    skip_ws();
    if (*pos >= s.size()) Fail(line, "missing value in flow collection");
    const char open = s[*pos];
    if (open == '[' || open == '{') {
      const char close = open == '[' ? ']' : '}';
      YamlNode n;
      n.kind = open == '[' ? YamlNode::Kind::kSequence : YamlNode::Kind::kMap;
      n.line = line;
      ++*pos;
      skip_ws();
      if (*pos < s.size() && s[*pos] == close) {
        ++*pos;
        return n;
      }
      while (true) {
        if (open == '{') {
          const size_t colon = s.find(':', *pos);
          if (colon == std::string::npos) Fail(line, "expected 'key: value' in flow map");
          std::string key = Unquote(std::string_view(s).substr(*pos, colon - *pos));
          *pos = colon + 1;
          n.map.emplace_back(key, ParseFlow(s, pos, line));
        } else {
          n.items.push_back(ParseFlow(s, pos, line));
        }
        skip_ws();
        if (*pos >= s.size()) Fail(line, std::string("missing '") + close + "'");
        if (s[*pos] == ',') {
          ++*pos;
          continue;
        }
        if (s[*pos] == close) {
          ++*pos;
          return n;
        }
        Fail(line, std::string("expected ',' or '") + close + "' in flow collection");
      }
    }
    // Scalar up to ',', ']' or '}' at depth 0 (quotes respected).
    size_t b = *pos;
    char quote = 0;
    while (*pos < s.size()) {
      const char c = s[*pos];
      if (quote) {
        if (c == quote) quote = 0;
      } else if (c == '"' || c == '\'') {
        quote = c;
      } else if (c == ',' || c == ']' || c == '}') {
        break;
      }
      ++*pos;
    }
    YamlNode n;
    n.kind = YamlNode::Kind::kScalar;
    n.line = line;
    n.scalar = Unquote(std::string_view(s).substr(b, *pos - b));
    return n;
  }

  std::string name_;
  std::vector<Line> lines_;
  size_t i_ = 0;
};

}  // namespace

const YamlNode* YamlNode::Find(const std::string& key) const {
  for (const auto& kv : map) {
    if (kv.first == key) return &kv.second;
  }
  return nullptr;
}

YamlFile YamlFile::Load(const std::string& path) { return Parse(path, ReadTextFile(path)); }

YamlFile YamlFile::Parse(std::string name, const std::string& text) {
  YamlFile f;
  f.path_ = name;
  f.root_ = Parser(std::move(name), text).ParseDocument();
  if (f.root_.kind != YamlNode::Kind::kMap) f.Fail(f.root_.line, "the document must be a map of keys");
  return f;
}

void YamlFile::Fail(int line, const std::string& problem) const { throw InputError(path_, line, problem); }

const YamlNode& YamlFile::Require(const std::string& key) const {
  const YamlNode* n = root_.Find(key);
  if (!n) Fail(0, "missing required key '" + key + "'");
  return *n;
}

double YamlFile::NodeDouble(const YamlNode& node, const std::string& what) const {
  double v;
  if (node.kind != YamlNode::Kind::kScalar || !ParseDouble(node.scalar, &v)) {
    Fail(node.line, "'" + what + "' must be a number, found '" + node.scalar + "'");
  }
  if (std::isnan(v)) Fail(node.line, "'" + what + "' is NaN where a number is required");
  return v;
}

std::vector<double> YamlFile::NodeDoubles(const YamlNode& node, const std::string& what,
                                          size_t expected_size) const {
  if (node.kind != YamlNode::Kind::kSequence) Fail(node.line, "'" + what + "' must be a list of numbers");
  if (expected_size != 0 && node.items.size() != expected_size) {
    Fail(node.line, "'" + what + "' must have " + std::to_string(expected_size) + " numbers, found " +
                        std::to_string(node.items.size()));
  }
  std::vector<double> out;
  out.reserve(node.items.size());
  for (size_t i = 0; i < node.items.size(); ++i) {
    out.push_back(NodeDouble(node.items[i], what + "[" + std::to_string(i) + "]"));
  }
  return out;
}

double YamlFile::Double(const std::string& key) const { return NodeDouble(Require(key), key); }

double YamlFile::DoubleOr(const std::string& key, double fallback) const {
  const YamlNode* n = root_.Find(key);
  return n && n->kind != YamlNode::Kind::kNull ? NodeDouble(*n, key) : fallback;
}

int64_t YamlFile::Int(const std::string& key) const {
  const YamlNode& n = Require(key);
  int64_t v;
  if (n.kind != YamlNode::Kind::kScalar || !ParseInt64(n.scalar, &v)) {
    Fail(n.line, "'" + key + "' must be an integer, found '" + n.scalar + "'");
  }
  return v;
}

int64_t YamlFile::IntOr(const std::string& key, int64_t fallback) const {
  return Has(key) && root_.Find(key)->kind != YamlNode::Kind::kNull ? Int(key) : fallback;
}

std::string YamlFile::StringOr(const std::string& key, const std::string& fallback) const {
  const YamlNode* n = root_.Find(key);
  if (!n || n->kind == YamlNode::Kind::kNull) return fallback;
  if (n->kind != YamlNode::Kind::kScalar) Fail(n->line, "'" + key + "' must be a string");
  return n->scalar;
}

std::vector<double> YamlFile::Doubles(const std::string& key, size_t expected_size) const {
  return NodeDoubles(Require(key), key, expected_size);
}

Eigen::Matrix4d YamlFile::Matrix4(const std::string& key) const {
  const YamlNode& n = Require(key);
  std::vector<double> data;
  if (n.kind == YamlNode::Kind::kMap) {
    const YamlNode* rows = n.Find("rows");
    const YamlNode* cols = n.Find("cols");
    const YamlNode* d = n.Find("data");
    if (!d) Fail(n.line, "'" + key + "' has no 'data' list");
    if (rows && NodeDouble(*rows, key + ".rows") != 4) Fail(rows->line, "'" + key + ".rows' must be 4");
    if (cols && NodeDouble(*cols, key + ".cols") != 4) Fail(cols->line, "'" + key + ".cols' must be 4");
    data = NodeDoubles(*d, key + ".data", 16);
  } else {
    data = NodeDoubles(n, key, 16);
  }
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = data[r * 4 + c];
  return m;
}

}  // namespace orthofuse
