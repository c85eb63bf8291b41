// Replaced by the service's client commands.
#include <cstdio>
#include "commands.hpp"
namespace granpack::cli {
static int unavailable() { std::fprintf(stderr, "granpack: the service is not built in this version\n"); return 1; }
int cmd_serve(const Args&) { return unavailable(); }
int cmd_worker(const Args&) { return unavailable(); }
int cmd_submit(const Args&) { return unavailable(); }
int cmd_status(const Args&) { return unavailable(); }
int cmd_results(const Args&) { return unavailable(); }
int cmd_cancel(const Args&) { return unavailable(); }
int cmd_demo(const Args&) { return unavailable(); }
}  // namespace granpack::cli
