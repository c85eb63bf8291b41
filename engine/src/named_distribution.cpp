// The paper's four radius distributions by name (paper §3, text after eq. 12; design.md §5.8).
#include <string>

#include "granpack/errors.hpp"
#include "granpack/scene.hpp"

namespace granpack {

SizeDistributionSpec named_distribution(const std::string& name, double r_min, double r_max) {
  SizeDistributionSpec spec;
  spec.name = name;
  spec.r_min = r_min;
  spec.r_max = r_max;
  if (name == "gaussian") {
    spec.kind = DistributionKind::Gaussian;
    spec.mean = 4.0e-6;
    spec.std_dev = 1.5e-6;
  } else if (name == "levy-I") {
    spec.kind = DistributionKind::Levy;
    spec.location = 0.05e-6;
    spec.scale = 0.5e-6;
  } else if (name == "levy-II") {
    spec.kind = DistributionKind::Levy;
    spec.location = 0.0;
    spec.scale = 2.0e-6;
  } else if (name == "uniform") {
    spec.kind = DistributionKind::Uniform;
  } else if (name == "levy") {
    // A custom Lévy: the caller supplies location and scale. Scale 0 is left as the marker
    // of "not given", which SizeDistribution rejects, naming size_distribution.scale.
    spec.kind = DistributionKind::Levy;
    spec.location = 0.0;
    spec.scale = 0.0;
  } else {
    throw InputError("size_distribution.type",
                     "unknown distribution '" + name + "'; allowed: gaussian, levy-I, levy-II, uniform, levy");
  }
  return spec;
}

}  // namespace granpack
