// `granpack run SCENE.json --out DIR`: one scene, locally, no server.
#include <fcntl.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <optional>

#include "commands.hpp"
#include "granpack/configuration_file.hpp"
#include "granpack/cores.hpp"
#include "granpack/errors.hpp"
#include "granpack/input_file.hpp"
#include "granpack/simulation.hpp"
#include "output_files.hpp"

namespace granpack::cli {

namespace fs = std::filesystem;

namespace {

// A file in DIR.partial, flock-ed while a run writes the folder (the kernel drops the lock
// when the process ends, however it ends): a second run to the same --out is refused instead
// of deleting the first one's folder under it. A leftover folder of a run that ended holds no
// lock and is deleted as before. Where the file system has no flock (ENOLCK on NFS without
// its lock daemon, ENOSYS on Lustre without flock), runs go on without the lock.
constexpr const char* kStagingLock = ".run.lock";

bool written_by_another_run(const fs::path& staging) {
  const int fd = ::open((staging / kStagingLock).c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool held = ::flock(fd, LOCK_SH | LOCK_NB) != 0 && errno == EWOULDBLOCK;
  ::close(fd);
  return held;
}

// The folder DIR.partial is made in, flock-ed while a run looks at, deletes, makes and locks
// its DIR.partial: without it two runs starting together could both find no lock, and one
// delete the folder the other has just made and locked. Held for those steps only.
class ParentLock {
 public:
  explicit ParentLock(const fs::path& folder) {
    const char* path = folder.empty() ? "." : folder.c_str();
    fd_ = ::open(path, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd_ >= 0 && ::flock(fd_, LOCK_EX) != 0) {
      ::close(fd_);
      fd_ = -1;
    }
    if (fd_ < 0)
      spdlog::warn("cannot lock the folder {} ({}): two runs to the same --out that start together are not kept apart",
                   path, std::strerror(errno));
  }
  ParentLock(const ParentLock&) = delete;
  ParentLock& operator=(const ParentLock&) = delete;
  ~ParentLock() {
    if (fd_ >= 0) ::close(fd_);
  }

 private:
  int fd_ = -1;
};

class StagingLock {
 public:
  StagingLock() = default;
  StagingLock(const StagingLock&) = delete;
  StagingLock& operator=(const StagingLock&) = delete;
  ~StagingLock() {
    if (fd_ >= 0) ::close(fd_);
  }
  // Takes the lock of `staging`; the reason when the file cannot be made there (no write
  // permission: found before any work) or another run holds it.
  std::optional<std::string> take(const fs::path& staging) {
    fd_ = ::open((staging / kStagingLock).c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) return "cannot write in " + staging.string() + ": " + std::strerror(errno);
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      if (errno == EWOULDBLOCK) return staging.string() + " is being written by another run";
      spdlog::warn("cannot lock {} ({}): another run to the same --out would not be refused", staging.string(),
                   std::strerror(errno));
    }
    return std::nullopt;
  }

 private:
  int fd_ = -1;
};

// Why the existing `out` may not be replaced by a finished run, if it may not: a file; a
// folder with something in it, without --force; with --force, a folder that is not a run's
// output (no result.json), which --force was not meant for.
std::optional<std::string> why_not_replaceable(const fs::path& out, const std::string& name, bool force) {
  std::error_code ec;
  if (!fs::exists(out, ec)) return std::nullopt;
  if (!fs::is_directory(out, ec)) return name + " is a file, not a folder";
  if (fs::is_empty(out, ec)) return std::nullopt;
  if (!force) return name + " exists and is not empty (use --force to replace it)";
  if (!fs::exists(out / "result.json", ec))
    return name + " is not a run's output folder (it has no result.json): --force replaces only those";
  return std::nullopt;
}

struct RunOptions {
  std::string scene_arg;
  std::string out_dir;
  bool json = false;
  bool quiet = false;
  bool force = false;
  bool has_seed = false;
  std::uint64_t seed = 0;
  std::string resume;
  double progress_interval = 1.0;
};

void run_usage(std::FILE* out) {
  std::fprintf(out,
               "usage: granpack run SCENE.json|PRESET --out DIR [options]\n\n"
               "  --out, -o DIR      output folder (result.json, series.csv, rdf.csv, final.xyz, final.data)\n"
               "  --seed N           override the scene's seed (a whole number from 0 to 2^64 - 1)\n"
               "  --json             print the result summary (or the error) as JSON on stdout\n"
               "  --quiet, -q        no progress line\n"
               "  --force            replace an earlier run's output folder (one with a result.json)\n"
               "  --resume FILE      continue from a checkpoint written by this scene (checkpoint_every),\n"
               "                     e.g. DIR.partial/checkpoint/checkpoint.bin (FILE.json is read too)\n"
               "  --progress-every S seconds between progress lines, 0.05 to 86400 (default 1)\n\n"
               "The run writes into DIR.partial/ beside DIR and renames it to DIR when it has finished.\n"
               "A failed or stopped run (SIGTERM, Ctrl-C) leaves DIR.partial/ behind (a stopped one says\n"
               "how to resume, then ends by the signal); a run without --resume deletes it first.\n"
               "With \"checkpoint_every\": STEPS in the scene, the run rewrites\n"
               "DIR.partial/checkpoint/checkpoint.bin and checkpoint.bin.json every STEPS steps.\n\n"
               "Presets: paper-literal, paper, paper-fast. Exit codes: 0 done, 2 bad input, 1 failure.\n");
}

// SIGINT or SIGTERM during a run: the engine polls this and stops between steps, so that the
// run can say where it stopped before the process ends by that signal, as it would have.
volatile std::sig_atomic_t stop_signal = 0;
extern "C" void note_stop_signal(int sig) { stop_signal = sig; }

// Installed for the run itself (placement to the last step), not for the locks taken before
// nor the outputs written after, where a signal ends the process as without it. A signal the
// process was started ignoring (a background job's SIGINT) stays ignored.
class StopSignals {
 public:
  StopSignals() {
    take(SIGINT, old_int_);
    take(SIGTERM, old_term_);
  }
  ~StopSignals() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

