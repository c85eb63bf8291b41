// Ensemble statistics and the φ(ε) = φmax − A·exp(B·ε) fit (paper eq. 13) on synthetic data
// whose true parameters are known.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <vector>

#include "granpack/fit.hpp"
#include "granpack/rng.hpp"

namespace granpack {
namespace {

constexpr double kAttojoule = 1e-18;
constexpr double kMicrojoule = 1e-6;

// Gaussian case of the paper (§3, eq. 13 text): A ≈ 0.01, B ≈ 0.12 per unit of ε (µJ there,
// aJ in the `paper` preset); φmax chosen so that φ(0) ≈ 0.63.
constexpr double kPhiMax = 0.64;
constexpr double kA = 0.01;
constexpr double kBPerAttojoule = 0.12;
constexpr double kB = kBPerAttojoule / kAttojoule;  // 1.2e17 /J

double model(double phi_max, double a, double b, double epsilon) {
  return phi_max - a * std::exp(b * epsilon);
}

// Box–Muller on the engine's own generator, so the noise is the same on every platform.
double gaussian(Rng& rng) {
  const double u1 = rng.uniform_open();
  const double u2 = rng.uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

std::vector<double> paper_grid(double unit) {
  std::vector<double> eps;
  for (int k = 0; k <= 5; ++k) eps.push_back(5.0 * k * unit);  // 0, 5, …, 25
  return eps;
}

std::vector<double> exact_phi(const std::vector<double>& eps, double phi_max, double a, double b) {
  std::vector<double> phi;
  for (double e : eps) phi.push_back(model(phi_max, a, b, e));
  return phi;
}

// ε repeated once per realization, as the service passes per-run points.
std::vector<double> per_realization(const std::vector<double>& eps, int realizations) {
  std::vector<double> out;
  for (double e : eps)
    for (int r = 0; r < realizations; ++r) out.push_back(e);
  return out;
}

TEST(MeanAndStandardError, HandValues) {
  // {2,4,4,4,5,5,7,9}: mean 5, Σ(x−5)² = 32, s² = 32/7, s/√8 = √(4/7).
  const MeanError m = mean_and_standard_error({2, 4, 4, 4, 5, 5, 7, 9});
  EXPECT_EQ(m.n, 8);
  EXPECT_DOUBLE_EQ(m.mean, 5.0);
  EXPECT_NEAR(m.std_dev, std::sqrt(32.0 / 7.0), 1e-14);
  EXPECT_NEAR(m.std_error, std::sqrt(4.0 / 7.0), 1e-14);
}

TEST(MeanAndStandardError, SmallSpreadOnLargeMean) {
  // {1e9+1, 1e9+2, 1e9+3}: s = 1 exactly; a one-pass Σx² formula loses it to rounding.
  const MeanError m = mean_and_standard_error({1e9 + 1, 1e9 + 2, 1e9 + 3});
  EXPECT_DOUBLE_EQ(m.mean, 1e9 + 2);
  EXPECT_NEAR(m.std_dev, 1.0, 1e-9);
  EXPECT_NEAR(m.std_error, 1.0 / std::sqrt(3.0), 1e-9);
}

TEST(MeanAndStandardError, FewValues) {
  const MeanError one = mean_and_standard_error({0.61});
  EXPECT_EQ(one.n, 1);
  EXPECT_DOUBLE_EQ(one.mean, 0.61);
  EXPECT_EQ(one.std_dev, 0.0);
  EXPECT_EQ(one.std_error, 0.0);
  const MeanError none = mean_and_standard_error({});
  EXPECT_EQ(none.n, 0);
  EXPECT_EQ(none.mean, 0.0);
  EXPECT_EQ(none.std_error, 0.0);
}

void expect_relative(double value, double truth, double tolerance, const char* what) {
  EXPECT_NEAR(value, truth, tolerance * std::abs(truth)) << what;
}

TEST(FitPhiOfEpsilon, ExactDataRecoveredUnweighted) {
  const auto eps = paper_grid(kAttojoule);
  const ExpFit fit = fit_phi_of_epsilon(eps, exact_phi(eps, kPhiMax, kA, kB), {});
  ASSERT_TRUE(fit.ok) << fit.message;
  EXPECT_FALSE(fit.weighted);
  EXPECT_EQ(fit.points, 6);
  EXPECT_EQ(fit.distinct_epsilon, 6);
  expect_relative(fit.phi_max, kPhiMax, 1e-8, "phi_max");
  expect_relative(fit.A, kA, 1e-8, "A");
  expect_relative(fit.B, kB, 1e-8, "B");
  EXPECT_NEAR(fit.r_squared, 1.0, 1e-12);
  EXPECT_LT(fit.chi2_per_dof, 1e-20);
}

TEST(FitPhiOfEpsilon, ExactDataRecoveredWeighted) {
  const auto eps = paper_grid(kAttojoule);
  const std::vector<double> sigma{0.001, 0.002, 0.003, 0.005, 0.008, 0.01};
  const ExpFit fit = fit_phi_of_epsilon(eps, exact_phi(eps, kPhiMax, kA, kB), sigma);
  ASSERT_TRUE(fit.ok) << fit.message;
  EXPECT_TRUE(fit.weighted);
  expect_relative(fit.phi_max, kPhiMax, 1e-8, "phi_max");
  expect_relative(fit.A, kA, 1e-8, "A");
  expect_relative(fit.B, kB, 1e-8, "B");
  // With absolute σ the errors do not depend on the (here zero) scatter.
  EXPECT_GT(fit.phi_max_err, 0.0);
  EXPECT_GT(fit.A_err, 0.0);
  EXPECT_GT(fit.B_err, 0.0);
}

TEST(FitPhiOfEpsilon, ExactDataOfEveryPaperDistribution) {
  // (A, B) quoted in the text after eq. 13 for uniform, Gaussian, type I, type II, with φmax
  // set from the reported φ(ε = 0) + A. Each must converge from the grid start.
  struct Case {
    double phi0, a, b_per_unit;
  };
  const Case cases[] = {{0.725, 0.02, 0.10}, {0.733, 0.01, 0.12}, {0.722, 0.01, 0.13}, {0.754, 0.002, 0.15}};
  for (const Case& c : cases) {
    const auto eps = paper_grid(kAttojoule);
    const double b = c.b_per_unit / kAttojoule;
    const ExpFit fit = fit_phi_of_epsilon(eps, exact_phi(eps, c.phi0 + c.a, c.a, b), {});
    ASSERT_TRUE(fit.ok) << fit.message;
    expect_relative(fit.phi_max, c.phi0 + c.a, 1e-8, "phi_max");
    expect_relative(fit.A, c.a, 1e-8, "A");
    expect_relative(fit.B, b, 1e-8, "B");
  }
}

TEST(FitPhiOfEpsilon, NoisyDataWithinTwoStandardErrors) {
  const auto eps = paper_grid(kAttojoule);
  const double sigma = 0.003;
  Rng rng(20240611);
  auto phi = exact_phi(eps, kPhiMax, kA, kB);
  for (double& p : phi) p += sigma * gaussian(rng);
  const ExpFit fit = fit_phi_of_epsilon(eps, phi, std::vector<double>(eps.size(), sigma));
  ASSERT_TRUE(fit.ok) << fit.message;
  std::printf("noisy fit: phi_max = %.5f ± %.5f, A = %.5f ± %.5f, B = %.4g ± %.2g /J, "
              "chi2/dof = %.3f, R² = %.5f, %d iterations\n",
              fit.phi_max, fit.phi_max_err, fit.A, fit.A_err, fit.B, fit.B_err, fit.chi2_per_dof,
              fit.r_squared, fit.iterations);
  EXPECT_LE(std::abs(fit.phi_max - kPhiMax), 2 * fit.phi_max_err);
  EXPECT_LE(std::abs(fit.A - kA), 2 * fit.A_err);
  EXPECT_LE(std::abs(fit.B - kB), 2 * fit.B_err);
  EXPECT_GT(fit.r_squared, 0.99);
}

TEST(FitPhiOfEpsilon, PaperDistributionsFromNoisyRealizations) {
  // Ten realizations per ε with the paper's scatter (0.001 at ε = 0 growing to 0.01 at 25, the
  // error bars of §3), passed per run and unweighted, as the service does. 4σ: this checks that
  // the fit converges from the grid start on realistic data, not a coin toss.
  struct Case {
    double phi0, a, b_per_unit;
  };
  const Case cases[] = {{0.725, 0.02, 0.10}, {0.733, 0.01, 0.12}, {0.722, 0.01, 0.13}, {0.754, 0.002, 0.15}};
  Rng rng(7);
  for (const Case& c : cases) {
    const auto eps = per_realization(paper_grid(kAttojoule), 10);
    const double b = c.b_per_unit / kAttojoule;
    std::vector<double> phi;
    for (double e : eps) phi.push_back(model(c.phi0 + c.a, c.a, b, e) + (0.001 + 0.009 * e / 25e-18) * gaussian(rng));
    const ExpFit fit = fit_phi_of_epsilon(eps, phi, {});
    ASSERT_TRUE(fit.ok) << fit.message;
    EXPECT_EQ(fit.points, 60);
    EXPECT_EQ(fit.distinct_epsilon, 6);
    EXPECT_LE(std::abs(fit.phi_max - (c.phi0 + c.a)), 4 * fit.phi_max_err);
    EXPECT_LE(std::abs(fit.A - c.a), 4 * fit.A_err);
    EXPECT_LE(std::abs(fit.B - b), 4 * fit.B_err);
  }
}

struct Coverage {
  int replicas = 0, failures = 0;
  int phi_max = 0, a = 0, b = 0;
  double chi2_per_dof_sum = 0;
};

void tally(Coverage& c, const ExpFit& fit) {
  ++c.replicas;
  if (!fit.ok) {
    ++c.failures;
    return;
  }
  c.phi_max += std::abs(fit.phi_max - kPhiMax) <= 2 * fit.phi_max_err;
  c.a += std::abs(fit.A - kA) <= 2 * fit.A_err;
  c.b += std::abs(fit.B - kB) <= 2 * fit.B_err;
  c.chi2_per_dof_sum += fit.chi2_per_dof;
}

// For 200 replicas a true coverage of 0.954 has binomial spread √(0.954·0.046/200) = 0.015;
// [0.90, 0.99] is about ±3.5 of those (and allows the small bias of a nonlinear model).
constexpr double kCoverageLow = 0.90, kCoverageHigh = 0.99;

void expect_coverage(const Coverage& c, const char* label) {
  const double n = c.replicas;
  std::printf("%s: %d replicas, %d failures, within 2σ: φmax %.3f, A %.3f, B %.3f; mean χ²/ν %.3g\n",
              label, c.replicas, c.failures, c.phi_max / n, c.a / n, c.b / n,
              c.chi2_per_dof_sum / (n - c.failures));
  EXPECT_EQ(c.failures, 0);
  for (double fraction : {c.phi_max / n, c.a / n, c.b / n}) {
    EXPECT_GE(fraction, kCoverageLow) << label;
    EXPECT_LE(fraction, kCoverageHigh) << label;
  }
}

TEST(FitPhiOfEpsilon, CoverageWithGivenSigma) {
  // Absolute σ, unscaled covariance: |p − p_true| ≤ 2σ_p should hold in 95.4 % of replicas.
  const auto eps = paper_grid(kAttojoule);
  const auto truth = exact_phi(eps, kPhiMax, kA, kB);
  const std::vector<double> sigma{0.002, 0.002, 0.003, 0.003, 0.004, 0.004};
  Rng rng(99);
  Coverage c;
  for (int replica = 0; replica < 200; ++replica) {
    auto phi = truth;
    for (std::size_t i = 0; i < phi.size(); ++i) phi[i] += sigma[i] * gaussian(rng);
    tally(c, fit_phi_of_epsilon(eps, phi, sigma));
  }
  expect_coverage(c, "given σ, 6 points");
  // E[χ²/ν] = 1 with spread √(2/3)/√200 = 0.058 on the mean.
  EXPECT_NEAR(c.chi2_per_dof_sum / c.replicas, 1.0, 0.2);
}

TEST(FitPhiOfEpsilon, CoverageUnweightedPerRealization) {
  // Relative weights: the covariance is scaled by χ²/ν. With ν = 57 Student's t puts 94.9 %
  // inside ±2, so the same coverage band applies.
  const auto eps = per_realization(paper_grid(kAttojoule), 10);
  const auto truth = exact_phi(eps, kPhiMax, kA, kB);
  const double sigma = 0.005;
  Rng rng(1234);
  Coverage c;
  for (int replica = 0; replica < 200; ++replica) {
    auto phi = truth;
    for (double& p : phi) p += sigma * gaussian(rng);
    const ExpFit fit = fit_phi_of_epsilon(eps, phi, {});
    tally(c, fit);
  }
  expect_coverage(c, "unweighted, 60 points");
  // Without σ, χ²/ν estimates the noise variance σ².
  EXPECT_NEAR(c.chi2_per_dof_sum / c.replicas / (sigma * sigma), 1.0, 0.05);
}

TEST(FitPhiOfEpsilon, NotEnoughDistinctEpsilon) {
  // Three ε values repeated over realizations: nine points, still only three distinct.
  const auto eps = per_realization({0, 10 * kAttojoule, 20 * kAttojoule}, 3);
  const auto phi = exact_phi(eps, kPhiMax, kA, kB);
  const ExpFit fit = fit_phi_of_epsilon(eps, phi, {});
  EXPECT_FALSE(fit.ok);
  EXPECT_EQ(fit.message, "not enough points: 3 distinct ε values, need 4");
  EXPECT_EQ(fit.points, 9);
  EXPECT_EQ(fit.distinct_epsilon, 3);

  const std::vector<double> four{0, 5 * kAttojoule, 15 * kAttojoule, 25 * kAttojoule};
  const ExpFit enough = fit_phi_of_epsilon(four, exact_phi(four, kPhiMax, kA, kB), {});
  ASSERT_TRUE(enough.ok) << enough.message;
  expect_relative(enough.B, kB, 1e-8, "B from four points");
}

TEST(FitPhiOfEpsilon, MicrojouleScaleGivesSameBTimesEpsilon) {
  const auto eps_aj = paper_grid(kAttojoule);
  const auto eps_uj = paper_grid(kMicrojoule);
  Rng rng(5);
  auto phi = exact_phi(eps_aj, kPhiMax, kA, kB);
  for (double& p : phi) p += 0.003 * gaussian(rng);
  const std::vector<double> sigma(phi.size(), 0.003);
  const ExpFit aj = fit_phi_of_epsilon(eps_aj, phi, sigma);
  const ExpFit uj = fit_phi_of_epsilon(eps_uj, phi, sigma);
  ASSERT_TRUE(aj.ok) << aj.message;
  ASSERT_TRUE(uj.ok) << uj.message;
  // Both fits stop at the same converged minimum, reached along different rounding paths:
  // they agree to ~1e-9 relative (build-dependent), far below the statistical errors (~10 %).
  expect_relative(uj.phi_max, aj.phi_max, 1e-8, "phi_max");
  expect_relative(uj.A, aj.A, 1e-8, "A");
  expect_relative(uj.phi_max_err, aj.phi_max_err, 1e-8, "phi_max_err");
  expect_relative(uj.A_err, aj.A_err, 1e-8, "A_err");
  for (std::size_t i = 1; i < eps_aj.size(); ++i) {
    expect_relative(uj.B * eps_uj[i], aj.B * eps_aj[i], 1e-8, "B·ε");
    expect_relative(uj.B_err * eps_uj[i], aj.B_err * eps_aj[i], 1e-8, "B_err·ε");
  }
  // 0.12 per µJ, the paper's own units.
  EXPECT_NEAR(uj.B * kMicrojoule, kBPerAttojoule, 3 * uj.B_err * kMicrojoule);
}

TEST(FitPhiOfEpsilon, IncreasingDataGivesNegativeB) {
  // φ rising towards φmax: φ = φmax − A·exp(−|B|ε) with A > 0.
  const auto eps = paper_grid(kAttojoule);
  const double b = -0.15 / kAttojoule;
  const ExpFit fit = fit_phi_of_epsilon(eps, exact_phi(eps, 0.62, 0.08, b), {});
  ASSERT_TRUE(fit.ok) << fit.message;
  expect_relative(fit.phi_max, 0.62, 1e-8, "phi_max");
  expect_relative(fit.A, 0.08, 1e-8, "A");
  expect_relative(fit.B, b, 1e-8, "B");
}

TEST(FitPhiOfEpsilon, RejectsBadInput) {
  const auto eps = paper_grid(kAttojoule);
  auto phi = exact_phi(eps, kPhiMax, kA, kB);

  const ExpFit short_phi = fit_phi_of_epsilon(eps, {0.6, 0.6}, {});
  EXPECT_FALSE(short_phi.ok);
  EXPECT_NE(short_phi.message.find("size mismatch"), std::string::npos) << short_phi.message;

  const ExpFit short_sigma = fit_phi_of_epsilon(eps, phi, {0.01, 0.01});
  EXPECT_FALSE(short_sigma.ok);
  EXPECT_NE(short_sigma.message.find("size mismatch"), std::string::npos) << short_sigma.message;

  auto with_nan = phi;
  with_nan[2] = std::numeric_limits<double>::quiet_NaN();
  const ExpFit nan_phi = fit_phi_of_epsilon(eps, with_nan, {});
  EXPECT_FALSE(nan_phi.ok);
  EXPECT_NE(nan_phi.message.find("non-finite"), std::string::npos) << nan_phi.message;

  auto eps_inf = eps;
  eps_inf[1] = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(fit_phi_of_epsilon(eps_inf, phi, {}).ok);

  std::vector<double> sigma_nan(eps.size(), 0.01);
  sigma_nan[0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(fit_phi_of_epsilon(eps, phi, sigma_nan).ok);
}

TEST(FitPhiOfEpsilon, ConstantPhiIsNotDetermined) {
  // A = 0 leaves B free: the fit must say so rather than report an arbitrary B.
  const auto eps = paper_grid(kAttojoule);
  const ExpFit fit = fit_phi_of_epsilon(eps, std::vector<double>(eps.size(), 0.63), {});
  EXPECT_FALSE(fit.ok);
  EXPECT_FALSE(fit.message.empty());
}

TEST(FitPhiOfEpsilon, StraightLineDoesNotConverge) {
  // A straight line is the limit B → 0, A → ∞ of the model: there is no minimum to find, and
  // the fit must say so rather than return a huge A.
  const auto eps = paper_grid(kAttojoule);
  std::vector<double> phi;
  for (double e : eps) phi.push_back(0.70 - 0.004 * e / kAttojoule);
  const ExpFit fit = fit_phi_of_epsilon(eps, phi, {});
  EXPECT_FALSE(fit.ok);
  EXPECT_NE(fit.message.find("did not converge"), std::string::npos) << fit.message;
}

TEST(FitPhiOfEpsilon, NonPositiveSigmaMeansUnweighted) {
  // A zero σ (one realization at some ε) turns the whole fit unweighted rather than giving that
  // point infinite weight.
  const auto eps = paper_grid(kAttojoule);
  Rng rng(11);
  auto phi = exact_phi(eps, kPhiMax, kA, kB);
  for (double& p : phi) p += 0.003 * gaussian(rng);
  std::vector<double> sigma(eps.size(), 0.003);
  sigma[3] = 0;
  const ExpFit with_zero = fit_phi_of_epsilon(eps, phi, sigma);
  const ExpFit unweighted = fit_phi_of_epsilon(eps, phi, {});
  ASSERT_TRUE(with_zero.ok) << with_zero.message;
  ASSERT_TRUE(unweighted.ok) << unweighted.message;
  EXPECT_FALSE(with_zero.weighted);
  EXPECT_DOUBLE_EQ(with_zero.B, unweighted.B);
  EXPECT_DOUBLE_EQ(with_zero.B_err, unweighted.B_err);
}

}  // namespace
}  // namespace granpack
