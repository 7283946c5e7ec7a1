// Error types shared by every module.
//
// Three kinds of failure (see docs/architecture.md):
//  - programmer bugs: assert / ORTHOFUSE_CHECK (aborts with a message);
//  - bad input from a file or a caller: InputError / OptionsError, whose
//    message names the file, the line and the problem;
//  - expected algorithmic failures: reported in result/summary structs.
#pragma once

#include <stdexcept>
#include <string>

namespace orthofuse {

// Bad content in an input file. what() is "FILE:LINE: PROBLEM" (or
// "FILE: PROBLEM" when the problem is not tied to one line, line == 0).
class InputError : public std::runtime_error {
 public:
  InputError(std::string file, int line, std::string problem);
  const std::string& file() const { return file_; }
  int line() const { return line_; }
  const std::string& problem() const { return problem_; }

 private:
  std::string file_;
  int line_;
  std::string problem_;
};

// A caller passed options that fail Options::Check(); what() names the field.
class OptionsError : public std::invalid_argument {
 public:
  explicit OptionsError(const std::string& what) : std::invalid_argument(what) {}
};

[[noreturn]] void CheckFailed(const char* file, int line, const char* expr, const std::string& msg);

}  // namespace orthofuse

// Internal invariant (a bug if it fails). Always on, also in Release.
#define ORTHOFUSE_CHECK(cond, msg)                                     \
  do {                                                                 \
    if (!(cond)) ::orthofuse::CheckFailed(__FILE__, __LINE__, #cond, (msg)); \
  } while (0)
