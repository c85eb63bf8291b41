// Observables: exact sphere∩box volume, inner box, φ, coordination, kinetic energy, RDF.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <numbers>
#include <random>
#include <vector>

#include "granpack/observables.hpp"

namespace granpack {
namespace {

constexpr double kPi = std::numbers::pi;

double ball_volume(double r) { return 4.0 / 3.0 * kPi * r * r * r; }

// Double-exponential (tanh-sinh) quadrature on [a, b]. It converges to ~1e-15 even with the
// square-root endpoint singularities that circle∩rectangle areas have at their kinks, as long as
// every kink is an endpoint of some panel.
double tanh_sinh(const std::function<double(double)>& f, double a, double b) {
  if (!(b > a)) return 0.0;
  const double h = 1.0 / 32.0;
  const double half = 0.5 * (b - a), mid = 0.5 * (a + b);
  double sum = 0.0;
  for (int k = -100; k <= 100; ++k) {
    const double t = k * h;
    const double s = 0.5 * kPi * std::sinh(t);
    const double u = std::tanh(s);
    const double w = 0.5 * kPi * std::cosh(t) / (std::cosh(s) * std::cosh(s));
    if (w < 1e-300) continue;
    const double x = mid + half * u;
    if (x <= a || x >= b) continue;
    sum += w * f(x);
  }
  return sum * h * half;
}

// Integrates f over [a, b] split at the given kinks.
double piecewise(const std::function<double(double)>& f, double a, double b, std::vector<double> kinks) {
  kinks.push_back(a);
  kinks.push_back(b);
  std::sort(kinks.begin(), kinks.end());
  double sum = 0.0;
  for (std::size_t i = 0; i + 1 < kinks.size(); ++i) {
    const double lo = std::max(a, kinks[i]), hi = std::min(b, kinks[i + 1]);
    if (hi > lo) sum += tanh_sinh(f, lo, hi);
  }
  return sum;
}

// Reference sphere∩box volume by nested quadrature, independent of the closed form:
// area of the slice disc ∩ rectangle by quadrature in x of the chord length, then in z.
double quadrature_volume(const Vec3& c, double r, const Vec3& lo, const Vec3& hi) {
  const Vec3 l = lo - c, u = hi - c;
  auto slice_area = [&](double z) {
    const double rho2 = r * r - z * z;
    if (rho2 <= 0.0) return 0.0;
    const double rho = std::sqrt(rho2);
    auto chord = [&](double x) {
      const double s = std::sqrt(std::max(0.0, rho2 - x * x));
      return std::max(0.0, std::min(u.y(), s) - std::max(l.y(), -s));
    };
    std::vector<double> kinks;
    for (double y : {l.y(), u.y()})
      if (std::abs(y) < rho) {
        kinks.push_back(std::sqrt(rho2 - y * y));
        kinks.push_back(-std::sqrt(rho2 - y * y));
      }
    return piecewise(chord, std::max(l.x(), -rho), std::min(u.x(), rho), kinks);
  };
  std::vector<double> kinks;
  for (double x : {l.x(), u.x()})
    for (double y : {0.0, l.y(), u.y()}) {
      const double d2 = r * r - x * x - (y == 0.0 ? 0.0 : y * y);
      if (d2 > 0.0) {
        kinks.push_back(std::sqrt(d2));
        kinks.push_back(-std::sqrt(d2));
      }
    }
  for (double y : {l.y(), u.y()})
    if (r * r - y * y > 0.0) {
      kinks.push_back(std::sqrt(r * r - y * y));
      kinks.push_back(-std::sqrt(r * r - y * y));
    }
  return piecewise(slice_area, std::max(l.z(), -r), std::min(u.z(), r), kinks);
}

struct MonteCarlo {
  double volume, standard_error;
};

// Uniform points in the box ∩ the sphere's bounding cube; fraction inside the ball.
MonteCarlo monte_carlo_volume(const Vec3& c, double r, const Vec3& lo, const Vec3& hi, std::int64_t n,
                              std::uint64_t seed) {
  const Vec3 a = lo.cwiseMax(c - Vec3::Constant(r)), b = hi.cwiseMin(c + Vec3::Constant(r));
  const double v = (b - a).prod();
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::int64_t hits = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    const Vec3 p(a.x() + (b.x() - a.x()) * unit(rng), a.y() + (b.y() - a.y()) * unit(rng),
                 a.z() + (b.z() - a.z()) * unit(rng));
    if ((p - c).squaredNorm() <= r * r) ++hits;
  }
  const double p = static_cast<double>(hits) / static_cast<double>(n);
  return {v * p, v * std::sqrt(p * (1.0 - p) / static_cast<double>(n))};
}

// ---------------------------------------------------------------------------------------------
// 1. Exact sphere ∩ box volume

TEST(SphereBoxVolume, SphereInsideBoxIsTheBallVolume) {
  const double r = 1.7;
  EXPECT_NEAR(sphere_box_intersection_volume({0.1, -0.2, 0.3}, r, {-5, -5, -5}, {5, 5, 5}),
              ball_volume(r), 1e-14 * ball_volume(r));
  // Touching the faces from inside still counts as inside.
  EXPECT_NEAR(sphere_box_intersection_volume({0, 0, 0}, 1.0, {-1, -1, -1}, {1, 1, 1}), ball_volume(1.0),
              1e-14);
}

TEST(SphereBoxVolume, DisjointAndDegenerateBoxesAreEmpty) {
  EXPECT_EQ(sphere_box_intersection_volume({0, 0, 0}, 1.0, {1.0, -1, -1}, {2, 1, 1}), 0.0);
  EXPECT_EQ(sphere_box_intersection_volume({0, 0, 0}, 1.0, {3, 3, 3}, {4, 4, 4}), 0.0);
  // Inside the bounding cube but outside the ball (beyond the corner at distance √3·0.8 > 1).
  EXPECT_NEAR(sphere_box_intersection_volume({0, 0, 0}, 1.0, {0.8, 0.8, 0.8}, {1, 1, 1}), 0.0, 1e-16);
  EXPECT_EQ(sphere_box_intersection_volume({0, 0, 0}, 1.0, {0.5, -1, -1}, {0.5, 1, 1}), 0.0);
  EXPECT_EQ(sphere_box_intersection_volume({0, 0, 0}, 1.0, {0.5, -1, -1}, {0.2, 1, 1}), 0.0);
  EXPECT_EQ(sphere_box_intersection_volume({0, 0, 0}, 0.0, {-1, -1, -1}, {1, 1, 1}), 0.0);
}

TEST(SphereBoxVolume, OneFaceGivesTheSphericalCap) {
  // Cap of height h: V = π h² (3r − h)/3 (exact).
  const double r = 2.0;
  for (double h : {0.01, 0.3, 1.0, 1.9, 2.0, 2.7, 3.99}) {
    const double cap = kPi * h * h * (3 * r - h) / 3.0;
    // The box z ≥ r − h above the centre keeps a cap of height h.
    const double v = sphere_box_intersection_volume({0, 0, 0}, r, {-10, -10, r - h}, {10, 10, 10});
    EXPECT_NEAR(v, cap, 1e-13 * ball_volume(r)) << "h = " << h;
    // The same cap cut by the other faces, the sphere shifted.
    const double vx = sphere_box_intersection_volume({5.0 + r - h, 1, 1}, r, {-10, -10, -10}, {5, 10, 10});
    EXPECT_NEAR(vx, cap, 1e-13 * ball_volume(r)) << "h = " << h;
  }
}

TEST(SphereBoxVolume, CentredOnCornerEdgeAndFace) {
  const double r = 0.37, v = ball_volume(r);
  const Vec3 lo(0, 0, 0), hi(5, 5, 5);
  EXPECT_NEAR(sphere_box_intersection_volume({0, 0, 0}, r, lo, hi), v / 8.0, 1e-15 * v);
  EXPECT_NEAR(sphere_box_intersection_volume({5, 0, 5}, r, lo, hi), v / 8.0, 1e-15 * v);
  EXPECT_NEAR(sphere_box_intersection_volume({0, 2.5, 0}, r, lo, hi), v / 4.0, 1e-15 * v);
  EXPECT_NEAR(sphere_box_intersection_volume({2.5, 5, 5}, r, lo, hi), v / 4.0, 1e-15 * v);
  EXPECT_NEAR(sphere_box_intersection_volume({2.5, 2.5, 0}, r, lo, hi), v / 2.0, 1e-15 * v);
}

TEST(SphereBoxVolume, BoxInsideSphereIsTheBoxVolume) {
  const Vec3 c(0.3, -0.1, 0.2);
  // Corners at most |(0.5,0.5,0.5)|+|offsets| from the centre, well inside r = 2.
  EXPECT_NEAR(sphere_box_intersection_volume(c, 2.0, {-0.2, -0.5, 0.1}, {0.4, 0.3, 0.6}), 0.6 * 0.8 * 0.5,
              1e-14);
  // A thin slab through the centre, inside the ball.
  EXPECT_NEAR(sphere_box_intersection_volume({0, 0, 0}, 1.0, {-0.5, -0.5, -1e-3}, {0.5, 0.5, 1e-3}), 2e-3,
              1e-15);
}

TEST(SphereBoxVolume, CutByTwoAndThreeFacesMatchesMonteCarlo) {
  struct Case {
    Vec3 c;
    double r;
    Vec3 lo, hi;
  };
  const std::vector<Case> cases = {
      {{0.3, 0.2, 0.0}, 1.0, {0, 0, -5}, {5, 5, 5}},          // two faces, centre inside
      {{-0.4, 0.5, 0.0}, 1.0, {0, 0, -5}, {5, 5, 5}},         // two faces, centre outside one
      {{0.2, 0.3, 0.4}, 1.0, {0, 0, 0}, {5, 5, 5}},           // three faces, centre inside
      {{-0.3, 0.25, -0.2}, 1.0, {0, 0, 0}, {5, 5, 5}},        // three faces, centre outside two
      {{0.0, 0.0, 0.0}, 1.0, {-0.3, -0.6, -0.5}, {0.7, 0.4, 0.6}},  // all six faces cut
  };
  const std::int64_t n = 10'000'000;
  std::uint64_t seed = 11;
  for (const Case& k : cases) {
    const double exact = sphere_box_intersection_volume(k.c, k.r, k.lo, k.hi);
    const MonteCarlo mc = monte_carlo_volume(k.c, k.r, k.lo, k.hi, n, seed++);
    EXPECT_NEAR(exact, mc.volume, 4.0 * mc.standard_error)
        << "centre " << k.c.transpose() << " exact " << exact << " MC " << mc.volume << " ± " << mc.standard_error;
  }
}

TEST(SphereBoxVolume, AgreesWithQuadratureToTwelveDigits) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.3, 1.3);
  int tested = 0;
  for (int trial = 0; trial < 12; ++trial) {
    const double r = 1.0;
    Vec3 lo(u(rng), u(rng), u(rng)), hi(u(rng), u(rng), u(rng));
    for (int d = 0; d < 3; ++d)
      if (lo[d] > hi[d]) std::swap(lo[d], hi[d]);
    const Vec3 c(0.0, 0.0, 0.0);
    const double exact = sphere_box_intersection_volume(c, r, lo, hi);
    const double reference = quadrature_volume(c, r, lo, hi);
    EXPECT_NEAR(exact, reference, 1e-12 * std::max(reference, 1e-3 * ball_volume(r)))
        << "box " << lo.transpose() << " / " << hi.transpose();
    ++tested;
  }
  EXPECT_EQ(tested, 12);
}

