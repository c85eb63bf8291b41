// The service's commands: serve, worker, submit, status, results, cancel, demo.
// Everything but serve/worker/demo's own server talks to a server through the /v1 JSON API.
#include <pthread.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cmath>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "api_client.hpp"
#include "commands.hpp"
#include "demo_sweep.hpp"
#include "granpack/cores.hpp"
#include "granpack/errors.hpp"
#include "granpack/input_file.hpp"
#include "granpack/simulation.hpp"
#include "granpack/units.hpp"
#include "server_app.hpp"
#include "worker.hpp"

namespace granpack::cli {

namespace fs = std::filesystem;

std::optional<double> number_in_range(const std::string& text, double lo, double hi) {
  try {
    std::size_t used = 0;
    const double v = std::stod(text, &used);
    if (used == text.size() && v >= lo && v <= hi) return v;
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

using nlohmann::json;
using service::ApiClient;
using service::ApiError;

namespace {

// ---- arguments

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct ParsedArgs {
  std::vector<std::string> positional;
  std::map<std::string, std::string> values;
  std::set<std::string> flags;
  bool has(const std::string& k) const { return values.count(k) > 0 || flags.count(k) > 0; }
  std::string value(const std::string& k, const std::string& fallback) const {
    const auto it = values.find(k);
    return it == values.end() ? fallback : it->second;
  }
};

ParsedArgs parse_args(const Args& args, const std::set<std::string>& with_value, const std::set<std::string>& flags) {
  ParsedArgs p;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a.size() > 1 && a[0] == '-') {
      std::string name = a, inline_value;
      const bool has_inline = a.rfind("--", 0) == 0 && a.find('=') != std::string::npos;
      if (has_inline) {
        name = a.substr(0, a.find('='));
        inline_value = a.substr(a.find('=') + 1);
      }
      if (with_value.count(name)) {
        if (has_inline) {
          p.values[name] = inline_value;
        } else {
          // The next option is not this one's value (`--format --server URL`).
          if (i + 1 >= args.size() || args[i + 1].rfind("--", 0) == 0) throw UsageError(name + " needs a value");
          p.values[name] = args[++i];
        }
      } else if (flags.count(name) && !has_inline) {
        p.flags.insert(name);
      } else {
        throw UsageError("unknown option " + name);
      }
    } else {
      p.positional.push_back(a);
    }
  }
  return p;
}

int int_option(const ParsedArgs& p, const std::string& name, int fallback, int lo, int hi) {
  if (!p.values.count(name)) return fallback;
  const std::string& text = p.values.at(name);
  try {
    std::size_t used = 0;
    const long v = std::stol(text, &used);
    if (used == text.size() && v >= lo && v <= hi) return static_cast<int>(v);
  } catch (const std::exception&) {
  }
  throw UsageError(name + " must be a whole number from " + std::to_string(lo) + " to " + std::to_string(hi) +
                   ", got '" + text + "'");
}

double seconds_option(const ParsedArgs& p, const std::string& name, double fallback, double lo, double hi) {
  if (!p.values.count(name)) return fallback;
  const std::string& text = p.values.at(name);
  if (const auto v = number_in_range(text, lo, hi)) return *v;
  throw UsageError(name + " must be a number of seconds from " + format_number(lo) + " to " + format_number(hi) +
                   ", got '" + text + "'");
}

std::int64_t id_argument(const ParsedArgs& p, const char* what) {
  if (p.positional.size() != 1) throw UsageError(std::string("expects one ") + what + " id");
  const std::string& text = p.positional[0];
  try {
    std::size_t used = 0;
    const long long v = std::stoll(text, &used);
    if (used == text.size() && v > 0) return v;
  } catch (const std::exception&) {
  }
  throw UsageError("'" + text + "' is not a " + what + " id (a positive whole number)");
}

int usage_error(const char* command, const std::string& message) {
  std::fprintf(stderr, "granpack %s: %s (try granpack %s --help)\n", command, message.c_str(), command);
  return 2;
}

// One line for any API failure; 2 when the request was at fault, 1 otherwise.
int api_error(const char* command, const ApiError& e) {
  std::fprintf(stderr, "granpack %s: %s\n", command, e.what());
  if (e.kind() == ApiError::Kind::Http && e.status() >= 400 && e.status() < 500) return 2;
  if (e.kind() == ApiError::Kind::BadAddress) return 2;
  return 1;
}

bool stdout_is_tty() { return isatty(STDOUT_FILENO) == 1; }

// ---- formatting

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  char buf[64];
  const long s = std::lround(seconds);
  if (s < 60) {
    std::snprintf(buf, sizeof buf, "%ld s", s);
  } else if (s < 3600) {
    std::snprintf(buf, sizeof buf, "%ldm %02lds", s / 60, s % 60);
  } else {
    std::snprintf(buf, sizeof buf, "%ldh %02ldm", s / 3600, (s % 3600) / 60);
  }
  return buf;
}

std::string bar(double fraction, int width) {
  fraction = std::clamp(std::isfinite(fraction) ? fraction : 0.0, 0.0, 1.0);
  const int filled = static_cast<int>(std::lround(fraction * width));
  std::string out(static_cast<std::size_t>(width) + 2, '.');
  out.front() = '[';
  out.back() = ']';
  std::fill_n(out.begin() + 1, filled, '#');
  return out;
}

struct EnergyUnit {
  const char* name;
  double joules;
};

EnergyUnit energy_unit_for(const json& cells) {
  double largest = 0;
  for (const auto& c : cells) largest = std::max(largest, c.value("epsilon_J", 0.0));
  if (largest < 1e-15) return {"aJ", 1e-18};
  if (largest < 1e-12) return {"fJ", 1e-15};
  return {"J", 1.0};
}

std::string number(const json& v, const char* format) {
  if (!v.is_number()) return "-";
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v.get<double>());
  return buf;
}

