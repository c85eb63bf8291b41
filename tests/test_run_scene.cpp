// The driver: a small settling scene end to end, the governor's refusals, cancel, resume.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <fstream>
#include <random>
#include <unistd.h>

#include "granpack/errors.hpp"
#include "granpack/simulation.hpp"

using namespace granpack;

namespace {

// 300 spheres of 1–3 µm in a 30×30×40 µm box, paper-fast material: falls ~3 ms, settles by ~6 ms.
Scene small_scene() {
  Scene s = parse_scene(nlohmann::json{{"preset", "paper-fast"},
                                       {"n", 300},
                                       {"box", {{"lx", 30e-6}, {"ly", 30e-6}, {"lz", 40e-6}}},
                                       {"size_distribution", {{"type", "uniform"}, {"r_min", 1e-6}, {"r_max", 3e-6}}},
                                       {"run", {{"time", 6e-3}}},
                                       {"inner_box_margin", 3e-6}});
  return s;
}

// The InputError `attempt` throws (a failure saying `not_refused`, and an empty error, if none).
InputError refusal(const std::function<void()>& attempt, const std::string& not_refused) {
  try {
    attempt();
  } catch (const InputError& e) {
    return e;
  }
  ADD_FAILURE() << not_refused;
  return InputError("", "");
}

// The message of the SimulationError a run of `scene` ends with (a failure, and "", if none).
std::string blow_up_message(const Scene& scene) {
  try {
    run_scene(scene, 1);
  } catch (const SimulationError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no blow-up";
  return "";
}

bool all_finite(const RunResult& r) {
  for (const auto& s : r.series)
    if (!std::isfinite(s.packing_fraction) || !std::isfinite(s.coordination_number) ||
        !std::isfinite(s.ke_translational) || !std::isfinite(s.ke_rotational))
      return false;
  for (const Vec3& x : r.final_packing.position)
    if (!x.allFinite()) return false;
  return std::isfinite(r.phi_final) && std::isfinite(r.z_final);
}

// Runs `scene` (seed `seed`) with a checkpoint every `every` steps into `dir` and stops it
// right after the first one is written: the files a resume starts from.
void stop_after_first_checkpoint(Scene scene, std::int64_t every, const std::filesystem::path& dir, std::uint64_t seed) {
  scene.checkpoint_every = every;
  RunControl first;
  first.checkpoint_dir = dir.string();
  first.cancelled = [&dir] { return std::filesystem::exists(dir / "checkpoint.bin"); };
  EXPECT_THROW(run_scene(scene, seed, first), Cancelled);
}

}  // namespace

TEST(RunScene, SmallBedFallsAndPacks) {
  const Scene scene = small_scene();
  const RunResult r = run_scene(scene, 11);
  ASSERT_TRUE(all_finite(r));
  std::printf("phi0 %.4f phi %.4f z %.3f KE/N %.3e J dt %.3e s (%s) steps %lld\n", r.phi_initial, r.phi_final,
              r.z_final, r.ke_final_translational + r.ke_final_rotational, r.dt, r.limits.limiting.c_str(),
              static_cast<long long>(r.steps));
  EXPECT_EQ(r.final_packing.size(), 300u);
  EXPECT_NEAR(r.sim_time, 6e-3, r.dt);
  // Spheres start suspended (φ0 ≈ 0.2–0.3) and end in a bed well above that but below
  // random close packing; touching spheres carry the bed (z > 2).
  EXPECT_LT(r.phi_initial, 0.35);
  EXPECT_GT(r.phi_final, 0.45);
  EXPECT_LT(r.phi_final, 0.70);
  EXPECT_GT(r.z_final, 2.0);
  EXPECT_GT(r.series.size(), 10u);
  for (const Vec3& x : r.final_packing.position) {
    EXPECT_GE(x.z(), 0.0);
    EXPECT_LE(x.z(), 40e-6);
  }
  EXPECT_EQ(r.rdf.r.size(), 150u);
  const nlohmann::json j = to_json(r);
  EXPECT_EQ(j["packing_fraction"]["final"].get<double>(), r.phi_final);
  EXPECT_TRUE(j["cost"].contains("us_per_particle_step"));
  // The time loop and the analysis after it are two parts of the run's wall time.
  EXPECT_GT(r.analysis_seconds, 0.0);
  const double loop_seconds =
      1e-6 * r.us_per_particle_step * static_cast<double>(r.steps) * static_cast<double>(r.final_packing.size());
  EXPECT_GT(loop_seconds, 0.0);
  EXPECT_LE(loop_seconds + r.analysis_seconds, r.wall_seconds);
  EXPECT_EQ(j["cost"]["analysis_seconds"].get<double>(), r.analysis_seconds);
  // At least the first build; a short run of falling spheres rebuilds far less than every step.
  EXPECT_GE(j["cost"]["neighbor_rebuilds"].get<long>(), 1);
  EXPECT_LT(j["cost"]["neighbor_rebuilds"].get<long>(), j["cost"]["steps"].get<long>());
}

TEST(RunScene, SameSeedSameResultDifferentSeedDifferent) {
  Scene scene = small_scene();
  scene.run.time = 2e-4;
  const RunResult a = run_scene(scene, 5), b = run_scene(scene, 5), c = run_scene(scene, 6);
  ASSERT_EQ(a.final_packing.size(), b.final_packing.size());
  for (std::size_t i = 0; i < a.final_packing.size(); ++i) {
    EXPECT_EQ(a.final_packing.position[i], b.final_packing.position[i]);
    EXPECT_EQ(a.final_packing.velocity[i], b.final_packing.velocity[i]);
  }
  EXPECT_NE(a.final_packing.position[0], c.final_packing.position[0]);
}

TEST(RunScene, PaperLiteralIsRefusedNamingTheLimits) {
  Scene scene = parse_scene(nlohmann::json{{"preset", "paper-literal"}, {"n", 200}});
  try {
    run_scene(scene, 1);
    FAIL() << "paper-literal must be refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "dt");
    const std::string msg = e.what();
    EXPECT_NE(msg.find("damping"), std::string::npos) << msg;
    EXPECT_NE(msg.find("Hertz"), std::string::npos) << msg;
    EXPECT_NE(msg.find("x over"), std::string::npos) << msg;
  }
}

TEST(RunScene, RequestedDtAboveLimitIsRefusedAndBelowIsTaken) {
  Scene scene = small_scene();
  scene.run.time = 1e-5;
  const RunResult auto_run = run_scene(scene, 1);
  scene.dt.automatic = false;
  scene.dt.value = 1.5 * auto_run.limits.dt_max;
  EXPECT_THROW(run_scene(scene, 1), InputError);
  scene.dt.value = 0.5 * auto_run.limits.dt_max;
  EXPECT_EQ(run_scene(scene, 1).dt, scene.dt.value);
}

// Five spheres placed from 1–7 µm radii: a fixed dt is measured against the limits of the
// spheres placed (those "auto" takes), so a dt above the limits of a 1 µm sphere that this
// placement does not hold is taken, and with allow_unstable a dt above them is warned of. A
// sweep's check before placement takes the distribution's smallest sphere and refuses it,
// saying so.
TEST(RunScene, FixedDtIsMeasuredAgainstThePlacedSpheresAndASweepsCheckAgainstRMin) {
  Scene scene = parse_scene(nlohmann::json{{"preset", "paper-fast"},
                                           {"n", 5},
                                           {"box", {{"lx", "30 um"}, {"ly", "30 um"}, {"lz", "40 um"}}},
                                           {"run", {{"steps", 10}}}});
  const RunResult auto_run = run_scene(scene, 1);
  Packing probe;
  probe.radius = {scene.size_distribution.r_min};
  probe.position = {Vec3(scene.box.lx, scene.box.ly, scene.box.lz) / 2.0};
  const double at_r_min = stability_limits(scene, probe).dt_max;
  ASSERT_LT(at_r_min, 0.5 * auto_run.limits.dt_max) << "this placement's smallest sphere should be well above r_min";
  scene.dt.automatic = false;
  scene.dt.value = 0.9 * auto_run.limits.dt_max;
  const RunResult fixed = run_scene(scene, 1);
  EXPECT_EQ(fixed.dt, scene.dt.value);
  EXPECT_TRUE(fixed.warnings.empty());
  {
    const InputError e = refusal([&] { check_time_step_before_placement(scene); },
                                 "a dt above the limits of an r_min sphere passed the sweep's check");
    EXPECT_EQ(e.field(), "dt");
    EXPECT_NE(std::string(e.what()).find("r_min = 1e-06 m), which a realization may place"), std::string::npos)
        << e.what();
  }
  scene.dt.value = 1.1 * auto_run.limits.dt_max;
  EXPECT_THROW(run_scene(scene, 1), InputError);
  scene.dt.allow_unstable = true;
  const RunResult unstable = run_scene(scene, 1);
  ASSERT_FALSE(unstable.warnings.empty());
  EXPECT_NE(unstable.warnings.back().find("allow_unstable"), std::string::npos) << unstable.warnings.back();
}

// A restitution given with the viscoelastic damping model, which does not read it, is run as
// the model has it and said to be unused; under the restitution model it is the model's.
TEST(RunScene, ARestitutionTheViscoelasticModelDoesNotUseIsSaidToBeUnused) {
  nlohmann::json j{{"preset", "paper-fast"},
                   {"n", 5},
                   {"box", {{"lx", "30 um"}, {"ly", "30 um"}, {"lz", "40 um"}}},
                   {"run", {{"steps", 10}}}};
  EXPECT_TRUE(run_scene(parse_scene(j), 1).warnings.empty());
  j["material"] = {{"restitution", 0.9}};
  const RunResult unused = run_scene(parse_scene(j), 1);
  ASSERT_EQ(unused.warnings.size(), 1u);
  EXPECT_NE(unused.warnings[0].find("material.restitution 0.9 is not used: the damping model is viscoelastic"),
            std::string::npos)
      << unused.warnings[0];
  nlohmann::json plain = j;
  plain.erase("material");
  EXPECT_EQ(unused.ke_final_translational, run_scene(parse_scene(plain), 1).ke_final_translational);
  j["material"] = {{"restitution", 0.9}, {"damping_model", "restitution"}};
  EXPECT_TRUE(run_scene(parse_scene(j), 1).warnings.empty());
}

// A scene whose fall makes every limit zero has no step to take (gravity's work across its
// box, 1e300 m/s² over 1e10 m, past a double's range; the spheres are placed first, and the
// governor's overlap search in that box, 1e10 m tall and 50 µm wide, must not ask for a cell
// every 50 µm up it); a run of more steps than
// 1e15 (past which an int64 step count wraps and the run was "done" at once) is refused
// naming its field; a sampling interval longer than the run samples its ends only.
TEST(RunScene, NoUsableStepOrTooManyStepsIsRefusedAndALongSamplingIntervalSamplesTheEnds) {
  Scene scene = small_scene();
  scene.gravity = Vec3(0, 0, -1e300);
  scene.box.lz = 1e10;
  for (const bool by_hand : {false, true}) {  // a dt given by hand is measured against those limits
    scene.dt.automatic = !by_hand;
    scene.dt.value = 1e-9;
    scene.dt.allow_unstable = by_hand;
    {
      const InputError e = refusal([&] { run_scene(scene, 1); }, "a scene with no usable dt ran");
      EXPECT_EQ(e.field(), "dt");
      EXPECT_NE(std::string(e.what()).find("no usable time step"), std::string::npos) << e.what();
    }
  }
  // The same from a cohesion pulling past a double's range (1e300 J), which it names.
  scene = small_scene();
  scene.cohesion.epsilon = 1e300;
  {
    const InputError e = refusal([&] { run_scene(scene, 1); }, "a scene with no usable dt ran");
    EXPECT_EQ(e.field(), "dt");
    EXPECT_NE(std::string(e.what()).find("the cohesion's pull into contact (2ε/M̄, ε = 1e+300 J)"), std::string::npos)
        << e.what();
  }
  for (const RunLength::Kind kind : {RunLength::Kind::Time, RunLength::Kind::UntilSettled}) {
    scene = small_scene();
    scene.run.kind = kind;
    scene.run.time = 1e9;  // ~1e18 steps of the auto dt
    {
      const InputError e = refusal([&] { run_scene(scene, 1); }, "a run of ~1e18 steps ran");
      EXPECT_EQ(e.field(), kind == RunLength::Kind::Time ? "run.time" : "run.until_settled.max_time");
      EXPECT_NE(std::string(e.what()).find("more than 1e15"), std::string::npos) << e.what();
    }
  }
  scene = small_scene();
  scene.run.time = 1e-6;
  scene.sample_interval = 1e300;
  const RunResult ends = run_scene(scene, 1);
  EXPECT_EQ(ends.steps, static_cast<std::int64_t>(std::ceil(1e-6 / ends.dt - 1e-9)));
  ASSERT_EQ(ends.series.size(), 2u) << "t = 0 and the run's end";
  EXPECT_EQ(ends.series.front().time, 0.0);
  EXPECT_NEAR(ends.series.back().time, ends.steps * ends.dt, 1e-12);
}

// A settle test that could never run before max_time is refused before step 1: sampled every
// 0.5 ms in a run of at most 0.4 ms, or every 0.25 ms with a 0.4 ms window (two samples: the
// first test at 0.5 ms). Every 0.2 ms it can, from 0.2 ms on; a sampling interval that is not
// a whole number of steps is taken in steps, as the run samples (min_time at the 10th sample
// of a third of it, which a division rounds up, is not the 11th).
TEST(RunScene, ASettleTestThatCouldNeverRunIsRefused) {
  Scene scene = small_scene();
  scene.run.kind = RunLength::Kind::UntilSettled;
  scene.run.time = 4e-4;
  scene.run.settle.min_time = 0;
  auto refused = [&](double interval, double window, const std::string& first_at) {
    Scene s = scene;
    s.sample_interval = interval;
    s.run.settle.window = window;
    {
      const InputError e = refusal([&] { run_scene(s, 1); }, "sampled every " + std::to_string(interval) +
                                                                  " s with a window of " + std::to_string(window) +
                                                                  " s: ran");
      EXPECT_EQ(e.field(), "sample_interval");
      EXPECT_NE(std::string(e.what()).find("could never settle"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("t = " + first_at), std::string::npos) << e.what();
    }
  };
  refused(5e-4, 1e-4, "0.0005 s");
  refused(2.5e-4, 4e-4, "0.0005 s");
  Scene fine = scene;
  fine.sample_interval = 2e-4;
  fine.run.settle.window = 1e-4;
  EXPECT_NO_THROW(run_scene(fine, 1));
  // A third of the run's time, a whole number of steps: the 3rd sample is at max_time.
  Scene thirds = scene;
  thirds.dt.automatic = false;
  thirds.dt.value = 1e-8;
  thirds.run.time = 3e-6;
  thirds.sample_interval = 1e-6;
  thirds.run.settle.window = 1e-6;
  thirds.run.settle.min_time = 3e-6;  // 3e-6 / 1e-6 is 2.9999999999999996 in doubles
  EXPECT_NO_THROW(run_scene(thirds, 1));
}

// The inner box and the settle test assume a bed on the floor: gravity off −z, or none, is
// run, and said.
TEST(RunScene, GravityOffMinusZIsWarnedOf) {
  for (const Vec3& g : {Vec3(-9.81, 0, 0), Vec3(0, 0, 9.81), Vec3(0, 1e-3, -9.81)}) {
    Scene scene = small_scene();
    scene.gravity = g;
    scene.run.kind = RunLength::Kind::Steps;
    scene.run.steps = 2;
    const RunResult r = run_scene(scene, 1);
    ASSERT_EQ(r.warnings.size(), 1u) << g.transpose();
    EXPECT_NE(r.warnings[0].find("gravity is not along -z"), std::string::npos) << r.warnings[0];
  }
  Scene none = small_scene();
  none.gravity = Vec3(0, 0, -0.0);
  none.run.kind = RunLength::Kind::Steps;
  none.run.steps = 2;
  const RunResult r = run_scene(none, 1);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("there is no gravity"), std::string::npos) << r.warnings[0];
  EXPECT_NE(r.warnings[0].find("counts as settled"), std::string::npos) << r.warnings[0];
  Scene down = small_scene();
  down.run.kind = RunLength::Kind::Steps;
  down.run.steps = 2;
  EXPECT_TRUE(run_scene(down, 1).warnings.empty());
}

// `"lx": 80` is 80 m: spheres of micrometres fill ~1e-19 of such a box, which is said.
TEST(RunScene, ABoxFarTooLargeForItsSpheresIsWarnedOf) {
  Scene scene = small_scene();
  scene.box = Box{30, 30, 40};
  scene.run.kind = RunLength::Kind::Steps;
  scene.run.steps = 2;
  const RunResult r = run_scene(scene, 1);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings[0].find("bare numbers, which are metres"), std::string::npos) << r.warnings[0];
  EXPECT_LT(r.phi_initial_box, 1e-15);
}

