#include "granpack/fit.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

// The fit is a small Levenberg–Marquardt written here rather than Eigen's unsupported
// LevenbergMarquardt module: the problem has three parameters and an analytic Jacobian, the
// unsupported module's interface is not part of Eigen's stable API, and owning the loop lets the
// convergence test be stated in terms that mean something for this model (the residual is
// orthogonal to the Jacobian's columns) and lets rank deficiency be reported instead of hidden.
//
// Parameters inside the solver are p = (φmax, A, b) with b = B·s and x = ε/s, s = max|ε|:
// attojoule and microjoule inputs give the same numbers to the solver. Marquardt's scaling
// (damping λ·diag(JᵀWJ)) is applied as λ·I on the column-normalised Jacobian J·D⁻¹ = QR, and
// each damped step solves the least-squares problem [R; √λ·I]·δ = [Qᵀr; 0] by a second QR, never
// the normal equations (which square the condition number). The QR is a Gram–Schmidt with
// one reorthogonalisation, accurate to rounding for three columns; Eigen 3.4's Householder and
// SVD templates trip GCC 12 -Wmaybe-uninitialized false positives in its own headers.

namespace granpack {

MeanError mean_and_standard_error(const std::vector<double>& values) {
  MeanError out;
  out.n = static_cast<int>(values.size());
  if (values.empty()) return out;
  double sum = 0;
  for (double v : values) sum += v;
  out.mean = sum / static_cast<double>(values.size());
  if (values.size() < 2) return out;
  // Two-pass variance: the one-pass Σx² − n·mean² loses every digit when the spread is small
  // next to the mean, which is the usual case for packing fractions.
  double squares = 0;
  for (double v : values) squares += (v - out.mean) * (v - out.mean);
  out.std_dev = std::sqrt(squares / static_cast<double>(values.size() - 1));
  out.std_error = out.std_dev / std::sqrt(static_cast<double>(values.size()));
  return out;
}

namespace {

constexpr int kParameters = 3;
constexpr int kMinDistinctEpsilon = 4;
constexpr int kMaxIterations = 500;
// exp(b·x) with |x| ≤ 1 overflows near |b| = 709; long before that the data cannot be of this form.
constexpr double kMaxScaledRate = 200.0;

struct Problem {
  Eigen::VectorXd x;        // ε / s
  Eigen::VectorXd y;        // φ
  Eigen::VectorXd sqrt_w;   // √weight
};

Eigen::VectorXd weighted_residual(const Problem& pr, const Eigen::Vector3d& p) {
  const Eigen::ArrayXd e = (p[2] * pr.x.array()).exp();
  return (pr.sqrt_w.array() * (pr.y.array() - (p[0] - p[1] * e))).matrix();
}

// Jacobian of the weighted model √w·m with m = φmax − A·exp(b·x).
Eigen::MatrixXd weighted_jacobian(const Problem& pr, const Eigen::Vector3d& p) {
  const Eigen::Index n = pr.x.size();
  Eigen::MatrixXd jac(n, kParameters);
  const Eigen::ArrayXd e = (p[2] * pr.x.array()).exp();
  jac.col(0) = pr.sqrt_w;
  jac.col(1) = (-pr.sqrt_w.array() * e).matrix();
  jac.col(2) = (-pr.sqrt_w.array() * p[1] * pr.x.array() * e).matrix();
  return jac;
}

// For fixed b the model is linear in (φmax, A): a weighted straight-line fit of φ against
// u = exp(b·x), done with centred sums. Returns χ², or ∞ when u does not vary.
double profile_chi2(const Problem& pr, double b, Eigen::Vector3d& p) {
  const Eigen::ArrayXd w = pr.sqrt_w.array().square();
  const Eigen::ArrayXd u = (b * pr.x.array()).exp();
  const double w_sum = w.sum();
  const Eigen::ArrayXd du = u - (w * u).sum() / w_sum;
  const double mean_y = (w * pr.y.array()).sum() / w_sum;
  const Eigen::ArrayXd dy = pr.y.array() - mean_y;
  const double suu = (w * du * du).sum();
  if (!(suu > 1e-24 * (w * u * u).sum())) return std::numeric_limits<double>::infinity();
  const double slope = (w * du * dy).sum() / suu;  // φ ≈ mean_y + slope·(u − ū), slope = −A
  p = Eigen::Vector3d(mean_y - slope * (w * u).sum() / w_sum, -slope, b);
  return (w * (dy - slope * du).square()).sum();
}

// Starting point: the best b on a grid of profile fits. The profile χ²(b) can have a shallow
// second minimum of the other sign on noisy data, so both signs are scanned, from nearly linear
// (|b| = 0.01: the curve bends by 0.5 % over the range) to steep (|b| = 50).
bool grid_start(const Problem& pr, Eigen::Vector3d& start) {
  constexpr int steps = 240;
  const double lo = std::log(0.01), hi = std::log(50.0);
  double best = std::numeric_limits<double>::infinity();
  for (int sign : {1, -1}) {
    for (int k = 0; k <= steps; ++k) {
      const double b = sign * std::exp(lo + (hi - lo) * k / steps);
      Eigen::Vector3d p;
      const double chi2 = profile_chi2(pr, b, p);
      if (chi2 < best) {
        best = chi2;
        start = p;
      }
    }
  }
  return std::isfinite(best);
}

// Thin QR of an m×3 matrix (m ≥ 3) by classical Gram–Schmidt applied twice per column.
// Returns false when a column lies in the span of the previous ones (to rounding).
bool thin_qr(const Eigen::MatrixXd& a, Eigen::MatrixXd& q, Eigen::Matrix3d& r) {
  q = a;
  r.setZero();
  for (int k = 0; k < kParameters; ++k) {
    const double original = a.col(k).norm();
    for (int pass = 0; pass < 2; ++pass) {
      for (int j = 0; j < k; ++j) {
        const double c = q.col(j).dot(q.col(k));
        r(j, k) += c;
        q.col(k) -= c * q.col(j);
      }
    }
    const double norm = q.col(k).norm();
    if (!(norm > 1e-13 * original)) return false;
    r(k, k) = norm;
    q.col(k) /= norm;
  }
  return true;
}

// Jacobian factored as J = Q·R·D with D the column norms.
struct Factored {
  Eigen::Vector3d column_norm;
  Eigen::MatrixXd q;
  Eigen::Matrix3d r;
  bool full_rank = false;
};

// A condition number of the column-normalised Jacobian above this means the data do not fix
// the three parameters separately (their standard errors would be meaningless).
constexpr double kMaxCondition = 1e12;

Factored factor(const Eigen::MatrixXd& jac) {
  Factored out;
  out.column_norm = jac.colwise().norm().transpose();
  const double largest = out.column_norm.maxCoeff();
  if (!(largest > 0) || !(out.column_norm.minCoeff() > 1e-300)) return out;
  const Eigen::MatrixXd normalised = jac * out.column_norm.cwiseInverse().asDiagonal();
  if (!thin_qr(normalised, out.q, out.r)) return out;
  const Eigen::Matrix3d r_inv = out.r.triangularView<Eigen::Upper>().solve(Eigen::Matrix3d::Identity());
  out.full_rank = out.r.norm() * r_inv.norm() < kMaxCondition;
  return out;
}

// Step δ in unscaled parameters minimising ‖J·δ − r‖² + λ‖D·δ‖².
Eigen::Vector3d damped_step(const Factored& f, const Eigen::Vector3d& projected, double lambda) {
  Eigen::MatrixXd augmented = Eigen::MatrixXd::Zero(2 * kParameters, kParameters);
  augmented.topRows(kParameters) = f.r;
  augmented.bottomRows(kParameters) = std::sqrt(lambda) * Eigen::Matrix3d::Identity();
  Eigen::MatrixXd q;
  Eigen::Matrix3d r;
  thin_qr(augmented, q, r);  // full rank: the lower block is √λ·I with λ > 0
  const Eigen::Vector3d rhs = q.topRows(kParameters).transpose() * projected;
  const Eigen::Vector3d scaled = r.triangularView<Eigen::Upper>().solve(rhs);
  return scaled.cwiseQuotient(f.column_norm);
}

// ‖Qᵀr‖ at p, or ∞ where the Jacobian is rank-deficient.
double removable_at(const Problem& pr, const Eigen::Vector3d& p, const Eigen::VectorXd& r) {
  const Factored f = factor(weighted_jacobian(pr, p));
  if (!f.full_rank) return std::numeric_limits<double>::infinity();
  return (f.q.transpose() * r).norm();
}

struct SolveOutcome {
  bool converged = false;
  std::string failure;
  Eigen::Vector3d p;
  int iterations = 0;
};

SolveOutcome levenberg_marquardt(const Problem& pr, const Eigen::Vector3d& start) {
  SolveOutcome out;
  out.p = start;
  Eigen::VectorXd r = weighted_residual(pr, out.p);
  double chi2 = r.squaredNorm();
  // Residuals cannot be computed better than to rounding of φ itself; this is the floor below
  // which the gradient test is meaningless (exact data).
  const double data_norm = (pr.sqrt_w.array() * pr.y.array()).matrix().norm();
  const double rounding_floor = 1e-14 * data_norm;
  double lambda = 1e-3;

  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    out.iterations = iteration;
    const Factored f = factor(weighted_jacobian(pr, out.p));
    if (!f.full_rank) {
      out.failure = "parameters not determined by the data (Jacobian rank-deficient)";
      return out;
    }
    const Eigen::Vector3d projected = f.q.transpose() * r;
    // ‖Qᵀr‖ is the part of the residual the model can still remove to first order (the
    // Gauss–Newton decrease of χ² is its square): at the minimum it vanishes next to ‖r‖.
    const double removable = projected.norm();
    if (removable <= 1e-12 * std::sqrt(chi2) || removable <= rounding_floor) {
      out.converged = true;
      return out;
    }

    bool accepted = false;
    while (!accepted) {
      const Eigen::Vector3d trial = out.p + damped_step(f, projected, lambda);
      if (std::abs(trial[2]) > kMaxScaledRate) {
        lambda *= 10;
      } else {
        const Eigen::VectorXd r_trial = weighted_residual(pr, trial);
        const double chi2_trial = r_trial.squaredNorm();
        // Near the minimum χ² changes by less than its own rounding (a step of 1e-8 standard
        // errors moves χ² by 1e-16): there a step that does not raise χ² beyond rounding is
        // taken if it halves the first-order removable residual, which is computed without
        // cancellation and so still points the way.
        const bool lower = std::isfinite(chi2_trial) && chi2_trial < chi2;
        const bool level_but_closer =
            std::isfinite(chi2_trial) && !lower &&
            chi2_trial <= chi2 * (1 + 1e-12) + rounding_floor * rounding_floor &&
            removable_at(pr, trial, r_trial) < 0.5 * removable;
        if (lower || level_but_closer) {
          out.p = trial;
          r = r_trial;
          chi2 = chi2_trial;
          lambda = std::max(lambda / 10, 1e-12);
          accepted = true;
        } else {
          lambda *= 10;
        }
      }
      if (!accepted && lambda > 1e16) {
        // No step lowers χ² even when it is pure (tiny) gradient descent: we sit at a minimum
        // to rounding. Accept it only if the first-order test nearly holds, so a true stall
        // away from a minimum is still reported.
        if (removable <= 1e-6 * std::sqrt(chi2) || removable <= 1e3 * rounding_floor) {
          out.converged = true;
        } else {
          out.failure = "did not converge: no step lowers χ² (stalled)";
        }
        return out;
      }
    }
  }
  char buffer[160];
  std::snprintf(buffer, sizeof buffer,
                "did not converge in %d iterations (B·max|ε| reached %.3g: data not of the form "
                "φmax − A·exp(B·ε)?)",
                kMaxIterations, out.p[2]);
  out.failure = buffer;
  return out;
}

int count_distinct(std::vector<double> values, double tolerance) {
  std::sort(values.begin(), values.end());
  int distinct = 0;
  for (std::size_t i = 0; i < values.size(); ++i)
    if (i == 0 || values[i] - values[i - 1] > tolerance) ++distinct;
  return distinct;
}

}  // namespace

