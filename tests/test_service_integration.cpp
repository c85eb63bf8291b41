// The real `granpack` binary: a server on a free loopback port with a temporary database,
// followed by the client to the end of a small sweep of real (tiny) simulations; the server
// killed with SIGKILL mid-sweep and restarted; a remote worker killed mid-run; client errors.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <utility>

#include "api_client.hpp"
#include "service_test_support.hpp"

namespace granpack::service {
namespace {

using nlohmann::json;
using testing::TempDir;
using testing::wait_until;

const std::string kBinary = GRANPACK_BINARY;

// A child process running the granpack binary; stdout and stderr go to files.
class Child {
 public:
  Child(const std::vector<std::string>& args, const std::string& out_file, const std::string& err_file) {
    pid_ = fork();
    if (pid_ == 0) {
      const int out = ::open(out_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int err = ::open(err_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(out, STDOUT_FILENO);
      dup2(err, STDERR_FILENO);
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(kBinary.c_str()));
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(kBinary.c_str(), argv.data());
      _exit(127);
    }
  }
  ~Child() {
    if (running()) kill(SIGKILL);
    wait();
  }
  void kill(int signal) {
    if (pid_ > 0) ::kill(pid_, signal);
  }
  bool running() {
    if (pid_ <= 0 || status_) return false;
    int s = 0;
    if (waitpid(pid_, &s, WNOHANG) == pid_) {
      status_ = s;
      return false;
    }
    return true;
  }
  // Exit code, or 128 + signal; waits up to `seconds`, then kills.
  int wait(double seconds = 60.0) {
    if (pid_ <= 0) return -1;
    if (!status_) {
      if (!wait_until([&] { return !running(); }, seconds)) {
        ::kill(pid_, SIGKILL);
        int s = 0;
        waitpid(pid_, &s, 0);
        status_ = s;
      }
    }
    return WIFEXITED(*status_) ? WEXITSTATUS(*status_) : 128 + WTERMSIG(*status_);
  }

 private:
  pid_t pid_ = -1;
  std::optional<int> status_;
};

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Output {
  int code;
  std::string out, err;
};

Output run_client(const TempDir& dir, const std::vector<std::string>& args, double seconds = 120.0) {
  static int counter = 0;
  const std::string out = dir.file("client" + std::to_string(counter) + ".out");
  const std::string err = dir.file("client" + std::to_string(counter++) + ".err");
  Child child(args, out, err);
  const int code = child.wait(seconds);
  return {code, read_file(out), read_file(err)};
}

// `granpack serve` on a free port (the server binds port 0 and reports it), or on `port`.
class ServerProcess {
 public:
  ServerProcess(const TempDir& dir, const std::string& db, const std::vector<std::string>& extra, int port = 0)
      : dir_(dir) {
    static int counter = 0;
    const std::string tag = std::to_string(counter++);
    const std::string port_file = dir.file("port" + tag);
    std::vector<std::string> args = {"serve", "--db", db, "--port", std::to_string(port), "--port-file", port_file,
                                     "--log-level", "warn"};
    args.insert(args.end(), extra.begin(), extra.end());
    log_ = dir.file("server" + tag + ".err");
    child_ = std::make_unique<Child>(args, dir.file("server" + tag + ".out"), log_);
    const bool up = wait_until([&] { return std::filesystem::exists(port_file); }, 20.0);
    EXPECT_TRUE(up) << read_file(log_);
    if (up) port_ = std::stoi(read_file(port_file));
    client_ = std::make_unique<ApiClient>(url(), 10.0);
  }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(port_); }
  int port() const { return port_; }
  ApiClient& api() { return *client_; }
  Child& process() { return *child_; }
  std::string log() const { return read_file(log_); }

