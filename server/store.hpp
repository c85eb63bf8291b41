#pragma once
// The store: every SQL statement of the service lives here. Nothing else opens the database.
// Each public call is one transaction; connections come from a small pool so HTTP readers
// and queue writers do not wait on one another more than SQLite's single writer requires.
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>
#include <nlohmann/json.hpp>

#include "granpack/observables.hpp"
#include "granpack/simulation.hpp"

namespace granpack::service {

class Database;

enum class RunState { Queued, Running, Done, Failed, Cancelled };
const char* to_string(RunState s);
RunState run_state_from_string(const std::string& s);

struct NewRun {
  std::string distribution;
  int distribution_index = 0;
  double epsilon = 0;  // [J]
  int epsilon_index = 0;
  int realization = 0;
  std::uint64_t seed = 0;
  std::string scene_json;  // canonical
  std::string param_hash;
};

struct NewSweep {
  std::string name;
  std::string spec_json;
  std::uint64_t sweep_seed = 0;
  int max_attempts = 3;
  std::vector<NewRun> runs;
};

struct CreatedSweep {
  std::int64_t id = 0;
  int runs = 0;
  int reused = 0;
};

struct StateCounts {
  int queued = 0, running = 0, done = 0, failed = 0, cancelled = 0;
  int total() const { return queued + running + done + failed + cancelled; }
};

struct SweepRow {
  std::int64_t id = 0;
  std::string name;
  std::string spec_json;
  std::uint64_t sweep_seed = 0;
  bool cancelled = false;
  double created_at = 0;
  std::optional<double> finished_at;
  StateCounts counts;
  int reused = 0;
  double running_progress = 0;       // Σ progress of running runs
  double mean_run_wall_seconds = 0;  // over computed, done runs of this sweep (0: none yet)
  int computed_done = 0;             // done runs that ran here (not reused)
  std::optional<double> max_running_eta;  // largest engine ETA among running runs [s]
  int distinct_running_workers = 0;
};

struct RunRow {
  std::int64_t id = 0;
  std::int64_t sweep_id = 0;
  std::string distribution;
  int distribution_index = 0;
  double epsilon = 0;
  int epsilon_index = 0;
  int realization = 0;
  std::uint64_t seed = 0;
  std::string scene_json;
  std::string param_hash;
  RunState state = RunState::Queued;
  int attempts = 0;
  int max_attempts = 0;
  std::optional<std::string> lease_owner;
  std::optional<double> lease_expires_at;
  double progress = 0;
  std::optional<double> eta_seconds;
  std::optional<std::string> last_error;
  std::optional<std::int64_t> reused_from;
  std::optional<std::string> worker, host;
  double queued_at = 0;
  std::optional<double> started_at, finished_at;
};

// What a worker hands in for one run: the figures the service keeps.
struct StoredResult {
  std::string engine_version;
  std::string host;
  std::string worker;
  double phi_initial = 0, phi_initial_box = 0, phi_final = 0, z_final = 0;
  double ke_final_translational = 0, ke_final_rotational = 0;
  double sim_time = 0;
  bool settled = false;
  std::int64_t steps = 0;
  double dt = 0, wall_seconds = 0, us_per_particle_step = 0;
  nlohmann::json radii = nlohmann::json::object();   // [m]
  nlohmann::json limits = nlohmann::json::object();  // [s], [m/s]
  std::vector<SeriesSample> series;
  RdfResult rdf;
};

struct ClaimedRun {
  std::int64_t run_id = 0;
  std::int64_t sweep_id = 0;
  std::string scene_json;
  std::uint64_t seed = 0;
  int attempt = 0;
  double lease_expires_at = 0;
};

enum class HeartbeatOutcome { Continue, Stop, NotFound };
enum class CompleteOutcome { Stored, AlreadyDone, Discarded, NotFound };
enum class FailOutcome { Requeued, Failed, Ignored, NotFound };

struct CellPoint {  // one done run, for aggregation
  std::int64_t run_id = 0;
  std::string distribution;
  int distribution_index = 0;
  double epsilon = 0;
  int epsilon_index = 0;
  int realization = 0;
  double phi_initial = 0, phi_final = 0, z_final = 0;
  bool until_settled = false;  // its scene runs until settled (else its length is fixed: no criterion)
  bool settled = false;        // met its settle criterion; false: its figures are those at its end
};

struct FitRow {
  std::string distribution;
  int distribution_index = 0;
  bool ok = false;
  std::string message;
  int points = 0, distinct_epsilon = 0;
  bool weighted = false;
  double phi_max = 0, phi_max_err = 0, a = 0, a_err = 0, b = 0, b_err = 0;
  double r_squared = 0, chi2_per_dof = 0;
};

struct ReapReport {
  int requeued = 0;
  int failed = 0;
};

class Store {
 public:
  // Opens (creating when missing) the database and applies pending migrations.
  explicit Store(std::string path);
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  const std::string& path() const { return path_; }
  int schema_version();

