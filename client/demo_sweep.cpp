#include "demo_sweep.hpp"

namespace granpack::cli {

const char* embedded_demo_sweep() {
  return R"SWEEP({
  "name": "demo",
  "scene": {
    "preset": "paper-fast",
    "n": 150,
    "box": {"lx": "30 um", "ly": "30 um", "lz": "40 um"}
  },
  "grid": {
    "distributions": ["gaussian", "uniform"],
    "epsilon": ["0 aJ", "2 aJ", "5 aJ", "10 aJ"],
    "realizations": 2
  },
  "seed": 2024,
  "run": {"until_settled": {"max_time": "6 ms"}},
  "max_attempts": 3
}
)SWEEP";
}

}  // namespace granpack::cli
