#include "result_codec.hpp"

#include <cmath>
#include <cstdint>
#include <limits>

#include "granpack/errors.hpp"
#include "granpack/units.hpp"

namespace granpack::service {

using nlohmann::json;

namespace {

// JSON has no infinity: a limit that does not apply (LJ with ε = 0) is written as null.
json finite_or_null(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

double number_at(const json& j, const char* key, const std::string& prefix) {
  const auto it = j.find(key);
  if (it == j.end() || !it->is_number()) throw InputError(prefix + key, "must be a number");
  const double v = it->get<double>();
  if (!std::isfinite(v)) throw InputError(prefix + key, "must be finite");
  return v;
}

std::vector<double> numbers_at(const json& j, const char* key, const std::string& prefix) {
  const auto it = j.find(key);
  if (it == j.end() || !it->is_array()) throw InputError(prefix + key, "must be an array of numbers");
  std::vector<double> out;
  out.reserve(it->size());
  for (const auto& v : *it) {
    if (!v.is_number()) throw InputError(prefix + key, "must be an array of numbers");
    out.push_back(v.get<double>());
  }
  return out;
}

}  // namespace

StoredResult stored_result_from(const RunResult& r, const std::string& host, const std::string& worker) {
  StoredResult s;
  s.engine_version = r.engine_version.empty() ? engine_version() : r.engine_version;
  s.host = host;
  s.worker = worker;
  s.phi_initial = r.phi_initial;
  s.phi_initial_box = r.phi_initial_box;
  s.phi_final = r.phi_final;
  s.z_final = r.z_final;
  s.ke_final_translational = r.ke_final_translational;
  s.ke_final_rotational = r.ke_final_rotational;
  s.sim_time = r.sim_time;
  s.settled = r.settled;
  s.steps = r.steps;
  s.dt = r.dt;
  s.wall_seconds = r.wall_seconds;
  s.us_per_particle_step = r.us_per_particle_step;
  s.radii = {{"mean_m", finite_or_null(r.radii.mean)},
             {"std_dev_m", finite_or_null(r.radii.std_dev)},
             {"min_m", finite_or_null(r.radii.min)},
             {"max_m", finite_or_null(r.radii.max)},
             {"skewness", finite_or_null(r.radii.skewness)},
             {"polydispersity", finite_or_null(r.radii.polydispersity)}};
  s.limits = {{"hertz_collision_time_s", finite_or_null(r.limits.hertz_collision_time)},
              {"damping_limit_s", finite_or_null(r.limits.damping_limit)},
              {"lj_limit_s", finite_or_null(r.limits.lj_limit)},
              {"max_impact_speed_m_per_s", finite_or_null(r.limits.max_impact_speed)},
              {"dt_max_s", finite_or_null(r.limits.dt_max)},
              {"dt_chosen_s", finite_or_null(r.limits.dt_chosen)},
              {"limiting", r.limits.limiting}};
  s.series = r.series;
  s.rdf = r.rdf;
  return s;
}

json to_wire(const StoredResult& r) {
  json series = {{"time_s", json::array()},
                 {"phi", json::array()},
                 {"z", json::array()},
                 {"ke_translational_J", json::array()},
                 {"ke_rotational_J", json::array()}};
  for (const auto& p : r.series) {
    series["time_s"].push_back(p.time);
    series["phi"].push_back(p.packing_fraction);
    series["z"].push_back(p.coordination_number);
    series["ke_translational_J"].push_back(p.ke_translational);
    series["ke_rotational_J"].push_back(p.ke_rotational);
  }
  return {{"engine_version", r.engine_version},
          {"host", r.host},
          {"worker", r.worker},
          {"phi_initial", r.phi_initial},
          {"phi_initial_box", r.phi_initial_box},
          {"phi_final", r.phi_final},
          {"z_final", r.z_final},
          {"ke_final_translational_J", r.ke_final_translational},
          {"ke_final_rotational_J", r.ke_final_rotational},
          {"sim_time_s", r.sim_time},
          {"settled", r.settled},
          {"steps", r.steps},
          {"dt_s", r.dt},
          {"wall_seconds", r.wall_seconds},
          {"us_per_particle_step", r.us_per_particle_step},
          {"radii", r.radii},
          {"limits", r.limits},
          {"series", series},
          {"rdf", {{"r_m", r.rdf.r}, {"g_paper", r.rdf.g_paper}, {"g_ideal", r.rdf.g_ideal}}}};
}

StoredResult stored_result_from_wire(const json& j) {
  if (!j.is_object()) throw InputError("result", "must be an object");
  const std::string p = "result.";
  StoredResult r;
  const auto text = [&](const char* key) {
    const auto it = j.find(key);
    if (it == j.end() || !it->is_string()) throw InputError(p + key, "must be a string");
    return it->get<std::string>();
  };
  r.engine_version = text("engine_version");
  r.host = text("host");
  r.worker = text("worker");
  r.phi_initial = number_at(j, "phi_initial", p);
  r.phi_initial_box = number_at(j, "phi_initial_box", p);
  r.phi_final = number_at(j, "phi_final", p);
  r.z_final = number_at(j, "z_final", p);
  r.ke_final_translational = number_at(j, "ke_final_translational_J", p);
  r.ke_final_rotational = number_at(j, "ke_final_rotational_J", p);
  r.sim_time = number_at(j, "sim_time_s", p);
  if (!j.contains("settled") || !j["settled"].is_boolean()) throw InputError(p + "settled", "must be a boolean");
  r.settled = j["settled"].get<bool>();
  if (!j.contains("steps") || !j["steps"].is_number_integer()) throw InputError(p + "steps", "must be an integer");
  if (j["steps"].is_number_unsigned() && j["steps"].get<std::uint64_t>() > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
    throw InputError(p + "steps", j["steps"].dump() + " is beyond a step count (2^63 - 1)");
  r.steps = j["steps"].get<std::int64_t>();
  r.dt = number_at(j, "dt_s", p);
  r.wall_seconds = number_at(j, "wall_seconds", p);
  r.us_per_particle_step = number_at(j, "us_per_particle_step", p);
  if (!j.contains("radii") || !j["radii"].is_object()) throw InputError(p + "radii", "must be an object");
  if (!j.contains("limits") || !j["limits"].is_object()) throw InputError(p + "limits", "must be an object");
  r.radii = j["radii"];
  r.limits = j["limits"];

  if (!j.contains("series") || !j["series"].is_object()) throw InputError(p + "series", "must be an object");
  const json& s = j["series"];
  const std::string sp = p + "series.";
  const auto t = numbers_at(s, "time_s", sp), phi = numbers_at(s, "phi", sp), z = numbers_at(s, "z", sp),
             ket = numbers_at(s, "ke_translational_J", sp), ker = numbers_at(s, "ke_rotational_J", sp);
  if (phi.size() != t.size() || z.size() != t.size() || ket.size() != t.size() || ker.size() != t.size()) {
    throw InputError(p + "series", "columns differ in length");
  }
  for (std::size_t i = 0; i < t.size(); ++i) r.series.push_back(SeriesSample{t[i], phi[i], z[i], ket[i], ker[i]});

  if (!j.contains("rdf") || !j["rdf"].is_object()) throw InputError(p + "rdf", "must be an object");
  const std::string rp = p + "rdf.";
  r.rdf.r = numbers_at(j["rdf"], "r_m", rp);
  r.rdf.g_paper = numbers_at(j["rdf"], "g_paper", rp);
  r.rdf.g_ideal = numbers_at(j["rdf"], "g_ideal", rp);
  if (r.rdf.g_paper.size() != r.rdf.r.size() || r.rdf.g_ideal.size() != r.rdf.r.size()) {
    throw InputError(p + "rdf", "columns differ in length");
  }
  check_result_figures(r);
  return r;
}

void check_result_figures(const StoredResult& r) {
  const auto bad = [](const std::string& field, const std::string& why) { throw InputError("result." + field, why); };
  // What a run can report: fractions within [0, 1], counts and energies not negative, a
  // time step above zero.
  enum class Range { Fraction, NonNegative, Positive };
  const auto check = [&](const std::string& field, double value, Range range) {
    if (!std::isfinite(value)) bad(field, "is not finite");
    if (range == Range::Fraction && !(value >= 0 && value <= 1)) bad(field, format_number(value) + " is not within [0, 1]");
    if (range == Range::NonNegative && value < 0) bad(field, format_number(value) + " is negative");
    if (range == Range::Positive && !(value > 0)) bad(field, format_number(value) + " is not positive");
  };
  check("phi_initial", r.phi_initial, Range::Fraction);
  check("phi_initial_box", r.phi_initial_box, Range::Fraction);
  check("phi_final", r.phi_final, Range::Fraction);
  check("z_final", r.z_final, Range::NonNegative);
  check("ke_final_translational_J", r.ke_final_translational, Range::NonNegative);
  check("ke_final_rotational_J", r.ke_final_rotational, Range::NonNegative);
  check("sim_time_s", r.sim_time, Range::NonNegative);
  check("dt_s", r.dt, Range::Positive);
  check("wall_seconds", r.wall_seconds, Range::NonNegative);
  check("us_per_particle_step", r.us_per_particle_step, Range::NonNegative);
  if (r.steps < 0) bad("steps", std::to_string(r.steps) + " is negative");
  double last_time = 0;
  for (std::size_t i = 0; i < r.series.size(); ++i) {
    // Named as the wire's columns are: result.series.phi[3].
    const SeriesSample& s = r.series[i];
    const auto at = [i](const char* column) { return std::string("series.") + column + "[" + std::to_string(i) + "]"; };
    check(at("time_s"), s.time, Range::NonNegative);
    if (s.time < last_time) bad(at("time_s"), "is before the sample above it");
    last_time = s.time;
    check(at("phi"), s.packing_fraction, Range::Fraction);
    check(at("z"), s.coordination_number, Range::NonNegative);
    check(at("ke_translational_J"), s.ke_translational, Range::NonNegative);
    check(at("ke_rotational_J"), s.ke_rotational, Range::NonNegative);
  }
  for (std::size_t i = 0; i < r.rdf.r.size(); ++i) {
    const auto at = [i](const char* column) { return std::string("rdf.") + column + "[" + std::to_string(i) + "]"; };
    check(at("r_m"), r.rdf.r[i], Range::NonNegative);
    check(at("g_paper"), r.rdf.g_paper[i], Range::NonNegative);
    check(at("g_ideal"), r.rdf.g_ideal[i], Range::NonNegative);
  }
}

}  // namespace granpack::service
