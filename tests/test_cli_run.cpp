// `granpack run` as a user meets it: exit codes, error messages, and that bad input or a
// failed run never leaves an output folder that looks complete; interrupted runs and
// --resume; the other commands' input files.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>

#include "granpack/cores.hpp"
#include "granpack/simulation.hpp"

namespace fs = std::filesystem;

namespace {

struct Outcome {
  int code;
  std::string out;
};

// stdout, with stderr merged into it when `with_stderr` (the service commands' errors go there).
Outcome run_cli(const std::string& args, bool with_stderr = false, const std::string& in_folder = "") {
  const std::string cmd = (in_folder.empty() ? "" : "cd '" + in_folder + "' && ") + std::string(GRANPACK_BINARY) + " " +
                          args + (with_stderr ? " 2>&1" : " 2>/dev/null");
  Outcome o{-1, ""};
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return o;
  std::array<char, 4096> buf;
  while (fgets(buf.data(), buf.size(), p)) o.out += buf.data();
  const int status = pclose(p);
  o.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return o;
}

fs::path temp_dir(const std::string& tag) {
  fs::path d = fs::temp_directory_path() / ("granpack-cli-" + tag + "-" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

// 40 spheres written out as placed (no steps): a run of a few milliseconds.
std::string tiny_scene(const fs::path& dir) {
  write(dir / "tiny.json", R"({"preset": "paper-fast", "n": 40,
    "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
    "size_distribution": {"type": "uniform", "r_min": "1 um", "r_max": "2 um"},
    "run": {"steps": 0}, "inner_box_margin": "2 um"})");
  return (dir / "tiny.json").string();
}

// Whether `value` has the schema's type ("number" takes an integer, as JSON does).
bool has_schema_type(const nlohmann::json& value, const nlohmann::json& type) {
  if (type.is_array()) return std::any_of(type.begin(), type.end(), [&](const auto& t) { return has_schema_type(value, t); });
  const std::string t = type.get<std::string>();
  return (t == "number" && value.is_number()) || (t == "integer" && value.is_number_integer()) ||
         (t == "string" && value.is_string()) || (t == "boolean" && value.is_boolean()) ||
         (t == "array" && value.is_array()) || (t == "object" && value.is_object()) || (t == "null" && value.is_null());
}

// Every object of `value` has exactly the keys of its schema node, each of the type it names;
// array items are checked against `items`. A `$ref` (the scene) is checked by test_scene.cpp.
void expect_matches_schema(const nlohmann::json& schema, const nlohmann::json& value, const std::string& where) {
  if (schema.contains("$ref")) return;
  if (schema.contains("type")) {
    EXPECT_TRUE(has_schema_type(value, schema["type"])) << where << ": " << value.dump();
  }
  if (schema.contains("enum")) {
    EXPECT_NE(std::find(schema["enum"].begin(), schema["enum"].end(), value), schema["enum"].end()) << where;
  }
  if (value.is_object()) {
    ASSERT_TRUE(schema.contains("properties")) << where;
    EXPECT_EQ(schema.value("additionalProperties", true), false) << where;
    std::set<std::string> in_value, in_schema;
    for (const auto& item : value.items()) in_value.insert(item.key());
    for (const auto& item : schema["properties"].items()) in_schema.insert(item.key());
    EXPECT_EQ(in_value, in_schema) << where;
    for (const auto& item : value.items())
      if (schema["properties"].contains(item.key()))
        expect_matches_schema(schema["properties"][item.key()], item.value(), where + "/" + item.key());
  } else if (value.is_array() && schema.contains("items")) {
    for (std::size_t k = 0; k < value.size(); ++k)
      expect_matches_schema(schema["items"], value[k], where + "/" + std::to_string(k));
  }
}

}  // namespace

TEST(CliRun, TinySceneWritesEveryOutput) {
  const fs::path d = temp_dir("ok");
  write(d / "scene.json", R"({"preset": "paper-fast", "n": 40,
    "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
    "size_distribution": {"type": "uniform", "r_min": "1 um", "r_max": "2 um"},
    "run": {"time": "0.2 ms"}, "inner_box_margin": "2 um"})");
  const Outcome o = run_cli("run " + (d / "scene.json").string() + " --out " + (d / "out").string() + " --quiet --json");
  ASSERT_EQ(o.code, 0) << o.out;
  for (const char* f : {"result.json", "series.csv", "rdf.csv", "final.xyz", "final.data"})
    EXPECT_TRUE(fs::exists(d / "out" / f)) << f;
  EXPECT_FALSE(fs::exists(d / "out.partial"));
  std::ifstream in(d / "out" / "result.json");
  const auto j = nlohmann::json::parse(in);
  for (const char* key : {"initial", "final"}) EXPECT_TRUE(j["packing_fraction"][key].is_number()) << key;
  EXPECT_TRUE(j["coordination_number"]["final"].is_number());
  EXPECT_TRUE(j["kinetic_energy_per_particle_J"]["final"].is_number());
  EXPECT_EQ(j["seed"].get<std::uint64_t>(), 1u);
  EXPECT_GT(j["dt_s"].get<double>(), 0.0);
  EXPECT_GT(j["cost"]["steps"].get<long>(), 0);
  EXPECT_TRUE(j["engine_version"].is_string());
  // schema/result.schema.json describes exactly this file; --json prints it without the scene.
  std::ifstream schema_file(std::string(GRANPACK_SOURCE_DIR) + "/schema/result.schema.json");
  ASSERT_TRUE(schema_file.good());
  const auto schema = nlohmann::json::parse(schema_file);
  expect_matches_schema(schema, j, "result.json");
  nlohmann::json printed = nlohmann::json::parse(o.out);
  EXPECT_FALSE(printed.contains("scene"));
  printed["scene"] = j["scene"];
  EXPECT_EQ(printed.dump(), j.dump()) << "--json prints result.json less its scene";
  // The LAMMPS data file names 40 atoms and lists them.
  std::ifstream data(d / "out" / "final.data");
  std::string text((std::istreambuf_iterator<char>(data)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("40 atoms"), std::string::npos);
  EXPECT_NE(text.find("Atoms # sphere"), std::string::npos);
  fs::remove_all(d);
}

TEST(CliRun, OutputFolderWithATrailingSlash) {
  const fs::path d = temp_dir("slash");
  const Outcome o = run_cli("run " + tiny_scene(d) + " --out " + (d / "out").string() + "/ --quiet --json");
  ASSERT_EQ(o.code, 0) << o.out;
  EXPECT_TRUE(fs::exists(d / "out" / "result.json"));
  EXPECT_FALSE(fs::exists(d / "out.partial"));
  EXPECT_FALSE(fs::exists(d / "out" / ".partial"));
  fs::remove_all(d);
}

// More threads than CPUs make a run's threads wait for each other's time slices: said, and
// the run still runs (its results do not depend on the thread count).
TEST(CliRun, MoreThreadsThanCpusIsWarnedOf) {
  const fs::path d = temp_dir("threads");
  const std::string scene = (d / "scene.json").string();
  const auto with_threads = [&](int threads) {
    write(scene, R"({"preset": "paper-fast", "n": 40, "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
      "size_distribution": {"type": "uniform", "r_min": "1 um", "r_max": "2 um"},
      "run": {"steps": 50}, "inner_box_margin": "2 um", "threads": )" + std::to_string(threads) + "}");
    return run_cli("run " + scene + " --out " + (d / "out").string() + " --force --quiet", true);
  };
  const int cores = granpack::usable_cores();
  const Outcome over = with_threads(cores + 1);
  EXPECT_EQ(over.code, 0) << over.out;
  EXPECT_NE(over.out.find("asks for " + std::to_string(cores + 1) + " threads"), std::string::npos) << over.out;
  const Outcome fits = with_threads(cores);
  EXPECT_EQ(fits.code, 0) << fits.out;
  EXPECT_EQ(fits.out.find("asks for"), std::string::npos) << fits.out;
  fs::remove_all(d);
}