std::string counts_line(const json& s) {
  const json& c = s["counts"];
  std::ostringstream out;
  out << c.value("done", 0) << "/" << s.value("total", 0) << " done, " << c.value("running", 0) << " running, "
      << c.value("queued", 0) << " queued, " << c.value("failed", 0) << " failed, " << c.value("cancelled", 0)
      << " cancelled";
  if (s.value("reused", 0) > 0) out << " (" << s.value("reused", 0) << " reused)";
  return out.str();
}

std::string eta_text(const json& s) {
  if (s.contains("eta_seconds") && s["eta_seconds"].is_number()) return "ETA " + format_duration(s["eta_seconds"]);
  return "ETA ?";
}

// The one-line summary (a pipe, the demo, each watch step off a terminal).
std::string status_line(const json& s) {
  char pct[16];
  std::snprintf(pct, sizeof pct, "%3.0f%%", 100.0 * s.value("progress", 0.0));
  return "sweep " + std::to_string(s.value("id", 0)) + " " + s.value("state", std::string("?")) + " " +
         bar(s.value("progress", 0.0), 30) + " " + pct + "  " + counts_line(s) + "  " +
         (s.value("state", std::string()) == "running" || s.value("state", std::string()) == "queued"
              ? eta_text(s)
              : "elapsed " + format_duration(s.value("elapsed_seconds", 0.0)));
}

// The failed runs' lines of a status block, for a sweep's end.
std::vector<std::string> failed_lines(const json& s) {
  std::vector<std::string> lines;
  const json& failed = s.contains("failed") ? s["failed"] : json::array();
  for (const auto& f : failed) {
    lines.push_back("  run " + std::to_string(f.value("id", 0)) + " failed: " +
                    (f["error"].is_string() ? f["error"].get<std::string>() : std::string("?")));
  }
  return lines;
}

std::vector<std::string> status_block(const json& s) {
  std::vector<std::string> lines;
  lines.push_back("sweep " + std::to_string(s.value("id", 0)) + " \"" + s.value("name", std::string()) + "\"  " +
                  s.value("state", std::string("?")) + "  elapsed " + format_duration(s.value("elapsed_seconds", 0.0)) +
                  "  " + eta_text(s));
  char pct[16];
  std::snprintf(pct, sizeof pct, "%3.0f%%", 100.0 * s.value("progress", 0.0));
  lines.push_back(bar(s.value("progress", 0.0), 40) + " " + pct + "  " + counts_line(s));
  const json& running = s.contains("running") ? s["running"] : json::array();
  for (const auto& r : running) {
    char line[256];
    const double eps = r.value("epsilon_J", 0.0);
    std::snprintf(line, sizeof line, "  run %-6lld %-12s eps %-9s r%-3d %s %3.0f%%  %s",
                  static_cast<long long>(r.value("id", 0LL)), r.value("distribution", std::string()).c_str(),
                  (number(json(eps / 1e-18), "%g") + " aJ").c_str(), r.value("realization", 0),
                  bar(r.value("progress", 0.0), 20).c_str(), 100.0 * r.value("progress", 0.0),
                  r["worker"].is_string() ? r["worker"].get<std::string>().c_str() : "");
    lines.push_back(line);
  }
  for (std::string& line : failed_lines(s)) lines.push_back(std::move(line));
  return lines;
}

bool finished(const json& s) {
  const std::string state = s.value("state", std::string());
  return state == "done" || state == "failed" || state == "cancelled";
}

// How `watch` shows a sweep as it goes.
enum class WatchOutput {
  Block,      // a terminal: the status block redrawn in place; a pipe: a line when something changed
  OneLine,    // a terminal: one progress line redrawn; a pipe: as Block
  JsonLines,  // the API's status document, one line each time it changed (ETA and elapsed aside)
  Silent,     // nothing
};

