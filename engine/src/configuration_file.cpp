// Initial configurations from text files, checked line by line before any work.
#include "granpack/configuration_file.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "granpack/display_text.hpp"
#include "granpack/errors.hpp"
#include "granpack/input_file.hpp"
#include "granpack/sha256.hpp"
#include "granpack/units.hpp"

namespace granpack {
namespace {

std::string line_field(std::size_t line) { return "initial.path:" + std::to_string(line); }

bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

std::vector<std::string_view> split_tokens(std::string_view s) {
  std::vector<std::string_view> tokens;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && is_blank(s[i])) ++i;
    const std::size_t start = i;
    while (i < s.size() && !is_blank(s[i])) ++i;
    if (i > start) tokens.push_back(s.substr(start, i - start));
  }
  return tokens;
}

// A token as an error quotes it: at most 40 bytes, as printable ASCII.
std::string shown_token(std::string_view token) { return printable_ascii(token, 40); }

// Token `column` (1-based) of a line, times `factor` (see parse_scaled_number).
double parse_token(std::string_view token, double factor, std::size_t line, int column) {
  if (const auto x = parse_scaled_number(token, factor)) return *x;
  std::string_view digits = token;
  if (!digits.empty() && digits.front() == '+') digits.remove_prefix(1);
  double raw = 0;
  const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), raw);
  const bool number = ec != std::errc::invalid_argument && end == digits.data() + digits.size();
  throw InputError(line_field(line), "number " + std::to_string(column) + " '" + shown_token(token) + "' is " +
                                         (!number                                  ? "not a number"
                                          : ec == std::errc::result_out_of_range ? "beyond a double's range"
                                                                                 : "not finite"));
}

std::string vec_text(const Vec3& v) {
  return "(" + format_number(v.x()) + ", " + format_number(v.y()) + ", " + format_number(v.z()) + ")";
}

// Overlaps beyond the tolerance are refused, naming both lines (the first pair found).
void check_overlaps(const Packing& p, const std::vector<std::size_t>& lines, const Box& box) {
  const double tolerance = kConfigurationOverlapTolerance;
  for_each_overlapping_pair(p, box, [&](std::size_t i, std::size_t j, double dist) {
    const double ri = p.radius[i], rj = p.radius[j];
    const double contact = ri + rj;
    const double overlap = contact - dist;
    if (overlap <= tolerance * std::min(ri, rj)) return;
    const std::size_t first = std::min(lines[i], lines[j]), second = std::max(lines[i], lines[j]);
    const std::size_t a = lines[i] == first ? i : j, b = lines[i] == first ? j : i;
    throw InputError(line_field(second),
                     "sphere at " + vec_text(p.position[b]) + " m, radius " + format_number(p.radius[b]) +
                         " m overlaps the sphere of line " + std::to_string(first) + " at " +
                         vec_text(p.position[a]) + " m, radius " + format_number(p.radius[a]) + " m, by " +
                         format_number(overlap) + " m (centre distance " + format_number(dist) +
                         " m, radii sum " + format_number(contact) + " m)");
  });
}

// Where an extended XYZ file (as granpack's final.xyz, OVITO's and ASE's) keeps each
// quantity: the first token of an atom line of each, by its Properties name.
struct XyzColumns {
  int pos = -1, radius = -1, velo = -1, omega = -1;
  std::size_t tokens = 0;  // an atom line's
};

