// Scene files: strict parsing and validation (every problem is reported before any work starts)
// and the canonical JSON form. The accepted layout is documented in schema/scene.schema.json;
// tests/test_scene.cpp checks that the schema and this parser list the same keys.
#include "granpack/scene.hpp"

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "granpack/configuration_file.hpp"
#include "granpack/display_text.hpp"
#include "granpack/errors.hpp"
#include "granpack/input_file.hpp"
#include "granpack/size_distribution.hpp"
#include "granpack/units.hpp"

namespace granpack {
namespace {

using json = nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();
// More spheres than this is a typing error, not a scene: 1e8 spheres need ~30 GB of state.
constexpr std::int64_t kMaxParticles = 100'000'000;
constexpr std::int64_t kMaxCount = 1'000'000'000'000'000;  // steps, tries, checkpoint interval

std::string join_path(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}

std::string join_names(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) {
    if (!out.empty()) out += ", ";
    out += n;
  }
  return out;
}

std::string type_error(const char* expected, const json& v) {
  return std::string("expected ") + expected + ", got " + described_value(v);
}

// An interval of allowed values, printed as "(0, inf)", "[0, inf)", "(-1, 0.5)", "(0, 1]".
struct Range {
  double lo = -kInf, hi = kInf;
  bool lo_open = true, hi_open = true;

  bool contains(double x) const {
    const bool above = lo_open ? x > lo : x >= lo;
    const bool below = hi_open ? x < hi : x <= hi;
    return above && below;
  }
  std::string text() const {
    return std::string(lo_open ? "(" : "[") + format_number(lo) + ", " + format_number(hi) + (hi_open ? ")" : "]");
  }
};
constexpr Range kPositive{0.0, kInf, true, true};
constexpr Range kNonNegative{0.0, kInf, false, true};
constexpr Range kAny{-kInf, kInf, true, true};

std::string outside(const std::string& value_text, const Range& r, const char* unit = nullptr) {
  std::string range = r.text();
  if (unit != nullptr) range += std::string(" ") + unit;
  return value_text + " is outside the allowed range " + range;
}

// One JSON object of the scene, at `path`, whose keys must all be in `allowed`. Readers leave
// their output unchanged when the key is absent, so absent keys keep the Scene defaults.
class Section {
 public:
  Section(const json& j, std::string path, std::vector<std::string> allowed)
      : j_(j), path_(std::move(path)), allowed_(std::move(allowed)) {
    if (!j_.is_object()) throw InputError(path_, type_error("an object", j_));
    for (const auto& item : j_.items()) {
      bool known = false;
      for (const auto& a : allowed_) known = known || item.key() == a;
      if (!known) throw InputError(field(item.key()), "unknown field; allowed fields: " + join_names(allowed_));
    }
  }

  bool has(const std::string& key) const { return j_.contains(key); }
  const json& get(const std::string& key) const { return j_.at(key); }
  std::string field(const std::string& key) const { return join_path(path_, key); }
  const std::string& path() const { return path_; }

  bool quantity(const std::string& key, Dimension d, const Range& r, double& out) const {
    if (!has(key)) return false;
    const double x = parse_quantity(get(key), d, field(key));
    if (!r.contains(x)) throw InputError(field(key), outside(describe_quantity(get(key), x, d), r, si_unit(d)));
    out = x;
    return true;
  }

  bool number(const std::string& key, const Range& r, double& out) const {
    if (!has(key)) return false;
    const double x = parse_number(get(key), field(key));
    if (!r.contains(x)) throw InputError(field(key), outside(format_number(x), r));
    out = x;
    return true;
  }

  template <typename Int>
  bool integer(const std::string& key, std::int64_t lo, std::int64_t hi, Int& out) const {
    if (!has(key)) return false;
    out = static_cast<Int>(read_integer(get(key), field(key), lo, hi));
    return true;
  }