TEST(RunScene, AllowUnstableRunsAndTheBlowUpIsCaughtNotWritten) {
  Scene scene = small_scene();
  scene.dt.automatic = false;
  scene.dt.allow_unstable = true;
  Packing probe;
  probe.radius = {1e-6};
  probe.position = {Vec3(5e-6, 5e-6, 5e-6)};
  scene.dt.value = 40 * stability_limits(scene, probe).dt_max;
  // A few steps, before anything can go wrong: the result says what it was run with.
  Scene few = scene;
  few.run.time = 3 * scene.dt.value;
  const RunResult short_run = run_scene(few, 1);
  ASSERT_EQ(short_run.warnings.size(), 1u);
  EXPECT_NE(short_run.warnings[0].find("times the stability limit"), std::string::npos) << short_run.warnings[0];
  EXPECT_NE(short_run.warnings[0].find("allow_unstable"), std::string::npos) << short_run.warnings[0];
  scene.run.time = 2000 * scene.dt.value;
  try {
    run_scene(scene, 1);
    ADD_FAILURE() << "no blow-up";
  } catch (const SimulationError& e) {
    EXPECT_NE(std::string(e.what()).find("too large for this scene"), std::string::npos) << e.what();
    EXPECT_EQ(std::string(e.what()).find("cohesion"), std::string::npos) << e.what();
  }
}

