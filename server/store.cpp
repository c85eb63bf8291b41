#include "store.hpp"

#include <stdexcept>
#include <utility>

#include "migrations.hpp"
#include "sqlite_db.hpp"

namespace granpack::service {

const char* to_string(RunState s) {
  switch (s) {
    case RunState::Queued: return "queued";
    case RunState::Running: return "running";
    case RunState::Done: return "done";
    case RunState::Failed: return "failed";
    case RunState::Cancelled: return "cancelled";
  }
  return "unknown";
}

RunState run_state_from_string(const std::string& s) {
  if (s == "queued") return RunState::Queued;
  if (s == "running") return RunState::Running;
  if (s == "done") return RunState::Done;
  if (s == "failed") return RunState::Failed;
  if (s == "cancelled") return RunState::Cancelled;
  throw std::runtime_error("unknown run state in the store: " + s);
}

namespace {

std::int64_t to_db(std::uint64_t v) { return static_cast<std::int64_t>(v); }
std::uint64_t from_db(std::int64_t v) { return static_cast<std::uint64_t>(v); }

// Closes a sweep once nothing of it is queued or running.
void mark_finished_sweeps(Database& db, double now) {
  db.prepare(
        "UPDATE sweeps SET finished_at = ?1 WHERE finished_at IS NULL AND NOT EXISTS "
        "(SELECT 1 FROM runs WHERE runs.sweep_id = sweeps.id AND runs.state IN ('queued', 'running'))")
      .bind(1, now)
      .run();
}

ReapReport reap(Database& db, double now) {
  ReapReport report;
  auto update = db.prepare(
      "UPDATE runs SET "
      "  state = CASE WHEN attempts >= max_attempts THEN 'failed' ELSE 'queued' END, "
      "  last_error = 'lease of ' || COALESCE(lease_owner, '?') || ' expired during attempt ' || attempts "
      "               || ' of ' || max_attempts || ' (the worker stopped renewing it)', "
      "  finished_at = CASE WHEN attempts >= max_attempts THEN ?1 ELSE NULL END, "
      "  lease_owner = NULL, lease_expires_at = NULL, progress = 0, eta_seconds = NULL "
      "WHERE state = 'running' AND lease_expires_at < ?1 "
      "RETURNING state");
  update.bind(1, now);
  while (update.step()) {
    if (update.column_text(0) == "failed") {
      ++report.failed;
    } else {
      ++report.requeued;
    }
  }
  if (report.failed > 0) mark_finished_sweeps(db, now);
  return report;
}

constexpr const char* kSweepSelect =
    "SELECT s.id, s.name, s.spec_json, s.sweep_seed, s.cancelled, s.created_at, s.finished_at, "
    "  TOTAL(r.state = 'queued'), TOTAL(r.state = 'running'), TOTAL(r.state = 'done'), "
    "  TOTAL(r.state = 'failed'), TOTAL(r.state = 'cancelled'), TOTAL(r.reused_from IS NOT NULL), "
    "  TOTAL(CASE WHEN r.state = 'running' THEN r.progress END), "
    "  AVG(CASE WHEN r.state = 'done' AND r.reused_from IS NULL THEN r.finished_at - r.started_at END), "
    "  TOTAL(r.state = 'done' AND r.reused_from IS NULL), "
    "  MAX(CASE WHEN r.state = 'running' THEN r.eta_seconds END), "
    "  COUNT(DISTINCT CASE WHEN r.state = 'running' THEN r.lease_owner END) "
    "FROM sweeps s LEFT JOIN runs r ON r.sweep_id = s.id ";

SweepRow read_sweep(const Statement& q) {
  SweepRow s;
  s.id = q.column_int(0);
  s.name = q.column_text(1);
  s.spec_json = q.column_text(2);
  s.sweep_seed = from_db(q.column_int(3));
  s.cancelled = q.column_int(4) != 0;
  s.created_at = q.column_double(5);
  s.finished_at = q.column_optional_double(6);
  s.counts.queued = static_cast<int>(q.column_double(7));
  s.counts.running = static_cast<int>(q.column_double(8));
  s.counts.done = static_cast<int>(q.column_double(9));
  s.counts.failed = static_cast<int>(q.column_double(10));
  s.counts.cancelled = static_cast<int>(q.column_double(11));
  s.reused = static_cast<int>(q.column_double(12));
  s.running_progress = q.column_double(13);
  s.mean_run_wall_seconds = q.column_optional_double(14).value_or(0.0);
  s.computed_done = static_cast<int>(q.column_double(15));
  s.max_running_eta = q.column_optional_double(16);
  s.distinct_running_workers = static_cast<int>(q.column_int(17));
  return s;
}

constexpr const char* kRunSelect =
    "SELECT id, sweep_id, distribution, distribution_index, epsilon, epsilon_index, realization, seed, "
    "  scene_json, param_hash, state, attempts, max_attempts, lease_owner, lease_expires_at, progress, "
    "  eta_seconds, last_error, reused_from, worker, host, queued_at, started_at, finished_at FROM runs ";

RunRow read_run(const Statement& q) {
  RunRow r;
  r.id = q.column_int(0);
  r.sweep_id = q.column_int(1);
  r.distribution = q.column_text(2);
  r.distribution_index = static_cast<int>(q.column_int(3));
  r.epsilon = q.column_double(4);
  r.epsilon_index = static_cast<int>(q.column_int(5));
  r.realization = static_cast<int>(q.column_int(6));
  r.seed = from_db(q.column_int(7));
  r.scene_json = q.column_text(8);
  r.param_hash = q.column_text(9);
  r.state = run_state_from_string(q.column_text(10));
  r.attempts = static_cast<int>(q.column_int(11));
  r.max_attempts = static_cast<int>(q.column_int(12));
  r.lease_owner = q.column_optional_text(13);
  r.lease_expires_at = q.column_optional_double(14);
  r.progress = q.column_double(15);
  r.eta_seconds = q.column_optional_double(16);
  r.last_error = q.column_optional_text(17);
  r.reused_from = q.column_optional_int(18);
  r.worker = q.column_optional_text(19);
  r.host = q.column_optional_text(20);
  r.queued_at = q.column_double(21);
  r.started_at = q.column_optional_double(22);
  r.finished_at = q.column_optional_double(23);
  return r;
}

std::optional<RunState> state_of(Database& db, std::int64_t run_id) {
  auto q = db.prepare("SELECT state FROM runs WHERE id = ?1");
  q.bind(1, run_id);
  if (!q.step()) return std::nullopt;
  return run_state_from_string(q.column_text(0));
}

}  // namespace

// Hands a pooled connection back however the call using it ends.
class Store::Connection {
 public:
  Connection(Store& store) : store_(store), db_(store.acquire()) {}
  ~Connection() { store_.give_back(std::move(db_)); }
  Database& operator*() { return *db_; }

