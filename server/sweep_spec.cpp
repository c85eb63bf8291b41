#include "sweep_spec.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <optional>
#include <set>

#include "granpack/configuration_file.hpp"
#include "granpack/display_text.hpp"
#include "granpack/errors.hpp"
#include "granpack/rng.hpp"
#include "granpack/scene.hpp"
#include "granpack/simulation.hpp"
#include "granpack/units.hpp"
#include "granpack/sha256.hpp"

namespace granpack::service {

using nlohmann::json;

namespace {

const std::vector<std::string> kNamedDistributions = {"gaussian", "levy-I", "levy-II", "uniform"};

std::string type_name(const json& j) {
  if (j.is_null()) return "null";
  if (j.is_boolean()) return "a boolean";
  if (j.is_number()) return "a number";
  if (j.is_string()) return "a string";
  if (j.is_array()) return "an array";
  return "an object";
}

// A sweep's name and a distribution's label: up to 200 characters (a run's scene name joins
// them, within the scene's limit).
constexpr std::size_t kMaxNameCharacters = 200;

std::string join(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

void check_keys(const json& object, const std::vector<std::string>& allowed, const std::string& prefix) {
  for (const auto& item : object.items()) {
    if (std::find(allowed.begin(), allowed.end(), item.key()) == allowed.end()) {
      throw InputError(prefix + item.key(), "unknown key; allowed: " + join(allowed));
    }
  }
}

int read_int(const json& j, const std::string& field, int lo, int hi) {
  if (!j.is_number_integer()) throw InputError(field, "must be an integer, got " + type_name(j));
  // An unsigned above 2^63 would read as a negative int64: its own text names it.
  const auto v = j.is_number_unsigned() && j.get<std::uint64_t>() > static_cast<std::uint64_t>(hi)
                     ? std::int64_t{hi} + 1
                     : j.get<std::int64_t>();
  if (v < lo || v > hi) {
    throw InputError(field, j.dump() + " is outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return static_cast<int>(v);
}

// Where an error the scene parser found sits in the sweep.
std::string sweep_field_for(const std::string& scene_field, int distribution, int epsilon, bool sweep_has_run) {
  const auto starts = [&](const char* p) {
    const std::string prefix(p);
    return scene_field == prefix || scene_field.rfind(prefix + ".", 0) == 0;
  };
  if (starts("size_distribution")) {
    return "grid.distributions[" + std::to_string(distribution) + "]" + scene_field.substr(17);
  }
  if (starts("cohesion.epsilon")) return "grid.epsilon[" + std::to_string(epsilon) + "]";
  if (starts("run") && sweep_has_run) return scene_field;
  return "scene." + scene_field;
}

struct DistributionEntry {
  std::string label;
  json size_distribution;  // the override of the scene's size_distribution
};

DistributionEntry read_distribution(const json& j, int index) {
  const std::string field = "grid.distributions[" + std::to_string(index) + "]";
  DistributionEntry entry;
  if (j.is_string()) {
    entry.label = j.get<std::string>();
    if (std::find(kNamedDistributions.begin(), kNamedDistributions.end(), entry.label) == kNamedDistributions.end()) {
      throw InputError(field, "'" + entry.label + "' is not a named distribution; allowed: " +
                                  join(kNamedDistributions) + ", or an object {\"label\": ..., \"type\": ...}");
    }
    entry.size_distribution = {{"type", entry.label}};
    return entry;
  }
  if (!j.is_object()) throw InputError(field, "must be a distribution name or an object, got " + type_name(j));
  if (!j.contains("label") || !j["label"].is_string() || j["label"].get<std::string>().empty()) {
    throw InputError(field + ".label", "a distribution object needs a non-empty string label");
  }
  entry.label = j["label"].get<std::string>();
  check_display_text(entry.label, field + ".label", kMaxNameCharacters);
  entry.size_distribution = j;
  entry.size_distribution.erase("label");
  if (!entry.size_distribution.contains("type")) {
    throw InputError(field + ".type", "a distribution object needs a type (gaussian, levy-I, levy-II, uniform, levy)");
  }
  return entry;
}

// A new distribution type keeps the base scene's radius range, as preset merging does.
json with_distribution(json scene, const json& distribution) {
  json fresh = json::object();
  if (scene.contains("size_distribution") && scene["size_distribution"].is_object()) {
    const json& base = scene["size_distribution"];
    for (const char* key : {"r_min", "r_max"}) {
      if (base.contains(key)) fresh[key] = base[key];
    }
  }
  for (const auto& item : distribution.items()) fresh[item.key()] = item.value();
  scene["size_distribution"] = fresh;
  return scene;
}

}  // namespace

const std::vector<std::string>& sweep_keys() {
  static const std::vector<std::string> keys = {"name", "scene", "preset", "grid", "seed", "run", "max_attempts"};
  return keys;
}

const std::vector<std::string>& sweep_grid_keys() {
  static const std::vector<std::string> keys = {"distributions", "epsilon", "realizations"};
  return keys;
}

std::uint64_t run_seed(std::uint64_t sweep_seed, const std::string& distribution, int realization) {
  const std::string digest = sha256_hex(distribution);
  const std::uint64_t distribution_key = std::stoull(digest.substr(0, 16), nullptr, 16);
  return mix_seed(mix_seed(sweep_seed, distribution_key), static_cast<std::uint64_t>(realization));
}

std::string parameter_hash(const json& canonical_scene, std::uint64_t seed, const std::string& engine_version) {
  // Left out: what changes no stored figure. The thread count changes no bit of a result, a
  // checkpoint resumes to the same bits, and the final configuration file is not stored.
  json scene = canonical_scene;
  scene.erase("name");
  scene.erase("threads");
  scene.erase("checkpoint_every");
  if (scene.contains("outputs") && scene["outputs"].is_object()) scene["outputs"].erase("configuration");
  const json key = {{"engine_version", engine_version}, {"scene", scene}, {"seed", seed}};
  return sha256_hex(key.dump());
}

SweepPlan plan_sweep(const json& spec, const SweepLimits& limits, const std::string& base_dir) {
  if (!spec.is_object()) throw InputError("", "a sweep must be a JSON object, got " + type_name(spec));
  check_keys(spec, sweep_keys(), "");
  SweepPlan plan;

  plan.name = "sweep";
  if (spec.contains("name")) {
    if (!spec["name"].is_string()) throw InputError("name", "must be a string, got " + type_name(spec["name"]));
    plan.name = spec["name"].get<std::string>();
    check_display_text(plan.name, "name", kMaxNameCharacters);
  }

  json base;
  if (spec.contains("scene") == spec.contains("preset")) {
    throw InputError(spec.contains("scene") ? "preset" : "scene",
                     "give exactly one of scene (a scene object) and preset (a preset name)");
  }
  if (spec.contains("preset")) {
    if (!spec["preset"].is_string()) throw InputError("preset", "must be a preset name, got " + type_name(spec["preset"]));
    base = {{"preset", spec["preset"]}};
  } else {
    if (!spec["scene"].is_object()) throw InputError("scene", "must be a scene object, got " + type_name(spec["scene"]));
    base = spec["scene"];
    // Each run's seed comes from the sweep's (design.md §5.13): one in the scene would be
    // replaced in every run, silently.
    if (base.contains("seed"))
      throw InputError("scene.seed", "a sweep seeds each run from its own \"seed\" (the realizations differ by it): "
                                     "give the seed there, not in the scene");
  }

  if (!spec.contains("grid")) throw InputError("grid", "is required: {distributions, epsilon, realizations}");
  const json& grid = spec["grid"];
  if (!grid.is_object()) throw InputError("grid", "must be an object, got " + type_name(grid));
  check_keys(grid, sweep_grid_keys(), "grid.");
  for (const auto& key : sweep_grid_keys()) {
    if (!grid.contains(key)) throw InputError("grid." + key, "is required");
  }

  const json& distributions = grid["distributions"];
  if (!distributions.is_array() || distributions.empty()) {
    throw InputError("grid.distributions", "must be a non-empty array of distribution names or objects");
  }
  if (static_cast<int>(distributions.size()) > limits.max_distributions) {
    throw InputError("grid.distributions", "at most " + std::to_string(limits.max_distributions) + " distributions");
  }
  std::vector<DistributionEntry> entries;
  std::set<std::string> labels;
  for (std::size_t i = 0; i < distributions.size(); ++i) {
    entries.push_back(read_distribution(distributions[i], static_cast<int>(i)));
    if (!labels.insert(entries.back().label).second) {
      throw InputError("grid.distributions[" + std::to_string(i) + "]",
                       "label '" + entries.back().label + "' appears twice");
    }
    plan.distributions.push_back(entries.back().label);
  }

  const json& epsilon = grid["epsilon"];
  if (!epsilon.is_array() || epsilon.empty()) {
    throw InputError("grid.epsilon", "must be a non-empty array of energies (J, or strings such as \"5 aJ\")");
  }
  if (static_cast<int>(epsilon.size()) > limits.max_epsilon_values) {
    throw InputError("grid.epsilon", "at most " + std::to_string(limits.max_epsilon_values) + " values");
  }
  for (std::size_t i = 0; i < epsilon.size(); ++i) {
    const std::string field = "grid.epsilon[" + std::to_string(i) + "]";
    const double e = parse_quantity(epsilon[i], Dimension::Energy, field);
    if (!(e >= 0.0)) throw InputError(field, "must not be negative");
    if (std::find(plan.epsilon.begin(), plan.epsilon.end(), e) != plan.epsilon.end()) {
      throw InputError(field, "repeats an earlier value (" + format_number(e) + " J)");
    }
    plan.epsilon.push_back(e);
  }

  plan.realizations = read_int(grid["realizations"], "grid.realizations", 1, limits.max_realizations);

  if (spec.contains("seed")) {
    const json& s = spec["seed"];
    if (!s.is_number_unsigned() && !(s.is_number_integer() && s.get<std::int64_t>() >= 0)) {
      throw InputError("seed", "must be a non-negative integer below 2^64");
    }
    plan.seed = s.get<std::uint64_t>();
  }
  if (spec.contains("max_attempts")) plan.max_attempts = read_int(spec["max_attempts"], "max_attempts", 1, limits.max_attempts);

  const bool has_run = spec.contains("run");
  if (has_run) {
    const json& run = spec["run"];
    if (!run.is_object()) throw InputError("run", "must be an object: {time}, {steps} or {until_settled}");
    // The scene parser merges a run length into a preset's; a sweep's replaces it, so an
    // empty one would silently keep the preset's.
    if (run.empty()) throw InputError("run", "give exactly one of time, steps, until_settled (got none)");
    // The scene's own run length is replaced, but a mistake in it is still one: read it
    // alone (with the preset it merges into), which reads no file.
    if (base.is_object() && base.contains("run")) {
      json own = {{"run", base["run"]}};
      if (base.contains("preset")) own["preset"] = base["preset"];
      try {
        (void)parse_scene(own, base_dir);
      } catch (const InputError& e) {
        if (e.field() == "run" || e.field().rfind("run.", 0) == 0)
          throw InputError("scene." + e.field(), e.detail() + " (the sweep's run replaces it, but it must be valid)");
      }
    }
    base["run"] = run;
  }

  const std::int64_t total = static_cast<std::int64_t>(entries.size()) * static_cast<std::int64_t>(plan.epsilon.size()) *
                             plan.realizations;
  if (total > limits.max_runs) {
    throw InputError("grid", std::to_string(entries.size()) + " distributions × " + std::to_string(plan.epsilon.size()) +
                                 " ε × " + std::to_string(plan.realizations) + " realizations = " +
                                 std::to_string(total) + " runs, more than the limit of " +
                                 std::to_string(limits.max_runs));
  }

  // A sweep runs on a server, possibly from another folder and later: a file it starts from
  // is named by an absolute path (granpack submit makes a sweep file's relative ones so),
  // refused before the parser opens it, which would name the path resolved against the
  // server's folder.
  if (base.is_object() && base.contains("initial") && base["initial"].is_object()) {
    const json& initial = base["initial"];
    const json& given = initial.contains("path") ? initial["path"] : json();
    if (initial.value("type", json()) == "file" && given.is_string() && !given.get<std::string>().empty() &&
        !std::filesystem::path(given.get<std::string>()).is_absolute())
      throw InputError("scene.initial.path", "'" + given.get<std::string>() +
                                                 "' is relative; a sweep's file must be named by an absolute "
                                                 "path (the server may run elsewhere; granpack submit resolves a "
                                                 "sweep file's relative paths against its folder)");
  }
  // A step count below 1 is refused the one way, whatever its sign (the scene parser would
  // call a negative one outside [0, …], which 0, taken by a scene, is not in a sweep).
  const json* run_spec = has_run ? &spec["run"] : base.contains("run") ? &base["run"] : nullptr;
  if (run_spec && run_spec->is_object() && run_spec->contains("steps") && (*run_spec)["steps"].is_number_integer() &&
      (*run_spec)["steps"].get<std::int64_t>() < 1)
    throw InputError(has_run ? "run.steps" : "scene.run.steps", "must be at least 1 in a sweep");
  // A file the scenes start from is read once, here (a sweep from a file of 1e6 spheres took
  // 14 s to submit with a read for each check, 5 s with one): the packing, and the digest of
  // the same bytes, which pins it for the runs. Read again only for a scene that would read it
  // otherwise (another path, box or units: not a grid's cells, which change the distribution
  // and ε alone).
  std::optional<Packing> file_packing;
  std::string initial_digest;
  std::optional<InitialConfiguration> file_read_as;
  Box file_box;
  auto parse_with_file = [&](const json& scene_json) {
    const Scene scene = parse_scene(scene_json, base_dir, InitialFile::NotRead);
    if (scene.initial.kind != InitialConfiguration::Kind::File) return parse_scene(scene_json, base_dir);
    if (!file_packing || *file_read_as != scene.initial || file_box != scene.box) {
      file_packing = read_configuration_file(scene.initial.path, scene.box, scene.initial.length_unit,
                                             scene.initial.velocity_unit, scene.initial.sha256, &initial_digest);
      file_read_as = scene.initial;
      file_box = scene.box;
    }
    return parse_scene(scene_json, base_dir, *file_packing);
  };
  // The base scene alone first, so its own mistakes are reported as scene.* fields.
  Scene parsed_base;
  try {
    parsed_base = parse_with_file(base);
  } catch (const InputError& e) {
    const bool run_field = e.field() == "run" || e.field().rfind("run.", 0) == 0;
    const bool preset_field = e.field() == "preset" && spec.contains("preset");
    throw InputError(run_field && has_run ? e.field() : preset_field ? "preset" : "scene." + e.field(), e.detail());
  }
  // A file a sweep starts from is pinned by its digest. Its packing is the runs' whatever
  // the grid's distribution or seed (the seed only places spheres), so more than one of
  // either would repeat one run.
  if (parsed_base.initial.kind == InitialConfiguration::Kind::File) {
    if (entries.size() > 1)
      throw InputError("grid.distributions", "the base scene starts from a file, whose spheres every run takes "
                                             "whatever the distribution: give one distribution");
    if (plan.realizations > 1)
      throw InputError("grid.realizations", "the base scene starts from a file: with no spheres to place, every "
                                            "realization would repeat the same run; give 1");
  }
  // A run says so in its warnings, which the service does not keep: its sweep would hold
  // figures that seem to be of that restitution.
  if (parsed_base.material.restitution_unused())
    throw InputError("scene.material.restitution",
                     format_number(parsed_base.material.restitution) + " is not used by the viscoelastic damping model, "
                     "whose damping is damping_time: leave it out, or set material.damping_model to \"restitution\"");
  // A scene of 0 steps only exports its placed packing (granpack run); a sweep of them would
  // fit φ(ε) to the initial packings.
  if (parsed_base.run.kind == RunLength::Kind::Steps && parsed_base.run.steps == 0)
    throw InputError(has_run ? "run.steps" : "scene.run.steps", "must be at least 1 in a sweep");

  // One canonical scene per (distribution, ε); realizations differ by seed only.
  std::vector<std::vector<Scene>> scenes(entries.size());
  for (std::size_t d = 0; d < entries.size(); ++d) {
    const json with_d = with_distribution(base, entries[d].size_distribution);
    for (std::size_t k = 0; k < plan.epsilon.size(); ++k) {
      json scene_json = with_d;
      if (!scene_json.contains("cohesion") || !scene_json["cohesion"].is_object()) scene_json["cohesion"] = json::object();
      scene_json["cohesion"]["epsilon"] = plan.epsilon[k];
      try {
        scenes[d].push_back(parse_with_file(scene_json));
      } catch (const InputError& e) {
        const std::string field = sweep_field_for(e.field(), static_cast<int>(d), static_cast<int>(k), has_run);
        if (field.rfind("scene.", 0) != 0) throw InputError(field, e.detail());
        // The base scene parsed, so the grid's entry made this scene.* field wrong: the
        // distribution if the scene fails with it alone, else the ε.
        bool distribution_alone_fails = false;
        try {
          (void)parse_with_file(with_d);
        } catch (const InputError&) {
          distribution_alone_fails = true;
        }
        throw InputError(distribution_alone_fails ? "grid.distributions[" + std::to_string(d) + "]"
                                                  : "grid.epsilon[" + std::to_string(k) + "]",
                         "with it, " + field + ": " + e.detail());
      }
    }
  }

  // A dt the engine would refuse (paper-literal's 1 µs, or a fixed dt past the LJ limit of a
  // large ε) is refused here, before anything is stored, rather than failing every run.
  // Every limit is as tight or tighter at a larger ε (the LJ well, and the speed it adds to
  // an impact): for a file, whose check searches its packing for overlaps (~0.2 s at 1e6
  // spheres), the largest ε's cell stands for the others.
  const std::size_t largest_epsilon =
      static_cast<std::size_t>(std::max_element(plan.epsilon.begin(), plan.epsilon.end()) - plan.epsilon.begin());
  for (std::size_t d = 0; d < entries.size(); ++d) {
    for (std::size_t k = 0; k < plan.epsilon.size(); ++k) {
      const Scene& scene = scenes[d][k];
      if (scene.initial.kind == InitialConfiguration::Kind::File && k != largest_epsilon) continue;
      const std::string cell =
          "distribution '" + entries[d].label + "' at ε = " + format_number(plan.epsilon[k]) + " J: ";
      StabilityLimits limits;
      try {
        limits = scene.initial.kind == InitialConfiguration::Kind::Placement ? check_time_step_before_placement(scene)
                                                                             : check_time_step(scene, *file_packing);
      } catch (const InputError& e) {
        throw InputError("scene.dt", cell + e.detail());
      }
      if (scene.run.kind == RunLength::Kind::Steps) continue;  // its length is its steps
      const auto refuse = [&](const InputError& e) {
        throw InputError(sweep_field_for(e.field(), static_cast<int>(d), static_cast<int>(k), has_run),
                         cell + e.detail());
      };
      // A run of more than 1e15 steps is refused before its first (run_scene): so is the cell
      // where even its fewest steps, at the largest dt a run of it takes, are more.
      const bool placed_at_auto_dt = scene.initial.kind == InitialConfiguration::Kind::Placement && scene.dt.automatic;
      const double largest_dt =
          placed_at_auto_dt ? stability_limits_before_placement(scene, scene.size_distribution.r_max).dt_chosen
                            : limits.dt_chosen;
      try {
        (void)run_end_step(scene, largest_dt);
      } catch (const InputError& e) {
        refuse(e);
      }
      // A run until settled whose settle test could never run is refused before its first
      // step (run_scene), and so would every run of the cell be. The test's times are whole
      // steps of dt, so its outcome near max_time depends on dt: a fixed dt, and a file's
      // automatic one (of its largest ε's cell, as above), are the runs'; a placement's lies
      // between the dt of an r_min sphere and that of an r_max one, and the cell is refused
      // only where the test could run at neither (the runs between decide for themselves).
      const auto settle_test_runs_at = [&](double dt) {
        try {
          check_settle_test_can_run(scene, dt);
          return true;
        } catch (const InputError&) {
          return false;
        }
      };
      try {
        check_settle_test_can_run(scene, limits.dt_chosen);
      } catch (const InputError& e) {
        if (!placed_at_auto_dt || !settle_test_runs_at(largest_dt)) refuse(e);
      }
    }
  }

  const std::string version = engine_version();
  for (int r = 0; r < plan.realizations; ++r) {
    for (std::size_t d = 0; d < entries.size(); ++d) {
      const std::uint64_t seed = run_seed(plan.seed, entries[d].label, r);
      for (std::size_t k = 0; k < plan.epsilon.size(); ++k) {
        Scene scene = scenes[d][k];
        scene.seed = seed;
        scene.name = plan.name + "/" + entries[d].label + "/eps" + std::to_string(k) + "/r" + std::to_string(r);
        if (!initial_digest.empty()) scene.initial.sha256 = initial_digest;
        const json canonical = to_json(scene);
        NewRun run;
        run.distribution = entries[d].label;
        run.distribution_index = static_cast<int>(d);
        run.epsilon = plan.epsilon[k];
        run.epsilon_index = static_cast<int>(k);
        run.realization = r;
        run.seed = seed;
        run.scene_json = canonical.dump();
        run.param_hash = parameter_hash(canonical, seed, version);
        plan.runs.push_back(std::move(run));
      }
    }
  }

  plan.spec = spec;
  plan.spec["name"] = plan.name;
  plan.spec["seed"] = plan.seed;
  plan.spec["max_attempts"] = plan.max_attempts;
  return plan;
}

}  // namespace granpack::service
