#pragma once
// Sphere-radius distributions of the paper (eqs. 11-12, design.md §5.8), each truncated to
// and renormalised on [r_min, r_max].
#include <functional>

#include "granpack/rng.hpp"
#include "granpack/scene.hpp"

namespace granpack {

// Adaptive Gauss–Kronrod (7/15) quadrature of f over [a, b]. The error target is
// rel_tol × ∫|f|, so integrands that cancel to zero (odd central moments) still terminate.
double integrate_adaptive(const std::function<double(double)>& f, double a, double b,
                          double rel_tol = 1e-13);

class SizeDistribution {
 public:
  // Throws InputError naming the offending "size_distribution.*" field when the spec is not
  // a proper distribution: non-finite values, r_min ≤ 0, r_max ≤ r_min, std_dev ≤ 0 (Gaussian),
  // scale ≤ 0 or location ≥ r_min (Lévy), or no probability mass left in [r_min, r_max].
  explicit SizeDistribution(const SizeDistributionSpec& spec);

  const SizeDistributionSpec& spec() const { return spec_; }
  double r_min() const { return spec_.r_min; }
  double r_max() const { return spec_.r_max; }

  // Truncated density [1/m]: zero outside [r_min, r_max], integrates to 1 over it.
  double pdf(double r) const;
  // Truncated CDF: exactly 0 at and below r_min, exactly 1 at and above r_max.
  double cdf(double r) const;
  // The r in [r_min, r_max] with cdf(r) = u, u in [0, 1]: closed form for the uniform,
  // otherwise the closed-form CDF solved by safeguarded Newton to machine precision.
  // Throws std::domain_error for u outside [0, 1] or NaN.
  double inverse_cdf(double u) const;
  // One radius by exact inverse-CDF sampling; consumes exactly one rng.uniform_open().
  double sample(Rng& rng) const { return inverse_cdf(rng.uniform_open()); }

  // ∫ g(r) pdf(r) dr over [r_min, r_max] by integrate_adaptive.
  double expectation(const std::function<double(double)>& g) const;

  // Nominal moments of the truncated pdf, by quadrature at construction.
  double mean() const { return mean_; }
  double std_dev() const { return std_dev_; }
  double polydispersity() const { return std_dev_ / mean_; }  // δ = σ/⟨R⟩
  double skewness() const { return skewness_; }                // S = μ3/σ³
  // Central moment E[(R − ⟨R⟩)^k] by quadrature (k ≥ 0).
  double central_moment(int k) const;

 private:
  // Untruncated density and a primitive of it; truncation divides by mass_.
  double raw_pdf(double r) const;
  double raw_primitive(double r) const;
  double raw_pdf_log_slope(double r) const;  // d ln(raw_pdf)/dr
  double starting_guess(double u) const;

  SizeDistributionSpec spec_;
  // Which primitive the truncated CDF is built from (Φ or −Q for the Gaussian, −erf or erfc
  // for the Lévy): the one with the smaller values over the range, for precision in tails.
  bool complementary_ = false;
  double primitive_min_ = 0, mass_ = 1;
  double mean_ = 0, std_dev_ = 0, skewness_ = 0;
};

}  // namespace granpack