 private:
  static void take(int sig, struct sigaction& old) {
    sigaction(sig, nullptr, &old);
    if (old.sa_handler == SIG_IGN) return;
    struct sigaction sa {};
    sa.sa_handler = note_stop_signal;
    sa.sa_flags = SA_RESTART;
    sigemptyset(&sa.sa_mask);
    sigaction(sig, &sa, nullptr);
  }
  struct sigaction old_int_ {}, old_term_ {};
};

// One error shape for every failure: a line on stderr through spdlog, and with --json an
// object {"error", "field", "detail"} on stdout for scripts.
int fail(const RunOptions& o, int code, const std::string& kind, const std::string& field, const std::string& detail) {
  spdlog::error("{}{}{}", field.empty() ? "" : field, field.empty() ? "" : ": ", detail);
  if (o.json) {
    nlohmann::json j = {{"error", kind}, {"field", field}, {"detail", detail}};
    // A detail may quote a file's bytes, which need not be UTF-8.
    std::printf("%s\n", j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
  }
  return code;
}

nlohmann::json load_scene_json(const std::string& arg, std::string& base_dir) {
  std::error_code ec;
  if (!fs::exists(arg, ec) && !ec) {  // a path that cannot be looked at is read, to say why
    for (const std::string& name : preset_names()) {
      if (name == arg) {
        base_dir = ".";
        return nlohmann::json{{"preset", name}};
      }
    }
    throw InputError("scene", "no such file or preset '" + arg + "'");
  }
  base_dir = fs::path(arg).parent_path().string();
  if (base_dir.empty()) base_dir = ".";
  const std::string text = read_input_file(arg, "scene");
  if (is_lammps_data(text))
    throw InputError("scene", arg + " is a LAMMPS data file, not a scene; a scene starts from a packing by "
                                    "\"initial\": {\"type\": \"file\", \"path\": ...}, and " + kLammpsDataHint);
  return parse_json_text(text, "scene", arg);
}

// The API's rule for "seed". std::stoull would take "-3" as 2^64 − 3 and "5x" as 5.
std::uint64_t seed_option(const std::string& text) {
  std::uint64_t seed = 0;
  const char* end = text.data() + text.size();
  const auto [stop, ec] = std::from_chars(text.data(), end, seed);
  if (text.empty() || ec != std::errc() || stop != end)
    throw InputError("--seed", "must be a non-negative integer below 2^64, got '" + text + "'");
  return seed;
}

void print_progress(const Progress& p, bool tty) {
  const double ke = p.kinetic_energy_per_particle;
  char line[256];
  std::snprintf(line, sizeof line,
                "t = %8.3f ms  step %9lld  %8.0f steps/s  KE/N = %9.3e J  phi = %.4f  %5.1f%%  ETA %6.0f s",
                p.sim_time * 1e3, static_cast<long long>(p.step), p.steps_per_second, ke, p.packing_fraction,
                100.0 * p.fraction_done, p.eta_seconds);
  if (tty) std::fprintf(stderr, "\r%s", line);
  else std::fprintf(stderr, "%s\n", line);
  std::fflush(stderr);
}

}  // namespace

int cmd_run(const Args& args) {
  RunOptions o;
  // Known before the loop, so an argument error ahead of --json still comes as JSON.
  o.json = std::find(args.begin(), args.end(), "--json") != args.end();
  for (std::size_t k = 0; k < args.size(); ++k) {
    const std::string& a = args[k];
    auto value = [&](const char* name) -> std::string {
      if (k + 1 >= args.size()) throw InputError(name, "needs a value");
      return args[++k];
    };
    try {
      if (a == "--help" || a == "-h") {
        run_usage(stdout);
        return 0;
      } else if (a == "--out" || a == "-o") {
        o.out_dir = value("--out");
      } else if (a == "--json") {
        o.json = true;
      } else if (a == "--quiet" || a == "-q") {
        o.quiet = true;
      } else if (a == "--force") {
        o.force = true;
      } else if (a == "--seed") {
        o.seed = seed_option(value("--seed"));
        o.has_seed = true;
      } else if (a == "--resume") {
        o.resume = value("--resume");
      } else if (a == "--progress-every") {
        const std::string text = value("--progress-every");
        const auto seconds = number_in_range(text, 0.05, 86400.0);
        if (!seconds) throw InputError("--progress-every", "must be a number of seconds from 0.05 to 86400, got '" + text + "'");
        o.progress_interval = *seconds;
      } else if (!a.empty() && a[0] == '-') {
        return fail(o, 2, "bad_input", "arguments", "unknown option " + a);
      } else if (o.scene_arg.empty()) {
        o.scene_arg = a;
      } else {
        return fail(o, 2, "bad_input", "arguments", "unexpected argument " + a);
      }
    } catch (const InputError& e) {
      return fail(o, 2, "bad_input", e.field(), e.detail());
    }
  }
  if (o.scene_arg.empty()) {
    run_usage(stderr);
    return fail(o, 2, "bad_input", "arguments", "a scene file or preset name is required");
  }
  if (o.out_dir.empty()) return fail(o, 2, "bad_input", "--out", "an output folder is required");

  Scene scene;
  try {
    std::string base_dir;
    const nlohmann::json j = load_scene_json(o.scene_arg, base_dir);
    scene = parse_scene(j, base_dir);
    if (o.has_seed) scene.seed = o.seed;
  } catch (const InputError& e) {
    return fail(o, 2, "bad_input", e.field(), e.detail());
  }
  // "runs/a/" has an empty filename: without the trailing separator its staging folder is
  // runs/a.partial beside it, not runs/a/.partial inside the folder it is renamed to.
  fs::path out = fs::path(o.out_dir).lexically_normal();
  if (out.filename().empty() && out.has_parent_path()) out = out.parent_path();
  // The folder is replaced whole at the end (with --force): never the working folder or one
  // above it, which `--out .` or `--out ..` would name.
  {
    std::error_code ec_here, ec;
    const fs::path here = fs::weakly_canonical(fs::current_path(ec_here), ec_here);
    const fs::path target = fs::weakly_canonical(fs::absolute(out, ec), ec);
    if (ec) return fail(o, 2, "bad_input", "--out", "cannot look at " + o.out_dir + ": " + ec.message());
    const std::string name = out.filename().string();
    const auto [mismatch, rest] = std::mismatch(target.begin(), target.end(), here.begin(), here.end());
    if (name.empty() || name == "." || name == ".." || (!ec_here && mismatch == target.end()))
      return fail(o, 2, "bad_input", "--out", o.out_dir + " is the working folder or one above it; name a folder of its own");
    (void)fs::exists(out, ec);
    if (ec) return fail(o, 2, "bad_input", "--out", "cannot look at " + o.out_dir + ": " + ec.message());
    if (const auto why = why_not_replaceable(out, o.out_dir, o.force)) return fail(o, 2, "bad_input", "--out", *why);
  }

  // Everything is written to a sibling folder first and moved into place only when the run
  // has finished, so an interrupted or failed run never leaves a folder that looks complete.
  const fs::path staging = out.parent_path() / (out.filename().string() + ".partial");
  const bool tty = isatty(fileno(stderr));
  RunControl control;
  control.progress_interval = o.progress_interval;
  if (!o.quiet) control.on_progress = [tty](const Progress& p) { print_progress(p, tty); };
  control.resume_from = o.resume;
  if (scene.checkpoint_every > 0) control.checkpoint_dir = (staging / "checkpoint").string();
  control.cancelled = [] { return stop_signal != 0; };

  RunResult result;
  bool made_staging = false;
  StagingLock lock;
  try {
    std::error_code ec;
    {
      fs::create_directories(staging.parent_path(), ec);  // its errors: those of the staging folder's, below
      const ParentLock parent(staging.parent_path());
      if (written_by_another_run(staging))
        return fail(o, 2, "bad_input", "--out",
                    staging.string() + " is being written by another run to the same --out: wait for it, or name another "
                                       "folder");
      if (o.resume.empty()) {
        fs::remove_all(staging, ec);
        if (ec) return fail(o, 2, "bad_input", "--out", "cannot delete the leftover " + staging.string() + ": " + ec.message());
      }
      made_staging = !fs::exists(staging, ec);
      // A folder that cannot be made or written in (a file on the way, no permission) is bad
      // input, found before any work.
      if (fs::create_directories(staging, ec); ec)
        return fail(o, 2, "bad_input", "--out", "cannot make " + staging.string() + ": " + ec.message());
      if (const auto why = lock.take(staging)) {
        if (made_staging) fs::remove_all(staging, ec);
        return fail(o, 2, "bad_input", "--out", *why);
      }
    }
    if (!o.quiet)
      spdlog::info("{}: {} spheres, seed {}", scene.name, scene.initial.kind == InitialConfiguration::Kind::File
                                                              ? std::string("from file")
                                                              : std::to_string(scene.n),
                   scene.seed);
    if (const int cores = usable_cores(); scene.threads > cores)
      spdlog::warn("the scene asks for {} threads and this process can keep {} CPUs busy (its affinity mask and "
                   "CPU quota): the threads will wait for each other's time slices at every step (the results "
                   "are the same on fewer threads)",
                   scene.threads, cores);
    {
      const StopSignals stop_signals;
      result = run_scene(scene, scene.seed, control);
      // A signal after the last step the engine polled at (the end-of-run analysis, an
      // export's placement) stops the run as well: its outputs are not written.
      if (stop_signal != 0) throw Cancelled();
    }
    if (!o.quiet && tty) std::fprintf(stderr, "\n");
    for (const std::string& w : result.warnings) spdlog::warn("{}", w);
    write_run_outputs(staging, scene, result);
    fs::remove_all(staging / "checkpoint", ec);
    // Checked again: another run may have finished into `out` meanwhile.
    if (const auto why = why_not_replaceable(out, o.out_dir, o.force))
      return fail(o, 1, "failed", "--out", *why + " now; this run's outputs are left in " + staging.string());
    if (fs::exists(out)) fs::remove_all(out);
    fs::rename(staging, out);
    fs::remove(out / kStagingLock, ec);
  } catch (const Cancelled&) {
    if (!o.quiet && tty) std::fprintf(stderr, "\n");
    const int sig = stop_signal != 0 ? static_cast<int>(stop_signal) : SIGTERM;
    std::error_code ec;
    const fs::path checkpoint = staging / "checkpoint" / "checkpoint.bin";
    // A resumed run that has written no checkpoint of its own yet goes on from the one it
    // was given.
    const std::string from = fs::exists(checkpoint, ec) ? checkpoint.string() : o.resume;
    const std::string how =
        !from.empty() ? "resume from its last checkpoint with the same command and --resume " + from
        : scene.checkpoint_every > 0 ? "it had written no checkpoint yet, so a new run starts again"
                                     : "this scene writes no checkpoints (\"checkpoint_every\": STEPS), so a new "
                                       "run starts again";
    fail(o, 128 + sig, "stopped", "",
         std::string("stopped by ") + (sig == SIGINT ? "SIGINT" : "SIGTERM") + "; " + staging.string() +
             " is left as it was: " + how);
    std::fflush(stdout);
    // Ends by the signal, as without the handler (a shell's or Slurm's exit status).
    signal(sig, SIG_DFL);
    raise(sig);
    return 128 + sig;
  } catch (const InputError& e) {
    if (!o.quiet && tty) std::fprintf(stderr, "\n");
    std::error_code ec;
    // Bad input writes nothing: a resume keeps the folder it continues, unless it made it.
    if (o.resume.empty() || made_staging) fs::remove_all(staging, ec);
    return fail(o, 2, "bad_input", e.field(), e.detail());
  } catch (const std::exception& e) {
    if (!o.quiet && tty) std::fprintf(stderr, "\n");
    return fail(o, 1, "failed", "", e.what());
  }

  if (o.json) {
    std::printf("%s\n", to_json(result).dump(2).c_str());
  } else {
    std::printf("%s\n", summary_table(scene, result).c_str());
    std::printf("outputs in %s\n", o.out_dir.c_str());
  }
  return 0;
}

}  // namespace granpack::cli