 private:
  const TempDir& dir_;
  std::unique_ptr<Child> child_;
  std::unique_ptr<ApiClient> client_;
  std::string log_;
  int port_ = 0;
};

// Submits a sweep file with the client, follows it to its end (`status --watch`) and returns
// its id and its results as JSON (`results --format json`); an empty id where a step failed.
std::pair<std::string, json> submit_follow_and_read(const TempDir& dir, ServerProcess& server, const std::string& sweep) {
  const Output submitted = run_client(dir, {"submit", sweep, "--quiet", "--server", server.url()});
  EXPECT_EQ(submitted.code, 0) << submitted.err;
  if (submitted.code != 0) return {};
  const std::string id = std::to_string(std::stoll(submitted.out));
  const Output watched = run_client(dir, {"status", id, "--watch", "--interval", "0.2", "--server", server.url()});
  EXPECT_EQ(watched.code, 0) << watched.out << watched.err;
  const Output as_json = run_client(dir, {"results", id, "--format", "json", "--server", server.url()});
  EXPECT_EQ(as_json.code, 0) << as_json.err;
  if (watched.code != 0 || as_json.code != 0) return {};
  return {id, json::parse(as_json.out)};
}

// 2 (or 1) distributions × 4 ε × `realizations` tiny paper-fast runs of about a second each.
std::string write_sweep(const TempDir& dir, const std::string& name, int realizations, const std::string& time,
                        int n = 100, bool both_distributions = true) {
  const json distributions = both_distributions ? json{"gaussian", "uniform"} : json{"gaussian"};
  const json sweep = {
      {"name", name},
      {"scene", {{"preset", "paper-fast"}, {"n", n}, {"box", {{"lx", "30 um"}, {"ly", "30 um"}, {"lz", "40 um"}}}}},
      {"grid", {{"distributions", distributions}, {"epsilon", {"0 aJ", "2 aJ", "5 aJ", "10 aJ"}}, {"realizations", realizations}}},
      {"seed", 99},
      {"run", {{"time", time}}}};
  const std::string path = dir.file(name + ".json");
  std::ofstream(path) << sweep.dump(2);
  return path;
}

// Rows of RFC 4180 CSV. A quote may only open a field; anything else is reported as a failure.
std::vector<std::vector<std::string>> parse_csv(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> row;
  std::string field;
  bool quoted = false, was_quoted = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c != '"') field += c;
      else if (i + 1 < text.size() && text[i + 1] == '"') field += text[++i];
      else quoted = false;
    } else if (c == '"') {
      if (!field.empty() || was_quoted) ADD_FAILURE() << "a quote inside an unquoted field at offset " << i;
      quoted = was_quoted = true;
    } else if (c == ',' || c == '\n') {
      row.push_back(field);
      field.clear();
      was_quoted = false;
      if (c == '\n') rows.push_back(std::exchange(row, {}));
    } else {
      if (was_quoted) ADD_FAILURE() << "text after a closing quote at offset " << i;
      field += c;
    }
  }
  if (quoted || !row.empty() || !field.empty()) ADD_FAILURE() << "the CSV does not end with a complete row";
  return rows;
}

json runs_of(ApiClient& api, std::int64_t sweep) {
  return api.get("/v1/sweeps/" + std::to_string(sweep) + "/runs")["runs"];
}

