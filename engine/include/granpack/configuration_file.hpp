#pragma once
// Initial configurations from a text file: one sphere a line, "x y z r [vx vy vz wx wy wz]";
// '#' starts a comment; blank lines are skipped. Or extended XYZ (a run's final.xyz, OVITO's):
// the atom count alone on line 1, a comment line whose Properties name the columns
// (pos:R:3 and radius:R:1 at least; velo:R:3 and omega:R:3 read where present).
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
// An XYZ file that declares units=SI(...) is read in m and m/s whatever the units asked for;
// one whose Lattice is not the box is refused (field "initial.path:2"), as is an atom count
// other than its first line's.
Packing read_configuration_file(const std::string& path, const Box& box, double length_unit = 1.0,
                                double velocity_unit = 1.0);

}  // namespace granpack
