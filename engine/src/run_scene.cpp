// The driver of one run: initial packing, stepping with samples, settle detection,
// progress, cancel, checkpoints, final observables.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "granpack/configuration_file.hpp"
#include "granpack/errors.hpp"
#include "granpack/input_file.hpp"
#include "granpack/observables.hpp"
#include "granpack/placement.hpp"
#include "granpack/rng.hpp"
#include "granpack/simulation.hpp"
#include "granpack/size_distribution.hpp"
#include "granpack/units.hpp"

namespace granpack {

namespace {

// The longest run, in steps, as a scene's steps are bounded (scene.cpp).
constexpr double kMaxRunSteps = 1e15;

constexpr double kPi = 3.14159265358979323846;

// The steps of dt a run of `time` takes (the whole steps that reach it; a rounding error of a
// part in 1e9 does not add one).
double steps_in(double time, double dt) { return std::ceil(time / dt - 1e-9); }

// Steps between samples or in a window (`ratio` of the interval to dt, or of the window to a
// sample's interval): at least 1; one longer than any run is that of a run's ends only.
std::int64_t steps_of(double ratio) { return std::max<std::int64_t>(1, std::llround(std::min(ratio, kMaxRunSteps))); }

double whole_box_fraction(const Packing& p, const Box& box) {
  double v = 0;
  for (double r : p.radius) v += (4.0 / 3.0) * kPi * r * r * r;
  return v / (box.lx * box.ly * box.lz);
}

struct Observation {
  SeriesSample sample;
  InnerBox inner;
};

// φ, z and KE of the current state. z is skipped (NaN-free zero) when the scene does not ask
// for it between the ends of the run: model only what a scene needs.
Observation observe(const Scene& scene, const Packing& state, const std::vector<double>& mass, double time,
                    bool with_z) {
  Observation o;
  o.inner = inner_measurement_box(scene.box, state.position, state.radius, scene.inner_box_margin);
  o.sample.time = time;
  o.sample.packing_fraction = packing_fraction(state.position, state.radius, o.inner);
  o.sample.coordination_number =
      with_z ? coordination_number(state.position, state.radius, scene.box, o.inner, scene.contact_tolerance).mean
             : 0.0;
  const KineticEnergy ke = kinetic_energy_per_particle(state.velocity, state.spin, mass, state.radius);
  o.sample.ke_translational = ke.translational;
  o.sample.ke_rotational = ke.rotational;
  return o;
}

Packing initial_packing(const Scene& scene, std::uint64_t seed, const RunControl& control, double& phi_box) {
  if (scene.initial.kind == InitialConfiguration::Kind::File) {
    // The run's own read is checked against a pinned digest too: the file may change after
    // the scene was read.
    Packing p = read_configuration_file(scene.initial.path, scene.box, scene.initial.length_unit,
                                        scene.initial.velocity_unit, scene.initial.sha256);
    phi_box = whole_box_fraction(p, scene.box);
    return p;
  }
  Rng rng(seed);
  const SizeDistribution dist(scene.size_distribution);
  PlacementResult placed = place_spheres(scene.box, scene.n, dist, rng, scene.initial.max_tries, control.cancelled);
  phi_box = placed.phi_box;
  return std::move(placed.packing);
}

// What a resume must share with the run that wrote the checkpoint: the scene as to_json
// gives it, and the seed, less what may change between the two: the name, the run's length
// (a run may be extended), the outputs, the RDF's shells (the RDF is taken at the end only),
// the threads, the checkpoint interval, and the initial configuration (a resumed run's
// spheres are the checkpoint's).
nlohmann::json resumable_scene(const Scene& scene, std::uint64_t seed) {
  nlohmann::json j = to_json(scene);
  for (const char* key : {"name", "run", "outputs", "rdf", "threads", "checkpoint_every", "initial"}) j.erase(key);
  j["seed"] = seed;
  return j;
}

// The keys down to the first place where two scene documents differ; empty when they do not.
std::vector<std::string> first_difference(const nlohmann::json& a, const nlohmann::json& b) {
  if (a.is_object() && b.is_object()) {
    for (const auto& [key, value] : a.items()) {
      if (!b.contains(key)) return {key};
      if (std::vector<std::string> d = first_difference(value, b[key]); !d.empty()) {
        d.insert(d.begin(), key);
        return d;
      }
    }
    for (const auto& [key, value] : b.items())
      if (!a.contains(key)) return {key};
    return {};
  }
  return a == b ? std::vector<std::string>{} : std::vector<std::string>{""};
}

// A checkpoint continues the scene and seed that wrote it: another material, box, ε or dt
// would go on from its state with other physics and no sign of it. (Driver states written
// before they held their scene are taken as they are.)
void check_same_scene(const nlohmann::json& driver, const Scene& scene, std::uint64_t seed, const std::string& path) {
  if (!driver.is_object() || !driver.contains("scene")) return;
  const nlohmann::json& theirs = driver["scene"];
  if (!theirs.is_object()) throw InputError("checkpoint", path + " holds a scene that is not an object (corrupt)");
  const nlohmann::json ours = resumable_scene(scene, seed);
  std::vector<std::string> keys = first_difference(theirs, ours);
  if (keys.empty()) return;
  if (keys.back().empty()) keys.pop_back();  // the values at these keys differ
  std::string field;
  nlohmann::json::json_pointer at;
  for (const std::string& key : keys) {
    field += (field.empty() ? "" : ".") + key;
    at /= key;
  }
  auto shown = [&](const nlohmann::json& j) { return j.contains(at) ? j[at].dump() : std::string("absent"); };
  std::string why = path + " was written by another scene or seed: its " + field + " is " + shown(theirs) +
                    ", this one's " + shown(ours);
  if (field == "n" && scene.initial.kind == InitialConfiguration::Kind::File)
    why += " (the spheres of its initial file)";
  throw InputError("checkpoint", why + " (resume with the scene and seed that wrote it)");
}

// The driver state's checksum: checkpoint_checksum of the state's JSON text without its
// "checksum" field, as nlohmann dumps it (keys sorted, numbers in their shortest round-trip
// form, so the text read back and dumped again is the text written), in 16 hex digits.
std::string driver_state_checksum(nlohmann::json j) {
  j.erase("checksum");
  const std::string text = j.dump();
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx",
                static_cast<unsigned long long>(checkpoint_checksum(text.data(), text.size())));
  return hex;
}

// A driver state with a checksum that does not match is corrupt (flipped bits, an edit); one
// without (written before driver states had one) is checked as JSON only, as it was.
void check_driver_state_checksum(const nlohmann::json& driver, const std::string& path) {
  if (!driver.is_object() || !driver.contains("checksum")) return;
  const nlohmann::json& stored = driver["checksum"];
  if (!stored.is_string() || stored.get<std::string>() != driver_state_checksum(driver))
    throw InputError("checkpoint", path + " is corrupt: its checksum does not match its contents");
}

nlohmann::json sample_json(const SeriesSample& s) {
  return {s.time, s.packing_fraction, s.coordination_number, s.ke_translational, s.ke_rotational};
}

SeriesSample sample_from_json(const nlohmann::json& j) {
  return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>(), j.at(3).get<double>(),
          j.at(4).get<double>()};
}

}  // namespace