TEST(ServiceIntegration, SubmitFollowWithTheClientAndReadResults) {
  TempDir dir("integration");
  ServerProcess server(dir, dir.file("a.db"), {"--workers", "2"});
  const std::string sweep = write_sweep(dir, "follow", 2, "0.5 ms");

  const Output submitted = run_client(dir, {"submit", sweep, "--quiet", "--server", server.url()});
  ASSERT_EQ(submitted.code, 0) << submitted.err;
  const std::int64_t id = std::stoll(submitted.out);

  const Output watched = run_client(dir, {"status", std::to_string(id), "--watch", "--interval", "0.3", "--server", server.url()});
  EXPECT_EQ(watched.code, 0) << watched.out << watched.err;
  EXPECT_NE(watched.out.find("16/16 done"), std::string::npos) << watched.out;
  EXPECT_NE(watched.out.find("sweep " + std::to_string(id) + " done"), std::string::npos) << watched.out;
  // With --json the watch prints the status document, a line each time it changes.
  const Output watched_json =
      run_client(dir, {"status", std::to_string(id), "--watch", "--json", "--interval", "0.3", "--server", server.url()});
  EXPECT_EQ(watched_json.code, 0) << watched_json.err;
  std::istringstream json_lines(watched_json.out);
  std::string last_line;
  for (std::string line; std::getline(json_lines, line); last_line = line)
    EXPECT_TRUE(json::accept(line)) << line;
  ASSERT_TRUE(json::accept(last_line)) << watched_json.out;
  EXPECT_EQ(json::parse(last_line)["state"], "done");
  // --quiet --wait: the id only, the outcome in the exit code.
  const Output quiet_wait = run_client(dir, {"submit", sweep, "--quiet", "--wait", "--interval", "0.3", "--server", server.url()});
  EXPECT_EQ(quiet_wait.code, 0) << quiet_wait.err;
  EXPECT_EQ(quiet_wait.out, std::to_string(id + 1) + "\n");

  const Output as_json = run_client(dir, {"results", std::to_string(id), "--format", "json", "--server", server.url()});
  ASSERT_EQ(as_json.code, 0) << as_json.err;
  const json results = json::parse(as_json.out);
  EXPECT_TRUE(results["complete"].get<bool>());
  ASSERT_EQ(results["cells"].size(), 8u);

  // Each cell's mean is the mean of its runs' own final φ, read one by one.
  std::map<std::pair<std::string, double>, std::vector<double>> phi_by_cell;
  std::map<std::pair<std::string, double>, int> settled_by_cell;
  for (const auto& run : runs_of(server.api(), id)) {
    const json detail = server.api().get("/v1/runs/" + std::to_string(run["id"].get<std::int64_t>()));
    EXPECT_EQ(detail["state"], "done");
    EXPECT_EQ(detail["attempts"], 1);
    EXPECT_EQ(detail["provenance"]["engine_version"], server.api().get("/v1/health")["engine_version"]);
    EXPECT_FALSE(detail["provenance"]["host"].get<std::string>().empty());
    EXPECT_GT(detail["timings"]["wall_seconds"].get<double>(), 0.0);
    EXPECT_GT(detail["timings"]["steps"].get<std::int64_t>(), 0);
    const double phi = detail["result"]["phi_final"];
    EXPECT_GT(phi, 0.0);
    EXPECT_LT(phi, 1.0);
    phi_by_cell[{detail["distribution"], detail["epsilon_J"]}].push_back(phi);
    settled_by_cell[{detail["distribution"], detail["epsilon_J"]}] += detail["result"]["settled"].get<bool>() ? 1 : 0;
    const json series = server.api().get("/v1/runs/" + std::to_string(run["id"].get<std::int64_t>()) + "/series?max_points=10");
    EXPECT_GE(series["points"].get<int>(), 2);
    EXPECT_LE(series["points"].get<int>(), 10);
    const json rdf = server.api().get("/v1/runs/" + std::to_string(run["id"].get<std::int64_t>()) + "/rdf");
    EXPECT_EQ(rdf["r_m"].size(), 150u);
  }
  for (const auto& c : results["cells"]) {
    EXPECT_EQ(c["n"], 2);
    const auto& phis = phi_by_cell[{c["distribution"], c["epsilon_J"]}];
    ASSERT_EQ(phis.size(), 2u);
    EXPECT_NEAR(c["phi_final"]["mean"].get<double>(), (phis[0] + phis[1]) / 2, 1e-12);
    EXPECT_NEAR(c["phi_final"]["std_error"].get<double>(), std::abs(phis[0] - phis[1]) / 2, 1e-12);
    EXPECT_GT(c["phi_initial_mean"].get<double>(), 0.1);
    EXPECT_GE(c["z_final"]["mean"].get<double>(), 0.0);
    // These runs are of fixed length: no settle criterion, so no count of settled runs.
    EXPECT_TRUE(c["settled"].is_null()) << c.dump();
    EXPECT_EQ((settled_by_cell[{c["distribution"], c["epsilon_J"]}]), 0);
  }
  ASSERT_EQ(results["fits"].size(), 2u);
  for (const auto& f : results["fits"]) {
    EXPECT_EQ(f["points"], 8);
    EXPECT_EQ(f["distinct_epsilon"], 4);
    if (f["ok"].get<bool>()) {
      EXPECT_TRUE(f["phi_max"].is_number());
      EXPECT_TRUE(f["phi_max_err"].is_number());
      EXPECT_TRUE(f["r_squared"].is_number());
    } else {
      EXPECT_FALSE(f["message"].get<std::string>().empty()) << "a failed fit says why";
    }
  }

  const Output csv = run_client(dir, {"results", std::to_string(id), "--format", "csv", "--server", server.url()});
  EXPECT_EQ(csv.code, 0);
  EXPECT_EQ(std::count(csv.out.begin(), csv.out.end(), '\n'), 9) << csv.out;
  const Output table = run_client(dir, {"results", std::to_string(id), "--server", server.url()});
  EXPECT_EQ(table.code, 0);
  EXPECT_NE(table.out.find("gaussian"), std::string::npos);
  EXPECT_NE(table.out.find("phi_max"), std::string::npos) << table.out;

  // The same sweep again: every run's parameters hash to a done run, nothing is simulated.
  const Output again = run_client(dir, {"submit", sweep, "--wait", "--server", server.url()});
  EXPECT_EQ(again.code, 0) << again.err;
  EXPECT_NE(again.out.find("16 reused"), std::string::npos) << again.out;
  EXPECT_NE(again.out.find("phi_max"), std::string::npos) << again.out;

  // Cancelling it now changes nothing, and says so.
  const Output late = run_client(dir, {"cancel", std::to_string(id), "--server", server.url()});
  EXPECT_EQ(late.code, 0) << late.err;
  EXPECT_NE(late.out.find("sweep " + std::to_string(id) + " already done, nothing to cancel"), std::string::npos) << late.out;
  EXPECT_EQ(run_client(dir, {"status", std::to_string(id), "--watch", "--server", server.url()}).code, 0);

  server.process().kill(SIGTERM);
  EXPECT_EQ(server.process().wait(20.0), 0) << server.log();
}

