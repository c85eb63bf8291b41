// Kernel and per-step benchmarks on a settled bed. Prints µs per particle-step; these are
// figures, not tests. usage: build/bench/bench_engine [--benchmark_filter=...]
// GRANPACK_BENCH_N sets the bed size (default 2000 spheres, paper-fast, Gaussian 1–7 µm).
// GRANPACK_BENCH_BED names a file that keeps the settled bed between runs: read when it
// exists (configuration format), written after settling otherwise.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include "granpack/configuration_file.hpp"

#include "granpack/neighbor_list.hpp"
#include "granpack/observables.hpp"
#include "granpack/simulation.hpp"

using namespace granpack;

namespace {

Scene bed_scene() {
  const char* env = std::getenv("GRANPACK_BENCH_N");
  const int n = env ? std::atoi(env) : 2000;
  // The paper's box cross-section scaled with N so the bed height stays about the same.
  const double side = 80e-6 * std::sqrt(n / 5000.0);
  Scene s = parse_scene(nlohmann::json{{"preset", "paper-fast"},
                                       {"n", n},
                                       {"box", {{"lx", side}, {"ly", side}, {"lz", 100e-6}}},
                                       {"outputs", {{"series", false}, {"rdf", false}, {"configuration", true}}}});
  return s;
}

void write_bed(const char* path, const Packing& p) {
  std::FILE* out = std::fopen(path, "w");
  if (!out) return;
  for (std::size_t k = 0; k < p.size(); ++k) {
    const Vec3& x = p.position[k];
    const Vec3& v = p.velocity[k];
    const Vec3& w = p.spin[k];
    std::fprintf(out, "%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", x.x(), x.y(), x.z(), p.radius[k],
                 v.x(), v.y(), v.z(), w.x(), w.y(), w.z());
  }
  std::fclose(out);
}

// One settled bed per process, shared by every benchmark.
const Packing& settled_bed() {
  static const Packing bed = [] {
    const Scene s = bed_scene();
    const char* cache = std::getenv("GRANPACK_BENCH_BED");
    if (cache && std::filesystem::exists(cache)) {
      Packing p = read_configuration_file(cache, s.box);
      std::fprintf(stderr, "settled bed of %zu spheres read from %s\n", p.size(), cache);
      return p;
    }
    std::fprintf(stderr, "settling a bed of %d spheres (paper-fast) ...\n", s.n);
    RunResult r = run_scene(s, 1);
    std::fprintf(stderr, "settled: phi %.4f z %.2f after %.2f ms (%lld steps)\n", r.phi_final, r.z_final,
                 r.sim_time * 1e3, static_cast<long long>(r.steps));
    if (cache) write_bed(cache, r.final_packing);
    return r.final_packing;
  }();
  return bed;
}

void step_benchmark(benchmark::State& state, double mu, double mu_r, double eps, double cutoff, bool skip) {
  Scene s = bed_scene();
  s.material.friction = mu;
  s.material.rolling_friction = mu_r;
  s.cohesion.epsilon = eps;
  s.cohesion.cutoff_factor = cutoff;
  s.skip_unused_terms = skip;
  s.threads = static_cast<int>(state.range(0));
  Simulation sim(s, settled_bed());
  sim.step(200);  // warm the lists
  const std::int64_t chunk = 100;
  for (auto _ : state) sim.step(chunk);
  const double particle_steps = static_cast<double>(state.iterations()) * chunk * static_cast<double>(sim.size());
  state.counters["us_per_particle_step"] =
      benchmark::Counter(particle_steps * 1e-6, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["pairs_touching_per_particle"] = static_cast<double>(sim.contact_count()) / sim.size();
}

void BM_Step_ContactOnly(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 0.0, 3.0, true); }
void BM_Step_ContactOnly_FullModel(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 0.0, 3.0, false); }
void BM_Step_Frictionless(benchmark::State& s) { step_benchmark(s, 0.0, 0.0, 0.0, 3.0, true); }
void BM_Step_Frictionless_FullModel(benchmark::State& s) { step_benchmark(s, 0.0, 0.0, 0.0, 3.0, false); }
void BM_Step_NoRolling(benchmark::State& s) { step_benchmark(s, 0.3, 0.0, 0.0, 3.0, true); }
void BM_Step_Cohesion_3(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 5e-18, 3.0, true); }
void BM_Step_Cohesion_2(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 5e-18, 2.0, true); }
void BM_Step_Cohesion_1_5(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 5e-18, 1.5, true); }

void BM_HalfListBuild(benchmark::State& state) {
  const Packing& p = settled_bed();
  const Scene s = bed_scene();
  CellGrid grid;
  HalfList out;
  const double factor = static_cast<double>(state.range(0)) / 2.0;
  for (auto _ : state) {
    build_half_list(p.position, p.radius, s.box, factor, s.skin, grid, out);
    benchmark::DoNotOptimize(out.partner.data());
  }
  state.counters["us_per_particle"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * p.size() * 1e-6, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["pairs_per_particle"] = static_cast<double>(out.size()) / p.size();
}

void BM_Observables(benchmark::State& state) {
  const Packing& p = settled_bed();
  const Scene s = bed_scene();
  for (auto _ : state) {
    const InnerBox b = inner_measurement_box(s.box, p.position, p.radius, s.inner_box_margin);
    benchmark::DoNotOptimize(packing_fraction(p.position, p.radius, b));
    benchmark::DoNotOptimize(coordination_number(p.position, p.radius, s.box, b, 0.0).mean);
  }
}

}  // namespace

BENCHMARK(BM_Step_ContactOnly)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_ContactOnly_FullModel)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Frictionless)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Frictionless_FullModel)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_NoRolling)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Cohesion_3)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Cohesion_2)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Cohesion_1_5)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_HalfListBuild)->Arg(2)->Arg(6)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Observables)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
