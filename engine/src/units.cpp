#include "granpack/units.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <utility>

#include "granpack/errors.hpp"

namespace granpack {
namespace {

struct UnitEntry {
  const char* name;
  Dimension dimension;
  int exponent;  // one unit is 10^exponent SI units
};

// Plain (ASCII) spellings only; micro signs and superscripts are folded to these first.
// Every factor is a power of ten, so "0.05 us" can be read as the decimal 0.05e-6 itself and
// gives the same double as the SI number written out.
constexpr std::array<UnitEntry, 26> kUnits{{
    {"m", Dimension::Length, 0},
    {"mm", Dimension::Length, -3},
    {"um", Dimension::Length, -6},
    {"nm", Dimension::Length, -9},
    {"s", Dimension::Time, 0},
    {"ms", Dimension::Time, -3},
    {"us", Dimension::Time, -6},
    {"ns", Dimension::Time, -9},
    {"J", Dimension::Energy, 0},
    {"uJ", Dimension::Energy, -6},
    {"nJ", Dimension::Energy, -9},
    {"pJ", Dimension::Energy, -12},
    {"fJ", Dimension::Energy, -15},
    {"aJ", Dimension::Energy, -18},
    {"zJ", Dimension::Energy, -21},
    {"Pa", Dimension::Pressure, 0},
    {"kPa", Dimension::Pressure, 3},
    {"MPa", Dimension::Pressure, 6},
    {"GPa", Dimension::Pressure, 9},
    {"N/m2", Dimension::Pressure, 0},
    {"kg/m3", Dimension::Density, 0},
    {"g/cm3", Dimension::Density, 3},
    {"m/s2", Dimension::Acceleration, 0},
    {"m/s", Dimension::Velocity, 0},
    {"mm/s", Dimension::Velocity, -3},
    {"um/s", Dimension::Velocity, -6},
}};

// "µm", "μm" -> "um"; "m³", "m^3" -> "m3"; "m/s²", "m/s^2" -> "m/s2".
std::string fold_unit(std::string_view unit) {
  static constexpr std::array<std::pair<std::string_view, char>, 6> kFolds{{
      {"\xC2\xB5", 'u'},  // MICRO SIGN
      {"\xCE\xBC", 'u'},  // GREEK SMALL LETTER MU
      {"\xC2\xB3", '3'},  // SUPERSCRIPT THREE
      {"\xC2\xB2", '2'},  // SUPERSCRIPT TWO
      {"^3", '3'},
      {"^2", '2'},
  }};
  std::string out;
  out.reserve(unit.size());
  while (!unit.empty()) {
    bool folded = false;
    for (const auto& [from, to] : kFolds) {
      if (unit.substr(0, from.size()) == from) {
        out.push_back(to);
        unit.remove_prefix(from.size());
        folded = true;
        break;
      }
    }
    if (!folded) {
      out.push_back(unit.front());
      unit.remove_prefix(1);
    }
  }
  return out;
}

const UnitEntry* find_unit(std::string_view unit) {
  const std::string folded = fold_unit(unit);
  for (const auto& e : kUnits)
    if (folded == e.name) return &e;
  return nullptr;
}

std::string unit_list(Dimension d) {
  std::string out;
  for (const auto& name : unit_names(d)) {
    if (!out.empty()) out += ", ";
    out += name;
  }
  return out;
}

bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_blank(s.back())) s.remove_suffix(1);
  return s;
}

std::string quoted(std::string_view s) { return "'" + std::string(s) + "'"; }

constexpr int kMinExponent = -30, kMaxExponent = 30;

// 10^k correctly rounded (std::pow need not be), for k in [kMinExponent, kMaxExponent].
double power_of_ten(int k) {
  static const std::array<double, kMaxExponent - kMinExponent + 1> table = [] {
    std::array<double, kMaxExponent - kMinExponent + 1> t{};
    for (int e = kMinExponent; e <= kMaxExponent; ++e) {
      const std::string text = "1e" + std::to_string(e);
      std::from_chars(text.data(), text.data() + text.size(), t[static_cast<std::size_t>(e - kMinExponent)]);
    }
    return t;
  }();
  return table[static_cast<std::size_t>(k - kMinExponent)];
}