TEST(SphereBoxVolume, PiecesOfAPartitionSumToTheBall) {
  // Cut space around a ball by 3 random planes per axis: the 4×4×4 boxes partition it, so the
  // pieces must add up to 4/3 π r³ (exact identity).
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.95, 0.95);
  for (int trial = 0; trial < 20; ++trial) {
    const Vec3 c(0.1, -0.2, 0.05);
    const double r = 0.8;
    std::array<std::array<double, 5>, 3> cuts{};
    for (int d = 0; d < 3; ++d) {
      cuts[d] = {-10.0, c[d] + r * u(rng), c[d] + r * u(rng), c[d] + r * u(rng), 10.0};
      std::sort(cuts[d].begin(), cuts[d].end());
    }
    double sum = 0.0;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j)
        for (int k = 0; k < 4; ++k)
          sum += sphere_box_intersection_volume(c, r, {cuts[0][i], cuts[1][j], cuts[2][k]},
                                                {cuts[0][i + 1], cuts[1][j + 1], cuts[2][k + 1]});
    EXPECT_NEAR(sum, ball_volume(r), 1e-13 * ball_volume(r));
  }
}

TEST(SphereBoxVolume, ScalesAsRadiusCubed) {
  const double unit = sphere_box_intersection_volume({0.2, 0.1, -0.3}, 1.0, {0, 0, 0}, {0.5, 0.7, 2});
  const double s = 3.5e-6;
  const double scaled = sphere_box_intersection_volume({0.2 * s, 0.1 * s, -0.3 * s}, s, {0, 0, 0},
                                                       {0.5 * s, 0.7 * s, 2 * s});
  EXPECT_NEAR(scaled / (s * s * s), unit, 1e-13);
}

