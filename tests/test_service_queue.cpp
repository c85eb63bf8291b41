// Queue semantics with the local worker pool and executors the tests control: a sweep runs
// to the end with its aggregates and fit, cancel stops running runs, a dead worker's run is
// leased again, errors are retried or not, shutdown gives leases back, and a repeated sweep
// reuses its results.
#include <gtest/gtest.h>
#include <sched.h>

#include <atomic>
#include <cmath>
#include <fstream>
#include <functional>
#include <mutex>
#include <vector>

#include "granpack/cores.hpp"
#include "granpack/errors.hpp"
#include "granpack/scene.hpp"
#include "service.hpp"
#include "service_test_support.hpp"
#include "sqlite_db.hpp"
#include "worker.hpp"

namespace granpack::service {
namespace {

using nlohmann::json;
using testing::synthetic_result;
using testing::TempDir;
using testing::wait_until;

json sweep(int distributions, int epsilon_values, int realizations, int max_attempts = 3) {
  json eps = json::array();
  for (int k = 0; k < epsilon_values; ++k) eps.push_back(std::to_string(2 * k) + " aJ");
  json d = json::array({"gaussian", "uniform", "levy-I", "levy-II"});
  d.erase(d.begin() + distributions, d.end());
  return {{"name", "q"},
          {"scene", {{"preset", "paper-fast"}, {"n", 100}}},
          {"grid", {{"distributions", d}, {"epsilon", eps}, {"realizations", realizations}}},
          {"seed", 5},
          {"max_attempts", max_attempts}};
}

struct Harness {
  explicit Harness(RunExecutor executor, int workers = 2, double lease = 30.0, double heartbeat = 0.1, int cores = 0)
      : dir("queue"), store(dir.file("q.db")), service(store, ServiceOptions{lease, {}, "."}), queue(service),
        pool(queue, std::move(executor), WorkerPoolOptions{workers, "local-test", heartbeat, 0.05, cores}) {
    service.set_work_listener([this] { pool.wake(); });
  }
  ~Harness() {
    pool.stop();
    service.set_work_listener({});
  }
  json status(std::int64_t id) { return service.sweep_status(id); }
  bool finished(std::int64_t id) { return !status(id)["finished_at"].is_null(); }