// The output folder is replaced whole at the end: `--out .` with --force deleted the files
// of the working folder, `--out ..` those of the one above it.
TEST(CliRun, TheWorkingFolderOrOneAboveItIsNoOutputFolder) {
  const fs::path d = temp_dir("here");
  fs::create_directories(d / "work");
  write(d / "work" / "notes.txt", "keep");
  write(d / "notes.txt", "keep");
  const std::string scene = tiny_scene(d);
  // From d/work: its own folder, the one above (d) and the root. Without --force, so that a
  // broken check ends at "exists and is not empty" and deletes nothing.
  for (const std::string& out : std::vector<std::string>{".", "./", "..", "../", d.string(), "/"}) {
    const Outcome o = run_cli("run " + scene + " --out " + out + " --quiet --json", false, (d / "work").string());
    EXPECT_EQ(o.code, 2) << out << ": " << o.out;
    ASSERT_TRUE(nlohmann::json::accept(o.out)) << o.out;
    const auto j = nlohmann::json::parse(o.out);
    EXPECT_EQ(j["field"], "--out") << out;
    EXPECT_NE(j["detail"].get<std::string>().find("is the working folder or one above it"), std::string::npos)
        << out << ": " << j["detail"];
  }
  // A file where a folder should be made is bad input too.
  const Outcome in_a_file = run_cli("run " + scene + " --out " + (d / "notes.txt" / "x").string() + " --quiet --json");
  EXPECT_EQ(in_a_file.code, 2) << in_a_file.out;
  EXPECT_TRUE(fs::exists(d / "work" / "notes.txt"));
  EXPECT_TRUE(fs::exists(d / "notes.txt"));
  fs::remove_all(d);
}

