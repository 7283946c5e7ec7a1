// PLACEHOLDER: replaced by the module that implements 'simulate'.
#include <cstdio>

#include "args.h"
#include "commands.h"

namespace orthofuse {
namespace cli {
int RunSimulate(int, char**) {
  std::fprintf(stderr, "orthofuse simulate: not built yet\n");
  return kFailure;
}
}  // namespace cli
}  // namespace orthofuse