// Follows a sweep until it finishes, showing it as `output` says. A server that stops
// answering is waited for up to `patience` seconds (it may be restarting); one that has not
// answered yet (`answered`: the caller has heard from it) is more likely a wrong address, and
// is reported at once.
json watch(ApiClient& client, std::int64_t id, double interval, WatchOutput output, bool answered,
           double patience = 60.0) {
  const bool one_line = output == WatchOutput::OneLine;
  const bool tty = stdout_is_tty() && (output == WatchOutput::Block || one_line);
  std::size_t drawn = 0;
  std::string last;
  auto unreachable_since = std::optional<std::chrono::steady_clock::time_point>();
  while (true) {
    json s;
    try {
      s = client.get("/v1/sweeps/" + std::to_string(id));
      unreachable_since.reset();
      answered = true;
    } catch (const ApiError& e) {
      if (e.kind() != ApiError::Kind::Unreachable || !answered) throw;
      const auto now = std::chrono::steady_clock::now();
      if (!unreachable_since) {
        unreachable_since = now;
        std::fprintf(stderr, "granpack: %s; waiting up to %.0f s for it\n", e.what(), patience);
      }
      if (std::chrono::duration<double>(now - *unreachable_since).count() > patience) throw;
      std::this_thread::sleep_for(std::chrono::duration<double>(interval));
      continue;
    }
    if (tty) {
      std::vector<std::string> lines = one_line ? std::vector<std::string>{status_line(s)} : status_block(s);
      if (one_line) {
        std::printf("\r\033[2K%s", lines[0].c_str());
      } else {
        if (drawn > 0) std::printf("\033[%zuA", drawn);
        for (const auto& l : lines) std::printf("\033[2K%s\n", l.c_str());
        // Lines left over from a taller block before.
        for (std::size_t k = lines.size(); k < drawn; ++k) std::printf("\033[2K\n");
        if (drawn > lines.size()) std::printf("\033[%zuA", drawn - lines.size());
        drawn = lines.size();
      }
    } else if (output != WatchOutput::Silent) {
      // ETA and elapsed change every time; print when the progress or counts do.
      const std::string key = counts_line(s) + number(s["progress"], "%.2f") + s.value("state", std::string());
      if (key != last) {
        std::printf("%s\n", output == WatchOutput::JsonLines ? s.dump().c_str() : status_line(s).c_str());
        last = key;
      }
    }
    std::fflush(stdout);
    if (finished(s)) {
      if (tty && one_line) std::printf("\n");
      return s;
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(interval));
  }
}

// `text` padded with spaces to `width` characters (printf pads bytes, and "±" is two).
std::string padded(const std::string& text, std::size_t width) {
  const auto chars = static_cast<std::size_t>(
      std::count_if(text.begin(), text.end(), [](char c) { return (static_cast<unsigned char>(c) & 0xC0) != 0x80; }));
  return chars < width ? text + std::string(width - chars, ' ') : text;
}

std::string results_table(const json& r) {
  std::ostringstream out;
  const json& cells = r["cells"];
  const EnergyUnit unit = energy_unit_for(cells);
  out << "sweep " << r.value("sweep_id", 0) << " \"" << r.value("name", std::string()) << "\": "
      << r.value("state", std::string()) << ", " << r.value("done_runs", 0) << "/" << r.value("total_runs", 0)
      << " runs done"
      << (r.value("complete", false) ? ""
          : r.value("final", false)  ? " (partial results: the sweep ended without the other runs)"
                                     : " (partial results)")
      << "\n\n";
  // Columns padded by characters (labels are any string); a long label widens its row only.
  char numbers[64];
  std::snprintf(numbers, sizeof numbers, "%10s %3s %7s", (std::string("eps [") + unit.name + "]").c_str(), "n",
                "settled");
  out << padded("distribution", 14) << " " << numbers << "  " << padded("phi final (± s.e.)", 20) << " "
      << padded("z final (± s.e.)", 16) << " phi initial (inner box)\n";
  int runs = 0, unsettled = 0;
  for (const auto& c : cells) {
    const bool criterion = c.contains("settled") && c["settled"].is_number();
    if (criterion) {
      runs += c.value("n", 0);
      unsettled += c.value("n", 0) - c["settled"].get<int>();
    }
    const json& phi = c["phi_final"];
    const json& z = c["z_final"];
    const std::string phi_text = number(phi["mean"], "%.4f") + " ± " + number(phi["std_error"], "%.4f");
    const std::string z_text = number(z["mean"], "%.3f") + " ± " + number(z["std_error"], "%.3f");
    std::snprintf(numbers, sizeof numbers, "%10s %3d %7s",
                  number(json(c.value("epsilon_J", 0.0) / unit.joules), "%g").c_str(), c.value("n", 0),
                  criterion ? std::to_string(c["settled"].get<int>()).c_str() : "-");
    out << padded(c.value("distribution", std::string()), 14) << " " << numbers << "  " << padded(phi_text, 20)
        << " " << padded(z_text, 16) << " " << number(c["phi_initial_mean"], "%.4f") << "\n";
  }
  if (unsettled > 0)
    out << "\n" << unsettled << " of " << runs
        << " runs until settled stopped at their max_time before meeting the settle criterion:\n"
           "their phi and z are those at their end\n";
  out << "\nfit phi(eps) = phi_max - A exp(B eps), per distribution"
      << (r.value("complete", false) ? ""
          : r.value("final", false)  ? " (on the runs done)"
                                     : " (on the runs done so far)")
      << ":\n";
  for (const auto& f : r["fits"]) {
    const std::string name = f.value("distribution", std::string());
    if (!f.value("ok", false)) {
      out << "  " << name << ": no fit (" << f.value("message", std::string()) << ")\n";
      continue;
    }
    const json b = f["B_per_J"].is_number() ? json(f["B_per_J"].get<double>() * unit.joules) : json(nullptr);
    const json b_err = f["B_err_per_J"].is_number() ? json(f["B_err_per_J"].get<double>() * unit.joules) : json(nullptr);
    out << "  " << name << ": phi_max = " << number(f["phi_max"], "%.4f") << " ± " << number(f["phi_max_err"], "%.4f")
        << ", A = " << number(f["A"], "%.4g") << " ± " << number(f["A_err"], "%.2g") << ", B = " << number(b, "%.4g")
        << " ± " << number(b_err, "%.2g") << " 1/" << unit.name << ", R² = " << number(f["r_squared"], "%.3f") << " ("
        << f.value("points", 0) << " runs, " << f.value("distinct_epsilon", 0) << " eps values)\n";
  }
  return out.str();
}

