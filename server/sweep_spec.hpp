#pragma once
// A sweep: a base scene and a grid of distributions × ε values × realizations, expanded into
// one run per cell. Validation is complete before anything is stored: plan_sweep either
// returns every run or throws InputError naming the sweep field at fault.
#include <cstdint>
#include <string>
#include <vector>
#include <nlohmann/json.hpp>

#include "store.hpp"

namespace granpack::service {

struct SweepLimits {
  int max_runs = 20000;
  int max_distributions = 64;
  int max_epsilon_values = 256;
  int max_realizations = 10000;
  int max_attempts = 100;
};

struct SweepPlan {
  std::string name;
  std::uint64_t seed = 1;
  int max_attempts = 3;
  int realizations = 0;
  std::vector<std::string> distributions;  // labels, in grid order
  std::vector<double> epsilon;             // [J], in grid order
  nlohmann::json spec;                     // the sweep as given, defaults filled in
  std::vector<NewRun> runs;                // realization-major: early results cover every cell
};

// Top-level keys of a sweep (schema/sweep.schema.json lists the same).
const std::vector<std::string>& sweep_keys();
const std::vector<std::string>& sweep_grid_keys();

// Throws InputError(field, detail), field naming the sweep's own keys ("grid.epsilon[2]",
// "scene.box.lx", "run.time").
SweepPlan plan_sweep(const nlohmann::json& spec, const SweepLimits& limits = {},
                     const std::string& base_dir = ".");

// design.md §5.13: the seed depends on the sweep seed, the distribution and the
// realization, not on ε, so the ε values of one realization start from the same packing.
std::uint64_t run_seed(std::uint64_t sweep_seed, const std::string& distribution, int realization);

// SHA-256 of the canonical parameters that determine a result: the scene (its name aside,
// its initial file's SHA-256 in: initial.sha256, which a sweep sets and the scene parser
// checks, so that a worker refuses a file changed since), the seed and the engine version.
std::string parameter_hash(const nlohmann::json& canonical_scene, std::uint64_t seed,
                           const std::string& engine_version);

}  // namespace granpack::service