  TempDir dir;
  Store store;
  Service service;
  LocalQueue queue;
  WorkerPool pool;
};

TEST(ServiceQueue, SweepRunsToTheEndWithAggregatesAndFit) {
  Harness h([](const Scene& s, std::uint64_t seed, const RunControl&) { return synthetic_result(s, seed); });
  h.pool.start();
  const json created = h.service.submit(sweep(2, 5, 3));
  const std::int64_t id = created["id"];
  EXPECT_EQ(created["runs"], 30);
  ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 30.0));
  const json s = h.status(id);
  EXPECT_EQ(s["state"], "done");
  EXPECT_EQ(s["counts"]["done"], 30);
  EXPECT_DOUBLE_EQ(s["progress"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(s["eta_seconds"].get<double>(), 0.0);

  const json r = h.service.sweep_results(id);
  EXPECT_TRUE(r["complete"].get<bool>());
  EXPECT_TRUE(r["final"].get<bool>());
  ASSERT_EQ(r["cells"].size(), 10u);
  for (const auto& c : r["cells"]) {
    EXPECT_EQ(c["n"], 3);
    // synthetic_phi: 0.62 − 0.2 exp(−ε/3 aJ) + 1e-3·(seed mod 7 − 3), so the mean is within 3e-3.
    const double eps = c["epsilon_J"];
    EXPECT_NEAR(c["phi_final"]["mean"].get<double>(), 0.62 - 0.2 * std::exp(-eps / 3e-18), 3e-3);
    EXPECT_GE(c["phi_final"]["std_error"].get<double>(), 0.0);
    EXPECT_DOUBLE_EQ(c["phi_initial_mean"].get<double>(), 0.36);
    EXPECT_NEAR(c["z_final"]["mean"].get<double>(), 4.0 + eps / 1e-18 * 0.1, 1e-9);
  }
  ASSERT_EQ(r["fits"].size(), 2u);
  for (const auto& f : r["fits"]) {
    ASSERT_TRUE(f["ok"].get<bool>()) << f.dump();
    EXPECT_TRUE(f["final"].get<bool>());
    EXPECT_EQ(f["points"], 15);
    EXPECT_EQ(f["distinct_epsilon"], 5);
    // The synthetic law itself, up to the ±3e-3 realization offsets.
    EXPECT_NEAR(f["phi_max"].get<double>(), 0.62, 0.01);
    EXPECT_NEAR(f["A"].get<double>(), 0.2, 0.02);
    EXPECT_NEAR(f["B_per_J"].get<double>() * 3e-18, -1.0, 0.15);
    EXPECT_GT(f["r_squared"].get<double>(), 0.95);
    EXPECT_GT(f["phi_max_err"].get<double>(), 0.0);
  }
  EXPECT_EQ(h.store.fits(id).size(), 2u) << "a finished sweep's fits are stored";

  // Every run of the sweep: one attempt, its own result, provenance filled in.
  const json runs = h.service.sweep_runs(id);
  for (const auto& run : runs["runs"]) {
    const json detail = h.service.run_detail(run["id"]);
    EXPECT_EQ(detail["attempts"], 1);
    EXPECT_EQ(detail["provenance"]["engine_version"], engine_version());
    EXPECT_FALSE(detail["provenance"]["host"].get<std::string>().empty());
    EXPECT_EQ(detail["reused"], false);
    EXPECT_EQ(detail["scene"]["cohesion"]["epsilon"], run["epsilon_J"]);
  }
}

// One realization per cell: no scatter, so no standard deviation or error (null, not 0). The
// fit still runs over the realizations, unweighted, its errors from their scatter about the
// curve (here an ε-dependent offset on the synthetic law).
TEST(ServiceQueue, OneRealizationPerCellHasNoStandardError) {
  Harness h([](const Scene& s, std::uint64_t seed, const RunControl&) {
    RunResult r = synthetic_result(s, seed);
    r.phi_final += 2e-3 * std::sin(s.cohesion.epsilon / 1e-18);
    return r;
  });
  h.pool.start();
  const std::int64_t id = h.service.submit(sweep(1, 6, 1))["id"];
  ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 30.0));
  const json r = h.service.sweep_results(id);
  ASSERT_EQ(r["cells"].size(), 6u);
  for (const auto& c : r["cells"]) {
    EXPECT_EQ(c["n"], 1);
    for (const char* figure : {"phi_final", "z_final"}) {
      EXPECT_TRUE(c[figure]["mean"].is_number()) << c.dump();
      EXPECT_TRUE(c[figure]["std_error"].is_null()) << c.dump();
      EXPECT_TRUE(c[figure]["std_dev"].is_null()) << c.dump();
    }
  }
  ASSERT_EQ(r["fits"].size(), 1u);
  const json& f = r["fits"][0];
  ASSERT_TRUE(f["ok"].get<bool>()) << f.dump();
  EXPECT_FALSE(f["weighted"].get<bool>());
  EXPECT_EQ(f["points"], 6);
  EXPECT_NEAR(f["phi_max"].get<double>(), 0.62, 0.01);
  for (const char* error : {"phi_max_err", "A_err", "B_err_per_J"}) {
    ASSERT_TRUE(f[error].is_number()) << f.dump();
    EXPECT_GT(f[error].get<double>(), 0.0) << error;
    EXPECT_TRUE(std::isfinite(f[error].get<double>())) << error;
  }
}

TEST(ServiceQueue, CancelStopsRunningRunsWithinSeconds) {
  std::atomic<int> started{0}, stopped{0};
  Harness h([&](const Scene&, std::uint64_t, const RunControl& control) -> RunResult {
    ++started;
    // An engine polls its cancel flag every few hundred steps; this one every 10 ms.
    while (!control.cancelled()) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    ++stopped;
    throw Cancelled();
  });
  h.pool.start();
  const std::int64_t id = h.service.submit(sweep(1, 1, 5))["id"];
  ASSERT_TRUE(wait_until([&] { return started == 2; }, 10.0));
  EXPECT_EQ(h.status(id)["counts"]["running"], 2);
  const json answer = h.service.cancel(id);
  EXPECT_EQ(answer["cancelled_runs"], 5);
  // Heartbeats every 0.1 s carry the cancel to the workers.
  ASSERT_TRUE(wait_until([&] { return stopped == 2; }, 5.0)) << "running runs stop";
  const json s = h.status(id);
  EXPECT_EQ(s["state"], "cancelled");
  EXPECT_EQ(s["counts"]["cancelled"], 5);
  EXPECT_EQ(started.load(), 2) << "queued runs never start";
  EXPECT_TRUE(h.store.done_points(id).empty());
  EXPECT_DOUBLE_EQ(s["progress"].get<double>(), 0.0) << "no run was carried out";
  // Its results are final (no more will come) but not complete (its runs were not all done).
  const json r = h.service.sweep_results(id);
  EXPECT_TRUE(r["final"].get<bool>());
  EXPECT_FALSE(r["complete"].get<bool>());
}