  // Inserts the sweep and all its runs. A run whose parameter hash matches a done run is
  // stored as done at once, pointing at that run.
  CreatedSweep create_sweep(const NewSweep& sweep, double now);
  std::vector<SweepRow> list_sweeps();
  std::optional<SweepRow> sweep(std::int64_t id);
  // Runs of a sweep, optionally only those in one state; scene_json is left empty unless asked.
  std::vector<RunRow> runs_of_sweep(std::int64_t sweep_id, std::optional<RunState> only = std::nullopt,
                                    bool with_scene = false);
  StateCounts queue_counts();  // all sweeps
  std::optional<RunRow> run(std::int64_t id);

  // Leases the oldest queued run to `owner` (after putting expired leases back), by one
  // UPDATE ... RETURNING.
  std::optional<ClaimedRun> claim(const std::string& owner, const std::string& host, double now,
                                  double lease_seconds);
  // Expired leases: back to the queue while attempts remain, else failed with the last error.
  ReapReport reap_expired(double now);
  // Leases held by owners whose names start with `prefix` expire now (a restarted server's
  // former local workers are certainly gone).
  int expire_leases_with_prefix(const std::string& prefix, double now);

  HeartbeatOutcome heartbeat(std::int64_t run_id, const std::string& owner, double now, double lease_seconds,
                             std::optional<double> progress, std::optional<double> eta_seconds);
  // Stores the result with its series and RDF in one transaction, marks the run done and any
  // queued run with the same parameters as reused.
  CompleteOutcome complete(std::int64_t run_id, const std::string& owner, double now, const StoredResult& result);
  FailOutcome fail(std::int64_t run_id, const std::string& owner, double now, const std::string& error,
                   bool retryable);
  // Gives a lease back without charging the attempt (the worker is shutting down).
  bool release(std::int64_t run_id, const std::string& owner, double now);

  // Marks the sweep cancelled and its queued and running runs cancelled. nullopt: no sweep.
  std::optional<int> cancel_sweep(std::int64_t sweep_id, double now);

  // The run whose result row a run uses (itself, or the run it reused).
  std::optional<StoredResult> result(std::int64_t result_run_id, bool with_series_and_rdf);
  std::vector<SeriesSample> series(std::int64_t result_run_id);
  RdfResult rdf(std::int64_t result_run_id);
  std::vector<CellPoint> done_points(std::int64_t sweep_id);

  void save_fits(std::int64_t sweep_id, const std::vector<FitRow>& fits, double now);
  std::vector<FitRow> fits(std::int64_t sweep_id);

 private:
  class Connection;
  std::unique_ptr<Database> acquire();
  void give_back(std::unique_ptr<Database> db);
  template <class F>
  auto with_db(F&& f);

  std::string path_;
  std::mutex pool_mutex_;
  std::vector<std::unique_ptr<Database>> pool_;
};

}  // namespace granpack::service