// What --out may replace: an empty folder; with --force a run's earlier output (it has a
// result.json); never a file, nor with --force a folder of something else. A run to an
// --out whose DIR.partial another live run is writing is refused and deletes nothing of it.
TEST(CliRun, AnOutputFolderReplacesOnlyWhatARunWrote) {
  const fs::path d = temp_dir("replace");
  const std::string scene = tiny_scene(d);
  const auto run_to = [&](const fs::path& out, const std::string& flags = "") {
    return run_cli("run " + scene + " --out " + out.string() + " --quiet --json " + flags);
  };
  const auto detail = [](const Outcome& o) {
    return nlohmann::json::accept(o.out) ? nlohmann::json::parse(o.out).value("detail", std::string()) : o.out;
  };
  write(d / "empty_file", "");
  const Outcome file = run_to(d / "empty_file", "--force");
  EXPECT_EQ(file.code, 2) << file.out;
  EXPECT_NE(detail(file).find("is a file, not a folder"), std::string::npos) << file.out;
  EXPECT_TRUE(fs::is_regular_file(d / "empty_file"));

  fs::create_directories(d / "thesis");
  write(d / "thesis" / "chapter.tex", "keep");
  const Outcome other = run_to(d / "thesis", "--force");
  EXPECT_EQ(other.code, 2) << other.out;
  EXPECT_NE(detail(other).find("no result.json"), std::string::npos) << other.out;
  EXPECT_TRUE(fs::exists(d / "thesis" / "chapter.tex"));

  fs::create_directories(d / "empty_dir");
  EXPECT_EQ(run_to(d / "empty_dir").code, 0);
  EXPECT_TRUE(fs::exists(d / "empty_dir" / "result.json"));
  EXPECT_EQ(run_to(d / "empty_dir").code, 2) << "not empty now";
  EXPECT_EQ(run_to(d / "empty_dir", "--force").code, 0) << "a run's output, with --force";
  EXPECT_FALSE(fs::exists(d / "empty_dir" / ".run.lock")) << "the staging lock does not end up in the output";

  // Another run writing d/busy.partial: its lock file held, as that run holds it.
  fs::create_directories(d / "busy.partial");
  write(d / "busy.partial" / "checkpoint.bin", "theirs");
  const int fd = ::open((d / "busy.partial" / ".run.lock").c_str(), O_RDWR | O_CREAT, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
  const Outcome busy = run_to(d / "busy");
  EXPECT_EQ(busy.code, 2) << busy.out;
  EXPECT_NE(detail(busy).find("being written by another run"), std::string::npos) << busy.out;
  EXPECT_TRUE(fs::exists(d / "busy.partial" / "checkpoint.bin")) << "the other run's folder is untouched";
  EXPECT_FALSE(fs::exists(d / "busy"));
  ::close(fd);
  // Its run gone (the lock dropped), the folder is a leftover like any other: deleted and run.
  EXPECT_EQ(run_to(d / "busy").code, 0);
  EXPECT_TRUE(fs::exists(d / "busy" / "result.json"));
  EXPECT_FALSE(fs::exists(d / "busy.partial"));
  fs::remove_all(d);
}

// `"steps": 0` writes a packing without stepping: read back from a run's final.xyz (spins
// and velocities of a bed with rolling friction, some of them slow enough for the rolling
// resistance to stop in the half kick that starts a run), it writes the same atom lines.
TEST(CliRun, AnExportWithNoStepWritesThePackingItWasGiven) {
  const fs::path d = temp_dir("export");
  write(d / "fall.json", R"({"preset": "paper-fast", "n": 60, "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
    "run": {"time": "6 ms"}, "seed": 3, "inner_box_margin": "2 um"})");
  ASSERT_EQ(run_cli("run " + (d / "fall.json").string() + " --out " + (d / "fall").string() + " --quiet").code, 0);
  write(d / "export.json", R"({"preset": "paper-fast", "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
    "run": {"steps": 0}, "initial": {"type": "file", "path": "fall/final.xyz"}, "inner_box_margin": "2 um"})");
  ASSERT_EQ(run_cli("run " + (d / "export.json").string() + " --out " + (d / "export").string() + " --quiet").code, 0);
  const auto atom_lines = [](const fs::path& xyz) {
    std::ifstream in(xyz);
    std::vector<std::string> lines;
    for (std::string line; std::getline(in, line);) lines.push_back(line);
    return std::vector<std::string>(lines.begin() + std::min<std::size_t>(2, lines.size()), lines.end());
  };
  const auto given = atom_lines(d / "fall" / "final.xyz"), written = atom_lines(d / "export" / "final.xyz");
  ASSERT_EQ(given.size(), 60u);
  EXPECT_EQ(written, given);
  fs::remove_all(d);
}