std::int64_t run_end_step(const Scene& scene, double dt) {
  const RunLength& length = scene.run;
  if (length.kind == RunLength::Kind::Steps) return length.steps;
  // Beyond a step count an int64 holds the run would be "done" at once; far below that it
  // could not end anyway (1e15 steps are decades of any machine's time).
  const double steps = steps_in(length.time, dt);
  if (!(steps <= kMaxRunSteps))
    throw InputError(length.kind == RunLength::Kind::Time ? "run.time" : "run.until_settled.max_time",
                     format_number(length.time) + " s is " + format_number(steps) + " steps of dt = " +
                         format_number(dt) + " s, more than 1e15");
  return static_cast<std::int64_t>(steps);
}

void check_settle_test_can_run(const Scene& scene, double dt) {
  if (scene.run.kind != RunLength::Kind::UntilSettled) return;
  const SettleCriterion& settle = scene.run.settle;
  const std::int64_t end_step = run_end_step(scene, dt);
  const std::int64_t sample_every = steps_of(scene.sample_interval / dt);
  const std::int64_t window_samples = steps_of(settle.window / (static_cast<double>(sample_every) * dt));
  // The settle test runs at samples (the k-th at step k·sample_every), from min_time on and
  // once a window of samples is there (k ≥ window_samples): the first such sample must come by
  // the run's end, or the run could never settle.
  const double sample_time = static_cast<double>(sample_every) * dt;
  const double by_time = std::ceil(settle.min_time / sample_time);
  std::int64_t k = by_time > static_cast<double>(window_samples) ? static_cast<std::int64_t>(std::min(by_time, kMaxRunSteps))
                                                                 : window_samples;
  // The test's own comparison, time ≥ min_time, where the division rounded up.
  while (k > window_samples && static_cast<double>(k - 1) * sample_time >= settle.min_time) --k;
  if (k > end_step / sample_every)
    throw InputError("sample_interval",
                     format_number(scene.sample_interval) + " s: the settle test (run.until_settled) runs at "
                     "samples, from min_time = " + format_number(settle.min_time) + " s on, once a window of " +
                     format_number(settle.window) + " s has its samples; the first it could run at, t = " +
                     format_rounded(static_cast<double>(k) * sample_time, 4) + " s, comes after max_time = " +
                     format_number(scene.run.time) + " s: the run could never settle; sample more often, or "
                     "allow a longer max_time");
}