// A cohesion far too strong for the material (1 fJ against paper-fast's Y = 1e5 Pa, or a
// unit slip) blows up at any dt: the message names the cohesion as well as the step.
TEST(RunScene, ABlowUpUnderStrongCohesionNamesTheCohesion) {
  Scene scene = small_scene();
  scene.cohesion.epsilon = 1e-15;
  scene.run.time = 2e-4;
  // Either as the cause beside dt, or, where the impact it speeds up is foreseen too deep for
  // the material, in what speeds it up.
  const std::string msg = blow_up_message(scene);
  EXPECT_TRUE(msg.find("or the cohesion (ε = 1e-15 J)") != std::string::npos ||
              msg.find("the cohesion's pull, ε = 1e-15 J") != std::string::npos)
      << msg;
}

// Gravity 1e5 g over the box: the fastest impact the governor foresees presses the smallest
// spheres ~3× their radius into each other at paper-fast's Y = 1e5 Pa, whatever dt. The
// blow-up says that, not that dt is too large.
TEST(RunScene, ABlowUpOfAMaterialTooSoftForItsFallNamesTheMaterial) {
  Scene scene = small_scene();
  scene.gravity = Vec3(0, 0, -1e6);
  scene.run.time = 2e-4;
  const std::string msg = blow_up_message(scene);
  EXPECT_NE(msg.find("Young's modulus 1e+05 Pa is likely too small"), std::string::npos) << msg;
  EXPECT_NE(msg.find("a smaller dt then gives the same blow-up"), std::string::npos) << msg;
  EXPECT_EQ(msg.find("too large for this scene"), std::string::npos) << msg;
}

TEST(RunScene, ASphereThatLeavesTheBoxIsNamed) {
  // Spheres 3 and 5 shoot up through the lid in the first step; the error names one of them.
  Scene scene = small_scene();
  scene.dt.automatic = false;
  scene.dt.allow_unstable = true;
  scene.dt.value = 1e-6;
  Packing p;
  for (int k = 0; k < 8; ++k) {
    p.radius.push_back(1.5e-6);
    p.position.push_back(Vec3(4e-6 + 3.2e-6 * k, 15e-6, k == 3 || k == 5 ? 38e-6 : 5e-6));
    p.velocity.push_back(Vec3(0, 0, k == 3 || k == 5 ? 10.0 : 0.0));
  }
  Simulation sim(scene, p);
  try {
    sim.step(1);
    ADD_FAILURE() << "no error";
  } catch (const SimulationError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("left the box"), std::string::npos) << msg;
    EXPECT_TRUE(msg.find("sphere 3 ") != std::string::npos || msg.find("sphere 5 ") != std::string::npos) << msg;
  }
}