// ---------------------------------------------------------------------------------------------
// 2–3. Inner box and packing fraction

TEST(InnerBox, MarginsAndTopOfPacking) {
  const Box box{80e-6, 60e-6, 100e-6};
  const Vec3List x = {{10e-6, 10e-6, 4e-6}, {30e-6, 20e-6, 40e-6}, {50e-6, 50e-6, 20e-6}};
  const std::vector<double> r = {4e-6, 3e-6, 7e-6};  // tops 8, 43, 27 µm
  const InnerBox b = inner_measurement_box(box, x, r, 5e-6);
  EXPECT_DOUBLE_EQ(b.lo.x(), 5e-6);
  EXPECT_DOUBLE_EQ(b.lo.y(), 5e-6);
  EXPECT_DOUBLE_EQ(b.lo.z(), 5e-6);
  EXPECT_DOUBLE_EQ(b.hi.x(), 75e-6);
  EXPECT_DOUBLE_EQ(b.hi.y(), 55e-6);
  EXPECT_DOUBLE_EQ(b.hi.z(), 38e-6);  // 43 − 5 µm
  EXPECT_NEAR(b.volume(), 70e-6 * 50e-6 * 33e-6, 1e-12 * b.volume());
  EXPECT_FALSE(b.empty());
  // A sphere pressed into the lid does not lift the box above lz − margin.
  const Vec3List high = {{40e-6, 30e-6, 97e-6}};
  const std::vector<double> rh = {4e-6};
  EXPECT_DOUBLE_EQ(inner_measurement_box(box, high, rh, 5e-6).hi.z(), 95e-6);
}