std::optional<int> decimal_exponent(double factor) {
  for (int k = kMinExponent; k <= kMaxExponent; ++k)
    if (factor == power_of_ten(k)) return k;
  return std::nullopt;
}

// The decimal number `number` (as from_chars accepts it) times 10^k, rounded once.
std::optional<double> scaled_decimal(std::string_view number, int k) {
  std::string_view mantissa = number;
  long exponent = 0;
  if (const auto e = number.find_first_of("eE"); e != std::string_view::npos) {
    mantissa = number.substr(0, e);
    std::string_view exp_text = number.substr(e + 1);
    if (!exp_text.empty() && exp_text.front() == '+') exp_text.remove_prefix(1);
    const auto [end, ec] = std::from_chars(exp_text.data(), exp_text.data() + exp_text.size(), exponent);
    if (ec != std::errc() || end != exp_text.data() + exp_text.size()) return std::nullopt;
  }
  // A stack buffer for the usual short numbers (a configuration file has millions of them).
  char small[64];
  std::string large;
  char* begin = small;
  std::size_t room = sizeof small;
  if (mantissa.size() + 24 > room) {
    large.resize(mantissa.size() + 24);
    begin = large.data();
    room = large.size();
  }
  std::copy(mantissa.begin(), mantissa.end(), begin);
  char* p = begin + mantissa.size();
  *p++ = 'e';
  p = std::to_chars(p, begin + room, exponent + k).ptr;
  double x = 0;
  const auto [end, ec] = std::from_chars(begin, p, x);
  if (ec != std::errc() || end != p || !std::isfinite(x)) return std::nullopt;
  return x;
}

}  // namespace

const char* dimension_name(Dimension d) {
  switch (d) {
    case Dimension::Length: return "length";
    case Dimension::Time: return "time";
    case Dimension::Energy: return "energy";
    case Dimension::Pressure: return "pressure";
    case Dimension::Density: return "density";
    case Dimension::Acceleration: return "acceleration";
    case Dimension::Velocity: return "velocity";
  }
  return "?";
}

const char* si_unit(Dimension d) {
  switch (d) {
    case Dimension::Length: return "m";
    case Dimension::Time: return "s";
    case Dimension::Energy: return "J";
    case Dimension::Pressure: return "Pa";
    case Dimension::Density: return "kg/m3";
    case Dimension::Acceleration: return "m/s2";
    case Dimension::Velocity: return "m/s";
  }
  return "?";
}

std::vector<std::string> unit_names(Dimension d) {
  std::vector<std::string> names;
  for (const auto& e : kUnits)
    if (e.dimension == d) names.emplace_back(e.name);
  return names;
}

std::optional<double> unit_factor(std::string_view unit, Dimension d) {
  const UnitEntry* e = find_unit(unit);
  if (e == nullptr || e->dimension != d) return std::nullopt;
  return power_of_ten(e->exponent);
}

std::optional<Dimension> unit_dimension(std::string_view unit) {
  const UnitEntry* e = find_unit(unit);
  if (e == nullptr) return std::nullopt;
  return e->dimension;
}

// "a length", "an energy".
std::string with_article(const char* noun) {
  return std::string(std::string_view("aeiou").find(noun[0]) != std::string_view::npos ? "an " : "a ") + noun;
}

std::string described_value(const nlohmann::json& value) {
  if (value.is_null()) return "null";
  std::string text = value.dump();
  if (text.size() > 80) text = text.substr(0, 77) + "...";
  return std::string(value.type_name()) + " " + text;
}

