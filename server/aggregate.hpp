#pragma once
// Ensemble figures of a sweep from its done runs: per (distribution, ε) the mean and
// standard error over realizations, per distribution the fit φ(ε) = φmax − A·exp(B·ε).
#include <string>
#include <vector>

#include "granpack/fit.hpp"
#include "store.hpp"

namespace granpack::service {

struct GridAxis {
  std::vector<std::string> distributions;  // by distribution_index
  std::vector<double> epsilon;             // [J] by epsilon_index
};

struct CellAggregate {
  std::string distribution;
  int distribution_index = 0;
  double epsilon = 0;
  int epsilon_index = 0;
  MeanError phi_final, z_final, phi_initial;
  int until_settled = 0;  // of the phi_final.n runs, those with a settle criterion
  int settled = 0;        // of those, the ones that met it
};

std::vector<CellAggregate> aggregate_cells(const GridAxis& axis, const std::vector<CellPoint>& points);

// One fit per distribution over every done realization (several points per ε), unweighted:
// the parameter errors then come from the realizations' own scatter, which a per-cell
// standard error of two or three realizations would estimate poorly.
std::vector<FitRow> fit_distributions(const GridAxis& axis, const std::vector<CellPoint>& points);

}  // namespace granpack::service
