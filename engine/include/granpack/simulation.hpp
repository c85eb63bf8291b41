#pragma once
// The engine's one entry point: scene + seed + progress/cancel callbacks -> result.
// The service and the CLI know the engine only through run_scene().
#include <cstdint>
#include <functional>
#include <string>
#include <vector>
#include <nlohmann/json.hpp>

#include "granpack/packing.hpp"
#include "granpack/scene.hpp"

namespace granpack {

struct Progress {
  double sim_time = 0;        // [s]
  double target_time = 0;     // [s] end (or upper bound when running until settled)
  std::int64_t step = 0;
  double steps_per_second = 0;
  double kinetic_energy_per_particle = 0;  // [J]
  double packing_fraction = 0;             // inner box, last sample
  double fraction_done = 0;                // 0..1
  double eta_seconds = 0;                  // wall seconds left (estimate)
};

struct RunControl {
  std::function<void(const Progress&)> on_progress;  // called about every progress_interval
  std::function<bool()> cancelled;                   // polled every few hundred steps
  double progress_interval = 1.0;                    // wall seconds
  std::string checkpoint_dir;                        // where checkpoints go ("" = none)
  std::string resume_from;                           // a checkpoint file to continue from
};

struct SeriesSample {
  double time;                  // [s]
  double packing_fraction;      // inner box
  double coordination_number;   // inner box
  double ke_translational;      // [J] per particle
  double ke_rotational;         // [J] per particle
};

struct RdfResult {
  std::vector<double> r;           // shell centres [m]
  std::vector<double> g_paper;     // eqs. 14–15: normalised so that Σ g = 1
  std::vector<double> g_ideal;     // conventional g(r), → 1 for an ideal gas
};

struct StabilityLimits {
  double hertz_collision_time = 0;  // [s] stiffest pair at the largest impact speed
  double damping_limit = 0;         // [s] 2m/c at the largest overlap expected
  double lj_limit = 0;              // [s] LJ well curvature (inf when ε = 0)
  double max_impact_speed = 0;      // [m/s]
  double dt_max = 0;                // [s] smallest of the limits (before the safety factor)
  double dt_chosen = 0;             // [s]
  std::string limiting;             // which limit is the smallest
};

struct RunResult {
  std::string engine_version;
  std::uint64_t seed = 0;
  std::string status = "done";  // "done"
  double dt = 0;
  StabilityLimits limits;
  double phi_initial = 0;       // inner box at t = 0
  double phi_initial_box = 0;   // whole box at t = 0
  double phi_final = 0;
  double z_final = 0;
  double ke_final_translational = 0, ke_final_rotational = 0;  // [J] per particle
  double sim_time = 0;
  bool settled = false;
  std::int64_t steps = 0;
  double wall_seconds = 0;
  double us_per_particle_step = 0;
  RadiusStats radii;            // placed spheres
  std::vector<SeriesSample> series;
  RdfResult rdf;
  Packing final_packing;
};

// Runs one scene. Throws InputError before any work for bad input (including a dt the
// stability governor refuses), SimulationError on a blow-up, Cancelled when asked to stop.
RunResult run_scene(const Scene& scene, std::uint64_t seed, const RunControl& control = {});

// Result as JSON, units in the key names.
nlohmann::json to_json(const RunResult& r, bool include_series = false);

const char* engine_version();

}  // namespace granpack