// RFC 4180: a field holding a comma, a double quote, CR or LF goes in double quotes, with its
// quotes doubled (distribution labels are any string).
std::string csv_field(const std::string& text) {
  if (text.find_first_of(",\"\r\n") == std::string::npos) return text;
  std::string out = "\"";
  for (const char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string results_csv(const json& r) {
  std::ostringstream out;
  out << "distribution,epsilon_J,n,phi_final_mean,phi_final_std_error,z_final_mean,z_final_std_error,phi_initial_mean,"
         "n_settled\n";
  const auto field = [](const json& v) { return v.is_number() ? number(v, "%.17g") : std::string(); };
  for (const auto& c : r["cells"]) {
    out << csv_field(c.value("distribution", std::string())) << "," << number(c["epsilon_J"], "%.17g") << ","
        << c.value("n", 0) << "," << field(c["phi_final"]["mean"]) << "," << field(c["phi_final"]["std_error"]) << ","
        << field(c["z_final"]["mean"]) << "," << field(c["z_final"]["std_error"]) << ","
        << field(c["phi_initial_mean"]) << "," << field(c.value("settled", json(nullptr))) << "\n";
  }
  return out.str();
}

json read_json_file(const std::string& path) {
  try {
    return read_json_input_file(path, path);
  } catch (const InputError& e) {
    throw UsageError(e.detail());
  }
}

// A sweep file, with its scene's relative initial.path resolved against the file's folder
// (as `granpack run` resolves a scene file's): the server takes only absolute paths.
json read_sweep_file(const std::string& path) {
  json spec = read_json_file(path);
  if (spec.is_object() && spec.contains("scene") && spec["scene"].is_object() && spec["scene"].contains("initial") &&
      spec["scene"]["initial"].is_object()) {
    json& initial = spec["scene"]["initial"];
    if (initial.contains("path") && initial["path"].is_string()) {
      const fs::path given = initial["path"].get<std::string>();
      if (!given.empty() && given.is_relative())
        initial["path"] = resolve_input_path(given.string(), fs::path(path).parent_path().string());
    }
  }
  return spec;
}

int exit_code_for_final(const json& s) { return s.value("state", std::string()) == "done" ? 0 : 1; }

// Blocks SIGINT/SIGTERM in every thread started afterwards; wait_for_signal() takes them.
sigset_t block_stop_signals() {
  std::signal(SIGPIPE, SIG_IGN);
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  return set;
}

int wait_for_signal(const sigset_t& set) {
  int signal = 0;
  sigwait(&set, &signal);
  return signal;
}

void set_log_level(const ParsedArgs& p, const char* fallback) {
  const std::string level = p.value("--log-level", fallback);
  const auto parsed = spdlog::level::from_str(level);
  if (parsed == spdlog::level::off && level != "off") throw UsageError("unknown --log-level " + level);
  spdlog::set_level(parsed);
}

// The port, written aside and renamed over FILE (a reader never sees half a number); with
// `probe` the file aside is only made and removed, to find out before serving whether it can
// be. Throws std::runtime_error saying why it cannot be written.
void write_port_file(const std::string& path, int port, bool probe = false) {
  const std::string tmp = path + ".tmp";
  std::error_code ec;
  if (path.empty()) throw std::runtime_error("--port-file needs a file's path");
  if (fs::is_directory(path, ec)) throw std::runtime_error("--port-file " + path + " is a directory");
  {
    std::ofstream out(tmp);
    out << port << "\n";
    out.close();
    if (!out) throw std::runtime_error("--port-file: cannot write " + tmp + ": " + std::strerror(errno));
  }
  if (probe) {
    fs::remove(tmp, ec);
    return;
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw std::runtime_error("--port-file: cannot move " + tmp + " to " + path + ": " + ec.message());
  }
}

int default_workers() { return usable_cores(); }

}  // namespace

// ---- serve

int cmd_serve(const Args& args) {
  const char* name = "serve";
  ParsedArgs p;
  service::ServerOptions o;
  try {
    p = parse_args(args, {"--db", "--workers", "--host", "--port", "--port-file", "--lease", "--heartbeat",
                          "--max-body", "--log-level"},
                   {"--help", "-h"});
    if (p.has("--help") || p.has("-h")) {
      std::printf(
          "usage: granpack serve [--db FILE] [--workers K] [options]\n\n"
          "  --db FILE         SQLite database, created when missing (default granpack.db)\n"
          "  --workers K       local worker threads, one run each (default: %d, the usable CPUs; 0: remote only)\n"
          "  --host ADDR       address to bind (default 127.0.0.1; 0.0.0.0 for remote workers)\n"
          "  --port P          port (default %d; 0: any free port)\n"
          "  --port-file FILE  write the bound port there once listening\n"
          "  --lease S         lease length in seconds (default 30)\n"
          "  --heartbeat S     local workers renew leases every S seconds (default 2, or a quarter\n"
          "                    of --lease where that is less)\n"
          "  --max-body BYTES  largest accepted request body, 1024 to 1073741824 (default 1048576;\n"
          "                    a larger body gets 413)\n"
          "  --log-level L     trace, debug, info, warn, error (default info)\n\n"
          "Stops on SIGINT/SIGTERM, giving running runs back to the queue.\n",
          default_workers(), service::kDefaultPort);
      return 0;
    }
    if (!p.positional.empty()) throw UsageError("unexpected argument " + p.positional[0]);
    set_log_level(p, "info");
    o.db_path = p.value("--db", "granpack.db");
    o.workers = int_option(p, "--workers", default_workers(), 0, 4096);
    o.http.host = p.value("--host", "127.0.0.1");
    if (o.http.host.empty()) throw UsageError("--host needs an address (127.0.0.1, 0.0.0.0, ::1, a host name)");
    o.http.port = int_option(p, "--port", service::kDefaultPort, 0, 65535);
    o.lease_seconds = seconds_option(p, "--lease", 30.0, 0.5, 86400.0);
    o.heartbeat_interval = seconds_option(p, "--heartbeat", std::min(2.0, o.lease_seconds / 4), 0.05, 3600.0);
    o.http.max_body_bytes = static_cast<std::size_t>(int_option(p, "--max-body", 1 << 20, 1024, 1 << 30));
    if (o.heartbeat_interval >= o.lease_seconds) throw UsageError("--heartbeat must be shorter than --lease");
  } catch (const UsageError& e) {
    return usage_error(name, e.what());
  }

  // Where the port goes is tried before anything is served.
  if (p.has("--port-file")) {
    try {
      write_port_file(p.value("--port-file", ""), 0, true);
    } catch (const std::exception& e) {
      return usage_error(name, e.what());
    }
  }
  if (o.workers > 4 * usable_cores())
    spdlog::warn("{} local workers on {} usable CPUs: each idle worker asks the database for work every second",
                 o.workers, usable_cores());
  const sigset_t signals = block_stop_signals();
  service::ServerApp app(o);
  int port = 0;
  try {
    port = app.start();
    if (p.has("--port-file")) write_port_file(p.value("--port-file", ""), port);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "granpack serve: %s\n", e.what());
    app.stop();
    return 1;
  }
  std::printf("granpack %s serving %s on %s with %d local worker%s\n", engine_version(), o.db_path.c_str(),
              app.url().c_str(), o.workers, o.workers == 1 ? "" : "s");
  if (o.workers > 0) spdlog::info("a run gets up to {} of its scene's threads", app.threads_per_run());
  std::fflush(stdout);
  const int signal = wait_for_signal(signals);
  spdlog::info("signal {}: stopping (running runs go back to the queue)", signal);
  app.stop();
  return 0;
}