  bool unsigned_integer(const std::string& key, std::uint64_t& out) const {
    if (!has(key)) return false;
    const json& v = get(key);
    const std::string f = field(key);
    if (v.is_number_unsigned()) {
      out = v.get<std::uint64_t>();
    } else if (v.is_number_integer()) {
      const auto i = v.get<std::int64_t>();
      if (i < 0) throw InputError(f, std::to_string(i) + " is outside the allowed range [0, 2^64)");
      out = static_cast<std::uint64_t>(i);
    } else if (v.is_number_float()) {
      const double x = v.get<double>();
      if (!std::isfinite(x)) throw InputError(f, format_number(x) + " is not a finite number");
      if (x != std::floor(x)) throw InputError(f, format_number(x) + " is not an integer");
      if (x < 0 || x >= 18446744073709551616.0) throw InputError(f, format_number(x) + " is outside the allowed range [0, 2^64)");
      out = static_cast<std::uint64_t>(x);
    } else {
      throw InputError(f, type_error("a non-negative integer", v));
    }
    return true;
  }

  bool boolean(const std::string& key, bool& out) const {
    if (!has(key)) return false;
    if (!get(key).is_boolean()) throw InputError(field(key), type_error("true or false", get(key)));
    out = get(key).get<bool>();
    return true;
  }

  bool string(const std::string& key, std::string& out) const {
    if (!has(key)) return false;
    if (!get(key).is_string()) throw InputError(field(key), type_error("a string", get(key)));
    out = get(key).get<std::string>();
    return true;
  }

  static std::int64_t read_integer(const json& v, const std::string& f, std::int64_t lo, std::int64_t hi) {
    std::string range = "[";  // built by appending: operator+ on a literal trips GCC 12's -Wrestrict
    range += std::to_string(lo);
    range += ", ";
    range += std::to_string(hi);
    range += "]";
    if (v.is_number_unsigned()) {
      const auto u = v.get<std::uint64_t>();
      if (u > static_cast<std::uint64_t>(hi) || (lo > 0 && u < static_cast<std::uint64_t>(lo)))
        throw InputError(f, std::to_string(u) + " is outside the allowed range " + range);
      return static_cast<std::int64_t>(u);
    }
    if (v.is_number_integer()) {
      const auto i = v.get<std::int64_t>();
      if (i < lo || i > hi) throw InputError(f, std::to_string(i) + " is outside the allowed range " + range);
      return i;
    }
    if (v.is_number_float()) {
      const double x = v.get<double>();
      if (!std::isfinite(x)) throw InputError(f, format_number(x) + " is not a finite number");
      if (x != std::floor(x)) throw InputError(f, format_number(x) + " is not an integer");
      if (x < static_cast<double>(lo) || x > static_cast<double>(hi))
        throw InputError(f, format_number(x) + " is outside the allowed range " + range);
      return static_cast<std::int64_t>(x);
    }
    throw InputError(f, type_error("an integer", v));
  }

