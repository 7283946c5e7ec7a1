// Test helpers that check rasters with the GDAL command-line tools (gdal-bin),
// an implementation independent of ours. Tests GTEST_SKIP when they are absent.
#pragma once

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>

namespace orthofuse {
namespace testing {

// Runs a shell command (stderr merged into stdout) and returns its output;
// *status gets the exit status (-1 if it could not be started).
inline std::string RunCommand(const std::string& command, int* status) {
  std::string out;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) {
    *status = -1;
    return out;
  }
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), pipe)) > 0) out.append(buf, n);
  *status = pclose(pipe);
  return out;
}

inline bool HaveGdalTools() {
  int status = 0;
  RunCommand("command -v gdalinfo && command -v gdallocationinfo", &status);
  return status == 0;
}

// `gdalinfo PATH` output; fails the test if gdalinfo fails.
inline std::string GdalInfo(const std::string& path) {
  int status = 0;
  const std::string out = RunCommand("gdalinfo '" + path + "'", &status);
  EXPECT_EQ(status, 0) << out;
  return out;
}

// The two numbers of a gdalinfo line "KEY = (a,b)" (Origin, Pixel Size).
inline bool ParseGdalPair(const std::string& info, const std::string& key, double* a, double* b) {
  const size_t at = info.find(key + " = (");
  if (at == std::string::npos) return false;
  const char* p = info.c_str() + at + key.size() + 4;
  char* end = nullptr;
  *a = std::strtod(p, &end);
  if (*end != ',') return false;
  *b = std::strtod(end + 1, nullptr);
  return true;
}

// Value of band 1 at georeferenced (x, y) (`gdallocationinfo -valonly
// -geoloc`), full resolution (GDAL 3.6 does not map -geoloc / pixel
// coordinates consistently onto overviews). NaN when there is no value.
inline double GdalValueAt(const std::string& path, double x, double y) {
  int status = 0;
  char cmd[1024];
  std::snprintf(cmd, sizeof(cmd), "gdallocationinfo -valonly -geoloc '%s' %.6f %.6f", path.c_str(), x, y);
  const std::string out = RunCommand(cmd, &status);
  EXPECT_EQ(status, 0) << out;
  char* end = nullptr;
  const double v = std::strtod(out.c_str(), &end);
  return end == out.c_str() ? std::numeric_limits<double>::quiet_NaN() : v;
}

}  // namespace testing
}  // namespace orthofuse
