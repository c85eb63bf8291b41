// The store: migrations, the queue's SQL (claims, leases, retries, cancel, reuse) and the
// all-or-nothing storing of a result.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <fstream>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#include "aggregate.hpp"
#include "migrations.hpp"
#include "service_test_support.hpp"
#include "granpack/sha256.hpp"
#include "sqlite_db.hpp"
#include "store.hpp"

namespace granpack::service {
namespace {

using testing::TempDir;

NewSweep small_sweep(int runs, int max_attempts = 2, const std::string& hash_tag = "a") {
  NewSweep s;
  s.name = "t";
  s.spec_json = "{}";
  s.sweep_seed = 7;
  s.max_attempts = max_attempts;
  for (int i = 0; i < runs; ++i) {
    NewRun r;
    r.distribution = "gaussian";
    r.distribution_index = 0;
    r.epsilon = 1e-18 * i;
    r.epsilon_index = i;
    r.realization = 0;
    r.seed = 0xffffffffffffff00ULL + static_cast<std::uint64_t>(i);  // above 2^63: stored by two's complement
    r.scene_json = "{\"n\": 10}";
    r.param_hash = hash_tag + std::to_string(i);
    s.runs.push_back(r);
  }
  return s;
}

StoredResult stored_result_from_synthetic(double phi) {
  StoredResult r;
  r.engine_version = "test";
  r.host = "h";
  r.worker = "w";
  r.phi_initial = 0.36;
  r.phi_final = phi;
  r.z_final = 4;
  r.series = {SeriesSample{0, 0.36, 0, 1e-18, 0}, SeriesSample{1e-3, phi, 4, 1e-21, 0}};
  r.rdf.r = {1e-7, 2e-7};
  r.rdf.g_paper = {0.5, 0.5};
  r.rdf.g_ideal = {1, 1};
  return r;
}

// Worker "w" claims the next queued run at time t and hands in `result` half a second later;
// returns the run's id.
std::int64_t complete_next(Store& store, double t, const StoredResult& result) {
  const auto claimed = store.claim("w", "h", t, 5.0);
  EXPECT_TRUE(claimed);
  if (!claimed) return 0;
  store.complete(claimed->run_id, "w", t + 0.5, result);
  return claimed->run_id;
}

TEST(ServiceSha256, KnownVectors) {
  // FIPS 180-4 examples (one block, two blocks) and the empty message; the 55/56/64-byte
  // digests (checked against Python's hashlib) straddle the padding boundaries.
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(sha256_hex(std::string(55, 'a')), "9f4390f8d30c2dd92ec9f095b65e2b9ae9b0a925a5258e241c9f1e910f734318");
  EXPECT_EQ(sha256_hex(std::string(56, 'a')), "b35439a4ac6f0948b6d6f9e3c6af0f5f590ce20f1bde7090ef7970686ec6738a");
  EXPECT_EQ(sha256_hex(std::string(64, 'a')), "ffe054fe7ae0cb6dc65c3af9b61d5209f439851db43d0ba5997337df154668eb");
}

TEST(ServiceMigrations, EmbeddedSqlMatchesSchemaFiles) {
  const std::filesystem::path dir = std::filesystem::path(GRANPACK_SCHEMA_DIR) / "migrations";
  std::set<std::string> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() == ".sql") files.insert(entry.path().filename().string());
  }
  ASSERT_EQ(files.size(), migrations().size()) << "every file in schema/migrations is embedded, and only those";
  int expected_version = 1;
  for (const auto& m : migrations()) {
    EXPECT_EQ(m.version, expected_version++) << m.name;
    ASSERT_TRUE(files.count(m.name)) << m.name;
    std::ifstream in(dir / m.name);
    std::stringstream text;
    text << in.rdbuf();
    EXPECT_EQ(text.str(), m.sql) << m.name << " differs from its copy in server/migrations.cpp";
    EXPECT_EQ(std::stoi(m.name.substr(0, 3)), m.version);
  }
}

