#include "progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace orthofuse {
namespace cli {

namespace {

std::string Printf(const char* format, double x) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), format, x);
  return buf;
}

std::string Seconds(double s) { return Printf(s < 100 ? "%.1f s" : "%.0f s", std::max(0.0, s)); }

// "[3/9] match   " : 1-based index, name padded to 8 characters.
std::string StageLabel(const pipeline::Progress& p) {
  std::string name = p.stage;
  if (name.size() < 8) name.resize(8, ' ');
  return "[" + std::to_string(p.stage_index + 1) + "/" + std::to_string(p.num_stages) + "] " + name;
}

// "[3/9] match" (no padding).
std::string PlainLabel(const pipeline::Progress& p) {
  return "[" + std::to_string(p.stage_index + 1) + "/" + std::to_string(p.num_stages) + "] " + p.stage;
}

// Cuts s to `width` bytes without splitting a UTF-8 sequence.
std::string Fit(std::string s, int width) {
  if (static_cast<int>(s.size()) <= width) return s;
  size_t n = std::max(0, width);
  while (n > 0 && (static_cast<unsigned char>(s[n]) & 0xC0) == 0x80) --n;
  s.resize(n);
  return s;
}

}  // namespace

ProgressPrinter::Mode ProgressPrinter::ModeFor(FILE* out, bool quiet) {
  if (quiet) return Mode::kQuiet;
  return isatty(fileno(out)) ? Mode::kBar : Mode::kPlain;
}

ProgressPrinter::ProgressPrinter(Mode mode)
    : ProgressPrinter(mode, Options(), [](const std::string& s) {
        std::fwrite(s.data(), 1, s.size(), stderr);
        std::fflush(stderr);
      }) {}

ProgressPrinter::ProgressPrinter(Mode mode, Options options, Writer write)
    : mode_(mode), options_(options), write_(std::move(write)) {
  options_.width = std::max(40, options_.width);
  options_.bar_width = std::clamp(options_.bar_width, 5, options_.width / 2);
}

std::string ProgressPrinter::FormatEta(double stage_elapsed_s, double fraction) {
  if (!(fraction >= 0.02) || fraction >= 1 || !(stage_elapsed_s >= 0)) return "";
  const double eta = stage_elapsed_s * (1 - fraction) / fraction;
  const long s = std::lround(eta);
  char buf[64];
  if (s < 60) {
    std::snprintf(buf, sizeof(buf), "ETA %ld s", s);
  } else if (s < 3600) {
    std::snprintf(buf, sizeof(buf), "ETA %ld min %02ld s", s / 60, s % 60);
  } else {
    std::snprintf(buf, sizeof(buf), "ETA %ld h %02ld min", s / 3600, (s % 3600) / 60);
  }
  return buf;
}

std::string ProgressPrinter::FormatBar(const pipeline::Progress& p, double stage_elapsed_s,
                                       const Options& options) {
  const double f = std::clamp(std::isfinite(p.fraction) ? p.fraction : 0.0, 0.0, 1.0);
  std::string line = StageLabel(p) + " ";
  if (f >= 1) {
    line += "done in " + Seconds(stage_elapsed_s);
  } else {
    const int filled = static_cast<int>(std::floor(f * options.bar_width));
    line += "[" + std::string(filled, '#') + std::string(options.bar_width - filled, '.') + "] ";
    line += Printf("%3.0f%%", std::floor(f * 100)) + "  " + Seconds(stage_elapsed_s);
    const std::string eta = FormatEta(stage_elapsed_s, f);
    if (!eta.empty()) line += "  " + eta;
  }
  if (!p.message.empty()) line += "  " + p.message;
  return Fit(line, options.width);
}

void ProgressPrinter::Update(const pipeline::Progress& p) {
  if (mode_ == Mode::kQuiet) return;
  Show(p);
  last_ = p;
}

void ProgressPrinter::Show(const pipeline::Progress& p) {
  const bool new_stage = stage_.empty() || p.stage != stage_;
  if (new_stage) {
    if (!stage_.empty() && !stage_done_) {
      // The previous stage sent no fraction-1 event: it ended when this one began.
      if (mode_ == Mode::kBar) {
        Write("\n");
      } else {
        Write(PlainLabel(last_) + ": " + (last_.message.empty() ? "done" : last_.message) + " (" +
              Seconds(p.elapsed_s - stage_start_s_) + ")\n");
      }
      line_open_ = false;
    }
    stage_ = p.stage;
    stage_start_s_ = p.elapsed_s;
    last_draw_s_ = -1e300;
    stage_done_ = false;
  }
  if (stage_done_) return;  // events after the end of a stage
  const double stage_elapsed = p.elapsed_s - stage_start_s_;
  const bool done = p.fraction >= 1;
  if (mode_ == Mode::kBar) {
    if (!done && !new_stage && p.elapsed_s - last_draw_s_ < options_.redraw_interval_s) return;
    Write("\r" + FormatBar(p, stage_elapsed, options_) + "\x1b[K" + (done ? "\n" : ""));
    line_open_ = !done;
  } else {
    if (done) {
      Write(PlainLabel(p) + ": " + (p.message.empty() ? "done" : p.message) + " (" + Seconds(stage_elapsed) +
            ")\n");
    } else if (!new_stage && p.elapsed_s - last_draw_s_ >= options_.plain_interval_s) {
      Write(PlainLabel(p) + ": " + Printf("%.0f%%", std::floor(p.fraction * 100)) +
            (p.message.empty() ? "" : " " + p.message) + " (" + Seconds(stage_elapsed) + ")\n");
    } else if (!new_stage) {
      return;
    }
  }
  last_draw_s_ = p.elapsed_s;
  stage_done_ = done;
}

void ProgressPrinter::Finish() {
  if (mode_ == Mode::kBar && line_open_) Write("\n");
  line_open_ = false;
}

}  // namespace cli
}  // namespace orthofuse