 private:
  Store& store_;
  std::unique_ptr<Database> db_;
};

template <class F>
auto Store::with_db(F&& f) {
  Connection connection(*this);
  return f(*connection);
}

Store::Store(std::string path) : path_(std::move(path)) {
  auto db = std::make_unique<Database>(path_);
  apply_migrations(*db);
  give_back(std::move(db));
}

Store::~Store() = default;

std::unique_ptr<Database> Store::acquire() {
  {
    std::lock_guard lock(pool_mutex_);
    if (!pool_.empty()) {
      auto db = std::move(pool_.back());
      pool_.pop_back();
      return db;
    }
  }
  return std::make_unique<Database>(path_);
}

void Store::give_back(std::unique_ptr<Database> db) {
  if (!db) return;
  std::lock_guard lock(pool_mutex_);
  pool_.push_back(std::move(db));
}

int Store::schema_version() {
  return with_db([](Database& db) {
    auto q = db.prepare("PRAGMA user_version");
    return q.step() ? static_cast<int>(q.column_int(0)) : 0;
  });
}

CreatedSweep Store::create_sweep(const NewSweep& sweep, double now) {
  return with_db([&](Database& db) {
    WriteTransaction transaction(db);
    db.prepare("INSERT INTO sweeps (name, spec_json, sweep_seed, created_at) VALUES (?1, ?2, ?3, ?4)")
        .bind(1, sweep.name)
        .bind(2, sweep.spec_json)
        .bind(3, to_db(sweep.sweep_seed))
        .bind(4, now)
        .run();
    CreatedSweep created;
    created.id = db.last_insert_id();
    auto find_done = db.prepare(
        "SELECT COALESCE(reused_from, id) FROM runs WHERE param_hash = ?1 AND state = 'done' ORDER BY id LIMIT 1");
    auto insert = db.prepare(
        "INSERT INTO runs (sweep_id, distribution, distribution_index, epsilon, epsilon_index, realization, seed, "
        "  scene_json, param_hash, state, max_attempts, reused_from, progress, queued_at, finished_at) "
        "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15)");
    for (const auto& run : sweep.runs) {
      find_done.reset();
      find_done.bind(1, run.param_hash);
      std::optional<std::int64_t> twin;
      if (find_done.step()) twin = find_done.column_int(0);
      find_done.reset();
      insert.reset();
      insert.bind(1, created.id)
          .bind(2, run.distribution)
          .bind(3, run.distribution_index)
          .bind(4, run.epsilon)
          .bind(5, run.epsilon_index)
          .bind(6, run.realization)
          .bind(7, to_db(run.seed))
          .bind(8, run.scene_json)
          .bind(9, run.param_hash)
          .bind(10, twin ? "done" : "queued")
          .bind(11, sweep.max_attempts)
          .bind(12, twin)
          .bind(13, twin ? 1.0 : 0.0)
          .bind(14, now);
      if (twin) {
        insert.bind(15, now);
      } else {
        insert.bind_null(15);
      }
      insert.run();
      ++created.runs;
      if (twin) ++created.reused;
    }
    mark_finished_sweeps(db, now);
    transaction.commit();
    return created;
  });
}

std::vector<SweepRow> Store::list_sweeps() {
  return with_db([](Database& db) {
    std::vector<SweepRow> out;
    auto q = db.prepare(std::string(kSweepSelect) + "GROUP BY s.id ORDER BY s.id");
    while (q.step()) out.push_back(read_sweep(q));
    return out;
  });
}

std::optional<SweepRow> Store::sweep(std::int64_t id) {
  return with_db([&](Database& db) -> std::optional<SweepRow> {
    auto q = db.prepare(std::string(kSweepSelect) + "WHERE s.id = ?1 GROUP BY s.id");
    q.bind(1, id);
    if (!q.step()) return std::nullopt;
    return read_sweep(q);
  });
}

std::vector<RunRow> Store::runs_of_sweep(std::int64_t sweep_id, std::optional<RunState> only, bool with_scene) {
  return with_db([&](Database& db) {
    std::vector<RunRow> out;
    std::string sql = kRunSelect;
    if (!with_scene) sql.replace(sql.find("scene_json"), 10, "''");
    sql += only ? "WHERE sweep_id = ?1 AND state = ?2 ORDER BY id" : "WHERE sweep_id = ?1 ORDER BY id";
    auto q = db.prepare(sql);
    q.bind(1, sweep_id);
    if (only) q.bind(2, to_string(*only));
    while (q.step()) out.push_back(read_run(q));
    return out;
  });
}

StateCounts Store::queue_counts() {
  return with_db([](Database& db) {
    StateCounts c;
    auto q = db.prepare("SELECT state, COUNT(*) FROM runs GROUP BY state");
    while (q.step()) {
      const int n = static_cast<int>(q.column_int(1));
      switch (run_state_from_string(q.column_text(0))) {
        case RunState::Queued: c.queued = n; break;
        case RunState::Running: c.running = n; break;
        case RunState::Done: c.done = n; break;
        case RunState::Failed: c.failed = n; break;
        case RunState::Cancelled: c.cancelled = n; break;
      }
    }
    return c;
  });
}

std::optional<RunRow> Store::run(std::int64_t id) {
  return with_db([&](Database& db) -> std::optional<RunRow> {
    auto q = db.prepare(std::string(kRunSelect) + "WHERE id = ?1");
    q.bind(1, id);
    if (!q.step()) return std::nullopt;
    return read_run(q);
  });
}

std::optional<ClaimedRun> Store::claim(const std::string& owner, const std::string& host, double now,
                                       double lease_seconds) {
  return with_db([&](Database& db) -> std::optional<ClaimedRun> {
    // Idle workers ask every second or so: with nothing queued and no lease to reap, the
    // answer needs no write lock (which each such ask took from the API's writes).
    {
      auto work = db.prepare(
          "SELECT EXISTS (SELECT 1 FROM runs WHERE state = 'queued') "
          "    OR EXISTS (SELECT 1 FROM runs WHERE state = 'running' AND lease_expires_at < ?1)");
      work.bind(1, now);
      if (work.step() && work.column_int(0) == 0) return std::nullopt;
    }
    WriteTransaction transaction(db);
    reap(db, now);
    std::optional<ClaimedRun> claimed;
    {
      auto update = db.prepare(
          "UPDATE runs SET state = 'running', attempts = attempts + 1, lease_owner = ?1, lease_expires_at = ?2, "
          "  worker = ?1, host = ?3, started_at = ?4, progress = 0, eta_seconds = NULL "
          "WHERE id = (SELECT id FROM runs WHERE state = 'queued' ORDER BY id LIMIT 1) "
          "RETURNING id, sweep_id, scene_json, seed, attempts, lease_expires_at");
      update.bind(1, owner).bind(2, now + lease_seconds).bind(3, host).bind(4, now);
      if (update.step()) {
        ClaimedRun c;
        c.run_id = update.column_int(0);
        c.sweep_id = update.column_int(1);
        c.scene_json = update.column_text(2);
        c.seed = from_db(update.column_int(3));
        c.attempt = static_cast<int>(update.column_int(4));
        c.lease_expires_at = update.column_double(5);
        claimed = std::move(c);
        update.run();
      }
    }
    transaction.commit();
    return claimed;
  });
}

ReapReport Store::reap_expired(double now) {
  return with_db([&](Database& db) {
    WriteTransaction transaction(db);
    const ReapReport report = reap(db, now);
    transaction.commit();
    return report;
  });
}

int Store::expire_leases_with_prefix(const std::string& prefix, double now) {
  return with_db([&](Database& db) {
    WriteTransaction transaction(db);
    // substr() rather than LIKE: an owner name may contain % or _.
    auto update = db.prepare(
        "UPDATE runs SET lease_expires_at = ?2 "
        "WHERE state = 'running' AND substr(lease_owner, 1, length(?1)) = ?1");
    update.bind(1, prefix).bind(2, now - 1.0).run();
    const int changed = db.changes();
    reap(db, now);
    transaction.commit();
    return changed;
  });
}

HeartbeatOutcome Store::heartbeat(std::int64_t run_id, const std::string& owner, double now, double lease_seconds,
                                  std::optional<double> progress, std::optional<double> eta_seconds) {
  return with_db([&](Database& db) {
    WriteTransaction transaction(db);
    db.prepare(
          "UPDATE runs SET lease_expires_at = ?3, progress = COALESCE(?4, progress), eta_seconds = ?5 "
          "WHERE id = ?1 AND state = 'running' AND lease_owner = ?2")
        .bind(1, run_id)
        .bind(2, owner)
        .bind(3, now + lease_seconds)
        .bind(4, progress)
        .bind(5, eta_seconds)
        .run();
    HeartbeatOutcome outcome = HeartbeatOutcome::Continue;
    if (db.changes() == 0) outcome = state_of(db, run_id) ? HeartbeatOutcome::Stop : HeartbeatOutcome::NotFound;
    transaction.commit();
    return outcome;
  });
}

CompleteOutcome Store::complete(std::int64_t run_id, const std::string& owner, double now,
                                const StoredResult& result) {
  return with_db([&](Database& db) {
    WriteTransaction transaction(db);
    const auto state = state_of(db, run_id);
    if (!state) return CompleteOutcome::NotFound;
    if (*state == RunState::Done) return CompleteOutcome::AlreadyDone;
    if (*state == RunState::Cancelled) return CompleteOutcome::Discarded;

    db.prepare(
          "INSERT INTO results (run_id, engine_version, host, worker, phi_initial, phi_initial_box, phi_final, "
          "  z_final, ke_final_translational, ke_final_rotational, sim_time, settled, steps, dt, wall_seconds, "
          "  us_per_particle_step, radii_json, limits_json, stored_at) "
          "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19)")
        .bind(1, run_id)
        .bind(2, result.engine_version)
        .bind(3, result.host)
        .bind(4, result.worker.empty() ? owner : result.worker)
        .bind(5, result.phi_initial)
        .bind(6, result.phi_initial_box)
        .bind(7, result.phi_final)
        .bind(8, result.z_final)
        .bind(9, result.ke_final_translational)
        .bind(10, result.ke_final_rotational)
        .bind(11, result.sim_time)
        .bind(12, result.settled ? 1 : 0)
        .bind(13, result.steps)
        .bind(14, result.dt)
        .bind(15, result.wall_seconds)
        .bind(16, result.us_per_particle_step)
        .bind(17, result.radii.dump())
        .bind(18, result.limits.dump())
        .bind(19, now)
        .run();
    {
      auto insert = db.prepare(
          "INSERT INTO series (run_id, idx, time, packing_fraction, coordination_number, ke_translational, "
          "ke_rotational) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)");
      for (std::size_t i = 0; i < result.series.size(); ++i) {
        const auto& s = result.series[i];
        insert.reset();
        insert.bind(1, run_id)
            .bind(2, static_cast<std::int64_t>(i))
            .bind(3, s.time)
            .bind(4, s.packing_fraction)
            .bind(5, s.coordination_number)
            .bind(6, s.ke_translational)
            .bind(7, s.ke_rotational)
            .run();
      }
    }
    {
      const auto& rdf = result.rdf;
      if (rdf.g_paper.size() != rdf.r.size() || rdf.g_ideal.size() != rdf.r.size()) {
        throw std::invalid_argument("RDF columns differ in length");
      }
      auto insert = db.prepare("INSERT INTO rdf (run_id, idx, r, g_paper, g_ideal) VALUES (?1, ?2, ?3, ?4, ?5)");
      for (std::size_t i = 0; i < rdf.r.size(); ++i) {
        insert.reset();
        insert.bind(1, run_id)
            .bind(2, static_cast<std::int64_t>(i))
            .bind(3, rdf.r[i])
            .bind(4, rdf.g_paper[i])
            .bind(5, rdf.g_ideal[i])
            .run();
      }
    }
    db.prepare(
          "UPDATE runs SET state = 'done', progress = 1, eta_seconds = 0, lease_owner = NULL, "
          "  lease_expires_at = NULL, last_error = NULL, finished_at = ?2, worker = ?3, host = ?4 WHERE id = ?1")
        .bind(1, run_id)
        .bind(2, now)
        .bind(3, result.worker.empty() ? owner : result.worker)
        .bind(4, result.host)
        .run();
    // A late result (a run that had already failed) changes a finished sweep's figures.
    db.prepare("DELETE FROM fits WHERE sweep_id = (SELECT sweep_id FROM runs WHERE id = ?1)").bind(1, run_id).run();
    db.prepare(
          "UPDATE runs SET state = 'done', reused_from = ?1, progress = 1, finished_at = ?2 "
          "WHERE state = 'queued' AND id != ?1 AND param_hash = (SELECT param_hash FROM runs WHERE id = ?1)")
        .bind(1, run_id)
        .bind(2, now)
        .run();
    mark_finished_sweeps(db, now);
    transaction.commit();
    return CompleteOutcome::Stored;
  });
}

FailOutcome Store::fail(std::int64_t run_id, const std::string& owner, double now, const std::string& error,
                        bool retryable) {
  return with_db([&](Database& db) {
    WriteTransaction transaction(db);
    std::optional<std::string> new_state;
    {
      auto update = db.prepare(
          "UPDATE runs SET "
          "  state = CASE WHEN ?4 AND attempts < max_attempts THEN 'queued' ELSE 'failed' END, "
          "  finished_at = CASE WHEN ?4 AND attempts < max_attempts THEN NULL ELSE ?5 END, "
          "  last_error = ?3, lease_owner = NULL, lease_expires_at = NULL, progress = 0, eta_seconds = NULL "
          "WHERE id = ?1 AND state = 'running' AND lease_owner = ?2 RETURNING state");
      update.bind(1, run_id).bind(2, owner).bind(3, error).bind(4, retryable ? 1 : 0).bind(5, now);
      if (update.step()) {
        new_state = update.column_text(0);
        update.run();
      }
    }
    FailOutcome outcome;
    if (new_state) {
      outcome = *new_state == "failed" ? FailOutcome::Failed : FailOutcome::Requeued;
      mark_finished_sweeps(db, now);
    } else {
      outcome = state_of(db, run_id) ? FailOutcome::Ignored : FailOutcome::NotFound;
    }
    transaction.commit();
    return outcome;
  });
}

bool Store::release(std::int64_t run_id, const std::string& owner, double /*now*/) {
  return with_db([&](Database& db) {
    WriteTransaction transaction(db);
    db.prepare(
          "UPDATE runs SET state = 'queued', attempts = MAX(attempts - 1, 0), lease_owner = NULL, "
          "  lease_expires_at = NULL, progress = 0, eta_seconds = NULL "
          "WHERE id = ?1 AND state = 'running' AND lease_owner = ?2")
        .bind(1, run_id)
        .bind(2, owner)
        .run();
    const bool released = db.changes() == 1;
    transaction.commit();
    return released;
  });
}

std::optional<int> Store::cancel_sweep(std::int64_t sweep_id, double now) {
  return with_db([&](Database& db) -> std::optional<int> {
    WriteTransaction transaction(db);
    if (!db.prepare("SELECT 1 FROM sweeps WHERE id = ?1").bind(1, sweep_id).step()) return std::nullopt;
    // A finished sweep keeps its state: nothing of it is left to stop.
    db.prepare(
          "UPDATE sweeps SET cancelled = 1 WHERE id = ?1 AND EXISTS "
          "(SELECT 1 FROM runs WHERE sweep_id = ?1 AND state IN ('queued', 'running'))")
        .bind(1, sweep_id)
        .run();
    db.prepare(
          "UPDATE runs SET state = 'cancelled', finished_at = ?2, lease_owner = NULL, lease_expires_at = NULL, "
          "  eta_seconds = NULL WHERE sweep_id = ?1 AND state IN ('queued', 'running')")
        .bind(1, sweep_id)
        .bind(2, now)
        .run();
    const int cancelled = db.changes();
    mark_finished_sweeps(db, now);
    transaction.commit();
    return cancelled;
  });
}

std::optional<StoredResult> Store::result(std::int64_t result_run_id, bool with_series_and_rdf) {
  auto out = with_db([&](Database& db) -> std::optional<StoredResult> {
    auto q = db.prepare(
        "SELECT engine_version, host, worker, phi_initial, phi_initial_box, phi_final, z_final, "
        "  ke_final_translational, ke_final_rotational, sim_time, settled, steps, dt, wall_seconds, "
        "  us_per_particle_step, radii_json, limits_json FROM results WHERE run_id = ?1");
    q.bind(1, result_run_id);
    if (!q.step()) return std::nullopt;
    StoredResult r;
    r.engine_version = q.column_text(0);
    r.host = q.column_text(1);
    r.worker = q.column_text(2);
    r.phi_initial = q.column_double(3);
    r.phi_initial_box = q.column_double(4);
    r.phi_final = q.column_double(5);
    r.z_final = q.column_double(6);
    r.ke_final_translational = q.column_double(7);
    r.ke_final_rotational = q.column_double(8);
    r.sim_time = q.column_double(9);
    r.settled = q.column_int(10) != 0;
    r.steps = q.column_int(11);
    r.dt = q.column_double(12);
    r.wall_seconds = q.column_double(13);
    r.us_per_particle_step = q.column_double(14);
    r.radii = nlohmann::json::parse(q.column_text(15));
    r.limits = nlohmann::json::parse(q.column_text(16));
    return r;
  });
  if (out && with_series_and_rdf) {
    out->series = series(result_run_id);
    out->rdf = rdf(result_run_id);
  }
  return out;
}

std::vector<SeriesSample> Store::series(std::int64_t result_run_id) {
  return with_db([&](Database& db) {
    std::vector<SeriesSample> out;
    auto q = db.prepare(
        "SELECT time, packing_fraction, coordination_number, ke_translational, ke_rotational "
        "FROM series WHERE run_id = ?1 ORDER BY idx");
    q.bind(1, result_run_id);
    while (q.step()) {
      out.push_back(SeriesSample{q.column_double(0), q.column_double(1), q.column_double(2), q.column_double(3),
                                 q.column_double(4)});
    }
    return out;
  });
}

RdfResult Store::rdf(std::int64_t result_run_id) {
  return with_db([&](Database& db) {
    RdfResult out;
    auto q = db.prepare("SELECT r, g_paper, g_ideal FROM rdf WHERE run_id = ?1 ORDER BY idx");
    q.bind(1, result_run_id);
    while (q.step()) {
      out.r.push_back(q.column_double(0));
      out.g_paper.push_back(q.column_double(1));
      out.g_ideal.push_back(q.column_double(2));
    }
    return out;
  });
}

std::vector<CellPoint> Store::done_points(std::int64_t sweep_id) {
  return with_db([&](Database& db) {
    std::vector<CellPoint> out;
    auto q = db.prepare(
        "SELECT r.id, r.distribution, r.distribution_index, r.epsilon, r.epsilon_index, r.realization, "
        "  res.phi_initial, res.phi_final, res.z_final, res.settled, "
        "  json_extract(r.scene_json, '$.run.until_settled') IS NOT NULL "
        "FROM runs r JOIN results res ON res.run_id = COALESCE(r.reused_from, r.id) "
        // φ = 0 is an empty inner box (a result of a worker that handed such runs in): no
        // measurement to count.
        "WHERE r.sweep_id = ?1 AND r.state = 'done' AND res.phi_final > 0 "
        "ORDER BY r.distribution_index, r.epsilon_index, r.realization");
    q.bind(1, sweep_id);
    while (q.step()) {
      CellPoint p;
      p.run_id = q.column_int(0);
      p.distribution = q.column_text(1);
      p.distribution_index = static_cast<int>(q.column_int(2));
      p.epsilon = q.column_double(3);
      p.epsilon_index = static_cast<int>(q.column_int(4));
      p.realization = static_cast<int>(q.column_int(5));
      p.phi_initial = q.column_double(6);
      p.phi_final = q.column_double(7);
      p.z_final = q.column_double(8);
      p.settled = q.column_int(9) != 0;
      p.until_settled = q.column_int(10) != 0;
      out.push_back(p);
    }
    return out;
  });
}

void Store::save_fits(std::int64_t sweep_id, const std::vector<FitRow>& fits, double now) {
  with_db([&](Database& db) {
    WriteTransaction transaction(db);
    db.prepare("DELETE FROM fits WHERE sweep_id = ?1").bind(1, sweep_id).run();
    auto insert = db.prepare(
        "INSERT INTO fits (sweep_id, distribution, distribution_index, ok, message, points, distinct_epsilon, "
        "  weighted, phi_max, phi_max_err, a, a_err, b, b_err, r_squared, chi2_per_dof, computed_at) "
        "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17)");
    for (const auto& f : fits) {
      insert.reset();
      insert.bind(1, sweep_id)
          .bind(2, f.distribution)
          .bind(3, f.distribution_index)
          .bind(4, f.ok ? 1 : 0)
          .bind(5, f.message)
          .bind(6, f.points)
          .bind(7, f.distinct_epsilon)
          .bind(8, f.weighted ? 1 : 0)
          .bind(9, f.phi_max)
          .bind(10, f.phi_max_err)
          .bind(11, f.a)
          .bind(12, f.a_err)
          .bind(13, f.b)
          .bind(14, f.b_err)
          .bind(15, f.r_squared)
          .bind(16, f.chi2_per_dof)
          .bind(17, now)
          .run();
    }
    transaction.commit();
    return 0;
  });
}

std::vector<FitRow> Store::fits(std::int64_t sweep_id) {
  return with_db([&](Database& db) {
    std::vector<FitRow> out;
    auto q = db.prepare(
        "SELECT distribution, distribution_index, ok, message, points, distinct_epsilon, weighted, phi_max, "
        "  phi_max_err, a, a_err, b, b_err, r_squared, chi2_per_dof FROM fits WHERE sweep_id = ?1 "
        "ORDER BY distribution_index");
    q.bind(1, sweep_id);
    while (q.step()) {
      FitRow f;
      f.distribution = q.column_text(0);
      f.distribution_index = static_cast<int>(q.column_int(1));
      f.ok = q.column_int(2) != 0;
      f.message = q.column_text(3);
      f.points = static_cast<int>(q.column_int(4));
      f.distinct_epsilon = static_cast<int>(q.column_int(5));
      f.weighted = q.column_int(6) != 0;
      f.phi_max = q.column_double(7);
      f.phi_max_err = q.column_double(8);
      f.a = q.column_double(9);
      f.a_err = q.column_double(10);
      f.b = q.column_double(11);
      f.b_err = q.column_double(12);
      f.r_squared = q.column_double(13);
      f.chi2_per_dof = q.column_double(14);
      out.push_back(f);
    }
    return out;
  });
}

}  // namespace granpack::service
