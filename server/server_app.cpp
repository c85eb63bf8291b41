#include "server_app.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <spdlog/spdlog.h>

namespace granpack::service {

namespace {

// Names the local workers of every server process; a restarted server recognises the
// leases of its predecessor's local workers by this prefix.
constexpr const char* kLocalWorkerPrefix = "local-";

}  // namespace

// A file beside the database (SQLite's own are DB-wal, DB-shm, DB-journal), locked with
// flock: the kernel drops the lock when the process ends, however it ends. Not the database
// file itself: closing any descriptor of that file would drop SQLite's own fcntl locks, and
// on NFS flock is emulated by fcntl locks.
ServerApp::DatabaseLock::DatabaseLock(const std::string& db_path) {
  // SQLite's special names would give each pooled connection a database of its own (an
  // empty one to the next request): the store needs one file.
  if (db_path.empty() || db_path == ":memory:")
    throw std::runtime_error("the database must be a file's path, not " +
                             (db_path.empty() ? std::string("empty") : "'" + db_path + "'") +
                             " (SQLite gives each connection its own temporary or in-memory database)");
  if (db_path.rfind("file:", 0) == 0)
    throw std::runtime_error("the database must be a file's path, not a URI ('" + db_path + "')");
  // Refused before a lock file is made beside it: a folder, a device or pipe (opening a FIFO
  // to look at it would wait for a writer), or a file that is not SQLite's.
  struct stat st {};
  const bool exists = ::stat(db_path.c_str(), &st) == 0;
  if (exists && !S_ISREG(st.st_mode))
    throw std::runtime_error("database " + db_path +
                             (S_ISDIR(st.st_mode) ? " is a directory; give a file's path" : " is not a regular file"));
  if (std::ifstream head(db_path, std::ios::binary); exists && head) {
    char magic[16] = {};
    head.read(magic, sizeof magic);
    if (head.gcount() > 0 && (head.gcount() < 16 || std::memcmp(magic, "SQLite format 3", 16) != 0))
      throw std::runtime_error(db_path + " is not an SQLite database (nor empty); give a new file's path or a granpack database");
  }
  // A hard-linked database has names no lock file can join, and SQLite keeps its journal
  // (DB-wal) beside the name it was opened by: two servers by two names would write two
  // journals of one database.
  if (exists && st.st_nlink > 1)
    throw std::runtime_error("database " + db_path + " has " + std::to_string(st.st_nlink) +
                             " hard links; SQLite's journal follows the name a database is opened by, so a "
                             "database must have one name (copy it, or remove the other links)");
  // By the file the name resolves to: SQLite follows symbolic links, so two names of one
  // database must meet at one lock.
  std::error_code ec;
  const std::filesystem::path resolved = std::filesystem::weakly_canonical(db_path, ec);
  const std::string path = (ec ? std::filesystem::path(db_path) : resolved).string() + "-lock";
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0 && errno == ENOENT) {
    const std::filesystem::path folder = std::filesystem::path(path).parent_path();
    throw std::runtime_error("database " + db_path + ": its folder " + (folder.empty() ? std::string(".") : folder.string()) +
                             " does not exist; make it first, or give a path in an existing folder");
  }
  if (fd_ < 0) {
    throw std::runtime_error("opening database " + db_path + ": its lock file " + path + ": " + std::strerror(errno));
  }
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    char holder[32] = {};
    const ssize_t got = ::pread(fd_, holder, sizeof holder - 1, 0);
    std::string pid = got > 0 ? std::string(holder, static_cast<std::size_t>(got)) : "";
    while (!pid.empty() && (pid.back() == '\n' || pid.back() == ' ')) pid.pop_back();
    ::close(fd_);
    fd_ = -1;
    if (error == EWOULDBLOCK) {
      const std::string holder_name = pid == std::to_string(::getpid()) ? "this process's own server"
                                      : pid.empty()                      ? "another granpack server"
                                                                         : "another granpack server (process " + pid + ")";
      throw std::runtime_error(holder_name + " is using " + db_path + "; one server per database (lock " + path + ")");
    }
    throw std::runtime_error("cannot lock " + path + ": " + std::strerror(error));
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) < 0) {
    spdlog::warn("cannot write the process id into {}: {}", path, std::strerror(errno));
  }
}

ServerApp::DatabaseLock::~DatabaseLock() {
  if (fd_ >= 0) ::close(fd_);
}

