#include "service.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

#include "aggregate.hpp"
#include "granpack/errors.hpp"
#include "result_codec.hpp"

namespace granpack::service {

using nlohmann::json;

double unix_now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

namespace {

json optional_json(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }
json optional_json(const std::optional<std::string>& v) { return v ? json(*v) : json(nullptr); }
json optional_json(const std::optional<std::int64_t>& v) { return v ? json(*v) : json(nullptr); }
json finite_or_null(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

json counts_json(const StateCounts& c) {
  return {{"queued", c.queued}, {"running", c.running}, {"done", c.done}, {"failed", c.failed}, {"cancelled", c.cancelled}};
}

// The share of the sweep's work that was carried out: a cancelled run's was not, so a
// cancelled sweep's bar stops where the cancel found it.
double sweep_progress(const SweepRow& s) {
  const int total = s.counts.total();
  if (total == 0) return 1.0;
  const double finished = s.counts.done + s.counts.failed;
  return std::clamp((finished + s.running_progress) / total, 0.0, 1.0);
}

json sweep_summary(const SweepRow& s) {
  return {{"id", s.id},
          {"name", s.name},
          {"state", sweep_state(s)},
          {"created_at", s.created_at},
          {"finished_at", optional_json(s.finished_at)},
          {"total", s.counts.total()},
          {"counts", counts_json(s.counts)},
          {"reused", s.reused},
          {"progress", sweep_progress(s)}};
}

// One realization has no scatter to measure: its standard deviation and error are unknown
// (null), not the 0 that MeanError holds for them.
json mean_error_json(const MeanError& m) {
  if (m.n == 0) return {{"mean", nullptr}, {"std_error", nullptr}, {"std_dev", nullptr}};
  if (m.n == 1) return {{"mean", finite_or_null(m.mean)}, {"std_error", nullptr}, {"std_dev", nullptr}};
  return {{"mean", finite_or_null(m.mean)}, {"std_error", finite_or_null(m.std_error)}, {"std_dev", finite_or_null(m.std_dev)}};
}

json fit_json(const FitRow& f, bool final) {
  json j = {{"distribution", f.distribution},
            {"ok", f.ok},
            {"message", f.message},
            {"points", f.points},
            {"distinct_epsilon", f.distinct_epsilon},
            {"weighted", f.weighted},
            {"final", final}};
  const auto put = [&](const char* key, double v) { j[key] = f.ok ? finite_or_null(v) : json(nullptr); };
  put("phi_max", f.phi_max);
  put("phi_max_err", f.phi_max_err);
  put("A", f.a);
  put("A_err", f.a_err);
  put("B_per_J", f.b);
  put("B_err_per_J", f.b_err);
  put("r_squared", f.r_squared);
  put("chi2_per_dof", f.chi2_per_dof);
  return j;
}

json run_brief(const RunRow& r) {
  return {{"id", r.id},
          {"state", to_string(r.state)},
          {"distribution", r.distribution},
          {"epsilon_J", r.epsilon},
          {"realization", r.realization},
          {"seed", r.seed},
          {"attempts", r.attempts},
          {"progress", r.progress},
          {"eta_seconds", optional_json(r.eta_seconds)},
          {"worker", optional_json(r.worker)},
          {"reused_from", optional_json(r.reused_from)},
          {"last_error", optional_json(r.last_error)}};
}

}  // namespace

const char* sweep_state(const SweepRow& s) {
  const StateCounts& c = s.counts;
  if (c.queued > 0 || c.running > 0) {
    return c.running > 0 || c.done + c.failed + c.cancelled > 0 ? "running" : "queued";
  }
  if (s.cancelled) return "cancelled";
  if (c.failed > 0) return "failed";
  return "done";
}

Service::Service(Store& store, ServiceOptions options) : store_(store), options_(std::move(options)) {}

void Service::set_work_listener(std::function<void()> listener) {
  std::lock_guard lock(listener_mutex_);
  work_listener_ = std::move(listener);
}

void Service::notify_work() {
  std::function<void()> listener;
  {
    std::lock_guard lock(listener_mutex_);
    listener = work_listener_;
  }
  if (listener) listener();
}

SweepRow Service::require_sweep(std::int64_t id) {
  auto s = store_.sweep(id);
  if (!s) throw NotFound("id", "no sweep " + std::to_string(id));
  return *s;
}

json Service::submit(const json& spec) {
  SweepPlan plan = plan_sweep(spec, options_.limits, options_.base_dir);
  NewSweep sweep;
  sweep.name = plan.name;
  sweep.spec_json = plan.spec.dump();
  sweep.sweep_seed = plan.seed;
  sweep.max_attempts = plan.max_attempts;
  sweep.runs = std::move(plan.runs);
  const CreatedSweep created = store_.create_sweep(sweep, unix_now());
  if (created.runs > created.reused) notify_work();
  return {{"id", created.id},
          {"name", plan.name},
          {"runs", created.runs},
          {"reused", created.reused},
          {"queued", created.runs - created.reused},
          {"distributions", plan.distributions},
          {"epsilon_J", plan.epsilon},
          {"realizations", plan.realizations},
          {"href", "/v1/sweeps/" + std::to_string(created.id)}};
}

json Service::list_sweeps() {
  json out = json::array();
  for (const auto& s : store_.list_sweeps()) out.push_back(sweep_summary(s));
  return {{"sweeps", out}};
}

json Service::sweep_status(std::int64_t id) {
  const SweepRow s = require_sweep(id);
  const double now = unix_now();
  json doc = sweep_summary(s);
  const auto running = store_.runs_of_sweep(id, RunState::Running);

  // ETA: the work left (queued runs plus the unfinished parts of running ones) at the pace
  // seen so far, shared by the workers now busy with this sweep.
  json eta = nullptr;
  if (s.finished_at) {
    eta = 0.0;
  } else {
    std::optional<double> per_run;
    if (s.computed_done > 0 && s.mean_run_wall_seconds > 0) {
      per_run = s.mean_run_wall_seconds;
    } else {
      double sum = 0;
      int n = 0;
      for (const auto& r : running) {
        if (r.started_at && r.progress >= 0.02) {
          sum += (now - *r.started_at) / r.progress;
          ++n;
        }
      }
      if (n > 0) per_run = sum / n;
    }
    // No worker busy with the sweep (all taken by other sweeps, or none at all): no pace to go by.
    if (per_run && s.distinct_running_workers > 0) {
      double remaining = s.counts.queued;
      for (const auto& r : running) remaining += 1.0 - std::clamp(r.progress, 0.0, 1.0);
      eta = *per_run * remaining / s.distinct_running_workers;
    }
  }
  doc["eta_seconds"] = eta;
  doc["elapsed_seconds"] = (s.finished_at ? *s.finished_at : now) - s.created_at;
  json running_json = json::array();
  for (const auto& r : running) running_json.push_back(run_brief(r));
  doc["running"] = running_json;
  json failed_json = json::array();
  for (const auto& r : store_.runs_of_sweep(id, RunState::Failed)) {
    failed_json.push_back({{"id", r.id}, {"error", optional_json(r.last_error)}, {"attempts", r.attempts}});
  }
  doc["failed"] = failed_json;
  doc["spec"] = json::parse(s.spec_json);
  return doc;
}

json Service::sweep_runs(std::int64_t id) {
  require_sweep(id);
  json runs = json::array();
  for (const auto& r : store_.runs_of_sweep(id)) runs.push_back(run_brief(r));
  return {{"sweep_id", id}, {"runs", runs}};
}

GridAxis Service::axis_of(std::int64_t sweep_id) {
  std::map<int, std::string> distributions;
  std::map<int, double> epsilon;
  for (const auto& r : store_.runs_of_sweep(sweep_id)) {
    distributions[r.distribution_index] = r.distribution;
    epsilon[r.epsilon_index] = r.epsilon;
  }
  GridAxis axis;
  for (const auto& [i, name] : distributions) axis.distributions.push_back(name);
  for (const auto& [i, e] : epsilon) axis.epsilon.push_back(e);
  return axis;
}

std::vector<FitRow> Service::fits_of(const SweepRow& sweep, const GridAxis& axis, const std::vector<CellPoint>& points) {
  if (!sweep.finished_at) return fit_distributions(axis, points);
  auto stored = store_.fits(sweep.id);
  if (!stored.empty()) return stored;
  auto fits = fit_distributions(axis, points);
  store_.save_fits(sweep.id, fits, unix_now());
  return fits;
}

json Service::sweep_results(std::int64_t id) {
  const SweepRow s = require_sweep(id);
  const GridAxis axis = axis_of(id);
  const auto points = store_.done_points(id);
  json cells = json::array();
  for (const auto& c : aggregate_cells(axis, points)) {
    cells.push_back({{"distribution", c.distribution},
                     {"epsilon_J", c.epsilon},
                     {"n", c.phi_final.n},
                     {"settled", c.until_settled > 0 ? json(c.settled) : json(nullptr)},
                     {"phi_final", mean_error_json(c.phi_final)},
                     {"z_final", mean_error_json(c.z_final)},
                     {"phi_initial_mean", c.phi_initial.n > 0 ? finite_or_null(c.phi_initial.mean) : json(nullptr)}});
  }
  json fits = json::array();
  const bool final = s.finished_at.has_value();
  for (const auto& f : fits_of(s, axis, points)) fits.push_back(fit_json(f, final));
  return {{"sweep_id", id},
          {"name", s.name},
          {"state", sweep_state(s)},
          // final: no more results will come; complete: and every run is done (a cancelled or
          // partly failed sweep is final with some of its runs).
          {"final", final},
          {"complete", final && s.counts.done == s.counts.total()},
          {"total_runs", s.counts.total()},
          {"done_runs", s.counts.done},
          {"units", {{"epsilon_J", "J"}, {"phi", "1"}, {"z", "1"}, {"B_per_J", "1/J"}}},
          {"fit_model", "phi(eps) = phi_max - A * exp(B * eps), least squares over every done realization"},
          {"cells", cells},
          {"fits", fits}};
}

json Service::run_detail(std::int64_t id) {
  const auto run = store_.run(id);
  if (!run) throw NotFound("id", "no run " + std::to_string(id));
  const std::int64_t result_id = run->reused_from.value_or(run->id);
  std::optional<StoredResult> result;
  if (run->state == RunState::Done) result = store_.result(result_id, false);

  json doc = run_brief(*run);
  doc["sweep_id"] = run->sweep_id;
  doc["max_attempts"] = run->max_attempts;
  doc["lease_owner"] = optional_json(run->lease_owner);
  doc["lease_expires_at"] = optional_json(run->lease_expires_at);
  doc["reused"] = run->reused_from.has_value();
  doc["provenance"] = {{"seed", run->seed},
                       {"param_hash", run->param_hash},
                       {"engine_version", result ? json(result->engine_version) : json(nullptr)},
                       {"host", result ? json(result->host) : optional_json(run->host)},
                       {"worker", result ? json(result->worker) : optional_json(run->worker)},
                       {"result_of_run", result ? json(result_id) : json(nullptr)}};
  doc["timings"] = {{"queued_at", run->queued_at},
                    {"started_at", optional_json(run->started_at)},
                    {"finished_at", optional_json(run->finished_at)},
                    {"wall_seconds", result ? json(result->wall_seconds) : json(nullptr)},
                    {"us_per_particle_step", result ? json(result->us_per_particle_step) : json(nullptr)},
                    {"steps", result ? json(result->steps) : json(nullptr)}};
  if (result) {
    doc["result"] = {{"phi_initial", result->phi_initial},
                     {"phi_initial_box", result->phi_initial_box},
                     {"phi_final", result->phi_final},
                     {"z_final", result->z_final},
                     {"ke_final_translational_J", result->ke_final_translational},
                     {"ke_final_rotational_J", result->ke_final_rotational},
                     {"sim_time_s", result->sim_time},
                     {"settled", result->settled},
                     {"dt_s", result->dt},
                     {"radii", result->radii},
                     {"limits", result->limits}};
  } else {
    doc["result"] = nullptr;
  }
  doc["scene"] = json::parse(run->scene_json);
  return doc;
}

namespace {

std::int64_t done_result_id(Store& store, std::int64_t id) {
  const auto run = store.run(id);
  if (!run) throw NotFound("id", "no run " + std::to_string(id));
  if (run->state != RunState::Done) {
    throw Conflict("id", "run " + std::to_string(id) + " is " + to_string(run->state) + "; it has data once done");
  }
  return run->reused_from.value_or(run->id);
}

}  // namespace

json Service::run_series(std::int64_t id, std::optional<int> max_points) {
  const std::int64_t result_id = done_result_id(store_, id);
  const auto all = store_.series(result_id);
  std::vector<std::size_t> keep;
  if (max_points && *max_points < static_cast<int>(all.size())) {
    // Evenly spaced samples, the first and the last always among them.
    const int m = std::max(*max_points, 1);
    if (m == 1) {
      keep.push_back(all.size() - 1);
    } else {
      for (int i = 0; i < m; ++i) {
        const auto index = static_cast<std::size_t>(std::llround(static_cast<double>(i) * (all.size() - 1) / (m - 1)));
        if (keep.empty() || keep.back() != index) keep.push_back(index);
      }
    }
  } else {
    for (std::size_t i = 0; i < all.size(); ++i) keep.push_back(i);
  }
  json t = json::array(), phi = json::array(), z = json::array(), ket = json::array(), ker = json::array();
  for (const auto i : keep) {
    t.push_back(all[i].time);
    phi.push_back(all[i].packing_fraction);
    z.push_back(all[i].coordination_number);
    ket.push_back(all[i].ke_translational);
    ker.push_back(all[i].ke_rotational);
  }
  return {{"run_id", id},
          {"result_of_run", result_id},
          {"points", keep.size()},
          {"total_points", all.size()},
          {"time_s", t},
          {"phi", phi},
          {"z", z},
          {"ke_translational_J", ket},
          {"ke_rotational_J", ker}};
}

json Service::run_rdf(std::int64_t id) {
  const std::int64_t result_id = done_result_id(store_, id);
  const RdfResult rdf = store_.rdf(result_id);
  // A run computes its RDF only where its scene asks (outputs.rdf): say so rather than
  // answer with empty columns that read as a measured g(r) of nothing.
  if (rdf.r.empty())
    throw NotFound("id", "run " + std::to_string(id) + " has no RDF: its scene's outputs.rdf is false");
  return {{"run_id", id}, {"result_of_run", result_id}, {"r_m", rdf.r}, {"g_paper", rdf.g_paper}, {"g_ideal", rdf.g_ideal}};
}

json Service::cancel(std::int64_t id) {
  const auto cancelled = store_.cancel_sweep(id, unix_now());
  if (!cancelled) throw NotFound("id", "no sweep " + std::to_string(id));
  const SweepRow s = require_sweep(id);
  return {{"id", id}, {"cancelled_runs", *cancelled}, {"state", sweep_state(s)}, {"counts", counts_json(s.counts)}};
}

json Service::queue_summary() { return counts_json(store_.queue_counts()); }

std::optional<ClaimedRun> Service::claim(const std::string& owner, const std::string& host) {
  return store_.claim(owner, host, unix_now(), options_.lease_seconds);
}

HeartbeatOutcome Service::heartbeat(std::int64_t run_id, const std::string& owner, std::optional<double> progress,
                                    std::optional<double> eta_seconds) {
  // A heartbeat renews the lease whatever its figures say: they are mended or dropped, not
  // refused, as a refused heartbeat would cost the worker its run.
  if (progress && !std::isfinite(*progress)) progress.reset();
  if (progress) progress = std::clamp(*progress, 0.0, 1.0);
  if (eta_seconds && !(std::isfinite(*eta_seconds) && *eta_seconds >= 0)) eta_seconds.reset();
  return store_.heartbeat(run_id, owner, unix_now(), options_.lease_seconds, progress, eta_seconds);
}

CompleteOutcome Service::complete(std::int64_t run_id, const std::string& owner, const StoredResult& result) {
  check_result_figures(result);
  const CompleteOutcome outcome = store_.complete(run_id, owner, unix_now(), result);
  if (outcome == CompleteOutcome::Stored) {
    // The last result of a sweep fixes its fits; compute them now rather than on first read.
    if (const auto run = store_.run(run_id)) {
      if (const auto sweep = store_.sweep(run->sweep_id); sweep && sweep->finished_at) {
        fits_of(*sweep, axis_of(sweep->id), store_.done_points(sweep->id));
      }
    }
  }
  return outcome;
}

FailOutcome Service::fail(std::int64_t run_id, const std::string& owner, const std::string& error, bool retryable) {
  const FailOutcome outcome = store_.fail(run_id, owner, unix_now(), error, retryable);
  if (outcome == FailOutcome::Requeued) notify_work();
  return outcome;
}

bool Service::release(std::int64_t run_id, const std::string& owner) {
  const bool released = store_.release(run_id, owner, unix_now());
  if (released) notify_work();
  return released;
}

ReapReport Service::reap() {
  const ReapReport report = store_.reap_expired(unix_now());
  if (report.requeued > 0) notify_work();
  return report;
}

int Service::expire_leases_with_prefix(const std::string& prefix) {
  const int n = store_.expire_leases_with_prefix(prefix, unix_now());
  if (n > 0) notify_work();
  return n;
}

}  // namespace granpack::service
