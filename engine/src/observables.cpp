#include "granpack/observables.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <stdexcept>
#include <string>

#include "granpack/neighbor_list.hpp"
#include "granpack/units.hpp"

namespace granpack {
namespace {

constexpr double kPi = std::numbers::pi;

// ---------------------------------------------------------------------------------------------
// Exact ball ∩ box volume.
//
// For the unit ball centred at the origin let T(a, b, c), a, b, c ≥ 0, be the volume of the part
// with x > a, y > b, z > c. A slice at height z is a disc of radius ρ = √(1 − z²) cut by the
// quadrant x > a, y > b; when the corner (a, b) is inside the disc its area is
//   Q = ab − ½a√(ρ² − a²) − ½b√(ρ² − b²) + ½ρ²(π/2 − asin(a/ρ) − asin(b/ρ)),
// and T = ∫_c^h Q dz with h = √(1 − a² − b²) (above h the corner is outside the disc, Q = 0).
// Every term integrates in closed form; the only non-elementary-looking one is
// ∫ (1 − z²) asin(a/√(1 − z²)) dz, done by parts: with k² = 1 − a², the remaining integrand is
// (a/3)[(z² − 2) + 2/(1 − z²)]/√(k² − z²), whose last piece integrates to
// (2/3)·atan(a z/√(k² − z²)) (substitute z = k sin θ).

// At the upper limit z = h the square roots below are exactly b and a; computing them as
// √(1 − a² − h²) would cancel to ~1e-8, so callers pass them in. The arcsines are written
// as atan2 of the same roots for the same reason.
struct SliceRoots {
  double sa;  // √(1 − a² − z²)
  double sb;  // √(1 − b² − z²)
};

// ∫ √(k² − z²) dz with k² = k2 and s = √(k² − z²).
double integral_sqrt(double k2, double z, double s) {
  return 0.5 * (z * s + k2 * std::atan2(z, s));
}

// ∫ (1 − z²) asin(a/√(1 − z²)) dz for a ≥ 0, with s = √(1 − a² − z²).
double integral_area_asin(double a, double z, double s) {
  if (a == 0.0) return 0.0;
  const double k2 = 1.0 - a * a;
  const double v = z - z * z * z / 3.0;
  const double u = std::atan2(a, s);   // asin(a/√(1 − z²)): a² + s² = 1 − z²
  const double as = std::atan2(z, s);  // asin(z/k): z² + s² = k²
  return v * u - (a / 6.0) * (k2 * as - z * s) + (2.0 * a / 3.0) * as -
         (2.0 / 3.0) * std::atan2(a * z, s);
}

// Antiderivative of Q(a, b, √(1 − z²)) in z.
double corner_slice_antiderivative(double a, double b, double z, const SliceRoots& q) {
  return a * b * z - 0.5 * a * integral_sqrt(1.0 - a * a, z, q.sa) -
         0.5 * b * integral_sqrt(1.0 - b * b, z, q.sb) + 0.25 * kPi * (z - z * z * z / 3.0) -
         0.5 * integral_area_asin(a, z, q.sa) - 0.5 * integral_area_asin(b, z, q.sb);
}

// T(a, b, c): unit ball ∩ {x > a, y > b, z > c}, a, b, c ≥ 0. T is symmetric in its
// arguments, so they are sorted: the slices are then taken across the largest threshold (the
// shortest z range), and with two zero thresholds T is a quarter of the cap above c,
// π(1 − c)²(2 + c)/12, which saves the general formula in the common one-face case.
double unit_ball_corner_volume(double a, double b, double c) {
  if (a > b) std::swap(a, b);
  if (b > c) std::swap(b, c);
  if (a > b) std::swap(a, b);
  const double h2 = 1.0 - a * a - b * b;
  if (h2 <= c * c) return 0.0;
  if (b == 0.0) return kPi * (1.0 - c) * (1.0 - c) * (2.0 + c) / 12.0;
  const double h = std::sqrt(h2);
  const SliceRoots top{b, a};
  const SliceRoots bottom{std::sqrt(std::max(0.0, 1.0 - a * a - c * c)),
                          std::sqrt(std::max(0.0, 1.0 - b * b - c * c))};
  return std::max(0.0, corner_slice_antiderivative(a, b, h, top) -
                           corner_slice_antiderivative(a, b, c, bottom));
}

// The indicator of [α, β] ⊂ [−1, 1] on one axis as Σ w·1[|x-part| > t] with t ∈ [0, 1):
// the ball is symmetric under x → −x, so a negative half interval is reflected onto x > 0.
struct AxisTerms {
  std::array<double, 3> weight{};
  std::array<double, 3> threshold{};
  int count = 0;
  void add(double w, double t) {
    if (t >= 1.0) return;  // the ball has nothing beyond |x| = 1
    weight[count] = w;
    threshold[count] = t;
    ++count;
  }
};

AxisTerms axis_terms(double alpha, double beta) {
  AxisTerms terms;
  if (alpha >= 0.0) {
    terms.add(1.0, alpha);
    terms.add(-1.0, beta);
  } else if (beta <= 0.0) {
    terms.add(1.0, -beta);
    terms.add(-1.0, -alpha);
  } else {
    terms.add(2.0, 0.0);
    terms.add(-1.0, -alpha);
    terms.add(-1.0, beta);
  }
  return terms;
}

// ---------------------------------------------------------------------------------------------
// A uniform cell grid over the bounding box of a set of points, for pair searches up to a
// cutoff in O(N). The points are stored sorted by cell (counting sort), so the points of a
// row of cells are contiguous in memory: with a million particles scattered in memory, the
// cache misses of an unsorted search cost more than the distance tests. Cells are at least
// `min_cell` wide, and there are never many more cells than points.
class PointGrid {
 public:
  PointGrid(const Vec3List& x, double min_cell) {
    if (x.empty()) return;
    lo_ = x[0];
    Vec3 hi = x[0];
    for (const Vec3& p : x) {
      lo_ = lo_.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    const Vec3 extent = hi - lo_;
    const double max_cells = 8.0 * static_cast<double>(x.size()) + 64.0;
    const double cell = std::max(min_cell, 1e-12 * std::max(1.0, extent.maxCoeff()));
    const auto count = cells_within_budget({extent[0], extent[1], extent[2]}, cell, max_cells);
    for (int d = 0; d < 3; ++d) n_[d] = count[d];
    for (int d = 0; d < 3; ++d)
      inv_size_[d] = extent[d] > 0.0 ? static_cast<double>(n_[d]) / extent[d] : 0.0;

    const std::int64_t cells = n_[0] * n_[1] * n_[2];
    start_.assign(static_cast<std::size_t>(cells) + 1, 0);
    std::vector<std::int64_t> cell_of_point(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) {
      cell_of_point[i] = flat(cell_index(x[i]));
      ++start_[static_cast<std::size_t>(cell_of_point[i]) + 1];
    }
    for (std::size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    id_.resize(x.size());
    position_.resize(x.size());
    std::vector<std::int64_t> fill(start_.begin(), start_.end() - 1);
    for (std::size_t i = 0; i < x.size(); ++i) {
      const auto q = static_cast<std::size_t>(fill[static_cast<std::size_t>(cell_of_point[i])]++);
      id_[q] = i;
      position_[q] = x[i];
    }
  }

  std::size_t size() const { return id_.size(); }
  // Slot q of the sorted order: the original index and the position.
  std::size_t id(std::size_t q) const { return id_[q]; }
  const Vec3& position(std::size_t q) const { return position_[q]; }
  // Per-point values (e.g. radii) rearranged into the sorted order.
  std::vector<double> sorted(const std::vector<double>& v) const {
    std::vector<double> out(id_.size());
    for (std::size_t q = 0; q < id_.size(); ++q) out[q] = v[id_[q]];
    return out;
  }

  // Calls f(q) for every slot q in the cells that overlap the cube of half-width `reach`
  // around p (a superset of the points within `reach` of p).
  template <class F>
  void for_each_near(const Vec3& p, double reach, F&& f) const {
    if (id_.empty()) return;
    const std::array<std::int64_t, 3> a = cell_index(p - Vec3::Constant(reach));
    const std::array<std::int64_t, 3> b = cell_index(p + Vec3::Constant(reach));
    for (std::int64_t k = a[2]; k <= b[2]; ++k)
      for (std::int64_t j = a[1]; j <= b[1]; ++j) {
        const std::int64_t row = (k * n_[1] + j) * n_[0];
        const auto first = static_cast<std::size_t>(start_[static_cast<std::size_t>(row + a[0])]);
        const auto last = static_cast<std::size_t>(start_[static_cast<std::size_t>(row + b[0]) + 1]);
        for (std::size_t q = first; q < last; ++q) f(q);
      }
  }

 private:
  std::array<std::int64_t, 3> cell_index(const Vec3& p) const {
    std::array<std::int64_t, 3> c{};
    for (int d = 0; d < 3; ++d) {
      const double s = std::floor((p[d] - lo_[d]) * inv_size_[d]);
      c[d] = static_cast<std::int64_t>(std::clamp(s, 0.0, static_cast<double>(n_[d] - 1)));
    }
    return c;
  }
  std::int64_t flat(const std::array<std::int64_t, 3>& c) const {
    return (c[2] * n_[1] + c[1]) * n_[0] + c[0];
  }

  Vec3 lo_ = Vec3::Zero();
  std::array<std::int64_t, 3> n_{1, 1, 1};
  Vec3 inv_size_ = Vec3::Zero();
  std::vector<std::int64_t> start_;
  std::vector<std::size_t> id_;
  Vec3List position_;
};

void require_same_size(std::size_t a, std::size_t b, const char* what) {
  if (a != b)
    throw std::invalid_argument(std::string(what) + ": sizes differ (" + std::to_string(a) +
                                " vs " + std::to_string(b) + ")");
}

bool in_closed_box(const Vec3& p, const Vec3& lo, const Vec3& hi) {
  return (p.array() >= lo.array()).all() && (p.array() <= hi.array()).all();
}

}  // namespace

double sphere_box_intersection_volume(const Vec3& c, double r, const Vec3& lo, const Vec3& hi) {
  if (!(r > 0.0)) return 0.0;
  // Box faces in ball units, clipped to the ball's bounding cube.
  std::array<double, 3> alpha{}, beta{};
  bool whole = true;
  for (int d = 0; d < 3; ++d) {
    alpha[d] = std::clamp((lo[d] - c[d]) / r, -1.0, 1.0);
    beta[d] = std::clamp((hi[d] - c[d]) / r, -1.0, 1.0);
    if (!(alpha[d] < beta[d])) return 0.0;
    whole = whole && alpha[d] == -1.0 && beta[d] == 1.0;
  }
  const double ball = 4.0 / 3.0 * kPi * r * r * r;
  if (whole) return ball;
  // A box whose farthest corner is in the ball lies inside it (both are convex); the
  // inclusion–exclusion below would return its volume only up to ~1e-16 of the ball's.
  double far2 = 0.0;
  for (int d = 0; d < 3; ++d) far2 += std::max(alpha[d] * alpha[d], beta[d] * beta[d]);
  if (far2 <= 1.0) return (hi - lo).prod();

  const AxisTerms tx = axis_terms(alpha[0], beta[0]);
  const AxisTerms ty = axis_terms(alpha[1], beta[1]);
  const AxisTerms tz = axis_terms(alpha[2], beta[2]);
  double unit = 0.0;
  for (int i = 0; i < tx.count; ++i)
    for (int j = 0; j < ty.count; ++j)
      for (int k = 0; k < tz.count; ++k)
        unit += tx.weight[i] * ty.weight[j] * tz.weight[k] *
                unit_ball_corner_volume(tx.threshold[i], ty.threshold[j], tz.threshold[k]);
  const double v = unit * r * r * r;
  // Rounding can leave ±1e-16 of the ball outside the physical range.
  return std::clamp(v, 0.0, ball);
}

double InnerBox::volume() const {
  const Vec3 side = (hi - lo).cwiseMax(0.0);
  return side.prod();
}

bool InnerBox::contains(const Vec3& p) const { return !empty() && in_closed_box(p, lo, hi); }

InnerBox inner_measurement_box(const Box& box, const Vec3List& x, const std::vector<double>& r,
                               double margin) {
  require_same_size(x.size(), r.size(), "inner_measurement_box");
  if (!(margin >= 0.0)) throw std::invalid_argument("inner_measurement_box: margin must be ≥ 0");
  InnerBox b;
  b.lo = Vec3::Constant(margin);
  if (x.empty()) {
    b.hi = b.lo;
    return b;
  }
  const double top = packing_top(x, r);
  b.hi = Vec3(box.lx - margin, box.ly - margin, std::min(top, box.lz) - margin);
  if (!((b.hi.array() > b.lo.array()).all())) b.hi = b.lo;
  return b;
}

std::vector<std::string> inner_box_warnings(const InnerBox& inner, std::size_t particles, double margin) {
  if (inner.empty())
    return {"the final inner box is empty (the packing is not higher than twice inner_box_margin, " +
            format_number(margin) + " m): phi and z are 0 by convention, not measurements"};
  if (particles == 0) return {"no sphere centre lies in the final inner box: z is 0 by convention"};
  return {};
}

double packing_top(const Vec3List& x, const std::vector<double>& r) {
  require_same_size(x.size(), r.size(), "packing_top");
  if (x.empty()) return 0.0;
  // The few highest spheres that together hold at most kTopOutlierVolume of the sphere
  // volume are ignored, so that one sphere still bouncing above a bed does not lift the box
  // (and dilute φ) by tens of µm.
  std::vector<std::pair<double, double>> tops(x.size());  // (top, volume ∝ r³)
  double total = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    tops[i] = {x[i].z() + r[i], r[i] * r[i] * r[i]};
    total += tops[i].second;
  }
  std::sort(tops.begin(), tops.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  double skipped = 0;
  std::size_t k = 0;
  while (k + 1 < tops.size() && skipped + tops[k].second <= kTopOutlierVolume * total) skipped += tops[k++].second;
  return tops[k].first;
}

double packing_fraction(const Vec3List& x, const std::vector<double>& r, const InnerBox& b) {
  require_same_size(x.size(), r.size(), "packing_fraction");
  const double volume = b.volume();
  if (!(volume > 0.0)) return 0.0;
  double inside = 0.0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const Vec3 reach = Vec3::Constant(r[i]);
    // Whole spheres, the common case in the bulk, skip the closed form.
    if (((x[i] - reach).array() >= b.lo.array()).all() && ((x[i] + reach).array() <= b.hi.array()).all())
      inside += 4.0 / 3.0 * kPi * r[i] * r[i] * r[i];
    else
      inside += sphere_box_intersection_volume(x[i], r[i], b.lo, b.hi);
  }
  return inside / volume;
}

std::vector<Coordination> coordination_numbers(const Vec3List& x, const std::vector<double>& r, const Box& box,
                                               const InnerBox& inner, const std::vector<double>& tolerances) {
  require_same_size(x.size(), r.size(), "coordination_number");
  for (double tolerance : tolerances)
    if (!(tolerance > -1.0)) throw std::invalid_argument("coordination_number: tolerance must be > -1");
  const std::size_t nt = tolerances.size();
  std::vector<Coordination> out(nt);
  if (x.empty() || inner.empty() || nt == 0) return out;
  std::vector<double> scale(nt);
  for (std::size_t k = 0; k < nt; ++k) scale[k] = 1.0 + tolerances[k];
  // One search serves every tolerance: the widest reach finds every pair any of them counts,
  // and each pair is tested against each reach as a search of its own would test it.
  const double widest = *std::max_element(scale.begin(), scale.end());
  const double r_max = *std::max_element(r.begin(), r.end());
  // Half-width cells: the search cube around a small sphere then spans fewer points.
  const PointGrid grid(x, widest * r_max);
  const std::vector<double> rs = grid.sorted(r);

  std::vector<std::int64_t> contacts(nt, 0), contacts_non_rattlers(nt, 0), wall_contacts(nt, 0);
  std::vector<int> zi(nt);
  for (std::size_t p = 0; p < grid.size(); ++p) {  // in cell order, for locality
    const Vec3& xi = grid.position(p);
    if (!inner.contains(xi)) continue;
    const double ri = rs[p];
    std::fill(zi.begin(), zi.end(), 0);
    grid.for_each_near(xi, widest * (ri + r_max), [&](std::size_t q) {
      if (q == p) return;
      const double d2 = (grid.position(q) - xi).squaredNorm();
      for (std::size_t k = 0; k < nt; ++k) {
        const double reach = scale[k] * (ri + rs[q]);
        if (d2 <= reach * reach) ++zi[k];
      }
    });
    const std::array<double, 6> wall_distance{xi.x(), box.lx - xi.x(), xi.y(),
                                              box.ly - xi.y(), xi.z(), box.lz - xi.z()};
    for (std::size_t k = 0; k < nt; ++k) {
      const double wall_reach = scale[k] * ri;
      for (double d : wall_distance)
        if (d <= wall_reach) ++wall_contacts[k];
      ++out[k].particles;
      contacts[k] += zi[k];
      if (zi[k] < 2)
        ++out[k].rattlers;
      else
        contacts_non_rattlers[k] += zi[k];
    }
  }
  for (std::size_t k = 0; k < nt; ++k) {
    Coordination& c = out[k];
    if (c.particles > 0) {
      c.mean = static_cast<double>(contacts[k]) / c.particles;
      c.wall_contacts_per_particle = static_cast<double>(wall_contacts[k]) / c.particles;
    }
    const int non_rattlers = c.particles - c.rattlers;
    if (non_rattlers > 0) c.mean_without_rattlers = static_cast<double>(contacts_non_rattlers[k]) / non_rattlers;
  }
  return out;
}

Coordination coordination_number(const Vec3List& x, const std::vector<double>& r, const Box& box,
                                 const InnerBox& inner, double tolerance) {
  return coordination_numbers(x, r, box, inner, {tolerance}).front();
}

KineticEnergy kinetic_energy_per_particle(const Vec3List& v, const Vec3List& w,
                                          const std::vector<double>& mass,
                                          const std::vector<double>& radius) {
  const std::size_t n = mass.size();
  if (!v.empty()) require_same_size(v.size(), n, "kinetic_energy_per_particle (velocity)");
  if (!w.empty()) {
    require_same_size(w.size(), n, "kinetic_energy_per_particle (spin)");
    require_same_size(radius.size(), n, "kinetic_energy_per_particle (radius)");
  }
  KineticEnergy out;
  if (n == 0) return out;
  double translational = 0.0, rotational = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!v.empty()) translational += 0.5 * mass[i] * v[i].squaredNorm();
    if (!w.empty()) rotational += 0.5 * (0.4 * mass[i] * radius[i] * radius[i]) * w[i].squaredNorm();
  }
  out.translational = translational / static_cast<double>(n);
  out.rotational = rotational / static_cast<double>(n);
  return out;
}