TEST(ServiceMigrations, AppliedOnceAtOpenAndNewerDatabaseRefused) {
  TempDir dir("store");
  const std::string path = dir.file("s.db");
  { Store store(path); EXPECT_EQ(store.schema_version(), latest_schema_version()); }
  { Store again(path); EXPECT_EQ(again.schema_version(), latest_schema_version()); }
  {
    Database db(path);
    auto q = db.prepare("PRAGMA journal_mode");
    ASSERT_TRUE(q.step());
    EXPECT_EQ(q.column_text(0), "wal");
  }
  {
    Database db(path);
    db.exec("PRAGMA user_version = 999");
    db.exec("PRAGMA journal_mode = DELETE");
  }
  EXPECT_THROW(Store{path}, DatabaseError);
  // Refused as it was found: not switched to WAL.
  Database db(path);
  auto q = db.prepare("PRAGMA journal_mode");
  ASSERT_TRUE(q.step());
  EXPECT_EQ(q.column_text(0), "delete");
}

// What opening `path` as a Database throws, from a process that file permissions bind: this
// one, or, run as root (which they do not bind), a child turned into user nobody. "" when it
// opens; nullopt when no such process can be had.
std::optional<std::string> open_error_without_privileges(const std::string& path) {
  const auto attempt = [&]() -> std::string {
    try {
      Database db(path);
      return "";
    } catch (const DatabaseError& e) {
      return e.what();
    }
  };
  if (::geteuid() != 0) return attempt();
  int fds[2];
  if (::pipe(fds) != 0) return std::nullopt;
  const pid_t child = ::fork();
  if (child == 0) {
    ::close(fds[0]);
    std::string message = "\x01";  // cannot drop privileges
    if (::setgid(65534) == 0 && ::setuid(65534) == 0) message = attempt();
    (void)!::write(fds[1], message.data(), message.size());
    ::_exit(0);
  }
  ::close(fds[1]);
  std::string message;
  char buffer[512];
  ssize_t got;
  while ((got = ::read(fds[0], buffer, sizeof buffer)) > 0) message.append(buffer, static_cast<std::size_t>(got));
  ::close(fds[0]);
  int status = 0;
  ::waitpid(child, &status, 0);
  if (message == "\x01") return std::nullopt;
  return message;
}

TEST(ServiceStore, AReadOnlyDatabaseOrFolderIsRefusedSayingWhy) {
  TempDir dir("readonly");
  const std::string path = dir.file("r.db");
  { Store store(path); }
  // SQLite alone would open these and fail at the first write: "attempt to write a readonly database".
  ::chmod(dir.path().c_str(), 0777);
  ::chmod(path.c_str(), 0444);
  const auto file = open_error_without_privileges(path);
  if (!file) GTEST_SKIP() << "no unprivileged process to be had (setuid refused)";
  EXPECT_NE(file->find("read-only to this process"), std::string::npos) << *file;
  EXPECT_NE(file->find(path), std::string::npos) << *file;
  ::chmod(path.c_str(), 0666);
  std::filesystem::remove(path + "-wal");
  std::filesystem::remove(path + "-shm");
  ::chmod(dir.path().c_str(), 0755);
  const auto folder = open_error_without_privileges(path);
  ASSERT_TRUE(folder);
  EXPECT_NE(folder->find("is not writable, and SQLite makes its journal"), std::string::npos) << *folder;
  ::chmod(dir.path().c_str(), 0777);
  EXPECT_EQ(open_error_without_privileges(path), std::string()) << "writable again: it opens";
  ::chmod(dir.path().c_str(), 0755);
}

