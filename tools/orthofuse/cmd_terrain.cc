// PLACEHOLDER: replaced by the module that implements 'terrain'.
#include <cstdio>

#include "args.h"
#include "commands.h"

namespace orthofuse {
namespace cli {
int RunTerrain(int, char**) {
  std::fprintf(stderr, "orthofuse terrain: not built yet\n");
  return kFailure;
}
}  // namespace cli
}  // namespace orthofuse
