#pragma once
// The paper's pair laws (eqs. 2, 3, 5–8, 10) as small pure functions, split by role:
// normal (Hertz + viscoelastic damping), tangential (Mindlin–Deresiewicz with history),
// rolling resistance, and LJ cohesion. The same functions serve particle–particle and
// particle–wall contacts (a wall is a sphere of infinite radius and mass: R̄ = R, M̄ = m).
//
// Conventions (design.md §5): n̂ points from j to i, v_ij = v_i − v_j, δn = Ri + Rj − |ri − rj|.
// A positive normal force pushes i away from j.
#include <cmath>

#include "granpack/vec.hpp"

namespace granpack {

// Material constants of a contact, derived once per scene from Material.
struct ContactConstants {
  double E = 0;            // Y / (1 − ν²)   (eq. 7)
  double gamma_n = 0;      // normal damping time [s] (eq. 3)
  double mu = 0;           // friction coefficient (eq. 5's γt)
  double mu_r = 0;         // rolling friction coefficient (eq. 2's γr)
  double slip_ratio = 0;   // (2 − ν) / (2(1 − ν)): δmax = μ · slip_ratio · δn (eq. 8)
  // Constant-restitution damping (instead of eq. 3's γn): −2√(5/6)·β, β = ln e/√(ln²e + π²).
  bool constant_restitution = false;
  double restitution_factor = 0;
};

inline double restitution_damping_factor(double e) {
  const double l = std::log(e);
  return -2.0 * std::sqrt(5.0 / 6.0) * l / std::sqrt(l * l + 3.14159265358979323846 * 3.14159265358979323846);
}

inline ContactConstants make_contact_constants(double youngs_modulus, double poisson_ratio, double damping_time,
                                               double friction, double rolling_friction) {
  ContactConstants c;
  c.E = youngs_modulus / (1.0 - poisson_ratio * poisson_ratio);
  c.gamma_n = damping_time;
  c.mu = friction;
  c.mu_r = rolling_friction;
  c.slip_ratio = (2.0 - poisson_ratio) / (2.0 * (1.0 - poisson_ratio));
  return c;
}

inline double effective_radius(double ri, double rj) { return ri * rj / (ri + rj); }
inline double effective_mass(double mi, double mj) { return mi * mj / (mi + mj); }

// Eq. 3: |F_n| along n̂ for overlap delta > 0 and normal relative speed vn = v_ij·n̂
// (negative when approaching). Clipped at zero: a viscoelastic contact never pulls.
// δ^{3/2} is written δ·√δ: one sqrt serves the elastic and the damping term.
inline double hertz_normal_force(double E, double sqrt_rbar, double delta, double vn, double gamma_n) {
  const double f = E * sqrt_rbar * std::sqrt(delta) * ((2.0 / 3.0) * delta - gamma_n * vn);
  return f > 0.0 ? f : 0.0;
}

// Hertz with constant-restitution damping (the form LIGGGHTS' `model hertz` uses): the
// damping coefficient 2√(5/6)|β|√(S_n M̄) with S_n = E√(R̄δ) gives the same restitution at
// every speed. `factor` is restitution_damping_factor(e). Clipped at zero like eq. 3.
inline double hertz_restitution_normal_force(double E, double sqrt_rbar, double delta, double vn, double mbar,
                                             double factor) {
  const double sn = E * sqrt_rbar * std::sqrt(delta);
  const double f = sn * (2.0 / 3.0) * delta - factor * std::sqrt(sn * mbar) * vn;
  return f > 0.0 ? f : 0.0;
}

// Elastic energy stored in a Hertz contact: ∫ ⅔E√R̄ δ^{3/2} dδ = (4/15) E √R̄ δ^{5/2}.
inline double hertz_elastic_energy(double E, double sqrt_rbar, double delta) {
  return (4.0 / 15.0) * E * sqrt_rbar * delta * delta * std::sqrt(delta);
}

// Relative velocity of i's contact point against j's (eq. 6's integrand, full vector):
// v_ij + n̂ × (Ri ωi + Rj ωj). Its tangential part is what the history integrates.
inline Vec3 contact_point_velocity(const Vec3& vij, const Vec3& n, double ri, const Vec3& wi, double rj,
                                   const Vec3& wj) {
  return vij + n.cross(ri * wi + rj * wj);
}

// Keeps a tangential history vector in the current tangent plane: the component along the
// new normal is removed and the length kept, so the spring rotates with the contact
// instead of shrinking as the pair rolls. The factor that restores the length, from |δt|²
// before (len2) and after (proj2) the projection; 1 when nothing is left to rescale.
// Branch-free (selects only) so that SIMD lanes can evaluate it.
inline double tangent_plane_rescale(double len2, double proj2) {
  const bool rescale = proj2 > 0.0;
  const double factor = std::sqrt(len2 / (rescale ? proj2 : 1.0));  // evaluated always: no branch
  return rescale ? factor : 1.0;
}

inline void rotate_into_tangent_plane(Vec3& history, const Vec3& n) {
  const double len2 = history.squaredNorm();
  history -= history.dot(n) * n;
  history *= tangent_plane_rescale(len2, history.squaredNorm());
}

// Eqs. 5 and 8: Mindlin–Deresiewicz tangential force from the tangential displacement
// history δt (already advanced by this step's increment). F_t opposes δt with magnitude
// μ|F_n|[1 − (1 − |δt|/δmax)^{3/2}]; at |δt| ≥ δmax the contact slides at μ|F_n| and the
// history is truncated to δmax so that a reversal unloads from the slip limit.
// In coefficients, from s2 = |δt|²: F_t = force_per_history · δt (with δt before the
// truncation) and δt ← history_scale · δt. δmax = 0 (μ = 0) clears the history.
// Branch-free: SIMD lanes evaluate it; sliding is the stick formula with the bracket at 1.
struct MindlinCoefficients {
  double force_per_history;
  double history_scale;
};

inline MindlinCoefficients mindlin_coefficients(double s2, double fn, double delta_n, double mu, double slip_ratio) {
  const double dmax = mu * slip_ratio * delta_n;
  // Bitwise & and flat selects, not && and nested ?: — those leave branches the vectoriser
  // cannot convert.
  const bool has_limit = dmax > 0.0;
  const bool loaded = has_limit & (s2 > 0.0);
  const double s = std::sqrt(s2);
  // One division serves 1 − |δt|/δmax and 1/|δt| (the loop is bound by sqrt/div latency).
  const double inv = 1.0 / (loaded ? s * dmax : 1.0);
  const double x_raw = 1.0 - s2 * inv;
  const bool sliding = x_raw <= 0.0;
  const double x = sliding ? 0.0 : x_raw;
  const double force_per_history = -mu * fn * (1.0 - x * std::sqrt(x)) * dmax * inv;
  const double slide_scale = (loaded & sliding) ? dmax * dmax * inv : 1.0;
  MindlinCoefficients c;
  c.force_per_history = loaded ? force_per_history : 0.0;
  c.history_scale = has_limit ? slide_scale : 0.0;
  return c;
}

inline Vec3 mindlin_tangential_force(Vec3& history, double fn, double delta_n, double mu, double slip_ratio) {
  const MindlinCoefficients c = mindlin_coefficients(history.squaredNorm(), fn, delta_n, mu, slip_ratio);
  const Vec3 ft = c.force_per_history * history;
  history *= c.history_scale;
  return ft;
}

// Eq. 2's rolling term read as a resistance torque of magnitude μr R |F_n| per contact,
// along −ω̂ (design.md §5.4). Returned as a magnitude; the integrator applies it as a
// reduction of |ω| that never reverses the spin within a step.
inline double rolling_resistance_torque(double mu_r, double radius, double fn) { return mu_r * radius * fn; }

// Eq. 10 with σ = 2^{−1/6}(Ri+Rj): F(r) = 24ε/σ [2(σ/r)^13 − (σ/r)^7] along n̂, active for
// Ri+Rj < r < rc; zero at contact, attractive beyond. Powers by multiplication, not pow().
inline double lj_force(double epsilon, double sigma, double r) {
  const double s = sigma / r;
  const double s2 = s * s;
  const double s6 = s2 * s2 * s2;
  const double s7 = s6 * s;
  return 24.0 * epsilon / sigma * s7 * (2.0 * s6 - 1.0);
}

inline double lj_energy(double epsilon, double sigma, double r) {
  const double s = sigma / r;
  const double s2 = s * s;
  const double s6 = s2 * s2 * s2;
  return 4.0 * epsilon * s6 * (s6 - 1.0);
}

inline constexpr double lj_sigma_factor() { return 0.89089871814033930;  /* 2^{-1/6} */ }

// The LJ pair force with the scene's cutoff and shift: zero at or inside contact and at or
// beyond rc; with force_shifted, F(r) − F(rc) so the force is continuous at the cutoff.
inline double cohesion_force(double epsilon, double sum_r, double r, double rc, bool force_shifted) {
  if (r <= sum_r || r >= rc) return 0.0;
  const double sigma = lj_sigma_factor() * sum_r;
  double f = lj_force(epsilon, sigma, r);
  if (force_shifted) f -= lj_force(epsilon, sigma, rc);
  return f;
}

// The unshifted eq. 10 divided by r, from r² alone: F/r = 24ε s⁶(2s⁶ − 1)/r², s² = σ²/r².
// One division and no sqrt per pair: the long cohesion list (~40 pairs per sphere at
// rc = 3(Ri+Rj)) makes this the hottest function of cohesive scenes. The caller checks the
// range (Ri+Rj)² < r² < rc².
inline double lj_force_over_r(double epsilon, double sigma2, double r2) {
  const double inv_r2 = 1.0 / r2;
  const double s2 = sigma2 * inv_r2;
  const double s6 = s2 * s2 * s2;
  return 24.0 * epsilon * s6 * (2.0 * s6 - 1.0) * inv_r2;
}

// Potential whose −d/dr is cohesion_force, zero at rc. Inside contact it is held at its
// contact value, where the Hertz energy takes over (F_LJ = 0 there, so this is continuous).
inline double cohesion_energy(double epsilon, double sum_r, double r, double rc, bool force_shifted) {
  if (r >= rc) return 0.0;
  const double sigma = lj_sigma_factor() * sum_r;
  const double rr = r > sum_r ? r : sum_r;
  double u = lj_energy(epsilon, sigma, rr) - lj_energy(epsilon, sigma, rc);
  if (force_shifted) u += (rr - rc) * lj_force(epsilon, sigma, rc);
  return u;
}

}  // namespace granpack