TEST(ServiceStore, ClaimsOldestFirstAndNeverTwice) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  const auto created = store.create_sweep(small_sweep(3), 100.0);
  EXPECT_EQ(created.runs, 3);
  EXPECT_EQ(created.reused, 0);
  const auto a = store.claim("w1", "h", 100.0, 10.0);
  const auto b = store.claim("w2", "h", 100.0, 10.0);
  ASSERT_TRUE(a && b);
  EXPECT_LT(a->run_id, b->run_id);
  EXPECT_EQ(a->attempt, 1);
  EXPECT_EQ(a->seed, 0xffffffffffffff00ULL);
  EXPECT_DOUBLE_EQ(a->lease_expires_at, 110.0);
  const auto row = store.run(a->run_id);
  ASSERT_TRUE(row);
  EXPECT_EQ(row->state, RunState::Running);
  EXPECT_EQ(row->lease_owner, "w1");
  ASSERT_TRUE(store.claim("w3", "h", 100.0, 10.0));
  EXPECT_FALSE(store.claim("w4", "h", 100.0, 10.0)) << "three runs, three claims";
}

TEST(ServiceStore, ConcurrentClaimsHandOutEachRunOnce) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(60), 0.0);
  std::mutex m;
  std::vector<std::int64_t> claimed;
  std::vector<std::thread> threads;
  for (int t = 0; t < 6; ++t) {
    // Not "w" + std::to_string(t): GCC 12 warns on that, a -Wrestrict false positive in its inlined string code.
    threads.emplace_back([&, worker = std::string("w").append(std::to_string(t))] {
      while (auto c = store.claim(worker, "h", 1.0, 100.0)) {
        std::lock_guard lock(m);
        claimed.push_back(c->run_id);
      }
    });
  }
  for (auto& t : threads) t.join();
  std::set<std::int64_t> unique(claimed.begin(), claimed.end());
  EXPECT_EQ(claimed.size(), 60u);
  EXPECT_EQ(unique.size(), 60u);
}

TEST(ServiceStore, HeartbeatRenewsOnlyTheOwnersLease) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(1), 0.0);
  const auto c = store.claim("w1", "h", 0.0, 10.0);
  ASSERT_TRUE(c);
  EXPECT_EQ(store.heartbeat(c->run_id, "w1", 8.0, 10.0, 0.4, 3.0), HeartbeatOutcome::Continue);
  EXPECT_EQ(store.run(c->run_id)->lease_expires_at, 18.0);
  EXPECT_DOUBLE_EQ(store.run(c->run_id)->progress, 0.4);
  EXPECT_EQ(store.heartbeat(c->run_id, "intruder", 9.0, 10.0, 0.9, 1.0), HeartbeatOutcome::Stop);
  EXPECT_DOUBLE_EQ(store.run(c->run_id)->progress, 0.4);
  EXPECT_EQ(store.heartbeat(424242, "w1", 9.0, 10.0, 0.5, 1.0), HeartbeatOutcome::NotFound);
  // Renewed at t = 8 for 10 s: not expired at 17, expired at 19.
  EXPECT_EQ(store.reap_expired(17.0).requeued, 0);
  EXPECT_EQ(store.reap_expired(19.0).requeued, 1);
}

TEST(ServiceStore, ExpiredLeasesRequeueUntilAttemptsRunOutThenFailWithLastError) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(1, /*max_attempts=*/2), 0.0);
  const auto first = store.claim("dead-1", "h", 0.0, 5.0);
  ASSERT_TRUE(first);
  // The claim itself puts expired leases back first, so a second worker gets the run.
  const auto second = store.claim("dead-2", "h", 6.0, 5.0);
  ASSERT_TRUE(second);
  EXPECT_EQ(second->run_id, first->run_id);
  EXPECT_EQ(second->attempt, 2);
  const ReapReport report = store.reap_expired(12.0);
  EXPECT_EQ(report.failed, 1);
  EXPECT_EQ(report.requeued, 0);
  const auto row = store.run(first->run_id);
  EXPECT_EQ(row->state, RunState::Failed);
  ASSERT_TRUE(row->last_error);
  EXPECT_NE(row->last_error->find("dead-2"), std::string::npos) << *row->last_error;
  EXPECT_NE(row->last_error->find("attempt 2 of 2"), std::string::npos) << *row->last_error;
  EXPECT_FALSE(store.claim("w", "h", 13.0, 5.0));
  EXPECT_TRUE(store.sweep(1)->finished_at) << "nothing left queued or running";
}