TEST(ServiceQueue, RunOfAWorkerThatDiedIsLeasedAgain) {
  std::atomic<int> executed{0};
  Harness h(
      [&](const Scene& s, std::uint64_t seed, const RunControl&) {
        ++executed;
        return synthetic_result(s, seed);
      },
      1, /*lease=*/0.5);
  const std::int64_t id = h.service.submit(sweep(1, 2, 1))["id"];
  // A worker claims a run and dies: no heartbeat, no result.
  const auto orphan = h.service.claim("ghost", "elsewhere");
  ASSERT_TRUE(orphan);
  h.pool.start();
  ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 15.0));
  const json run = h.service.run_detail(orphan->run_id);
  EXPECT_EQ(run["state"], "done");
  EXPECT_EQ(run["attempts"], 2);
  EXPECT_NE(run["provenance"]["worker"].get<std::string>(), "ghost");
  EXPECT_EQ(executed.load(), 2) << "each run executed once by the live worker";
  EXPECT_EQ(h.status(id)["counts"]["done"], 2);
}

TEST(ServiceQueue, RetryableErrorsRetryUpToMaxAttemptsThenFailWithTheLastError) {
  std::atomic<int> calls{0};
  Harness h([&](const Scene&, std::uint64_t, const RunControl&) -> RunResult {
    throw std::runtime_error("disk full #" + std::to_string(++calls));
  });
  h.pool.start();
  const std::int64_t id = h.service.submit(sweep(1, 1, 1, /*max_attempts=*/3))["id"];
  ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 10.0));
  const json s = h.status(id);
  EXPECT_EQ(s["state"], "failed");
  ASSERT_EQ(s["failed"].size(), 1u);
  EXPECT_EQ(s["failed"][0]["attempts"], 3);
  EXPECT_EQ(s["failed"][0]["error"], "disk full #3");
  EXPECT_EQ(calls.load(), 3);
}

// A result that cannot be stored at first (as on a full disk) is handed in again, not lost:
// the run is done after one attempt and its result is the one computed.
TEST(ServiceQueue, AResultThatCannotBeStoredAtFirstIsHandedInAgain) {
  struct FlakyQueue : QueueClient {
    explicit FlakyQueue(LocalQueue& q) : inner(q) {}
    std::optional<ClaimedRun> claim(const std::string& w) override { return inner.claim(w); }
    HeartbeatOutcome heartbeat(std::int64_t id, const std::string& w, double p, std::optional<double> eta) override {
      return inner.heartbeat(id, w, p, eta);
    }
    void complete(std::int64_t id, const std::string& w, const StoredResult& r) override {
      if (refusals.fetch_add(1) < 2) throw DatabaseError("database or disk is full", 13);
      inner.complete(id, w, r);
    }
    void fail(std::int64_t id, const std::string& w, const std::string& e, bool retry) override {
      inner.fail(id, w, e, retry);
    }
    void release(std::int64_t id, const std::string& w) override { inner.release(id, w); }
    const std::string& host() const override { return inner.host(); }
    LocalQueue& inner;
    std::atomic<int> refusals{0};
  };
  TempDir dir("queue");
  Store store(dir.file("q.db"));
  Service service(store, ServiceOptions{30.0, {}, "."});
  LocalQueue local(service);
  FlakyQueue flaky(local);
  WorkerPool pool(flaky, [](const Scene& s, std::uint64_t seed, const RunControl&) { return synthetic_result(s, seed); },
                  WorkerPoolOptions{1, "local-test", 0.1, 0.05, 0});
  service.set_work_listener([&pool] { pool.wake(); });
  pool.start();
  const std::int64_t id = service.submit(sweep(1, 1, 1))["id"];
  ASSERT_TRUE(wait_until([&] { return !service.sweep_status(id)["finished_at"].is_null(); }, 30.0));
  EXPECT_EQ(service.sweep_status(id)["state"], "done");
  EXPECT_EQ(flaky.refusals.load(), 3);
  const json runs = service.sweep_runs(id);
  ASSERT_EQ(runs["runs"].size(), 1u);
  EXPECT_EQ(service.run_detail(runs["runs"][0]["id"])["attempts"], 1);
  pool.stop();
  service.set_work_listener({});
}

