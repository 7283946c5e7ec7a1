// PLACEHOLDER: replaced by the module that implements 'sfm'.
#include <cstdio>

#include "args.h"
#include "commands.h"

namespace orthofuse {
namespace cli {
int RunSfm(int, char**) {
  std::fprintf(stderr, "orthofuse sfm: not built yet\n");
  return kFailure;
}
}  // namespace cli
}  // namespace orthofuse