std::string lowercase(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// An extended XYZ comment line as its key=value pairs (keys lowercased; the first of a key
// kept): values quoted with "...", '...' or {...}, or up to the next blank; blanks around '='
// allowed; a key without '=' is a flag (empty value).
using XyzComment = std::map<std::string, std::string>;
XyzComment xyz_comment(std::string_view line) {
  XyzComment pairs;
  std::size_t at = 0;
  const auto skip_blanks = [&] {
    while (at < line.size() && is_blank(line[at])) ++at;
  };
  while (true) {
    skip_blanks();
    if (at >= line.size()) break;
    const std::size_t key_start = at;
    while (at < line.size() && !is_blank(line[at]) && line[at] != '=') ++at;
    const std::string key = lowercase(line.substr(key_start, at - key_start));
    skip_blanks();
    std::string value;
    if (at < line.size() && line[at] == '=') {
      ++at;
      skip_blanks();
      const char open = at < line.size() ? line[at] : ' ';
      const char close = open == '"' ? '"' : open == '\'' ? '\'' : open == '{' ? '}' : ' ';
      if (close != ' ') {
        const std::size_t end = line.find(close, ++at);
        value = line.substr(at, end == std::string_view::npos ? std::string_view::npos : end - at);
        at = end == std::string_view::npos ? line.size() : end + 1;
      } else {
        const std::size_t value_start = at;
        while (at < line.size() && !is_blank(line[at])) ++at;
        value = line.substr(value_start, at - value_start);
      }
    }
    if (!key.empty()) pairs.emplace(key, value);
  }
  return pairs;
}

std::optional<std::string> xyz_value(const XyzComment& c, const std::string& key) {
  const auto it = c.find(key);
  if (it == c.end()) return std::nullopt;
  return it->second;
}

// The error of a file read as extended XYZ because its first line is a lone count.
std::string as_xyz(const std::string& why) {
  return why + " (line 1 holds a lone count, so the file is read as extended XYZ)";
}

XyzColumns xyz_columns(const XyzComment& comment) {
  const auto properties = xyz_value(comment, "properties");
  if (!properties)
    throw InputError(line_field(2), as_xyz("an XYZ file's comment line has no Properties=...: granpack reads extended "
                                           "XYZ files, whose Properties name the columns (pos:R:3 and radius:R:1 at "
                                           "least)"));
  XyzColumns c;
  std::vector<std::string> parts;
  std::stringstream list(*properties);
  for (std::string part; std::getline(list, part, ':');) parts.push_back(part);
  if (parts.size() % 3 != 0)
    throw InputError(line_field(2), "Properties=" + shown_token(*properties) + " is not a list of name:type:columns triples");
  for (std::size_t k = 0; k < parts.size(); k += 3) {
    const std::string name = lowercase(parts[k]);
    int width = 0;
    const auto [end, ec] = std::from_chars(parts[k + 2].data(), parts[k + 2].data() + parts[k + 2].size(), width);
    if (ec != std::errc() || end != parts[k + 2].data() + parts[k + 2].size() || width < 1)
      throw InputError(line_field(2), "Properties=" + shown_token(*properties) + ": '" + shown_token(parts[k + 2]) + "' is not a column count");
    const int first = static_cast<int>(c.tokens);
    auto take = [&](int& column, int wanted) {
      if (width != wanted || lowercase(parts[k + 1]) != "r")
        throw InputError(line_field(2), "Properties=" + shown_token(*properties) + ": " + shown_token(parts[k]) + " should be R:" +
                                            std::to_string(wanted));
      column = first;
    };
    if (name == "pos") take(c.pos, 3);
    else if (name == "radius") take(c.radius, 1);
    else if (name == "velo") take(c.velo, 3);
    else if (name == "omega") take(c.omega, 3);
    c.tokens += static_cast<std::size_t>(width);
  }
  if (c.pos < 0 || c.radius < 0)
    throw InputError(line_field(2), "Properties=" + shown_token(*properties) + " names no " + (c.pos < 0 ? "pos:R:3" : "radius:R:1") +
                                        " column; granpack needs both");
  return c;
}

// An extended XYZ file's atom count: a count alone on its first line (none: not XYZ).
std::optional<std::size_t> xyz_atom_count(std::string_view contents) {
  const auto tokens = split_tokens(contents.substr(0, contents.find('\n')));
  if (tokens.size() != 1) return std::nullopt;
  std::size_t count = 0;
  const auto [end, ec] = std::from_chars(tokens[0].data(), tokens[0].data() + tokens[0].size(), count);
  if (ec != std::errc() || end != tokens[0].data() + tokens[0].size()) return std::nullopt;
  return count;
}

// `key`'s numbers (`count` of them, in the file's length unit), or none where the comment
// line does not have it.
std::optional<std::vector<double>> xyz_numbers(const XyzComment& comment, const std::string& key,
                                               const char* name, std::size_t count, double length_unit) {
  const auto text = xyz_value(comment, key);
  if (!text) return std::nullopt;
  const auto tokens = split_tokens(*text);
  std::vector<double> values;
  for (std::string_view t : tokens)
    if (const auto x = parse_scaled_number(t, length_unit)) values.push_back(*x);
  if (tokens.size() != count || values.size() != count)
    throw InputError(line_field(2), std::string(name) + "=\"" + shown_token(*text) + "\" is not " + std::to_string(count) + " numbers");
  return values;
}

// The box an extended XYZ file declares (Lattice="lx 0 0 0 ly 0 0 0 lz", in the file's
// length unit) must be the scene's: φ and z are measured in the scene's box. Its Origin (if
// any) is where the scene's box has 0: returned, to be taken off the positions.
Vec3 check_xyz_cell(const XyzComment& comment, const Box& box, double length_unit) {
  Vec3 origin = Vec3::Zero();
  if (const auto o = xyz_numbers(comment, "origin", "Origin", 3, length_unit)) origin = Vec3((*o)[0], (*o)[1], (*o)[2]);
  const auto m = xyz_numbers(comment, "lattice", "Lattice", 9, length_unit);
  if (!m) return origin;
  const double sides[3] = {box.lx, box.ly, box.lz};
  const auto& a = *m;
  bool same = a[1] == 0 && a[2] == 0 && a[3] == 0 && a[5] == 0 && a[6] == 0 && a[7] == 0;
  for (int d = 0; d < 3; ++d) same = same && std::fabs(a[4 * static_cast<std::size_t>(d)] - sides[d]) <= 1e-9 * sides[d];
  if (!same)
    throw InputError(line_field(2), "the file's box (Lattice=\"" + shown_token(*xyz_value(comment, "lattice")) +
                                        "\") is not the scene's, " + format_number(box.lx) + " x " +
                                        format_number(box.ly) + " x " + format_number(box.lz) +
                                        " m: use the scene that wrote it");
  return origin;
}

}  // namespace