// With one realization per cell the client shows no standard error: "-" in the table, an
// empty CSV field, null in the JSON (never a made-up 0).
TEST(ServiceIntegration, OneRealizationPerCellShowsNoStandardError) {
  TempDir dir("integration");
  ServerProcess server(dir, dir.file("n1.db"), {"--workers", "2"});
  const auto [id, results] = submit_follow_and_read(dir, server, write_sweep(dir, "single", 1, "0.2 ms", 100, false));
  ASSERT_FALSE(id.empty());
  ASSERT_EQ(results["cells"].size(), 4u);
  for (const auto& c : results["cells"]) {
    EXPECT_EQ(c["n"], 1);
    EXPECT_TRUE(c["phi_final"]["mean"].is_number());
    EXPECT_TRUE(c["phi_final"]["std_error"].is_null()) << c.dump();
    EXPECT_TRUE(c["phi_final"]["std_dev"].is_null()) << c.dump();
    EXPECT_TRUE(c["z_final"]["std_error"].is_null()) << c.dump();
  }

  const Output table = run_client(dir, {"results", id, "--server", server.url()});
  ASSERT_EQ(table.code, 0) << table.err;
  std::istringstream lines(table.out);
  int cell_lines = 0;
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("gaussian ", 0) != 0) continue;
    ++cell_lines;
    // phi and z: a mean, then "± -".
    std::size_t dashes = 0;
    for (std::size_t at = line.find("± -"); at != std::string::npos; at = line.find("± -", at + 1)) ++dashes;
    EXPECT_EQ(dashes, 2u) << line;
  }
  EXPECT_EQ(cell_lines, 4) << table.out;

  const Output csv = run_client(dir, {"results", id, "--format", "csv", "--server", server.url()});
  ASSERT_EQ(csv.code, 0) << csv.err;
  const auto rows = parse_csv(csv.out);
  ASSERT_EQ(rows.size(), 5u) << csv.out;
  EXPECT_EQ(rows[0], (std::vector<std::string>{"distribution", "epsilon_J", "n", "phi_final_mean",
                                               "phi_final_std_error", "z_final_mean", "z_final_std_error",
                                               "phi_initial_mean", "n_settled"}));
  for (std::size_t k = 1; k < rows.size(); ++k) {
    const auto& fields = rows[k];
    ASSERT_EQ(fields.size(), 9u) << csv.out;
    EXPECT_EQ(fields[2], "1") << csv.out;
    EXPECT_FALSE(fields[3].empty()) << csv.out;
    EXPECT_TRUE(fields[4].empty()) << csv.out;
    EXPECT_FALSE(fields[5].empty()) << csv.out;
    EXPECT_TRUE(fields[6].empty()) << csv.out;
    EXPECT_TRUE(fields[8].empty()) << "runs of fixed length have no settle criterion\n" << csv.out;
  }
}