RunResult run_scene(const Scene& scene, std::uint64_t seed, const RunControl& control) {
  using clock = std::chrono::steady_clock;
  const auto wall_start = clock::now();
  RunResult result;
  result.engine_version = engine_version();
  result.seed = seed;

  const bool resume = !control.resume_from.empty();
  // The driver state beside the checkpoint: read first, as it says which scene wrote the pair.
  const std::string driver_state = control.resume_from + ".json";
  nlohmann::json driver;
  if (resume) {
    open_input_file(control.resume_from, "checkpoint", std::ios::binary);  // its errors come first
    driver = read_json_input_file(driver_state, "checkpoint");
    check_driver_state_checksum(driver, driver_state);
    check_same_scene(driver, scene, seed, driver_state);
  }
  // A resumed run's spheres are the checkpoint's: it is not placed again nor its file read
  // again, and an initial file that has changed since the run began gives the observables no
  // other radii and masses.
  Packing initial;
  if (!resume) initial = initial_packing(scene, seed, control, result.phi_initial_box);
  Simulation sim = resume ? Simulation::from_checkpoint(scene, control.resume_from) : Simulation(scene, initial);
  if (resume) {
    const Packing state = sim.state();
    if (static_cast<std::int64_t>(state.size()) != static_cast<std::int64_t>(scene.n))
      throw InputError("checkpoint", control.resume_from + " holds " + std::to_string(state.size()) +
                                         " spheres and the scene " + std::to_string(scene.n) +
                                         " (n, or the spheres of its initial file): not the same run");
    initial.radius = state.radius;
    result.phi_initial_box = whole_box_fraction(initial, scene.box);
  }
  result.radii = radius_stats(initial.radius);
  // Lengths are SI: `"lx": 80` is 80 m. A packing a millionth of its box is most likely that.
  if (result.phi_initial_box < 1e-6)
    result.warnings.push_back("the spheres fill " + format_number(result.phi_initial_box) +
                              " of the box (whole-box phi at the start): a box far too large for them, perhaps "
                              "lengths given as bare numbers, which are metres");
  std::vector<double> mass(initial.size());
  for (std::size_t i = 0; i < initial.size(); ++i)
    mass[i] = scene.material.density * (4.0 / 3.0) * kPi * std::pow(initial.radius[i], 3);

  result.dt = sim.dt();
  result.limits = sim.limits();
  const std::size_t n = sim.size();

  const bool until_settled = scene.run.kind == RunLength::Kind::UntilSettled;
  // The settle test reads z from the samples, so an until_settled run measures it even when
  // no series is written.
  const bool with_series_z = scene.outputs.series || until_settled;
  if (resume) {
    const nlohmann::json& j = driver;
    try {
      // Written by write_checkpoint (below) before the engine's state: a run stopped between
      // the two files leaves it ahead of the state, never behind.
      if (j.contains("step") && j.at("step").get<std::int64_t>() < sim.step_count())
        throw InputError("checkpoint", driver_state + " is of step " + std::to_string(j.at("step").get<std::int64_t>()) +
                                           ", behind its checkpoint's step " + std::to_string(sim.step_count()) +
                                           " (not the pair one run wrote)");
      // A run without the series measured no z between its ends: those samples cannot become
      // a series. (A driver state of an older engine does not say; it is taken as it is.)
      if (with_series_z && j.contains("samples_have_z") && !j.at("samples_have_z").get<bool>())
        throw InputError("outputs.series", driver_state + " was written by a run without the series (outputs.series "
                                           "false), whose samples have no z: resume it without the series, or run "
                                           "the scene again from the start");
      result.phi_initial = j.at("phi_initial").get<double>();
      for (const auto& s : j.at("series")) result.series.push_back(sample_from_json(s));
    } catch (const nlohmann::json::exception& e) {
      throw InputError("checkpoint", driver_state + " is not a granpack driver state: " + e.what());
    }
    // Samples past the state's time: the resumed run takes them again.
    while (!result.series.empty() && result.series.back().time > sim.time()) result.series.pop_back();
    if (result.series.empty() || result.series.front().time != 0.0)
      throw InputError("checkpoint", driver_state + " has no series from t = 0");
  } else {
    Packing state = sim.state();
    const Observation first = observe(scene, state, mass, 0.0, true);
    result.phi_initial = first.sample.packing_fraction;
    result.series.push_back(first.sample);
  }

  const RunLength& length = scene.run;
  const double dt = sim.dt();
  const std::int64_t end_step = run_end_step(scene, dt);
  if (resume && end_step < sim.step_count()) {
    const char* field = length.kind == RunLength::Kind::Steps  ? "run.steps"
                        : length.kind == RunLength::Kind::Time ? "run.time"
                                                               : "run.until_settled.max_time";
    throw InputError(field, "ends at step " + std::to_string(end_step) + ", before the checkpoint's step " +
                                std::to_string(sim.step_count()) + ": a resumed run may be longer than the one "
                                "that wrote the checkpoint, not shorter");
  }
  const std::int64_t sample_every = steps_of(scene.sample_interval / dt);
  const std::int64_t cancel_every = 256;
  const SettleCriterion& settle = length.settle;
  const std::int64_t window_samples = steps_of(settle.window / (static_cast<double>(sample_every) * dt));
  if (until_settled && sim.step_count() == 0) check_settle_test_can_run(scene, dt);

  auto last_progress = clock::now();
  const auto stepping_start = clock::now();
  const std::int64_t first_step = sim.step_count();
  auto report = [&](bool force) {
    if (!control.on_progress) return;
    const auto now = clock::now();
    if (!force && std::chrono::duration<double>(now - last_progress).count() < control.progress_interval) return;
    last_progress = now;
    Progress p;
    p.step = sim.step_count();
    p.sim_time = sim.time();
    p.target_time = end_step * dt;
    const double elapsed = std::chrono::duration<double>(now - stepping_start).count();
    const double done_steps = static_cast<double>(p.step - first_step);
    p.steps_per_second = elapsed > 0 ? done_steps / elapsed : 0;
    p.fraction_done = end_step > 0 ? static_cast<double>(p.step) / end_step : 1.0;
    p.eta_seconds = p.steps_per_second > 0 ? (end_step - p.step) / p.steps_per_second : 0;
    const SeriesSample& last = result.series.back();
    p.kinetic_energy_per_particle = last.ke_translational + last.ke_rotational;
    p.packing_fraction = last.packing_fraction;
    control.on_progress(p);
  };

  const bool checkpoints = scene.checkpoint_every > 0 && !control.checkpoint_dir.empty();
  // The driver state first, then the engine's: each file is replaced whole (written aside and
  // renamed), but a run stopped between the two leaves a series ahead of the state, never
  // behind it, and a resume drops the samples past the state's time (above). The other order
  // left a series short of the samples since the previous checkpoint.
  auto write_checkpoint = [&]() {
    std::filesystem::create_directories(control.checkpoint_dir);
    const std::string path = (std::filesystem::path(control.checkpoint_dir) / "checkpoint.bin").string();
    nlohmann::json j;
    j["step"] = sim.step_count();
    j["scene"] = resumable_scene(scene, seed);
    j["phi_initial"] = result.phi_initial;
    j["samples_have_z"] = with_series_z;
    j["series"] = nlohmann::json::array();
    for (const auto& s : result.series) j["series"].push_back(sample_json(s));
    j["checksum"] = driver_state_checksum(j);
    const std::string tmp = path + ".json.tmp";
    {
      std::ofstream out(tmp);
      out << j.dump();
      out.close();
      // A short write must not replace the last good driver state.
      if (!out) throw SimulationError("cannot write checkpoint " + tmp);
    }
    std::filesystem::rename(tmp, path + ".json");
    sim.write_checkpoint(path);
  };

  while (sim.step_count() < end_step && !result.settled) {
    const std::int64_t now_step = sim.step_count();
    std::int64_t next = std::min({end_step, (now_step / sample_every + 1) * sample_every,
                                  (now_step / cancel_every + 1) * cancel_every});
    if (checkpoints) next = std::min(next, (now_step / scene.checkpoint_every + 1) * scene.checkpoint_every);
    sim.step(next - now_step);
    const std::int64_t s = sim.step_count();
    if (control.cancelled && control.cancelled()) throw Cancelled();
    if (s % sample_every == 0) {
      const Observation o = observe(scene, sim.state(), mass, sim.time(), with_series_z);
      result.series.push_back(o.sample);
      if (until_settled && sim.time() >= settle.min_time &&
          static_cast<std::int64_t>(result.series.size()) > window_samples) {
        const SeriesSample& back = result.series[result.series.size() - 1 - window_samples];
        const double ke = o.sample.ke_translational + o.sample.ke_rotational;
        double z_lo = o.sample.coordination_number, z_hi = z_lo;
        const std::size_t window_start = result.series.size() - 1 - static_cast<std::size_t>(window_samples);
        for (std::size_t i = window_start; i < result.series.size(); ++i) {
          z_lo = std::min(z_lo, result.series[i].coordination_number);
          z_hi = std::max(z_hi, result.series[i].coordination_number);
        }
        result.settled = ke < settle.kinetic_energy_per_particle &&
                         std::abs(o.sample.packing_fraction - back.packing_fraction) < settle.phi_change &&
                         z_hi - z_lo < settle.z_change;
      }
    }
    if (checkpoints && s % scene.checkpoint_every == 0) write_checkpoint();
    report(false);
  }

  // The time loop ends here: what follows is the end-of-run analysis, a cost per run rather
  // than per step (as LAMMPS's "Loop time" leaves out its statistics after the run).
  const auto stepping_end = clock::now();
  Packing final_state = sim.state();
  if (!resume && sim.step_count() == 0) {
    // No step taken (an export): the velocities and spins as given, not as recovered from the
    // half kick that starts a run (the rolling resistance may have stopped a slow spin in it).
    final_state.velocity = initial.velocity.empty() ? Vec3List(n, Vec3::Zero()) : initial.velocity;
    final_state.spin = initial.spin.empty() ? Vec3List(n, Vec3::Zero()) : initial.spin;
  }
  // z at the scene's tolerance and three wider ones, from one neighbour search; the first is
  // the final sample's z.
  Observation last = observe(scene, final_state, mass, sim.time(), false);
  std::vector<double> tolerances;
  for (double tau : {0.0, 1e-3, 1e-2, 5e-2}) tolerances.push_back(scene.contact_tolerance + tau);
  const std::vector<Coordination> by_tolerance =
      coordination_numbers(final_state.position, final_state.radius, scene.box, last.inner, tolerances);
  last.sample.coordination_number = by_tolerance.front().mean;
  if (result.series.empty() || result.series.back().time != last.sample.time) result.series.push_back(last.sample);
  else result.series.back() = last.sample;
  // Without `outputs.series` the samples between were the driver's own (the settle test, the
  // checkpoints), with z unmeasured on a run of fixed length: only the first and the last,
  // whose z is measured, are the run's output.
  if (!scene.outputs.series && result.series.size() > 2)
    result.series.erase(result.series.begin() + 1, result.series.end() - 1);
  result.phi_final = last.sample.packing_fraction;
  result.z_final = last.sample.coordination_number;
  result.z_final_without_rattlers = by_tolerance.front().mean_without_rattlers;
  result.inner_final = last.inner;
  result.inner_box_particles = by_tolerance.front().particles;
  result.rattlers = by_tolerance.front().rattlers;
  result.wall_contacts_per_particle = by_tolerance.front().wall_contacts_per_particle;
  for (std::string& w : inner_box_warnings(last.inner, static_cast<std::size_t>(result.inner_box_particles),
                                           scene.inner_box_margin))
    result.warnings.push_back(std::move(w));
  if (scene.gravity.x() != 0.0 || scene.gravity.y() != 0.0 || scene.gravity.z() >= 0.0)
    result.warnings.push_back(std::string(scene.gravity.isZero() ? "there is no gravity" : "gravity is not along -z") +
                              ": the inner box (from the floor z = 0 up to the packing's top) and the settle test "
                              "assume a bed on the floor, so phi and z may not be the bed's" +
                              (scene.gravity.isZero() ? " (a loose packing at rest counts as settled)" : ""));
  // A restitution given with the viscoelastic model would be taken for the one the run has.
  if (scene.material.restitution_unused())
    result.warnings.push_back("material.restitution " + format_number(scene.material.restitution) +
                              " is not used: the damping model is viscoelastic, whose damping is damping_time (" +
                              format_number(scene.material.damping_time) +
                              " s); \"damping_model\": \"restitution\" takes a constant restitution");
  if (scene.dt.allow_unstable && result.dt > result.limits.dt_max)
    result.warnings.push_back("dt " + format_number(result.dt) + " s is " + format_number(result.dt / result.limits.dt_max) +
                              " times the stability limit " + format_number(result.limits.dt_max) +
                              " s (allow_unstable): these figures are not those of the scene's physics");
  for (std::size_t k = 0; k < tolerances.size(); ++k)
    result.z_by_tolerance.emplace_back(tolerances[k], by_tolerance[k].mean);
  result.ke_final_translational = last.sample.ke_translational;
  result.ke_final_rotational = last.sample.ke_rotational;
  if (scene.outputs.rdf) {
    // The ideal gas fills the box up to the packing's top, the inner box's (a sphere bouncing
    // above the bed would otherwise add empty space and scale g_ideal by it).
    const Vec3 lo = Vec3::Zero();
    const double top = packing_top(final_state.position, final_state.radius);
    const Vec3 hi(scene.box.lx, scene.box.ly, std::min(top, scene.box.lz));
    result.rdf = radial_distribution(final_state.position, last.inner, lo, hi, scene.rdf_shell_width, scene.rdf_shells);
  }
  result.sim_time = sim.time();
  result.steps = sim.step_count();
  result.neighbor_rebuilds = sim.neighbor_rebuilds();
  result.final_packing = final_state;
  const auto end = clock::now();
  result.wall_seconds = std::chrono::duration<double>(end - wall_start).count();
  result.analysis_seconds = std::chrono::duration<double>(end - stepping_end).count();
  const double stepping = std::chrono::duration<double>(stepping_end - stepping_start).count();
  const double particle_steps = static_cast<double>(result.steps - first_step) * static_cast<double>(n);
  result.us_per_particle_step = particle_steps > 0 ? 1e6 * stepping / particle_steps : 0;
  report(true);
  return result;
}

