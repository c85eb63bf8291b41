#pragma once
// Physical quantities in input files. A JSON number is SI; a string "<number> <unit>" carries
// its own unit ("7 um", "0.05 us", "5 aJ"). This is the one place that knows unit names, so
// scene files, sweep files and the CLI all accept the same spellings.
//
// Units by dimension ("µ" may be written u, µ (U+00B5) or μ (U+03BC); "3" and "2" may be
// written ^3 / ³ and ^2 / ²):
//   length        m, mm, um, nm
//   time          s, ms, us, ns
//   energy        J, uJ, nJ, pJ, fJ, aJ, zJ
//   pressure      Pa, kPa, MPa, GPa, N/m2
//   density       kg/m3, g/cm3
//   acceleration  m/s2
//   velocity      m/s, mm/s, um/s
#include <optional>
#include <string>
#include <string_view>
#include <vector>
#include <nlohmann/json.hpp>

namespace granpack {

enum class Dimension { Length, Time, Energy, Pressure, Density, Acceleration, Velocity };

// "length", "time", ... as used in messages.
const char* dimension_name(Dimension d);
// The SI unit of a dimension: "m", "s", "J", "Pa", "kg/m3", "m/s2", "m/s".
const char* si_unit(Dimension d);
// The accepted unit names of a dimension in their plain spelling ("m", "mm", "um", "nm").
std::vector<std::string> unit_names(Dimension d);

// SI value of one `unit` of dimension `d`; nullopt when `unit` is not a unit of `d`.
std::optional<double> unit_factor(std::string_view unit, Dimension d);
// The dimension `unit` belongs to, if any.
std::optional<Dimension> unit_dimension(std::string_view unit);

// Parses "<number> <unit>" (the space is optional; surrounding blanks are ignored) into SI.
// The result is the double nearest the decimal value in SI: "0.05 us" gives exactly 0.05e-6.
// Throws InputError(field, ...) quoting `text` when the number is missing, malformed or not
// finite ("nan", "inf um"), the unit is missing or unknown, or the unit is of another dimension.
double parse_quantity_text(std::string_view text, Dimension d, const std::string& field);

// A JSON number (taken as SI) or a quantity string as above. Anything else (object, array,
// boolean, null) and non-finite numbers are an InputError naming `field`.
double parse_quantity(const nlohmann::json& value, Dimension d, const std::string& field);

// A dimensionless finite JSON number; a string is an InputError (it would need a unit).
double parse_number(const nlohmann::json& value, const std::string& field);
// A value as error messages show it: "null", or its type and JSON text (cut short when long).
std::string described_value(const nlohmann::json& value);

// A plain decimal number (as std::from_chars reads it, an optional leading '+') times
// `factor`. When factor is a power of ten the decimal exponent is shifted instead, so "33"
// in micrometres gives exactly 33e-6. nullopt when `text` is not entirely a finite number or
// the result is not finite.
std::optional<double> parse_scaled_number(std::string_view text, double factor);

// The shortest decimal text that reads back as the same double ("0.7", "1e-06", "-inf").
std::string format_number(double x);
// x to `digits` significant digits, as printf's %g gives it ("3.26e-07", "1e+05"): the
// figures a message rounds.
std::string format_rounded(double x, int digits = 3);

// How a value was given, for messages: a string verbatim with its SI value beside it
// ("10 um (= 1e-05 m)"), a number with the SI unit ("1e-05 m"), or the JSON text otherwise.
std::string describe_quantity(const nlohmann::json& given, double si, Dimension d);

}  // namespace granpack
