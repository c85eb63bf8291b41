// Unit tests of the pair laws as pure functions (paper eqs. 3, 5–8, 10; design.md §5).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "granpack/contact_law.hpp"

using namespace granpack;

namespace {
const ContactConstants kPaper = make_contact_constants(1e8, 0.3, 0.05e-6, 0.3, 0.002);
}

TEST(HertzNormal, ElasticPartIsTwoThirdsESqrtRDeltaToThreeHalves) {
  const double rbar = 1e-6, delta = 1e-8;
  const double expected = 2.0 / 3.0 * kPaper.E * std::sqrt(rbar) * std::pow(delta, 1.5);
  EXPECT_NEAR(hertz_normal_force(kPaper.E, std::sqrt(rbar), delta, 0.0, kPaper.gamma_n), expected, 1e-14 * expected);
  EXPECT_DOUBLE_EQ(kPaper.E, 1e8 / (1 - 0.09));
}

TEST(HertzNormal, DampingOpposesApproachAndIsClippedAtZero) {
  const double sr = std::sqrt(1e-6), delta = 1e-8;
  const double elastic = hertz_normal_force(kPaper.E, sr, delta, 0.0, kPaper.gamma_n);
  const double approaching = hertz_normal_force(kPaper.E, sr, delta, -0.01, kPaper.gamma_n);
  EXPECT_NEAR(approaching - elastic, kPaper.gamma_n * kPaper.E * sr * std::sqrt(delta) * 0.01, 1e-12 * elastic);
  // Fast separation would make the force attractive: it is clipped to zero instead.
  EXPECT_EQ(hertz_normal_force(kPaper.E, sr, delta, 10.0, kPaper.gamma_n), 0.0);
}

TEST(HertzNormal, ElasticEnergyIsThePrimitiveOfTheForce) {
  const double sr = std::sqrt(2e-6), d = 3e-8, h = 1e-12;
  const double dU = (hertz_elastic_energy(kPaper.E, sr, d + h) - hertz_elastic_energy(kPaper.E, sr, d - h)) / (2 * h);
  const double f = hertz_normal_force(kPaper.E, sr, d, 0.0, 0.0);
  EXPECT_NEAR(dU, f, 1e-6 * f);
}

TEST(Mindlin, BelowSlidingFollowsEquationFive) {
  const double fn = 1e-6, delta_n = 1e-8, mu = 0.3;
  const double slip = kPaper.slip_ratio;
  const double dmax = mu * slip * delta_n;
  EXPECT_NEAR(slip, (2 - 0.3) / (2 * (1 - 0.3)), 1e-15);
  for (double frac : {0.01, 0.2, 0.5, 0.9, 0.999}) {
    Vec3 history(frac * dmax, 0, 0);
    const Vec3 ft = mindlin_tangential_force(history, fn, delta_n, mu, slip);
    const double expected = mu * fn * (1 - std::pow(1 - frac, 1.5));
    EXPECT_NEAR(ft.x(), -expected, 1e-12 * mu * fn) << "fraction " << frac;
    EXPECT_EQ(ft.y(), 0.0);
    EXPECT_NEAR(history.x(), frac * dmax, 1e-20);  // no truncation below the slip limit
  }
}

TEST(Mindlin, SlidesAtCoulombLimitAndTruncatesHistory) {
  const double fn = 2e-6, delta_n = 1e-8, mu = 0.3;
  const double dmax = mu * kPaper.slip_ratio * delta_n;
  Vec3 history(0, 3 * dmax, 4 * dmax);  // |δt| = 5 δmax
  const Vec3 ft = mindlin_tangential_force(history, fn, delta_n, mu, kPaper.slip_ratio);
  EXPECT_NEAR(ft.norm(), mu * fn, 1e-15);
  EXPECT_NEAR(history.norm(), dmax, 1e-12 * dmax);
  EXPECT_LT(ft.dot(history), 0.0);  // opposes the displacement
  EXPECT_NEAR(ft.normalized().dot(-history.normalized()), 1.0, 1e-12);
}

TEST(Mindlin, SmallDisplacementStiffnessIsThreeHalvesFnOverDmax) {
  // d/ds of μFn[1 − (1 − s/δmax)^{3/2}] at s = 0 is (3/2) μ Fn / δmax.
  const double fn = 1e-6, delta_n = 1e-8, mu = 0.3;
  const double dmax = mu * kPaper.slip_ratio * delta_n;
  Vec3 history(1e-6 * dmax, 0, 0);
  const Vec3 ft = mindlin_tangential_force(history, fn, delta_n, mu, kPaper.slip_ratio);
  EXPECT_NEAR(-ft.x() / history.x(), 1.5 * mu * fn / dmax, 1e-5 * 1.5 * mu * fn / dmax);
}