nlohmann::json to_json(const RunResult& r) {
  nlohmann::json j;
  j["engine_version"] = r.engine_version;
  j["seed"] = r.seed;
  j["status"] = r.status;
  j["dt_s"] = r.dt;
  j["stability"] = {{"hertz_collision_time_s", r.limits.hertz_collision_time},
                    {"damping_limit_s", std::isfinite(r.limits.damping_limit) ? nlohmann::json(r.limits.damping_limit)
                                                                              : nlohmann::json(nullptr)},
                    {"lj_limit_s", std::isfinite(r.limits.lj_limit) ? nlohmann::json(r.limits.lj_limit)
                                                                    : nlohmann::json(nullptr)},
                    {"max_impact_speed_m_per_s", r.limits.max_impact_speed},
                    {"dt_max_s", r.limits.dt_max},
                    {"limiting", r.limits.limiting}};
  j["packing_fraction"] = {
      {"initial", r.phi_initial}, {"initial_whole_box", r.phi_initial_box}, {"final", r.phi_final}};
  nlohmann::json by_tau = nlohmann::json::array();
  for (const auto& [tau, z] : r.z_by_tolerance) by_tau.push_back({{"tolerance", tau}, {"z", z}});
  j["coordination_number"] = {{"final", r.z_final},
                               {"final_without_rattlers", r.z_final_without_rattlers},
                               {"by_tolerance", by_tau},
                               {"rattlers", r.rattlers},
                               {"wall_contacts_per_particle", r.wall_contacts_per_particle}};
  const InnerBox& b = r.inner_final;
  j["inner_box"] = {{"lo_m", {b.lo.x(), b.lo.y(), b.lo.z()}},
                    {"hi_m", {b.hi.x(), b.hi.y(), b.hi.z()}},
                    {"particles", r.inner_box_particles},
                    {"empty", b.empty()}};
  j["warnings"] = r.warnings;
  j["kinetic_energy_per_particle_J"] = {{"final", r.ke_final_translational + r.ke_final_rotational},
                                        {"final_translational", r.ke_final_translational},
                                        {"final_rotational", r.ke_final_rotational}};
  j["simulated_time_s"] = r.sim_time;
  j["settled"] = r.settled;
  j["radii_m"] = {{"mean", r.radii.mean},         {"std_dev", r.radii.std_dev},
                  {"min", r.radii.min},           {"max", r.radii.max},
                  {"skewness", r.radii.skewness}, {"polydispersity", r.radii.polydispersity}};
  j["particles"] = r.final_packing.size();
  j["cost"] = {{"steps", r.steps},
               {"neighbor_rebuilds", r.neighbor_rebuilds},
               {"wall_seconds", r.wall_seconds},
               {"analysis_seconds", r.analysis_seconds},
               {"us_per_particle_step", r.us_per_particle_step}};
  return j;
}

}  // namespace granpack
