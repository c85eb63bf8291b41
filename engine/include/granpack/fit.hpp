#pragma once
// Ensemble statistics and the fit φ(ε) = φmax − A·exp(B·ε) (paper eq. 13).
#include <string>
#include <vector>

namespace granpack {

struct MeanError {
  int n = 0;
  double mean = 0;
  double std_dev = 0;    // sample standard deviation (n − 1)
  double std_error = 0;  // std_dev / √n; 0 when n < 2
};
MeanError mean_and_standard_error(const std::vector<double>& values);

struct ExpFit {
  bool ok = false;
  std::string message;   // why not, when !ok ("not enough points: 3 distinct ε values, need 4")
  int points = 0;
  int distinct_epsilon = 0;
  double phi_max = 0, A = 0, B = 0;              // B in 1/J (ε is SI)
  double phi_max_err = 0, A_err = 0, B_err = 0;  // standard errors from the covariance
  double r_squared = 0;
  double chi2_per_dof = 0;
  bool weighted = false;  // σ were used as absolute error bars
  int iterations = 0;     // Levenberg–Marquardt iterations from the grid start
};

// Weighted Levenberg–Marquardt fit. sigma: error bar of each point (≤ 0 or empty: unweighted).
// All σ > 0: they are absolute errors; the parameter errors come from (JᵀWJ)⁻¹ unscaled and
// chi2_per_dof (≈ 1 when the σ are right) is a check on them. Empty, or any σ ≤ 0: every point
// weighs the same and the covariance is scaled by χ²/(points − 3), the scatter's own estimate.
// Several points may share one ε (one per realization); at least 4 distinct ε are needed.
// ok = false with a message for mismatched sizes, NaN/∞ inputs, too few ε, no convergence, or
// parameters the data do not determine (e.g. constant φ).
ExpFit fit_phi_of_epsilon(const std::vector<double>& epsilon, const std::vector<double>& phi,
                          const std::vector<double>& sigma);

}  // namespace granpack
