#pragma once
// Initial configurations from a text file: one sphere a line, "x y z r [vx vy vz wx wy wz]";
// '#' starts a comment; blank lines are skipped.
#include <string>
#include "granpack/packing.hpp"
#include "granpack/scene.hpp"

namespace granpack {

// Reads and checks a configuration: every sphere inside the box, no two overlapping, every
// line well formed. Throws InputError with field "initial.path:LINE" (the 1-based line).
// length_unit / velocity_unit convert the file's numbers to SI.
Packing read_configuration_file(const std::string& path, const Box& box, double length_unit = 1.0,
                                double velocity_unit = 1.0);

}  // namespace granpack
