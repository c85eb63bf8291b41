#pragma once
// Observables of a packing (design.md §5.9–5.11). Only computed at sampling steps: free
// functions of the positions and radii, no state kept between calls. Pair searches use a
// cell grid, so every function here is O(N) for a packing of bounded density.
// Lists that belong together must have equal sizes, else std::invalid_argument.
#include <string>
#include <vector>
#include "granpack/packing.hpp"
#include "granpack/scene.hpp"
#include "granpack/vec.hpp"

namespace granpack {

struct RdfResult {
  std::vector<double> r;           // shell centres [m]
  std::vector<double> g_paper;     // eqs. 14–15: normalised so that Σ g = 1 over the shells
  std::vector<double> g_ideal;     // conventional g(r), → 1 for an ideal gas
};

// Exact volume of the ball |p − c| ≤ r intersected with the axis-aligned box [lo, hi]
// (closed form, no sampling; any relative placement, including a box inside the ball and
// a degenerate or inverted box, which has volume 0). Absolute error ~1e-15 of the ball volume.
double sphere_box_intersection_volume(const Vec3& c, double r, const Vec3& lo, const Vec3& hi);

// The inner measurement box of design.md §5.9: x ∈ [margin, lx − margin],
// y ∈ [margin, ly − margin], z ∈ [margin, top − margin], where `top` is the top of the
// packing, defined as the highest sphere top z_i + R_i once the highest spheres that
// together hold at most kTopOutlierVolume (0.5 %) of the sphere volume are left out (a
// sphere still bouncing above the bed must not lift the box), taken no higher than the
// lid lz (a sphere pressed into the lid does not lift the box past lz − margin). When any
// side would be empty (a packing lower than 2·margin, a box narrower than 2·margin, or no
// spheres) the result is an empty box: hi = lo, volume 0, and every observable measured in
// it is 0.
inline constexpr double kTopOutlierVolume = 0.005;

struct InnerBox {
  Vec3 lo{0.0, 0.0, 0.0}, hi{0.0, 0.0, 0.0};
  double volume() const;
  bool empty() const { return volume() <= 0.0; }
  bool contains(const Vec3& p) const;  // closed box: lo ≤ p ≤ hi componentwise
};
InnerBox inner_measurement_box(const Box& box, const Vec3List& x, const std::vector<double>& r,
                               double margin);
// What a reader of φ and z must know of the inner box they were measured in (`particles`: the
// sphere centres in it): empty, or holding no sphere centre, where both are 0 by convention.
std::vector<std::string> inner_box_warnings(const InnerBox& inner, std::size_t particles, double margin);
// That top of the packing (not yet capped at the lid); 0 for no spheres.
double packing_top(const Vec3List& x, const std::vector<double>& r);

// φ = Σ_i |ball_i ∩ b| / |b|, the exact volume of the sphere parts inside the box over its
// volume (overlaps between spheres are counted twice, as in any sum over particles).
// 0 for an empty box.
double packing_fraction(const Vec3List& x, const std::vector<double>& r, const InnerBox& b);

// Mean coordination number (design.md §5.10).
// - Spheres i and j touch when |x_i − x_j| ≤ (1 + tolerance)(R_i + R_j); tolerance τ > −1
//   (design default 0), else std::invalid_argument.
// - The counted particles are those whose centres lie in `inner` (closed box). Each one's
//   count z_i is the number of spheres it touches, wherever those spheres are (inside or
//   outside the inner box), so the count is not biased low near the inner box's faces.
// - Wall contacts are not part of z_i. A sphere touches a wall of `box` when its centre is
//   within (1 + tolerance)·R_i of it; such contacts of the counted particles are reported
//   separately as wall_contacts_per_particle (six walls, the lid included).
// - Rattlers are counted particles with z_i < 2 (sphere contacts only). `mean` averages
//   z_i over all counted particles, rattlers included; `mean_without_rattlers` over the
//   others only. Both are 0 when there is nothing to average.
struct Coordination {
  double mean = 0.0;
  double mean_without_rattlers = 0.0;
  int particles = 0;  // centres in the inner box
  int rattlers = 0;   // of those, z_i < 2
  double wall_contacts_per_particle = 0.0;
};
Coordination coordination_number(const Vec3List& x, const std::vector<double>& r, const Box& box,
                                 const InnerBox& inner, double tolerance);
// The same for several tolerances in one neighbour search (each result as its own call's).
std::vector<Coordination> coordination_numbers(const Vec3List& x, const std::vector<double>& r, const Box& box,
                                               const InnerBox& inner, const std::vector<double>& tolerances);

// Kinetic energy per particle [J]: Σ ½ m v² / N and Σ ½ I ω² / N with I = (2/5) m R²
// (solid spheres), over all N particles. An empty `w` means no spin (rotational = 0).
// Both are 0 for N = 0.
struct KineticEnergy {
  double translational = 0.0;
  double rotational = 0.0;
};
KineticEnergy kinetic_energy_per_particle(const Vec3List& v, const Vec3List& w,
                                          const std::vector<double>& mass,
                                          const std::vector<double>& radius);

// Radial distribution function of the centres (design.md §5.11).
// Reference particles are those whose centres lie in `reference` (closed box). For shell
// i = [i·δr, (i+1)·δr), i = 0 … shells−1, n_i is the number of (reference, other) pairs
// whose centre distance falls in the shell; every other particle counts, inside
// `reference` or not. r_i = (i + ½)·δr.
// - g_paper: eqs. 14–15 as printed, g_i = n_i / (4π r_i² δr) / Z with Z = Σ_i n_i/(4π r_i² δr),
//   so Σ_i g_i = 1 (all zero when there are no pairs).
// - g_ideal: n_i over the number an ideal gas of the same density would give, with an exact
//   edge correction: for every reference particle the expected count is ρ·|shell ∩ container|,
//   where |shell ∩ container| is the difference of two exact sphere∩box volumes and
//   ρ = (centres inside [container_lo, container_hi]) / container volume. g_ideal_i =
//   Σ_ref n / Σ_ref expected, → 1 for uniformly scattered points (up to a bias of order
//   1/N from a particle not being its own neighbour).
RdfResult radial_distribution(const Vec3List& x, const InnerBox& reference, const Vec3& container_lo,
                              const Vec3& container_hi, double shell_width, int shells);

}  // namespace granpack