TEST(Mindlin, HistoriesFarBelowAnyPhysicalLengthStayFiniteAndBelowTheStickStiffness) {
  // |δt| of 1e-100 m and less against δmax ~ 4e-9 m (|δt|² underflowing to a subnormal and
  // to zero): the force stays finite, at most the stick law's initial stiffness
  // (3/2) μ Fn / δmax times |δt|, against δt, and the history is kept.
  const double fn = 1e-6, delta_n = 1e-8, mu = 0.3;
  const double dmax = mu * kPaper.slip_ratio * delta_n;
  for (double len : {1e-100, 1e-160, 1e-310}) {
    Vec3 history(len, 0, 0);
    const Vec3 ft = mindlin_tangential_force(history, fn, delta_n, mu, kPaper.slip_ratio);
    EXPECT_TRUE(ft.allFinite()) << len;
    EXPECT_LE(ft.norm(), 1.5 * mu * fn / dmax * len * (1 + 1e-12)) << len;
    EXPECT_LE(ft.x(), 0.0) << len;
    EXPECT_EQ(history, Vec3(len, 0, 0)) << len;
  }
}

TEST(Mindlin, NoFrictionMeansNoForceAndNoHistory) {
  Vec3 history(1e-9, 0, 0);
  const Vec3 ft = mindlin_tangential_force(history, 1e-6, 1e-8, 0.0, kPaper.slip_ratio);
  EXPECT_EQ(ft.norm(), 0.0);
  EXPECT_EQ(history.norm(), 0.0);
}

TEST(TangentPlane, RotationKeepsLengthAndRemovesNormalPart) {
  Vec3 h(1.0, 2.0, 0.5);
  const double len = h.norm();
  const Vec3 n = Vec3(0.2, 0.1, 1.0).normalized();
  rotate_into_tangent_plane(h, n);
  EXPECT_NEAR(h.dot(n), 0.0, 1e-14);
  EXPECT_NEAR(h.norm(), len, 1e-14);
}

TEST(ContactPointVelocity, RollingWithoutSlipOnAFloorIsZero) {
  // Sphere i of radius R above a fixed wall (n̂ = +z from wall to sphere), moving +x at v and
  // spinning about +y at ω = v/R: its bottom point is at rest.
  const double R = 2e-6, v = 0.01;
  const Vec3 vc = contact_point_velocity(Vec3(v, 0, 0), Vec3(0, 0, 1), R, Vec3(0, v / R, 0), 0.0, Vec3::Zero());
  EXPECT_NEAR(vc.norm(), 0.0, 1e-17);
  // Spinning the other way doubles the slip speed.
  const Vec3 slip = contact_point_velocity(Vec3(v, 0, 0), Vec3(0, 0, 1), R, Vec3(0, -v / R, 0), 0.0, Vec3::Zero());
  EXPECT_NEAR(slip.x(), 2 * v, 1e-15);
}

TEST(Rolling, ResistanceTorqueIsMuRRadiusNormalForce) {
  EXPECT_DOUBLE_EQ(rolling_resistance_torque(0.002, 3e-6, 5e-7), 0.002 * 3e-6 * 5e-7);
}

TEST(LennardJones, ZeroAtContactAttractiveBeyondAndMinusGradientOfEnergy) {
  const double eps = 25e-18, sum_r = 2e-6, rc = 3 * sum_r;
  const double sigma = lj_sigma_factor() * sum_r;
  EXPECT_NEAR(std::pow(2.0, -1.0 / 6.0), lj_sigma_factor(), 1e-16);
  EXPECT_NEAR(lj_force(eps, sigma, sum_r), 0.0, 1e-12 * eps / sigma);
  EXPECT_NEAR(lj_energy(eps, sigma, sum_r), -eps, 1e-12 * eps);  // the well depth sits at contact
  for (double ratio : {1.001, 1.05, 1.2, 1.5, 2.0, 2.9}) {
    const double r = ratio * sum_r, h = 1e-6 * sum_r;
    const double f = cohesion_force(eps, sum_r, r, rc, false);
    const double dU = (cohesion_energy(eps, sum_r, r + h, rc, false) - cohesion_energy(eps, sum_r, r - h, rc, false)) /
                      (2 * h);
    EXPECT_LT(f, 0.0) << ratio;
    EXPECT_NEAR(f, -dU, 1e-6 * std::abs(f)) << ratio;
  }
}

TEST(LennardJones, OffInsideContactAndBeyondCutoffAndShiftOption) {
  const double eps = 1e-17, sum_r = 4e-6, rc = 3 * sum_r;
  EXPECT_EQ(cohesion_force(eps, sum_r, 0.99 * sum_r, rc, false), 0.0);
  EXPECT_EQ(cohesion_force(eps, sum_r, rc, rc, false), 0.0);
  EXPECT_EQ(cohesion_energy(eps, sum_r, 1.01 * rc, rc, false), 0.0);
  // The unshifted cutoff leaves a jump of ~0.2 % of the peak attraction (design.md §5.5).
  const double sigma = lj_sigma_factor() * sum_r;
  double peak = 0;
  for (double r = sum_r; r < rc; r += 1e-4 * sum_r) peak = std::min(peak, lj_force(eps, sigma, r));
  const double jump = lj_force(eps, sigma, rc * (1 - 1e-12));
  EXPECT_NEAR(jump / peak, 0.0021, 0.0002);
  EXPECT_NEAR(cohesion_force(eps, sum_r, rc * (1 - 1e-9), rc, true), 0.0, 1e-8 * std::abs(peak));
  // Shifted energy is still the primitive of the shifted force.
  const double r = 1.7 * sum_r, h = 1e-6 * sum_r;
  const double dU = (cohesion_energy(eps, sum_r, r + h, rc, true) - cohesion_energy(eps, sum_r, r - h, rc, true)) / (2 * h);
  EXPECT_NEAR(cohesion_force(eps, sum_r, r, rc, true), -dU, 1e-6 * std::abs(peak));
}

