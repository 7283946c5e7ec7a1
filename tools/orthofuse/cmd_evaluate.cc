// PLACEHOLDER: replaced by the module that implements 'evaluate'.
#include <cstdio>

#include "args.h"
#include "commands.h"

namespace orthofuse {
namespace cli {
int RunEvaluate(int, char**) {
  std::fprintf(stderr, "orthofuse evaluate: not built yet\n");
  return kFailure;
}
}  // namespace cli
}  // namespace orthofuse
