#include "aggregate.hpp"

namespace granpack::service {

std::vector<CellAggregate> aggregate_cells(const GridAxis& axis, const std::vector<CellPoint>& points) {
  std::vector<CellAggregate> cells;
  for (std::size_t d = 0; d < axis.distributions.size(); ++d) {
    for (std::size_t k = 0; k < axis.epsilon.size(); ++k) {
      std::vector<double> phi, z, phi0;
      CellAggregate c;
      for (const auto& p : points) {
        if (p.distribution_index == static_cast<int>(d) && p.epsilon_index == static_cast<int>(k)) {
          phi.push_back(p.phi_final);
          z.push_back(p.z_final);
          phi0.push_back(p.phi_initial);
          c.until_settled += p.until_settled ? 1 : 0;
          c.settled += p.until_settled && p.settled ? 1 : 0;
        }
      }
      c.distribution = axis.distributions[d];
      c.distribution_index = static_cast<int>(d);
      c.epsilon = axis.epsilon[k];
      c.epsilon_index = static_cast<int>(k);
      c.phi_final = mean_and_standard_error(phi);
      c.z_final = mean_and_standard_error(z);
      c.phi_initial = mean_and_standard_error(phi0);
      cells.push_back(c);
    }
  }
  return cells;
}

std::vector<FitRow> fit_distributions(const GridAxis& axis, const std::vector<CellPoint>& points) {
  std::vector<FitRow> fits;
  for (std::size_t d = 0; d < axis.distributions.size(); ++d) {
    std::vector<double> eps, phi;
    for (const auto& p : points) {
      if (p.distribution_index == static_cast<int>(d)) {
        eps.push_back(p.epsilon);
        phi.push_back(p.phi_final);
      }
    }
    const ExpFit f = fit_phi_of_epsilon(eps, phi, {});
    FitRow row;
    row.distribution = axis.distributions[d];
    row.distribution_index = static_cast<int>(d);
    row.ok = f.ok;
    row.message = f.message;
    row.points = f.points;
    row.distinct_epsilon = f.distinct_epsilon;
    row.weighted = f.weighted;
    row.phi_max = f.phi_max;
    row.phi_max_err = f.phi_max_err;
    row.a = f.A;
    row.a_err = f.A_err;
    row.b = f.B;
    row.b_err = f.B_err;
    row.r_squared = f.r_squared;
    row.chi2_per_dof = f.chi2_per_dof;
    fits.push_back(row);
  }
  return fits;
}

}  // namespace granpack::service
