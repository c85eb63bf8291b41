// Kernel and per-step benchmarks (the step ones on a settled bed). Prints µs per particle-step; these are
// figures, not tests. usage: build/bench/bench_engine [--benchmark_filter=...]
// GRANPACK_BENCH_N sets the bed size (default 2000 spheres, paper-fast, Gaussian 1–7 µm).
// GRANPACK_BENCH_BED names a file that keeps the settled bed between runs: read when it
// holds a bed of GRANPACK_BENCH_N spheres in this size's box, written after settling
// otherwise. The per-step counters are inverted rates, which Google Benchmark prints with a
// trailing "s": the figure is in the unit its name gives (us_per_particle_step=0.0359s is
// 0.0359 µs).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <random>

#include "../engine/src/contact_kernels.hpp"
#include "granpack/configuration_file.hpp"
#include "granpack/errors.hpp"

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
      // A bed of another size (another GRANPACK_BENCH_N, or a file left by something else)
      // is settled anew and replaced: its box is not this size's.
      try {
        Packing p = read_configuration_file(cache, s.box);
        if (static_cast<int>(p.size()) == s.n) {
          std::fprintf(stderr, "settled bed of %zu spheres read from %s\n", p.size(), cache);
          return p;
        }
        std::fprintf(stderr, "%s holds %zu spheres, not %d: replacing it\n", cache, p.size(), s.n);
      } catch (const InputError& e) {
        std::fprintf(stderr, "%s is not a bed of this size (%s): replacing it\n", cache, e.what());
      }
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

void step_benchmark(benchmark::State& state, double mu, double mu_r, double eps, double cutoff, bool skip,
                    bool restitution = false) {
  Scene s = bed_scene();
  if (restitution) {  // the peers' damping (bench/peers.sh): constant restitution 0.5
    s.material.damping_model = Material::Damping::Restitution;
    s.material.restitution = 0.5;
  }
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
void BM_Step_ContactOnly_Restitution(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 0.0, 3.0, true, true); }
void BM_Step_ContactOnly_FullModel(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 0.0, 3.0, false); }
void BM_Step_Frictionless(benchmark::State& s) { step_benchmark(s, 0.0, 0.0, 0.0, 3.0, true); }
void BM_Step_Frictionless_FullModel(benchmark::State& s) { step_benchmark(s, 0.0, 0.0, 0.0, 3.0, false); }
void BM_Step_NoRolling(benchmark::State& s) { step_benchmark(s, 0.3, 0.0, 0.0, 3.0, true); }
void BM_Step_Cohesion_3(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 5e-18, 3.0, true); }
void BM_Step_Cohesion_2(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 5e-18, 2.0, true); }
void BM_Step_Cohesion_1_5(benchmark::State& s) { step_benchmark(s, 0.3, 0.002, 5e-18, 1.5, true); }

// The contact law alone: kernels::evaluate_contacts on a full batch of touching lanes
// (radii 1–7 µm, overlaps up to 1e-3 of ΣR, sticking histories, not advanced so that the
// mix stays), evaluated over and over in place; ns per lane. Arg 0: eq. 3's viscoelastic
// damping, 1: constant restitution.
void BM_ContactLanes(benchmark::State& state) {
  kernels::ContactLawParams law;
  law.cc = make_contact_constants(1e5, 0.3, 7.92e-7, 0.3, 0.002);
  if (state.range(0) == 1) {
    law.cc.constant_restitution = true;
    law.cc.restitution_factor = restitution_damping_factor(0.5);
  }
  law.history_dt = 0.0;  // the histories stay as drawn (all sticking) however often it runs
  auto b = std::make_unique<kernels::ContactBatch>();
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> unit(0.0, 1.0), radius(1e-6, 7e-6);
  for (std::size_t q = 0; q < kernels::kBatch; ++q) {
    const double ri = radius(rng), rj = radius(rng);
    Vec3 n(unit(rng) - 0.5, unit(rng) - 0.5, unit(rng) - 0.5);
    n.normalize();
    const Vec3 d = (ri + rj) * (1.0 - 1e-3 * unit(rng)) * n;
    b->dx[q] = d.x(), b->dy[q] = d.y(), b->dz[q] = d.z();
    b->sum_r[q] = ri + rj;
    b->inv_r_min[q] = 1.0 / std::min(ri, rj);
    b->sqrt_rbar[q] = std::sqrt(effective_radius(ri, rj));
    b->mbar[q] = 1e-14;
    b->vx[q] = 1e-3 * (unit(rng) - 0.5), b->vy[q] = 1e-3 * (unit(rng) - 0.5), b->vz[q] = 1e-3 * (unit(rng) - 0.5);
    b->wx[q] = 1e-3 * (unit(rng) - 0.5), b->wy[q] = 1e-3 * (unit(rng) - 0.5), b->wz[q] = 1e-3 * (unit(rng) - 0.5);
    b->hx[q] = 1e-10 * (unit(rng) - 0.5), b->hy[q] = 1e-10 * (unit(rng) - 0.5), b->hz[q] = 1e-10 * (unit(rng) - 0.5);
  }
  for (auto _ : state) {
    kernels::evaluate_contacts(law, *b, kernels::kBatch);
    benchmark::ClobberMemory();
  }
  state.counters["ns_per_lane"] = benchmark::Counter(static_cast<double>(state.iterations()) * kernels::kBatch * 1e-9,
                                                     benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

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
BENCHMARK(BM_Step_ContactOnly_Restitution)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_ContactOnly_FullModel)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Frictionless)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Frictionless_FullModel)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_NoRolling)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Cohesion_3)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Cohesion_2)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Step_Cohesion_1_5)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ContactLanes)->Arg(0)->Arg(1);
BENCHMARK(BM_HalfListBuild)->Arg(2)->Arg(6)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Observables)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
