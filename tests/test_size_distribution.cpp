#include "granpack/size_distribution.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <string>
#include <vector>

#include "granpack/errors.hpp"
#include "granpack/packing.hpp"
#include "granpack/rng.hpp"
#include "granpack/scene.hpp"

namespace granpack {
namespace {

const std::vector<std::string> kPaperNames = {"gaussian", "levy-I", "levy-II", "uniform"};

// Composite Simpson with many panels: a quadrature independent of the library's
// Gauss–Kronrod, for cross-checks. The pdfs are smooth on [1, 7] um, so 20000 panels give
// ~1e-15 relative error.
template <class F>
double simpson(F f, double a, double b, int panels = 20000) {
  const double h = (b - a) / panels;
  double sum = f(a) + f(b);
  for (int i = 1; i < panels; ++i) sum += (i % 2 ? 4.0 : 2.0) * f(a + i * h);
  return sum * h / 3.0;
}

// One million draws per paper distribution, a fixed seed for each, shared by the tests below.
const std::vector<double>& draws(const std::string& name) {
  static std::map<std::string, std::vector<double>> cache;
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  const SizeDistribution dist(named_distribution(name));
  const auto index = std::find(kPaperNames.begin(), kPaperNames.end(), name) - kPaperNames.begin();
  Rng rng(mix_seed(20240611, static_cast<std::uint64_t>(index)));
  std::vector<double> r(1'000'000);
  for (double& x : r) x = dist.sample(rng);
  return cache.emplace(name, std::move(r)).first->second;
}

TEST(SizeDistribution, NominalMomentsMatchDesignAndHighPrecisionReference) {
  // reference: mpmath quad at 30 digits of the truncated pdfs on [1, 7] um (mean in um).
  // design: design.md §5.8 nominal δ/S to the 3 decimals it gives.
  struct Expected {
    std::string name;
    double mean_um, delta, skewness;  // reference
    double design_delta, design_skewness;
  };
  const std::vector<Expected> expected = {
      {"gaussian", 4.0, 0.32985962288784, 0.0, 0.330, 0.0},
      {"levy-I", 2.70930844455397, 0.576850633729857, 0.991053587658568, 0.577, 0.99},
      {"levy-II", 2.98731771598593, 0.54256311661498, 0.751474848895518, 0.543, 0.75},
      {"uniform", 4.0, 0.433012701892219, 0.0, 0.433, 0.0},
  };
  for (const Expected& e : expected) {
    SCOPED_TRACE(e.name);
    const SizeDistribution d(named_distribution(e.name));
    std::printf("%-8s nominal: mean %.12f um  sigma %.12f um  delta %.12f  S %.12f\n", e.name.c_str(),
                d.mean() * 1e6, d.std_dev() * 1e6, d.polydispersity(), d.skewness());
    EXPECT_NEAR(d.mean() * 1e6, e.mean_um, 1e-11);
    EXPECT_NEAR(d.polydispersity(), e.delta, 1e-11);
    EXPECT_NEAR(d.skewness(), e.skewness, 1e-10);
    // The design quotes S for Lévy to 2 decimals only.
    EXPECT_NEAR(d.polydispersity(), e.design_delta, 0.0005);
    EXPECT_NEAR(d.skewness(), e.design_skewness, e.name.starts_with("levy") ? 0.005 : 0.0005);
  }
}

TEST(SizeDistribution, AnalyticMomentsOfTruncatedGaussianAndUniform) {
  // Truncated normal on [m − 2σ, m + 2σ]: Var = σ²(1 − 2·2φ(2)/(2Φ(2) − 1)), mean m, S = 0.
  const double phi2 = std::exp(-2.0) / std::sqrt(2.0 * std::numbers::pi);
  const double mass = std::erf(2.0 / std::numbers::sqrt2);
  const double sigma = 1.5e-6 * std::sqrt(1.0 - 4.0 * phi2 / mass);
  const SizeDistribution g(named_distribution("gaussian"));
  EXPECT_NEAR(g.mean(), 4e-6, 1e-18);
  EXPECT_NEAR(g.std_dev(), sigma, 1e-18);
  EXPECT_NEAR(g.skewness(), 0.0, 1e-12);
  // Uniform on [1, 7] um: mean 4 um, σ = 6/√12 um, S = 0.
  const SizeDistribution u(named_distribution("uniform"));
  EXPECT_NEAR(u.mean(), 4e-6, 1e-18);
  EXPECT_NEAR(u.std_dev(), 6e-6 / std::sqrt(12.0), 1e-18);
  EXPECT_NEAR(u.skewness(), 0.0, 1e-12);
}

// Standard errors of the sample mean, δ and skewness of n draws from the large-sample
// (influence-function, i.e. delta-method) variances, evaluated by quadrature of the pdf:
//   IF_mean = x − μ,  IF_k = (x − μ)^k − μ_k − k μ_{k−1} (x − μ),
//   IF_δ = IF_2/(2σμ) − σ IF_mean/μ²,  IF_S = IF_3/σ³ − (3/2) μ3 IF_2/σ⁵.
struct StandardErrors {
  double mean, delta, skewness;
};
StandardErrors standard_errors(const SizeDistribution& d, double n) {
  const double mu = d.mean(), s = d.std_dev(), m2 = s * s, m3 = d.central_moment(3);
  const auto if_mean = [=](double x) { return x - mu; };
  const auto if_2 = [=](double x) { return (x - mu) * (x - mu) - m2; };
  const auto if_3 = [=](double x) { return std::pow(x - mu, 3) - m3 - 3.0 * m2 * (x - mu); };
  const auto if_delta = [=](double x) { return if_2(x) / (2.0 * s * mu) - s * if_mean(x) / (mu * mu); };
  const auto if_skew = [=](double x) { return if_3(x) / (m2 * s) - 1.5 * m3 * if_2(x) / (m2 * m2 * s); };
  const auto se = [&](auto f) { return std::sqrt(d.expectation([&](double x) { return f(x) * f(x); }) / n); };
  return {se(if_mean), se(if_delta), se(if_skew)};
}

TEST(SizeDistribution, MomentsOfOneMillionDrawsMatchQuadrature) {
  // Required agreement: 3 decimals (±0.0005; the mean in um). Where that is below 4
  // standard errors of the estimate it cannot be promised honestly, and the tolerance is
  // 4 standard errors instead (a 6e-5 chance of a false failure per quantity). At n = 1e6
  // this is the case for all three quantities of all four distributions: SE of the mean
  // 1.3–1.7e-3 um, of δ 2.2–2.9e-4, of S 1.4–1.8e-3 (S within ±0.0005 at 4 SE would need
  // ~1.5e8 draws).
  // The SEs were cross-checked against the spread over 30 seeds (agreement within 10 %).
  for (const std::string& name : kPaperNames) {
    SCOPED_TRACE(name);
    const SizeDistribution d(named_distribution(name));
    const std::vector<double>& r = draws(name);
    const RadiusStats st = radius_stats(r);
    const StandardErrors se = standard_errors(d, static_cast<double>(r.size()));
    const double tol_mean = std::max(0.0005e-6, 4.0 * se.mean);
    const double tol_delta = std::max(0.0005, 4.0 * se.delta);
    const double tol_skew = std::max(0.0005, 4.0 * se.skewness);
    std::printf("%-8s draws: mean %.5f um (nominal %.5f, SE %.5f)  delta %.5f (%.5f, SE %.5f)  "
                "S %.5f (%.5f, SE %.5f)\n",
                name.c_str(), st.mean * 1e6, d.mean() * 1e6, se.mean * 1e6, st.polydispersity,
                d.polydispersity(), se.delta, st.skewness, d.skewness(), se.skewness);
    // The standard errors themselves, sanity-checked against the normal-theory values they
    // must be close to (σ/√n; √(6/n) for S within a factor of 2.5 for these light tails).
    EXPECT_NEAR(se.mean, d.std_dev() / 1000.0, 1e-15);
    EXPECT_GT(se.skewness, std::sqrt(6e-6) / 2.5);
    EXPECT_LT(se.skewness, std::sqrt(6e-6) * 2.5);
    EXPECT_NEAR(st.mean, d.mean(), tol_mean);
    EXPECT_NEAR(st.polydispersity, d.polydispersity(), tol_delta);
    EXPECT_NEAR(st.skewness, d.skewness(), tol_skew);
    EXPECT_GE(st.min, d.r_min());
    EXPECT_LE(st.max, d.r_max());
  }
}

TEST(SizeDistribution, InverseCdfIsExact) {
  std::vector<double> us = {1e-300, 1e-17, 1e-15, 1e-12, 1e-9, 1e-6, 1e-3, 0.5, 1 - 1e-3, 1 - 1e-9, 1 - 1e-15};
  for (int i = 1; i < 2000; ++i) us.push_back(i / 2000.0);
  for (const std::string& name : kPaperNames) {
    SCOPED_TRACE(name);
    const SizeDistribution d(named_distribution(name));
    EXPECT_EQ(d.inverse_cdf(0.0), d.r_min());
    EXPECT_EQ(d.inverse_cdf(1.0), d.r_max());
    double worst = 0;
    for (double u : us) {
      const double r = d.inverse_cdf(u);
      ASSERT_GE(r, d.r_min());
      ASSERT_LE(r, d.r_max());
      worst = std::max(worst, std::abs(d.cdf(r) - u));
      ASSERT_NEAR(d.cdf(r), u, 1e-12) << "u = " << u;
    }
    for (int i = 0; i <= 1000; ++i) {
      const double r = d.r_min() + (d.r_max() - d.r_min()) * i / 1000.0;
      ASSERT_NEAR(d.inverse_cdf(d.cdf(r)), r, 1e-12 * r) << "r = " << r;
    }
    std::printf("%-8s max |cdf(inverse_cdf(u)) - u| = %.2e\n", name.c_str(), worst);
    EXPECT_THROW(d.inverse_cdf(1.5), std::domain_error);
    EXPECT_THROW(d.inverse_cdf(std::nan("")), std::domain_error);
  }
}

TEST(SizeDistribution, PdfIntegratesToOneAndCdfIsItsIntegral) {
  for (const std::string& name : kPaperNames) {
    SCOPED_TRACE(name);
    const SizeDistribution d(named_distribution(name));
    const auto pdf = [&](double r) { return d.pdf(r); };
    EXPECT_NEAR(simpson(pdf, d.r_min(), d.r_max()), 1.0, 1e-12);
    EXPECT_NEAR(d.expectation([](double) { return 1.0; }), 1.0, 1e-13);
    for (double r_um : {1.3, 2.0, 3.7, 5.5, 6.9}) {
      EXPECT_NEAR(d.cdf(r_um * 1e-6), simpson(pdf, d.r_min(), r_um * 1e-6), 1e-12) << r_um;
    }
    EXPECT_EQ(d.pdf(0.99e-6), 0.0);
    EXPECT_EQ(d.pdf(7.01e-6), 0.0);
    EXPECT_GT(d.pdf(1e-6), 0.0);  // the paper: nonzero at both end points
    EXPECT_GT(d.pdf(7e-6), 0.0);
  }
}

TEST(SizeDistribution, CdfIsMonotoneFromZeroToOne) {
  for (const std::string& name : kPaperNames) {
    SCOPED_TRACE(name);
    const SizeDistribution d(named_distribution(name));
    EXPECT_EQ(d.cdf(d.r_min()), 0.0);
    EXPECT_EQ(d.cdf(d.r_max()), 1.0);
    EXPECT_EQ(d.cdf(0.5e-6), 0.0);
    EXPECT_EQ(d.cdf(8e-6), 1.0);
    double previous = 0;
    for (int i = 1; i <= 100000; ++i) {
      const double c = d.cdf(d.r_min() + (d.r_max() - d.r_min()) * i / 100000.0);
      ASSERT_GT(c, previous) << "step " << i;  // the pdf is positive: strictly increasing
      previous = c;
    }
    EXPECT_EQ(previous, 1.0);
  }
}

// √n·D_n of the sorted sample against a CDF.
double kolmogorov_statistic(std::vector<double> x, const SizeDistribution& d) {
  std::sort(x.begin(), x.end());
  const double n = static_cast<double>(x.size());
  double dmax = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double f = d.cdf(x[i]);
    dmax = std::max({dmax, f - i / n, (i + 1) / n - f});
  }
  return std::sqrt(n) * dmax;
}

TEST(SizeDistribution, KolmogorovSmirnovAcceptsDrawsAndRejectsWrongDistribution) {
  // 1.9495 is the 0.1 % critical value of the Kolmogorov distribution (asymptotic, n = 1e6).
  constexpr double kCritical = 1.9495;
  for (const std::string& name : kPaperNames) {
    SCOPED_TRACE(name);
    const SizeDistribution d(named_distribution(name));
    const double k = kolmogorov_statistic(draws(name), d);
    std::printf("%-8s KS sqrt(n) D = %.3f\n", name.c_str(), k);
    EXPECT_LT(k, kCritical);
  }
  // The test has power: Lévy II draws are far from the Lévy I and Gaussian CDFs.
  EXPECT_GT(kolmogorov_statistic(draws("levy-II"), SizeDistribution(named_distribution("levy-I"))), 20.0);
  EXPECT_GT(kolmogorov_statistic(draws("levy-II"), SizeDistribution(named_distribution("gaussian"))), 20.0);
}

TEST(SizeDistribution, SampleUsesOneOpenUniformPerDraw) {
  const SizeDistribution d(named_distribution("levy-II"));
  Rng a(99), b(99);
  for (int i = 0; i < 100; ++i) ASSERT_EQ(d.sample(a), d.inverse_cdf(b.uniform_open()));
  EXPECT_EQ(a.state(), b.state());
}

TEST(SizeDistribution, FarGaussianTailKeepsPrecision) {
  // N(0, 1 um) truncated to [8, 9] um: mass ~6e-16, far below what 1 − Φ could resolve.
  SizeDistributionSpec spec;
  spec.kind = DistributionKind::Gaussian;
  spec.mean = 0.0;
  spec.std_dev = 1e-6;
  spec.r_min = 8e-6;
  spec.r_max = 9e-6;
  const SizeDistribution d(spec);
  // Truncated-normal mean: m + σ(φ(α) − φ(β))/(Q(α) − Q(β)), with Q from erfc.
  const double phi_a = std::exp(-32.0) / std::sqrt(2 * std::numbers::pi);
  const double phi_b = std::exp(-40.5) / std::sqrt(2 * std::numbers::pi);
  const double mass = 0.5 * (std::erfc(8 / std::numbers::sqrt2) - std::erfc(9 / std::numbers::sqrt2));
  EXPECT_NEAR(d.mean(), 1e-6 * (phi_a - phi_b) / mass, 1e-12 * d.mean());
  EXPECT_NEAR(simpson([&](double r) { return d.pdf(r); }, 8e-6, 9e-6), 1.0, 1e-10);
  for (double u : {1e-9, 0.1, 0.5, 0.9, 1 - 1e-9}) EXPECT_NEAR(d.cdf(d.inverse_cdf(u)), u, 1e-12);
}

TEST(SizeDistribution, NamedDistributionsHaveThePaperParameters) {
  const auto g = named_distribution("gaussian");
  EXPECT_EQ(g.kind, DistributionKind::Gaussian);
  EXPECT_EQ(g.mean, 4.0e-6);
  EXPECT_EQ(g.std_dev, 1.5e-6);
  const auto l1 = named_distribution("levy-I");
  EXPECT_EQ(l1.kind, DistributionKind::Levy);
  EXPECT_EQ(l1.location, 0.05e-6);
  EXPECT_EQ(l1.scale, 0.5e-6);
  const auto l2 = named_distribution("levy-II", 2e-6, 5e-6);
  EXPECT_EQ(l2.kind, DistributionKind::Levy);
  EXPECT_EQ(l2.location, 0.0);
  EXPECT_EQ(l2.scale, 2.0e-6);
  EXPECT_EQ(l2.r_min, 2e-6);
  EXPECT_EQ(l2.r_max, 5e-6);
  EXPECT_EQ(l2.name, "levy-II");
  const auto u = named_distribution("uniform");
  EXPECT_EQ(u.kind, DistributionKind::Uniform);
  EXPECT_EQ(u.r_min, 1e-6);
  EXPECT_EQ(u.r_max, 7e-6);
}

TEST(SizeDistribution, UnknownNameAndBadSpecsAreInputErrors) {
  try {
    named_distribution("cauchy");
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "size_distribution.type");
    EXPECT_NE(e.detail().find("cauchy"), std::string::npos);
    EXPECT_NE(e.detail().find("gaussian, levy-I, levy-II, uniform, levy"), std::string::npos);
  }
  const auto field_of = [](const SizeDistributionSpec& s) {
    try {
      SizeDistribution d(s);
    } catch (const InputError& e) {
      return e.field();
    }
    return std::string("(none)");
  };
  // "levy" is the custom Lévy: without a scale it is not a distribution yet.
  EXPECT_EQ(field_of(named_distribution("levy")), "size_distribution.scale");
  auto s = named_distribution("gaussian");
  s.std_dev = 0;
  EXPECT_EQ(field_of(s), "size_distribution.std_dev");
  s = named_distribution("gaussian");
  s.mean = 1.0;  // 1 m: no mass in [1, 7] um
  EXPECT_EQ(field_of(s), "size_distribution.mean");
  s = named_distribution("uniform", 7e-6, 1e-6);
  EXPECT_EQ(field_of(s), "size_distribution.r_max");
  s = named_distribution("uniform", 0.0, 1e-6);
  EXPECT_EQ(field_of(s), "size_distribution.r_min");
  s = named_distribution("levy-I");
  s.location = 1.5e-6;
  EXPECT_EQ(field_of(s), "size_distribution.location");
  s = named_distribution("levy-II");
  s.r_max = std::nan("");
  EXPECT_EQ(field_of(s), "size_distribution.r_max");
}

}  // namespace
}  // namespace granpack
