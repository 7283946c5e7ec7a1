// PLACEHOLDER: replaced by the module that implements 'match'.
#include <cstdio>

#include "args.h"
#include "commands.h"

namespace orthofuse {
namespace cli {
int RunMatch(int, char**) {
  std::fprintf(stderr, "orthofuse match: not built yet\n");
  return kFailure;
}
}  // namespace cli
}  // namespace orthofuse