TEST(CliRun, BadInputExitsTwoWithAnErrorObjectAndNoOutput) {
  const fs::path d = temp_dir("bad");
  write(d / "scene.json", R"({"preset": "paper-fast", "material": {"poisson_ratio": 0.7}})");
  const Outcome o = run_cli("run " + (d / "scene.json").string() + " --out " + (d / "out").string() + " --json");
  EXPECT_EQ(o.code, 2);
  const auto j = nlohmann::json::parse(o.out);
  EXPECT_EQ(j["error"], "bad_input");
  EXPECT_EQ(j["field"], "material.poisson_ratio");
  EXPECT_FALSE(fs::exists(d / "out"));
  EXPECT_FALSE(fs::exists(d / "out.partial"));
  fs::remove_all(d);
}

TEST(CliRun, UnplaceableSceneExitsTwo) {
  const fs::path d = temp_dir("full");
  write(d / "scene.json", R"({"preset": "paper-fast", "n": 5000,
    "size_distribution": {"type": "uniform", "r_min": "6 um", "r_max": "7 um"},
    "initial": {"type": "placement", "max_tries": 100000}})");
  const Outcome o = run_cli("run " + (d / "scene.json").string() + " --out " + (d / "out").string() + " --json");
  EXPECT_EQ(o.code, 2);
  EXPECT_EQ(nlohmann::json::parse(o.out)["field"], "n");
  EXPECT_FALSE(fs::exists(d / "out"));
  fs::remove_all(d);
}

TEST(CliRun, PaperLiteralIsRefusedBeforeAnyWork) {
  const fs::path d = temp_dir("literal");
  const Outcome o = run_cli("run paper-literal --out " + (d / "out").string() + " --json");
  EXPECT_EQ(o.code, 2);
  EXPECT_EQ(nlohmann::json::parse(o.out)["field"], "dt");
  EXPECT_FALSE(fs::exists(d / "out"));
  fs::remove_all(d);
}

TEST(CliRun, BlowUpExitsOneAndLeavesNoCompleteFolder) {
  const fs::path d = temp_dir("blowup");
  write(d / "scene.json", R"({"preset": "paper-fast", "n": 200,
    "box": {"lx": "30 um", "ly": "30 um", "lz": "40 um"},
    "size_distribution": {"type": "uniform", "r_min": "1 um", "r_max": "3 um"},
    "dt": "2 us", "allow_unstable": true, "run": {"time": "5 ms"}})");
  const Outcome o = run_cli("run " + (d / "scene.json").string() + " --out " + (d / "out").string() + " --json");
  EXPECT_EQ(o.code, 1);
  EXPECT_EQ(nlohmann::json::parse(o.out)["error"], "failed");
  EXPECT_FALSE(fs::exists(d / "out"));
  fs::remove_all(d);
}

TEST(CliRun, UnknownOptionAndMissingSceneExitTwo) {
  EXPECT_EQ(run_cli("run --bogus").code, 2);
  EXPECT_EQ(run_cli("run /nonexistent/scene.json --out /tmp/x").code, 2);
  EXPECT_EQ(run_cli("nosuchcommand").code, 2);
}