TEST(ServiceStore, ReportedFailuresRetryOnlyWhenRetryable) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(2, 3), 0.0);
  const auto a = store.claim("w", "h", 0.0, 5.0);
  EXPECT_EQ(store.fail(a->run_id, "w", 1.0, "out of memory", true), FailOutcome::Requeued);
  EXPECT_EQ(store.run(a->run_id)->state, RunState::Queued);
  EXPECT_EQ(store.run(a->run_id)->last_error, "out of memory");
  const auto again = store.claim("w", "h", 1.0, 5.0);
  ASSERT_EQ(again->run_id, a->run_id);
  EXPECT_EQ(store.fail(again->run_id, "w", 2.0, "simulation error: NaN", false), FailOutcome::Failed);
  EXPECT_EQ(store.run(a->run_id)->state, RunState::Failed);
  EXPECT_EQ(store.run(a->run_id)->last_error, "simulation error: NaN");
  EXPECT_EQ(store.fail(a->run_id, "w", 3.0, "again", true), FailOutcome::Ignored);
}

TEST(ServiceStore, ReleaseGivesTheLeaseBackWithoutChargingTheAttempt) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(1, 1), 0.0);
  const auto a = store.claim("w", "h", 0.0, 5.0);
  EXPECT_FALSE(store.release(a->run_id, "other", 1.0));
  EXPECT_TRUE(store.release(a->run_id, "w", 1.0));
  const auto row = store.run(a->run_id);
  EXPECT_EQ(row->state, RunState::Queued);
  EXPECT_EQ(row->attempts, 0);
  const auto b = store.claim("w2", "h", 2.0, 5.0);
  ASSERT_TRUE(b);
  EXPECT_EQ(b->attempt, 1) << "a single allowed attempt is still there";
}

TEST(ServiceStore, ResultStoredWithSeriesAndRdfAndOnlyOnce) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(1), 0.0);
  const auto a = store.claim("w", "h", 0.0, 5.0);
  EXPECT_EQ(store.complete(a->run_id, "w", 1.0, stored_result_from_synthetic(0.6)), CompleteOutcome::Stored);
  EXPECT_EQ(store.complete(a->run_id, "w", 2.0, stored_result_from_synthetic(0.7)), CompleteOutcome::AlreadyDone);
  const auto r = store.result(a->run_id, true);
  ASSERT_TRUE(r);
  EXPECT_DOUBLE_EQ(r->phi_final, 0.6) << "the repeated result changed nothing";
  EXPECT_EQ(r->series.size(), 2u);
  EXPECT_EQ(r->rdf.r.size(), 2u);
  const auto row = store.run(a->run_id);
  EXPECT_EQ(row->state, RunState::Done);
  EXPECT_FALSE(row->lease_owner);
  EXPECT_TRUE(store.sweep(1)->finished_at);
}

TEST(ServiceStore, ResultIsAllOrNothing) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(1), 0.0);
  const auto a = store.claim("w", "h", 0.0, 5.0);
  StoredResult broken = stored_result_from_synthetic(0.6);
  broken.rdf.g_ideal.pop_back();  // found only after the results and series rows were written
  EXPECT_THROW(store.complete(a->run_id, "w", 1.0, broken), std::invalid_argument);
  EXPECT_FALSE(store.result(a->run_id, false)) << "the results row was rolled back";
  EXPECT_TRUE(store.series(a->run_id).empty()) << "the series rows were rolled back";
  EXPECT_EQ(store.run(a->run_id)->state, RunState::Running);
  EXPECT_EQ(store.complete(a->run_id, "w", 2.0, stored_result_from_synthetic(0.6)), CompleteOutcome::Stored);
}

