#pragma once
// The description of a scene (what to simulate), kept apart from the code that simulates it.
// All quantities are SI. JSON input may give a number (SI) or a string with a unit ("7 um").
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <nlohmann/json.hpp>

#include "granpack/vec.hpp"

namespace granpack {

struct Packing;

struct Box {
  // The box spans [0, lx] × [0, ly] × [0, lz]; walls on all six faces; gravity along −z.
  double lx = 80e-6, ly = 80e-6, lz = 100e-6;
  bool operator==(const Box&) const = default;
};

enum class DistributionKind { Gaussian, Levy, Uniform };

struct SizeDistributionSpec {
  DistributionKind kind = DistributionKind::Gaussian;
  std::string name = "gaussian";  // "gaussian", "levy-I", "levy-II", "uniform", or "levy" (custom)
  double r_min = 1e-6, r_max = 7e-6;
  double mean = 4e-6, std_dev = 1.5e-6;  // Gaussian, before truncation
  double location = 0.0, scale = 0.0;     // Lévy μ and c
  bool operator==(const SizeDistributionSpec&) const = default;
};

struct Material {
  double youngs_modulus = 1e8;        // Y [Pa]
  double poisson_ratio = 0.3;         // ν (the paper's ξ)
  double density = 2500.0 / 3.14159265358979323846;  // ρ [kg/m³]
  double damping_time = 0.05e-6;      // γn [s] in eq. 3
  double friction = 0.3;              // μ (the paper's γt)
  double rolling_friction = 0.002;    // μr (the paper's γr), dimensionless
  // Normal damping sub-model: the paper's eq. 3 (γn, restitution depends on speed and size),
  // or a constant restitution e in the Hertz form LIGGGHTS uses (for side-by-side checks
  // with the peers): F_d = −2√(5/6) β √(S_n M̄) v_n, S_n = E√(R̄δ), β = ln e / √(ln²e + π²).
  enum class Damping { Viscoelastic, Restitution };
  Damping damping_model = Damping::Viscoelastic;
  double restitution = 0.5;           // e, used by Damping::Restitution
  bool operator==(const Material&) const = default;
  // A restitution other than the default given with the viscoelastic model, which does not read
  // it (its damping is damping_time): a run says so in its warnings, a sweep refuses it.
  bool restitution_unused() const { return damping_model == Damping::Viscoelastic && restitution != Material{}.restitution; }
};

struct Cohesion {
  double epsilon = 0.0;        // LJ well depth [J]
  double cutoff_factor = 3.0;  // cutoff at cutoff_factor·(Ri+Rj); the paper uses 3
  bool force_shifted = false;  // subtract F(rc) so the force is continuous at the cutoff
  bool operator==(const Cohesion&) const = default;
};

struct InitialConfiguration {
  enum class Kind { Placement, File } kind = Kind::Placement;
  std::uint64_t max_tries = 50'000'000;  // placement: total position/radius draws allowed
  std::string path;                      // file: lines "x y z r [vx vy vz wx wy wz]"
  double length_unit = 1.0;              // file: metres per length unit in the file
  double velocity_unit = 1.0;            // file: (m/s) per velocity unit in the file
  std::string sha256;                    // file: the SHA-256 its contents must have ("" = any)
  bool operator==(const InitialConfiguration&) const = default;
};

struct TimeStep {
  bool automatic = true;
  double value = 0.0;            // requested dt [s] when not automatic
  double safety_factor = 0.1;    // auto dt = factor × the smallest stability limit
  bool allow_unstable = false;   // run a dt above a limit anyway (demonstration only)
  bool operator==(const TimeStep&) const = default;
};

struct SettleCriterion {
  double kinetic_energy_per_particle = 1e-20;  // [J]: KE/N below this ...
  double phi_change = 1e-3;                    // ... and |Δφ| over `window` below this ...
  double window = 2e-4;                        // [s]
  double min_time = 1e-3;                      // [s] never call it settled before this
  // ... and z (mean coordination number) stayed within a band this wide over `window`
  // (largest − smallest sample). KE and φ settle before z does: on a 1000-sphere paper-fast bed
  // z still rises by ~1.3 after KE/N < 1e-20 J. The band (not the end-to-end change) because z
  // moves in bursts and dips, which can leave the two ends of a window equal. 1e3 turns it off.
  double z_change = 0.01;
  bool operator==(const SettleCriterion&) const = default;
};

struct RunLength {
  enum class Kind { Time, Steps, UntilSettled } kind = Kind::UntilSettled;
  double time = 0.04;           // Kind::Time: simulated time [s]; UntilSettled: upper bound
  std::int64_t steps = 0;       // Kind::Steps
  SettleCriterion settle;
  bool operator==(const RunLength&) const = default;
};

struct Outputs {
  bool series = true;
  bool rdf = true;
  bool configuration = true;
  bool operator==(const Outputs&) const = default;
};

struct Scene {
  std::string name = "scene";
  Box box;
  int n = 5000;
  SizeDistributionSpec size_distribution;
  Material material;
  Cohesion cohesion;
  Vec3 gravity{0.0, 0.0, -9.81};
  InitialConfiguration initial;
  TimeStep dt;
  RunLength run;
  double sample_interval = 2e-5;       // [s] between φ/z/KE samples
  double skin = 0.5e-6;                // [m] Verlet skin
  double inner_box_margin = 5e-6;      // [m] inner measurement box offset
  double contact_tolerance = 0.0;      // τ: a contact is r ≤ (1+τ)(Ri+Rj) for z
  double rdf_shell_width = 0.1e-6;     // δr [m]
  int rdf_shells = 150;                // N_r
  std::int64_t checkpoint_every = 0;   // steps; 0 = never
  int threads = 1;
  // Model only what the scene needs: μ = 0 skips the tangential history, torques and spin
  // integration, μr = 0 the rolling term, ε = 0 the cohesion list. Off only to check that
  // each shortcut gives the same result as the full model (tests, benchmarks); not in JSON.
  bool skip_unused_terms = true;
  // Non-temporal stores for the rows the drift and the kick write whole: automatic (guessed
  // from the state's size and the last-level cache, then tried where the guess is unsure:
  // MemoryPathTrial), or forced either way to check that both give the same bits (tests,
  // benchmarks); not in JSON.
  enum class StreamingStores { automatic, always, never };
  StreamingStores streaming_stores = StreamingStores::automatic;
  // The last-level cache the memory paths are guessed from (simulation.cpp), in bytes; 0:
  // the machine's (last_level_cache_bytes). Set to check that the paths' trial changes no
  // bit (tests); not in JSON.
  std::size_t cache_bytes = 0;
  std::uint64_t seed = 1;
  Outputs outputs;
  // Field by field; a scene equals parse_scene(to_json(scene)) where the three fields not in
  // JSON (skip_unused_terms, streaming_stores, cache_bytes) have their defaults.
  bool operator==(const Scene&) const = default;
};

// Names of the built-in presets ("paper-literal", "paper", "paper-fast").
const std::vector<std::string>& preset_names();
// The JSON of a built-in preset; throws InputError for an unknown name.
nlohmann::json preset_json(const std::string& name);

// Parses and validates a scene. A "preset" key starts from that preset and the other keys
// override it (objects merge key by key). Throws InputError naming the field, the value and
// the allowed range for any bad input (unknown field, wrong type, non-finite, out of range).
// Relative file paths resolve against `base_dir`.
// The layout is schema/scene.schema.json. Merging exceptions: a size_distribution with a new
// "type" keeps only r_min/r_max from the preset; a new initial "type" or another kind of run
// replaces the preset's object. An initial file is read and checked here (initial.path is
// stored absolute); n is then taken from the file unless the scene itself (not its preset)
// gives n, which must match, and the file's radii must lie in [r_min, r_max].
// InitialFile::NotRead: a scene's settings without its packing (granpack analyze measures
// another): the file's path is resolved, not read, n is as the scene says, and a placement
// scene's n is not checked against its box.
enum class InitialFile { Read, NotRead };
Scene parse_scene(const nlohmann::json& j, const std::string& base_dir = ".", InitialFile initial_file = InitialFile::Read);
// As InitialFile::Read, with the file's checks (n, the radii) made on `initial_file`, which the
// caller has read from the scene's file (read_configuration_file with its path, box and
// units): several scenes that start from one file read it once (a sweep's cells).
Scene parse_scene(const nlohmann::json& j, const std::string& base_dir, const Packing& initial_file);

// The canonical JSON of a parsed scene: every field explicit, SI numbers. parse_scene of it
// gives the same scene; its dump is what run hashes are made from.
nlohmann::json to_json(const Scene& s);

// Size distributions by their paper name: "gaussian", "levy-I", "levy-II", "uniform".
SizeDistributionSpec named_distribution(const std::string& name, double r_min = 1e-6, double r_max = 7e-6);

}  // namespace granpack
