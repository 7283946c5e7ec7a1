// PLACEHOLDER: replaced by the module that implements 'ortho'.
#include <cstdio>

#include "args.h"
#include "commands.h"

namespace orthofuse {
namespace cli {
int RunOrtho(int, char**) {
  std::fprintf(stderr, "orthofuse ortho: not built yet\n");
  return kFailure;
}
}  // namespace cli
}  // namespace orthofuse
