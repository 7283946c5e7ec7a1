#include "orthofuse/util/error.h"

#include <cstdio>
#include <cstdlib>

namespace orthofuse {
namespace {
std::string Compose(const std::string& file, int line, const std::string& problem) {
  if (line > 0) return file + ":" + std::to_string(line) + ": " + problem;
  return file + ": " + problem;
}
}  // namespace

InputError::InputError(std::string file, int line, std::string problem)
    : std::runtime_error(Compose(file, line, problem)),
      file_(std::move(file)),
      line_(line),
      problem_(std::move(problem)) {}

void CheckFailed(const char* file, int line, const char* expr, const std::string& msg) {
  std::fprintf(stderr, "orthofuse internal error at %s:%d: check '%s' failed: %s\n", file, line,
               expr, msg.c_str());
  std::abort();
}

}  // namespace orthofuse
