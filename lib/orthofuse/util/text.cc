#include "orthofuse/util/text.h"

#include <cerrno>
#include <cstdarg>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>

#include "orthofuse/util/error.h"

namespace orthofuse {

void AppendFixed(std::string* out, double v, int decimals) {
  char buf[400];  // %.17f of the largest double: 309 digits + sign + point + 17
  if (!std::isfinite(v)) {
    // to_chars writes "inf" / "nan" like printf, but printf's "-nan" sign is
    // the bit's: take printf's word for the rare non-finite value.
    const int n = std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
    out->append(buf, static_cast<size_t>(n));
    return;
  }
  const std::to_chars_result r = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::fixed, decimals);
  out->append(buf, static_cast<size_t>(r.ptr - buf));
}

void AppendInt(std::string* out, long long v) {
  char buf[24];
  const std::to_chars_result r = std::to_chars(buf, buf + sizeof(buf), v);
  out->append(buf, static_cast<size_t>(r.ptr - buf));
}

void AppendUint(std::string* out, unsigned long long v) {
  char buf[24];
  const std::to_chars_result r = std::to_chars(buf, buf + sizeof(buf), v);
  out->append(buf, static_cast<size_t>(r.ptr - buf));
}

std::string ReadTextFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, "cannot open file");
  std::string text;
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) throw InputError(path, 0, "cannot read file");
  text.resize(static_cast<size_t>(size));
  in.seekg(0, std::ios::beg);
  if (size > 0 && !in.read(text.data(), size)) throw InputError(path, 0, "cannot read file");
  return text;
}

std::string StrPrintf(const char* format, ...) {
  char small[256];
  va_list args;
  va_start(args, format);
  const int n = std::vsnprintf(small, sizeof(small), format, args);
  va_end(args);
  if (n < 0) return std::string();
  if (static_cast<size_t>(n) < sizeof(small)) return std::string(small, static_cast<size_t>(n));
  std::string out(static_cast<size_t>(n), '\0');
  va_start(args, format);
  std::vsnprintf(out.data(), out.size() + 1, format, args);
  va_end(args);
  return out;
}

std::string_view Trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t' || s[b] == '\r' || s[b] == '\n')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r' || s[e - 1] == '\n')) --e;
  return s.substr(b, e - b);
}

bool ParseDouble(std::string_view s, double* out) {
  s = Trim(s);
  if (s.empty()) return false;
  if (s.size() == 3 && (s[0] == 'n' || s[0] == 'N') && (s[1] == 'a' || s[1] == 'A') &&
      (s[2] == 'n' || s[2] == 'N')) {
    *out = std::numeric_limits<double>::quiet_NaN();
    return true;
  }
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (*b == '+') ++b;
  auto r = std::from_chars(b, e, *out);
  return r.ec == std::errc() && r.ptr == e && std::isfinite(*out);
}

bool ParseInt64(std::string_view s, int64_t* out) {
  s = Trim(s);
  if (s.empty()) return false;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (*b == '+') ++b;
  auto r = std::from_chars(b, e, *out);
  return r.ec == std::errc() && r.ptr == e;
}

void SplitComma(std::string_view line, std::vector<std::string_view>* fields) {
  fields->clear();
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    if (comma == std::string_view::npos) {
      fields->push_back(Trim(line.substr(start)));
      return;
    }
    fields->push_back(Trim(line.substr(start, comma - start)));
    start = comma + 1;
  }
}

CsvFile CsvFile::Open(const std::string& path) { return FromText(path, ReadTextFile(path)); }

CsvFile CsvFile::FromText(std::string name, std::string text) {
  CsvFile f;
  f.path_ = std::move(name);
  f.text_ = std::move(text);
  return f;
}

bool CsvFile::Next() {
  while (pos_ < text_.size()) {
    size_t eol = text_.find('\n', pos_);
    if (eol == std::string::npos) eol = text_.size();
    std::string_view line = Trim(std::string_view(text_).substr(pos_, eol - pos_));
    pos_ = eol + 1;
    line_number_ = next_line_++;
    if (line.empty()) continue;
    if (line[0] == '#') {
      if (header_.empty()) {
        SplitComma(line.substr(1), &fields_);
        for (auto f : fields_) header_.emplace_back(f);
      }
      continue;
    }
    SplitComma(line, &fields_);
    return true;
  }
  fields_.clear();
  return false;
}

std::string CsvFile::ColumnName(size_t i) const {
  if (i < header_.size()) return "'" + header_[i] + "'";
  return std::to_string(i + 1);
}

void CsvFile::Fail(const std::string& problem) const { throw InputError(path_, line_number_, problem); }

void CsvFile::ExpectFields(size_t n) const {
  if (fields_.size() != n) {
    Fail("expected " + std::to_string(n) + " comma-separated columns, found " +
         std::to_string(fields_.size()));
  }
}

double CsvFile::DoubleOrNan(size_t i) const {
  double v;
  if (!ParseDouble(fields_[i], &v)) {
    Fail("column " + ColumnName(i) + ": '" + std::string(fields_[i]) + "' is not a number");
  }
  return v;
}

double CsvFile::Double(size_t i) const {
  const double v = DoubleOrNan(i);
  if (std::isnan(v)) Fail("column " + ColumnName(i) + ": NaN where a number is required");
  return v;
}

int64_t CsvFile::Int64(size_t i) const {
  int64_t v;
  if (!ParseInt64(fields_[i], &v)) {
    Fail("column " + ColumnName(i) + ": '" + std::string(fields_[i]) + "' is not an integer");
  }
  return v;
}

}  // namespace orthofuse
