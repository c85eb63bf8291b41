// `granpack run` as a user meets it: exit codes, error messages, and that bad input or a
// failed run never leaves an output folder that looks complete.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

namespace fs = std::filesystem;

namespace {

struct Outcome {
  int code;
  std::string out;
};

Outcome run_cli(const std::string& args) {
  const std::string cmd = std::string(GRANPACK_BINARY) + " " + args + " 2>/dev/null";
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
  EXPECT_TRUE(j["kinetic_energy_per_particle"]["final"].is_number());
  EXPECT_EQ(j["seed"].get<std::uint64_t>(), 1u);
  EXPECT_GT(j["dt_s"].get<double>(), 0.0);
  EXPECT_GT(j["cost"]["steps"].get<long>(), 0);
  EXPECT_TRUE(j["engine_version"].is_string());
  // The LAMMPS data file names 40 atoms and lists them.
  std::ifstream data(d / "out" / "final.data");
  std::string text((std::istreambuf_iterator<char>(data)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("40 atoms"), std::string::npos);
  EXPECT_NE(text.find("Atoms # sphere"), std::string::npos);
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
