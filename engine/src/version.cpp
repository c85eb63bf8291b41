#include "granpack/simulation.hpp"

namespace granpack {
const char* engine_version() { return GRANPACK_VERSION; }
}  // namespace granpack
