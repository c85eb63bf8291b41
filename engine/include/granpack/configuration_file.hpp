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
// so that any bed a run writes out can be read back: a run stops at this overlap (the step's
// blow-up limit, simulation.cpp), and cohesion presses settled contacts deep (at Y = 1e5 Pa
// ~1e-3 R without it, 0.9 % of R at 25 aJ, 1.5 % at 50 aJ, 2.3 % at 100 aJ). Files with wrong
// units, repeated lines or badly generated positions overlap far more; anything deeper is an
// error.
inline constexpr double kConfigurationOverlapTolerance = 0.10;

// Reads and checks a configuration: every sphere inside the box, no two overlapping, every
// line well formed. Throws InputError with field "initial.path:LINE" (the 1-based line; for an
// overlap, the later of the two lines, the message naming the earlier), or "initial.path" for
// a file that cannot be read or holds no sphere. Fields are separated by blanks; a line has
// 4 numbers (x y z r) or 10 (x y z r vx vy vz wx wy wz). length_unit converts positions and
// radii to m, velocity_unit velocities to m/s; spins are rad/s. Velocities and spins stay
// empty when no line has them, and are zero for 4-number lines in a file that has some.
// An XYZ file that declares units=SI(...) is read in m and m/s whatever the units asked for;
// its Origin is taken off the positions; one whose Lattice is not the box is refused (field
// "initial.path:2"), as is an atom count other than its first line's (one frame is read).
// With `sha256` given, the contents must have that SHA-256 (InputError "initial.sha256"
// otherwise: the file has changed since a scene pinned it). With `digest` given, it is set to
// the SHA-256 of the bytes read, those the packing returned is of.
// A LAMMPS data file (granpack writes one, final.data, for the peers) is refused as such,
// naming the file to give instead.
Packing read_configuration_file(const std::string& path, const Box& box, double length_unit = 1.0,
                                double velocity_unit = 1.0, const std::string& sha256 = "",
                                std::string* digest = nullptr);

// Whether `contents` is a LAMMPS data file: a header line "N atoms" and one ending "xlo xhi".
bool is_lammps_data(const std::string& contents);

// What to give instead of a LAMMPS data file, for messages.
inline constexpr const char* kLammpsDataHint =
    "granpack writes LAMMPS data files (final.data) for LAMMPS and LIGGGHTS but reads x y z r lines or "
    "extended XYZ: a run's final.xyz holds the same packing";

}  // namespace granpack
