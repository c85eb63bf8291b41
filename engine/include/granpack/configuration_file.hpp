#pragma once
// Initial configurations from a text file: one sphere a line, "x y z r [vx vy vz wx wy wz]";
// '#' starts a comment; blank lines are skipped.
#include <string>
#include "granpack/packing.hpp"
#include "granpack/scene.hpp"

namespace granpack {

// Overlaps (and reaches past a wall) up to this fraction of the smaller radius are accepted,
// so a bed written out by a run can be read back: its contacts are compressed by ~1e-5 R
// (Y = 1e8 Pa) to ~5e-3 R (Y = 1e5 Pa with aJ cohesion). Files with wrong units, repeated
// lines or badly generated positions overlap far more; anything deeper is an error.
inline constexpr double kConfigurationOverlapTolerance = 1e-2;

// Reads and checks a configuration: every sphere inside the box, no two overlapping, every
// line well formed. Throws InputError with field "initial.path:LINE" (the 1-based line; for an
// overlap, the later of the two lines, the message naming the earlier), or "initial.path" for
// a file that cannot be read or holds no sphere. Fields are separated by blanks; a line has
// 4 numbers (x y z r) or 10 (x y z r vx vy vz wx wy wz). length_unit converts positions and
// radii to m, velocity_unit velocities to m/s; spins are rad/s. Velocities and spins stay
// empty when no line has them, and are zero for 4-number lines in a file that has some.
Packing read_configuration_file(const std::string& path, const Box& box, double length_unit = 1.0,
                                double velocity_unit = 1.0);

}  // namespace granpack