 private:
  const json& j_;
  std::string path_;
  std::vector<std::string> allowed_;
};

// ---- merging a scene onto a preset ------------------------------------------------------

void merge_objects(json& base, const json& over) {
  for (const auto& item : over.items()) {
    auto it = base.find(item.key());
    if (it != base.end() && it->is_object() && item.value().is_object())
      merge_objects(*it, item.value());
    else
      base[item.key()] = item.value();
  }
}

std::vector<std::string> run_kind_keys(const json& run) {
  std::vector<std::string> keys;
  for (const char* k : {"time", "steps", "until_settled"})
    if (run.contains(k)) keys.emplace_back(k);
  return keys;
}

// Objects merge key by key, except where a key selects what the other keys mean: a new
// size_distribution "type" keeps only the range (r_min, r_max) and takes that type's own
// parameters; a new initial "type" or a different kind of run replaces the object.
void merge_scene(json& base, const json& over) {
  for (const auto& item : over.items()) {
    const std::string& key = item.key();
    const json& v = item.value();
    auto it = base.find(key);
    if (it == base.end() || !it->is_object() || !v.is_object()) {
      base[key] = v;
      continue;
    }
    json& b = *it;
    const auto type_changes = [&] { return v.contains("type") && (!b.contains("type") || b["type"] != v["type"]); };
    if (key == "size_distribution" && type_changes()) {
      json fresh = json::object();
      for (const char* range_key : {"r_min", "r_max"})
        if (b.contains(range_key)) fresh[range_key] = b[range_key];
      merge_objects(fresh, v);
      b = std::move(fresh);
    } else if (key == "initial" && type_changes()) {
      b = v;
    } else if (key == "run" && !run_kind_keys(v).empty() && run_kind_keys(v) != run_kind_keys(b)) {
      b = v;
    } else {
      merge_objects(b, v);
    }
  }
}

// ---- sections -----------------------------------------------------------------------------

void read_box(const json& j, Box& box) {
  const Section sec(j, "box", {"lx", "ly", "lz"});
  sec.quantity("lx", Dimension::Length, kPositive, box.lx);
  sec.quantity("ly", Dimension::Length, kPositive, box.ly);
  sec.quantity("lz", Dimension::Length, kPositive, box.lz);
}

const std::vector<std::string> kDistributionTypes{"gaussian", "levy-I", "levy-II", "uniform", "levy"};

SizeDistributionSpec read_size_distribution(const json& j) {
  const Section sec(j, "size_distribution", {"type", "r_min", "r_max", "mean", "std_dev", "location", "scale"});
  std::string type = SizeDistributionSpec{}.name;
  sec.string("type", type);
  bool known = false;
  for (const auto& t : kDistributionTypes) known = known || t == type;
  if (!known)
    throw InputError(sec.field("type"), "'" + type + "' is not a distribution; allowed: " + join_names(kDistributionTypes));

  double r_min = SizeDistributionSpec{}.r_min, r_max = SizeDistributionSpec{}.r_max;
  sec.quantity("r_min", Dimension::Length, kPositive, r_min);
  sec.quantity("r_max", Dimension::Length, kPositive, r_max);
  if (r_min >= r_max)
    throw InputError(sec.field("r_min"), format_number(r_min) + " m is not smaller than r_max = " +
                                             format_number(r_max) + " m");

  SizeDistributionSpec spec = named_distribution(type, r_min, r_max);
  std::vector<std::string> own;  // the shape parameters this type takes
  if (spec.kind == DistributionKind::Gaussian) own = {"mean", "std_dev"};
  if (spec.kind == DistributionKind::Levy) own = {"location", "scale"};
  for (const char* key : {"mean", "std_dev", "location", "scale"}) {
    bool applies = false;
    for (const auto& o : own) applies = applies || o == key;
    if (sec.has(key) && !applies)
      throw InputError(sec.field(key), "does not apply to type '" + type + "' (its parameters: " +
                                           (own.empty() ? std::string("none") : join_names(own)) + ")");
    if (type == "levy" && applies && !sec.has(key))
      throw InputError(sec.field(key), "is required for type 'levy' (a Lévy of your own: give location and scale)");
  }
  sec.quantity("mean", Dimension::Length, kAny, spec.mean);
  sec.quantity("std_dev", Dimension::Length, kPositive, spec.std_dev);
  sec.quantity("scale", Dimension::Length, kPositive, spec.scale);
  if (sec.quantity("location", Dimension::Length, kAny, spec.location) && spec.location >= r_min)
    throw InputError(sec.field("location"),
                     describe_quantity(sec.get("location"), spec.location, Dimension::Length) +
                         " is not below r_min = " + format_number(r_min) +
                         " m (the Lévy density vanishes at and below its location)");
  // Whatever is left (e.g. no probability mass inside [r_min, r_max]) the distribution's own
  // checks catch, naming the size_distribution field.
  SizeDistribution check(spec);
  return spec;
}

void read_material(const json& j, Material& m) {
  const Section sec(j, "material",
                    {"youngs_modulus", "poisson_ratio", "density", "damping_time", "friction", "rolling_friction",
                     "damping_model", "restitution"});
  sec.quantity("youngs_modulus", Dimension::Pressure, kPositive, m.youngs_modulus);
  sec.number("poisson_ratio", Range{-1.0, 0.5, true, true}, m.poisson_ratio);
  sec.quantity("density", Dimension::Density, kPositive, m.density);
  sec.quantity("damping_time", Dimension::Time, kNonNegative, m.damping_time);
  sec.number("friction", kNonNegative, m.friction);
  sec.number("rolling_friction", kNonNegative, m.rolling_friction);
  std::string model = m.damping_model == Material::Damping::Restitution ? "restitution" : "viscoelastic";
  if (sec.string("damping_model", model)) {
    if (model == "viscoelastic") m.damping_model = Material::Damping::Viscoelastic;
    else if (model == "restitution") m.damping_model = Material::Damping::Restitution;
    else
      throw InputError(sec.field("damping_model"), "'" + model + "' is not a damping model; allowed: viscoelastic, restitution");
  }
  sec.number("restitution", Range{0.0, 1.0, true, false}, m.restitution);
}

void read_cohesion(const json& j, Cohesion& c) {
  const Section sec(j, "cohesion", {"epsilon", "cutoff_factor", "force_shifted"});
  sec.quantity("epsilon", Dimension::Energy, kNonNegative, c.epsilon);
  sec.number("cutoff_factor", Range{1.0, kInf, true, true}, c.cutoff_factor);
  sec.boolean("force_shifted", c.force_shifted);
}

Vec3 read_gravity(const json& j) {
  if (!j.is_array() || j.size() != 3) throw InputError("gravity", type_error("an array of 3 accelerations [gx, gy, gz]", j));
  Vec3 g;
  for (int k = 0; k < 3; ++k)
    g[k] = parse_quantity(j[static_cast<std::size_t>(k)], Dimension::Acceleration, "gravity[" + std::to_string(k) + "]");
  return g;
}

// A file's unit: a number (SI per file unit), a quantity ("1 um") or a bare unit ("um").
bool read_file_unit(const Section& sec, const std::string& key, Dimension d, double& out) {
  if (!sec.has(key)) return false;
  const json& v = sec.get(key);
  double x = 0;
  if (v.is_string() && unit_factor(v.get_ref<const std::string&>(), d))
    x = *unit_factor(v.get_ref<const std::string&>(), d);
  else
    x = parse_quantity(v, d, sec.field(key));
  if (!kPositive.contains(x)) throw InputError(sec.field(key), outside(describe_quantity(v, x, d), kPositive, si_unit(d)));
  out = x;
  return true;
}

void read_initial(const json& j, InitialConfiguration& init) {
  const Section sec(j, "initial", {"type", "max_tries", "path", "length_unit", "velocity_unit", "sha256"});
  std::string type = init.kind == InitialConfiguration::Kind::File ? "file" : "placement";
  sec.string("type", type);
  if (type != "placement" && type != "file")
    throw InputError(sec.field("type"), "'" + type + "' is not an initial configuration; allowed: placement, file");
  const bool file = type == "file";
  init.kind = file ? InitialConfiguration::Kind::File : InitialConfiguration::Kind::Placement;
  for (const char* key : {"path", "length_unit", "velocity_unit", "sha256"})
    if (!file && sec.has(key)) throw InputError(sec.field(key), "applies only to type 'file' (this is type 'placement')");
  if (file && sec.has("max_tries"))
    throw InputError(sec.field("max_tries"), "applies only to type 'placement' (this is type 'file')");
  sec.integer("max_tries", 1, kMaxCount, init.max_tries);
  if (file) {
    if (!sec.string("path", init.path)) throw InputError(sec.field("path"), "is required for type 'file'");
    if (init.path.empty()) throw InputError(sec.field("path"), "is empty");
    // The system's calls would stop reading the name at it, and open another file.
    if (init.path.find('\0') != std::string::npos) throw InputError(sec.field("path"), "holds a NUL character");
    read_file_unit(sec, "length_unit", Dimension::Length, init.length_unit);
    read_file_unit(sec, "velocity_unit", Dimension::Velocity, init.velocity_unit);
    if (sec.string("sha256", init.sha256) &&
        (init.sha256.size() != 64 ||
         init.sha256.find_first_not_of("0123456789abcdef") != std::string::npos))
      throw InputError(sec.field("sha256"), "'" + init.sha256 + "' is not a SHA-256 (64 lower-case hex digits)");
  }
}

void read_time_step(const json& j, TimeStep& dt) {
  if (j.is_string() && j.get_ref<const std::string&>() == "auto") {
    dt.automatic = true;
    dt.value = 0.0;
    return;
  }
  if (!j.is_number() && !j.is_string()) throw InputError("dt", type_error("\"auto\" or a time", j));
  const double x = parse_quantity(j, Dimension::Time, "dt");
  if (!kPositive.contains(x)) throw InputError("dt", outside(describe_quantity(j, x, Dimension::Time), kPositive, "s"));
  dt.automatic = false;
  dt.value = x;
}

void read_run(const json& j, RunLength& run) {
  const Section sec(j, "run", {"time", "steps", "until_settled"});
  const auto kinds = run_kind_keys(j);
  if (kinds.size() != 1)
    throw InputError("run", "give exactly one of time, steps, until_settled (got " +
                                (kinds.empty() ? std::string("none") : join_names(kinds)) + ")");
  if (sec.quantity("time", Dimension::Time, kPositive, run.time)) run.kind = RunLength::Kind::Time;
  if (sec.integer("steps", 0, kMaxCount, run.steps)) run.kind = RunLength::Kind::Steps;  // 0: export only
  if (sec.has("until_settled")) {
    run.kind = RunLength::Kind::UntilSettled;
    const Section us(sec.get("until_settled"), "run.until_settled",
                     {"kinetic_energy_per_particle", "phi_change", "z_change", "window", "min_time", "max_time"});
    SettleCriterion& c = run.settle;
    us.quantity("kinetic_energy_per_particle", Dimension::Energy, kPositive, c.kinetic_energy_per_particle);
    us.number("phi_change", Range{0.0, 1.0, true, false}, c.phi_change);
    us.number("z_change", kPositive, c.z_change);
    us.quantity("window", Dimension::Time, kPositive, c.window);
    us.quantity("min_time", Dimension::Time, kNonNegative, c.min_time);
    us.quantity("max_time", Dimension::Time, kPositive, run.time);
    if (c.min_time >= run.time)
      throw InputError(us.field("min_time"), format_number(c.min_time) + " s" +
                                                 (us.has("min_time") ? "" : " (the default)") +
                                                 " is not below max_time = " + format_number(run.time) + " s");
    if (c.window > run.time)
      throw InputError(us.field("window"), format_number(c.window) + " s" + (us.has("window") ? "" : " (the default)") +
                                               " is longer than max_time = " + format_number(run.time) + " s");
  }
}

void read_rdf(const json& j, Scene& s) {
  const Section sec(j, "rdf", {"shell_width", "shells"});
  sec.quantity("shell_width", Dimension::Length, kPositive, s.rdf_shell_width);
  sec.integer("shells", 1, 1'000'000, s.rdf_shells);
}

void read_outputs(const json& j, Outputs& o) {
  const Section sec(j, "outputs", {"series", "rdf", "configuration"});
  sec.boolean("series", o.series);
  sec.boolean("rdf", o.rdf);
  sec.boolean("configuration", o.configuration);
}

const std::vector<std::string> kSceneKeys{
    "preset",   "name",           "box",          "n",           "size_distribution", "material",
    "cohesion", "gravity",        "initial",      "dt",          "dt_safety_factor",  "allow_unstable",
    "run",      "sample_interval", "skin",        "inner_box_margin", "contact_tolerance", "rdf",
    "checkpoint_every", "threads", "seed",        "outputs"};

// What is checked of a scene's initial file once read: its count against n where the scene
// gives n (else n is the file's), its radii within [r_min, r_max].
void check_initial_packing(Scene& s, const Packing& packing, bool n_given) {
  const auto count = static_cast<std::int64_t>(packing.size());
  if (count > kMaxParticles)
    throw InputError("initial.path", "holds " + std::to_string(count) + " spheres, more than the allowed " +
                                         std::to_string(kMaxParticles));
  if (n_given && count != s.n)
    throw InputError("n", std::to_string(s.n) + " does not match the " + std::to_string(count) +
                              " spheres in initial.path: leave n out to take it from the file (a scene written "
                              "out, as a sweep's runs are, names the count its file had then, so for such a scene "
                              "the file has changed since)");
  s.n = static_cast<int>(count);
  double smallest = kInf, largest = 0;
  for (double r : packing.radius) {
    smallest = std::min(smallest, r);
    largest = std::max(largest, r);
  }
  // The rest of the engine sizes its grids from [r_min, r_max]: it must bound the file's radii.
  if (largest > s.size_distribution.r_max)
    throw InputError("size_distribution.r_max", format_number(s.size_distribution.r_max) +
                                                    " m is below the largest radius in initial.path, " +
                                                    format_number(largest) + " m");
  if (smallest < s.size_distribution.r_min)
    throw InputError("size_distribution.r_min", format_number(s.size_distribution.r_min) +
                                                    " m is above the smallest radius in initial.path, " +
                                                    format_number(smallest) + " m");
}

Scene read_scene(const json& j, const std::string& base_dir, bool n_given, InitialFile initial_file,
                 const Packing* given) {
  const Section sec(j, "", kSceneKeys);
  Scene s;
  // A sweep names its runs' scenes "NAME/LABEL/epsK/rR", from a name and a label of up to
  // 200 characters each.
  if (sec.string("name", s.name)) check_display_text(s.name, "name", 500);
  if (sec.has("box")) read_box(sec.get("box"), s.box);
  sec.integer("n", 1, kMaxParticles, s.n);
  if (sec.has("size_distribution")) s.size_distribution = read_size_distribution(sec.get("size_distribution"));
  if (sec.has("material")) read_material(sec.get("material"), s.material);
  if (sec.has("cohesion")) read_cohesion(sec.get("cohesion"), s.cohesion);
  if (sec.has("gravity")) s.gravity = read_gravity(sec.get("gravity"));
  if (sec.has("initial")) read_initial(sec.get("initial"), s.initial);
  if (sec.has("dt")) read_time_step(sec.get("dt"), s.dt);
  sec.number("dt_safety_factor", Range{0.0, 1.0, true, false}, s.dt.safety_factor);
  sec.boolean("allow_unstable", s.dt.allow_unstable);
  if (sec.has("run")) read_run(sec.get("run"), s.run);
  sec.quantity("sample_interval", Dimension::Time, kPositive, s.sample_interval);
  sec.quantity("skin", Dimension::Length, kNonNegative, s.skin);
  sec.quantity("inner_box_margin", Dimension::Length, kNonNegative, s.inner_box_margin);
  sec.number("contact_tolerance", Range{0.0, 1.0, false, true}, s.contact_tolerance);
  if (sec.has("rdf")) read_rdf(sec.get("rdf"), s);
  sec.integer("checkpoint_every", 0, kMaxCount, s.checkpoint_every);
  sec.integer("threads", 1, 4096, s.threads);
  sec.unsigned_integer("seed", s.seed);
  if (sec.has("outputs")) read_outputs(sec.get("outputs"), s.outputs);

  // Relations between fields.
  const double diameter = 2.0 * s.size_distribution.r_max;
  const std::pair<const char*, double> sides[] = {{"lx", s.box.lx}, {"ly", s.box.ly}, {"lz", s.box.lz}};
  for (const auto& [key, side] : sides) {
    if (side <= diameter) {
      const std::string f = std::string("box.") + key;
      const std::string value = sec.has("box") && sec.get("box").contains(key)
                                    ? describe_quantity(sec.get("box")[key], side, Dimension::Length)
                                    : format_number(side) + " m";
      throw InputError(f, value + " is not larger than 2·r_max = " + format_number(diameter) +
                              " m: box smaller than the largest sphere");
    }
  }
  const double margin = s.inner_box_margin;
  if (2.0 * margin >= s.box.lx || 2.0 * margin >= s.box.ly || 2.0 * margin >= s.box.lz)
    throw InputError("inner_box_margin", format_number(margin) + " m leaves no inner measurement box in a box of " +
                                             format_number(s.box.lx) + " × " + format_number(s.box.ly) + " × " +
                                             format_number(s.box.lz) + " m");

  if (s.initial.kind == InitialConfiguration::Kind::Placement && initial_file == InitialFile::Read) {
    // Placement would search for max_tries before giving up on spheres that cannot fit: n
    // spheres of r_min at least would need more than the box's volume.
    constexpr double kPi = 3.14159265358979323846;
    const double least = static_cast<double>(s.n) * (4.0 / 3.0) * kPi * std::pow(s.size_distribution.r_min, 3);
    const double fraction = least / (s.box.lx * s.box.ly * s.box.lz);
    if (fraction > 1.0)
      throw InputError("n", std::to_string(s.n) + " spheres of radius r_min = " + format_number(s.size_distribution.r_min) +
                                " m or more need " + format_number(fraction) +
                                " times the box's volume: lower n or enlarge the box");
  }
  if (s.initial.kind == InitialConfiguration::Kind::File) {
    s.initial.path = resolve_input_path(s.initial.path, base_dir);
    if (initial_file == InitialFile::NotRead) return s;
    if (given) {
      check_initial_packing(s, *given, n_given);
    } else {
      check_initial_packing(s, read_configuration_file(s.initial.path, s.box, s.initial.length_unit,
                                                       s.initial.velocity_unit, s.initial.sha256),
                            n_given);
    }
  }
  return s;
}

Scene parse_scene_with(const json& j, const std::string& base_dir, InitialFile initial_file, const Packing* given) {
  if (!j.is_object()) throw InputError("scene", type_error("a JSON object", j));
  if (!j.contains("preset")) return read_scene(j, base_dir, j.contains("n"), initial_file, given);
  const json& name = j.at("preset");
  if (!name.is_string()) throw InputError("preset", type_error("a preset name", name));
  // An empty run would merge into the preset's and leave it as it is.
  if (j.contains("run") && j["run"].is_object() && j["run"].empty())
    throw InputError("run", "give exactly one of time, steps, until_settled (got none)");
  json merged = preset_json(name.get<std::string>());
  json overrides = j;
  overrides.erase("preset");
  merge_scene(merged, overrides);
  return read_scene(merged, base_dir, j.contains("n"), initial_file, given);
}

}  // namespace

