// tools/orthofuse/progress.h: the bar (TTY), plain and quiet renderings of
// pipeline progress events, with event times injected through elapsed_s.
#include "progress.h"

#include <fcntl.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <cstdio>
#include <string>

namespace orthofuse {
namespace cli {
namespace {

using ::testing::HasSubstr;

pipeline::Progress Event(const std::string& stage, int index, double fraction, double elapsed_s,
                         const std::string& message = "") {
  pipeline::Progress p;
  p.stage = stage;
  p.stage_index = index;
  p.num_stages = 9;
  p.fraction = fraction;
  p.elapsed_s = elapsed_s;
  p.message = message;
  return p;
}

TEST(Progress, FormatsEta) {
  EXPECT_EQ(ProgressPrinter::FormatEta(10, 0.01), "");  // < 2 %: no estimate yet
  EXPECT_EQ(ProgressPrinter::FormatEta(10, 0.5), "ETA 10 s");
  EXPECT_EQ(ProgressPrinter::FormatEta(12.3, 0.45), "ETA 15 s");  // 12.3 * 0.55 / 0.45 = 15.03
  EXPECT_EQ(ProgressPrinter::FormatEta(25, 0.2), "ETA 1 min 40 s");
  EXPECT_EQ(ProgressPrinter::FormatEta(3000, 0.4), "ETA 1 h 15 min");  // 4500 s
  EXPECT_EQ(ProgressPrinter::FormatEta(5, 1.0), "");
}

TEST(Progress, FormatsTheBar) {
  ProgressPrinter::Options o;
  EXPECT_EQ(ProgressPrinter::FormatBar(Event("match", 2, 0.45, 0, "84 frames"), 12.3, o),
            "[3/9] match    [#########...........]  45%  12.3 s  ETA 15 s  84 frames");
  EXPECT_EQ(ProgressPrinter::FormatBar(Event("match", 2, 1.0, 0, "84 frames"), 27.14, o),
            "[3/9] match    done in 27.1 s  84 frames");
  EXPECT_EQ(ProgressPrinter::FormatBar(Event("sfm", 5, 0.0, 0), 0.04, o),
            "[6/9] sfm      [....................]   0%  0.0 s");
  EXPECT_EQ(ProgressPrinter::FormatBar(Event("ortho", 7, 0.999, 0), 250, o),
            "[8/9] ortho    [###################.]  99%  250 s  ETA 0 s");
  // Cut to the width, never in the middle of a UTF-8 character.
  o.width = 64;  // the 64th byte is the first of the two of the e-acute
  const std::string cut =
      ProgressPrinter::FormatBar(Event("match", 2, 0.5, 0, "caf\xc3\xa9 \xc3\xa9t\xc3\xa9"), 1, o);
  EXPECT_EQ(cut, "[3/9] match    [##########..........]  50%  1.0 s  ETA 1 s  caf");
  o.width = 65;
  EXPECT_EQ(ProgressPrinter::FormatBar(Event("match", 2, 0.5, 0, "caf\xc3\xa9 \xc3\xa9t\xc3\xa9"), 1, o),
            "[3/9] match    [##########..........]  50%  1.0 s  ETA 1 s  caf\xc3\xa9");
}

struct Captured {
  std::string text;
  ProgressPrinter::Writer Writer() {
    return [this](const std::string& s) { text += s; };
  }
};

TEST(Progress, BarRedrawsInPlaceAndEndsEachStageWithANewline) {
  Captured out;
  ProgressPrinter printer(ProgressPrinter::Mode::kBar, {}, out.Writer());
  printer.Update(Event("read", 0, 0, 1.0));
  printer.Update(Event("read", 0, 1, 1.5, "24 frames"));
  printer.Update(Event("match", 1, 0, 2.0));
  printer.Update(Event("match", 1, 0.25, 2.05));  // within 0.1 s of the last draw: skipped
  printer.Update(Event("match", 1, 0.5, 4.0, "12 of 24"));
  printer.Finish();  // the run ended mid-stage: close the line
  EXPECT_EQ(out.text,
            "\r[1/9] read     [....................]   0%  0.0 s\x1b[K"
            "\r[1/9] read     done in 0.5 s  24 frames\x1b[K\n"
            "\r[2/9] match    [....................]   0%  0.0 s\x1b[K"
            "\r[2/9] match    [##########..........]  50%  2.0 s  ETA 2 s  12 of 24\x1b[K"
            "\n");
}

TEST(Progress, PlainPrintsOneLinePerStageAndRarelyWithin) {
  Captured out;
  ProgressPrinter::Options o;
  o.plain_interval_s = 10;
  ProgressPrinter printer(ProgressPrinter::Mode::kPlain, o, out.Writer());
  printer.Update(Event("fuse", 1, 0, 0.0));
  printer.Update(Event("fuse", 1, 1, 1.2, "EKF + RTS"));
  printer.Update(Event("match", 3, 0, 1.2));
  printer.Update(Event("match", 3, 0.3, 5.0));           // < 10 s since the stage began: nothing
  printer.Update(Event("match", 3, 0.6, 11.7, "half"));  // 10.5 s: one in-stage line
  printer.Update(Event("match", 3, 0.7, 13.0));          // 1.3 s since that line: nothing
  printer.Update(Event("match", 3, 1, 20.2));
  printer.Update(Event("sfm", 4, 0, 20.2, "84 frames"));
  printer.Update(Event("ortho", 5, 0, 23.0));  // sfm never sent fraction 1: closed by the next stage
  printer.Finish();
  EXPECT_EQ(out.text,
            "[2/9] fuse: EKF + RTS (1.2 s)\n"
            "[4/9] match: 60% half (10.5 s)\n"
            "[4/9] match: done (19.0 s)\n"
            "[5/9] sfm: 84 frames (2.8 s)\n");
}

TEST(Progress, DestructorClosesAnOpenBarLine) {
  Captured out;
  {
    ProgressPrinter printer(ProgressPrinter::Mode::kBar, {}, out.Writer());
    printer.Update(Event("sfm", 5, 0.5, 3.0));
  }
  EXPECT_EQ(out.text, "\r[6/9] sfm      [##########..........]  50%  0.0 s  ETA 0 s\x1b[K\n");
}

TEST(Progress, QuietPrintsNothing) {
  Captured out;
  ProgressPrinter printer(ProgressPrinter::Mode::kQuiet, {}, out.Writer());
  printer.Update(Event("read", 0, 0, 0));
  printer.Update(Event("read", 0, 1, 1));
  printer.Finish();
  EXPECT_EQ(out.text, "");
}

TEST(Progress, ModeFollowsTheTerminal) {
  FILE* file = std::tmpfile();
  ASSERT_NE(file, nullptr);
  EXPECT_EQ(ProgressPrinter::ModeFor(file, false), ProgressPrinter::Mode::kPlain);
  EXPECT_EQ(ProgressPrinter::ModeFor(file, true), ProgressPrinter::Mode::kQuiet);
  std::fclose(file);
  // A pseudo-terminal is a TTY.
  const int master = posix_openpt(O_RDWR | O_NOCTTY);
  if (master < 0 || grantpt(master) != 0 || unlockpt(master) != 0) GTEST_SKIP() << "no pseudo-terminals here";
  FILE* tty = std::fopen(ptsname(master), "w");
  if (tty == nullptr) {
    close(master);
    GTEST_SKIP() << "cannot open the pty slave";
  }
  EXPECT_EQ(ProgressPrinter::ModeFor(tty, false), ProgressPrinter::Mode::kBar);
  EXPECT_EQ(ProgressPrinter::ModeFor(tty, true), ProgressPrinter::Mode::kQuiet);
  std::fclose(tty);
  close(master);
}

}  // namespace
}  // namespace cli
}  // namespace orthofuse