ServerApp::DatabaseLock& ServerApp::DatabaseLock::operator=(DatabaseLock&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = other.fd_;
    other.fd_ = -1;
  }
  return *this;
}

ServerApp::ServerApp(ServerOptions options) : options_(std::move(options)) {
  if (!options_.executor) options_.executor = engine_executor();
}

ServerApp::~ServerApp() { stop(); }

int ServerApp::start() {
  if (started_) return port_;
  try {
    open();
  } catch (...) {
    close();
    throw;
  }
  started_ = true;
  return port_;
}

void ServerApp::close() {
  if (service_) service_->set_work_listener({});
  pool_.reset();
  queue_.reset();
  api_.reset();
  service_.reset();
  store_.reset();
  db_lock_ = DatabaseLock();
}

void ServerApp::open() {
  // A port in use is found before the database is made or migrated by a server that would
  // never serve it.
  ApiServer::check_address(options_.http);
  db_lock_ = DatabaseLock(options_.db_path);
  store_ = std::make_unique<Store>(options_.db_path);
  ServiceOptions service_options;
  service_options.lease_seconds = options_.lease_seconds;
  service_options.base_dir = options_.base_dir;
  service_ = std::make_unique<Service>(*store_, service_options);

  // Only one server runs on a database, so a lease held by a "local-" worker now belongs to
  // a server that is gone: those runs go back to the queue (or fail, out of attempts).
  if (const int taken = service_->expire_leases_with_prefix(kLocalWorkerPrefix); taken > 0) {
    spdlog::info("took back {} run(s) leased by the local workers of a previous server", taken);
  }

  api_ = std::make_unique<ApiServer>(*service_, options_.http, [this] {
    nlohmann::json extra{{"workers", options_.workers},
                         {"workers_busy", pool_ ? pool_->busy() : 0},
                         {"lease_seconds", options_.lease_seconds}};
    if (options_.workers > 0) extra["threads_per_run"] = threads_per_run();
    return extra;
  });
  port_ = api_->bind();

  queue_ = std::make_unique<LocalQueue>(*service_);
  WorkerPoolOptions pool_options;
  pool_options.workers = options_.workers;
  pool_options.heartbeat_interval = options_.heartbeat_interval;
  pool_options.name_prefix = std::string(kLocalWorkerPrefix) + host_name() + "-" + std::to_string(::getpid());
  pool_ = std::make_unique<WorkerPool>(*queue_, options_.executor, pool_options);
  service_->set_work_listener([this] { pool_->wake(); });
  pool_->start();

  maintenance_thread_ = std::thread([this] {
    std::unique_lock lock(stop_mutex_);
    while (!stop_cv_.wait_for(lock, std::chrono::duration<double>(options_.maintenance_interval),
                              [this] { return stopping_; })) {
      lock.unlock();
      try {
        const ReapReport r = service_->reap();
        if (r.requeued + r.failed > 0) {
          spdlog::info("expired leases: {} run(s) back in the queue, {} out of attempts", r.requeued, r.failed);
        }
      } catch (const std::exception& e) {
        spdlog::warn("lease maintenance: {}", e.what());
      }
      lock.lock();
    }
  });
  http_thread_ = std::thread([this] { api_->listen(); });
  // stop() can only interrupt a server that is already listening.
  for (int i = 0; i < 500 && !api_->running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
}

void ServerApp::stop() {
  if (!started_) return;
  started_ = false;
  {
    std::lock_guard lock(stop_mutex_);
    stopping_ = true;
  }
  stop_cv_.notify_all();
  if (maintenance_thread_.joinable()) maintenance_thread_.join();
  // Workers first: their last calls (giving leases back) go to the service directly.
  if (pool_) pool_->stop();
  if (api_) api_->stop();
  if (http_thread_.joinable()) http_thread_.join();
  close();
  std::lock_guard lock(stop_mutex_);
  stopping_ = false;  // a later start() runs a new maintenance thread
}

std::string ServerApp::url() const {
  // The wildcard addresses are reached through their loopback ones; an IPv6 address goes in
  // brackets.
  std::string host = options_.http.host == "0.0.0.0" ? "127.0.0.1" : options_.http.host == "::" ? "::1" : options_.http.host;
  if (host.find(':') != std::string::npos) host = "[" + host + "]";
  return "http://" + host + ":" + std::to_string(port_);
}

}  // namespace granpack::service