// As the API's "seed": a negative, partial or too large number is refused, not wrapped to 2^64 − 3.
TEST(CliRun, SeedMustBeANonNegativeIntegerBelow2To64) {
  const fs::path d = temp_dir("seed");
  const std::string run = "run " + tiny_scene(d) + " --out " + (d / "out").string() + " --quiet --json";
  for (const char* seed : {"-3", "5x", "abc", "1e3", "' 5'", "''", "18446744073709551616"}) {
    const Outcome o = run_cli(run + " --seed " + seed);
    EXPECT_EQ(o.code, 2) << seed;
    ASSERT_TRUE(nlohmann::json::accept(o.out)) << seed << ": " << o.out;
    const auto j = nlohmann::json::parse(o.out);
    EXPECT_EQ(j["field"], "--seed") << seed;
    EXPECT_NE(j["detail"].get<std::string>().find("must be a non-negative integer below 2^64"), std::string::npos)
        << j["detail"];
    EXPECT_FALSE(fs::exists(d / "out")) << seed;
  }
  const Outcome largest = run_cli(run + " --seed 18446744073709551615");
  ASSERT_EQ(largest.code, 0) << largest.out;
  EXPECT_EQ(nlohmann::json::parse(largest.out)["seed"].get<std::uint64_t>(), 18446744073709551615u);
  fs::remove_all(d);
}

TEST(CliRun, ProgressIntervalMustBeANumberOfSeconds) {
  const fs::path d = temp_dir("progress");
  const std::string run = "run " + tiny_scene(d) + " --out " + (d / "out").string() + " --json";
  for (const char* every : {"1x", "-1", "0", "abc", "''", "nan"}) {
    const Outcome o = run_cli(run + " --progress-every " + every);
    EXPECT_EQ(o.code, 2) << every;
    ASSERT_TRUE(nlohmann::json::accept(o.out)) << every << ": " << o.out;
    EXPECT_EQ(nlohmann::json::parse(o.out)["field"], "--progress-every") << every;
    EXPECT_FALSE(fs::exists(d / "out")) << every;
  }
  EXPECT_EQ(run_cli(run + " --progress-every 0.5").code, 0);
  fs::remove_all(d);
}

TEST(CliRun, ArgumentErrorsComeAsJsonWhereverJsonStands) {
  for (const std::string args : {"run paper-fast --out /tmp/x --bogus --json", "run paper-fast --seed -3 --json"}) {
    const Outcome o = run_cli(args);
    EXPECT_EQ(o.code, 2) << args;
    ASSERT_TRUE(nlohmann::json::accept(o.out)) << args << ": " << o.out;
    EXPECT_EQ(nlohmann::json::parse(o.out)["error"], "bad_input") << args;
  }
}

TEST(CliRun, DirectoryAsSceneIsBadInputNamingIt) {
  const fs::path d = temp_dir("dirscene");
  const fs::path scene = d / "scene.json";
  fs::create_directories(scene);
  const Outcome o = run_cli("run " + scene.string() + " --out " + (d / "out").string() + " --json");
  EXPECT_EQ(o.code, 2);
  ASSERT_TRUE(nlohmann::json::accept(o.out)) << o.out;
  const auto j = nlohmann::json::parse(o.out);
  EXPECT_EQ(j["error"], "bad_input");
  EXPECT_EQ(j["field"], "scene");
  const std::string detail = j["detail"];
  EXPECT_NE(detail.find(scene.string()), std::string::npos) << detail;
  EXPECT_NE(detail.find("is a directory"), std::string::npos) << detail;
  EXPECT_FALSE(fs::exists(d / "out"));
  EXPECT_FALSE(fs::exists(d / "out.partial"));
  fs::remove_all(d);
}

TEST(CliRun, DirectoryAsInitialConfigurationIsBadInputNamingIt) {
  const fs::path d = temp_dir("dirbed");
  fs::create_directories(d / "bed");
  write(d / "scene.json", R"({"preset": "paper-fast", "initial": {"type": "file", "path": "bed"}})");
  const Outcome o = run_cli("run " + (d / "scene.json").string() + " --out " + (d / "out").string() + " --json");
  EXPECT_EQ(o.code, 2);
  ASSERT_TRUE(nlohmann::json::accept(o.out)) << o.out;
  const auto j = nlohmann::json::parse(o.out);
  EXPECT_EQ(j["field"], "initial.path");
  const std::string detail = j["detail"];
  EXPECT_NE(detail.find((d / "bed").string()), std::string::npos) << detail;
  EXPECT_NE(detail.find("is a directory"), std::string::npos) << detail;
  EXPECT_FALSE(fs::exists(d / "out"));
  fs::remove_all(d);
}

