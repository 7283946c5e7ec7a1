// PLACEHOLDER: replaced by the module that implements 'info'.
#include <cstdio>

#include "args.h"
#include "commands.h"

namespace orthofuse {
namespace cli {
int RunInfo(int, char**) {
  std::fprintf(stderr, "orthofuse info: not built yet\n");
  return kFailure;
}
}  // namespace cli
}  // namespace orthofuse
