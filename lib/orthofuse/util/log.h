// Minimal leveled logging to stderr. The CLI sets the level (--quiet).
#pragma once

#include <sstream>
#include <string>

namespace orthofuse {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3, kSilent = 4 };

void SetLogLevel(LogLevel level);
LogLevel GetLogLevel();
void LogMessage(LogLevel level, const std::string& message);

}  // namespace orthofuse

#define ORTHOFUSE_LOG(level, expr)                                           \
  do {                                                                       \
    if (::orthofuse::LogLevel::level >= ::orthofuse::GetLogLevel()) {        \
      std::ostringstream orthofuse_log_stream_;                              \
      orthofuse_log_stream_ << expr;                                         \
      ::orthofuse::LogMessage(::orthofuse::LogLevel::level, orthofuse_log_stream_.str()); \
    }                                                                        \
  } while (0)
