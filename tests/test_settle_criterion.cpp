// The until_settled stop: its z term read from a scene, and its effect on a real settling bed.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "granpack/errors.hpp"
#include "granpack/simulation.hpp"

using namespace granpack;

namespace {

// 300 spheres of 1–3 µm in a 30×30×40 µm box, paper-fast material. Measured (seed 1): KE/N and
// φ meet the old two-term criterion at 5.2 ms with z = 3.99, while z goes on rising to 4.60 by
// 11.5 ms, where the z band of the default criterion closes.
nlohmann::json small_bed_json() {
  return {{"preset", "paper-fast"},
          {"n", 300},
          {"box", {{"lx", "30 um"}, {"ly", "30 um"}, {"lz", "40 um"}}},
          {"size_distribution", {{"type", "uniform"}, {"r_min", 1e-6}, {"r_max", 3e-6}}},
          {"inner_box_margin", 3e-6},
          {"outputs", {{"series", true}, {"rdf", false}, {"configuration", false}}}};
}

Scene small_bed(double z_change, bool series = true) {
  nlohmann::json j = small_bed_json();
  j["run"] = {{"until_settled", {{"max_time", "20 ms"}, {"z_change", z_change}}}};
  j["outputs"]["series"] = series;
  return parse_scene(j);
}

long window_samples(const RunResult& r, const SettleCriterion& c) {
  return std::lround(c.window / (r.series.at(1).time - r.series.at(0).time));
}

// Largest − smallest z over the window that ends at sample i.
double z_band(const RunResult& r, long i, long window) {
  double lo = r.series.at(i).coordination_number, hi = lo;
  for (long k = i - window; k <= i; ++k) {
    lo = std::min(lo, r.series.at(k).coordination_number);
    hi = std::max(hi, r.series.at(k).coordination_number);
  }
  return hi - lo;
}

// The first sample (after min_time, with a full window behind it) at which all three conditions
// hold, evaluated here from the series alone; −1 if none.
long first_settled_sample(const RunResult& r, const SettleCriterion& c) {
  const long window = window_samples(r, c);
  for (long i = window; i < static_cast<long>(r.series.size()); ++i) {
    const SeriesSample& now = r.series[i];
    const SeriesSample& back = r.series[i - window];
    if (now.time < c.min_time) continue;
    if (now.ke_translational + now.ke_rotational < c.kinetic_energy_per_particle &&
        std::abs(now.packing_fraction - back.packing_fraction) < c.phi_change && z_band(r, i, window) < c.z_change)
      return i;
  }
  return -1;
}

// The default criterion's run of seed 1, shared by the tests that need it (10 s of stepping).
const RunResult& held_run() {
  static const RunResult r = run_scene(small_bed(SettleCriterion{}.z_change), 1);
  return r;
}

}  // namespace

TEST(SettleCriterionScene, ZChangeIsReadWrittenAndChecked) {
  EXPECT_EQ(parse_scene({{"preset", "paper-fast"}}).run.settle.z_change, SettleCriterion{}.z_change);
  const Scene s = small_bed(0.02);
  EXPECT_EQ(s.run.settle.z_change, 0.02);
  EXPECT_EQ(to_json(s)["run"]["until_settled"]["z_change"], 0.02);
  EXPECT_EQ(parse_scene(to_json(s)).run.settle, s.run.settle);
  for (double bad : {0.0, -0.1}) {
    nlohmann::json j = small_bed_json();
    j["run"] = {{"until_settled", {{"z_change", bad}}}};
    try {
      parse_scene(j);
      FAIL() << "z_change = " << bad << " must be refused";
    } catch (const InputError& e) {
      EXPECT_EQ(e.field(), "run.until_settled.z_change");
    }
  }
}

TEST(SettleCriterionRun, ZBandHoldsABedWhoseCoordinationStillRises) {
  const Scene without_z = small_bed(1e3);  // the band can never be that wide: the old criterion
  const Scene with_z = small_bed(SettleCriterion{}.z_change);
  const RunResult early = run_scene(without_z, 1);
  const RunResult& held = held_run();
  std::printf("without the z term: %.3f ms, z %.3f, phi %.4f; with it: %.3f ms, z %.3f, phi %.4f\n",
              early.sim_time * 1e3, early.z_final, early.phi_final, held.sim_time * 1e3, held.z_final,
              held.phi_final);
  ASSERT_TRUE(early.settled);
  ASSERT_TRUE(held.settled);
  ASSERT_GT(held.steps, early.steps);

  // Same seed, same stepping: the held run is the early one continued.
  const std::size_t stop = early.series.size() - 1;
  ASSERT_GT(held.series.size(), early.series.size());
  for (std::size_t i = 0; i <= stop; ++i) {
    ASSERT_EQ(held.series[i].time, early.series[i].time) << i;
    ASSERT_EQ(held.series[i].coordination_number, early.series[i].coordination_number) << i;
  }

  // Each run stops at the first sample where its criterion holds on its own series.
  EXPECT_EQ(first_settled_sample(early, without_z.run.settle), static_cast<long>(stop));
  EXPECT_EQ(first_settled_sample(held, with_z.run.settle), static_cast<long>(held.series.size()) - 1);

  // Where the old criterion stopped, z was still moving by more than the band, and it went on
  // rising: by 0.61 in the measurement above; 0.1 is far outside a few contacts (one contact
  // moves the inner-box mean z of this bed by ~0.01).
  const long window = window_samples(held, with_z.run.settle);
  EXPECT_GE(z_band(held, static_cast<long>(stop), window), with_z.run.settle.z_change);
  EXPECT_GT(held.z_final - early.z_final, 0.1);
  EXPECT_LT(z_band(held, static_cast<long>(held.series.size()) - 1, window), with_z.run.settle.z_change);
}

TEST(SettleCriterionRun, ZIsMeasuredForTheStopWithoutASeries) {
  // With no series written the run must still see z between its ends and stop where it would
  // with one.
  const RunResult& with_series = held_run();
  const RunResult without_series = run_scene(small_bed(SettleCriterion{}.z_change, false), 1);
  ASSERT_TRUE(without_series.settled);
  EXPECT_EQ(without_series.steps, with_series.steps);
  EXPECT_EQ(without_series.z_final, with_series.z_final);
}