ExpFit fit_phi_of_epsilon(const std::vector<double>& epsilon, const std::vector<double>& phi,
                          const std::vector<double>& sigma) {
  ExpFit fit;
  if (epsilon.size() != phi.size()) {
    fit.message = "size mismatch: " + std::to_string(epsilon.size()) + " ε values, " +
                  std::to_string(phi.size()) + " φ values";
    return fit;
  }
  if (!sigma.empty() && sigma.size() != phi.size()) {
    fit.message = "size mismatch: " + std::to_string(phi.size()) + " φ values, " +
                  std::to_string(sigma.size()) + " σ values";
    return fit;
  }
  fit.points = static_cast<int>(phi.size());
  for (std::size_t i = 0; i < phi.size(); ++i) {
    if (!std::isfinite(epsilon[i]) || !std::isfinite(phi[i]) ||
        (!sigma.empty() && !std::isfinite(sigma[i]))) {
      fit.message = "non-finite input at point " + std::to_string(i) + " (NaN or infinity)";
      return fit;
    }
  }

  double scale = 0;
  for (double e : epsilon) scale = std::max(scale, std::abs(e));
  // Values that differ only by unit-conversion rounding are the same ε.
  fit.distinct_epsilon = count_distinct(epsilon, 1e-12 * scale);
  if (fit.distinct_epsilon < kMinDistinctEpsilon) {
    fit.message = "not enough points: " + std::to_string(fit.distinct_epsilon) +
                  " distinct ε values, need " + std::to_string(kMinDistinctEpsilon);
    return fit;
  }

  fit.weighted = !sigma.empty() && std::all_of(sigma.begin(), sigma.end(), [](double s) { return s > 0; });
  const Eigen::Index n = static_cast<Eigen::Index>(phi.size());
  Problem pr{Eigen::VectorXd(n), Eigen::VectorXd(n), Eigen::VectorXd::Ones(n)};
  for (Eigen::Index i = 0; i < n; ++i) {
    pr.x[i] = epsilon[static_cast<std::size_t>(i)] / scale;
    pr.y[i] = phi[static_cast<std::size_t>(i)];
    if (fit.weighted) pr.sqrt_w[i] = 1.0 / sigma[static_cast<std::size_t>(i)];
  }

  Eigen::Vector3d start;
  if (!grid_start(pr, start)) {
    fit.message = "no starting point: every trial B gave a singular linear problem";
    return fit;
  }
  const SolveOutcome solved = levenberg_marquardt(pr, start);
  fit.iterations = solved.iterations;
  if (!solved.converged) {
    fit.message = solved.failure;
    return fit;
  }

  const Eigen::VectorXd r = weighted_residual(pr, solved.p);
  const double chi2 = r.squaredNorm();
  const int dof = fit.points - kParameters;
  fit.chi2_per_dof = chi2 / dof;

  const Factored f = factor(weighted_jacobian(pr, solved.p));
  if (!f.full_rank) {
    fit.message = "parameters not determined by the data (Jacobian rank-deficient at the minimum)";
    return fit;
  }
  // (JᵀWJ)⁻¹ = D⁻¹ R⁻¹ R⁻ᵀ D⁻¹ for J = Q·R·D.
  const Eigen::Matrix3d r_inv = f.r.triangularView<Eigen::Upper>().solve(Eigen::Matrix3d::Identity());
  const Eigen::Vector3d d_inv = f.column_norm.cwiseInverse();
  Eigen::Matrix3d covariance = d_inv.asDiagonal() * (r_inv * r_inv.transpose()) * d_inv.asDiagonal();
  // Given σ are absolute error bars: the covariance is used as is, and chi2_per_dof tells
  // whether they were right. Without σ the weights are relative and the scatter itself
  // estimates the error: scale by χ²/ν.
  if (!fit.weighted) covariance *= fit.chi2_per_dof;

  fit.phi_max = solved.p[0];
  fit.A = solved.p[1];
  fit.B = solved.p[2] / scale;
  fit.phi_max_err = std::sqrt(covariance(0, 0));
  fit.A_err = std::sqrt(covariance(1, 1));
  fit.B_err = std::sqrt(covariance(2, 2)) / scale;

  const Eigen::ArrayXd w = pr.sqrt_w.array().square();
  const double mean_y = (w * pr.y.array()).sum() / w.sum();
  const double total = (w * (pr.y.array() - mean_y).square()).sum();
  fit.r_squared = total > 0 ? 1.0 - chi2 / total : 1.0;
  fit.ok = true;
  return fit;
}

}  // namespace granpack
