// orthofuse: UAV survey flight -> georeferenced orthophoto.
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "args.h"
#include "commands.h"
#include "orthofuse/util/error.h"

namespace {

struct Command {
  const char* name;
  int (*run)(int, char**);
  const char* summary;
};

const Command kCommands[] = {
    {"simulate", orthofuse::cli::RunSimulate, "generate a synthetic flight with ground truth"},
    {"info", orthofuse::cli::RunInfo, "print what a flight contains and any problems"},
    {"fuse", orthofuse::cli::RunFuse, "GNSS/IMU EKF: prior pose for every frame"},
    {"terrain", orthofuse::cli::RunTerrain, "radar DTM as a GeoTIFF"},
    {"match", orthofuse::cli::RunMatch, "prior-guided feature matching of the frame pairs"},
    {"sfm", orthofuse::cli::RunSfm, "incremental SfM with sensor priors and bundle adjustment"},
    {"ortho", orthofuse::cli::RunOrtho, "orthophoto GeoTIFF from poses and terrain"},
    {"evaluate", orthofuse::cli::RunEvaluate, "compare an output folder with a simulated flight's truth"},
    {"run", orthofuse::cli::RunRun, "the whole pipeline: flight folder -> ortho.tif, dtm.tif, trajectory, report"},
    {"report", orthofuse::cli::RunReport, "report.html of an output folder (summary, trajectory, ortho, DTM, residuals)"},
};

void PrintUsage(FILE* out) {
  std::fprintf(out, "usage: orthofuse COMMAND [ARGS...]   (orthofuse COMMAND --help for details)\n\ncommands:\n");
  for (const Command& c : kCommands) std::fprintf(out, "  %-10s %s\n", c.name, c.summary);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace orthofuse::cli;
  if (argc < 2) {
    PrintUsage(stderr);
    return kUsage;
  }
  const std::string name = argv[1];
  if (name == "--help" || name == "-h" || name == "help") {
    PrintUsage(stdout);
    return kOk;
  }
  if (name == "--version") {
    std::printf("orthofuse %s\n", ORTHOFUSE_VERSION);
    return kOk;
  }
  for (const Command& c : kCommands) {
    if (name != c.name) continue;
    try {
      return c.run(argc - 2, argv + 2);
    } catch (const UsageError& e) {
      std::fprintf(stderr, "orthofuse %s: %s\n(try orthofuse %s --help)\n", c.name, e.message.c_str(), c.name);
      return kUsage;
    } catch (const orthofuse::InputError& e) {
      std::fprintf(stderr, "orthofuse %s: error: %s\n", c.name, e.what());
      return kBadInput;
    } catch (const orthofuse::OptionsError& e) {
      std::fprintf(stderr, "orthofuse %s: invalid options: %s\n", c.name, e.what());
      return kUsage;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "orthofuse %s: error: %s\n", c.name, e.what());
      return kFailure;
    }
  }
  std::fprintf(stderr, "orthofuse: unknown command '%s'\n", name.c_str());
  PrintUsage(stderr);
  return kUsage;
}
