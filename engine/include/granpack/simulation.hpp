#pragma once
// The engine's one entry point: scene + seed + progress/cancel callbacks -> result.
// The service and the CLI know the engine only through run_scene().
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>
#include <nlohmann/json.hpp>

#include "granpack/memory_paths.hpp"
#include "granpack/observables.hpp"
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

struct StabilityLimits {
  double hertz_collision_time = 0;  // [s] stiffest pair at the largest impact speed
  double damping_limit = 0;         // [s] 2m/c at the largest overlap expected
  double lj_limit = 0;              // [s] LJ well curvature (inf when ε = 0)
  double max_impact_speed = 0;      // [m/s]
  double impact_overlap_ratio = 0;  // the deepest overlap at that speed over the smaller radius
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
  double z_final_without_rattlers = 0;
  // z of the final packing for contact tolerances τ = 0, 1e-3, 1e-2, 5e-2 (design.md §5.10):
  // cohesive pairs sit at contact, where τ = 0 counts about half of them.
  std::vector<std::pair<double, double>> z_by_tolerance;
  // The final packing's inner box, and what coordination_number counts in it.
  InnerBox inner_final;
  int inner_box_particles = 0;  // centres in the inner box: the spheres z averages over
  int rattlers = 0;             // of those, z_i < 2
  double wall_contacts_per_particle = 0;
  // What a reader of φ and z must know (an empty inner box: both 0 by convention).
  std::vector<std::string> warnings;
  double ke_final_translational = 0, ke_final_rotational = 0;  // [J] per particle
  double sim_time = 0;
  bool settled = false;
  std::int64_t steps = 0;
  std::int64_t neighbor_rebuilds = 0;  // neighbour-list builds since step 0, as `steps` counts
  double wall_seconds = 0;      // the whole run: set-up, time loop and the analysis after it
  double analysis_seconds = 0;  // the end-of-run observables (final φ, z by tolerance, RDF)
  // The time loop (steps, neighbour-list builds, the samples taken during the run) over
  // particles × steps; the end-of-run analysis is not in it.
  double us_per_particle_step = 0;
  RadiusStats radii;            // placed spheres
  std::vector<SeriesSample> series;
  RdfResult rdf;
  Packing final_packing;
};

struct EnergyBreakdown {  // whole system [J]
  double kinetic_translational = 0, kinetic_rotational = 0;
  double gravitational = 0;   // m g·(−z) relative to z = 0
  double elastic = 0;         // Hertz: (4/15) E √R̄ δ^{5/2} per contact, walls included
  double cohesive = 0;        // LJ potential of pairs within the cutoff (shift included)
  double total() const { return kinetic_translational + kinetic_rotational + gravitational + elastic + cohesive; }
};

// The stepping engine. Particle i's state after n steps: position at t_n, velocity and spin
// at t_n (leapfrog half-step velocities are kept internally and synchronised on read).
class SimulationImpl;
// A checkpoint's checksum: a 64-bit hash of bytes [0, size) (the machine's 8-byte words in
// four lanes, as XXH64 takes them in, with the length and the tail bytes merged and the
// result avalanched). Not cryptographic: it is there to catch flipped bits or a torn copy,
// at memory speed.
std::uint64_t checkpoint_checksum(const char* bytes, std::size_t size);

class Simulation {
 public:
  // Validates the scene against the stability governor (throws InputError when a requested
  // dt is refused) and sets up the state from `initial` (velocities/spins may be empty).
  Simulation(const Scene& scene, const Packing& initial);
  ~Simulation();
  Simulation(Simulation&&) noexcept;
  Simulation& operator=(Simulation&&) noexcept;

  // Throws SimulationError on a blow-up; the state is then that of the failed step, for
  // diagnosis only (not to be stepped on or checkpointed): its positions may already be
  // drifted (on one thread within a call of several steps, for the step after it), its
  // velocities kicked, and on one thread its force sums restarted for the next step.
  void step(std::int64_t n = 1);

  double time() const;
  std::int64_t step_count() const;
  double dt() const;
  const StabilityLimits& limits() const;
  std::size_t size() const;