// Labels are shown in tables and terminals: a line break or another control character in
// one is refused at submission; commas and quotes are quoted in the CSV.
TEST(ServiceIntegration, CsvQuotesLabelsWithCommasAndQuotes) {
  TempDir dir("integration");
  ServerProcess server(dir, dir.file("csv.db"), {"--workers", "0"});
  const json broken = {{"name", "labels"},
                       {"scene", {{"preset", "paper-fast"}, {"n", 100}}},
                       {"grid", {{"distributions", {{{"label", "two\nlines"}, {"type", "gaussian"}}}},
                                 {"epsilon", {"0 aJ"}},
                                 {"realizations", 1}}}};
  const ApiResponse refused = server.api().request("POST", "/v1/sweeps", broken);
  EXPECT_EQ(refused.status, 400) << refused.body.dump();
  EXPECT_EQ(refused.body.value("field", std::string()), "grid.distributions[0].label") << refused.body.dump();
  const std::vector<std::string> labels = {"plain", "wide, \"gaussian\"", "semi;colon", "\"quoted\""};
  json distributions = json::array();
  for (const auto& label : labels) distributions.push_back({{"label", label}, {"type", "gaussian"}});
  const json sweep = {{"name", "labels"},
                      {"scene", {{"preset", "paper-fast"}, {"n", 100}}},
                      {"grid", {{"distributions", distributions}, {"epsilon", {"0 aJ", "5 aJ"}}, {"realizations", 1}}}};
  const std::int64_t id = server.api().post("/v1/sweeps", sweep)["id"];

  const Output csv = run_client(dir, {"results", std::to_string(id), "--format", "csv", "--server", server.url()});
  ASSERT_EQ(csv.code, 0) << csv.err;
  const auto rows = parse_csv(csv.out);
  ASSERT_EQ(rows.size(), 1 + labels.size() * 2) << csv.out;
  for (std::size_t k = 0; k < rows.size(); ++k) {
    EXPECT_EQ(rows[k].size(), 9u) << "row " << k << "\n" << csv.out;
    if (k > 0 && !rows[k].empty()) {
      EXPECT_EQ(rows[k][0], labels[(k - 1) / 2]) << "row " << k;
    }
  }
}

// Runs until settled that reach their max_time first are counted as not settled, in every
// format: JSON settled 0, CSV n_settled 0, the table's column and the line under it.
TEST(ServiceIntegration, RunsThatStopAtTheirMaxTimeAreCountedAsNotSettled) {
  TempDir dir("integration");
  ServerProcess server(dir, dir.file("unsettled.db"), {"--workers", "2"});
  const json sweep = {
      {"name", "unsettled"},
      {"scene", {{"preset", "paper-fast"}, {"n", 100}, {"box", {{"lx", "30 um"}, {"ly", "30 um"}, {"lz", "40 um"}}}}},
      {"grid", {{"distributions", {"gaussian"}}, {"epsilon", {"0 aJ", "2 aJ", "5 aJ", "10 aJ"}}, {"realizations", 1}}},
      {"seed", 5},
      {"run", {{"until_settled", {{"min_time", "0.1 ms"}, {"window", "0.05 ms"}, {"max_time", "0.2 ms"}}}}}};
  const std::string path = dir.file("unsettled.json");
  std::ofstream(path) << sweep.dump(2);
  const auto [id, results] = submit_follow_and_read(dir, server, path);
  ASSERT_FALSE(id.empty());
  ASSERT_EQ(results["cells"].size(), 4u);
  for (const auto& c : results["cells"]) EXPECT_EQ(c["settled"], 0) << c.dump();
  const Output table = run_client(dir, {"results", id, "--server", server.url()});
  ASSERT_EQ(table.code, 0) << table.err;
  EXPECT_NE(table.out.find("4 of 4 runs until settled stopped at their max_time"), std::string::npos) << table.out;
  const Output csv = run_client(dir, {"results", id, "--format", "csv", "--server", server.url()});
  ASSERT_EQ(csv.code, 0) << csv.err;
  const auto rows = parse_csv(csv.out);
  ASSERT_EQ(rows.size(), 5u) << csv.out;
  for (std::size_t k = 1; k < rows.size(); ++k) EXPECT_EQ(rows[k].back(), "0") << csv.out;
}