Scene parse_scene(const json& j, const std::string& base_dir, InitialFile initial_file) {
  return parse_scene_with(j, base_dir, initial_file, nullptr);
}

Scene parse_scene(const json& j, const std::string& base_dir, const Packing& initial_file) {
  return parse_scene_with(j, base_dir, InitialFile::Read, &initial_file);
}

json to_json(const Scene& s) {
  json j;
  j["name"] = s.name;
  j["box"] = {{"lx", s.box.lx}, {"ly", s.box.ly}, {"lz", s.box.lz}};
  j["n"] = s.n;

  const SizeDistributionSpec& d = s.size_distribution;
  json sd = {{"type", d.name}, {"r_min", d.r_min}, {"r_max", d.r_max}};
  if (d.kind == DistributionKind::Gaussian) {
    sd["mean"] = d.mean;
    sd["std_dev"] = d.std_dev;
  } else if (d.kind == DistributionKind::Levy) {
    sd["location"] = d.location;
    sd["scale"] = d.scale;
  }
  j["size_distribution"] = sd;

  const Material& m = s.material;
  j["material"] = {{"youngs_modulus", m.youngs_modulus}, {"poisson_ratio", m.poisson_ratio},
                   {"density", m.density},               {"damping_time", m.damping_time},
                   {"friction", m.friction},             {"rolling_friction", m.rolling_friction},
                   {"damping_model", m.damping_model == Material::Damping::Restitution ? "restitution" : "viscoelastic"},
                   {"restitution", m.restitution}};
  j["cohesion"] = {{"epsilon", s.cohesion.epsilon},
                   {"cutoff_factor", s.cohesion.cutoff_factor},
                   {"force_shifted", s.cohesion.force_shifted}};
  j["gravity"] = json::array({s.gravity.x(), s.gravity.y(), s.gravity.z()});

  if (s.initial.kind == InitialConfiguration::Kind::File) {
    j["initial"] = {{"type", "file"},
                    {"path", s.initial.path},
                    {"length_unit", s.initial.length_unit},
                    {"velocity_unit", s.initial.velocity_unit}};
    if (!s.initial.sha256.empty()) j["initial"]["sha256"] = s.initial.sha256;
  } else {
    j["initial"] = {{"type", "placement"}, {"max_tries", s.initial.max_tries}};
  }

  j["dt"] = s.dt.automatic ? json("auto") : json(s.dt.value);
  j["dt_safety_factor"] = s.dt.safety_factor;
  j["allow_unstable"] = s.dt.allow_unstable;

  switch (s.run.kind) {
    case RunLength::Kind::Time: j["run"] = {{"time", s.run.time}}; break;
    case RunLength::Kind::Steps: j["run"] = {{"steps", s.run.steps}}; break;
    case RunLength::Kind::UntilSettled: {
      const SettleCriterion& c = s.run.settle;
      j["run"] = {{"until_settled",
                   {{"kinetic_energy_per_particle", c.kinetic_energy_per_particle},
                    {"phi_change", c.phi_change},
                    {"z_change", c.z_change},
                    {"window", c.window},
                    {"min_time", c.min_time},
                    {"max_time", s.run.time}}}};
      break;
    }
  }
  j["sample_interval"] = s.sample_interval;
  j["skin"] = s.skin;
  j["inner_box_margin"] = s.inner_box_margin;
  j["contact_tolerance"] = s.contact_tolerance;
  j["rdf"] = {{"shell_width", s.rdf_shell_width}, {"shells", s.rdf_shells}};
  j["checkpoint_every"] = s.checkpoint_every;
  j["threads"] = s.threads;
  j["seed"] = s.seed;
  j["outputs"] = {{"series", s.outputs.series}, {"rdf", s.outputs.rdf}, {"configuration", s.outputs.configuration}};
  return j;
}

}  // namespace granpack