TEST(InnerBox, OneSphereBouncingAboveTheBedDoesNotLiftTheTop) {
  // 400 spheres of 2 µm in a layer with tops at 20 µm, and one flying at 80 µm: the flyer
  // holds 0.25 % of the sphere volume (≤ 0.5 %), so the top stays at the bed's 20 µm.
  const Box box{80e-6, 80e-6, 100e-6};
  Vec3List x;
  std::vector<double> r;
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j) {
      x.emplace_back(2e-6 + 4e-6 * i, 2e-6 + 4e-6 * j, 18e-6);
      r.push_back(2e-6);
    }
  x.emplace_back(40e-6, 40e-6, 78e-6);
  r.push_back(2e-6);
  EXPECT_DOUBLE_EQ(inner_measurement_box(box, x, r, 5e-6).hi.z(), 15e-6);
  EXPECT_DOUBLE_EQ(packing_top(x, r), 20e-6);  // the top the RDF's container takes too
  // Three flyers hold 0.75 %: more than the outlier allowance, so the top follows them.
  for (int k = 0; k < 2; ++k) {
    x.emplace_back(20e-6 + 20e-6 * k, 60e-6, 78e-6);
    r.push_back(2e-6);
  }
  EXPECT_DOUBLE_EQ(inner_measurement_box(box, x, r, 5e-6).hi.z(), 75e-6);
  EXPECT_DOUBLE_EQ(packing_top(x, r), 80e-6);
  EXPECT_EQ(packing_top({}, {}), 0.0);
}

TEST(InnerBox, TooLowPackingGivesAnEmptyBoxAndZeroPhi) {
  const Box box{80e-6, 80e-6, 100e-6};
  const Vec3List x = {{40e-6, 40e-6, 4e-6}};
  const std::vector<double> r = {4e-6};  // top at 8 µm < 2 × 5 µm
  const InnerBox b = inner_measurement_box(box, x, r, 5e-6);
  EXPECT_TRUE(b.empty());
  EXPECT_EQ(b.volume(), 0.0);
  EXPECT_EQ(packing_fraction(x, r, b), 0.0);
  EXPECT_FALSE(b.contains(x[0]));
  EXPECT_TRUE(inner_measurement_box(box, {}, {}, 5e-6).empty());
}

TEST(PackingFraction, SphereStraddlingFacesCountsOnlyItsInsidePart) {
  InnerBox b;
  b.lo = {0, 0, 0};
  b.hi = {2, 3, 4};
  // Centred on a corner: 1/8 of it inside; on an edge: 1/4; fully inside: all of it.
  EXPECT_NEAR(packing_fraction({{0, 0, 0}}, {0.5}, b), ball_volume(0.5) / 8.0 / 24.0, 1e-15);
  EXPECT_NEAR(packing_fraction({{2, 1.5, 4}}, {0.5}, b), ball_volume(0.5) / 4.0 / 24.0, 1e-15);
  EXPECT_NEAR(packing_fraction({{1, 1.5, 2}, {2, 1.5, 4}}, {0.5, 0.5}, b),
              (ball_volume(0.5) + ball_volume(0.5) / 4.0) / 24.0, 1e-15);
}