// analyze, submit and demo read their files before anything else (no server is reached).
TEST(CliRun, OtherCommandsRefuseADirectoryAsAnInputFile) {
  const fs::path d = temp_dir("dirinputs");
  const std::string dir = (d / "folder").string();
  fs::create_directories(dir);
  write(d / "scene.json", R"({"preset": "paper-fast"})");
  write(d / "bed.txt", "10e-6 10e-6 10e-6 2e-6\n");
  const std::string scene = (d / "scene.json").string(), bed = (d / "bed.txt").string();
  for (const std::string& args :
       {"analyze " + bed + " --scene " + dir, "analyze " + dir + " --scene " + scene,
        "submit " + dir + " --server http://127.0.0.1:1", "demo --sweep " + dir}) {
    const Outcome o = run_cli(args, true);
    EXPECT_EQ(o.code, 2) << args << "\n" << o.out;
    EXPECT_EQ(std::count(o.out.begin(), o.out.end(), '\n'), 1) << args << "\n" << o.out;
    EXPECT_NE(o.out.find("'" + dir + "' is a directory"), std::string::npos) << args << "\n" << o.out;
  }
  fs::remove_all(d);
}

// analyze reads a run's own final.xyz (extended XYZ), given as the file or as the run's folder
// (the scene then from its result.json), and measures the run's own final φ and z to the bit;
// errors in CONFIG name the file (not the scene key "initial.path"), and a LAMMPS data file
// gets a line on what it is.
TEST(CliRun, AnalyzeReadsARunsFinalXyzAndNamesItsFile) {
  const fs::path d = temp_dir("analyze");
  // Twelve spheres in touching columns, pressed together by 0.25 % of a radius, 10 steps.
  {
    std::ofstream bed(d / "bed.txt");
    bed.precision(17);
    const double r = 2e-6, dent = 5e-9;
    for (double x : {8e-6, 12e-6 - dent})
      for (double y : {8e-6, 12e-6 - dent})
        for (int k = 0; k < 3; ++k) bed << x << ' ' << y << ' ' << r + k * (2 * r - dent) << ' ' << r << '\n';
  }
  write(d / "bed.json", R"({"preset": "paper-fast", "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
    "initial": {"type": "file", "path": "bed.txt"}, "run": {"steps": 10}, "inner_box_margin": "2 um"})");
  const std::string scene = (d / "bed.json").string(), out = (d / "out").string();
  ASSERT_EQ(run_cli("run " + scene + " --out " + out + " --force --quiet").code, 0);
  std::ifstream result(out + "/result.json");
  const nlohmann::json r = nlohmann::json::parse(result);
  for (const std::string& args : {"analyze " + out + "/final.xyz --scene " + scene, "analyze " + out}) {
    const Outcome xyz = run_cli(args);
    ASSERT_EQ(xyz.code, 0) << args << "\n" << xyz.out;
    const nlohmann::json a = nlohmann::json::parse(xyz.out);
    EXPECT_EQ(a["packing_fraction"].get<double>(), r["packing_fraction"]["final"].get<double>()) << args;
    EXPECT_EQ(a["coordination_number"].get<double>(), r["coordination_number"]["final"].get<double>()) << args;
    EXPECT_EQ(a["particles"].get<int>(), r["scene"]["n"].get<int>()) << args;
    EXPECT_FALSE(a["inner_box_m"]["empty"].get<bool>()) << args;
    EXPECT_TRUE(a["warnings"].empty()) << args;
  }
  // The scene's own initial file is not read: CONFIG is the packing (here the scene's file is
  // gone, and its size distribution, 1–1.5 µm, would not hold CONFIG's 2 µm spheres).
  write(d / "gone.json", R"({"preset": "paper-fast", "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
    "initial": {"type": "file", "path": "gone.txt", "sha256": ")" + std::string(64, '0') + R"("}, "n": 7,
    "size_distribution": {"type": "uniform", "r_min": "1 um", "r_max": "1.5 um"}, "inner_box_margin": "2 um"})");
  const Outcome gone = run_cli("analyze " + out + "/final.xyz --scene " + (d / "gone.json").string(), true);
  ASSERT_EQ(gone.code, 0) << gone.out;
  EXPECT_EQ(nlohmann::json::parse(gone.out)["packing_fraction"].get<double>(), r["packing_fraction"]["final"].get<double>());
  // Nor is a placement scene's n (the preset's 5000 would not fit this box) held against its box.
  write(d / "placed.json", R"({"preset": "paper-fast", "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
    "inner_box_margin": "2 um"})");
  const Outcome placed = run_cli("analyze " + out + "/final.xyz --scene " + (d / "placed.json").string(), true);
  ASSERT_EQ(placed.code, 0) << placed.out;
  EXPECT_EQ(nlohmann::json::parse(placed.out)["packing_fraction"].get<double>(), r["packing_fraction"]["final"].get<double>());
  EXPECT_GT(r["coordination_number"]["final"].get<double>(), 2.0);  // the spheres touch
  const Outcome data = run_cli("analyze " + out + "/final.data --scene " + scene, true);
  EXPECT_EQ(data.code, 2) << data.out;
  EXPECT_NE(data.out.find(out + "/final.data: "), std::string::npos) << data.out;
  EXPECT_EQ(data.out.find("initial.path"), std::string::npos) << data.out;
  EXPECT_NE(data.out.find("is a LAMMPS data file"), std::string::npos) << data.out;
  EXPECT_NE(data.out.find("final.xyz holds the same packing"), std::string::npos) << data.out;
  // So is it as a run's initial file, and as the scene itself.
  write(d / "from_data.json", R"({"preset": "paper-fast", "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
    "initial": {"type": "file", "path": "out/final.data"}, "run": {"steps": 10}})");
  const Outcome initial = run_cli("run " + (d / "from_data.json").string() + " --out " + (d / "o1").string() + " --quiet", true);
  EXPECT_EQ(initial.code, 2) << initial.out;
  EXPECT_NE(initial.out.find("initial.path: "), std::string::npos) << initial.out;
  EXPECT_NE(initial.out.find("is a LAMMPS data file"), std::string::npos) << initial.out;
  const Outcome as_scene = run_cli("run " + out + "/final.data --out " + (d / "o2").string() + " --quiet", true);
  EXPECT_EQ(as_scene.code, 2) << as_scene.out;
  EXPECT_NE(as_scene.out.find("is a LAMMPS data file, not a scene"), std::string::npos) << as_scene.out;
  // A folder without a final packing, and one that is no run's.
  fs::remove(out + "/final.xyz");
  const Outcome none = run_cli("analyze " + out, true);
  EXPECT_EQ(none.code, 2) << none.out;
  EXPECT_NE(none.out.find("final.xyz: does not exist"), std::string::npos) << none.out;
  fs::create_directories(d / "other");
  std::ofstream(d / "other" / "result.json") << "{}\n";
  const Outcome no_scene = run_cli("analyze " + (d / "other").string(), true);
  EXPECT_EQ(no_scene.code, 2) << no_scene.out;
  EXPECT_NE(no_scene.out.find("holds no \"scene\""), std::string::npos) << no_scene.out;
  // With --scene, a folder's final.xyz needs no result.json beside it.
  fs::create_directories(d / "copy");
  fs::copy_file(out + "/final.data", d / "copy" / "final.xyz");  // not XYZ: its error names the copy
  const Outcome copy = run_cli("analyze " + (d / "copy").string() + " --scene " + scene, true);
  EXPECT_EQ(copy.code, 2) << copy.out;
  EXPECT_NE(copy.out.find((d / "copy" / "final.xyz").string() + ": "), std::string::npos) << copy.out;
  EXPECT_NE(copy.out.find("is a LAMMPS data file"), std::string::npos) << copy.out;
  // Options: --scene needs its value, and an unknown one is named as an option.
  const Outcome bare = run_cli("analyze " + out + " --scene", true);
  EXPECT_EQ(bare.code, 2) << bare.out;
  EXPECT_NE(bare.out.find("--scene needs a value"), std::string::npos) << bare.out;
  const Outcome unknown = run_cli("analyze " + out + " --sceen " + scene, true);
  EXPECT_EQ(unknown.code, 2) << unknown.out;
  EXPECT_NE(unknown.out.find("unknown option --sceen"), std::string::npos) << unknown.out;
  fs::remove_all(d);
}

