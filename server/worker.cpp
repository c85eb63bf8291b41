#include "worker.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <thread>
#include <spdlog/spdlog.h>

#include "api_client.hpp"
#include "granpack/cores.hpp"
#include "granpack/errors.hpp"
#include "granpack/scene.hpp"
#include "granpack/units.hpp"
#include "result_codec.hpp"
#include "service.hpp"

namespace granpack::service {

using nlohmann::json;

RunExecutor engine_executor() {
  return [](const Scene& scene, std::uint64_t seed, const RunControl& control) { return run_scene(scene, seed, control); };
}

std::string host_name() {
  char buffer[256] = {};
  if (gethostname(buffer, sizeof buffer - 1) != 0) return "unknown-host";
  return buffer;
}

// ---- LocalQueue

LocalQueue::LocalQueue(Service& service) : service_(service), host_(host_name()) {}

std::optional<ClaimedRun> LocalQueue::claim(const std::string& worker) { return service_.claim(worker, host_); }

HeartbeatOutcome LocalQueue::heartbeat(std::int64_t run_id, const std::string& worker, double progress,
                                       std::optional<double> eta_seconds) {
  return service_.heartbeat(run_id, worker, progress, eta_seconds);
}

void LocalQueue::complete(std::int64_t run_id, const std::string& worker, const StoredResult& result) {
  service_.complete(run_id, worker, result);
}

void LocalQueue::fail(std::int64_t run_id, const std::string& worker, const std::string& error, bool retryable) {
  service_.fail(run_id, worker, error, retryable);
}

void LocalQueue::release(std::int64_t run_id, const std::string& worker) { service_.release(run_id, worker); }

// ---- HttpQueue

HttpQueue::HttpQueue(std::string server_url)
    : client_(std::make_unique<ApiClient>(std::move(server_url), 60.0)), host_(host_name()) {}

HttpQueue::~HttpQueue() = default;

std::optional<ClaimedRun> HttpQueue::claim(const std::string& worker) {
  const ApiResponse response = client_->request("POST", "/v1/workers/claim", json{{"worker", worker}, {"host", host_}});
  if (response.status == 204) return std::nullopt;
  if (response.status != 200 || !response.body.is_object()) {
    throw ApiError(ApiError::Kind::Http, response.status, "", "", "claim answered HTTP " + std::to_string(response.status));
  }
  const json& b = response.body;
  ClaimedRun c;
  c.run_id = b.at("run_id").get<std::int64_t>();
  c.sweep_id = b.at("sweep_id").get<std::int64_t>();
  c.scene_json = b.at("scene").dump();
  c.seed = b.at("seed").get<std::uint64_t>();
  c.attempt = b.at("attempt").get<int>();
  c.lease_expires_at = b.at("lease_expires_at").get<double>();
  return c;
}

HeartbeatOutcome HttpQueue::heartbeat(std::int64_t run_id, const std::string& worker, double progress,
                                      std::optional<double> eta_seconds) {
  const ApiResponse response =
      client_->request("POST", "/v1/runs/" + std::to_string(run_id) + "/heartbeat",
                       json{{"worker", worker}, {"progress", progress}, {"eta_seconds", eta_seconds ? json(*eta_seconds) : json(nullptr)}});
  if (response.status == 404) return HeartbeatOutcome::NotFound;
  if (response.status != 200) {
    throw ApiError(ApiError::Kind::Http, response.status, "", "", "heartbeat answered HTTP " + std::to_string(response.status));
  }
  return response.body.value("continue", false) ? HeartbeatOutcome::Continue : HeartbeatOutcome::Stop;
}

// One try: an unreachable server or an error of its own (5xx) throws, and the worker pool
// tries again (WorkerPool::execute), watching for a stop meanwhile.
void HttpQueue::complete(std::int64_t run_id, const std::string& worker, const StoredResult& result) {
  const json body = {{"worker", worker}, {"result", to_wire(result)}};
  const ApiResponse response = client_->request("POST", "/v1/runs/" + std::to_string(run_id) + "/result", body);
  if (response.status >= 500)
    throw ApiError(ApiError::Kind::Http, response.status, "", "",
                   "handing in the result answered HTTP " + std::to_string(response.status));
  // Refused as input: the run fails with the server's reason, as it does on a local queue
  // (recomputed, the same seed would give the same result, refused again).
  // (Only the API's own refusal: a 400 of the transport's, a body it could not read, is tried
  // again like an unreachable server.)
  auto text = [&](const char* key) {
    const json& b = response.body;
    return b.is_object() && b.contains(key) && b[key].is_string() ? b[key].get<std::string>() : std::string();
  };
  if (response.status == 400 && text("error") == "invalid result") throw InputError(text("field"), text("detail"));
  if (response.status == 413)
    throw InputError("result", "larger than the server takes (HTTP 413" +
                                   (text("detail").empty() ? std::string() : ": " + text("detail")) + ")");
  if (response.status == 400)
    throw ApiError(ApiError::Kind::Http, response.status, "", "", "handing in the result answered HTTP 400");
  if (response.status >= 400) {
    spdlog::warn("run {}: the server refused the result (HTTP {}): {}", run_id, response.status,
                 response.body.is_null() ? std::string() : response.body.dump());
  }
}

void HttpQueue::fail(std::int64_t run_id, const std::string& worker, const std::string& error, bool retryable) {
  client_->request("POST", "/v1/runs/" + std::to_string(run_id) + "/fail",
                   json{{"worker", worker}, {"error", error}, {"retryable", retryable}});
}

void HttpQueue::release(std::int64_t run_id, const std::string& worker) {
  client_->request("POST", "/v1/runs/" + std::to_string(run_id) + "/release", json{{"worker", worker}});
}

// ---- WorkerPool

namespace {
// How long a finished run's result is tried again before the run is left to be leased anew.
constexpr double kResultRetrySeconds = 600.0;

double steady_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

WorkerPool::WorkerPool(QueueClient& queue, RunExecutor executor, WorkerPoolOptions options)
    : queue_(queue), executor_(std::move(executor)), options_(std::move(options)) {
  const int cores = options_.cores > 0 ? options_.cores : usable_cores();
  threads_per_run_ = std::max(1, cores / std::max(1, options_.workers));
  for (int k = 0; k < options_.workers; ++k) {
    auto slot = std::make_unique<Slot>();
    slot->name = options_.name_prefix + "-" + std::to_string(k);
    slots_.push_back(std::move(slot));
  }
}

WorkerPool::~WorkerPool() { stop(); }

void WorkerPool::start() {
  if (started_) return;
  started_ = true;
  last_busy_ = steady_seconds();
  for (auto& slot : slots_) {
    Slot& s = *slot;
    s.thread = std::thread([this, &s] { work(s); });
  }
  heartbeat_thread_ = std::thread([this] {
    while (sleep_for(options_.heartbeat_interval)) renew_leases();
  });
}

void WorkerPool::stop() {
  if (!started_) return;
  stopping_ = true;
  wake();
  for (auto& slot : slots_) {
    if (slot->thread.joinable()) slot->thread.join();
  }
  if (heartbeat_thread_.joinable()) heartbeat_thread_.join();
  started_ = false;
}

void WorkerPool::wake() {
  {
    std::lock_guard lock(wake_mutex_);
    ++wake_generation_;
  }
  wake_cv_.notify_all();
}

double WorkerPool::seconds_idle() const {
  if (busy() > 0) return 0.0;
  return steady_seconds() - last_busy_.load();
}

int WorkerPool::busy() const {
  int n = 0;
  for (const auto& slot : slots_) {
    std::lock_guard lock(slot->mutex);
    if (slot->run_id) ++n;
  }
  return n;
}

std::uint64_t WorkerPool::wake_generation() {
  std::lock_guard lock(wake_mutex_);
  return wake_generation_;
}

bool WorkerPool::sleep_for(double seconds, std::uint64_t generation) {
  std::unique_lock lock(wake_mutex_);
  wake_cv_.wait_for(lock, std::chrono::duration<double>(seconds),
                    [&] { return stopping_.load() || wake_generation_ != generation; });
  return !stopping_.load();
}

void WorkerPool::work(Slot& slot) {
  while (!stopping_) {
    // Taken before the claim: work queued while the claim found none wakes the sleep below.
    const std::uint64_t generation = wake_generation();
    std::optional<ClaimedRun> claimed;
    try {
      claimed = queue_.claim(slot.name);
    } catch (const std::exception& e) {
      spdlog::warn("{}: claiming a run failed: {}", slot.name, e.what());
    }
    if (!claimed) {
      sleep_for(options_.idle_poll, generation);
      continue;
    }
    execute(slot, *claimed);
  }
}

void WorkerPool::execute(Slot& slot, const ClaimedRun& claimed) {
  {
    std::lock_guard lock(slot.mutex);
    slot.run_id = claimed.run_id;
    slot.progress = Progress{};
    slot.cancel = false;
  }
  spdlog::info("{}: run {} (sweep {}, attempt {})", slot.name, claimed.run_id, claimed.sweep_id, claimed.attempt);

  // A queue call that throws (server unreachable) leaves the lease to expire: the run is
  // then leased again, which is safe because results are accepted once.
  const auto report = [&](const char* what, auto&& call) {
    try {
      call();
    } catch (const std::exception& e) {
      spdlog::warn("{}: run {}: {} failed: {}", slot.name, claimed.run_id, what, e.what());
    }
  };

  std::optional<StoredResult> result;
  try {
    Scene scene = parse_scene(json::parse(claimed.scene_json));
    if (scene.threads > threads_per_run_) {
      spdlog::info("{}: run {} asks for {} threads; runs {} ({} workers share the cores)", slot.name, claimed.run_id,
                   scene.threads, threads_per_run_, options_.workers);
      scene.threads = threads_per_run_;
    }
    RunControl control;
    control.on_progress = [&slot](const Progress& p) {
      std::lock_guard lock(slot.mutex);
      slot.progress = p;
    };
    control.cancelled = [this, &slot] { return slot.cancel.load() || stopping_.load(); };
    control.progress_interval = std::min(1.0, options_.heartbeat_interval / 2);
    const RunResult r = executor_(scene, claimed.seed, control);
    // A sweep's cells average φ and z: an empty inner box has neither, and its zeros would
    // pull the means and the fit down. The run fails with the reason instead.
    if (r.inner_final.empty())
      throw InputError("inner_box_margin", "the final inner box is empty (the packing is not higher than twice " +
                                               format_number(scene.inner_box_margin) +
                                               " m): no phi or z to count; lower the margin or add spheres");
    if (r.inner_box_particles == 0)
      throw InputError("inner_box_margin", "no sphere centre lies in the final inner box: no z to count; lower the "
                                           "margin or add spheres");
    for (const std::string& w : r.warnings) spdlog::warn("{}: run {}: {}", slot.name, claimed.run_id, w);
    result = stored_result_from(r, queue_.host(), slot.name);
  } catch (const Cancelled&) {
    if (stopping_ && !slot.cancel) {
      spdlog::info("{}: run {} interrupted by shutdown; lease given back", slot.name, claimed.run_id);
      report("giving back the lease", [&] { queue_.release(claimed.run_id, slot.name); });
    } else {
      spdlog::info("{}: run {} stopped (cancelled or no longer leased here)", slot.name, claimed.run_id);
    }
  } catch (const InputError& e) {
    report("reporting the failure", [&] { queue_.fail(claimed.run_id, slot.name, std::string("input error: ") + e.what(), false); });
  } catch (const SimulationError& e) {
    report("reporting the failure",
           [&] { queue_.fail(claimed.run_id, slot.name, std::string("simulation error: ") + e.what(), false); });
  } catch (const std::exception& e) {
    report("reporting the failure", [&] { queue_.fail(claimed.run_id, slot.name, e.what(), true); });
  }

  // A result that cannot be handed in (a full disk, a database that stays locked) is tried
  // again for a while, the lease renewed meanwhile: given up, the run is leased again and
  // computed anew. The store takes a result once, whole or not at all, so a retry is safe.
  for (double wait = 1.0, give_up = steady_seconds() + kResultRetrySeconds; result;) {
    try {
      queue_.complete(claimed.run_id, slot.name, *result);
      ++completed_;
      break;
    } catch (const InputError& e) {
      report("reporting the failure",
             [&] { queue_.fail(claimed.run_id, slot.name, std::string("result refused: ") + e.what(), false); });
      break;
    } catch (const std::exception& e) {
      if (stopping_ || slot.cancel || steady_seconds() + wait > give_up) {
        spdlog::error("{}: run {}: handing in the result failed: {}; given up, the run will be leased again",
                      slot.name, claimed.run_id, e.what());
        // Stopping: the run goes back uncharged where the queue can still take it back.
        if (stopping_ && !slot.cancel)
          report("giving back the lease", [&] { queue_.release(claimed.run_id, slot.name); });
        break;
      }
      spdlog::warn("{}: run {}: handing in the result failed: {}; retrying in {:.0f} s", slot.name, claimed.run_id,
                   e.what(), wait);
      for (const double until = steady_seconds() + wait; steady_seconds() < until && !stopping_ && !slot.cancel;)
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      wait = std::min(2 * wait, 30.0);
    }
  }

  last_busy_ = steady_seconds();
  std::lock_guard lock(slot.mutex);
  slot.run_id.reset();
}

void WorkerPool::renew_leases() {
  for (auto& slot : slots_) {
    std::optional<std::int64_t> run_id;
    Progress progress;
    {
      std::lock_guard lock(slot->mutex);
      run_id = slot->run_id;
      progress = slot->progress;
    }
    if (!run_id || slot->cancel) continue;
    try {
      const auto outcome = queue_.heartbeat(*run_id, slot->name, progress.fraction_done,
                                            progress.eta_seconds > 0 ? std::optional<double>(progress.eta_seconds)
                                                                     : std::nullopt);
      if (outcome != HeartbeatOutcome::Continue) {
        std::lock_guard lock(slot->mutex);
        if (slot->run_id == run_id) slot->cancel = true;
      }
    } catch (const std::exception& e) {
      spdlog::warn("{}: renewing the lease of run {} failed: {}", slot->name, *run_id, e.what());
    }
  }
}

}  // namespace granpack::service