TEST(PackingFraction, RandomPackingMatchesMonteCarlo) {
  // Non-overlapping polydisperse spheres by random sequential addition in a unit box, so the
  // volume inside the inner box is also the volume of the union (what the sampling sees).
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Vec3List x;
  std::vector<double> r;
  while (x.size() < 250) {
    const double ri = 0.03 + 0.07 * unit(rng);
    const Vec3 p(ri + (1 - 2 * ri) * unit(rng), ri + (1 - 2 * ri) * unit(rng), ri + (1 - 2 * ri) * unit(rng));
    bool free = true;
    for (std::size_t j = 0; j < x.size() && free; ++j) free = (x[j] - p).norm() > ri + r[j];
    if (!free) continue;
    x.push_back(p);
    r.push_back(ri);
  }
  const InnerBox b = inner_measurement_box(Box{1, 1, 1}, x, r, 0.1);
  const double phi = packing_fraction(x, r, b);

  const std::int64_t n = 1'000'000;
  std::int64_t hits = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    const Vec3 p(b.lo.x() + (b.hi.x() - b.lo.x()) * unit(rng), b.lo.y() + (b.hi.y() - b.lo.y()) * unit(rng),
                 b.lo.z() + (b.hi.z() - b.lo.z()) * unit(rng));
    for (std::size_t j = 0; j < x.size(); ++j)
      if ((x[j] - p).squaredNorm() <= r[j] * r[j]) {
        ++hits;
        break;
      }
  }
  const double p = static_cast<double>(hits) / n;
  const double se = std::sqrt(p * (1 - p) / n);
  EXPECT_GT(phi, 0.1);
  EXPECT_NEAR(phi, p, 4.0 * se) << "exact " << phi << " MC " << p << " ± " << se;
}

// ---------------------------------------------------------------------------------------------
// 4. Coordination number

// Face-centred cubic sites, nearest-neighbour distance d, cells³ conventional cells.
Vec3List fcc(int cells, double d) {
  const double a = d * std::sqrt(2.0);
  const std::array<Vec3, 4> basis = {Vec3(0, 0, 0), Vec3(0.5, 0.5, 0), Vec3(0.5, 0, 0.5), Vec3(0, 0.5, 0.5)};
  Vec3List x;
  for (int i = 0; i < cells; ++i)
    for (int j = 0; j < cells; ++j)
      for (int k = 0; k < cells; ++k)
        for (const Vec3& b : basis) x.push_back(a * (Vec3(i, j, k) + b));
  return x;
}

// Simple cubic sites at (i + ½)·spacing, n per side: they fill the box [0, n·spacing]³.
Vec3List simple_cubic(int n, double spacing) {
  Vec3List x;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k) x.push_back(spacing * Vec3(i + 0.5, j + 0.5, k + 0.5));
  return x;
}

TEST(Coordination, FccTouchingSpheresHaveTwelveInTheBulk) {
  const double d = 1.0, a = d * std::sqrt(2.0);
  const Vec3List x = fcc(6, d);
  const std::vector<double> r(x.size(), 0.5 * d);
  // Sites with coordinates in [a/2, 5a] have all 12 neighbours in the 6³-cell lattice.
  InnerBox inner;
  inner.lo = Vec3::Constant(0.4 * a);
  inner.hi = Vec3::Constant(5.1 * a);
  const Box box{100, 100, 100};  // far walls: no wall contacts
  const Coordination z = coordination_number(x, r, box, inner, 1e-9);
  EXPECT_GT(z.particles, 300);
  EXPECT_DOUBLE_EQ(z.mean, 12.0);
  EXPECT_DOUBLE_EQ(z.mean_without_rattlers, 12.0);
  EXPECT_EQ(z.rattlers, 0);
  EXPECT_EQ(z.wall_contacts_per_particle, 0.0);
}

TEST(Coordination, SimpleCubicHasSixAndWallContactsAreSeparate) {
  const int n = 5;
  const Vec3List x = simple_cubic(n, 1.0);  // distances and wall gaps exact in binary
  const std::vector<double> r(x.size(), 0.5);
  const Box box{double(n), double(n), double(n)};
  // Only the interior (n−2)³ particles: six contacts each, no walls.
  InnerBox bulk;
  bulk.lo = Vec3::Constant(1.2);
  bulk.hi = Vec3::Constant(n - 1.2);
  const Coordination zb = coordination_number(x, r, box, bulk, 0.0);
  EXPECT_EQ(zb.particles, (n - 2) * (n - 2) * (n - 2));
  EXPECT_DOUBLE_EQ(zb.mean, 6.0);
  EXPECT_EQ(zb.wall_contacts_per_particle, 0.0);
  // All particles: mean = 2·(bonds)/N = 2·3n²(n−1)/n³ = 6(n−1)/n; wall contacts 6n²/n³.
  InnerBox all;
  all.lo = Vec3::Zero();
  all.hi = Vec3::Constant(n);
  const Coordination za = coordination_number(x, r, box, all, 0.0);
  EXPECT_EQ(za.particles, n * n * n);
  EXPECT_NEAR(za.mean, 6.0 * (n - 1) / n, 1e-15);
  EXPECT_NEAR(za.wall_contacts_per_particle, 6.0 / n, 1e-15);
  EXPECT_EQ(za.rattlers, 0);  // corners still have 3 sphere contacts
}