TEST(ServiceStore, LateResultFromAFormerLeaseHolderIsAcceptedOnce) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(1, 3), 0.0);
  const auto slow = store.claim("slow", "h", 0.0, 1.0);
  const auto fresh = store.claim("fresh", "h", 2.0, 10.0);  // slow's lease expired meanwhile
  ASSERT_TRUE(fresh);
  EXPECT_EQ(store.complete(slow->run_id, "slow", 3.0, stored_result_from_synthetic(0.6)), CompleteOutcome::Stored);
  EXPECT_EQ(store.heartbeat(fresh->run_id, "fresh", 4.0, 10.0, 0.5, 1.0), HeartbeatOutcome::Stop)
      << "the second holder is told to stop";
  EXPECT_EQ(store.complete(fresh->run_id, "fresh", 5.0, stored_result_from_synthetic(0.6)), CompleteOutcome::AlreadyDone);
}

TEST(ServiceStore, CancelStopsQueuedAndRunningRunsAndDiscardsTheirResults) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(3), 0.0);
  const std::int64_t done = complete_next(store, 0.0, stored_result_from_synthetic(0.6));
  const auto running = store.claim("w", "h", 1.0, 5.0);
  EXPECT_EQ(store.cancel_sweep(1, 2.0), 2);
  EXPECT_FALSE(store.cancel_sweep(99, 2.0));
  EXPECT_EQ(store.run(running->run_id)->state, RunState::Cancelled);
  EXPECT_EQ(store.heartbeat(running->run_id, "w", 2.5, 5.0, 0.5, 1.0), HeartbeatOutcome::Stop);
  EXPECT_EQ(store.complete(running->run_id, "w", 3.0, stored_result_from_synthetic(0.6)), CompleteOutcome::Discarded);
  EXPECT_EQ(store.run(done)->state, RunState::Done) << "finished work stays";
  const auto s = store.sweep(1);
  EXPECT_TRUE(s->cancelled);
  EXPECT_EQ(s->counts.cancelled, 2);
  EXPECT_EQ(s->counts.done, 1);
  EXPECT_FALSE(store.claim("w", "h", 4.0, 5.0));
}

TEST(ServiceStore, SameParametersReuseADoneResult) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(2), 0.0);
  const auto a = store.claim("w", "h", 0.0, 5.0);
  store.complete(a->run_id, "w", 1.0, stored_result_from_synthetic(0.6));
  // A second sweep with the same hashes: the done one is reused at once, the other queues.
  const auto second = store.create_sweep(small_sweep(2), 2.0);
  EXPECT_EQ(second.reused, 1);
  const auto runs = store.runs_of_sweep(second.id);
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].state, RunState::Done);
  EXPECT_EQ(runs[0].reused_from, a->run_id);
  EXPECT_EQ(runs[1].state, RunState::Queued);
  // When the first sweep's other run finishes, the queued twin is done too.
  const auto b = store.claim("w", "h", 3.0, 5.0);
  ASSERT_EQ(b->sweep_id, 1);
  store.complete(b->run_id, "w", 4.0, stored_result_from_synthetic(0.5));
  const auto twin = store.run(runs[1].id);
  EXPECT_EQ(twin->state, RunState::Done);
  EXPECT_EQ(twin->reused_from, b->run_id);
  EXPECT_TRUE(store.sweep(second.id)->finished_at);
  const auto points = store.done_points(second.id);
  ASSERT_EQ(points.size(), 2u);
  EXPECT_DOUBLE_EQ(points[1].phi_final, 0.5) << "a reused run reads its twin's result";
  EXPECT_FALSE(store.claim("w", "h", 5.0, 5.0)) << "nothing was run twice";
}