// ---- worker

int cmd_worker(const Args& args) {
  const char* name = "worker";
  ParsedArgs p;
  service::WorkerPoolOptions o;
  std::string url;
  double exit_when_idle = 0;
  try {
    p = parse_args(args, {"--server", "--threads", "--name", "--heartbeat", "--exit-when-idle", "--log-level"},
                   {"--help", "-h"});
    if (p.has("--help") || p.has("-h")) {
      std::printf(
          "usage: granpack worker [--server URL] [--threads K] [options]\n\n"
          "  --server URL          the granpack server (default $GRANPACK_SERVER or http://127.0.0.1:%d)\n"
          "  --threads K           runs at a time (default 1)\n"
          "  --name NAME           worker name in leases (default HOST-PID)\n"
          "  --heartbeat S         lease renewal interval in seconds (default 2)\n"
          "  --exit-when-idle S    exit once the queue has been empty for S seconds (batch jobs)\n"
          "  --log-level L         trace, debug, info, warn, error (default info)\n\n"
          "Claims runs over HTTP, runs them with this binary's engine and posts the results; the\n"
          "worker never opens the database. Stops on SIGINT/SIGTERM, giving its runs back.\n",
          service::kDefaultPort);
      return 0;
    }
    if (!p.positional.empty()) throw UsageError("unexpected argument " + p.positional[0]);
    set_log_level(p, "info");
    url = p.value("--server", service::default_server_url());
    o.workers = int_option(p, "--threads", 1, 1, 4096);
    o.name_prefix = p.value("--name", service::host_name() + "-" + std::to_string(::getpid()));
    if (o.name_prefix.rfind("local-", 0) == 0) throw UsageError("--name must not start with 'local-'");
    o.heartbeat_interval = seconds_option(p, "--heartbeat", 2.0, 0.05, 3600.0);
    exit_when_idle = seconds_option(p, "--exit-when-idle", 0.0, 0.0, 1e9);
  } catch (const UsageError& e) {
    return usage_error(name, e.what());
  }

  ApiClient probe(url, 10.0);
  try {
    const json health = probe.get("/v1/health");
    if (health.value("engine_version", std::string()) != engine_version()) {
      spdlog::warn("server engine {} differs from this worker's {}; results record the worker's",
                   health.value("engine_version", std::string("?")), engine_version());
    }
  } catch (const ApiError& e) {
    return api_error(name, e);
  }

  const sigset_t signals = block_stop_signals();
  service::HttpQueue queue(url);
  service::WorkerPool pool(queue, service::engine_executor(), o);
  pool.start();
  spdlog::info("worker {} with {} thread(s) on {}; a run gets up to {} of its scene's threads", o.name_prefix,
               o.workers, probe.url(), pool.threads_per_run());

  std::atomic<bool> stop{false};
  std::thread signal_thread;
  if (exit_when_idle > 0) {
    // A second thread waits for the signal, so the main thread can watch for idleness.
    signal_thread = std::thread([&] {
      wait_for_signal(signals);
      stop = true;
    });
    while (!stop && pool.seconds_idle() < exit_when_idle) std::this_thread::sleep_for(std::chrono::milliseconds(200));
    if (!stop) {
      spdlog::info("queue empty for {:.0f} s: exiting", exit_when_idle);
      pool.stop();
      std::printf("worker %s: %lld run(s) done\n", o.name_prefix.c_str(), static_cast<long long>(pool.completed()));
      std::fflush(stdout);
      // The signal thread is still in sigwait; leave without unwinding it.
      std::_Exit(0);
    }
    signal_thread.join();
  } else {
    wait_for_signal(signals);
  }
  pool.stop();
  std::printf("worker %s: %lld run(s) done\n", o.name_prefix.c_str(), static_cast<long long>(pool.completed()));
  return 0;
}

