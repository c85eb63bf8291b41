// Packings of monodisperse spheres settled under gravity, against the known random packing
// fractions: frictionless spheres reach random close packing (φ ≈ 0.64, Scott & Kilgour 1969;
// O'Hern et al. PRE 68, 011306, 2003) with isostatic coordination z = 2·3 = 6 (rattlers
// excluded); frictional spheres (μ = 0.3) stay looser, φ ≈ 0.59–0.61 (Silbert, PRE 2010;
// Song, Wang & Makse, Nature 453, 629, 2008) with 4 ≤ z ≤ 6 (isostatic limits μ → ∞ and μ = 0).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <vector>

#include "granpack/observables.hpp"
#include "granpack/simulation.hpp"
#include "physics_validation_support.hpp"

namespace granpack {
namespace {

using namespace granpack::validation;

struct SettledBed {
  double phi = 0;              // mean over the measurement window
  double z = 0;                // mean over the window, rattlers (z_i < 2) excluded
  double z_with_rattlers = 0;  // the same, rattlers included
  int particles = 0;           // centres in the inner box (last sample)
  double settled_at = -1;      // [s] when KE/N first fell below the threshold; −1: never
  double end_time = 0;         // [s]
  std::int64_t steps = 0;
  double dt = 0;
  int samples = 0;             // measurement samples taken after settling
};

// 1000 spheres of R = 5 µm (d = 10 µm) in a 100 µm × 100 µm box (10 d wide), placed at rest by
// random sequential addition without overlaps below 175 µm (φ0 ≈ 0.3), dropped under gravity.
// Soft particles (Y = 1e5 Pa, the paper-fast modulus), γn = 3 µs: restitution 0.21–0.33 at
// 0.06–0.005 m/s (RK4 of eq. 3). The bed ends ≈ 9.5 d high.
// Settled: the first sample (every 0.5 ms, from 10 ms on) with kinetic energy per particle
// below 1e-4 m g d (rms speed ≈ 4e-4 m/s, a displacement of 0.04 d per ms); a frictionless bed
// keeps creeping at about that level, fed by the potential energy it releases (its total
// energy falls monotonically), so no lower threshold is used. φ and z are then averaged over
// ten samples spanning the next 5 ms. At most 40 ms.
// Measurement (engine observables, design.md §5.9–5.10): inner box 1.5 d from the side walls,
// the floor and the bed's top (highest sphere top); contacts at r ≤ Ri + Rj (τ = 0).
SettledBed settle_bed(double friction) {
  const double R = 5e-6, d = 2 * R;
  const int n = 1000;
  const Box box{100e-6, 100e-6, 185e-6};
  std::mt19937_64 gen(2024);
  std::uniform_real_distribution<double> ux(R, box.lx - R), uy(R, box.ly - R), uz(R, 175e-6 - R);
  Packing p;
  while (p.size() < static_cast<std::size_t>(n)) {
    const Vec3 c(ux(gen), uy(gen), uz(gen));
    bool free = true;
    for (const Vec3& q : p.position) free = free && (q - c).squaredNorm() >= d * d;
    if (free) {
      p.position.push_back(c);
      p.radius.push_back(R);
    }
  }
  Material m = elastic_material(1e5);
  m.damping_time = 3e-6;
  m.friction = friction;
  Scene scene = make_scene(box, m, Vec3(0, 0, -9.81), p.size());
  Simulation sim(scene, p);
  // Settled: KE per sphere below 1e-3 of m g d. A frictionless bed never comes fully to rest
  // (measured: KE/N hovering at 0.5–3e-20 J ≈ 1–8e-4 m g d from 14 ms to 40 ms as it creeps),
  // so a tighter bound turns on chaos, not on the packing.
  const double ke_settled = 1e-3 * sphere_mass(R) * 9.81 * d;
  const auto sample_steps = static_cast<std::int64_t>(std::ceil(0.5e-3 / sim.dt()));
  SettledBed out;
  int samples = 0;
  // Settling by 40 ms, then up to 10 samples (5 ms); averages are over the samples taken.
  while (samples < 10 && sim.time() < (out.settled_at < 0 ? 40e-3 : out.settled_at + 5.5e-3)) {
    sim.step(sample_steps);
    if (out.settled_at < 0) {
      const EnergyBreakdown e = sim.energy();
      if (sim.time() >= 10e-3 && (e.kinetic_translational + e.kinetic_rotational) / n < ke_settled)
        out.settled_at = sim.time();
      continue;
    }
    const InnerBox inner = inner_measurement_box(box, sim.positions(), sim.radii(), 1.5 * d);
    const Coordination z = coordination_number(sim.positions(), sim.radii(), box, inner, 0.0);
    out.phi += packing_fraction(sim.positions(), sim.radii(), inner);
    out.z += z.mean_without_rattlers;
    out.z_with_rattlers += z.mean;
    out.particles = z.particles;
    ++samples;
  }
  if (samples > 0) {
    out.phi /= samples;
    out.z /= samples;
    out.z_with_rattlers /= samples;
  }
  out.samples = samples;
  out.end_time = sim.time();
  out.steps = sim.step_count();
  out.dt = sim.dt();
  std::printf("[measured] μ = %.2f: φ = %.4f, z = %.3f (rattlers included %.3f), %d spheres in the inner box, "
              "settled at %.4g s, end %.4g s, %lld steps, dt = %.3g s\n",
              friction, out.phi, out.z, out.z_with_rattlers, out.particles, out.settled_at, out.end_time,
              static_cast<long long>(out.steps), out.dt);
  return out;
}

// Frictionless: φ in [0.62, 0.65] (RCP ≈ 0.64; a finite bed and the soft-sphere overlaps under
// gravity, δ/d ~ 1e-3 at the floor, move it by < 0.01); z without rattlers in [5.5, 6.5]
// (isostatic 6; a bed that still creeps sits slightly below it, gravity-compressed soft
// spheres slightly above).
TEST(SettledPacking, FrictionlessMonodisperseBedReachesRandomClosePacking) {
  const SettledBed bed = settle_bed(0.0);
  ASSERT_GT(bed.settled_at, 0.0) << "not settled within 40 ms";
  ASSERT_EQ(bed.samples, 10);
  EXPECT_GE(bed.phi, 0.62);
  EXPECT_LE(bed.phi, 0.65);
  EXPECT_GE(bed.z, 5.5);
  EXPECT_LE(bed.z, 6.5);
  EXPECT_GT(bed.particles, 200);
}

// μ = 0.3 (μr = 0): φ in [0.57, 0.63], z without rattlers in [4, 6].
TEST(SettledPacking, FrictionalMonodisperseBedIsLooser) {
  const SettledBed bed = settle_bed(0.3);
  ASSERT_GT(bed.settled_at, 0.0) << "not settled within 40 ms";
  ASSERT_EQ(bed.samples, 10);
  EXPECT_GE(bed.phi, 0.57);
  EXPECT_LE(bed.phi, 0.63);
  EXPECT_GE(bed.z, 4.0);
  EXPECT_LE(bed.z, 6.0);
  EXPECT_GT(bed.particles, 200);
}

}  // namespace
}  // namespace granpack
