// Sweep specs: expansion into runs, seeds per design.md §5.13, parameter hashes, and the
// field named by every kind of bad sweep.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <functional>
#include <fstream>
#include <map>
#include <set>

#include "granpack/errors.hpp"
#include "granpack/scene.hpp"
#include "sweep_spec.hpp"

namespace granpack::service {
namespace {

using nlohmann::json;

json read_json(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  return json::parse(in);
}

// The InputError plan_sweep refuses `spec` with (a failure saying `what` was accepted, and an
// empty error, if none).
InputError refusal_of(const json& spec, const std::string& what) {
  try {
    plan_sweep(spec);
  } catch (const InputError& e) {
    return e;
  }
  ADD_FAILURE() << what << ": accepted";
  return InputError("", "");
}

json tiny_sweep() {
  return json::parse(R"({
    "name": "tiny",
    "scene": {"preset": "paper-fast", "n": 100, "box": {"lx": "30 um", "ly": "30 um", "lz": "40 um"}},
    "grid": {"distributions": ["gaussian", "uniform"], "epsilon": [0, "2 aJ", "5 aJ"], "realizations": 3},
    "seed": 11,
    "run": {"time": "0.2 ms"}
  })");
}

TEST(ServiceSweep, ExpandsOneRunPerCellRealizationMajor) {
  const SweepPlan plan = plan_sweep(tiny_sweep());
  ASSERT_EQ(plan.runs.size(), 2u * 3u * 3u);
  EXPECT_EQ(plan.distributions, (std::vector<std::string>{"gaussian", "uniform"}));
  ASSERT_EQ(plan.epsilon.size(), 3u);
  EXPECT_DOUBLE_EQ(plan.epsilon[1], 2e-18);
  std::set<std::tuple<int, int, int>> cells;
  for (std::size_t i = 0; i < plan.runs.size(); ++i) {
    const NewRun& r = plan.runs[i];
    cells.insert({r.distribution_index, r.epsilon_index, r.realization});
    EXPECT_EQ(r.realization, static_cast<int>(i / 6)) << "all cells of realization 0 come first";
    const Scene scene = parse_scene(json::parse(r.scene_json));
    EXPECT_DOUBLE_EQ(scene.cohesion.epsilon, r.epsilon);
    EXPECT_EQ(scene.size_distribution.name, r.distribution);
    EXPECT_EQ(scene.seed, r.seed);
    EXPECT_EQ(scene.n, 100);
    EXPECT_EQ(scene.run.kind, RunLength::Kind::Time);
    EXPECT_DOUBLE_EQ(scene.run.time, 2e-4);
    EXPECT_DOUBLE_EQ(scene.box.lx, 30e-6);
  }
  EXPECT_EQ(cells.size(), plan.runs.size());
  EXPECT_EQ(plan.max_attempts, 3);
  EXPECT_EQ(plan.spec["seed"], 11);
}

TEST(ServiceSweep, SeedDependsOnDistributionAndRealizationNotOnEpsilon) {
  const SweepPlan plan = plan_sweep(tiny_sweep());
  std::map<std::pair<int, int>, std::set<std::uint64_t>> seeds_by_cell;
  std::set<std::uint64_t> all;
  for (const auto& r : plan.runs) {
    seeds_by_cell[{r.distribution_index, r.realization}].insert(r.seed);
    all.insert(r.seed);
    EXPECT_EQ(r.seed, run_seed(11, r.distribution, r.realization));
  }
  for (const auto& [cell, seeds] : seeds_by_cell) EXPECT_EQ(seeds.size(), 1u) << "one seed across ε";
  EXPECT_EQ(all.size(), 6u) << "2 distributions × 3 realizations, all different";
  EXPECT_NE(run_seed(11, "gaussian", 0), run_seed(12, "gaussian", 0));
  // The label, not the position in the grid, names the distribution.
  json swapped = tiny_sweep();
  swapped["grid"]["distributions"] = {"uniform", "gaussian"};
  const SweepPlan other = plan_sweep(swapped);
  EXPECT_EQ(other.runs[0].distribution, "uniform");
  EXPECT_EQ(other.runs[0].seed, run_seed(11, "uniform", 0));
}

TEST(ServiceSweep, HashNamesTheParametersNotTheSweep) {
  const SweepPlan a = plan_sweep(tiny_sweep());
  json renamed = tiny_sweep();
  renamed["name"] = "another name";
  const SweepPlan b = plan_sweep(renamed);
  for (std::size_t i = 0; i < a.runs.size(); ++i) EXPECT_EQ(a.runs[i].param_hash, b.runs[i].param_hash);
  std::set<std::string> hashes;
  for (const auto& r : a.runs) hashes.insert(r.param_hash);
  EXPECT_EQ(hashes.size(), a.runs.size()) << "every cell and realization differs";
  json longer = tiny_sweep();
  longer["run"]["time"] = "0.3 ms";
  EXPECT_NE(plan_sweep(longer).runs[0].param_hash, a.runs[0].param_hash);
  const json scene = json::parse(a.runs[0].scene_json);
  EXPECT_NE(parameter_hash(scene, 1, "0.1.0"), parameter_hash(scene, 2, "0.1.0"));
  EXPECT_NE(parameter_hash(scene, 1, "0.1.0"), parameter_hash(scene, 1, "0.2.0"));
}

// Settings that change no stored figure name the same run: the thread count (bitwise the same
// results), checkpoints (resumed to the same bits) and the final configuration file (not
// stored). Those that do change one (the series and RDF are stored) name another.
TEST(ServiceSweep, HashLeavesOutWhatChangesNoStoredFigure) {
  const std::string base = plan_sweep(tiny_sweep()).runs[0].param_hash;
  const auto hash_with = [](const char* key, const json& value) {
    json spec = tiny_sweep();
    spec["scene"][key] = value;
    return plan_sweep(spec).runs[0].param_hash;
  };
  EXPECT_EQ(hash_with("threads", 2), base);
  EXPECT_EQ(hash_with("checkpoint_every", 1000), base);
  EXPECT_EQ(hash_with("outputs", {{"configuration", false}}), base);
  EXPECT_NE(hash_with("outputs", {{"rdf", false}}), base);
  EXPECT_NE(hash_with("outputs", {{"series", false}}), base);
  EXPECT_NE(hash_with("skin", "0.4 um"), base);
}

TEST(ServiceSweep, PresetShorthandAndDistributionObjects) {
  json spec = {{"preset", "paper-fast"},
               {"grid",
                {{"distributions", json::array({"levy-I", {{"label", "narrow"}, {"type", "gaussian"}, {"std_dev", "0.5 um"}}})},
                 {"epsilon", {"1 aJ"}},
                 {"realizations", 1}}}};
  const SweepPlan plan = plan_sweep(spec);
  ASSERT_EQ(plan.runs.size(), 2u);
  EXPECT_EQ(plan.runs[1].distribution, "narrow");
  const Scene narrow = parse_scene(json::parse(plan.runs[1].scene_json));
  EXPECT_DOUBLE_EQ(narrow.size_distribution.std_dev, 0.5e-6);
  EXPECT_EQ(narrow.size_distribution.kind, DistributionKind::Gaussian);
  EXPECT_DOUBLE_EQ(narrow.size_distribution.r_max, 7e-6) << "the preset's range is kept";
  EXPECT_EQ(parse_scene(json::parse(plan.runs[0].scene_json)).size_distribution.name, "levy-I");
}

struct BadSweep {
  const char* what;
  std::function<void(json&)> change;
  std::string field;
};

TEST(ServiceSweep, EveryBadSweepNamesItsField) {
  const std::vector<BadSweep> cases = {
      {"unknown key", [](json& s) { s["colour"] = "red"; }, "colour"},
      {"scene and preset", [](json& s) { s["preset"] = "paper"; }, "preset"},
      {"no scene", [](json& s) { s.erase("scene"); }, "scene"},
      {"unknown preset", [](json& s) { s.erase("scene"); s["preset"] = "nope"; }, "preset"},
      {"name not text", [](json& s) { s["name"] = 5; }, "name"},
      {"no grid", [](json& s) { s.erase("grid"); }, "grid"},
      {"unknown grid key", [](json& s) { s["grid"]["temperature"] = 1; }, "grid.temperature"},
      {"no realizations", [](json& s) { s["grid"].erase("realizations"); }, "grid.realizations"},
      {"zero realizations", [](json& s) { s["grid"]["realizations"] = 0; }, "grid.realizations"},
      {"fractional realizations", [](json& s) { s["grid"]["realizations"] = 1.5; }, "grid.realizations"},
      {"no ε", [](json& s) { s["grid"]["epsilon"] = json::array(); }, "grid.epsilon"},
      {"ε of the wrong unit", [](json& s) { s["grid"]["epsilon"][1] = "2 um"; }, "grid.epsilon[1]"},
      {"negative ε", [](json& s) { s["grid"]["epsilon"][2] = -1e-18; }, "grid.epsilon[2]"},
      {"repeated ε", [](json& s) { s["grid"]["epsilon"][2] = 2e-18; }, "grid.epsilon[2]"},
      {"unknown distribution", [](json& s) { s["grid"]["distributions"][1] = "cauchy"; }, "grid.distributions[1]"},
      {"repeated distribution", [](json& s) { s["grid"]["distributions"][1] = "gaussian"; }, "grid.distributions[1]"},
      {"distribution without label", [](json& s) { s["grid"]["distributions"][0] = {{"type", "gaussian"}}; },
       "grid.distributions[0].label"},
      {"bad distribution parameter",
       [](json& s) { s["grid"]["distributions"][0] = {{"label", "g"}, {"type", "gaussian"}, {"std_dev", "-1 um"}}; },
       "grid.distributions[0].std_dev"},
      {"negative seed", [](json& s) { s["seed"] = -1; }, "seed"},
      {"seed as text", [](json& s) { s["seed"] = "42"; }, "seed"},
      {"zero attempts", [](json& s) { s["max_attempts"] = 0; }, "max_attempts"},
      {"bad run length", [](json& s) { s["run"] = {{"time", "-1 ms"}}; }, "run.time"},
      {"two run lengths", [](json& s) { s["run"] = {{"time", "1 ms"}, {"steps", 10}}; }, "run"},
      {"no run length", [](json& s) { s["run"] = json::object(); }, "run"},
      {"zero steps", [](json& s) { s["run"] = {{"steps", 0}}; }, "run.steps"},
      {"negative steps", [](json& s) { s["run"] = {{"steps", -5}}; }, "run.steps"},
      {"zero steps in the scene",
       [](json& s) {
         s.erase("run");
         s["scene"]["run"] = {{"steps", 0}};
       },
       "scene.run.steps"},
      {"unknown run key", [](json& s) { s["run"] = {{"steps", 10}, {"foo", 1}}; }, "run.foo"},
      {"bad scene field", [](json& s) { s["scene"]["n"] = -5; }, "scene.n"},
      {"unknown scene field", [](json& s) { s["scene"]["colour"] = 1; }, "scene.colour"},
      {"too many runs", [](json& s) { s["grid"]["realizations"] = 10000; }, "grid"},
      {"more spheres than the box holds", [](json& s) { s["scene"]["n"] = 100000; }, "scene.n"},
      {"a name of 201 characters", [](json& s) { s["name"] = std::string(201, 'x'); }, "name"},
      {"a name with a newline", [](json& s) { s["name"] = "a\nb"; }, "name"},
      {"a name with an 8-bit escape", [](json& s) { s["name"] = "a\xc2\x9b" "31m"; }, "name"},
      {"a name with a line separator", [](json& s) { s["name"] = "a\xe2\x80\xa8" "b"; }, "name"},
      {"a name with a direction override", [](json& s) { s["name"] = "a\xe2\x80\xae" "b"; }, "name"},
      {"a distribution too wide for the box",
       [](json& s) {
         s["grid"]["distributions"][1] = {{"label", "wide"}, {"type", "uniform"}, {"r_min", "1 um"}, {"r_max", "20 um"}};
       },
       "grid.distributions[1]"},
      {"an invalid run length in the scene, which the sweep's replaces",
       [](json& s) { s["scene"]["run"] = {{"time", "-1 ms"}}; }, "scene.run.time"},
      {"a seed in the scene, which every run's would replace", [](json& s) { s["scene"]["seed"] = 5; }, "scene.seed"},
      {"a restitution the viscoelastic model does not use", [](json& s) { s["scene"]["material"] = {{"restitution", 0.9}}; },
       "scene.material.restitution"},
      // Every run would fail at once: the engine refuses a dt above its stability limits.
      {"a preset whose dt the engine refuses (paper-literal's 1 µs)",
       [](json& s) { s["scene"]["preset"] = "paper-literal"; }, "scene.dt"},
      // Every run would be refused before its first step: more than 1e15 steps of its dt.
      {"a run of more than 1e15 steps", [](json& s) { s["run"] = {{"time", "1e9 s"}}; }, "run.time"},
      {"a fixed dt over the LJ limit of the largest ε only",
       [](json& s) {
         s["scene"]["dt"] = "2e-9 s";
         s["grid"]["epsilon"] = {0, "1e-9 J"};
       },
       "scene.dt"},
      {"a label with an escape",
       [](json& s) { s["grid"]["distributions"][0] = {{"label", "g\x1b[31m"}, {"type", "gaussian"}}; },
       "grid.distributions[0].label"},
  };
  for (const auto& c : cases) {
    json spec = tiny_sweep();
    c.change(spec);
    const InputError e = refusal_of(spec, c.what);
    EXPECT_EQ(e.field(), c.field) << c.what << ": " << e.what();
    EXPECT_FALSE(e.detail().empty()) << c.what;
  }
  EXPECT_THROW(plan_sweep(json::array()), InputError);
  for (const int steps : {0, -5}) {  // refused in the same words whatever the sign
    json spec = tiny_sweep();
    spec["run"] = {{"steps", steps}};
    EXPECT_EQ(refusal_of(spec, std::to_string(steps) + " steps").detail(), "must be at least 1 in a sweep") << steps;
  }
  // An integer above 2^63 is named as it was written, not as the int64 it wraps to.
  for (const char* key : {"realizations", "max_attempts"}) {
    json spec = tiny_sweep();
    (std::string(key) == "realizations" ? spec["grid"][key] : spec[key]) = std::uint64_t{18446744073709551615u};
    const InputError e = refusal_of(spec, std::string(key) + " 2^64 - 1");
    EXPECT_NE(std::string(e.what()).find("18446744073709551615 is outside"), std::string::npos) << e.what();
  }
}

// Every run of a sweep whose settle test could never run would fail before its first step
// (run_scene's check): sampled every 0.5 ms, the test could first run at 0.5 ms, after the
// runs' max_time of 0.4 ms. The sweep is refused at submission, naming the first such cell;
// sampled every 0.2 ms, it is accepted.
TEST(ServiceSweep, ASettleTestThatCouldNeverRunIsRefusedAtSubmission) {
  json spec = tiny_sweep();
  spec["run"] = {{"until_settled", {{"max_time", "0.4 ms"}, {"min_time", 0}, {"window", "0.1 ms"}}}};
  spec["scene"]["sample_interval"] = "0.2 ms";
  EXPECT_EQ(plan_sweep(spec).runs.size(), 18u);
  spec["scene"]["sample_interval"] = "0.5 ms";
  const InputError e = refusal_of(spec, "a settle test first possible after max_time");
  EXPECT_EQ(e.field(), "scene.sample_interval");
  EXPECT_NE(std::string(e.what()).find("distribution 'gaussian' at ε = 0 J: "), std::string::npos) << e.what();
  EXPECT_NE(std::string(e.what()).find("could never settle"), std::string::npos) << e.what();
}

// Near max_time the settle test's outcome depends on dt (its times are whole steps), and a
// placement's dt lies between those of an r_min and of an r_max sphere: a cell whose test
// could not run at the first but could at the second is left to its runs. Found here: a
// sampling interval of j steps of the r_max dt whose test, with max_time a quarter of such a
// step short of it, could run at that dt and not at the r_min one. Half as long a max_time
// misses at both, and is refused.
TEST(ServiceSweep, ASettleTestOnlyTheDtOfAnRMinSphereMissesIsLeftToTheRuns) {
  json spec = tiny_sweep();
  spec["grid"]["distributions"] = {"gaussian"};
  spec["grid"]["epsilon"] = {0};
  spec["grid"]["realizations"] = 1;
  spec.erase("run");
  json scene_json = spec["scene"];
  scene_json["size_distribution"] = {{"type", "gaussian"}};
  Scene scene = parse_scene(scene_json);
  scene.run.kind = RunLength::Kind::UntilSettled;
  scene.run.settle.min_time = 0;
  scene.run.settle.window = 1e-12;  // one sample
  const double dt_lo = stability_limits_before_placement(scene, scene.size_distribution.r_min).dt_chosen;
  const double dt_hi = stability_limits_before_placement(scene, scene.size_distribution.r_max).dt_chosen;
  ASSERT_LT(dt_lo, dt_hi);
  const auto runs_at = [&](double dt) {
    try {
      check_settle_test_can_run(scene, dt);
      return true;
    } catch (const InputError&) {
      return false;
    }
  };
  int j = 1000;
  for (; j < 2000; ++j) {
    scene.sample_interval = j * dt_hi;
    scene.run.time = scene.sample_interval - dt_hi / 4;
    if (runs_at(dt_hi) && !runs_at(dt_lo)) break;
  }
  ASSERT_LT(j, 2000) << "no such interval found";
  spec["scene"]["sample_interval"] = scene.sample_interval;
  spec["run"] = {{"until_settled", {{"max_time", scene.run.time}, {"min_time", 0}, {"window", 1e-12}}}};
  EXPECT_EQ(plan_sweep(spec).runs.size(), 1u);
  spec["run"]["until_settled"]["max_time"] = scene.sample_interval / 2;
  EXPECT_EQ(refusal_of(spec, "a settle test that could run at neither dt").field(), "scene.sample_interval");
}

// With the restitution model, the restitution is the model's.
TEST(ServiceSweep, ARestitutionIsTakenWithTheRestitutionModel) {
  json spec = tiny_sweep();
  spec["scene"]["material"] = {{"restitution", 0.9}, {"damping_model", "restitution"}};
  EXPECT_EQ(plan_sweep(spec).runs.size(), 18u);
}

// A sweep that starts from a file: named by an absolute path, one distribution and one
// realization (the file's spheres are every run's, and nothing is placed), and pinned by the
// file's SHA-256 in the canonical scene, so that a changed file is a new parameter set and a
// worker refuses a file changed after the sweep was planned.
TEST(ServiceSweep, AFileSceneIsPinnedByItsDigest) {
  const auto dir = std::filesystem::temp_directory_path() / ("granpack-sweep-file-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string bed = (dir / "bed.txt").string();
  const auto write_bed = [&](double z) {
    std::ofstream(bed) << "10e-6 10e-6 " << z << " 2e-6\n20e-6 20e-6 " << z << " 2e-6\n";
  };
  write_bed(10e-6);
  json spec = tiny_sweep();
  spec["scene"].erase("n");
  spec["scene"]["initial"] = {{"type", "file"}, {"path", bed}};
  spec["grid"]["distributions"] = {"uniform"};
  spec["grid"]["realizations"] = 1;
  const SweepPlan plan = plan_sweep(spec);
  ASSERT_EQ(plan.runs.size(), 3u);
  const json scene = json::parse(plan.runs[0].scene_json);
  ASSERT_TRUE(scene["initial"].contains("sha256"));
  EXPECT_EQ(scene["initial"]["sha256"].get<std::string>().size(), 64u);
  EXPECT_EQ(parse_scene(scene).initial.sha256, scene["initial"]["sha256"]);  // the file as planned
  // The file is read once, every cell checked on that packing; every run's scene is still what
  // reading it gives.
  for (const auto& run : plan.runs) {
    const json planned = json::parse(run.scene_json);
    EXPECT_EQ(to_json(parse_scene(planned)), planned) << "ε index " << run.epsilon_index;
  }

  // A dt the engine refuses for the file's packing is refused at submission, as for placement.
  json too_coarse = spec;
  too_coarse["scene"]["dt"] = "10 us";  // the limits of these 2 µm spheres are ~1.3 µs
  {
    const InputError e = refusal_of(too_coarse, "a dt over the limits");
    EXPECT_EQ(e.field(), "scene.dt");
    EXPECT_NE(std::string(e.what()).find("exceeds the stability limits"), std::string::npos) << e.what();
  }

  write_bed(12e-6);  // the same count, other positions
  EXPECT_NE(plan_sweep(spec).runs[0].param_hash, plan.runs[0].param_hash);
  try {
    parse_scene(scene);  // as a worker, or granpack run of the run's scene, reads it
    ADD_FAILURE() << "a changed file accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "initial.sha256");
    EXPECT_NE(std::string(e.what()).find("has changed since this scene was written"), std::string::npos) << e.what();
  }

  json counted = spec;
  counted["scene"]["n"] = 2;  // the file's count, given
  EXPECT_EQ(plan_sweep(counted).runs.size(), 3u);
  const std::string malformed = (dir / "malformed.txt").string();
  std::ofstream(malformed) << "10e-6 10e-6 10e-6 2e-6\n20e-6 20e-6 z 2e-6\n";
  const struct {
    const char* what;
    std::function<void(json&)> change;
    const char* field;
    const char* says;
  } bad[] = {
      // Refused as relative whether or not the planner's own folder holds such a file (it
      // would have opened it, or named the path it resolved against its folder).
      {"relative path", [](json& s) { s["scene"]["initial"]["path"] = "bed.txt"; }, "scene.initial.path", "is relative"},
      {"two distributions", [](json& s) { s["grid"]["distributions"] = {"uniform", "gaussian"}; }, "grid.distributions",
       "give one distribution"},
      {"two realizations", [](json& s) { s["grid"]["realizations"] = 2; }, "grid.realizations", "give 1"},
      // The file's checks, made on the one packing read: each cell's distribution against its
      // radii, n against its count, its lines, its pin; and a bad file before the grid's rules.
      {"a distribution below the file's radii",
       [](json& s) {
         s["grid"]["distributions"] = json::array(
             {{{"label", "small"}, {"type", "uniform"}, {"r_min", "0.5 um"}, {"r_max", "1.5 um"}}});
       },
       "grid.distributions[0].r_max", "below the largest radius in initial.path"},
      {"n not the file's count", [](json& s) { s["scene"]["n"] = 3; }, "scene.n", "does not match the 2 spheres"},
      {"a pin the file does not match",
       [](json& s) { s["scene"]["initial"]["sha256"] = std::string(64, '0'); }, "scene.initial.sha256",
       "has changed since"},
      {"a malformed file", [&](json& s) { s["scene"]["initial"]["path"] = malformed; }, "scene.initial.path:2",
       "is not a number"},
      {"a malformed file and two distributions",
       [&](json& s) {
         s["scene"]["initial"]["path"] = malformed;
         s["grid"]["distributions"] = {"uniform", "gaussian"};
       },
       "scene.initial.path:2", "is not a number"},
  };
  for (const auto& c : bad) {
    json b = spec;
    c.change(b);
    const InputError e = refusal_of(b, c.what);
    EXPECT_EQ(e.field(), c.field) << c.what << ": " << e.what();
    EXPECT_NE(std::string(e.what()).find(c.says), std::string::npos) << c.what << ": " << e.what();
  }
  std::filesystem::remove_all(dir);
}

// The name's limit counts characters, as the schema's maxLength does, not bytes.
TEST(ServiceSweep, NamesOfTwoHundredCharactersInAnyScriptAreAccepted) {
  json spec = tiny_sweep();
  std::string name;
  for (int k = 0; k < 200; ++k) name += "\xc3\xa9";  // é, two bytes
  spec["name"] = name;
  EXPECT_EQ(plan_sweep(spec).name, name);
}

TEST(ServiceSweep, SchemaFileListsTheKeysThePlannerAccepts) {
  const json schema = read_json(std::string(GRANPACK_SCHEMA_DIR) + "/sweep.schema.json");
  std::set<std::string> top, grid;
  for (const auto& item : schema["properties"].items()) top.insert(item.key());
  for (const auto& item : schema["properties"]["grid"]["properties"].items()) grid.insert(item.key());
  EXPECT_EQ(top, std::set<std::string>(sweep_keys().begin(), sweep_keys().end()));
  EXPECT_EQ(grid, std::set<std::string>(sweep_grid_keys().begin(), sweep_grid_keys().end()));
  EXPECT_EQ(schema["additionalProperties"], false);
  const SweepLimits limits;
  EXPECT_EQ(schema["properties"]["grid"]["properties"]["realizations"]["maximum"], limits.max_realizations);
  EXPECT_EQ(schema["properties"]["max_attempts"]["maximum"], limits.max_attempts);
}

TEST(ServiceSweep, DemoSweepExpands) {
  const json demo = read_json(std::string(GRANPACK_EXAMPLES_DIR) + "/demo-sweep.json");
  const SweepPlan plan = plan_sweep(demo);
  EXPECT_EQ(plan.runs.size(), plan.distributions.size() * plan.epsilon.size() * plan.realizations);
  EXPECT_GE(plan.epsilon.size(), 4u) << "the φ(ε) fit needs at least 4 distinct ε";
}

}  // namespace
}  // namespace granpack::service