TEST(RunScene, CancelFlagStopsTheRun) {
  Scene scene = small_scene();
  RunControl control;
  int polls = 0;
  control.cancelled = [&polls] { return ++polls > 3; };
  EXPECT_THROW(run_scene(scene, 1, control), Cancelled);
  EXPECT_EQ(polls, 4);
}

class ResumedRun : public ::testing::TestWithParam<double> {};

// Without and with cohesion (the checkpoint then carries the long cohesion list too), in a
// dense box so that contacts with tangential history are live at the checkpoint.
TEST_P(ResumedRun, EndsBitwiseIdentical) {
  Scene scene = small_scene();
  scene.n = 250;
  scene.box = Box{20e-6, 20e-6, 20e-6};
  scene.inner_box_margin = 2e-6;
  scene.cohesion.epsilon = GetParam();
  scene.run.time = 3e-4;
  const RunResult whole = run_scene(scene, 3);
  const auto dir = std::filesystem::temp_directory_path() / ("granpack-resume-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  stop_after_first_checkpoint(scene, 2000, dir, 3);
  RunControl second;
  second.resume_from = (dir / "checkpoint.bin").string();
  const RunResult resumed = run_scene(scene, 3, second);
  ASSERT_EQ(resumed.steps, whole.steps);
  for (std::size_t i = 0; i < whole.final_packing.size(); ++i) {
    ASSERT_EQ(whole.final_packing.position[i], resumed.final_packing.position[i]) << i;
    ASSERT_EQ(whole.final_packing.velocity[i], resumed.final_packing.velocity[i]) << i;
    ASSERT_EQ(whole.final_packing.spin[i], resumed.final_packing.spin[i]) << i;
  }
  ASSERT_EQ(whole.series.size(), resumed.series.size());
  EXPECT_EQ(whole.series.back().packing_fraction, resumed.series.back().packing_fraction);
  std::filesystem::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(RunScene, ResumedRun, ::testing::Values(0.0, 5e-18));

// A checkpoint goes on with the scene and seed that wrote it: another material, ε, gravity,
// dt or seed is refused naming the first field that differs, while a longer run, other
// outputs, other RDF shells (taken at the end only) and another thread count are the same run
// continued.
TEST(RunScene, AResumeByAnotherSceneOrSeedIsRefusedNamingTheField) {
  Scene scene = small_scene();
  scene.run.time = 2e-5;
  const auto dir = std::filesystem::temp_directory_path() / ("granpack-other-scene-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  stop_after_first_checkpoint(scene, 500, dir, 3);
  RunControl second;
  second.resume_from = (dir / "checkpoint.bin").string();
  const std::vector<std::pair<std::function<void(Scene&)>, std::string>> others = {
      {[](Scene& s) { s.material.youngs_modulus *= 2; }, "its material.youngs_modulus is"},
      {[](Scene& s) { s.cohesion.epsilon = 1e-18; }, "its cohesion.epsilon is 0.0, this one's 1e-18"},
      {[](Scene& s) { s.gravity.z() = -1.0; }, "its gravity is [0.0,0.0,-9.81], this one's [0.0,0.0,-1.0]"},
      {[](Scene& s) { s.dt.safety_factor = 0.5; }, "its dt_safety_factor is"},
      {[](Scene& s) { s.box.lz = 50e-6; }, "its box.lz is"},
  };
  for (const auto& [change, says] : others) {
    Scene other = scene;
    change(other);
    {
      const InputError e = refusal([&] { run_scene(other, 3, second); }, std::string(says) + ": resumed");
      EXPECT_EQ(e.field(), "checkpoint");
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  }
  {
    const InputError e = refusal([&] { run_scene(scene, 4, second); }, "another seed resumed");
    EXPECT_NE(std::string(e.what()).find("its seed is 3, this one's 4"), std::string::npos) << e.what();
  }
  // A run that would end before the checkpoint's step: refused, naming its length.
  for (const bool by_steps : {false, true}) {
    Scene shorter = scene;
    if (by_steps) {
      shorter.run.kind = RunLength::Kind::Steps;
      shorter.run.steps = 100;
    } else {
      shorter.run.time = 1e-6;
    }
    {
      const InputError e = refusal([&] { run_scene(shorter, 3, second); }, "a shorter run resumed");
      EXPECT_EQ(e.field(), by_steps ? "run.steps" : "run.time");
      EXPECT_NE(std::string(e.what()).find("before the checkpoint's step 500"), std::string::npos) << e.what();
    }
  }
  Scene longer = scene;
  longer.run.time = 3e-5;
  longer.threads = 2;
  longer.rdf_shells = scene.rdf_shells / 2;
  longer.rdf_shell_width = 2 * scene.rdf_shell_width;
  const RunResult resumed = run_scene(longer, 3, second);
  EXPECT_NEAR(resumed.sim_time, 3e-5, resumed.dt);
  EXPECT_EQ(resumed.rdf.r.size(), static_cast<std::size_t>(longer.rdf_shells)) << "the resumed run's shells";
  std::filesystem::remove_all(dir);
}

// A run without the series measures no z between its ends: resumed with the series, its
// samples would show z = 0 where none was measured. Refused; resumed as it was, it goes on.
TEST(RunScene, ACheckpointWithoutTheSeriesIsNotResumedWithIt) {
  Scene scene = small_scene();
  scene.run.time = 2e-5;
  scene.outputs.series = false;
  const auto dir = std::filesystem::temp_directory_path() / ("granpack-no-series-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  stop_after_first_checkpoint(scene, 500, dir, 3);
  RunControl second;
  second.resume_from = (dir / "checkpoint.bin").string();
  Scene with_series = scene;
  with_series.outputs.series = true;
  {
    const InputError e = refusal([&] { run_scene(with_series, 3, second); }, "resumed with the series");
    EXPECT_EQ(e.field(), "outputs.series");
    EXPECT_NE(std::string(e.what()).find("samples have no z"), std::string::npos) << e.what();
  }
  const RunResult resumed = run_scene(scene, 3, second);
  EXPECT_NEAR(resumed.sim_time, 2e-5, resumed.dt);
  std::filesystem::remove_all(dir);
}

// A run stopped between the checkpoint's two files: the driver state (written first) is ahead
// of the engine's state. Here the second checkpoint's engine state cannot be written (a folder
// stands where its temporary file goes), so the run fails with the series of step 2000 beside
// the state of step 1000. The resume drops the samples past step 1000 and ends with the
// whole run's series, sample for sample. A driver state behind its engine state is refused.
TEST(RunScene, AStopBetweenTheCheckpointFilesLeavesTheSeriesAheadAndTheResumeTrimsIt) {
  namespace fs = std::filesystem;
  Scene scene = small_scene();
  scene.run.time = 3e-4;
  const RunResult whole = run_scene(scene, 3);
  const auto root = fs::temp_directory_path() / ("granpack-between-" + std::to_string(::getpid()));
  fs::remove_all(root);
  const auto dir = root / "a";
  Scene every_1000 = scene;
  every_1000.checkpoint_every = 1000;
  RunControl first;
  first.checkpoint_dir = dir.string();
  first.cancelled = [&] {
    if (fs::exists(dir / "checkpoint.bin") && !fs::exists(root / "early.json")) {
      fs::copy_file(dir / "checkpoint.bin.json", root / "early.json");
      fs::create_directories(dir / "checkpoint.bin.tmp");
    }
    return false;
  };
  EXPECT_THROW(run_scene(every_1000, 3, first), SimulationError);
  EXPECT_EQ(nlohmann::json::parse(std::ifstream(dir / "checkpoint.bin.json"))["step"], 2000);
  EXPECT_EQ(nlohmann::json::parse(std::ifstream(root / "early.json"))["step"], 1000);

  RunControl resume;
  resume.resume_from = (dir / "checkpoint.bin").string();
  const RunResult resumed = run_scene(scene, 3, resume);
  ASSERT_EQ(resumed.series.size(), whole.series.size());
  for (std::size_t k = 0; k < whole.series.size(); ++k) {
    EXPECT_EQ(resumed.series[k].time, whole.series[k].time) << k;
    EXPECT_EQ(resumed.series[k].packing_fraction, whole.series[k].packing_fraction) << k;
    EXPECT_EQ(resumed.series[k].coordination_number, whole.series[k].coordination_number) << k;
  }

  // The state of step 2000 with the series of step 1000.
  fs::remove_all(dir / "checkpoint.bin.tmp");
  stop_after_first_checkpoint(scene, 2000, root / "b", 3);
  fs::copy_file(root / "early.json", root / "b" / "checkpoint.bin.json", fs::copy_options::overwrite_existing);
  resume.resume_from = (root / "b" / "checkpoint.bin").string();
  {
    const InputError e =
        refusal([&] { run_scene(scene, 3, resume); }, "resumed from a driver state behind its checkpoint");
    EXPECT_EQ(e.field(), "checkpoint");
    EXPECT_NE(std::string(e.detail()).find("behind its checkpoint's step 2000"), std::string::npos) << e.detail();
  }
  // Not a driver state at all.
  std::ofstream(root / "b" / "checkpoint.bin.json") << "[[1, 2]]";
  EXPECT_THROW(run_scene(scene, 3, resume), InputError);
  fs::remove_all(root);
}

// The driver state beside a checkpoint carries a checksum of its contents: a state changed
// after it was written (here one sample of the series, still valid JSON) is refused as
// corrupt, as is a checksum that is not the state's; one without a checksum (as engines before
// it wrote them) is resumed as before, to the same end as the run not stopped.
TEST(RunScene, ADriverStateChangedAfterItWasWrittenIsRefusedAsCorrupt) {
  namespace fs = std::filesystem;
  Scene scene = small_scene();
  scene.run.time = 2e-5;
  const RunResult whole = run_scene(scene, 3);
  const auto dir = fs::temp_directory_path() / ("granpack-driver-sum-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  stop_after_first_checkpoint(scene, 500, dir, 3);
  const fs::path state = dir / "checkpoint.bin.json";
  const nlohmann::json written = nlohmann::json::parse(std::ifstream(state));
  ASSERT_TRUE(written.contains("checksum") && written["checksum"].is_string()) << written.dump();
  ASSERT_GE(written["series"].size(), 1u);
  RunControl resume;
  resume.resume_from = (dir / "checkpoint.bin").string();
  auto refused = [&](const nlohmann::json& j, const std::string& what) {
    std::ofstream(state, std::ios::trunc) << j.dump();
    {
      const InputError e = refusal([&] { run_scene(scene, 3, resume); }, std::string(what) + ": resumed");
      EXPECT_EQ(e.field(), "checkpoint") << what;
      EXPECT_NE(std::string(e.what()).find("is corrupt: its checksum does not match its contents"), std::string::npos)
          << what << ": " << e.what();
    }
  };
  nlohmann::json changed = written;
  changed["series"][0][1] = changed["series"][0][1].get<double>() + 0.125;  // phi at t = 0
  refused(changed, "a changed sample");
  nlohmann::json wrong = written;
  wrong["checksum"] = "0000000000000000";
  refused(wrong, "another checksum");
  wrong["checksum"] = 42;
  refused(wrong, "a checksum that is not a string");

  nlohmann::json unchecked = written;
  unchecked.erase("checksum");
  std::ofstream(state, std::ios::trunc) << unchecked.dump(2);  // indented: read as JSON, not as text
  const RunResult resumed = run_scene(scene, 3, resume);
  ASSERT_EQ(resumed.steps, whole.steps);
  ASSERT_EQ(resumed.series.size(), whole.series.size());
  EXPECT_EQ(resumed.series.front().packing_fraction, whole.series.front().packing_fraction);
  for (std::size_t i = 0; i < whole.final_packing.size(); ++i)
    ASSERT_EQ(whole.final_packing.position[i], resumed.final_packing.position[i]) << i;
  std::ofstream(state, std::ios::trunc) << written.dump(2);
  EXPECT_EQ(run_scene(scene, 3, resume).steps, whole.steps) << "the state as written, indented, resumes";
  fs::remove_all(dir);
}

TEST(RunScene, ResultsDoNotDependOnTheThreadCount) {
  // One thread scatters each pair's result onto both spheres; two split that pass in halves
  // (with one half empty at this size: test_physics_validation splits larger beds), each
  // thread first scattering the cohesion of its share of the spheres: all must add the same
  // terms in the same order.
  for (double eps : {0.0, 5e-18}) {
    SCOPED_TRACE(eps);
    // A dense, shallow box so that contacts form within a short run.
    Scene scene = small_scene();
    scene.n = 250;
    scene.box = Box{20e-6, 20e-6, 20e-6};
    scene.inner_box_margin = 2e-6;
    scene.run.time = 1e-3;
    scene.cohesion.epsilon = eps;
    scene.threads = 1;
    const RunResult one = run_scene(scene, 8);
    scene.threads = 2;
    const RunResult two = run_scene(scene, 8);
    ASSERT_EQ(one.steps, two.steps);
    ASSERT_GT(one.z_final, 0.5);  // the spheres touch: the contact sums were exercised
    for (std::size_t i = 0; i < one.final_packing.size(); ++i) {
      ASSERT_EQ(one.final_packing.position[i], two.final_packing.position[i]) << i;
      ASSERT_EQ(one.final_packing.spin[i], two.final_packing.spin[i]) << i;
    }
  }
}

TEST(RunScene, EachShortcutGivesTheFullModelsResult) {
  // μ = 0, μr = 0 and ε = 0 each let the engine skip work (no tangential history and spin,
  // no rolling term, no cohesion list). The full model with that coefficient at zero adds
  // exact zeros, so the results must be bitwise the same.
  struct Case {
    const char* name;
    double mu, mu_r, eps;
  };
  for (const Case& c : {Case{"mu = 0", 0.0, 0.002, 5e-18}, Case{"mu_r = 0", 0.3, 0.0, 5e-18},
                        Case{"eps = 0", 0.3, 0.002, 0.0}, Case{"all zero", 0.0, 0.0, 0.0}}) {
    SCOPED_TRACE(c.name);
    // A dense, shallow box so that contacts and cohesion act within a short run.
    Scene scene = small_scene();
    scene.n = 250;
    scene.box = Box{20e-6, 20e-6, 20e-6};
    scene.inner_box_margin = 2e-6;
    scene.run.time = 6e-4;
    scene.material.friction = c.mu;
    scene.material.rolling_friction = c.mu_r;
    scene.cohesion.epsilon = c.eps;
    const RunResult fast = run_scene(scene, 21);
    scene.skip_unused_terms = false;
    const RunResult full = run_scene(scene, 21);
    ASSERT_EQ(fast.steps, full.steps);
    EXPECT_GT(fast.phi_final, fast.phi_initial + 0.02);  // the bed is forming: contacts acted
    EXPECT_EQ(fast.phi_final, full.phi_final);
    for (std::size_t i = 0; i < fast.final_packing.size(); ++i) {
      ASSERT_EQ(fast.final_packing.position[i], full.final_packing.position[i]) << i;
      ASSERT_EQ(fast.final_packing.velocity[i], full.final_packing.velocity[i]) << i;
    }
  }
}

TEST(RunScene, CheckpointOfAnotherFormatOrNoneIsRefusedByName) {
  Scene scene = small_scene();
  Packing two;
  two.radius = {1e-6, 1e-6};
  two.position = {Vec3(5e-6, 5e-6, 5e-6), Vec3(10e-6, 5e-6, 5e-6)};
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("granpack_format_" + std::to_string(::getpid()) + ".checkpoint")).string();
  Simulation(scene, two).write_checkpoint(path);
  EXPECT_EQ(Simulation::from_checkpoint(scene, path).size(), 2u);
  auto message_of = [&](const std::string& p) {
    try {
      Simulation::from_checkpoint(scene, p);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  {  // the format digits (the magic's last two bytes) of an older engine
    std::FILE* f = std::fopen(path.c_str(), "r+b");
    ASSERT_NE(f, nullptr);
    std::fseek(f, 6, SEEK_SET);
    std::fwrite("01", 1, 2, f);
    std::fclose(f);
  }
  EXPECT_NE(message_of(path).find("format 01"), std::string::npos) << message_of(path);
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::fputs("not a checkpoint at all", f);
    std::fclose(f);
  }
  EXPECT_NE(message_of(path).find("not a granpack checkpoint"), std::string::npos) << message_of(path);
  std::filesystem::remove(path);
}

// 18×18×16 spheres of 1 µm on a cubic lattice, `spacing` apart centre to centre, the first
// `offset` from the walls (x, y, z; k, the z layer, runs fastest).
Packing cubic_lattice(double spacing, double offset) {
  Packing lattice;
  for (int i = 0; i < 18; ++i)
    for (int j = 0; j < 18; ++j)
      for (int k = 0; k < 16; ++k) {
        lattice.position.emplace_back(offset + i * spacing, offset + j * spacing, offset + k * spacing);
        lattice.radius.push_back(1e-6);
      }
  return lattice;
}

// That lattice squeezed by 0.5 % of a diameter, in a box of 38 × 38 × 34 µm (~2 MB of
// state): every sphere touches its neighbours from the first step. Velocities and spins
// uniform in ±speed and ±1e3 rad/s from `seed` (none where speed is 0).
Packing squeezed_lattice(std::uint64_t seed, double speed) {
  Packing lattice = cubic_lattice(1.99e-6, 1e-6);
  if (speed == 0) return lattice;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  auto uniform = [&] { return unit(rng); };
  for (std::size_t i = 0; i < lattice.size(); ++i) {
    lattice.velocity.emplace_back(speed * uniform(), speed * uniform(), speed * uniform());
    lattice.spin.emplace_back(1e3 * uniform(), 1e3 * uniform(), 1e3 * uniform());
  }
  return lattice;
}

// Two runs' states bit for bit: every sphere's position, velocity and spin; the first that
// differs is named.
::testing::AssertionResult same_motion(const Packing& a, const Packing& b) {
  if (a.size() != b.size()) return ::testing::AssertionFailure() << a.size() << " against " << b.size() << " spheres";
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a.position[i] != b.position[i] || a.velocity[i] != b.velocity[i] || a.spin[i] != b.spin[i])
      return ::testing::AssertionFailure() << "sphere " << i << " differs";
  return ::testing::AssertionSuccess();
}

TEST(RunScene, StreamedStoresGiveTheSameBits) {
  // Non-temporal stores change where the rows and records the drift and the kick write go,
  // not what they hold: forced on, a run must be bitwise the run with them off, on one
  // thread and on two. 18×18×16 spheres of 1 µm on a lattice squeezed by 0.5 % of a
  // diameter, with random velocities and spins, so that every sphere touches its neighbours
  // from the first step and the lane loads read the rows the kick wrote; 5184 spheres,
  // more than one thread's block of the drift and the kick, so both threads stream.
#if defined(__x86_64__) && defined(__GNUC__)
  if (!__builtin_cpu_supports("avx512f")) GTEST_SKIP() << "only the AVX-512 drift and kick stream; this CPU has none";
#else
  GTEST_SKIP() << "only the x86-64 AVX-512 drift and kick stream";
#endif
  Scene scene = small_scene();
  scene.box = Box{38e-6, 38e-6, 34e-6};
  scene.cohesion.epsilon = 5e-18;
  const Packing lattice = squeezed_lattice(12345, 1e-3);
  for (int threads : {1, 2}) {
    SCOPED_TRACE("threads " + std::to_string(threads));
    scene.threads = threads;
    scene.streaming_stores = Scene::StreamingStores::never;
    Simulation plain(scene, lattice);
    scene.streaming_stores = Scene::StreamingStores::always;
    Simulation streamed(scene, lattice);
    plain.step(60);
    streamed.step(60);
    ASSERT_GT(plain.contact_count(), 10000u);  // the lanes ran on most neighbour pairs
    ASSERT_TRUE(same_motion(plain.state(), streamed.state()));
  }
}

// The trial of memory paths (MemoryPathTrial) switches prefetch and streaming stores on and
// off from block to block of steps: a scene whose cache is taken as 1 MiB has it, on the
// 5184-sphere lattice (~2 MB, between a quarter of that and four times it), and gives the bits
// of one taken as 1 GiB (neither path, no trial). With cohesion (its scatter prefetches too),
// in uneven chunks (a chunk's ends are steps the trial does not time), on one thread and two,
// and with a skin small enough that the lists are rebuilt during the trial.
TEST(RunScene, TheMemoryPathTrialChangesNoBit) {
  Scene scene = small_scene();
  scene.box = Box{38e-6, 38e-6, 34e-6};
  scene.cohesion.epsilon = 5e-18;
  const Packing lattice = squeezed_lattice(777, 1e-2);
  const int chunks[] = {7, 1, 11, 3, 9, 2, 5, 10, 4, 8, 6, 11, 1, 9, 3, 10, 7, 2, 11, 5, 8, 4, 6, 9, 10, 3, 7, 11};
  for (double skin : {5e-7, 2e-8}) {
    for (int threads : {1, 2}) {
      SCOPED_TRACE("skin " + std::to_string(skin) + ", threads " + std::to_string(threads));
      scene.skin = skin;
      scene.threads = threads;
      scene.cache_bytes = std::size_t{1} << 20;
      Simulation tried(scene, lattice);
      scene.cache_bytes = std::size_t{1} << 30;
      Simulation plain(scene, lattice);
      bool seen[2][2] = {};
      int steps = 0;
      for (int chunk : chunks) {
        tried.step(chunk);
        steps += chunk;
        const MemoryPaths p = tried.memory_paths();
        if (!tried.memory_paths_tried()) seen[p.prefetch][p.stream] = true;
      }
      plain.step(steps);
      EXPECT_TRUE(tried.memory_paths_tried());
      EXPECT_TRUE(seen[0][0] && seen[1][0] && seen[1][1]) << "the trial took every choice";
      EXPECT_EQ(plain.memory_paths(), (MemoryPaths{false, false}));
      EXPECT_FALSE(plain.memory_paths_tried());
      if (skin < 1e-7) {
        EXPECT_GT(tried.neighbor_rebuilds(), 2);
      }
      ASSERT_GT(plain.contact_count(), 10000u);
      ASSERT_TRUE(same_motion(plain.state(), tried.state()));
    }
  }
}

// A state over four times the cache takes the guess, both paths, with no trial; one under a
// quarter of it neither; a trial that cannot time its steps gives up on the guess.
TEST(RunScene, OutsideTheTrialsBandTheGuessStands) {
  Scene scene = small_scene();
  scene.box = Box{38e-6, 38e-6, 34e-6};
  const Packing lattice = squeezed_lattice(1, 0);
  scene.cache_bytes = std::size_t{1} << 18;  // 256 KiB: ~2 MB is over four times it
  Simulation large(scene, lattice);
  large.step(200);
  EXPECT_FALSE(large.memory_paths_tried());
  EXPECT_EQ(large.memory_path_trials(), 0);
  EXPECT_EQ(large.memory_paths(), (MemoryPaths{true, true}));
  // In the band but stepped one step at a time (no step drifts ahead or is drifted): the
  // trial gives up within a block and leaves the guess, both paths.
  scene.cache_bytes = std::size_t{1} << 20;
  Simulation one_by_one(scene, lattice);
  for (int k = 0; k < 30; ++k) one_by_one.step(1);
  EXPECT_FALSE(one_by_one.memory_paths_tried());
  EXPECT_EQ(one_by_one.memory_path_trials(), 1);
  EXPECT_EQ(one_by_one.memory_paths(), (MemoryPaths{true, true}));
  scene.cache_bytes = std::size_t{1} << 30;
  Simulation small(scene, lattice);
  small.step(200);
  EXPECT_FALSE(small.memory_paths_tried());
  EXPECT_EQ(small.memory_path_trials(), 0);
  EXPECT_EQ(small.memory_paths(), (MemoryPaths{false, false}));
}

// A trial holds for the state it timed. The lattice above, 2.6 µm apart and drawn together
// uniformly (v = −rate·(x − centre), no gravity: no sphere touches another or a wall before
// the test ends), has no pair within Ri + Rj + skin = 2.5 µm at first and ~14 600 (the six
// nearest neighbours) once its spacing is under that: at the next list build its state has
// grown by ~0.4 (1.56 → 2.14 MB counted), and is tried anew where that is still in the band
// (a cache taken as 1 MiB) and takes the guess, both paths, where it has left the band
// (0.45 MiB: four times it, 1.89 MB, lies between). Either way the bits stay those of a run
// with no trial.
TEST(RunScene, AStateThatGrowsByAQuarterIsTriedAnewOrLeavesTheBand) {
  Scene scene = small_scene();
  scene.box = Box{50e-6, 50e-6, 46e-6};
  scene.gravity = Vec3::Zero();
  scene.skin = 5e-7;
  const double spacing0 = 2.6e-6, offset = 3e-6, listed = 2.5e-6;
  Packing lattice = cubic_lattice(spacing0, offset);
  const Vec3 centre(offset + 8.5 * spacing0, offset + 8.5 * spacing0, offset + 7.5 * spacing0);
  // About 300 steps of dt to come within the skin (dt: a run with the same speeds; the
  // governor's dt depends on them weakly, as v^-0.2 to v^-0.4): `rate` found by iterating.
  double rate = 1e4;
  for (int k = 0; k < 4; ++k) {
    lattice.velocity.clear();
    for (const Vec3& x : lattice.position) lattice.velocity.push_back(-rate * (x - centre));
    rate = (1.0 - listed / spacing0) / (300.0 * Simulation(scene, lattice).dt());
  }
  lattice.velocity.clear();
  for (const Vec3& x : lattice.position) lattice.velocity.push_back(-rate * (x - centre));

  for (std::size_t cache : {std::size_t{1} << 20, std::size_t{471859}}) {
    const bool stays_in_band = cache == std::size_t{1} << 20;
    SCOPED_TRACE(stays_in_band ? "cache 1 MiB" : "cache 0.45 MiB");
    scene.cache_bytes = cache;
    Simulation sim(scene, lattice);
    EXPECT_EQ(sim.memory_path_trials(), 1);
    const auto spacing = [&] { return spacing0 * (1.0 - rate * sim.time()); };
    // In chunks of 16 steps, whose ends the trial does not time.
    while (spacing() > listed && sim.step_count() < 1200) sim.step(16);
    EXPECT_GT(sim.step_count(), 150);
    EXPECT_TRUE(sim.memory_paths_tried()) << "the first trial had not ended when the lattice came within the skin";
    EXPECT_EQ(sim.memory_path_trials(), 1);
    // The first list build from here lists the neighbours (one comes every ~50 steps): a second
    // trial begins there, or the state leaves the band. A chunk later the second trial has
    // taken at most 16 of its 74 steps.
    const auto grown = [&] { return stays_in_band ? sim.memory_path_trials() > 1 : !sim.memory_paths_tried(); };
    while (!grown() && sim.step_count() < 1200) sim.step(16);
    ASSERT_TRUE(grown()) << "nothing changed by step " << sim.step_count() << ", spacing " << spacing();
    EXPECT_LT(spacing(), listed);
    if (stays_in_band) {
      EXPECT_EQ(sim.memory_path_trials(), 2);
      EXPECT_FALSE(sim.memory_paths_tried()) << "the second trial had ended a chunk after it began";
      while (!sim.memory_paths_tried() && sim.step_count() < 1200) sim.step(16);
      EXPECT_TRUE(sim.memory_paths_tried());
      EXPECT_EQ(sim.memory_path_trials(), 2);
    } else {
      EXPECT_EQ(sim.memory_path_trials(), 1);
      EXPECT_EQ(sim.memory_paths(), (MemoryPaths{true, true}));
    }
    // Nothing touched: the motion is free flight, so the comparison below checks only that the
    // trial's switches change no step (TheMemoryPathTrialChangesNoBit checks the bits of contacts).
    ASSERT_GT(spacing(), 2.05e-6);
    EXPECT_EQ(sim.contact_count(), 0u);
    scene.cache_bytes = std::size_t{1} << 30;
    Simulation plain(scene, lattice);
    plain.step(sim.step_count());
    EXPECT_EQ(plain.memory_path_trials(), 0);
    ASSERT_TRUE(same_motion(plain.state(), sim.state()));
  }
}

// A run's initial file is read when its scene is read and again when it runs: a queued run
// (whose worker reads the canonical scene, n included) refuses a file whose count has changed,
// and a resumed run takes its spheres' radii and masses from its checkpoint, whatever the file
// holds by then, and refuses a scene of another count (as the scene read anew gives it).
TEST(RunScene, AnInitialFileThatChangedBeforeTheRunOrTheResumeIsNotTakenForTheRunsOwn) {
  const auto dir = std::filesystem::temp_directory_path() / ("granpack-changed-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "bed.txt").string();
  const auto write_spheres = [&](int count, double radius) {
    std::ofstream out(path);
    for (int k = 0; k < count; ++k) out << 4e-6 + 3.5e-6 * (k % 7) << " 15e-6 " << 4e-6 + 4e-6 * (k / 7) << " " << radius << "\n";
  };
  write_spheres(14, 1.5e-6);
  const nlohmann::json j{{"preset", "paper-fast"},
                         {"box", {{"lx", 30e-6}, {"ly", 30e-6}, {"lz", 40e-6}}},
                         {"size_distribution", {{"type", "uniform"}, {"r_min", 1e-6}, {"r_max", 3e-6}}},
                         {"initial", {{"type", "file"}, {"path", path}}},
                         {"run", {{"steps", 4000}}},
                         {"inner_box_margin", 3e-6}};
  Scene scene = parse_scene(j);
  ASSERT_EQ(scene.n, 14);
  const RunResult whole = run_scene(scene, 1);

  stop_after_first_checkpoint(scene, 1000, dir / "checkpoint", 1);
  RunControl second;
  second.resume_from = (dir / "checkpoint" / "checkpoint.bin").string();

  write_spheres(14, 1.0e-6);  // the same count, other radii
  const RunResult resumed = run_scene(scene, 1, second);
  EXPECT_EQ(resumed.radii.mean, whole.radii.mean);
  EXPECT_EQ(resumed.phi_initial_box, whole.phi_initial_box);
  EXPECT_EQ(resumed.ke_final_translational, whole.ke_final_translational);
  EXPECT_EQ(resumed.phi_final, whole.phi_final);

  write_spheres(15, 1.5e-6);
  try {
    run_scene(parse_scene(j), 1, second);  // n from the file, as `granpack run --resume` reads it
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "checkpoint");
    EXPECT_NE(std::string(e.what()).find("its n is 14, this one's 15"), std::string::npos) << e.what();
  }
  // The canonical scene, as a worker reads it, names n: the file's new count is refused.
  {
    const InputError e = refusal([&] { parse_scene(to_json(scene)); }, "no error");
    EXPECT_EQ(e.field(), "n");
    EXPECT_NE(std::string(e.what()).find("14 does not match the 15 spheres"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

// Without outputs.series a run measures z only at the start and the end; the samples between
// (which the driver keeps for its own checks) are not output, so no series shows a z of 0 it
// never measured. φ, z and KE at the ends are those of the run with the series on.
TEST(RunScene, WithoutTheSeriesOnlyTheMeasuredEndsAreOutput) {
  Scene scene = small_scene();
  scene.run.kind = RunLength::Kind::Time;
  scene.run.time = 3e-3;
  scene.outputs.rdf = false;
  const RunResult with = run_scene(scene, 5);
  scene.outputs.series = false;
  const RunResult without = run_scene(scene, 5);
  ASSERT_GT(with.series.size(), 10u);
  ASSERT_EQ(without.series.size(), 2u);
  EXPECT_EQ(without.series.front().time, 0.0);
  EXPECT_EQ(without.series.back().time, with.series.back().time);
  EXPECT_EQ(without.series.front().coordination_number, with.series.front().coordination_number);
  EXPECT_EQ(without.series.back().coordination_number, with.series.back().coordination_number);
  EXPECT_GT(without.series.back().coordination_number, 0.0);
  EXPECT_EQ(without.series.back().packing_fraction, with.series.back().packing_fraction);
  EXPECT_EQ(without.z_final, with.z_final);
}

// The final inner box and its counts are in the result; a bed too shallow for its margins has
// an empty inner box, whose φ and z of 0 come with a warning rather than as measurements.
TEST(RunScene, TheInnerBoxIsReportedAndAnEmptyOneIsWarnedOf) {
  Scene scene = parse_scene(nlohmann::json{{"preset", "paper-fast"},
                                           {"n", 60},
                                           {"box", {{"lx", 30e-6}, {"ly", 30e-6}, {"lz", 40e-6}}},
                                           {"inner_box_margin", 12e-6},
                                           {"run", {{"time", 4e-3}}}});
  scene.outputs.rdf = false;
  const RunResult shallow = run_scene(scene, 1);
  EXPECT_TRUE(shallow.inner_final.empty());
  EXPECT_EQ(shallow.phi_final, 0.0);
  ASSERT_EQ(shallow.warnings.size(), 1u);
  EXPECT_NE(shallow.warnings[0].find("inner box is empty"), std::string::npos) << shallow.warnings[0];
  EXPECT_TRUE(to_json(shallow)["inner_box"]["empty"].get<bool>());

  scene.inner_box_margin = 3e-6;
  const RunResult deep = run_scene(scene, 1);
  EXPECT_TRUE(deep.warnings.empty());
  EXPECT_FALSE(deep.inner_final.empty());
  EXPECT_GT(deep.inner_box_particles, 0);
  EXPECT_LE(deep.rattlers, deep.inner_box_particles);
  const nlohmann::json j = to_json(deep);
  EXPECT_EQ(j["inner_box"]["particles"], deep.inner_box_particles);
  EXPECT_EQ(j["inner_box"]["lo_m"][2].get<double>(), 3e-6);  // the floor's margin
  EXPECT_EQ(j["coordination_number"]["rattlers"], deep.rattlers);
  EXPECT_TRUE(j["warnings"].empty());
}