TEST(ServiceIntegration, KilledServerRestartsAndFinishesWithNoRunLostOrRunTwice) {
  TempDir dir("integration");
  const std::string db = dir.file("k.db");
  auto server = std::make_unique<ServerProcess>(dir, db, std::vector<std::string>{"--workers", "2", "--lease", "5"});
  const int port = server->port();
  const std::string sweep = write_sweep(dir, "kill", 2, "1 ms");
  const std::int64_t id = server->api().post("/v1/sweeps", json::parse(read_file(sweep)))["id"];

  // A client follows the sweep across the outage.
  Child watcher({"status", std::to_string(id), "--watch", "--interval", "0.3", "--server", server->url()},
                dir.file("watch.out"), dir.file("watch.err"));

  ASSERT_TRUE(wait_until(
      [&] {
        const json s = server->api().get("/v1/sweeps/" + std::to_string(id));
        return s["counts"]["done"].get<int>() >= 3 && s["counts"]["running"].get<int>() >= 1;
      },
      60.0));
  std::map<std::int64_t, json> done_before;
  for (const auto& r : runs_of(server->api(), id)) {
    if (r["state"] == "done") done_before[r["id"]] = server->api().get("/v1/runs/" + std::to_string(r["id"].get<std::int64_t>()));
  }
  server->process().kill(SIGKILL);
  EXPECT_EQ(server->process().wait(10.0), 128 + SIGKILL);

  server = std::make_unique<ServerProcess>(dir, db, std::vector<std::string>{"--workers", "2", "--lease", "5"}, port);
  ASSERT_EQ(server->port(), port);
  EXPECT_EQ(watcher.wait(120.0), 0) << read_file(dir.file("watch.out")) << read_file(dir.file("watch.err"));
  EXPECT_NE(read_file(dir.file("watch.out")).find("16/16 done"), std::string::npos);

  const json s = server->api().get("/v1/sweeps/" + std::to_string(id));
  EXPECT_EQ(s["state"], "done");
  EXPECT_EQ(s["counts"]["done"], 16) << "no run lost";
  int charged_twice = 0;
  for (const auto& r : runs_of(server->api(), id)) {
    const std::int64_t run = r["id"];
    const json detail = server->api().get("/v1/runs/" + std::to_string(run));
    EXPECT_TRUE(detail["result"].is_object());
    EXPECT_LE(detail["attempts"].get<int>(), 2);
    if (detail["attempts"] == 2) ++charged_twice;
    if (done_before.count(run)) {
      // Done before the kill: not run again, its stored result untouched.
      EXPECT_EQ(detail["attempts"], 1);
      EXPECT_EQ(detail["result"], done_before[run]["result"]);
      EXPECT_EQ(detail["timings"]["finished_at"], done_before[run]["timings"]["finished_at"]);
    }
  }
  EXPECT_GE(charged_twice, 1) << "the runs in flight at the kill were leased again";
  EXPECT_LE(charged_twice, 2) << "only the two in flight";
  const json results = server->api().get("/v1/sweeps/" + std::to_string(id) + "/results");
  for (const auto& c : results["cells"]) EXPECT_EQ(c["n"], 2);
}

