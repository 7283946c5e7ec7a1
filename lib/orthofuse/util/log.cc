#include "orthofuse/util/log.h"

#include <atomic>
#include <cstdio>
#include <mutex>

namespace orthofuse {
namespace {
std::atomic<LogLevel> g_level{LogLevel::kInfo};
std::mutex g_mutex;
}  // namespace

void SetLogLevel(LogLevel level) { g_level = level; }
LogLevel GetLogLevel() { return g_level; }

void LogMessage(LogLevel level, const std::string& message) {
  static const char* kNames[] = {"debug", "info", "warning", "error", ""};
  std::lock_guard<std::mutex> lock(g_mutex);
  if (level == LogLevel::kInfo) std::fprintf(stderr, "%s\n", message.c_str());
  else std::fprintf(stderr, "%s: %s\n", kNames[static_cast<int>(level)], message.c_str());
}

}  // namespace orthofuse