// A sweep from a file: its runs run while the file is the one submitted, and fail, saying
// why, once it has changed; a run's scene, digest included, is one `granpack run` reads.
TEST(ServiceQueue, ARunFromAFileChangedSinceTheSweepFailsSayingSo) {
  const auto executor = [](const Scene& s, std::uint64_t seed, const RunControl&) { return synthetic_result(s, seed); };
  TempDir files("queue-file");
  const std::string bed = files.file("bed.txt");
  const auto write_bed = [&](double z) {
    std::ofstream(bed) << "10e-6 10e-6 " << z << " 2e-6\n20e-6 20e-6 " << z << " 2e-6\n";
  };
  json spec = sweep(1, 4, 1);
  spec["scene"].erase("n");
  spec["scene"]["box"] = {{"lx", "30 um"}, {"ly", "30 um"}, {"lz", "40 um"}};
  spec["scene"]["initial"] = {{"type", "file"}, {"path", bed}};
  {
    write_bed(10e-6);
    Harness h(executor, 1);
    const std::int64_t id = h.service.submit(spec)["id"];
    write_bed(12e-6);  // before any run starts
    h.pool.start();
    ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 30.0));
    EXPECT_EQ(h.status(id)["counts"]["failed"], 4);
    const json failed = h.service.run_detail(h.service.sweep_runs(id)["runs"][0]["id"]);
    EXPECT_NE(failed["last_error"].get<std::string>().find("has changed since this scene was written"),
              std::string::npos)
        << failed.dump();
  }
  Harness h(executor, 1);
  const std::int64_t id = h.service.submit(spec)["id"];
  h.pool.start();
  ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 30.0));
  EXPECT_EQ(h.status(id)["state"], "done");
  const json detail = h.service.run_detail(h.service.sweep_runs(id)["runs"][0]["id"]);
  EXPECT_EQ(detail["scene"]["initial"]["sha256"].get<std::string>().size(), 64u);
  EXPECT_NO_THROW(parse_scene(detail["scene"]));  // as granpack run reads the run's scene
}

TEST(ServiceQueue, EngineErrorsFailAtOnce) {
  std::atomic<int> calls{0};
  Harness h([&](const Scene&, std::uint64_t, const RunControl&) -> RunResult {
    ++calls;
    throw SimulationError("non-finite position of sphere 3 at step 17");
  });
  h.pool.start();
  const std::int64_t id = h.service.submit(sweep(1, 1, 1))["id"];
  ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 10.0));
  const json s = h.status(id);
  EXPECT_EQ(s["state"], "failed");
  EXPECT_EQ(calls.load(), 1) << "a deterministic failure is not retried";
  EXPECT_NE(s["failed"][0]["error"].get<std::string>().find("sphere 3"), std::string::npos);
}

// A run whose final inner box is empty has no φ or z, and one with no sphere centre in it no
// z: it fails, once, with the reason, and adds no zeros to its cell's means.
TEST(ServiceQueue, ARunWithAnEmptyInnerBoxFailsInsteadOfCountingZeros) {
  const auto expect_failure = [](const std::function<void(RunResult&)>& spoil, const std::string& reason) {
    std::atomic<int> calls{0};
    Harness h([&](const Scene& scene, std::uint64_t seed, const RunControl&) {
      ++calls;
      RunResult r = synthetic_result(scene, seed);
      spoil(r);
      return r;
    });
    h.pool.start();
    const std::int64_t id = h.service.submit(sweep(1, 1, 1))["id"];
    ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 10.0));
    const json s = h.status(id);
    EXPECT_EQ(s["state"], "failed");
    EXPECT_EQ(calls.load(), 1) << "not retried";
    EXPECT_NE(s["failed"][0]["error"].get<std::string>().find(reason), std::string::npos) << s.dump();
    EXPECT_EQ(h.service.sweep_results(id)["cells"][0]["n"], 0);
  };
  expect_failure(
      [](RunResult& r) {
        r.inner_final = InnerBox{};  // lo = hi: empty
        r.phi_final = r.z_final = 0;
      },
      "inner box is empty");
  expect_failure(
      [](RunResult& r) {
        r.inner_box_particles = 0;
        r.z_final = 0;
      },
      "no sphere centre");
}

