#pragma once
// Shared pieces of the physics validation suites: reference solutions computed here from the
// paper's formulas (eqs. 3, 10) and design.md §5, independently of the engine's force code,
// plus small scene/packing builders for hand-made configurations.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "granpack/packing.hpp"
#include "granpack/scene.hpp"
#include "granpack/simulation.hpp"
#include "granpack/vec.hpp"

namespace granpack::validation {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kPaperDensity = 2500.0 / kPi;  // Table 1 [kg/m³]

inline double sphere_mass(double radius, double density = kPaperDensity) {
  return density * 4.0 / 3.0 * kPi * radius * radius * radius;
}
inline double effective_modulus(const Material& m) {  // eq. 7: E = Y/(1 − ν²)
  return m.youngs_modulus / (1.0 - m.poisson_ratio * m.poisson_ratio);
}
// Eq. 3's elastic term F = k δ^{3/2} with k = ⅔ E √R̄. A wall is a sphere of infinite
// radius (R̄ = R) and infinite mass (M̄ = m), design.md §5.6.
inline double hertz_stiffness(const Material& m, double reduced_radius) {
  return 2.0 / 3.0 * effective_modulus(m) * std::sqrt(reduced_radius);
}
// The damping coefficient of eq. 3: F_damp = c √δ δ' with c = γn E √R̄.
inline double hertz_damping(const Material& m, double reduced_radius) {
  return m.damping_time * effective_modulus(m) * std::sqrt(reduced_radius);
}
inline double reduced(double a, double b) { return a * b / (a + b); }

// Undamped Hertz collision of F = k δ^{3/2}, reduced mass M̄, approach speed v.
// Energy: ½M̄v² = (2/5) k δmax^{5/2}  ⇒  δmax = (5 M̄ v² / (4k))^{2/5}.
// Time: t_c = 2 ∫0^δmax dδ / √(v² − (4k/5M̄) δ^{5/2}) = 2 (δmax/v) ∫0^1 dx / √(1 − x^{5/2})
//           = 2 (δmax/v) (2/5) B(2/5, 1/2) = [2 (5/4)^{2/5} (2/5) B(2/5,1/2)] (M̄/k)^{2/5} v^{−1/5},
// and the bracket is 2.9432·1.09336 = 3.2180, design.md §5.2's prefactor.
inline double hertz_time_prefactor() {
  const double beta = std::tgamma(0.4) * std::tgamma(0.5) / std::tgamma(0.9);
  return 2.0 * std::pow(1.25, 0.4) * 0.4 * beta;
}
inline double hertz_contact_time(double reduced_mass, double k, double v) {
  return 3.218 * std::pow(reduced_mass / k, 0.4) * std::pow(v, -0.2);
}
inline double hertz_peak_overlap(double reduced_mass, double k, double v) {
  return std::pow(5.0 * reduced_mass * v * v / (4.0 * k), 0.4);
}

// The pair's normal ODE integrated with classical RK4 at a tiny step:
//   M̄ δ'' = −max(0, k δ^{3/2} + c √δ δ') + M̄ g_in,      δ(0) = 0, δ'(0) = v_in,
// where g_in is a constant acceleration pushing the pair together (gravity onto a floor).
// The normal force is clipped at zero as the engine does (design.md §5.1). Once the clipped
// force is zero during restitution, kδ + cδ' < 0 with δ' < 0 constant (g_in = 0) and δ
// decreasing keeps it negative: the rest of the contact is free flight, so "the force
// reaches zero" and "δ returns to 0" give the same exit speed. We integrate until δ
// crosses 0 and interpolate linearly inside that last step.
struct ContactOdeResult {
  double restitution = 0;   // |δ'| at exit / v_in
  double contact_time = 0;  // [s], touch to separation
  double peak_overlap = 0;  // [m]
};
inline ContactOdeResult integrate_contact(double reduced_mass, double k, double c, double v_in,
                                          double g_in = 0.0, int steps_per_contact = 200000) {
  const double h = hertz_contact_time(reduced_mass, k, v_in) / steps_per_contact;
  auto accel = [&](double d, double u) {
    if (d <= 0.0) return g_in;
    const double s = std::sqrt(d);
    const double f = std::max(0.0, k * d * s + c * s * u);
    return g_in - f / reduced_mass;
  };
  double d = 0.0, u = v_in, t = 0.0, dmax = 0.0;
  for (std::int64_t n = 0; n < 1000LL * steps_per_contact; ++n) {
    const double k1d = u, k1u = accel(d, u);
    const double k2d = u + 0.5 * h * k1u, k2u = accel(d + 0.5 * h * k1d, u + 0.5 * h * k1u);
    const double k3d = u + 0.5 * h * k2u, k3u = accel(d + 0.5 * h * k2d, u + 0.5 * h * k2u);
    const double k4d = u + h * k3u, k4u = accel(d + h * k3d, u + h * k3u);
    const double dn = d + h / 6.0 * (k1d + 2 * k2d + 2 * k3d + k4d);
    const double un = u + h / 6.0 * (k1u + 2 * k2u + 2 * k3u + k4u);
    if (dn <= 0.0 && n > 0) {
      const double f = d / (d - dn);
      return {-(u + f * (un - u)) / v_in, t + f * h, dmax};
    }
    d = dn;
    u = un;
    t += h;
    dmax = std::max(dmax, d);
  }
  return {std::numeric_limits<double>::quiet_NaN(), t, dmax};
}

// Lennard-Jones pair of eq. 10 with σ = 2^{−1/6}(Ri+Rj):
// U = 4ε[(σ/r)^12 − (σ/r)^6], F = −dU/dr = (24ε/σ)[2(σ/r)^13 − (σ/r)^7] (positive = repulsive).
inline double lj_sigma(double ri, double rj) { return std::pow(2.0, -1.0 / 6.0) * (ri + rj); }
inline double lj_energy(double eps, double sigma, double r) {
  const double s6 = std::pow(sigma / r, 6);
  return 4.0 * eps * (s6 * s6 - s6);
}
inline double lj_force(double eps, double sigma, double r) {
  const double s = sigma / r;
  return 24.0 * eps / sigma * (2.0 * std::pow(s, 13) - std::pow(s, 7));
}

// A material with every dissipation switched off.
inline Material elastic_material(double youngs_modulus = 1e8) {
  Material m;
  m.youngs_modulus = youngs_modulus;
  m.poisson_ratio = 0.3;
  m.density = kPaperDensity;
  m.damping_time = 0.0;
  m.friction = 0.0;
  m.rolling_friction = 0.0;
  return m;
}

inline Scene make_scene(const Box& box, const Material& material, const Vec3& gravity,
                        std::size_t n, double epsilon = 0.0) {
  Scene s;
  s.name = "validation";
  s.box = box;
  s.n = static_cast<int>(n);
  s.material = material;
  s.cohesion.epsilon = epsilon;
  s.gravity = gravity;
  s.outputs.rdf = false;
  s.outputs.series = false;
  return s;
}
inline void use_fixed_dt(Scene& s, double dt) {
  s.dt.automatic = false;
  s.dt.value = dt;
}

inline Packing make_packing(const Vec3List& x, const std::vector<double>& r,
                            const Vec3List& v = {}, const Vec3List& w = {}) {
  Packing p;
  p.position = x;
  p.radius = r;
  p.velocity = v;
  p.spin = w;
  return p;
}

inline bool finite(const Vec3& a) { return std::isfinite(a.x()) && std::isfinite(a.y()) && std::isfinite(a.z()); }

// Checks the robustness criteria of the hard cases after a step: every position, velocity
// and spin finite, every centre inside the box with at most a 2 % overlap with any wall,
// and max_overlap_ratio() ≤ 0.02. Returns false (with a gtest failure) at the first breach.
inline bool state_is_sane(const Simulation& sim, const Box& box, double max_ratio, const std::string& where) {
  const auto& x = sim.positions();
  const auto& r = sim.radii();
  for (std::size_t i = 0; i < sim.size(); ++i) {
    const Vec3 v = sim.velocity(i), w = sim.spin(i);
    if (!finite(x[i]) || !finite(v) || !finite(w)) {
      ADD_FAILURE() << where << ": non-finite state of particle " << i << " at step " << sim.step_count();
      return false;
    }
    const double lo = r[i] * (1.0 - max_ratio);
    if (x[i].x() < lo || x[i].y() < lo || x[i].z() < lo || x[i].x() > box.lx - lo || x[i].y() > box.ly - lo ||
        x[i].z() > box.lz - lo) {
      ADD_FAILURE() << where << ": particle " << i << " at (" << x[i].transpose() << ") left the box or sank "
                    << "more than " << max_ratio << " R into a wall at step " << sim.step_count();
      return false;
    }
  }
  const double ratio = sim.max_overlap_ratio();
  if (!(ratio <= max_ratio)) {
    ADD_FAILURE() << where << ": max_overlap_ratio " << ratio << " > " << max_ratio << " at step " << sim.step_count();
    return false;
  }
  return true;
}

}  // namespace granpack::validation
