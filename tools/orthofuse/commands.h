// Subcommands of the orthofuse tool. Each takes the arguments after its name
// and returns an ExitCode (args.h). Each lives in its own cmd_<name>.cc.
#pragma once

namespace orthofuse {
namespace cli {

int RunSimulate(int argc, char** argv);
int RunInfo(int argc, char** argv);
int RunFuse(int argc, char** argv);
int RunTerrain(int argc, char** argv);
int RunMatch(int argc, char** argv);
int RunSfm(int argc, char** argv);
int RunOrtho(int argc, char** argv);
int RunEvaluate(int argc, char** argv);
int RunRun(int argc, char** argv);
int RunReport(int argc, char** argv);

}  // namespace cli
}  // namespace orthofuse