// A scene of 40 spheres for 60 ms, several seconds' run, to be stopped by a signal; `extra`
// adds its fields.
static void write_long_run(const std::string& path, const std::string& extra) {
  write(path, R"({"preset": "paper-fast", "n": 40,
    "box": {"lx": "20 um", "ly": "20 um", "lz": "30 um"},
    "size_distribution": {"type": "uniform", "r_min": "1 um", "r_max": "2 um"},
    "run": {"time": "60 ms"}, "inner_box_margin": "2 um")" + extra + "}");
}

// A background job started with SIGINT ignored keeps ignoring it during the run (a SIGTERM
// still stops it).
TEST(CliRun, AnIgnoredSigintStaysIgnored) {
  const fs::path d = temp_dir("sigign");
  const std::string scene = (d / "scene.json").string(), out = (d / "out").string();
  write_long_run(scene, "");
  const pid_t pid = fork();
  if (pid == 0) {
    std::freopen("/dev/null", "w", stdout);
    std::freopen("/dev/null", "w", stderr);
    signal(SIGINT, SIG_IGN);
    execl(GRANPACK_BINARY, GRANPACK_BINARY, "run", scene.c_str(), "--out", out.c_str(), "--quiet", nullptr);
    _exit(127);
  }
  ASSERT_GT(pid, 0);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (!fs::exists(d / "out.partial") && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  kill(pid, SIGINT);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  int status = 0;
  const pid_t ended = waitpid(pid, &status, WNOHANG);
  kill(pid, SIGTERM);
  if (ended == 0) waitpid(pid, &status, 0);
  EXPECT_EQ(ended, 0) << "the run ended on the SIGINT it was started ignoring";
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM);
  fs::remove_all(d);
}

