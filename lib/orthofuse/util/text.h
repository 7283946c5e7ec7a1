// Fast, strict text parsing for the CSV and YAML input files.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace orthofuse {

// Whole file into memory; throws InputError(path, 0, ...) if unreadable.
std::string ReadTextFile(const std::string& path);

std::string_view Trim(std::string_view s);

// Strict number parsing of a whole (trimmed) field: no trailing garbage.
// ParseDouble accepts "nan" (any case) and sets *out to NaN.
bool ParseDouble(std::string_view s, double* out);
bool ParseInt64(std::string_view s, int64_t* out);

// Appends v as printf("%.*f", decimals, v) would write it (std::to_chars:
// the same correctly rounded digits, several times faster than printf for
// the text outputs' millions of numbers). decimals in [0, 17].
void AppendFixed(std::string* out, double v, int decimals);
// Appends v in decimal, as printf("%lld" / "%llu").
void AppendInt(std::string* out, long long v);
void AppendUint(std::string* out, unsigned long long v);

// printf into a std::string (any length).
std::string StrPrintf(const char* format, ...) __attribute__((format(printf, 1, 2)));

// Splits on ',' (fields are trimmed). Reuses the vector's storage.
void SplitComma(std::string_view line, std::vector<std::string_view>* fields);

// Iterates a CSV file of the flight format: '#' lines are comments (the first
// one names the columns), blank lines are skipped, line numbers are 1-based.
//
//   CsvFile csv = CsvFile::Open(path);
//   while (csv.Next()) { csv.Field(0) ... csv.line_number() }
class CsvFile {
 public:
  static CsvFile Open(const std::string& path);
  // Parses an in-memory text; `name` is used in error messages.
  static CsvFile FromText(std::string name, std::string text);

  // Advances to the next data row; false at the end of the file.
  bool Next();
  int line_number() const { return line_number_; }
  size_t num_fields() const { return fields_.size(); }
  std::string_view Field(size_t i) const { return fields_[i]; }
  // The column names from the first comment line (without '#', trimmed).
  const std::vector<std::string>& header() const { return header_; }
  const std::string& path() const { return path_; }

  // Requires exactly n fields on the current row (else InputError).
  void ExpectFields(size_t n) const;
  // Parse field i or throw InputError naming the file, line and column.
  double Double(size_t i) const;           // NaN rejected
  double DoubleOrNan(size_t i) const;      // "nan" accepted
  int64_t Int64(size_t i) const;
  [[noreturn]] void Fail(const std::string& problem) const;

 private:
  std::string ColumnName(size_t i) const;
  std::string path_;
  std::string text_;
  size_t pos_ = 0;
  int line_number_ = 0;
  int next_line_ = 1;
  std::vector<std::string_view> fields_;
  std::vector<std::string> header_;
};

}  // namespace orthofuse
