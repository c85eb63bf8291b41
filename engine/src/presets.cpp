// The built-in presets (design.md §4). Table 1 of the paper is not self-consistent in SI, so
// there are three readings of it; all share the geometry, the Gaussian on [1, 7] µm, gravity
// and the run/measurement settings, and differ in stiffness, damping time and time step.
#include <cmath>
#include <string>
#include <vector>

#include "granpack/errors.hpp"
#include "granpack/scene.hpp"

namespace granpack {
namespace {

constexpr double kPi = 3.14159265358979323846;

// What every preset shares: Table 1's N, sizes, density, ν, μ, μr, the paper's box, g, and the
// paper's run length as an upper bound.
Scene common_scene(const std::string& name) {
  Scene s;
  s.name = name;
  s.box = Box{80e-6, 80e-6, 100e-6};
  s.n = 5000;
  s.size_distribution = named_distribution("gaussian", 1e-6, 7e-6);
  s.material.poisson_ratio = 0.3;
  s.material.density = 2500.0 / kPi;
  s.material.friction = 0.3;
  s.material.rolling_friction = 0.002;
  s.cohesion = Cohesion{0.0, 3.0, false};
  s.gravity = Vec3(0.0, 0.0, -9.81);
  s.initial = InitialConfiguration{};
  // dt.safety_factor keeps the engine-wide default, which belongs to the stability governor.
  s.dt.allow_unstable = false;
  s.run.kind = RunLength::Kind::UntilSettled;
  s.run.time = 40e-3;  // the paper's 40 ms, as the upper bound
  s.run.settle = SettleCriterion{1e-20, 1e-3, 2e-4, 1e-3};
  // The paper samples φ every 2 µs. 20 µs still resolves its curves, which start at ~0.1 ms on
  // a log time axis and change on ms scales; it gives 2000 samples per 40 ms run instead of
  // 20000 (each costs an O(N) φ/z pass and a stored row) and 10 samples per settle window.
  s.sample_interval = 2e-5;
  s.skin = 0.5e-6;
  s.inner_box_margin = 5e-6;
  s.contact_tolerance = 0.0;
  s.rdf_shell_width = 0.1e-6;  // eqs. 14–15: δr = 0.1 µm, 150 shells
  s.rdf_shells = 150;
  s.checkpoint_every = 0;
  s.threads = 1;
  s.seed = 1;
  s.outputs = Outputs{};
  return s;
}

// Table 1 read literally in SI, with the paper's dt = 1 µs. The stability governor refuses it
// (contact and LJ limits are orders of magnitude below 1 µs) unless allow_unstable is set.
// ε, when given, is meant in µJ as in the paper ("10 uJ").
Scene paper_literal() {
  Scene s = common_scene("paper-literal");
  s.material.youngs_modulus = 1e8;
  s.material.damping_time = 0.05;  // Table 1: γn = 0.05 "s"
  s.dt.automatic = false;
  s.dt.value = 1e-6;
  return s;
}

// The default reproduction: γn read as 0.05 µs (restitution ≈ 0.16 / 0.53 / 0.68 for 1 / 4 / 7 µm
// pairs at 0.044 m/s) and ε read in aJ ("10 aJ"); dt chosen by the governor.
Scene paper() {
  Scene s = common_scene("paper");
  s.material.youngs_modulus = 1e8;
  s.material.damping_time = 0.05e-6;
  s.dt.automatic = true;
  s.dt.value = 0.0;
  return s;
}

// Soft particles: Y lowered 1000× so the stable dt grows ~16×. In eq. 3 the collision of a pair
// with effective mass M̄ at speed v, written in its own units (length (M̄v²/E√R̄)^{2/5}, time
// that over v), keeps one parameter, γn (E√R̄/M̄)^{2/5} v^{1/5}; restitution depends on nothing
// else, so it is unchanged at every speed and size when γn scales as E^{-2/5}.
Scene paper_fast() {
  Scene s = common_scene("paper-fast");
  const double stiffness_ratio = 1e8 / 1e5;
  s.material.youngs_modulus = 1e5;
  s.material.damping_time = 0.05e-6 * std::pow(stiffness_ratio, 0.4);  // 0.7924 µs
  s.dt.automatic = true;
  s.dt.value = 0.0;
  return s;
}

}  // namespace

const std::vector<std::string>& preset_names() {
  static const std::vector<std::string> names{"paper-literal", "paper", "paper-fast"};
  return names;
}

nlohmann::json preset_json(const std::string& name) {
  if (name == "paper-literal") return to_json(paper_literal());
  if (name == "paper") return to_json(paper());
  if (name == "paper-fast") return to_json(paper_fast());
  std::string known;
  for (const auto& n : preset_names()) known += (known.empty() ? "" : ", ") + n;
  throw InputError("preset", "'" + name + "' is not a preset; known presets: " + known);
}

}  // namespace granpack
