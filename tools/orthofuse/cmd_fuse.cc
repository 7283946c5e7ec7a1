// PLACEHOLDER: replaced by the module that implements 'fuse'.
#include <cstdio>

#include "args.h"
#include "commands.h"

namespace orthofuse {
namespace cli {
int RunFuse(int, char**) {
  std::fprintf(stderr, "orthofuse fuse: not built yet\n");
  return kFailure;
}
}  // namespace cli
}  // namespace orthofuse
