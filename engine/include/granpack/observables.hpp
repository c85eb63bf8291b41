#pragma once
// Observables of a packing (design.md §5.9–5.11). Only computed at sampling steps.
#include <vector>
#include "granpack/packing.hpp"
#include "granpack/scene.hpp"

namespace granpack {

struct RdfResult {
  std::vector<double> r;           // shell centres [m]
  std::vector<double> g_paper;     // eqs. 14–15: normalised so that Σ g = 1 over the shells
  std::vector<double> g_ideal;     // conventional g(r), → 1 for an ideal gas
};

}  // namespace granpack