TEST(ServiceQueue, ShutdownGivesRunningRunsBackUncharged) {
  std::atomic<int> started{0};
  Harness h([&](const Scene&, std::uint64_t, const RunControl& control) -> RunResult {
    ++started;
    while (!control.cancelled()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    throw Cancelled();
  });
  h.pool.start();
  const std::int64_t id = h.service.submit(sweep(1, 2, 1))["id"];
  ASSERT_TRUE(wait_until([&] { return started == 2; }, 10.0));
  h.pool.stop();
  const json runs = h.service.sweep_runs(id);
  for (const auto& r : runs["runs"]) {
    EXPECT_EQ(r["state"], "queued");
    EXPECT_EQ(r["attempts"], 0);
  }
}

TEST(ServiceQueue, ProgressAndEtaWhileRunning) {
  std::atomic<bool> release{false};
  Harness h([&](const Scene& s, std::uint64_t seed, const RunControl& control) {
    Progress p;
    p.fraction_done = 0.5;
    p.eta_seconds = 3.0;
    control.on_progress(p);
    while (!release && !control.cancelled()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    return synthetic_result(s, seed);
  });
  h.pool.start();
  const std::int64_t id = h.service.submit(sweep(1, 3, 1))["id"];
  ASSERT_TRUE(wait_until(
      [&] {
        const json s = h.status(id);
        return s["running"].size() == 2 && s["running"][0]["progress"].get<double>() == 0.5 &&
               s["running"][1]["progress"].get<double>() == 0.5;
      },
      10.0));
  const json s = h.status(id);
  // Two of three runs half done: 1/3 of the sweep.
  EXPECT_NEAR(s["progress"].get<double>(), 1.0 / 3.0, 1e-9);
  EXPECT_EQ(s["running"][0]["eta_seconds"], 3.0);
  EXPECT_TRUE(s["eta_seconds"].is_number());
  release = true;
  ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 10.0));
}

// The pace of the runs done says nothing of when the rest will be: with no worker busy with
// the sweep, its ETA is unknown, not 0.
TEST(ServiceQueue, NoEtaWhileNoWorkerIsBusyWithTheSweep) {
  std::atomic<int> started{0};
  Harness h(
      [&](const Scene& s, std::uint64_t seed, const RunControl& control) -> RunResult {
        if (++started == 1) return synthetic_result(s, seed);
        while (!control.cancelled()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
        throw Cancelled();
      },
      1);
  h.pool.start();
  const std::int64_t id = h.service.submit(sweep(1, 1, 3))["id"];
  ASSERT_TRUE(wait_until([&] { return started == 2 && h.status(id)["counts"]["done"] == 1; }, 10.0));
  EXPECT_TRUE(h.status(id)["eta_seconds"].is_number()) << "one worker busy with the sweep";
  h.pool.stop();  // gives its run back to the queue
  const json s = h.status(id);
  EXPECT_EQ(s["counts"]["running"], 0);
  EXPECT_EQ(s["counts"]["queued"], 2);
  EXPECT_TRUE(s["eta_seconds"].is_null()) << s.dump();
  EXPECT_NEAR(s["progress"].get<double>(), 1.0 / 3.0, 1e-9);
}

TEST(ServiceQueue, RepeatedSweepReusesResultsAndSaysSo) {
  std::atomic<int> executed{0};
  Harness h([&](const Scene& s, std::uint64_t seed, const RunControl&) {
    ++executed;
    return synthetic_result(s, seed);
  });
  h.pool.start();
  const std::int64_t first = h.service.submit(sweep(1, 4, 1))["id"];
  ASSERT_TRUE(wait_until([&] { return h.finished(first); }, 10.0));
  json renamed = sweep(1, 4, 1);
  renamed["name"] = "the same again";
  const json created = h.service.submit(renamed);
  EXPECT_EQ(created["reused"], 4);
  EXPECT_EQ(created["queued"], 0);
  const std::int64_t second = created["id"];
  EXPECT_TRUE(h.finished(second));
  EXPECT_EQ(executed.load(), 4);
  const json a = h.service.sweep_results(first), b = h.service.sweep_results(second);
  EXPECT_EQ(a["cells"], b["cells"]);
  const json run = h.service.run_detail(h.service.sweep_runs(second)["runs"][0]["id"]);
  EXPECT_TRUE(run["reused"].get<bool>());
  EXPECT_TRUE(run["reused_from"].is_number());
  EXPECT_TRUE(run["result"].is_object());
  EXPECT_EQ(h.service.run_series(run["id"], std::nullopt)["points"], 50);
}

TEST(ServiceQueue, SeriesDownsamplingKeepsTheEnds) {
  Harness h([](const Scene& s, std::uint64_t seed, const RunControl&) { return synthetic_result(s, seed, 101); });
  h.pool.start();
  const std::int64_t id = h.service.submit(sweep(1, 1, 1))["id"];
  ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 10.0));
  const std::int64_t run = h.service.sweep_runs(id)["runs"][0]["id"];
  const json all = h.service.run_series(run, std::nullopt);
  EXPECT_EQ(all["points"], 101);
  const json few = h.service.run_series(run, 11);
  ASSERT_EQ(few["points"], 11);
  EXPECT_EQ(few["total_points"], 101);
  EXPECT_EQ(few["time_s"][0], all["time_s"][0]);
  EXPECT_EQ(few["time_s"][10], all["time_s"][100]);
  EXPECT_EQ(few["phi"][5], all["phi"][50]) << "evenly spaced: every 10th sample";
  EXPECT_EQ(h.service.run_rdf(run)["r_m"].size(), 150u);
  EXPECT_THROW(h.service.run_series(999, std::nullopt), NotFound);
}