  Packing state() const;          // positions, radii, synchronised velocities and spins
  const Vec3List& positions() const;
  std::vector<double> radii() const;  // copies, in the order of positions()
  std::vector<double> masses() const;
  Vec3 velocity(std::size_t i) const;   // synchronised to t_n
  Vec3 spin(std::size_t i) const;       // synchronised to t_n
  Vec3 force(std::size_t i) const;      // total force at t_n (contacts, cohesion, walls, gravity)
  std::size_t contact_count() const;    // touching particle pairs at t_n
  std::size_t wall_contact_count() const;
  std::int64_t neighbor_rebuilds() const;  // neighbour-list builds so far, the first included
  double max_overlap_ratio() const;     // largest δn / min(Ri, Rj) among contacts (walls: δ/R)
  // The memory paths the next step takes (the stream a scene forces included), and whether
  // a trial (MemoryPathTrial) chose them: false where none ran (a state under a quarter of
  // the cache or over four times it), it has not ended, or it gave up on the guess.
  MemoryPaths memory_paths() const;
  bool memory_paths_tried() const;
  // Trials started so far: at the first list build whose state is in the band, and at a later
  // build whose state is in the band and has grown or shrunk by a quarter since the last trial
  // began, once that trial has ended (outgrew_its_trial).
  int memory_path_trials() const;
  EnergyBreakdown energy() const;

  // Exact restart: the full state (positions, half-step velocities, spins, contact
  // histories, step, time) to a file; from_checkpoint continues bitwise identically.
  // The file ends in a checksum of every byte before it (checkpoint_checksum), so that a
  // changed byte is refused as corruption instead of being resumed as a value.
  void write_checkpoint(const std::string& path) const;
  static Simulation from_checkpoint(const Scene& scene, const std::string& path);

 private:
  explicit Simulation(std::unique_ptr<SimulationImpl> impl);
  std::unique_ptr<SimulationImpl> impl_;
};

// Computes the stability limits of a scene (before step 1) and the dt it would run with.
StabilityLimits stability_limits(const Scene& scene, const Packing& initial);
// Throws InputError when the scene asks for a dt above one of those limits (and does not set
// allow_unstable), naming each violated limit and the factor.
StabilityLimits check_time_step(const Scene& scene, const Packing& initial);
// The same check before any sphere is placed, for a scene that places its spheres: the
// smallest sphere its distribution allows, at rest, is the stiffest case placement can
// produce, so a dt it passes passes check_time_step for every seed (a sweep's test). A given
// placement's limits, those of its own smallest sphere, may be larger.
StabilityLimits check_time_step_before_placement(const Scene& scene);
// The limits, and the dt, of a placement whose smallest sphere has `smallest_radius`, taken as
// check_time_step_before_placement takes r_min: a realization's dt lies between those of r_min
// and of r_max.
StabilityLimits stability_limits_before_placement(const Scene& scene, double smallest_radius);
// Throws InputError (field sample_interval; run_end_step's for a run too long) where a scene
// run until settled could never test whether it has, at dt: the settle test runs at samples,
// from min_time on, once a window of samples is there, and the first such sample would come
// after max_time. run_scene checks it before step 1, a sweep for every cell at submission.
void check_settle_test_can_run(const Scene& scene, double dt);
// The step a run of the scene ends by at dt (one until settled may end before); InputError
// (run.time, run.until_settled.max_time) where that is more than 1e15 steps.
std::int64_t run_end_step(const Scene& scene, double dt);

// Runs one scene. Throws InputError before the first step for bad input (including a dt the
// stability governor refuses), SimulationError on a blow-up, Cancelled when asked to stop.
RunResult run_scene(const Scene& scene, std::uint64_t seed, const RunControl& control = {});

// Result as JSON (result.json, schema/result.schema.json without its "scene"), units in the key
// names; the series and the RDF are written apart (series.csv, rdf.csv).
nlohmann::json to_json(const RunResult& r);

const char* engine_version();

}  // namespace granpack
