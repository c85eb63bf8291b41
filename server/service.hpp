#pragma once
// Service logic between the HTTP API and the store: sweep submission, queue operations with
// leases, status with progress and ETA, aggregated results and fits. API documents are
// built here as JSON; the HTTP layer only routes and serialises.
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <nlohmann/json.hpp>

#include "aggregate.hpp"
#include "store.hpp"
#include "sweep_spec.hpp"

namespace granpack::service {

// An id that names nothing: the API answers 404.
class NotFound : public std::runtime_error {
 public:
  NotFound(std::string field, const std::string& detail) : std::runtime_error(detail), field_(std::move(field)) {}
  const std::string& field() const { return field_; }

 private:
  std::string field_;
};

// A request that does not fit the current state (a run's series before it is done): 409.
class Conflict : public std::runtime_error {
 public:
  Conflict(std::string field, const std::string& detail) : std::runtime_error(detail), field_(std::move(field)) {}
  const std::string& field() const { return field_; }

 private:
  std::string field_;
};

struct ServiceOptions {
  double lease_seconds = 30.0;  // a worker renews its lease well within this
  SweepLimits limits;
  std::string base_dir = ".";   // relative paths in scenes (initial.path) resolve against it
};

double unix_now();

class Service {
 public:
  explicit Service(Store& store, ServiceOptions options = {});

  Store& store() { return store_; }
  double lease_seconds() const { return options_.lease_seconds; }

  // ---- the public API (documents of schema/openapi.yaml)
  nlohmann::json submit(const nlohmann::json& spec);  // throws InputError; stores nothing then
  nlohmann::json list_sweeps();
  nlohmann::json sweep_status(std::int64_t id);
  nlohmann::json sweep_runs(std::int64_t id);
  nlohmann::json sweep_results(std::int64_t id);
  nlohmann::json run_detail(std::int64_t id);
  nlohmann::json run_series(std::int64_t id, std::optional<int> max_points);
  nlohmann::json run_rdf(std::int64_t id);
  nlohmann::json cancel(std::int64_t id);
  nlohmann::json queue_summary();

  // ---- the queue, for local and remote workers
  std::optional<ClaimedRun> claim(const std::string& owner, const std::string& host);
  // A progress left out (or not a usable figure) keeps the one stored before; an ETA left out
  // is unknown.
  HeartbeatOutcome heartbeat(std::int64_t run_id, const std::string& owner, std::optional<double> progress,
                             std::optional<double> eta_seconds);
  CompleteOutcome complete(std::int64_t run_id, const std::string& owner, const StoredResult& result);
  FailOutcome fail(std::int64_t run_id, const std::string& owner, const std::string& error, bool retryable);
  bool release(std::int64_t run_id, const std::string& owner);
  ReapReport reap();
  int expire_leases_with_prefix(const std::string& prefix);

  // Called (outside any lock) whenever runs may have become claimable.
  void set_work_listener(std::function<void()> listener);

 private:
  void notify_work();
  SweepRow require_sweep(std::int64_t id);
  GridAxis axis_of(std::int64_t sweep_id);
  // Stores the fits of a finished sweep the first time they are asked for.
  std::vector<FitRow> fits_of(const SweepRow& sweep, const GridAxis& axis, const std::vector<CellPoint>& points);

  Store& store_;
  ServiceOptions options_;
  std::mutex listener_mutex_;
  std::function<void()> work_listener_;
};

const char* sweep_state(const SweepRow& s);

}  // namespace granpack::service