// A cell counts the runs that met their settle criterion: the others' φ and z are those at
// their max_time, which a reader of the means must be able to see. A run of fixed length has
// no criterion, and is not counted either way.
TEST(ServiceStore, ACellCountsItsSettledRuns) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  NewSweep sweep = small_sweep(4);
  for (int i = 0; i < 4; ++i) {
    sweep.runs[i].epsilon = 0;
    sweep.runs[i].epsilon_index = 0;
    sweep.runs[i].realization = i;
    sweep.runs[i].scene_json = i < 3 ? R"({"n": 10, "run": {"until_settled": {"max_time": 0.04}}})"
                                     : R"({"n": 10, "run": {"time": 0.001}})";
  }
  store.create_sweep(sweep, 0.0);
  for (const bool settled : {true, false, true, false}) {
    StoredResult r = stored_result_from_synthetic(0.6);
    r.settled = settled;
    complete_next(store, 1.0, r);
  }
  const auto points = store.done_points(1);
  ASSERT_EQ(points.size(), 4u);
  EXPECT_TRUE(points[0].settled);
  EXPECT_FALSE(points[1].settled);
  EXPECT_TRUE(points[2].settled);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(points[i].until_settled, i < 3) << i;
  GridAxis axis;
  axis.distributions = {"gaussian"};
  axis.epsilon = {0.0};
  const auto cells = aggregate_cells(axis, points);
  ASSERT_EQ(cells.size(), 1u);
  EXPECT_EQ(cells[0].phi_final.n, 4);
  EXPECT_EQ(cells[0].until_settled, 3);
  EXPECT_EQ(cells[0].settled, 2);
}

// A result of φ = 0 (an empty inner box, as a worker of an earlier version handed in) is a
// done run but no measurement: the cells and the fits leave it out.
TEST(ServiceStore, AResultOfAnEmptyInnerBoxIsLeftOutOfTheCells) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(2), 0.0);
  complete_next(store, 0.0, stored_result_from_synthetic(0.0));
  const std::int64_t measured = complete_next(store, 1.0, stored_result_from_synthetic(0.6));
  const auto points = store.done_points(1);
  ASSERT_EQ(points.size(), 1u);
  EXPECT_EQ(points[0].run_id, measured);
}

TEST(ServiceStore, RestartTakesBackLeasesOfFormerLocalWorkers) {
  TempDir dir("store");
  const std::string path = dir.file("s.db");
  {
    Store store(path);
    store.create_sweep(small_sweep(2, 3), 0.0);
    store.claim("local-oldhost-1-0", "h", 0.0, 1000.0);
    store.claim("remote-a", "h", 0.0, 1000.0);
  }
  Store reopened(path);
  EXPECT_EQ(reopened.expire_leases_with_prefix("local-", 10.0), 1);
  const auto runs = reopened.runs_of_sweep(1);
  EXPECT_EQ(runs[0].state, RunState::Queued);
  EXPECT_EQ(runs[0].attempts, 1);
  EXPECT_EQ(runs[1].state, RunState::Running) << "a remote worker's lease is still valid";
}

TEST(ServiceStore, LateResultOfAFailedRunDropsTheStoredFits) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(1, 1), 0.0);
  const auto a = store.claim("w", "h", 0.0, 1.0);
  EXPECT_EQ(store.reap_expired(2.0).failed, 1);
  ASSERT_TRUE(store.sweep(1)->finished_at);
  store.save_fits(1, {FitRow{}}, 2.5);
  EXPECT_EQ(store.complete(a->run_id, "w", 3.0, stored_result_from_synthetic(0.6)), CompleteOutcome::Stored);
  EXPECT_EQ(store.run(a->run_id)->state, RunState::Done);
  EXPECT_TRUE(store.fits(1).empty()) << "fits of the failed state are gone, to be computed again";
}

TEST(ServiceStore, FitsReplacedAsAWhole) {
  TempDir dir("store");
  Store store(dir.file("s.db"));
  store.create_sweep(small_sweep(1), 0.0);
  FitRow f;
  f.distribution = "gaussian";
  f.ok = true;
  f.phi_max = 0.6;
  store.save_fits(1, {f}, 1.0);
  f.phi_max = 0.7;
  store.save_fits(1, {f}, 2.0);
  const auto fits = store.fits(1);
  ASSERT_EQ(fits.size(), 1u);
  EXPECT_DOUBLE_EQ(fits[0].phi_max, 0.7);
}

}  // namespace
}  // namespace granpack::service
