#include <cstdio>
#include "commands.hpp"
namespace granpack::cli {
int cmd_run(const Args&) { std::fprintf(stderr, "granpack run: being built\n"); return 1; }
}  // namespace granpack::cli