TEST(Coordination, CountsNeighboursOutsideTheInnerBox) {
  // A bulk particle on the inner box face keeps all six contacts, even those outside.
  const Vec3List x = simple_cubic(5, 1.0);
  const std::vector<double> r(x.size(), 0.5);
  InnerBox slab;
  slab.lo = {1.2, 1.2, 2.4};
  slab.hi = {3.8, 3.8, 2.6};  // only the 3×3 layer z = 2.5
  const Coordination z = coordination_number(x, r, Box{5, 5, 5}, slab, 0.0);
  EXPECT_EQ(z.particles, 9);
  EXPECT_DOUBLE_EQ(z.mean, 6.0);
}

TEST(Coordination, SeparatedSpheresHaveNoContactsAndAreRattlers) {
  const Vec3List x = simple_cubic(4, 1.0);
  const std::vector<double> r(x.size(), 0.45);
  InnerBox all;
  all.lo = Vec3::Zero();
  all.hi = Vec3::Constant(4);
  const Coordination z = coordination_number(x, r, Box{10, 10, 10}, all, 0.0);
  EXPECT_EQ(z.particles, 64);
  EXPECT_EQ(z.mean, 0.0);
  EXPECT_EQ(z.rattlers, 64);
  EXPECT_EQ(z.mean_without_rattlers, 0.0);
}

TEST(Coordination, RattlersAreExcludedFromTheSecondMean) {
  // A chain of three touching spheres: the ends have one contact (rattlers), the middle two.
  const Vec3List x = {{1, 1, 1}, {2, 1, 1}, {3, 1, 1}, {7, 7, 7}};
  const std::vector<double> r = {0.5, 0.5, 0.5, 0.5};
  InnerBox all;
  all.lo = Vec3::Zero();
  all.hi = Vec3::Constant(10);
  const Coordination z = coordination_number(x, r, Box{10, 10, 10}, all, 0.0);
  EXPECT_EQ(z.particles, 4);
  EXPECT_EQ(z.rattlers, 3);  // two chain ends and the lone sphere
  EXPECT_DOUBLE_EQ(z.mean, 4.0 / 4.0);
  EXPECT_DOUBLE_EQ(z.mean_without_rattlers, 2.0);
}

TEST(Coordination, SeveralTolerancesInOneSearchGiveEachCallsResult) {
  // A random polydisperse cloud (overlaps, wall contacts and rattlers all occur), tolerances
  // unsorted and one negative: every field of each result as its own call's, exactly.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Vec3List x;
  std::vector<double> r;
  for (int k = 0; k < 3000; ++k) {
    r.push_back(0.3 + 1.2 * unit(rng));
    x.emplace_back(20 * unit(rng), 20 * unit(rng), 12 * unit(rng));
  }
  InnerBox inner;
  inner.lo = Vec3(2, 2, 0);
  inner.hi = Vec3(18, 18, 9);
  const Box box{20, 20, 12};
  const std::vector<double> tolerances = {0.05, 0.0, -0.1, 0.3, 1e-3};
  const std::vector<Coordination> all = coordination_numbers(x, r, box, inner, tolerances);
  ASSERT_EQ(all.size(), tolerances.size());
  for (std::size_t k = 0; k < tolerances.size(); ++k) {
    const Coordination one = coordination_number(x, r, box, inner, tolerances[k]);
    EXPECT_GT(one.particles, 1000);
    EXPECT_EQ(all[k].particles, one.particles) << tolerances[k];
    EXPECT_EQ(all[k].rattlers, one.rattlers) << tolerances[k];
    EXPECT_EQ(all[k].mean, one.mean) << tolerances[k];
    EXPECT_EQ(all[k].mean_without_rattlers, one.mean_without_rattlers) << tolerances[k];
    EXPECT_EQ(all[k].wall_contacts_per_particle, one.wall_contacts_per_particle) << tolerances[k];
  }
  // The counts grow with the tolerance (so the tolerances were told apart).
  EXPECT_LT(all[2].mean, all[1].mean);
  EXPECT_LT(all[1].mean, all[0].mean);
  EXPECT_LT(all[0].mean, all[3].mean);
}