namespace {
// Restitution of a head-on pair under a normal force law f(δ, δ'), by RK4 with 20000 steps
// per contact time: the reference the damping sub-models are checked against.
template <class Force>
double pair_restitution(double mbar, double v0, double tc_guess, Force f) {
  double d = 0, u = v0;  // overlap and its rate (approach speed)
  const double h = tc_guess / 20000;
  auto acc = [&](double dd, double uu) { return dd > 0 ? -f(dd, uu) / mbar : 0.0; };
  for (int k = 0; k < 400000; ++k) {
    const double k1d = u, k1u = acc(d, u);
    const double k2d = u + 0.5 * h * k1u, k2u = acc(d + 0.5 * h * k1d, u + 0.5 * h * k1u);
    const double k3d = u + 0.5 * h * k2u, k3u = acc(d + 0.5 * h * k2d, u + 0.5 * h * k2u);
    const double k4d = u + h * k3u, k4u = acc(d + h * k3d, u + h * k3u);
    d += h / 6 * (k1d + 2 * k2d + 2 * k3d + k4d);
    u += h / 6 * (k1u + 2 * k2u + 2 * k3u + k4u);
    if (d <= 0 && u < 0) return -u / v0;
  }
  return -1;
}
}  // namespace

TEST(RestitutionDamping, RestitutionIsTheSameAtEverySpeedAndSize) {
  // The constant-restitution form exists for side-by-side runs with LIGGGHTS: its restitution
  // must not depend on speed or size (unlike eq. 3) and sits near the requested e.
  const double E = 1e8 / 0.91, rho = 2500 / 3.14159265358979323846;
  const double factor = restitution_damping_factor(0.5);
  std::vector<double> e;
  for (double R : {1e-6, 7e-6}) {
    const double m = rho * 4.0 / 3.0 * 3.14159265358979323846 * R * R * R;
    const double mbar = m / 2, rbar = R / 2;
    for (double v : {0.001, 0.01, 0.1}) {
      const double k = 2.0 / 3.0 * E * std::sqrt(rbar);
      const double tc = 3.218 * std::pow(mbar / k, 0.4) * std::pow(v, -0.2);
      e.push_back(pair_restitution(mbar, v, tc, [&](double d, double u) {
        // u = dδ/dt = −v_n (approach positive)
        return hertz_restitution_normal_force(E, std::sqrt(rbar), d, -u, mbar, factor);
      }));
    }
  }
  for (double x : e) {
    EXPECT_NEAR(x, e.front(), 1e-3);
    // The √(5/6)β coefficient comes from a linearised Hertz spring, so the restitution it gives
    // is near, not equal to, the requested e (0.550 for e = 0.5 by this integration); the
    // peers' `hertz` model with the same formula shares that offset.
    EXPECT_NEAR(x, 0.55, 0.01);
  }
  std::printf("[measured] constant-restitution model, e requested 0.5: e = %.4f\n", e.front());
  // And eq. 3 depends on speed: 1 − e grows as v^{1/5}.
  const double R = 4e-6, m = rho * 4.0 / 3.0 * 3.14159265358979323846 * R * R * R;
  auto visco = [&](double v) {
    const double k = 2.0 / 3.0 * E * std::sqrt(R / 2);
    const double tc = 3.218 * std::pow(m / 2 / k, 0.4) * std::pow(v, -0.2);
    return pair_restitution(m / 2, v, tc, [&](double d, double u) {
      return hertz_normal_force(E, std::sqrt(R / 2), d, -u, 0.05e-6);
    });
  };
  EXPECT_GT(visco(0.001), visco(0.1) + 0.05);
}

TEST(LennardJones, ForceOverRFromRSquaredEqualsEquationTen) {
  const double eps = 7e-18, sum_r = 3e-6, sigma = lj_sigma_factor() * sum_r;
  for (double ratio : {1.0001, 1.1, 1.5, 2.2, 2.99}) {
    const double r = ratio * sum_r;
    const double expected = lj_force(eps, sigma, r) / r;
    EXPECT_NEAR(lj_force_over_r(eps, sigma * sigma, r * r), expected, 1e-12 * std::abs(expected)) << ratio;
  }
}
