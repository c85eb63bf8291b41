#pragma once
// The whole server in one object: store, service, local worker pool, lease maintenance and
// the HTTP API. `granpack serve`, `granpack demo` and the tests all build one.
#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "http_api.hpp"
#include "service.hpp"
#include "store.hpp"
#include "worker.hpp"

namespace granpack::service {

struct ServerOptions {
  std::string db_path = "granpack.db";
  int workers = 1;                 // local worker threads (0: remote workers only)
  HttpOptions http;
  double lease_seconds = 30.0;
  double heartbeat_interval = 2.0;
  double maintenance_interval = 1.0;  // [s] between sweeps for expired leases
  std::string base_dir = ".";
  RunExecutor executor;            // empty: the engine's run_scene
};

class ServerApp {
 public:
  explicit ServerApp(ServerOptions options);
  ~ServerApp();
  ServerApp(const ServerApp&) = delete;
  ServerApp& operator=(const ServerApp&) = delete;

  // Locks and opens the store, takes back the leases of a previous server's local workers,
  // binds the address, starts the workers, the maintenance thread and the HTTP thread.
  // Returns the port. A start that throws leaves nothing open or locked.
  int start();
  // Stops the threads (running runs go back to the queue) and closes the store.
  void stop();
  std::string url() const;
  // While started.
  Service& service() { return *service_; }
  Store& store() { return *store_; }
  const ServerOptions& options() const { return options_; }
  int threads_per_run() const { return pool_ ? pool_->threads_per_run() : 1; }

 private:
  void open();
  void close();  // what open() made, in reverse order, the lock last

  ServerOptions options_;
  // Held from start() until the store is closed (declared before store_, so released after
  // it): one server per database. A second one would take its live runs back from the first.
  class DatabaseLock {
   public:
    DatabaseLock() = default;
    explicit DatabaseLock(const std::string& db_path);  // throws when another process holds it
    ~DatabaseLock();
    DatabaseLock(DatabaseLock&& other) noexcept : fd_(other.fd_) { other.fd_ = -1; }
    DatabaseLock& operator=(DatabaseLock&& other) noexcept;

   private:
    int fd_ = -1;
  };
  DatabaseLock db_lock_;
  std::unique_ptr<Store> store_;
  std::unique_ptr<Service> service_;
  std::unique_ptr<LocalQueue> queue_;
  std::unique_ptr<WorkerPool> pool_;
  std::unique_ptr<ApiServer> api_;
  std::thread http_thread_, maintenance_thread_;
  std::mutex stop_mutex_;
  std::condition_variable stop_cv_;
  bool stopping_ = false;
  bool started_ = false;
  int port_ = 0;
};

}  // namespace granpack::service