// A run stopped by SIGTERM (a timeout, Slurm) leaves OUT.partial/ with its last checkpoint,
// says how to resume, still ends by the signal, and --resume continues from it into OUT.
TEST(CliRun, InterruptedRunLeavesItsCheckpointAndResumes) {
  const fs::path d = temp_dir("resume");
  const std::string scene = (d / "scene.json").string(), out = (d / "out").string();
  write_long_run(scene, R"(, "checkpoint_every": 20000)");
  const fs::path checkpoint = d / "out.partial" / "checkpoint" / "checkpoint.bin";
  const fs::path driver_state = checkpoint.string() + ".json";
  const std::string stderr_file = (d / "stderr.txt").string();

  const pid_t pid = fork();
  if (pid == 0) {
    std::freopen("/dev/null", "w", stdout);
    std::freopen(stderr_file.c_str(), "w", stderr);
    execl(GRANPACK_BINARY, GRANPACK_BINARY, "run", scene.c_str(), "--out", out.c_str(), "--quiet", nullptr);
    _exit(127);
  }
  ASSERT_GT(pid, 0);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  // The engine's state is written last of the two.
  while (!fs::exists(checkpoint) && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM) << "the run ended before its first checkpoint";
  // It says so, and how to go on, before it ends by the signal.
  std::ifstream said(stderr_file);
  const std::string message((std::istreambuf_iterator<char>(said)), std::istreambuf_iterator<char>());
  EXPECT_NE(message.find("stopped by SIGTERM"), std::string::npos) << message;
  EXPECT_NE(message.find("--resume " + checkpoint.string()), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_TRUE(fs::exists(checkpoint));
  EXPECT_TRUE(fs::exists(driver_state));

  // A checkpoint or driver state that is a directory is bad input naming it.
  fs::copy_file(checkpoint, d / "copy.bin");
  fs::create_directories(d / "copy.bin.json");
  for (const fs::path& from : {d / "copy.bin", d}) {
    const Outcome bad = run_cli("run " + scene + " --out " + (d / "other").string() + " --quiet --json --resume " +
                                from.string());
    EXPECT_EQ(bad.code, 2) << from << "\n" << bad.out;
    ASSERT_TRUE(nlohmann::json::accept(bad.out)) << bad.out;
    const auto j = nlohmann::json::parse(bad.out);
    EXPECT_EQ(j["field"], "checkpoint");
    EXPECT_NE(j["detail"].get<std::string>().find("is a directory"), std::string::npos) << j["detail"];
    EXPECT_FALSE(fs::exists(d / "other.partial")) << "a failed resume removes the staging folder it made";
  }
  // A failed resume into the run's own staging folder keeps it, checkpoint and all.
  const Outcome bad_into_own = run_cli("run " + scene + " --out " + out + " --quiet --json --resume " +
                                       (d / "copy.bin").string());
  EXPECT_EQ(bad_into_own.code, 2) << bad_into_own.out;
  EXPECT_TRUE(fs::exists(checkpoint));

  const Outcome resumed = run_cli("run " + scene + " --out " + out + " --quiet --json --resume " + checkpoint.string());
  ASSERT_EQ(resumed.code, 0) << resumed.out;
  EXPECT_TRUE(fs::exists(d / "out" / "result.json"));
  EXPECT_FALSE(fs::exists(d / "out.partial"));
  fs::remove_all(d);
}