// ---- submit / status / results / cancel

int cmd_submit(const Args& args) {
  const char* name = "submit";
  ParsedArgs p;
  json spec;
  try {
    p = parse_args(args, {"--server", "--interval"}, {"--wait", "--quiet", "--help", "-h"});
    if (p.has("--help") || p.has("-h")) {
      std::printf(
          "usage: granpack submit SWEEP.json [--wait] [--server URL]\n\n"
          "  --wait        follow the sweep to its end, then print the results table\n"
          "  --interval S  seconds between status polls with --wait (default 1)\n"
          "  --quiet       print only the sweep id (with --wait: the outcome is the exit code)\n"
          "  --server URL  default $GRANPACK_SERVER or http://127.0.0.1:%d\n\n"
          "Exit codes: 0 submitted (with --wait: every run done), 2 bad input, 1 failure.\n",
          service::kDefaultPort);
      return 0;
    }
    if (p.positional.size() != 1) throw UsageError("expects one sweep file");
    spec = read_sweep_file(p.positional[0]);
  } catch (const UsageError& e) {
    return usage_error(name, e.what());
  }
  double interval = 1.0;
  try {
    interval = seconds_option(p, "--interval", 1.0, 0.05, 3600.0);
  } catch (const UsageError& e) {
    return usage_error(name, e.what());
  }
  ApiClient client(p.value("--server", service::default_server_url()));
  try {
    // The server checks a sweep before it answers, and one from a file reads it (~5 s for a
    // file of 1e6 spheres): its answer is given up to 10 minutes, not the 30 s of the other
    // requests (a connection still 5 s).
    const json created = ApiClient(client.url(), 600.0).post("/v1/sweeps", spec);
    const std::int64_t id = created.at("id").get<std::int64_t>();
    if (p.has("--quiet")) {
      std::printf("%lld\n", static_cast<long long>(id));
    } else {
      std::printf("sweep %lld \"%s\": %d runs (%d reused, %d queued) on %s\n", static_cast<long long>(id),
                  created.value("name", std::string()).c_str(), created.value("runs", 0), created.value("reused", 0),
                  created.value("queued", 0), client.url().c_str());
    }
    std::fflush(stdout);
    if (!p.has("--wait")) return 0;
    // --quiet: the id only, the outcome in the exit code.
    const bool quiet = p.has("--quiet");
    const json final_status = watch(client, id, interval, quiet ? WatchOutput::Silent : WatchOutput::Block, true);
    if (!quiet) {
      const json results = client.get("/v1/sweeps/" + std::to_string(id) + "/results");
      std::printf("\n%s", results_table(results).c_str());
      const std::vector<std::string> failures = failed_lines(final_status);
      if (!failures.empty()) std::printf("\n");
      for (const auto& line : failures) std::printf("%s\n", line.c_str());
    }
    return exit_code_for_final(final_status);
  } catch (const ApiError& e) {
    return api_error(name, e);
  }
}

