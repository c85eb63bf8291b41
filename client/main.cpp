#include <cstdio>
#include <map>
#include <string>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "granpack/simulation.hpp"

namespace {

void usage(std::FILE* out) {
  std::fprintf(out,
               "granpack %s — DEM packing of polydisperse cohesive spheres\n\n"
               "usage: granpack COMMAND [options]\n\n"
               "  run SCENE.json --out DIR [--json]   run one scene locally\n"
               "  analyze CONFIG --scene SCENE.json   phi and z of a packing file (x y z r lines, extended XYZ)\n"
               "  analyze OUT                         the same of a run's output folder\n"
               "  demo [--db FILE]                    server + demo sweep + results table\n"
               "  serve --db FILE [--workers K]       HTTP/JSON API and local worker pool\n"
               "  worker --server URL                 remote worker\n"
               "  submit SWEEP.json [--wait]          submit a sweep\n"
               "  status ID [--watch]                 progress of a sweep\n"
               "  results ID [--format table|csv|json]\n"
               "  cancel ID\n\n"
               "Run `granpack COMMAND --help` for the options of a command; `granpack --version` prints the\n"
               "engine's version.\n",
               granpack::engine_version());
}

}  // namespace

int main(int argc, char** argv) {
  using namespace granpack::cli;
  // Logs and errors go to stderr, so stdout stays clean for tables and --json output.
  spdlog::set_default_logger(spdlog::stderr_color_mt("granpack"));
  spdlog::set_pattern("%^%l%$: %v");
  if (argc < 2) {
    usage(stderr);
    return 2;
  }
  const std::string command = argv[1];
  if (command == "--help" || command == "-h" || command == "help") {
    usage(stdout);
    return 0;
  }
  if (command == "--version") {
    std::printf("%s\n", granpack::engine_version());
    return 0;
  }
  const std::map<std::string, int (*)(const Args&)> commands = {
      {"run", cmd_run},       {"serve", cmd_serve},     {"worker", cmd_worker},
      {"submit", cmd_submit}, {"status", cmd_status},   {"results", cmd_results},
      {"cancel", cmd_cancel}, {"demo", cmd_demo},     {"analyze", cmd_analyze},
  };
  const auto it = commands.find(command);
  if (it == commands.end()) {
    std::fprintf(stderr, "granpack: unknown command '%s' (try --help)\n", command.c_str());
    return 2;
  }
  return it->second(Args(argv + 2, argv + argc));
}