TEST(ServiceIntegration, RemoteWorkerKilledMidRunHasItsRunLeasedAgain) {
  TempDir dir("integration");
  ServerProcess server(dir, dir.file("w.db"), {"--workers", "0", "--lease", "2"});
  const std::string sweep = write_sweep(dir, "remote", 1, "1.5 ms", 150, false);
  const std::int64_t id = server.api().post("/v1/sweeps", json::parse(read_file(sweep)))["id"];

  Child victim({"worker", "--server", server.url(), "--name", "victim", "--heartbeat", "0.2", "--log-level", "warn"},
               dir.file("victim.out"), dir.file("victim.err"));
  std::int64_t orphan = 0;
  ASSERT_TRUE(wait_until(
      [&] {
        const json status = server.api().get("/v1/sweeps/" + std::to_string(id));
        for (const auto& r : status["running"]) {
          // Well before its end: the ε = 0 runs take ~0.1 s, about the progress interval, and
          // one first seen near its end could finish before the kill lands.
          const double progress = r["progress"].get<double>();
          if (r["worker"] == "victim-0" && progress > 0.05 && progress < 0.5) {
            orphan = r["id"];
            return true;
          }
        }
        return false;
      },
      60.0))
      << server.api().get("/v1/sweeps/" + std::to_string(id)).dump() << read_file(dir.file("victim.out"))
      << read_file(dir.file("victim.err"));
  victim.kill(SIGKILL);
  EXPECT_EQ(victim.wait(10.0), 128 + SIGKILL);

  const Output rescuer = run_client(
      dir, {"worker", "--server", server.url(), "--name", "rescuer", "--heartbeat", "0.2", "--exit-when-idle", "3",
            "--log-level", "warn"},
      180.0);
  EXPECT_EQ(rescuer.code, 0) << rescuer.err;
  const json detail = server.api().get("/v1/runs/" + std::to_string(orphan));
  EXPECT_EQ(detail["state"], "done");
  EXPECT_EQ(detail["attempts"], 2);
  EXPECT_EQ(detail["provenance"]["worker"], "rescuer-0");
  const json s = server.api().get("/v1/sweeps/" + std::to_string(id));
  EXPECT_EQ(s["state"], "done");
  EXPECT_EQ(s["counts"]["done"], 4);
}

TEST(ServiceIntegration, CancelFromTheClientStopsTheSweep) {
  TempDir dir("integration");
  ServerProcess server(dir, dir.file("c.db"), {"--workers", "2", "--heartbeat", "0.2"});
  const std::string sweep = write_sweep(dir, "cancel", 3, "20 ms");
  const std::int64_t id = server.api().post("/v1/sweeps", json::parse(read_file(sweep)))["id"];
  ASSERT_TRUE(wait_until([&] { return server.api().get("/v1/sweeps/" + std::to_string(id))["counts"]["running"] == 2; }, 30.0));
  const Output cancelled = run_client(dir, {"cancel", std::to_string(id), "--server", server.url()});
  EXPECT_EQ(cancelled.code, 0) << cancelled.err;
  EXPECT_NE(cancelled.out.find("cancelled: 24 run(s) stopped or dropped"), std::string::npos) << cancelled.out;
  const Output again = run_client(dir, {"cancel", std::to_string(id), "--server", server.url()});
  EXPECT_NE(again.out.find("already cancelled, nothing to cancel"), std::string::npos) << again.out;
  const json s = server.api().get("/v1/sweeps/" + std::to_string(id));
  EXPECT_EQ(s["state"], "cancelled");
  EXPECT_EQ(s["counts"]["cancelled"], 24);
  // The engine sees its cancel flag at the next heartbeat; the workers are free again.
  EXPECT_TRUE(wait_until([&] { return server.api().get("/v1/health")["workers_busy"] == 0; }, 10.0));
  const Output status = run_client(dir, {"status", std::to_string(id), "--watch", "--server", server.url()});
  EXPECT_EQ(status.code, 1) << "a cancelled sweep is not a success";
}