TEST(ServiceQueue, CancellingAFinishedSweepChangesNothing) {
  Harness h([](const Scene& s, std::uint64_t seed, const RunControl&) { return synthetic_result(s, seed); });
  h.pool.start();
  const std::int64_t id = h.service.submit(sweep(1, 4, 2))["id"];
  ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 30.0));
  const json answer = h.service.cancel(id);
  EXPECT_EQ(answer["cancelled_runs"], 0);
  EXPECT_EQ(answer["state"], "done");
  EXPECT_EQ(h.status(id)["state"], "done");
  EXPECT_EQ(h.status(id)["counts"]["done"], 8);
  EXPECT_THROW(h.service.cancel(id + 1), NotFound);
}

// Workers × threads above the cores would make a run's threads wait for each other's time
// slices at every meeting; the thread count changes no result, so the pool may lower it.
TEST(ServiceQueue, RunsGetAtMostTheirShareOfTheCores) {
  struct Case {
    int workers, cores, asked, expected;
  };
  for (const Case c : {Case{2, 2, 2, 1}, Case{1, 2, 2, 2}, Case{1, 8, 3, 3}, Case{3, 8, 4, 2}, Case{4, 2, 1, 1}}) {
    SCOPED_TRACE("workers " + std::to_string(c.workers) + ", cores " + std::to_string(c.cores) + ", threads " +
                 std::to_string(c.asked));
    std::mutex mutex;
    std::vector<int> given;
    Harness h(
        [&](const Scene& s, std::uint64_t seed, const RunControl&) {
          std::lock_guard lock(mutex);
          given.push_back(s.threads);
          return synthetic_result(s, seed);
        },
        c.workers, 30.0, 0.1, c.cores);
    h.pool.start();
    json spec = sweep(1, 1, 3);
    spec["scene"]["threads"] = c.asked;
    const std::int64_t id = h.service.submit(spec)["id"];
    ASSERT_TRUE(wait_until([&] { return h.finished(id); }, 30.0));
    EXPECT_EQ(h.status(id)["counts"]["done"], 3);
    std::lock_guard lock(mutex);
    EXPECT_EQ(given, std::vector<int>(3, c.expected));
  }
}

// The cores a pool shares by default are the process's affinity mask (a Slurm task's CPUs).
TEST(ServiceQueue, TheCoresAreThoseOfTheAffinityMask) {
  cpu_set_t all;
  ASSERT_EQ(sched_getaffinity(0, sizeof all, &all), 0);
  EXPECT_LE(usable_cores(), CPU_COUNT(&all));  // a CPU quota may narrow it (test_cores.cpp)
  int first = 0;
  while (!CPU_ISSET(first, &all)) ++first;
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(first, &one);
  ASSERT_EQ(sched_setaffinity(0, sizeof one, &one), 0);
  const int narrowed = usable_cores();
  Harness h([](const Scene& s, std::uint64_t seed, const RunControl&) { return synthetic_result(s, seed); }, 1);
  const int threads = h.pool.threads_per_run();
  ASSERT_EQ(sched_setaffinity(0, sizeof all, &all), 0);
  EXPECT_EQ(narrowed, 1);
  EXPECT_EQ(threads, 1);
}

}  // namespace
}  // namespace granpack::service
