// Physics validation of the engine through its public interface (Simulation, run_scene):
// two-body collisions against Hertz theory and an independent RK4 integration of the pair
// ODE, bouncing, resting and rolling on the floor, the Lennard-Jones pair of eq. 10, energy
// conservation of an elastic gas, hard cases for the automatic time step, reproducibility
// and exact restart. Every reference number is derived in the comment beside its test.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

#include "granpack/errors.hpp"
#include "granpack/packing.hpp"
#include "granpack/scene.hpp"
#include "granpack/simulation.hpp"
#include "physics_validation_support.hpp"

namespace granpack {
namespace {

using namespace granpack::validation;

const Vec3 kNoGravity{0.0, 0.0, 0.0};
const Vec3 kGravity{0.0, 0.0, -9.81};
constexpr double kG = 9.81;

// ---------------------------------------------------------------------------------------
// Head-on pair collisions along x, far from every wall.

struct PairCollision {
  double contact_time = 0;  // touch to separation [s]
  double peak_overlap = 0;  // [m]
  double restitution = 0;   // relative separation speed after / approach speed before
  bool separated = false;
};

// Spheres 0 (left) and 1 (right) approach with relative speed v and zero total momentum.
// δ(t_n) = R0 + R1 − (x1 − x0) is read after every step; touch and separation are located
// by linear interpolation of δ between steps (δ is linear near δ = 0 to O(δ^{5/2})), the peak
// by a parabola through the three samples around the largest one.
PairCollision collide_pair(const Material& material, double r0, double r1, double v, double dt) {
  const Box box{80e-6, 40e-6, 40e-6};
  const double m0 = sphere_mass(r0, material.density), m1 = sphere_mass(r1, material.density);
  const double gap = 30.0 * v * dt;
  const double xc = 40e-6;
  Packing p = make_packing({Vec3(xc - r0 - gap / 2, 20e-6, 20e-6), Vec3(xc + r1 + gap / 2, 20e-6, 20e-6)},
                           {r0, r1}, {Vec3(v * m1 / (m0 + m1), 0, 0), Vec3(-v * m0 / (m0 + m1), 0, 0)});
  Scene scene = make_scene(box, material, kNoGravity, 2);
  use_fixed_dt(scene, dt);
  Simulation sim(scene, p);

  auto overlap = [&] { return r0 + r1 - (sim.positions()[1].x() - sim.positions()[0].x()); };
  PairCollision out;
  std::vector<double> delta;
  double t_in = -1, t_out = -1;
  double prev = overlap(), prev_t = sim.time();
  const std::int64_t max_steps = 40 + static_cast<std::int64_t>(20.0 * hertz_contact_time(
      reduced(m0, m1), hertz_stiffness(material, reduced(r0, r1)), v) / dt);
  for (std::int64_t n = 0; n < max_steps && t_out < 0; ++n) {
    sim.step(1);
    const double d = overlap(), t = sim.time();
    if (prev <= 0 && d > 0) t_in = prev_t + (t - prev_t) * (-prev) / (d - prev);
    if (t_in >= 0) delta.push_back(d);
    if (t_in >= 0 && prev > 0 && d <= 0) t_out = prev_t + (t - prev_t) * prev / (prev - d);
    prev = d;
    prev_t = t;
  }
  if (t_out < 0 || delta.size() < 3) return out;
  out.separated = true;
  out.contact_time = t_out - t_in;
  std::size_t k = 1;
  for (std::size_t i = 1; i + 1 < delta.size(); ++i)
    if (delta[i] > delta[k]) k = i;
  const double a = delta[k - 1], b = delta[k], c = delta[k + 1];
  out.peak_overlap = b + 0.125 * (a - c) * (a - c) / (2 * b - a - c);
  sim.step(10);
  out.restitution = (sim.velocity(1).x() - sim.velocity(0).x()) / v;
  return out;
}

// The prefactor of design.md §5.2 follows from the Hertz force of eq. 3 (see
// hertz_time_prefactor), and the RK4 reference reproduces the closed forms: this pins the
// reference solution before any engine number is compared with it.
TEST(HertzReference, PrefactorAndRk4AgreeWithClosedForm) {
  EXPECT_NEAR(hertz_time_prefactor(), 3.218, 1e-3);  // 3.21800…; B(2/5,1/2) via Γ
  const Material m = elastic_material();
  const double R = 5e-6, M = sphere_mass(R) / 2, k = hertz_stiffness(m, R / 2);
  for (double v : {0.01, 0.1, 1.0}) {
    const ContactOdeResult ode = integrate_contact(M, k, 0.0, v);
    // 3.218 is rounded to 4 digits (3.21800 exactly to 5): relative 1e-4 covers the rounding.
    EXPECT_NEAR(ode.contact_time / hertz_contact_time(M, k, v), 1.0, 1e-4) << "v = " << v;
    EXPECT_NEAR(ode.peak_overlap / hertz_peak_overlap(M, k, v), 1.0, 1e-6) << "v = " << v;
    EXPECT_NEAR(ode.restitution, 1.0, 1e-6) << "v = " << v;
  }
}

// (a) Undamped, frictionless Hertz collisions, dt = t_c/400 fixed. Expected (derivation in
// physics_validation_support.hpp): t_c = 3.218 (M̄/k)^{2/5} v^{−1/5}, δmax = (5M̄v²/4k)^{2/5},
// e = 1, with k = ⅔E√R̄ (eq. 3), E = Y/(1−ν²), M̄ and R̄ reduced. Tolerances 1 %, 1 %, 1e-3:
// leapfrog with 400 steps per contact errs by O((π/400)²) ≈ 6e-5 in these quantities.
TEST(HertzCollision, ElasticHeadOnPairsMatchHertzTheory) {
  const Material m = elastic_material();
  struct Case { double r0, r1, v; };
  for (const Case& c : {Case{5e-6, 5e-6, 0.1}, Case{2e-6, 6e-6, 0.3}, Case{1e-6, 1e-6, 0.05}}) {
    const double M = reduced(sphere_mass(c.r0), sphere_mass(c.r1));
    const double k = hertz_stiffness(m, reduced(c.r0, c.r1));
    const double tc = hertz_contact_time(M, k, c.v), dmax = hertz_peak_overlap(M, k, c.v);
    const PairCollision got = collide_pair(m, c.r0, c.r1, c.v, tc / 400);
    ASSERT_TRUE(got.separated) << "R = " << c.r0 << ", " << c.r1 << ": the pair never separated";
    EXPECT_NEAR(got.contact_time / tc, 1.0, 0.01) << "R = " << c.r0 << ", " << c.r1 << " v = " << c.v
                                                  << ": t_c " << got.contact_time << " vs " << tc;
    EXPECT_NEAR(got.peak_overlap / dmax, 1.0, 0.01) << "R = " << c.r0 << ", " << c.r1 << ": δmax "
                                                    << got.peak_overlap << " vs " << dmax;
    EXPECT_NEAR(got.restitution, 1.0, 1e-3) << "R = " << c.r0 << ", " << c.r1;
    std::printf("[measured] R = %g, %g m, v = %g m/s: t_c %.6g s (Hertz %.6g), δmax %.6g m (Hertz %.6g), e %.7f\n",
                c.r0, c.r1, c.v, got.contact_time, tc, got.peak_overlap, dmax, got.restitution);
  }
}

// (b) Viscoelastic damping of eq. 3 with a small γn = 1 ns (5 µm spheres, Y = 1e8 Pa): the
// restitution over two decades of impact speed, 0.01–1 m/s.
// - e against the RK4 integration of M̄δ'' = −max(0, kδ^{3/2} + γnE√R̄ √δ δ') within 1 % of e,
//   and 1 − e (what the damping controls, ≈ 0.009–0.021 here) within 5 %: a leapfrog that
//   feeds a half-step-old velocity to the damping term errs by O(dt/t_c) = O(1/400).
// - Brilliantov et al. (PRE 53, 5382, 1996; Schwager & Pöschel PRE 57, 650, 1998):
//   1 − e = C1 A α^{2/5} v^{1/5} − C2 (…)² …, C1 = 1.15344, C2 = 0.79826, so the log–log slope
//   of 1 − e against v is (1/5)(1 − (C2/C1)(1 − e) + …) ≈ 0.197 at 1 − e ≈ 0.015;
//   the fitted slope must be 1/5 within 0.02.
TEST(ViscoelasticCollision, RestitutionFollowsPairOdeAndBrilliantovScaling) {
  Material m = elastic_material();
  m.damping_time = 1e-9;
  const double R = 5e-6, M = sphere_mass(R) / 2, k = hertz_stiffness(m, R / 2), c = hertz_damping(m, R / 2);
  std::vector<double> lv, le, le_ref;
  for (double v : {0.01, 0.03, 0.1, 0.3, 1.0}) {
    const double e_ref = integrate_contact(M, k, c, v).restitution;
    const PairCollision got = collide_pair(m, R, R, v, hertz_contact_time(M, k, v) / 400);
    ASSERT_TRUE(got.separated) << "v = " << v;
    EXPECT_NEAR(got.restitution / e_ref, 1.0, 0.01) << "v = " << v << ": e " << got.restitution << " vs " << e_ref;
    EXPECT_NEAR((1 - got.restitution) / (1 - e_ref), 1.0, 0.05)
        << "v = " << v << ": 1 − e " << 1 - got.restitution << " vs " << 1 - e_ref;
    std::printf("[measured] v = %g m/s: e %.6f (RK4 %.6f)\n", v, got.restitution, e_ref);
    lv.push_back(std::log(v));
    le.push_back(std::log(std::max(1e-300, 1 - got.restitution)));
    le_ref.push_back(std::log(1 - e_ref));
  }
  auto slope = [&](const std::vector<double>& y) {
    double mx = 0, my = 0;
    for (std::size_t i = 0; i < lv.size(); ++i) mx += lv[i] / lv.size(), my += y[i] / lv.size();
    double sxy = 0, sxx = 0;
    for (std::size_t i = 0; i < lv.size(); ++i) sxy += (lv[i] - mx) * (y[i] - my), sxx += (lv[i] - mx) * (lv[i] - mx);
    return sxy / sxx;
  };
  EXPECT_NEAR(slope(le_ref), 0.2, 0.02);  // the reference itself obeys the scaling
  EXPECT_NEAR(slope(le), 0.2, 0.02) << "engine log–log slope of 1 − e vs v";
  std::printf("[measured] slope of ln(1 − e) vs ln v: engine %.4f, RK4 %.4f\n", slope(le), slope(le_ref));
}

// ---------------------------------------------------------------------------------------
// A single sphere and the floor (R̄ = R, M̄ = m for a wall, design.md §5.6).

// (c) A 5 µm sphere (Y = 1e5 Pa, γn = 1 µs, frictionless) dropped from 20 µm above the floor.
// Between contacts the flight is ballistic, so the n-th impact speed is v_n = √(2 g h_{n−1})
// from the previous apex height h_{n−1} (gap under the sphere), and the next apex is
// h_n = (e(v_n) v_n)²/(2g): h_n/h_{n−1} = e(v_n)², where e(v) is the RK4 solution of
// m δ'' = m g − max(0, kδ^{3/2} + c√δ δ') (gravity acts during the contact too).
// Tolerance 1 % on each ratio (e ≈ 0.61–0.7; dt = t_c/200 at the first impact, leapfrog error
// in e ≈ 1e-3; apex located to within g dt²/8 ≈ 1e-15 m).
TEST(FloorContact, BounceHeightsFallWithPairRestitution) {
  Material m = elastic_material(1e5);
  m.damping_time = 1e-6;
  const double R = 5e-6, mass = sphere_mass(R), k = hertz_stiffness(m, R), c = hertz_damping(m, R);
  const double h0 = 20e-6;
  const double dt = hertz_contact_time(mass, k, std::sqrt(2 * kG * h0)) / 200;
  const Box box{40e-6, 40e-6, 60e-6};
  Scene scene = make_scene(box, m, kGravity, 1);
  use_fixed_dt(scene, dt);
  Simulation sim(scene, make_packing({Vec3(20e-6, 20e-6, R + h0)}, {R}));

  std::vector<double> apex{h0};
  double top = -1;
  bool in_contact = false;
  for (std::int64_t n = 0; n < 2'000'000 && apex.size() < 5; ++n) {
    sim.step(1);
    const double gap = sim.positions()[0].z() - R;
    if (gap < 0) {
      in_contact = true;
    } else if (in_contact) {  // just left the floor: look for the next apex
      in_contact = false;
      top = gap;
    } else if (top >= 0) {
      if (gap < top) {  // descending: the apex was the previous sample
        apex.push_back(top);
        top = -1;
      } else {
        top = gap;
      }
    }
  }
  ASSERT_EQ(apex.size(), 5u) << "expected four bounces";
  for (std::size_t i = 1; i < apex.size(); ++i) {
    const double v = std::sqrt(2 * kG * apex[i - 1]);
    const double e = integrate_contact(mass, k, c, v, kG).restitution;
    EXPECT_NEAR(apex[i] / apex[i - 1] / (e * e), 1.0, 0.01)
        << "bounce " << i << ": v = " << v << " m/s, h ratio " << apex[i] / apex[i - 1] << " vs e² = " << e * e;
    std::printf("[measured] bounce %zu: v = %.5g m/s, h ratio %.6f, e(v)² %.6f\n", i, v, apex[i] / apex[i - 1], e * e);
  }
}

// (c) The same sphere placed just touching the floor at rest comes to rest where the Hertz
// force carries its weight: k δ^{3/2} = m g ⇒ δ = (m g / k)^{2/3} (≈ 8.5e-10 m). Heavier
// damping (γn = 3 µs, damping ratio ≈ 0.2 of the linearised contact) makes it settle within
// 2 ms; tolerance 2 % (after ~50 decay times the residual oscillation is < 1e-10 of δ).
TEST(FloorContact, SphereComesToRestAtStaticHertzOverlap) {
  Material m = elastic_material(1e5);
  m.damping_time = 3e-6;
  const double R = 5e-6, mass = sphere_mass(R), k = hertz_stiffness(m, R);
  const double delta_static = std::pow(mass * kG / k, 2.0 / 3.0);
  const Box box{40e-6, 40e-6, 40e-6};
  Scene scene = make_scene(box, m, kGravity, 1);
  use_fixed_dt(scene, 2e-8);  // linearised period 2π√(m/(1.5kδ^{1/2})) ≈ 4.8e-5 s
  Simulation sim(scene, make_packing({Vec3(20e-6, 20e-6, R)}, {R}));
  sim.step(100'000);
  const double delta = R - sim.positions()[0].z();
  EXPECT_NEAR(delta / delta_static, 1.0, 0.02) << "δ = " << delta << " vs (mg/k)^{2/3} = " << delta_static;
  std::printf("[measured] rest overlap %.6g m vs (mg/k)^{2/3} %.6g m\n", delta, delta_static);
  EXPECT_NEAR(sim.max_overlap_ratio() * R / delta_static, 1.0, 0.02);
  EXPECT_EQ(sim.wall_contact_count(), 1u);
  // Force balance: the wall's push cancels the weight (total force ≈ 0 at rest).
  EXPECT_LT(std::abs(sim.force(0).z()), 0.02 * mass * kG);
}

// (d) A sphere resting on the floor at its static overlap is given v0 = 1 cm/s along x, no
// spin, μ = 0.3, μr = 0. While it slides, friction μmg decelerates it and spins it up:
// v = v0 − μgt, ωR = (5/2)μgt, equal at t = 2v0/(7μg) ≈ 0.97 ms, after which it rolls at
// v = (5/7) v0 with ω_y R = v (rolling along +x on a floor below: contact-point velocity
// v − ω_y R = 0). The Mindlin spring of eq. 5 has no damping, so after sticking the sphere
// keeps a tangential elastic oscillation (period ≈ 2.8e-5 s, slip-speed amplitude ≈ μg·δmax
// scale ~1e-4 m/s); v and ωR are therefore averaged over the last 0.2 ms (≈ 7 periods),
// which leaves < 0.1 % of that amplitude. Tolerance 1 % on both.
TEST(FloorContact, SlidingSphereEndsRollingAtFiveSevenths) {
  Material m = elastic_material(1e5);
  m.damping_time = 3e-6;
  m.friction = 0.3;
  m.rolling_friction = 0.0;
  const double R = 5e-6, mass = sphere_mass(R), k = hertz_stiffness(m, R);
  const double delta_static = std::pow(mass * kG / k, 2.0 / 3.0);
  const double v0 = 0.01;
  const Box box{200e-6, 40e-6, 40e-6};
  Scene scene = make_scene(box, m, kGravity, 1);
  const double dt = 2e-8;
  use_fixed_dt(scene, dt);
  Simulation sim(scene, make_packing({Vec3(20e-6, 20e-6, R - delta_static)}, {R}, {Vec3(v0, 0, 0)}));
  const double t_roll = 2 * v0 / (7 * m.friction * kG);
  const std::int64_t steps = static_cast<std::int64_t>((t_roll + 1.0e-3) / dt);
  const std::int64_t window = static_cast<std::int64_t>(2e-4 / dt);
  sim.step(steps - window);
  double v_mean = 0, wr_mean = 0;
  for (std::int64_t n = 0; n < window; ++n) {
    sim.step(1);
    v_mean += sim.velocity(0).x() / window;
    wr_mean += sim.spin(0).y() * R / window;
  }
  EXPECT_NEAR(v_mean / (5.0 / 7.0 * v0), 1.0, 0.01) << "v = " << v_mean;
  std::printf("[measured] rolling: v/v0 %.5f (5/7 = %.5f), ωR/v %.5f\n", v_mean / v0, 5.0 / 7.0, wr_mean / v_mean);
  EXPECT_NEAR(wr_mean / v_mean, 1.0, 0.01) << "ω R = " << wr_mean << " vs v = " << v_mean;
  EXPECT_NEAR(sim.positions()[0].z(), R - delta_static, 0.05 * delta_static);  // stayed on the floor
}

// ---------------------------------------------------------------------------------------
// Lennard-Jones cohesion, eq. 10.

// Two spheres on the x axis at centre distance r, at rest, gravity off.
Simulation lj_pair(double r0, double r1, double r, double eps, bool force_shifted = false,
                   const Material& m = elastic_material(), double dt_safety = 0.0) {
  const Box box{60e-6, 30e-6, 30e-6};
  Scene scene = make_scene(box, m, kNoGravity, 2, eps);
  scene.cohesion.force_shifted = force_shifted;
  if (dt_safety > 0) scene.dt.safety_factor = dt_safety;
  const double x0 = 30e-6 - r / 2;
  return Simulation(scene, make_packing({Vec3(x0, 15e-6, 15e-6), Vec3(x0 + r, 15e-6, 15e-6)}, {r0, r1}));
}

// (f) F = −dU/dr: energy().cohesive at r ± h by central differences (h = 1e-5 d, truncation
// ~h²U'''/6 ≈ 1e-10 of the peak force, round-off ~1e-16 ε/h ≈ 1e-11) against force(0)·n̂,
// within 1e-6 of the peak attraction; force(0) against eq. 10 within 1e-9 relative; the
// cohesive energy difference against U(r) − U(r_ref) within 1e-9 ε; beyond the 3(Ri+Rj)
// cutoff no force and no energy. Unequal radii (1 and 3 µm) check σ = 2^{−1/6}(Ri+Rj).
// The force-shifted variant (design.md §5.5) must satisfy F = −dU/dr too, with
// F = F_LJ(r) − F_LJ(rc).
TEST(LennardJones, ForceIsMinusEnergyGradientAndMatchesEquation10) {
  const double r0 = 1e-6, r1 = 3e-6, d = r0 + r1, eps = 5e-18, sigma = lj_sigma(r0, r1), rc = 3 * d;
  // Peak attraction where dF/dr = 0: (σ/r)^6 = 7/26.
  const double f_peak = std::abs(lj_force(eps, sigma, sigma * std::pow(26.0 / 7.0, 1.0 / 6.0)));
  for (bool shifted : {false, true}) {
    const double f_shift = shifted ? lj_force(eps, sigma, rc) : 0.0;
    const double u_ref = lj_pair(r0, r1, 1.5 * d, eps, shifted).energy().cohesive;
    for (double s : {1.02, 1.05, 1.12, 1.3, 1.7, 2.2, 2.9}) {
      const double r = s * d, h = 1e-5 * d;
      Simulation sim = lj_pair(r0, r1, r, eps, shifted);
      // n̂ points from 1 to 0, i.e. along −x: the repulsive-positive force on 0 is −F_x.
      const double f_engine = -sim.force(0).x();
      const double du = (lj_pair(r0, r1, r + h, eps, shifted).energy().cohesive -
                         lj_pair(r0, r1, r - h, eps, shifted).energy().cohesive) / (2 * h);
      const double f_expected = lj_force(eps, sigma, r) - f_shift;
      EXPECT_NEAR(f_engine, -du, 1e-6 * f_peak) << "shifted " << shifted << ", r/d = " << s;
      EXPECT_NEAR(f_engine, f_expected, 1e-9 * std::abs(f_expected) + 1e-12 * f_peak)
          << "shifted " << shifted << ", r/d = " << s;
      EXPECT_NEAR(sim.force(1).x(), -sim.force(0).x(), 1e-12 * f_peak) << "Newton's third law";
      EXPECT_NEAR(sim.force(0).y(), 0.0, 1e-12 * f_peak);
      double du_expected = lj_energy(eps, sigma, r) - lj_energy(eps, sigma, 1.5 * d);
      if (shifted) du_expected += (r - 1.5 * d) * f_shift;  // U_s = U − U(rc) + (r − rc) F(rc)
      EXPECT_NEAR(sim.energy().cohesive - u_ref, du_expected, 1e-9 * eps) << "shifted " << shifted << ", r/d = " << s;
      EXPECT_EQ(sim.contact_count(), 0u);
    }
    Simulation beyond = lj_pair(r0, r1, 3.05 * d, eps, shifted);
    EXPECT_NEAR(beyond.force(0).x(), 0.0, 1e-12 * f_peak) << "beyond the cutoff";
    EXPECT_NEAR(beyond.energy().cohesive, 0.0, 1e-12 * eps) << "beyond the cutoff";
  }
}

// (f) An undamped bound pair: two 1 µm spheres (ε = 5 aJ, γn = μ = μr = 0, no gravity)
// released at rest at r = 1.05(Ri+Rj). Eq. 10's minimum sits exactly at contact (σ =
// 2^{−1/6}(Ri+Rj)), so a pair released outside contact cannot oscillate in the well without
// touching: it falls to contact with kinetic energy U(1.05d) − U(d) = 0.064 ε, bounces
// elastically on the Hertz force and climbs back to 1.05d, over and over. With no
// dissipation energy().total() must stay within 1e-4 ε of its start over 1e5 steps (auto
// dt with safety factor 0.05: leapfrog's bounded energy error scales as dt², and at the
// default 0.1 it is 1.35e-4 ε during the ~27-step contacts), sampled at every step; the pair must touch at least twice, and never get farther
// apart than energy allows.
TEST(LennardJones, UndampedBoundPairConservesEnergy) {
  const double R = 1e-6, d = 2 * R, eps = 5e-18, sigma = lj_sigma(R, R);
  Simulation sim = lj_pair(R, R, 1.05 * d, eps, false, elastic_material(), 0.05);
  const double e0 = sim.energy().total();
  EXPECT_NEAR(sim.energy().cohesive - lj_energy(eps, sigma, 1.05 * d), 0.0, 0.01 * eps)
      << "cohesive energy at t = 0 (tolerance allows an energy shift at the cutoff, |U(3d)| = 0.0027 ε)";
  double worst = 0, r_max = 0;
  int touches = 0;
  bool touching = false;
  for (int n = 0; n < 100'000; ++n) {
    sim.step(1);
    worst = std::max(worst, std::abs(sim.energy().total() - e0));
    const double r = sim.positions()[1].x() - sim.positions()[0].x();
    r_max = std::max(r_max, r);
    if (sim.contact_count() > 0 && !touching) ++touches;
    touching = sim.contact_count() > 0;
  }
  EXPECT_LE(worst, 1e-4 * eps) << "largest |E − E0| = " << worst / eps << " ε over 1e5 steps, dt = " << sim.dt();
  std::printf("[measured] bound pair: max |E − E0| = %.3g ε, %d touches, dt %.4g s\n", worst / eps, touches, sim.dt());
  EXPECT_GE(touches, 2) << "dt = " << sim.dt();
  // Energy bounds the excursion: U(r_max) ≤ U(1.05d) + 1e-4 ε with dU/dr = −F(1.05d) ≈ 2.2 ε/d,
  // so r_max ≤ 1.05d + 1e-4 ε/|F(1.05d)| (≈ 4.6e-5 d).
  EXPECT_LE(r_max, 1.05 * d + 1e-4 * eps / std::abs(lj_force(eps, sigma, 1.05 * d)));
}

// (f) A pair released at rest just outside contact (r = 1.01(Ri+Rj), 1 µm spheres, ε = 5 aJ,
// undamped) falls into contact, rebounds on the Hertz force and returns: after leaving
// contact it must climb back to r_turn with U(r_turn) = U(1.01d) up to 1e-4 ε, i.e.
// r_turn ≥ 1.01d − 1e-4 ε/|F(1.01d)|; three such cycles, all finite, overlap ratio < 2 %.
TEST(LennardJones, PairJustOutsideContactFallsInAndComesBack) {
  const double R = 1e-6, d = 2 * R, eps = 5e-18, sigma = lj_sigma(R, R);
  const double r_start = 1.01 * d;
  Simulation sim = lj_pair(R, R, r_start, eps);
  const double r_tol = 1e-4 * eps / std::abs(lj_force(eps, sigma, r_start));
  int cycles = 0;
  bool was_touching = false;
  double r_turn = 0;
  const Box box{60e-6, 30e-6, 30e-6};
  for (int n = 0; n < 400'000 && cycles < 3; ++n) {
    sim.step(1);
    if (!state_is_sane(sim, box, 0.02, "just outside contact")) return;
    const double r = sim.positions()[1].x() - sim.positions()[0].x();
    const bool touching = sim.contact_count() > 0;
    if (was_touching && !touching) r_turn = r;
    if (!touching && r_turn > 0) {
      if (r >= r_turn) {
        r_turn = r;
      } else {  // turned back: one full cycle
        EXPECT_GE(r_turn, r_start - r_tol) << "cycle " << cycles << ": turned at r/d = " << r_turn / d;
        ++cycles;
        r_turn = 0;
      }
    }
    was_touching = touching;
  }
  EXPECT_EQ(cycles, 3) << "the pair did not fall in and come back three times, dt = " << sim.dt();
}

// ---------------------------------------------------------------------------------------
// (g) A dissipation-free gas: 1000 spheres, radii uniform on [1, 7] µm, on a 10×10×10 lattice
// of 16 µm cells (no overlaps, φ ≈ 0.1), Gaussian velocities with 0.05 m/s rms speed, six
// walls, no gravity, γn = μ = μr = 0, ε = 0, Y = 1e8 Pa, auto dt. Total energy
// (kinetic + Hertz elastic) must stay within 1e-4 of its start over 1e5 steps.
// Full size: 1e5 steps of it take 1–2 s on one core in Release.
TEST(ElasticGas, ThousandSpheresConserveEnergy) {
  const int side = 10;
  const double cell = 16e-6;
  const Box box{side * cell, side * cell, side * cell};
  std::mt19937_64 gen(12345);
  std::uniform_real_distribution<double> radius(1e-6, 7e-6), jitter(-0.5e-6, 0.5e-6);
  std::normal_distribution<double> velocity(0.0, 0.05 / std::sqrt(3.0));
  Packing p;
  for (int i = 0; i < side; ++i)
    for (int j = 0; j < side; ++j)
      for (int l = 0; l < side; ++l) {
        p.position.emplace_back((i + 0.5) * cell + jitter(gen), (j + 0.5) * cell + jitter(gen),
                                (l + 0.5) * cell + jitter(gen));
        p.radius.push_back(radius(gen));
        p.velocity.emplace_back(velocity(gen), velocity(gen), velocity(gen));
      }
  Scene scene = make_scene(box, elastic_material(), kNoGravity, p.size());
  Simulation sim(scene, p);
  const double e0 = sim.energy().total();
  double worst = 0;
  std::size_t contacts_seen = 0;
  for (int chunk = 0; chunk < 100; ++chunk) {
    sim.step(1000);
    worst = std::max(worst, std::abs(sim.energy().total() - e0) / e0);
    contacts_seen += sim.contact_count() + sim.wall_contact_count();
  }
  EXPECT_LE(worst, 1e-4) << "largest relative energy change, dt = " << sim.dt();
  std::printf("[measured] gas: max |ΔE|/E0 = %.3g, dt %.4g s\n", worst, sim.dt());
  EXPECT_GT(contacts_seen, 0u) << "the gas must collide for the test to mean anything";
}

// ---------------------------------------------------------------------------------------
// (h) Hard cases, paper preset material (Y = 1e8 Pa, ν = 0.3, ρ = 2500/π, γn = 0.05 µs,
// μ = 0.3, μr = 0.002), gravity on, automatic dt. After every step: no non-finite value, no
// escape from the box, max_overlap_ratio() ≤ 0.02 (undamped Hertz estimates of the peak
// overlaps are given per case; all are below 0.011).

void run_hard_case(Simulation& sim, const Box& box, std::int64_t steps, const std::string& name) {
  double worst = 0;
  for (std::int64_t n = 0; n < steps; ++n) {
    sim.step(1);
    if (!state_is_sane(sim, box, 0.02, name)) return;
    worst = std::max(worst, sim.max_overlap_ratio());
  }
  EXPECT_TRUE(std::isfinite(sim.energy().total())) << name;
  std::printf("[measured] %s: dt %.4g s (limiting: %s), largest overlap ratio %.4g, %zu contacts, %zu wall contacts at the end\n",
              name.c_str(), sim.dt(), sim.limits().limiting.c_str(), worst, sim.contact_count(), sim.wall_contact_count());
}

// A 1 µm sphere on the floor carrying a 7 µm sphere which carries another 7 µm sphere, all
// on one vertical line, touching at rest: the small sphere is squeezed between the floor and
// twice the weight of a big one (2.2e-11 N; static overlap ≈ 5e-11 m, ratio 5e-5), the stiff,
// light contact next to the heavy ones being the hard part for the time step.
TEST(HardCases, SmallSphereSqueezedUnderTwoBigOnes) {
  const Box box{30e-6, 30e-6, 40e-6};
  Scene scene = make_scene(box, Material{}, kGravity, 3);
  Simulation sim(scene, make_packing({Vec3(15e-6, 15e-6, 1e-6), Vec3(15e-6, 15e-6, 9e-6), Vec3(15e-6, 15e-6, 23e-6)},
                                     {1e-6, 7e-6, 7e-6}));
  run_hard_case(sim, box, 60'000, "squeezed 1 µm sphere");
  EXPECT_GE(sim.contact_count(), 2u);
  EXPECT_GE(sim.wall_contact_count(), 1u);
}

// Impacts at ten times the free-fall speed from 100 µm: v = 10 √(2 g 1e-4 m) = 0.443 m/s.
// The governor must see the initial velocities (design: it uses the largest initial speed).
// Undamped peak overlap ratio δmax/R = (5 M̄ v²/(4 k))^{2/5}/R ≈ 0.0104 for a 1 µm sphere on
// the floor, ≈ 0.008 for a 1 µm sphere on a 1 µm sphere (then pushed into the floor).
TEST(HardCases, ImpactAtTenTimesFreeFallSpeed) {
  const double v = 10 * std::sqrt(2 * kG * 100e-6);
  const Box box{20e-6, 20e-6, 20e-6};
  {
    Scene scene = make_scene(box, Material{}, kGravity, 1);
    Simulation sim(scene, make_packing({Vec3(10e-6, 10e-6, 1.5e-6)}, {1e-6}, {Vec3(0, 0, -v)}));
    EXPECT_GE(sim.limits().max_impact_speed, v) << "the governor did not see the initial speed";
    double rebound = 0, worst = 0;
    for (int n = 0; n < 20'000; ++n) {
      sim.step(1);
      if (!state_is_sane(sim, box, 0.02, "1 µm sphere onto the floor")) break;
      rebound = std::max(rebound, sim.velocity(0).z());
      worst = std::max(worst, sim.max_overlap_ratio());
    }
    std::printf("[measured] impact on the floor: dt %.4g s, largest overlap ratio %.4g, rebound %.3g m/s\n", sim.dt(),
                worst, rebound);
    EXPECT_GT(rebound, 0.1 * v) << "the sphere should bounce off the floor (e ≈ 0.1–0.2 expected)";
  }
  {
    Scene scene = make_scene(box, Material{}, kGravity, 2);
    Simulation sim(scene, make_packing({Vec3(10e-6, 10e-6, 1e-6), Vec3(10e-6, 10e-6, 3.5e-6)}, {1e-6, 1e-6},
                                       {Vec3(0, 0, 0), Vec3(0, 0, -v)}));
    EXPECT_GE(sim.limits().max_impact_speed, v) << "the governor did not see the initial speed";
    run_hard_case(sim, box, 20'000, "1 µm sphere onto a 1 µm sphere on the floor");
  }
}

// Two 2 µm spheres overlapping by 7.5 % of a radius (a configuration file may hold up to
// 10 %), no gravity, at rest: the squeeze is released as speed, √(4 k δ^{5/2} / (5 M̄)) between
// them, which the governor must see, as it sees an initial speed. Without it the auto dt
// (taken from a speed of ~0) was 2e-5 s and the pair flew out of the box at step 1.
TEST(HardCases, AnInitialOverlapIsReleasedAsSpeedTheGovernorSees) {
  const Box box{30e-6, 30e-6, 40e-6};
  Scene scene = make_scene(box, Material{}, Vec3::Zero(), 2);
  const double r = 2e-6, delta = 0.075 * r;
  Simulation sim(scene, make_packing({Vec3(10e-6, 15e-6, 20e-6), Vec3(10e-6 + 2 * r - delta, 15e-6, 20e-6)}, {r, r}));
  const Material m;
  const double k = (2.0 / 3.0) * m.youngs_modulus / (1 - m.poisson_ratio * m.poisson_ratio) * std::sqrt(r / 2);
  const double mbar = 0.5 * (4.0 / 3.0) * kPi * r * r * r * m.density;
  const double release = std::sqrt(0.8 * k * std::pow(delta, 2.5) / mbar);
  EXPECT_GE(sim.limits().max_impact_speed, release) << "the governor did not see the squeeze";
  double separation_speed = 0;
  for (int n = 0; n < 20'000; ++n) {
    sim.step(1);
    if (!state_is_sane(sim, box, 0.08, "released pair")) return;  // it starts at 0.075
    separation_speed = std::max(separation_speed, sim.velocity(1).x() - sim.velocity(0).x());
  }
  std::printf("[measured] released pair: dt %.4g s, separation speed %.4g m/s (undamped bound %.4g)\n", sim.dt(),
              separation_speed, release);
  EXPECT_GT(separation_speed, 0.0);
  EXPECT_LE(separation_speed, release * 1.001) << "more speed than the squeeze held";
}

// The synchronised spin at t_0, right after the half kick that starts a run, is the spin given:
// the kick adds half a step of torque and then shrinks |ω| by half a step of rolling
// resistance, and spin() undoes both. A row of 1 µm spheres pressed into the floor by 0.5 % of
// a radius (normal forces, so rolling resistance, from the first step), spinning at 1e4 rad/s
// (past what half a step of resistance can stop), with friction and rolling friction on.
TEST(Reproducibility, TheSpinAtTheStartIsTheSpinGiven) {
  const Box box{40e-6, 20e-6, 20e-6};
  Material m;
  m.friction = 0.3;
  m.rolling_friction = 0.02;
  const Scene scene = make_scene(box, m, kGravity, 8);
  Vec3List x, w;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (int k = 0; k < 8; ++k) {
    x.emplace_back(3e-6 + k * 4e-6, 10e-6, 0.995e-6);
    w.emplace_back(1e4 * unit(rng), 1e4 * unit(rng), 1e4 * unit(rng));
  }
  Simulation sim(scene, make_packing(x, std::vector<double>(8, 1e-6), {}, w));
  ASSERT_EQ(sim.wall_contact_count(), 8u) << "every sphere pressed into the floor";
  for (std::size_t i = 0; i < 8; ++i)
    EXPECT_LT((sim.spin(i) - w[i]).norm(), 1e-12 * w[i].norm()) << "sphere " << i << ": " << sim.spin(i).transpose();
}

// The same fall along x and along z (a box turned on its side, gravity turned with it):
// the governor takes gravity's work across the box, Σ|g_i| L_i, so both get the same speed
// and the same dt. It took |g| lz, the box's height, whatever gravity's direction.
TEST(HardCases, TheGovernorTakesTheFallAlongGravity) {
  Material m;
  const Packing one = make_packing({Vec3(10e-6, 10e-6, 10e-6)}, {1e-6});
  const Scene along_z = make_scene(Box{20e-6, 20e-6, 1e-3}, m, Vec3(0, 0, -100), 1);
  const Scene along_x = make_scene(Box{1e-3, 20e-6, 20e-6}, m, Vec3(-100, 0, 0), 1);
  const StabilityLimits z = stability_limits(along_z, one), x = stability_limits(along_x, one);
  EXPECT_NEAR(x.max_impact_speed, z.max_impact_speed, 1e-12 * z.max_impact_speed);
  EXPECT_NEAR(x.dt_max, z.dt_max, 1e-12 * z.dt_max);
  EXPECT_NEAR(z.max_impact_speed, 2 * std::sqrt(2 * 100 * 1e-3), 1e-9) << "a pair meets at twice the fall speed";
}

// The strongest cohesion of the paper's range, ε = 25 aJ, between two 1 µm spheres released at
// rest at r = 1.5(Ri+Rj): they reach contact at √(2·0.832ε/M̄) ≈ 0.16 m/s (U(1.5d) − U(d) =
// 0.832 ε), peak overlap ratio ≈ 0.004, and the paper-preset damping (e ≈ 0.16 at that speed)
// keeps them bound. The well's minimum is at contact (both forces vanish at r = d), so the
// pair ends oscillating about δ = 0 and contact_count() may read 0 or 1; what must hold is
// that it never climbs back beyond 1.25 d after the first contact: that would need
// U(1.25d) − U(d) = 0.544 ε of rebound energy, e ≥ 0.81.
TEST(HardCases, StrongCohesionPairReleasedAtOnePointFiveContact) {
  const Box box{20e-6, 20e-6, 20e-6};
  const double d = 2e-6;
  Scene scene = make_scene(box, Material{}, kGravity, 2, 25e-18);
  Simulation sim(scene, make_packing({Vec3(8.5e-6, 10e-6, 10e-6), Vec3(11.5e-6, 10e-6, 10e-6)}, {1e-6, 1e-6}));
  bool touched = false;
  double r_max_after = 0;
  for (int n = 0; n < 30'000; ++n) {
    sim.step(1);
    if (!state_is_sane(sim, box, 0.02, "ε = 25 aJ pair")) return;
    touched = touched || sim.contact_count() > 0;
    if (touched) r_max_after = std::max(r_max_after, (sim.positions()[1] - sim.positions()[0]).norm());
  }
  EXPECT_TRUE(touched);
  EXPECT_LT(r_max_after, 1.25 * d) << "the pair was not kept bound";
  EXPECT_TRUE(std::isfinite(sim.energy().total()));
}

// A 1 µm sphere exactly touching the floor and the wall x = 0, and a 3 µm neighbour exactly
// touching it and the floor (ε = 25 aJ): four contacts starting at δ = 0.
TEST(HardCases, SphereTouchingWallAndNeighbour) {
  const Box box{20e-6, 20e-6, 20e-6};
  Scene scene = make_scene(box, Material{}, kGravity, 2, 25e-18);
  const double xb = 1e-6 + std::sqrt(16.0 - 4.0) * 1e-6;  // |AB| = 4 µm with Δz = 2 µm
  Simulation sim(scene, make_packing({Vec3(1e-6, 10e-6, 1e-6), Vec3(xb, 10e-6, 3e-6)}, {1e-6, 3e-6}));
  run_hard_case(sim, box, 30'000, "touching wall and neighbour");
  EXPECT_GE(sim.wall_contact_count(), 2u);
}

// The paper's densest-starting distribution (Lévy II, design.md §5.7–5.8 placement), scaled to
// a 40 µm box with the paper's number density (5000 in 80×80×100 µm → 500), ε = 25 aJ: placed by
// run_scene (one step), then stepped from that packing.
TEST(HardCases, DenseLevyTwoPlacementWithStrongCohesion) {
  Scene scene;
  scene.box = Box{40e-6, 40e-6, 40e-6};
  scene.n = 500;
  scene.size_distribution = named_distribution("levy-II");
  scene.cohesion.epsilon = 25e-18;
  scene.run.kind = RunLength::Kind::Steps;
  scene.run.steps = 1;
  scene.outputs.rdf = false;
  scene.outputs.series = false;
  const RunResult placed = run_scene(scene, 3);
  ASSERT_EQ(placed.final_packing.size(), 500u);
  std::printf("[measured] Lévy II placement: φ0 (whole box) %.4f, mean radius %.3g m\n", placed.phi_initial_box,
              placed.radii.mean);
  Simulation sim(scene, placed.final_packing);
  run_hard_case(sim, scene.box, 10'000, "dense Lévy II, ε = 25 aJ");
}

// ---------------------------------------------------------------------------------------
// Reproducibility and exact restart.

// A 3×3 layer of 3 µm spheres touching the floor (δ = 0 at t = 0, so gravity keeps those wall
// contacts live), sliding at up to 2 cm/s with spins of up to 1e4 rad/s, under two layers of
// 1–3 µm spheres with 0.1–4 µm gaps, velocities up to 0.3 m/s and spins up to 1e5 rad/s; paper
// material (friction and rolling friction, so tangential histories matter), ε = 5 aJ, gravity.
Packing colliding_cluster(Box& box) {
  std::mt19937_64 gen(99);
  std::uniform_real_distribution<double> radius(1e-6, 3e-6), unit(-1.0, 1.0);
  const double cell = 6.1e-6;
  box = Box{3 * cell + 2e-6, 3 * cell + 2e-6, 3 * cell + 2e-6};
  Packing p;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int l = 0; l < 3; ++l) {
        const double x = 1e-6 + (i + 0.5) * cell, y = 1e-6 + (j + 0.5) * cell;
        if (l == 0) {
          p.position.emplace_back(x, y, 3e-6);
          p.radius.push_back(3e-6);
          p.velocity.emplace_back(0.02 * unit(gen), 0.02 * unit(gen), 0.0);
          p.spin.emplace_back(1e4 * unit(gen), 1e4 * unit(gen), 1e4 * unit(gen));
        } else {
          p.position.emplace_back(x, y, 1e-6 + (l + 0.5) * cell);
          p.radius.push_back(radius(gen));
          p.velocity.emplace_back(0.3 * unit(gen), 0.3 * unit(gen), 0.3 * unit(gen));
          p.spin.emplace_back(1e5 * unit(gen), 1e5 * unit(gen), 1e5 * unit(gen));
        }
      }
  return p;
}

int bitwise_mismatches(const Vec3List& a, const Vec3List& b) {
  if (a.size() != b.size()) return -1;
  int bad = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    for (int c = 0; c < 3; ++c) bad += a[i][c] != b[i][c];
  return bad;
}

// Positions, velocities, spins and forces of every sphere that differ in any bit (signed
// zeros included): -1 if the runs differ in size.
int state_bit_mismatches(const Simulation& a, const Simulation& b) {
  if (a.size() != b.size()) return -1;
  auto same_bits = [](const Vec3& u, const Vec3& w) { return std::memcmp(u.data(), w.data(), sizeof(double) * 3) == 0; };
  int bad = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    bad += same_bits(a.positions()[i], b.positions()[i]) ? 0 : 1;
    bad += same_bits(a.velocity(i), b.velocity(i)) ? 0 : 1;
    bad += same_bits(a.spin(i), b.spin(i)) ? 0 : 1;
    bad += same_bits(a.force(i), b.force(i)) ? 0 : 1;
  }
  return bad;
}

TEST(Reproducibility, SameSceneAndSeedGiveBitwiseIdenticalRuns) {
  Scene scene;
  scene.box = Box{30e-6, 30e-6, 30e-6};
  scene.n = 60;
  scene.cohesion.epsilon = 5e-18;
  scene.run.kind = RunLength::Kind::Steps;
  scene.run.steps = 2000;
  scene.outputs.rdf = false;
  scene.outputs.series = false;
  const RunResult a = run_scene(scene, 11), b = run_scene(scene, 11), c = run_scene(scene, 12);
  ASSERT_EQ(a.final_packing.size(), 60u);
  EXPECT_EQ(bitwise_mismatches(a.final_packing.position, b.final_packing.position), 0);
  EXPECT_EQ(bitwise_mismatches(a.final_packing.velocity, b.final_packing.velocity), 0);
  EXPECT_GT(bitwise_mismatches(a.final_packing.position, c.final_packing.position), 0)
      << "a different seed should give a different placement";

  Box box;
  const Packing p = colliding_cluster(box);
  Scene cluster = make_scene(box, Material{}, kGravity, p.size(), 5e-18);
  Simulation s1(cluster, p), s2(cluster, p);
  s1.step(2000);
  s2.step(2000);
  EXPECT_EQ(bitwise_mismatches(s1.positions(), s2.positions()), 0);
}

TEST(Reproducibility, RestartFromCheckpointIsBitwiseIdentical) {
  Box box;
  const Packing p = colliding_cluster(box);
  Scene scene = make_scene(box, Material{}, kGravity, p.size(), 5e-18);
  Simulation straight(scene, p);
  std::size_t contacts_at_checkpoint = 0;
  straight.step(1000);
  contacts_at_checkpoint = straight.contact_count() + straight.wall_contact_count();
  std::printf("[measured] live contacts at the checkpoint: %zu pairs, %zu wall\n", straight.contact_count(),
              straight.wall_contact_count());
  straight.step(1000);

  const std::string path = (std::filesystem::temp_directory_path() /
                            ("granpack_validation_" + std::to_string(::getpid()) + ".checkpoint")).string();
  Simulation first(scene, p);
  first.step(1000);
  first.write_checkpoint(path);
  Simulation resumed = Simulation::from_checkpoint(scene, path);
  std::filesystem::remove(path);
  EXPECT_EQ(resumed.step_count(), 1000);
  resumed.step(1000);

  EXPECT_GT(contacts_at_checkpoint, 0u) << "the checkpoint should hold live contact histories";
  EXPECT_EQ(resumed.time(), straight.time());
  EXPECT_EQ(bitwise_mismatches(resumed.positions(), straight.positions()), 0);
  Vec3List va, vb, wa, wb;
  for (std::size_t i = 0; i < p.size(); ++i) {
    va.push_back(resumed.velocity(i));
    vb.push_back(straight.velocity(i));
    wa.push_back(resumed.spin(i));
    wb.push_back(straight.spin(i));
  }
  EXPECT_EQ(bitwise_mismatches(va, vb), 0);
  EXPECT_EQ(bitwise_mismatches(wa, wb), 0);
}

// One thread scatters each contact onto both spheres; two scatter in two halves (at 27
// spheres the lower half is empty: TwoThreadsGiveTheBitsOfOne splits a larger bed). A run
// that changes its thread count at
// a checkpoint must still end with the same bits as one that stays on one thread:
// positions, velocities, spins and forces, signed zeros included.
TEST(Reproducibility, ThreadCountMayChangeAtACheckpoint) {
  struct Case {
    const char* name;
    double mu, mu_r, eps;
  };
  for (const Case& c : {Case{"full model", 0.3, 0.002, 5e-18}, Case{"no cohesion", 0.3, 0.002, 0.0},
                        Case{"frictionless", 0.0, 0.0, 0.0}}) {
    SCOPED_TRACE(c.name);
    // A 3×3×3 lattice of 2 µm spheres 3.99 µm apart: every neighbour pair starts in contact
    // (overlap 0.5 % of R), and the random velocities and spins open and close contacts.
    std::mt19937_64 gen(7);
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    const double spacing = 3.99e-6;
    const Box box{3 * spacing + 1e-6, 3 * spacing + 1e-6, 3 * spacing + 1e-6};
    Packing p;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        for (int l = 0; l < 3; ++l) {
          p.position.emplace_back(2.5e-6 + i * spacing, 2.5e-6 + j * spacing, 2.5e-6 + l * spacing);
          p.radius.push_back(2e-6);
          p.velocity.emplace_back(0.002 * unit(gen), 0.002 * unit(gen), 0.002 * unit(gen));
          p.spin.emplace_back(1e3 * unit(gen), 1e3 * unit(gen), 1e3 * unit(gen));
        }
    Material mat;
    mat.youngs_modulus = 1e5;  // soft (paper-fast): the lattice sags under gravity instead of bursting
    mat.friction = c.mu;
    mat.rolling_friction = c.mu_r;
    Scene scene = make_scene(box, mat, kGravity, p.size(), c.eps);
    scene.threads = 1;
    Simulation straight(scene, p);
    std::size_t most_contacts = 0;
    for (int k = 0; k < 2000; ++k) {
      straight.step(1);
      most_contacts = std::max(most_contacts, straight.contact_count());
    }
    EXPECT_GT(most_contacts, 20u) << "the lattice's neighbours should stay in contact";

    const std::string path = (std::filesystem::temp_directory_path() /
                              ("granpack_threads_" + std::to_string(::getpid()) + ".checkpoint")).string();
    Simulation first(scene, p);
    first.step(1000);
    first.write_checkpoint(path);
    Scene two = scene;
    two.threads = 2;
    Simulation resumed = Simulation::from_checkpoint(two, path);
    std::filesystem::remove(path);
    resumed.step(1000);
    EXPECT_EQ(state_bit_mismatches(resumed, straight), 0) << "vectors that differ in some bit";
  }
}

// Within one step(n) call each kick pass also drifts the spheres for the next step; the
// last step of a call does not. n calls of step(1) must give the same bits as one step(n),
// across list rebuilds, on one thread and on two.
TEST(Reproducibility, OneCallOfManyStepsEqualsManyCallsOfOne) {
  for (int threads : {1, 2}) {
    for (double eps : {0.0, 5e-18}) {
      SCOPED_TRACE("threads " + std::to_string(threads) + ", epsilon " + std::to_string(eps));
      Box box;
      const Packing p = colliding_cluster(box);
      Scene scene = make_scene(box, Material{}, kGravity, p.size(), eps);
      scene.threads = threads;
      Simulation one_by_one(scene, p), at_once(scene, p);
      for (int k = 0; k < 3000; ++k) one_by_one.step(1);
      at_once.step(3000);
      EXPECT_GE(at_once.neighbor_rebuilds(), 4) << "the run should cross list rebuilds (the first build counts)";
      EXPECT_EQ(at_once.neighbor_rebuilds(), one_by_one.neighbor_rebuilds());
      EXPECT_EQ(at_once.step_count(), one_by_one.step_count());
      EXPECT_EQ(state_bit_mismatches(at_once, one_by_one), 0) << "vectors that differ in some bit";
    }
  }
}

// A checkpoint file as the engine writes it (native layout): the header (magic, step,
// rebuilds, dt, six limits, the limiting term's name), then each array as a 64-bit length
// and its elements: x v w sums r id x_ref, the contacts (i j, history, √R̄), the cohesion
// list's start and partner, the walls; last the checksum of all the bytes before it. Where
// each array's elements start, how many there are, and where the last one ends.
constexpr std::size_t kCheckpointElement[11] = {24, 24, 24, 8, 8, 4, 24, 40, 4, 4, 32};
constexpr int kCheckpointContacts = 7, kCheckpointCohesionPartners = 9, kCheckpointWalls = 10;
struct CheckpointArrays {
  std::size_t start[11], count[11], end;
};
CheckpointArrays checkpoint_arrays(const std::string& bytes) {
  auto u64_at = [&](std::size_t at) {
    std::uint64_t v = 0;
    if (at + sizeof v <= bytes.size()) std::memcpy(&v, bytes.data() + at, sizeof v);
    return v;
  };
  CheckpointArrays a{};
  std::size_t at = 8 + 8 + 8 + 8 + 6 * 8;
  at += 8 + u64_at(at);
  for (int k = 0; k < 11; ++k) {
    a.count[k] = u64_at(at);
    a.start[k] = at + 8;
    at = a.start[k] + a.count[k] * kCheckpointElement[k];
  }
  a.end = at;
  return a;
}

// The one-thread force pass kicks a sphere once the entries naming it are done, which holds
// only for contact entries in owner order (after the far ones) and wall entries in sphere
// order; two threads' cohesion shares need each owner's partners in index order. A
// checkpoint whose lists are out of those orders is refused as corrupt, naming which: here a
// 216-sphere lattice's checkpoint (with cohesion) with the first and last elements of its
// contact entries, wall entries or cohesion partners swapped, the file read as the engine
// writes it (native layout: the header, then each array as a 64-bit length and its
// elements). So is one whose header holds a negative step or rebuild count.
// `sim`'s checkpoint written to `path` (a file under the temporary folder named by `tag`
// and the process id), and its bytes.
std::string checkpoint_bytes(const Simulation& sim, const std::string& tag, std::string& path) {
  path = (std::filesystem::temp_directory_path() / ("granpack_" + tag + "_" + std::to_string(::getpid()) + ".checkpoint"))
             .string();
  sim.write_checkpoint(path);
  std::ifstream in(path, std::ios::binary);
  return {(std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()};
}

// A checkpoint's bytes changed on purpose, with the checksum at its end made to fit them
// again (as a file that was written so would have it).
std::string resealed(std::string bytes) {
  const std::uint64_t sum = checkpoint_checksum(bytes.data(), bytes.size() - 8);
  bytes.replace(bytes.size() - 8, 8, reinterpret_cast<const char*>(&sum), 8);
  return bytes;
}
// Writes `bytes` as a checkpoint at `bad` (resealed unless `reseal` is false: the checks on
// what a checkpoint holds are past its checksum) and expects a restore to refuse it as input,
// with `why` in the message.
void expect_refused(const Scene& scene, const std::string& bad, const std::string& bytes, const std::string& why,
                    bool reseal = true) {
  std::ofstream(bad, std::ios::binary | std::ios::trunc) << (reseal ? resealed(bytes) : bytes);
  try {
    Simulation::from_checkpoint(scene, bad);
    ADD_FAILURE() << "a corrupt checkpoint (" << why << ") was resumed";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << e.what();
  }
  std::filesystem::remove(bad);
}

TEST(Reproducibility, ACheckpointWithListsOutOfOrderOrImpossibleValuesIsRefused) {
  const Box box{14e-6, 14e-6, 14e-6};
  Packing lattice;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      for (int k = 0; k < 6; ++k) {
        lattice.position.emplace_back(1e-6 + i * 1.99e-6, 1e-6 + j * 1.99e-6, 1e-6 + k * 1.99e-6);
        lattice.radius.push_back(1e-6);
      }
  const Scene scene = make_scene(box, Material{}, kGravity, lattice.size(), 5e-18);
  Simulation sim(scene, lattice);
  sim.step(5);
  std::string path;
  const std::string bytes = checkpoint_bytes(sim, "order", path);
  const CheckpointArrays arrays = checkpoint_arrays(bytes);
  ASSERT_EQ(arrays.end + 8, bytes.size()) << "the file is not laid out as this test reads it";
  const std::size_t *start = arrays.start, *count = arrays.count, *element = kCheckpointElement;
  ASSERT_EQ(count[0], lattice.size());
  for (const auto& [list, why] :
       {std::pair{kCheckpointContacts, "owner order"}, std::pair{kCheckpointWalls, "sphere order"},
        std::pair{kCheckpointCohesionPartners, "index order"}}) {
    SCOPED_TRACE(why);
    ASSERT_GE(count[list], 2u);
    const std::size_t first = start[list], last = start[list] + (count[list] - 1) * element[list];
    std::uint32_t sphere_first, sphere_last;  // the owner, the wall contact's sphere, or the partner
    std::memcpy(&sphere_first, bytes.data() + first, 4);
    std::memcpy(&sphere_last, bytes.data() + last, 4);
    ASSERT_LT(sphere_first, sphere_last);
    std::string swapped = bytes;
    swapped.replace(first, element[list], bytes, last, element[list]);
    swapped.replace(last, element[list], bytes, first, element[list]);
    expect_refused(scene, path + ".swapped", swapped, why);
  }
  // Negative counters in the header (after the 8-byte magic: the step, then the rebuild count).
  for (const std::size_t at : {std::size_t{8}, std::size_t{16}}) {
    SCOPED_TRACE("a negative count at byte " + std::to_string(at));
    std::string negative = bytes;
    const std::int64_t minus_one = -1;
    negative.replace(at, 8, reinterpret_cast<const char*>(&minus_one), 8);
    expect_refused(scene, path + ".negative", negative, "negative");
  }
  // Values no run writes: a time step of 0, a negative radius, an id twice (the state is
  // put back in id order), a position not finite or outside the scene's box; an array's
  // length beyond the file's bytes, refused before memory is asked for it.
  auto put = [&](std::size_t at, auto value, const std::string& why) {
    std::string changed = bytes;
    changed.replace(at, sizeof value, reinterpret_cast<const char*>(&value), sizeof value);
    expect_refused(scene, path + ".changed", changed, why);
  };
  constexpr int kX = 0, kR = 4, kId = 5;
  put(24, 0.0, "time step is not a positive number");
  put(24, std::numeric_limits<double>::quiet_NaN(), "time step is not a positive number");
  put(start[kR] + 3 * element[kR], -1e-6, "radius is not a positive number");
  put(start[kId], std::uint32_t{1}, "ids are not each of 0..n-1 once");
  put(start[kId], std::uint32_t{100000}, "ids are not each of 0..n-1 once");
  put(start[kX] + 8, std::numeric_limits<double>::infinity(), "not finite");
  put(start[kX] + 8, 1.0, "outside this scene's box");
  put(start[kR] - 8, std::uint64_t{1} << 40, "truncated or corrupt");
  put(start[kCheckpointWalls] - 8, std::uint64_t{1} << 60, "truncated or corrupt");
  EXPECT_EQ(Simulation::from_checkpoint(scene, path).step_count(), 5);  // the file as written
  std::filesystem::remove(path);
}

// Checkpoints of the same format written before each entry was owned by its pair's higher
// index list a pair of equal spheres by its lower index. The two-thread split without
// cohesion needs every partner below its owner (else its halves would write each other's
// sums), so a restore turns such entries around, histories negated, and sorts the list as a
// rebuild does. Here a 2048-sphere squeezed lattice's checkpoint, sliding contacts and all,
// is rewritten so that every entry is owned by its lower index (history negated, sorted by
// that owner): resumed on two threads, it must give the bits of the checkpoint as written,
// resumed on one. Without the turn, the order of terms differs on any thread count and two
// threads race.
// nx × ny × nz spheres of 1 µm (with `jitter`, 0.99–1 µm), 1.985 µm apart, so that all
// neighbours overlap, with random velocities (±1 mm/s) and spins (±1000 /s) from `seed`.
Packing squeezed_lattice(int nx, int ny, int nz, bool jitter, std::uint64_t seed) {
  Packing lattice;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const double r = 1e-6, spacing = 1.985e-6;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k) {
        lattice.position.emplace_back(r + i * spacing, r + j * spacing, r + k * spacing);
        lattice.radius.push_back(jitter ? r * (0.995 + 0.005 * unit(rng)) : r);
        lattice.velocity.emplace_back(1e-3 * unit(rng), 1e-3 * unit(rng), 1e-3 * unit(rng));
        lattice.spin.emplace_back(1e3 * unit(rng), 1e3 * unit(rng), 1e3 * unit(rng));
      }
  return lattice;
}
// The 2048-sphere one, in a box that fits it.
Packing squeezed_lattice_2048(Box& box) {
  box = Box{34e-6, 34e-6, 18e-6};
  return squeezed_lattice(16, 16, 8, false, 11);
}

// A checkpoint ends in a checksum of its bytes: a bit flipped (in a velocity, a value no other
// check can tell from a good one; in the step count; in the checksum itself), three bits
// flipped in two words of one lane 32 bytes apart (bit 63 of one, bits 63 and 34 of the next:
// a change that a hash without a rotation in its rounds lets cancel), a byte cut off or one
// added is refused before the state's values are checked. Format 03 (the same bytes without
// the checksum) is still resumed, bit for bit as the same state; with bytes after its data it
// is refused.
TEST(Reproducibility, ACheckpointWhoseBytesDoNotMatchItsChecksumIsRefused) {
  Box box;
  const Packing lattice = squeezed_lattice_2048(box);
  Material m;
  m.friction = 0.5;
  const Scene scene = make_scene(box, m, kGravity, lattice.size(), 0.0);
  Simulation sim(scene, lattice);
  sim.step(10);
  std::string path;
  const std::string bytes = checkpoint_bytes(sim, "checksum", path);
  const CheckpointArrays arrays = checkpoint_arrays(bytes);
  ASSERT_EQ(arrays.end + 8, bytes.size()) << "the file is not laid out as this test reads it";
  std::uint64_t stored;
  std::memcpy(&stored, bytes.data() + bytes.size() - 8, 8);
  EXPECT_EQ(stored, checkpoint_checksum(bytes.data(), bytes.size() - 8));
  const std::string bad = path + ".bad";
  auto expect_corrupt = [&](const std::string& changed, const std::string& why) {
    expect_refused(scene, bad, changed, why, false);
  };
  constexpr int kV = 1;
  for (const std::size_t at : {arrays.start[kV] + 24 * 100 + 8, std::size_t{9}, bytes.size() - 3}) {
    SCOPED_TRACE("a bit flipped at byte " + std::to_string(at));
    std::string flipped = bytes;
    flipped[at] = static_cast<char>(flipped[at] ^ 0x10);
    expect_corrupt(flipped, "checksum does not match");
  }
  {
    // An 8-byte word of the hash's (counted from the file's start) among the velocities.
    const std::size_t word = (arrays.start[kV] + 24 * 100 + 7) / 8 * 8;
    std::string three = bytes;
    three[word + 7] = static_cast<char>(three[word + 7] ^ 0x80);            // bit 63
    three[word + 32 + 7] = static_cast<char>(three[word + 32 + 7] ^ 0x80);  // bit 63
    three[word + 32 + 4] = static_cast<char>(three[word + 32 + 4] ^ 0x04);  // bit 34
    expect_corrupt(three, "checksum does not match");
  }
  expect_corrupt(bytes.substr(0, bytes.size() - 1), "truncated");
  expect_corrupt(bytes + std::string(1, '\0'), "bytes follow its checksum");
  std::string format02 = bytes;
  format02[7] = '2';
  expect_corrupt(format02, "has checkpoint format 02; this engine reads formats 03 and 04");

  std::string format03 = bytes.substr(0, bytes.size() - 8);
  format03[7] = '3';
  expect_corrupt(format03 + bytes.substr(bytes.size() - 8), "bytes follow its data");
  std::ofstream(bad, std::ios::binary | std::ios::trunc) << format03;
  Simulation unchecked = Simulation::from_checkpoint(scene, bad);
  Simulation checked = Simulation::from_checkpoint(scene, path);
  std::filesystem::remove(bad);
  std::filesystem::remove(path);
  EXPECT_EQ(state_bit_mismatches(unchecked, checked), 0) << "vectors that differ in some bit";
  unchecked.step(10);
  checked.step(10);
  EXPECT_EQ(state_bit_mismatches(unchecked, checked), 0) << "vectors that differ in some bit, 10 steps on";
}

// Two threads split the one-thread pass at a sphere H near the middle (here ~1024) and hold
// back thread 1's terms on spheres below H: the bits of one thread, with the tangential law
// and the rolling resistance each on or off (the scatter's held lanes differ by both), and
// with cohesion, whose scatter each thread runs for its share of the spheres. The radii
// differ a little (0.995–1 µm): a cohesion pair is listed by its larger sphere, so owners on
// both sides of the shares' boundary list partners on the other. A 10 nm skin makes the run
// rebuild its lists, and with them the shares' runs of partners. Three threads give the same
// bits too.
TEST(Reproducibility, TwoThreadsGiveTheBitsOfOne) {
  struct Case {
    double mu, mu_r, eps;
  };
  for (const Case c : {Case{0.5, 0.002, 0.0}, Case{0.5, 0.0, 0.0}, Case{0.0, 0.002, 0.0}, Case{0.0, 0.0, 0.0},
                       Case{0.5, 0.002, 5e-18}, Case{0.0, 0.0, 5e-18}}) {
    SCOPED_TRACE("mu " + std::to_string(c.mu) + ", mu_r " + std::to_string(c.mu_r) + ", eps " +
                 std::to_string(c.eps * 1e18) + " aJ");
    Box box;
    squeezed_lattice_2048(box);
    const Packing lattice = squeezed_lattice(16, 16, 8, true, 11);
    Material m;
    m.friction = c.mu;
    m.rolling_friction = c.mu_r;
    Scene scene = make_scene(box, m, kGravity, lattice.size(), c.eps);
    scene.skin = 10e-9;
    use_fixed_dt(scene, 2.4e-9);  // as in KicksBehindTheForceFront…: 40 steps cross list rebuilds
    Simulation one(scene, lattice);
    scene.threads = 2;
    Simulation two(scene, lattice);
    scene.threads = 3;  // the force pass on two of them, the opening drift on three
    Simulation three(scene, lattice);
    one.step(40);
    two.step(40);
    three.step(40);
    ASSERT_GT(one.contact_count(), 2 * lattice.size()) << "the lattice should be squeezed";
    ASSERT_GE(one.neighbor_rebuilds(), 3) << "the run should cross list rebuilds (the first build counts)";
    EXPECT_EQ(state_bit_mismatches(two, one), 0) << "vectors that differ in some bit";
    EXPECT_EQ(state_bit_mismatches(three, one), 0) << "vectors that differ in some bit (3 threads)";
  }
}

TEST(Reproducibility, ACheckpointWithEntriesOwnedByTheLowerIndexResumesBitForBit) {
  Box box;
  const Packing lattice = squeezed_lattice_2048(box);
  Material m;
  m.friction = 0.5;
  m.rolling_friction = 0.002;
  Scene scene = make_scene(box, m, kGravity, lattice.size(), 0.0);
  Simulation sim(scene, lattice);
  sim.step(20);
  ASSERT_GT(sim.contact_count(), 2 * lattice.size()) << "the lattice should be squeezed";
  std::string path;
  std::string bytes = checkpoint_bytes(sim, "lower", path);
  const CheckpointArrays arrays = checkpoint_arrays(bytes);
  ASSERT_EQ(arrays.end + 8, bytes.size()) << "the file is not laid out as this test reads it";
  const std::size_t entries = arrays.count[kCheckpointContacts], first = arrays.start[kCheckpointContacts];
  struct Entry {
    std::uint32_t i, j;
    double h[3], sqrt_rbar;
  };
  static_assert(sizeof(Entry) == 40, "the entries as the engine writes them");
  std::vector<Entry> list(entries);
  std::memcpy(list.data(), bytes.data() + first, entries * sizeof(Entry));
  std::size_t sliding = 0;
  for (Entry& e : list) {
    ASSERT_GT(e.i, e.j) << "this engine owns an entry by its higher index";
    std::swap(e.i, e.j);
    for (double& c : e.h) c = -c;
    sliding += e.h[0] != 0.0 ? 1 : 0;
  }
  ASSERT_GT(sliding, lattice.size()) << "too few tangential springs for the turn to matter";
  std::sort(list.begin(), list.end(), [](const Entry& a, const Entry& b) { return a.i != b.i ? a.i < b.i : a.j < b.j; });
  std::memcpy(bytes.data() + first, list.data(), entries * sizeof(Entry));
  const std::string lower = path + ".lower";
  std::ofstream(lower, std::ios::binary) << resealed(bytes);
  Simulation as_written = Simulation::from_checkpoint(scene, path);
  Scene two = scene;
  two.threads = 2;
  Simulation turned = Simulation::from_checkpoint(two, lower);
  std::filesystem::remove(path);
  std::filesystem::remove(lower);
  as_written.step(20);
  turned.step(20);
  EXPECT_EQ(state_bit_mismatches(turned, as_written), 0) << "vectors that differ in some bit";
}

// Histories survive a rebuild keyed by permanent ids, a pair's and a wall contact's in their
// own keys: sphere X (pressed on the x = 0 wall by gravity along −x, sliding along y) and
// sphere A (resting on X, sliding faster) have ids 257 and 256 in one run, where a key of
// the wall 0 contact of sphere 257 built as (wall + 1)·2^40 + id would equal the pair's
// 256·2^32 + 257, and ids 1 and 0 in the other; 256 spheres resting on the wall far from
// them fill the other ids. The cell order depends on positions only here (no two spheres
// share a cell), so the two runs must give the same bits for X's force at every step,
// across list rebuilds (a 20 nm skin).
TEST(HardCases, WallAndPairHistoriesKeepApartWhateverTheIds) {
  Material m = elastic_material(1e6);
  m.friction = 1.0;
  const double R = 5e-6;
  const Box box{60e-6, 400e-6, 400e-6};
  const Vec3 g{-9.81, 0.0, 0.0};
  Vec3List filler_x;
  for (int a = 0; a < 16; ++a)
    for (int b = 0; b < 16; ++b) filler_x.emplace_back(R, 10e-6 + 20e-6 * a, 10e-6 + 20e-6 * b);
  // Both contacts at about their static Hertz overlaps (δ = (F/k)^{2/3}: X carries 2 weights).
  const double weight = sphere_mass(R) * 9.81, k_wall = hertz_stiffness(m, R), k_pair = hertz_stiffness(m, R / 2);
  const double on_wall = std::pow(2 * weight / k_wall, 2.0 / 3.0), on_x = std::pow(weight / k_pair, 2.0 / 3.0);
  const Vec3 x_pos(R - on_wall, 200e-6, 370e-6), a_pos(3 * R - on_wall - on_x, 200e-6, 370e-6);
  const Vec3 x_vel(0, -0.002, 0), a_vel(0, 0.01, 0);
  auto run = [&](bool pair_first, std::int64_t& rebuilds) {
    Vec3List x, v;
    std::vector<double> r;
    if (pair_first) x = {a_pos, x_pos}, v = {a_vel, x_vel};
    for (const Vec3& p : filler_x) x.push_back(p), v.push_back(Vec3::Zero());
    if (!pair_first) x.push_back(a_pos), x.push_back(x_pos), v.push_back(a_vel), v.push_back(x_vel);
    r.assign(x.size(), R);
    const std::size_t sphere_x = pair_first ? 1 : 257;
    Scene scene = make_scene(box, m, g, x.size());
    scene.skin = 0.02e-6;
    Simulation sim(scene, make_packing(x, r, v));
    std::vector<Vec3> f;
    for (int k = 0; k < 120; ++k) {
      sim.step(1);
      f.push_back(sim.force(sphere_x));
    }
    rebuilds = sim.neighbor_rebuilds();
    return f;
  };
  std::int64_t rebuilds_high = 0, rebuilds_low = 0;
  const std::vector<Vec3> high = run(false, rebuilds_high), low = run(true, rebuilds_low);
  ASSERT_GE(rebuilds_high, 4) << "too few rebuilds: the test tests nothing";
  ASSERT_EQ(rebuilds_high, rebuilds_low);
  double largest = 0;
  int differing = 0;
  for (std::size_t k = 0; k < high.size(); ++k) {
    largest = std::max(largest, std::abs(low[k].y()));
    differing += high[k] == low[k] ? 0 : 1;
  }
  ASSERT_GT(largest, 0.0) << "no tangential force on X: the test tests nothing";
  EXPECT_EQ(differing, 0) << "steps whose force on X differs between the two numberings (of " << high.size() << ")";
}

// On one thread the force pass kicks and drifts each block of spheres once no entry left
// names it; the entries whose spheres lie 8192 or more apart in index go first. A squeezed
// lattice of 32×32×24 spheres of 0.99–1 µm (24 576, most touching their neighbours, random
// velocities and spins, with and without cohesion, a 10 nm skin so that the lists are
// rebuilt within the run) has such pairs across the cell order's seams, each entry owned by
// its pair's later sphere. One step(40) on one thread (here with the stores streamed, which give the same
// bits) must give the bits of forty step(1) calls (each drift in a pass of its own), of
// step(40) on two threads, and of 20 steps, a checkpoint and 20 more. Two threads split the
// one-thread pass at a sphere H (compute_forces_split), the terms of thread 1's entries on
// spheres below H held back and added after thread 0's; with cohesion each first scatters
// the LJ sums of its share of the spheres. A kick that ran before a far entry or a held term
// added its own, or a share that missed the terms from the other's owners, fails these.
TEST(Reproducibility, KicksBehindTheForceFrontMatchSeparatePassesAndTwoThreads) {
  const Box box{66e-6, 66e-6, 50e-6};
  const Packing lattice = squeezed_lattice(32, 32, 24, true, 2024);
  for (double eps : {5e-18, 0.0}) {
    SCOPED_TRACE("epsilon " + std::to_string(eps));
    Scene scene = make_scene(box, Material{}, kGravity, lattice.size(), eps);
    scene.skin = 10e-9;
    // The dt the governor chose before it counted the lattice's squeeze as released speed
    // (now 4× smaller): 40 steps of it cross list rebuilds, which this test is about.
    use_fixed_dt(scene, 2.4e-9);
    Scene streamed = scene;
    streamed.streaming_stores = Scene::StreamingStores::always;
    Simulation fused(streamed, lattice), separate(scene, lattice), first_half(scene, lattice);
    fused.step(40);
    for (int k = 0; k < 40; ++k) separate.step(1);
    first_half.step(20);
    const std::string path = (std::filesystem::temp_directory_path() /
                              ("granpack_front_" + std::to_string(::getpid()) + ".checkpoint")).string();
    first_half.write_checkpoint(path);
    Simulation resumed = Simulation::from_checkpoint(scene, path);
    std::filesystem::remove(path);
    resumed.step(20);
    scene.threads = 2;
    Simulation two_threads(scene, lattice);
    two_threads.step(40);
    ASSERT_GT(fused.contact_count(), 40000u);  // the lattice stayed squeezed
    ASSERT_GE(fused.neighbor_rebuilds(), 3) << "the run should cross list rebuilds (the first build counts)";
    ASSERT_GT(resumed.neighbor_rebuilds(), first_half.neighbor_rebuilds()) << "no rebuild after the checkpoint";
    EXPECT_EQ(state_bit_mismatches(fused, separate), 0) << "vectors that differ in some bit";
    EXPECT_EQ(state_bit_mismatches(fused, two_threads), 0) << "vectors that differ in some bit";
    EXPECT_EQ(state_bit_mismatches(fused, resumed), 0) << "vectors that differ in some bit";
  }
}

// Two equal spheres side by side along x, sliding past each other along y (gravity off,
// μ = 1). A contact entry is owned by its pair's higher index, and a rebuild renumbers the
// spheres by cell (cells of 10.5 µm here): sphere 0 starts 4 nm above the cell boundary at
// y = 21 µm and sphere 1 4 nm below it, and by the first rebuild (a 20 nm skin: after five
// steps) each has crossed it, which puts the other's cell first and turns the pair's entry
// around. The tangential displacement must turn with it. Reference: the same pair moved down
// to the middle of the cells (y = 15.75 µm), where no rebuild changes the spheres' order, so
// that its entry keeps one orientation throughout. Tolerance: 1e-8 of the largest tangential
// force (the shift changes only the positions' rounding; a displacement kept with the wrong
// sign is off by ~10 % of it for a step).
TEST(HardCases, EqualSpheresKeepTheirSpringThroughARenumberingRebuild) {
  Material m = elastic_material(1e6);
  m.friction = 1.0;
  const double R = 5e-6, v_normal = 0.001, v_slide = 0.01;
  const Box box{42e-6, 42e-6, 42e-6};
  auto run = [&](double y, bool& renumbered) {
    Scene scene = make_scene(box, m, kNoGravity, 2);
    scene.skin = 0.02e-6;
    Simulation sim(scene, make_packing({Vec3(5e-6, y + 0.004e-6, 20e-6), Vec3(5e-6 + 2 * R - 1e-12, y - 0.004e-6, 20e-6)},
                                       {R, R}, {Vec3(v_normal, -v_slide, 0), Vec3(-v_normal, v_slide, 0)}));
    const bool first_in_slot_0 = sim.positions()[0].x() < 10e-6;
    std::vector<double> ft;
    std::int64_t rebuilds_in_contact = 0;
    do {
      sim.step(1);
      if (sim.contact_count() == 0) break;
      ft.push_back(sim.force(0).y());
      rebuilds_in_contact = sim.neighbor_rebuilds() - 1;
      renumbered = renumbered || (sim.positions()[0].x() < 10e-6) != first_in_slot_0;
    } while (sim.step_count() < 100000);
    return std::make_pair(ft, rebuilds_in_contact);
  };
  bool renumbered = false, reference_renumbered = false;
  const auto [turned, turned_rebuilds] = run(21e-6, renumbered);
  const auto [reference, reference_rebuilds] = run(15.75e-6, reference_renumbered);
  ASSERT_TRUE(renumbered) << "the rebuilds kept the spheres' order: the test tests nothing";
  ASSERT_FALSE(reference_renumbered) << "the reference's entry turned around too: it checks nothing";
  ASSERT_GE(turned_rebuilds, 2);
  ASSERT_GE(reference_rebuilds, 2) << "the reference should carry its spring through rebuilds as well";
  ASSERT_EQ(turned.size(), reference.size());
  double largest = 0, worst = 0;
  for (std::size_t k = 0; k < turned.size(); ++k) {
    largest = std::max(largest, std::abs(reference[k]));
    worst = std::max(worst, std::abs(turned[k] - reference[k]));
  }
  ASSERT_GT(largest, 0.0);
  std::printf("[measured] sliding equal pair: %zu steps in contact, %lld rebuilds, largest |F_t| %.3e N, "
              "largest difference %.3e N\n",
              turned.size(), static_cast<long long>(turned_rebuilds), largest, worst);
  EXPECT_LT(worst, 1e-8 * largest);
}

TEST(Reproducibility, ACheckpointWithoutCohesionIsRefusedByASceneWithCohesion) {
  Box box;
  const Packing p = colliding_cluster(box);
  Scene scene = make_scene(box, Material{}, kGravity, p.size(), 0.0);
  Simulation sim(scene, p);
  sim.step(10);
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("granpack_nocohesion_" + std::to_string(::getpid()) + ".checkpoint")).string();
  sim.write_checkpoint(path);
  Scene cohesive = scene;
  cohesive.cohesion.epsilon = 5e-18;
  try {
    Simulation::from_checkpoint(cohesive, path);
    ADD_FAILURE() << "a scene with cohesion resumed a checkpoint that has no cohesion list";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("without a cohesion list"), std::string::npos) << e.what();
  }
  EXPECT_EQ(Simulation::from_checkpoint(scene, path).step_count(), 10);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace granpack
