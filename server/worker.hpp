#pragma once
// Workers: threads that claim runs, execute them through the engine's one entry point, renew
// their leases and hand in results. The same pool serves the server's local workers (queue
// calls go straight to the service) and `granpack worker` (queue calls go over HTTP).
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "granpack/simulation.hpp"
#include "store.hpp"

namespace granpack::service {

class Service;
class ApiClient;

// What executes one run. The server and `granpack worker` use run_scene; tests inject
// executors they control.
using RunExecutor = std::function<RunResult(const Scene&, std::uint64_t seed, const RunControl&)>;
RunExecutor engine_executor();

class QueueClient {
 public:
  virtual ~QueueClient() = default;
  virtual std::optional<ClaimedRun> claim(const std::string& worker) = 0;
  // Stop: the run is no longer this worker's (cancelled, lease lost, gone).
  virtual HeartbeatOutcome heartbeat(std::int64_t run_id, const std::string& worker, double progress,
                                     std::optional<double> eta_seconds) = 0;
  virtual void complete(std::int64_t run_id, const std::string& worker, const StoredResult& result) = 0;
  virtual void fail(std::int64_t run_id, const std::string& worker, const std::string& error, bool retryable) = 0;
  virtual void release(std::int64_t run_id, const std::string& worker) = 0;
  virtual const std::string& host() const = 0;
};

std::string host_name();

// Queue calls straight into the service (a thread of the server).
class LocalQueue : public QueueClient {
 public:
  explicit LocalQueue(Service& service);
  std::optional<ClaimedRun> claim(const std::string& worker) override;
  HeartbeatOutcome heartbeat(std::int64_t run_id, const std::string& worker, double progress,
                             std::optional<double> eta_seconds) override;
  void complete(std::int64_t run_id, const std::string& worker, const StoredResult& result) override;
  void fail(std::int64_t run_id, const std::string& worker, const std::string& error, bool retryable) override;
  void release(std::int64_t run_id, const std::string& worker) override;
  const std::string& host() const override { return host_; }

 private:
  Service& service_;
  std::string host_;
};

// Queue calls over the /v1 worker endpoints. A result the server cannot take yet (it is
// unreachable, or answers 5xx) throws: the pool hands it in again (the server accepts a
// repeated result once).
class HttpQueue : public QueueClient {
 public:
  explicit HttpQueue(std::string server_url);
  ~HttpQueue() override;
  std::optional<ClaimedRun> claim(const std::string& worker) override;
  HeartbeatOutcome heartbeat(std::int64_t run_id, const std::string& worker, double progress,
                             std::optional<double> eta_seconds) override;
  void complete(std::int64_t run_id, const std::string& worker, const StoredResult& result) override;
  void fail(std::int64_t run_id, const std::string& worker, const std::string& error, bool retryable) override;
  void release(std::int64_t run_id, const std::string& worker) override;
  const std::string& host() const override { return host_; }

 private:
  std::unique_ptr<ApiClient> client_;
  std::string host_;
};

struct WorkerPoolOptions {
  int workers = 1;
  std::string name_prefix = "worker";  // worker k is named name_prefix + "-" + k
  double heartbeat_interval = 2.0;     // [s] lease renewal and cancel check
  double idle_poll = 1.0;              // [s] between claims while the queue is empty
  // The cores the workers share (0: granpack::usable_cores()). A run gets at most cores / workers of
  // its scene's `threads` (at least one): more threads than cores make the run's threads
  // wait for each other's time slices at every meeting, several per step. The thread count
  // changes no result (bitwise; docs/engine.md, "Threads").
  int cores = 0;
};

class WorkerPool {
 public:
  WorkerPool(QueueClient& queue, RunExecutor executor, WorkerPoolOptions options);
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  void start();
  // Asks running runs to stop, gives their leases back uncharged and joins every thread.
  void stop();
  void wake();  // runs may have become claimable
  int size() const { return static_cast<int>(slots_.size()); }
  int threads_per_run() const { return threads_per_run_; }
  int busy() const;
  std::int64_t completed() const { return completed_.load(); }
  // Seconds since a worker last held a run (0 while any does).
  double seconds_idle() const;

 private:
  struct Slot {
    std::string name;
    mutable std::mutex mutex;
    std::optional<std::int64_t> run_id;
    Progress progress;
    std::atomic<bool> cancel{false};
    std::thread thread;
  };
  void work(Slot& slot);
  void execute(Slot& slot, const ClaimedRun& claimed);
  void renew_leases();
  // Sleeps until `seconds` pass, a stop, or a wake() after `generation` was read (false when
  // stopping); without it, after now.
  bool sleep_for(double seconds, std::uint64_t generation);
  bool sleep_for(double seconds) { return sleep_for(seconds, wake_generation()); }
  std::uint64_t wake_generation();

  QueueClient& queue_;
  RunExecutor executor_;
  WorkerPoolOptions options_;
  int threads_per_run_ = 1;
  std::vector<std::unique_ptr<Slot>> slots_;
  std::thread heartbeat_thread_;
  std::atomic<bool> stopping_{false};
  std::atomic<std::int64_t> completed_{0};
  std::atomic<double> last_busy_{0.0};  // steady-clock seconds
  std::mutex wake_mutex_;
  std::condition_variable wake_cv_;
  std::uint64_t wake_generation_ = 0;
  bool started_ = false;
};

}  // namespace granpack::service