int cmd_status(const Args& args) {
  const char* name = "status";
  ParsedArgs p;
  std::int64_t id = 0;
  double interval = 1.0;
  try {
    p = parse_args(args, {"--server", "--interval"}, {"--watch", "--json", "--help", "-h"});
    if (p.has("--help") || p.has("-h")) {
      std::printf(
          "usage: granpack status ID [--watch] [--json] [--server URL]\n\n"
          "  --watch       redraw until the sweep ends (exit 0 when every run is done, else 1)\n"
          "  --interval S  seconds between polls with --watch (default 1)\n"
          "  --json        print the API's status document (with --watch: one line each time it changes)\n"
          "  --server URL  default $GRANPACK_SERVER or http://127.0.0.1:%d\n",
          service::kDefaultPort);
      return 0;
    }
    id = id_argument(p, "sweep");
    interval = seconds_option(p, "--interval", 1.0, 0.05, 3600.0);
  } catch (const UsageError& e) {
    return usage_error(name, e.what());
  }
  ApiClient client(p.value("--server", service::default_server_url()));
  try {
    if (p.has("--watch"))
      return exit_code_for_final(
          watch(client, id, interval, p.has("--json") ? WatchOutput::JsonLines : WatchOutput::Block, false));
    const json s = client.get("/v1/sweeps/" + std::to_string(id));
    if (p.has("--json")) {
      std::printf("%s\n", s.dump(2).c_str());
    } else {
      for (const auto& line : status_block(s)) std::printf("%s\n", line.c_str());
    }
    return 0;
  } catch (const ApiError& e) {
    return api_error(name, e);
  }
}

int cmd_results(const Args& args) {
  const char* name = "results";
  ParsedArgs p;
  std::int64_t id = 0;
  std::string format;
  try {
    p = parse_args(args, {"--server", "--format"}, {"--help", "-h"});
    if (p.has("--help") || p.has("-h")) {
      std::printf(
          "usage: granpack results ID [--format table|csv|json] [--server URL]\n\n"
          "  table (default): per distribution × eps the mean ± standard error of final phi and z\n"
          "                   (- where there is none: one realization) and the mean initial phi,\n"
          "                   then the phi(eps) fit per distribution\n"
          "  csv:  the per-cell table, SI units (epsilon in J), empty fields where there is no value\n"
          "  json: the API's results document (cells and fits)\n");
      return 0;
    }
    id = id_argument(p, "sweep");
    format = p.value("--format", "table");
    if (format != "table" && format != "csv" && format != "json") {
      throw UsageError("--format must be table, csv or json, got '" + format + "'");
    }
  } catch (const UsageError& e) {
    return usage_error(name, e.what());
  }
  ApiClient client(p.value("--server", service::default_server_url()));
  try {
    const json r = client.get("/v1/sweeps/" + std::to_string(id) + "/results");
    if (format == "json") {
      std::printf("%s\n", r.dump(2).c_str());
    } else if (format == "csv") {
      std::printf("%s", results_csv(r).c_str());
    } else {
      std::printf("%s", results_table(r).c_str());
    }
    return 0;
  } catch (const ApiError& e) {
    return api_error(name, e);
  }
}