bool is_lammps_data(const std::string& contents) {
  // The header is the first lines; a configuration's first line is a sphere or an XYZ count.
  std::istringstream in(contents.substr(0, 4096));
  bool atoms = false, x_bounds = false;
  for (std::string line; std::getline(in, line);) {
    const auto tokens = split_tokens(line);
    if (tokens.size() == 2 && tokens[1] == "atoms" &&
        std::all_of(tokens[0].begin(), tokens[0].end(), [](char c) { return c >= '0' && c <= '9'; }))
      atoms = true;
    if (tokens.size() == 4 && tokens[2] == "xlo" && tokens[3] == "xhi") x_bounds = true;
  }
  return atoms && x_bounds;
}

Packing read_configuration_file(const std::string& path, const Box& box, double length_unit, double velocity_unit,
                                const std::string& sha256, std::string* digest_of_contents) {
  if (!(length_unit > 0 && std::isfinite(length_unit)))
    throw InputError("initial.length_unit", format_number(length_unit) + " is outside the allowed range (0, inf) m");
  if (!(velocity_unit > 0 && std::isfinite(velocity_unit)))
    throw InputError("initial.velocity_unit", format_number(velocity_unit) + " is outside the allowed range (0, inf) m/s");
  std::string contents = read_input_file(path, "initial.path");
  if (!sha256.empty() || digest_of_contents) {
    const std::string digest = sha256_hex(contents);
    if (digest_of_contents) *digest_of_contents = digest;
    if (!sha256.empty() && digest != sha256)
      throw InputError("initial.sha256", "'" + path + "' has changed since this scene was written (its SHA-256 is " +
                                             digest + ", not " + sha256 +
                                             "): a sweep's runs keep to the file it was submitted with; submit it "
                                             "again to run the new file");
  }
  if (contents.rfind("\xEF\xBB\xBF", 0) == 0) contents.erase(0, 3);  // a UTF-8 byte-order mark
  if (is_lammps_data(contents)) throw InputError("initial.path", "'" + path + "' is a LAMMPS data file; " + kLammpsDataHint);
  std::istringstream in(contents);

  Packing p;
  std::vector<std::size_t> lines;  // the file line of each sphere
  bool with_motion = false;
  std::string text;
  std::size_t line = 0;
  const double tolerance = kConfigurationOverlapTolerance;
  // Extended XYZ: line 1 the count, line 2 the comment naming the columns; a file that
  // declares units=SI(...) is in m and m/s whatever the scene's units for plain files.
  std::optional<XyzColumns> xyz;
  std::size_t xyz_count = 0;
  Vec3 origin = Vec3::Zero();  // an XYZ file's Origin: where the scene's box has 0
  if (const auto count = xyz_atom_count(contents)) {
    std::string count_line, comment_line;
    std::getline(in, count_line);
    xyz_count = *count;
    if (!std::getline(in, comment_line))
      throw InputError(line_field(1), as_xyz("the file ends before an XYZ file's comment line"));
    line = 2;
    const XyzComment comment = xyz_comment(comment_line);
    xyz = xyz_columns(comment);
    if (const auto units = xyz_value(comment, "units"); units && (*units == "SI" || units->rfind("SI(", 0) == 0))
      length_unit = velocity_unit = 1.0;
    origin = check_xyz_cell(comment, box, length_unit);
  }
  // XYZ: where each number of a plain line (x y z r [v, ω]) is on an atom line (0-based;
  // -1: not in the file, read as 0).
  std::vector<int> file_column;
  if (xyz) {
    for (int k = 0; k < 3; ++k) file_column.push_back(xyz->pos + k);
    file_column.push_back(xyz->radius);
    if (xyz->velo >= 0 || xyz->omega >= 0)
      for (int column : {xyz->velo, xyz->omega})
        for (int k = 0; k < 3; ++k) file_column.push_back(column >= 0 ? column + k : -1);
  }
  std::vector<std::string_view> tokens;
  while (std::getline(in, text)) {
    ++line;
    std::string_view content(text);
    if (xyz) {
      const auto all = split_tokens(content);
      if (all.empty()) continue;
      if (p.size() == xyz_count)
        throw InputError(line_field(line), "is past the " + std::to_string(xyz_count) +
                                               " atoms the XYZ file's first line counts (only one frame is read)");
      if (all.size() != xyz->tokens)
        throw InputError(line_field(line), "has " + std::to_string(all.size()) + " columns; the XYZ file's Properties "
                                               "name " + std::to_string(xyz->tokens));
      tokens.clear();
      for (int column : file_column) tokens.push_back(column >= 0 ? all[static_cast<std::size_t>(column)] : "0");
    } else {
      if (const auto hash = content.find('#'); hash != std::string_view::npos) content = content.substr(0, hash);
      tokens = split_tokens(content);
      if (tokens.empty()) continue;
    }
    if (tokens.size() != 4 && tokens.size() != 10)
      throw InputError(line_field(line), "has " + std::to_string(tokens.size()) +
                                             " numbers; expected 4 (x y z r) or 10 (x y z r vx vy vz wx wy wz)");
    // Positions and radii in m, velocities in m/s, spins as written (rad/s).
    double v[10] = {};
    for (std::size_t k = 0; k < tokens.size(); ++k) {
      const double factor = k < 4 ? length_unit : k < 7 ? velocity_unit : 1.0;
      v[k] = parse_token(tokens[k], factor, line, xyz ? file_column[k] + 1 : static_cast<int>(k) + 1);
    }
    const Vec3 x = Vec3(v[0], v[1], v[2]) - origin;
    const double r = v[3];
    if (!(r > 0)) throw InputError(line_field(line), "radius " + shown_token(tokens[3]) + " is not positive");
    const double sides[3] = {box.lx, box.ly, box.lz};
    const char* axes[3] = {"x", "y", "z"};
    for (int a = 0; a < 3; ++a) {
      const double slack = tolerance * r;
      if (x[a] - r < -slack || x[a] + r > sides[a] + slack)
        throw InputError(line_field(line), "sphere at " + vec_text(x) + " m, radius " + format_number(r) +
                                               " m is outside the box: it spans " + axes[a] + " = [" +
                                               format_number(x[a] - r) + ", " + format_number(x[a] + r) +
                                               "] m, the box [0, " + format_number(sides[a]) + "] m");
    }
    p.position.push_back(x);
    p.radius.push_back(r);
    lines.push_back(line);
    if (tokens.size() == 10) {
      if (!with_motion) {
        p.velocity.assign(p.size() - 1, Vec3::Zero());
        p.spin.assign(p.size() - 1, Vec3::Zero());
        with_motion = true;
      }
      p.velocity.emplace_back(v[4], v[5], v[6]);
      p.spin.emplace_back(v[7], v[8], v[9]);
    } else if (with_motion) {
      p.velocity.push_back(Vec3::Zero());
      p.spin.push_back(Vec3::Zero());
    }
  }
  if (p.size() == 0) throw InputError("initial.path", "'" + path + "' holds no spheres");
  if (xyz && p.size() != xyz_count)
    throw InputError("initial.path", "'" + path + "' counts " + std::to_string(xyz_count) + " atoms on its first line " +
                                         "and holds " + std::to_string(p.size()));
  check_overlaps(p, lines, box);
  return p;
}

}  // namespace granpack
