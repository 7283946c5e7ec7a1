// Runs a command-line program for CLI tests: its exit code and everything it
// printed (stdout and stderr together).
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace orthofuse {
namespace testing {

struct CliResult {
  int exit_code;
  std::string output;  // stdout and stderr
};

// `binary args 2>&1` through the shell; exit_code -1 if it could not start or
// did not exit normally.
inline CliResult RunCli(const std::string& binary, const std::string& args) {
  const std::string cmd = binary + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  CliResult r{-1, ""};
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace testing
}  // namespace orthofuse
