// Progress of a pipeline run on the terminal (orthofuse run).
//
//   kBar (stderr is a TTY): one line per stage, redrawn in place with '\r'
//     [3/9] match    [#########...........]  45%  12.3 s  ETA 15 s  84 frames
//   and left as "[3/9] match    done in 27.1 s  84 frames" when it ends;
//   kPlain (a pipe or a file): one line when a stage ends, and one at most
//   every plain_interval_s within a long stage,
//     [3/9] match: 84 frames, 2000 features each (27.1 s)
//     [3/9] match: 45% 84 frames (12.3 s)
//   kQuiet: nothing.
//
// Times come from the events (Progress::elapsed_s, seconds since the run
// started), so the output depends only on the events: a stage's duration is
// the elapsed_s of its last event minus that of its first, the ETA is
// stage_elapsed * (1 - fraction) / fraction (shown once fraction >= 2 %).
// Bar redraws are limited to one per redraw_interval_s of event time (a
// stage's first and last event always draw).
//
//   cli::ProgressPrinter printer(cli::ProgressPrinter::ModeFor(stderr, quiet));
//   options.progress = [&](const pipeline::Progress& p) { printer.Update(p); };
//   ... pipeline::Run(...); printer.Finish();
#pragma once

#include <cstdio>
#include <functional>
#include <string>

#include "orthofuse/pipeline/pipeline.h"

namespace orthofuse {
namespace cli {

class ProgressPrinter {
 public:
  enum class Mode { kQuiet, kPlain, kBar };
  using Writer = std::function<void(const std::string&)>;

  struct Options {
    int width = 100;                 // bar mode: line width, characters (>= 40)
    int bar_width = 20;              // bar mode: cells of the bar
    double redraw_interval_s = 0.1;  // bar mode: minimum event time between redraws, s
    double plain_interval_s = 10;    // plain mode: minimum event time between in-stage lines, s
  };

  // kQuiet when quiet, else kBar when `out` is a terminal (isatty), else kPlain.
  static Mode ModeFor(FILE* out, bool quiet);

  // Writes to stderr (flushed after every write).
  explicit ProgressPrinter(Mode mode);
  ProgressPrinter(Mode mode, Options options, Writer write);
  ~ProgressPrinter() { Finish(); }  // a run that threw mid-stage leaves no open line
  ProgressPrinter(const ProgressPrinter&) = delete;
  ProgressPrinter& operator=(const ProgressPrinter&) = delete;

  // Feed every event of the run, in order.
  void Update(const pipeline::Progress& p);
  // Ends a bar line left open (a run that threw mid-stage).
  void Finish();

  // The bar line of an event (no '\r', no newline), exactly options.width
  // characters or fewer; stage_elapsed_s = time since the stage started.
  static std::string FormatBar(const pipeline::Progress& p, double stage_elapsed_s, const Options& options);
  // "ETA 15 s", "ETA 2 min 05 s", "ETA 1 h 02 min"; "" when fraction < 2 %.
  static std::string FormatEta(double stage_elapsed_s, double fraction);

 private:
  void Show(const pipeline::Progress& p);  // Update without remembering p
  void Write(const std::string& s) { write_(s); }
  Mode mode_;
  Options options_;
  Writer write_;
  pipeline::Progress last_;      // the previous event
  std::string stage_;            // current stage ("" before the first event)
  double stage_start_s_ = 0;     // elapsed_s of the stage's first event
  double last_draw_s_ = -1e300;  // elapsed_s of the last bar redraw / plain line
  bool line_open_ = false;       // bar mode: a line without its newline
  bool stage_done_ = false;      // the stage's fraction-1 event has been shown
};

}  // namespace cli
}  // namespace orthofuse