double parse_quantity_text(std::string_view text, Dimension d, const std::string& field) {
  const std::string_view body = trim(text);
  const std::string expected = with_article(dimension_name(d)) + " such as '1.5 " +
                               unit_names(d).front() + "' (units: " + unit_list(d) +
                               "), or a plain number in " + si_unit(d);
  std::string_view number_part = body;
  if (!number_part.empty() && number_part.front() == '+') number_part.remove_prefix(1);
  double value = 0;
  const auto [end, ec] = std::from_chars(number_part.data(), number_part.data() + number_part.size(), value);
  if (ec == std::errc::result_out_of_range)
    throw InputError(field, quoted(text) + " is beyond a double's range (a magnitude above ~1.8e308, or not zero and "
                                           "below ~4.9e-324); expected " + expected);
  if (ec != std::errc() || end == number_part.data())
    throw InputError(field, quoted(text) + " does not start with a number; expected " + expected);
  if (!std::isfinite(value))
    throw InputError(field, quoted(text) + " is not a finite number; expected " + expected);
  const std::string_view unit = trim(std::string_view(end, number_part.data() + number_part.size() - end));
  if (unit.empty()) throw InputError(field, quoted(text) + " has no unit; expected " + expected);
  const UnitEntry* e = find_unit(unit);
  if (e == nullptr) throw InputError(field, quoted(text) + ": unknown unit " + quoted(unit) + "; expected " + expected);
  if (e->dimension != d)
    throw InputError(field, quoted(text) + " is a " + dimension_name(e->dimension) + ", not a " +
                                dimension_name(d) + "; expected " + expected);
  const auto si = scaled_decimal(std::string_view(number_part.data(), static_cast<std::size_t>(end - number_part.data())),
                                 e->exponent);
  if (!si) throw InputError(field, quoted(text) + " is out of the range of a double in " + si_unit(d));
  return *si;
}

double parse_quantity(const nlohmann::json& value, Dimension d, const std::string& field) {
  if (value.is_string()) return parse_quantity_text(value.get_ref<const std::string&>(), d, field);
  if (value.is_number()) {
    const double x = value.get<double>();
    if (!std::isfinite(x)) throw InputError(field, format_number(x) + " is not a finite number");
    return x;
  }
  throw InputError(field, "expected " + with_article(dimension_name(d)) + " (a number in " + si_unit(d) +
                              " or a string such as '1.5 " + unit_names(d).front() + "'), got " +
                              described_value(value));
}

double parse_number(const nlohmann::json& value, const std::string& field) {
  if (value.is_number()) {
    const double x = value.get<double>();
    if (!std::isfinite(x)) throw InputError(field, format_number(x) + " is not a finite number");
    return x;
  }
  throw InputError(field, "expected a plain number, got " + described_value(value));
}

std::optional<double> parse_scaled_number(std::string_view text, double factor) {
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  double x = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), x);
  if (ec != std::errc() || end != text.data() + text.size() || end == text.data() || !std::isfinite(x))
    return std::nullopt;
  if (const auto k = decimal_exponent(factor)) return scaled_decimal(text, *k);
  const double scaled = x * factor;
  if (!std::isfinite(scaled)) return std::nullopt;
  return scaled;
}

std::string format_number(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, x);
  if (ec != std::errc()) return "?";
  return std::string(buf, end);
}

std::string format_rounded(double x, int digits) {
  char buf[64];
  const int length = std::snprintf(buf, sizeof buf, "%.*g", digits, x);
  return length > 0 ? std::string(buf, static_cast<std::size_t>(std::min<int>(length, sizeof buf - 1))) : "?";
}

std::string describe_quantity(const nlohmann::json& given, double si, Dimension d) {
  const std::string si_text = format_number(si) + " " + si_unit(d);
  if (given.is_string()) return given.get_ref<const std::string&>() + " (= " + si_text + ")";
  if (given.is_number()) return si_text;
  return given.dump();
}

}  // namespace granpack