int cmd_cancel(const Args& args) {
  const char* name = "cancel";
  ParsedArgs p;
  std::int64_t id = 0;
  try {
    p = parse_args(args, {"--server"}, {"--help", "-h"});
    if (p.has("--help") || p.has("-h")) {
      std::printf(
          "usage: granpack cancel ID [--server URL]\n\n"
          "Cancels a sweep: queued runs are dropped, running runs stop within seconds.\n");
      return 0;
    }
    id = id_argument(p, "sweep");
  } catch (const UsageError& e) {
    return usage_error(name, e.what());
  }
  ApiClient client(p.value("--server", service::default_server_url()));
  try {
    const json r = client.post("/v1/sweeps/" + std::to_string(id) + "/cancel", json::object());
    const std::string state = r.value("state", std::string("cancelled"));
    const int stopped = r.value("cancelled_runs", 0);
    // The server cancels only a sweep with runs left to stop.
    const std::string what = stopped == 0 ? "already " + state + ", nothing to cancel"
                                          : "cancelled: " + std::to_string(stopped) + " run(s) stopped or dropped";
    std::printf("sweep %lld %s; %s\n", static_cast<long long>(id), what.c_str(), counts_line(json{{"counts", r["counts"]},
                                                               {"total", r["counts"].value("queued", 0) +
                                                                             r["counts"].value("running", 0) +
                                                                             r["counts"].value("done", 0) +
                                                                             r["counts"].value("failed", 0) +
                                                                             r["counts"].value("cancelled", 0)}})
                                                      .c_str());
    return 0;
  } catch (const ApiError& e) {
    return api_error(name, e);
  }
}

// ---- demo

int cmd_demo(const Args& args) {
  const char* name = "demo";
  ParsedArgs p;
  service::ServerOptions o;
  json spec;
  try {
    p = parse_args(args, {"--db", "--workers", "--sweep", "--log-level"}, {"--print-sweep", "--help", "-h"});
    if (p.has("--help") || p.has("-h")) {
      std::printf(
          "usage: granpack demo [--db FILE] [--workers K] [--sweep FILE]\n\n"
          "Starts a server with local workers on 127.0.0.1 (any free port), submits the demo\n"
          "sweep (built in; the same as examples/demo-sweep.json), follows it with a progress line\n"
          "and prints the phi/z table and the phi(eps) fit of each distribution.\n\n"
          "  --db FILE       keep the database there (default: a temporary file, removed afterwards)\n"
          "  --workers K     local workers (default: the usable CPUs, %d)\n"
          "  --sweep FILE    another sweep instead of the built-in one\n"
          "  --print-sweep   print the built-in sweep and exit\n",
          default_workers());
      return 0;
    }
    if (p.has("--print-sweep")) {
      std::printf("%s", embedded_demo_sweep());
      return 0;
    }
    if (!p.positional.empty()) throw UsageError("unexpected argument " + p.positional[0]);
    set_log_level(p, "warn");
    spec = p.has("--sweep") ? read_sweep_file(p.value("--sweep", "")) : json::parse(embedded_demo_sweep());
    o.workers = int_option(p, "--workers", default_workers(), 1, 4096);
  } catch (const UsageError& e) {
    return usage_error(name, e.what());
  }

  fs::path temporary_dir;
  if (p.has("--db")) {
    o.db_path = p.value("--db", "");
  } else {
    temporary_dir = fs::temp_directory_path() / ("granpack-demo-" + std::to_string(::getpid()));
    fs::create_directories(temporary_dir);
    o.db_path = (temporary_dir / "demo.db").string();
  }
  o.http.host = "127.0.0.1";
  o.http.port = 0;
  std::signal(SIGPIPE, SIG_IGN);

  int code = 1;
  {
    service::ServerApp app(o);
    try {
      app.start();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "granpack demo: %s\n", e.what());
      return 1;
    }
    std::printf("granpack %s demo: server on %s, %d local worker%s, database %s\n", engine_version(), app.url().c_str(),
                o.workers, o.workers == 1 ? "" : "s", temporary_dir.empty() ? o.db_path.c_str() : "(temporary)");
    const auto started = std::chrono::steady_clock::now();
    ApiClient client(app.url());
    try {
      const json created = client.post("/v1/sweeps", spec);
      const std::int64_t id = created.at("id").get<std::int64_t>();
      std::printf("sweep %lld \"%s\": %d distributions × %zu eps values × %d realizations = %d runs\n",
                  static_cast<long long>(id), created.value("name", std::string()).c_str(),
                  static_cast<int>(created["distributions"].size()), created["epsilon_J"].size(),
                  created.value("realizations", 0), created.value("runs", 0));
      std::fflush(stdout);
      const json final_status = watch(client, id, 0.5, WatchOutput::OneLine, true);
      const json results = client.get("/v1/sweeps/" + std::to_string(id) + "/results");
      std::printf("\n%s", results_table(results).c_str());
      if (!p.has("--sweep"))
        std::printf(
            "\nThe built-in sweep is a smoke test of the pipeline: 150 spheres a few layers deep, so its phi\n"
            "and z are not the paper's figures and need not follow its trend with eps (5000-sphere runs:\n"
            "bench/RESULTS.md; a sweep of your own: granpack demo --sweep FILE or granpack submit).\n");
      std::printf("\ndemo finished in %s\n",
                  format_duration(std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count()).c_str());
      code = exit_code_for_final(final_status);
    } catch (const ApiError& e) {
      code = api_error(name, e);
    }
    app.stop();
  }
  if (!temporary_dir.empty()) {
    std::error_code ignored;
    fs::remove_all(temporary_dir, ignored);
  }
  return code;
}

}  // namespace granpack::cli