TEST(Coordination, ToleranceWidensTheContactCriterion) {
  // Spacing 1, radii 0.5/1.05: gaps close at τ = 0.05; second neighbours (√2) need
  // τ ≥ 1.05√2 − 1 = 0.485, third (√3) 0.819.
  const Vec3List x = simple_cubic(7, 1.0);
  const std::vector<double> r(x.size(), 0.5 / 1.05);
  InnerBox centre;
  centre.lo = Vec3::Constant(3.4);
  centre.hi = Vec3::Constant(3.6);
  const Box box{7, 7, 7};
  EXPECT_EQ(coordination_number(x, r, box, centre, 0.0).mean, 0.0);
  EXPECT_EQ(coordination_number(x, r, box, centre, 0.049).mean, 0.0);
  EXPECT_EQ(coordination_number(x, r, box, centre, 0.051).mean, 6.0);
  EXPECT_EQ(coordination_number(x, r, box, centre, 0.5).mean, 18.0);
  EXPECT_EQ(coordination_number(x, r, box, centre, 0.9).mean, 26.0);
}

// ---------------------------------------------------------------------------------------------
// 5. Kinetic energy

TEST(KineticEnergy, HandValues) {
  const Vec3List v = {{1, 0, 0}, {0, 2, 2}};
  const Vec3List w = {{0, 0, 10}, {3, 0, 4}};
  const std::vector<double> m = {2.0, 0.5};
  const std::vector<double> R = {0.1, 0.2};
  const KineticEnergy e = kinetic_energy_per_particle(v, w, m, R);
  // ½·2·1 = 1 and ½·0.5·8 = 2 → 3/2.
  EXPECT_NEAR(e.translational, 1.5, 1e-15);
  // I = 0.4·2·0.01 = 0.008 → ½·0.008·100 = 0.4; I = 0.4·0.5·0.04 = 0.008 → ½·0.008·25 = 0.1 → 0.25.
  EXPECT_NEAR(e.rotational, 0.25, 1e-15);
  EXPECT_EQ(kinetic_energy_per_particle(v, {}, m, R).rotational, 0.0);
  EXPECT_NEAR(kinetic_energy_per_particle(v, {}, m, {}).translational, 1.5, 1e-15);
  const KineticEnergy none = kinetic_energy_per_particle({}, {}, {}, {});
  EXPECT_EQ(none.translational, 0.0);
  EXPECT_EQ(none.rotational, 0.0);
  EXPECT_THROW(kinetic_energy_per_particle({{1, 0, 0}}, {}, m, R), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// 6. Radial distribution function

Vec3List uniform_gas(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Vec3List x(static_cast<std::size_t>(n));
  for (Vec3& p : x) p = Vec3(unit(rng), unit(rng), unit(rng));
  return x;
}

// Ideal-gas expected pair count Σ_ref ρ|shell ∩ container| per shell, for the tolerances.
std::vector<double> expected_counts(const Vec3List& x, const InnerBox& ref, double dr, int shells) {
  std::vector<double> e(static_cast<std::size_t>(shells), 0.0);
  const double rho = static_cast<double>(x.size());  // unit container
  for (const Vec3& p : x) {
    if (!ref.contains(p)) continue;
    for (int k = 0; k < shells; ++k)
      e[static_cast<std::size_t>(k)] +=
          rho * (sphere_box_intersection_volume(p, (k + 1) * dr, Vec3::Zero(), Vec3::Ones()) -
                 sphere_box_intersection_volume(p, k * dr, Vec3::Zero(), Vec3::Ones()));
  }
  return e;
}

void expect_flat_ideal_gas(const Vec3List& x, const InnerBox& ref, double dr, int shells) {
  const RdfResult g = radial_distribution(x, ref, Vec3::Zero(), Vec3::Ones(), dr, shells);
  const std::vector<double> e = expected_counts(x, ref, dr, shells);
  ASSERT_EQ(g.g_ideal.size(), static_cast<std::size_t>(shells));
  double total_n = 0.0, total_e = 0.0;
  for (int k = 0; k < shells; ++k) {
    const auto i = static_cast<std::size_t>(k);
    // Counts are Poisson-like; a pair with both ends in `ref` is counted twice, so the variance
    // is at most 2E. Five standard deviations per shell.
    const double sigma = std::sqrt(2.0 / e[i]);
    EXPECT_NEAR(g.g_ideal[i], 1.0, 5.0 * sigma) << "shell " << k << " r = " << g.r[i];
    total_n += g.g_ideal[i] * e[i];
    total_e += e[i];
  }
  // All shells together: g within 5σ of 1 (σ ≈ 1e-3 here).
  EXPECT_NEAR(total_n / total_e, 1.0, 5.0 * std::sqrt(2.0 / total_e));
}

TEST(Rdf, UniformGasIsFlatInTheBulk) {
  const Vec3List x = uniform_gas(20000, 99);
  InnerBox ref;
  ref.lo = Vec3::Constant(0.15);
  ref.hi = Vec3::Constant(0.85);
  expect_flat_ideal_gas(x, ref, 0.01, 15);
}

TEST(Rdf, EdgeCorrectionKeepsTheGasFlatUpToTheWalls) {
  // Every particle is a reference, and shells reach 15 % of the box: without the exact
  // shell ∩ container volume g would drop to ≈ 0.8 at the last shell.
  const Vec3List x = uniform_gas(20000, 5);
  InnerBox ref;
  ref.lo = Vec3::Zero();
  ref.hi = Vec3::Ones();
  expect_flat_ideal_gas(x, ref, 0.01, 15);
}

TEST(Rdf, PaperNormalisationSumsToOne) {
  const Vec3List x = uniform_gas(5000, 1);
  InnerBox ref;
  ref.lo = Vec3::Constant(0.2);
  ref.hi = Vec3::Constant(0.8);
  const RdfResult g = radial_distribution(x, ref, Vec3::Zero(), Vec3::Ones(), 0.005, 40);
  double sum = 0.0;
  for (double v : g.g_paper) sum += v;
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_NEAR(g.r[0], 0.0025, 1e-18);
  EXPECT_NEAR(g.r[39], 0.1975, 1e-15);
}

TEST(Rdf, FccLatticeHasPeaksOnlyAtItsNeighbourShells) {
  const double d = 1.0, a = d * std::sqrt(2.0);
  const int cells = 8;
  const Vec3List x = fcc(cells, d);
  // References at least 2.2 d from the lattice edge see every neighbour up to r = 2.1 d.
  InnerBox ref;
  ref.lo = Vec3::Constant(2.2);
  ref.hi = Vec3::Constant((cells - 0.5) * a - 2.2);
  const Vec3 container_hi = Vec3::Constant(cells * a);  // periodic cell count: ρ = 4/a³ exactly
  const double dr = 0.03;  // puts d, √2 d, √3 d, 2d mid-shell (shells 33, 47, 57, 66)
  const int shells = 70;
  const RdfResult g = radial_distribution(x, ref, Vec3::Zero(), container_hi, dr, shells);

  const std::array<int, 4> peak = {33, 47, 57, 66};
  const std::array<double, 4> neighbours = {12, 6, 24, 12};  // FCC shell populations
  for (int k = 0; k < shells; ++k) {
    const bool is_peak = std::find(peak.begin(), peak.end(), k) != peak.end();
    if (!is_peak) {
      EXPECT_EQ(g.g_paper[static_cast<std::size_t>(k)], 0.0) << "shell " << k;
    }
  }
  // n_i ∝ g_paper·r_i²: the ratio of the shell populations.
  auto n = [&](int k) { return g.g_paper[static_cast<std::size_t>(k)] * g.r[static_cast<std::size_t>(k)] * g.r[static_cast<std::size_t>(k)]; };
  for (int p = 1; p < 4; ++p) EXPECT_NEAR(n(peak[p]) / n(peak[0]), neighbours[p] / neighbours[0], 1e-12);
  // Conventional g at the first peak: 12 neighbours over ρ·(shell volume), ρ = 4/a³.
  const double shell = 4.0 / 3.0 * kPi * (std::pow(34 * dr, 3) - std::pow(33 * dr, 3));
  EXPECT_NEAR(g.g_ideal[33], 12.0 / (4.0 / (a * a * a) * shell), 1e-9);
  EXPECT_EQ(g.g_ideal[40], 0.0);
}

TEST(Rdf, EmptyReferenceGivesZeros) {
  const Vec3List x = uniform_gas(100, 3);
  const RdfResult g = radial_distribution(x, InnerBox{}, Vec3::Zero(), Vec3::Ones(), 0.01, 10);
  ASSERT_EQ(g.r.size(), 10u);
  for (std::size_t k = 0; k < 10; ++k) {
    EXPECT_EQ(g.g_paper[k], 0.0);
    EXPECT_EQ(g.g_ideal[k], 0.0);
  }
}

}  // namespace
}  // namespace granpack