TEST(ServiceIntegration, ClientErrorsAreOneLineAndNonZero) {
  TempDir dir("integration");
  const auto one_line = [](const std::string& s) { return std::count(s.begin(), s.end(), '\n') == 1; };

  // Nothing listens on a port that was just free.
  const Output unreachable = run_client(dir, {"status", "1", "--server", "http://127.0.0.1:1"});
  EXPECT_EQ(unreachable.code, 1);
  EXPECT_TRUE(one_line(unreachable.err)) << unreachable.err;
  EXPECT_NE(unreachable.err.find("cannot reach"), std::string::npos) << unreachable.err;
  // An option's value missing before the next option is a bad argument, not a value.
  const Output swallowed = run_client(dir, {"results", "1", "--format", "--server", "http://127.0.0.1:1"});
  EXPECT_EQ(swallowed.code, 2);
  EXPECT_NE(swallowed.err.find("--format needs a value"), std::string::npos) << swallowed.err;
  // Following a sweep on a server that never answered: the same line at once, no 60 s wait
  // (that is for a server that answered and then stopped, e.g. restarting).
  const auto watch_started = std::chrono::steady_clock::now();
  const Output watched = run_client(dir, {"status", "1", "--watch", "--server", "http://127.0.0.1:1"});
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - watch_started).count(), 30.0);
  EXPECT_EQ(watched.code, 1);
  EXPECT_TRUE(one_line(watched.err)) << watched.err;
  EXPECT_NE(watched.err.find("cannot reach"), std::string::npos) << watched.err;

  ServerProcess server(dir, dir.file("e.db"), {"--workers", "0"});
  const Output unknown = run_client(dir, {"results", "999", "--server", server.url()});
  EXPECT_EQ(unknown.code, 2);
  EXPECT_TRUE(one_line(unknown.err)) << unknown.err;
  EXPECT_NE(unknown.err.find("no sweep 999"), std::string::npos) << unknown.err;

  const std::string bad = dir.file("bad.json");
  std::ofstream(bad) << R"({"preset": "paper-fast", "grid": {"distributions": ["gaussian"], "epsilon": [], "realizations": 1}})";
  const Output invalid = run_client(dir, {"submit", bad, "--server", server.url()});
  EXPECT_EQ(invalid.code, 2);
  EXPECT_TRUE(one_line(invalid.err)) << invalid.err;
  EXPECT_NE(invalid.err.find("grid.epsilon"), std::string::npos) << invalid.err;

  const Output format = run_client(dir, {"results", "1", "--format", "xml", "--server", server.url()});
  EXPECT_EQ(format.code, 2);
  EXPECT_TRUE(one_line(format.err)) << format.err;
  const Output missing = run_client(dir, {"submit", dir.file("none.json"), "--server", server.url()});
  EXPECT_EQ(missing.code, 2);
  EXPECT_TRUE(one_line(missing.err)) << missing.err;
  EXPECT_TRUE(server.api().get("/v1/sweeps")["sweeps"].empty());

  // A port file that cannot be written is refused before anything is served (it aborted the
  // server once it was listening); so is a database name that is no file.
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"serve", "--db", dir.file("p.db"), "--port", "0", "--workers", "0", "--port-file",
                                 dir.file("no/such/folder/port")},
        std::vector<std::string>{"serve", "--db", ":memory:", "--port", "0", "--workers", "0"}}) {
    const Output refused = run_client(dir, args, 20.0);
    EXPECT_NE(refused.code, 0) << args.back();
    EXPECT_TRUE(one_line(refused.err)) << refused.err;
    EXPECT_EQ(refused.err.find("terminate"), std::string::npos) << refused.err;
  }
  EXPECT_FALSE(std::filesystem::exists(dir.file("p.db"))) << "nothing was opened";
}

TEST(ServiceIntegration, EmbeddedDemoSweepIsTheExampleFile) {
  TempDir dir("integration");
  const Output printed = run_client(dir, {"demo", "--print-sweep"});
  ASSERT_EQ(printed.code, 0);
  EXPECT_EQ(json::parse(printed.out), json::parse(read_file(std::string(GRANPACK_EXAMPLES_DIR) + "/demo-sweep.json")));
}

}  // namespace
}  // namespace granpack::service