RdfResult radial_distribution(const Vec3List& x, const InnerBox& reference, const Vec3& container_lo,
                              const Vec3& container_hi, double shell_width, int shells) {
  if (!(shell_width > 0.0)) throw std::invalid_argument("radial_distribution: shell width must be > 0");
  if (shells <= 0) throw std::invalid_argument("radial_distribution: shells must be > 0");
  const auto ns = static_cast<std::size_t>(shells);
  RdfResult out;
  out.r.resize(ns);
  out.g_paper.assign(ns, 0.0);
  out.g_ideal.assign(ns, 0.0);
  for (std::size_t i = 0; i < ns; ++i) out.r[i] = (static_cast<double>(i) + 0.5) * shell_width;
  if (x.empty() || reference.empty()) return out;

  const double r_cut = shell_width * shells;
  // Cells a third of the cutoff wide: the cells searched around a point then span about
  // (7/3·r_cut)³ instead of (3·r_cut)³ with cutoff-wide cells.
  const PointGrid grid(x, r_cut / 3.0);
  std::vector<std::int64_t> count(ns, 0);
  std::vector<double> expected_volume(ns, 0.0);  // Σ_ref |shell ∩ container|
  std::vector<double> ball(ns + 1, 0.0);
  const bool container_ok = (container_hi.array() > container_lo.array()).all();

  for (std::size_t p = 0; p < grid.size(); ++p) {  // in cell order, for locality
    const Vec3& xi = grid.position(p);
    if (!reference.contains(xi)) continue;
    grid.for_each_near(xi, r_cut, [&](std::size_t q) {
      const double d2 = (grid.position(q) - xi).squaredNorm();
      if (q == p || d2 >= r_cut * r_cut) return;
      const auto shell = static_cast<std::size_t>(std::sqrt(d2) / shell_width);
      if (shell < ns) ++count[shell];
    });
    if (!container_ok) continue;
    // Shells inside the container need no closed form.
    const double room = std::min((xi - container_lo).minCoeff(), (container_hi - xi).minCoeff());
    for (std::size_t k = 1; k <= ns; ++k) {
      const double radius = shell_width * static_cast<double>(k);
      ball[k] = radius <= room ? 4.0 / 3.0 * kPi * radius * radius * radius
                               : sphere_box_intersection_volume(xi, radius, container_lo, container_hi);
      expected_volume[k - 1] += ball[k] - ball[k - 1];
    }
  }

  double z = 0.0;
  for (std::size_t k = 0; k < ns; ++k) {
    out.g_paper[k] = static_cast<double>(count[k]) / (4.0 * kPi * out.r[k] * out.r[k] * shell_width);
    z += out.g_paper[k];
  }
  if (z > 0.0)
    for (double& g : out.g_paper) g /= z;

  if (container_ok) {
    std::int64_t in_container = 0;
    for (const Vec3& p : x)
      if (in_closed_box(p, container_lo, container_hi)) ++in_container;
    const double density = static_cast<double>(in_container) / (container_hi - container_lo).prod();
    for (std::size_t k = 0; k < ns; ++k) {
      const double expected = density * expected_volume[k];
      if (expected > 0.0) out.g_ideal[k] = static_cast<double>(count[k]) / expected;
    }
  }
  return out;
}

}  // namespace granpack
