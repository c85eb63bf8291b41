#pragma once
// Subcommands of the `granpack` command. Each takes the arguments after its name and returns
// the process exit code: 0 done, 2 bad input, 1 failure inside.
#include <optional>
#include <string>
#include <vector>

namespace granpack::cli {

using Args = std::vector<std::string>;

int cmd_run(const Args& args);      // run_command.cpp: one scene locally, no server
int cmd_analyze(const Args& args);  // analyze_command.cpp: observables of a packing file
int cmd_serve(const Args& args);    // service_commands.cpp
int cmd_worker(const Args& args);   // service_commands.cpp
int cmd_submit(const Args& args);   // service_commands.cpp
int cmd_status(const Args& args);   // service_commands.cpp
int cmd_results(const Args& args);  // service_commands.cpp
int cmd_cancel(const Args& args);   // service_commands.cpp
int cmd_demo(const Args& args);     // service_commands.cpp: serve + demo sweep + results table

// The number `text` spells, when all of it does and it lies in [lo, hi] ("1x", "" and "nan"
// do not).
std::optional<double> number_in_range(const std::string& text, double lo, double hi);

}  // namespace granpack::cli
