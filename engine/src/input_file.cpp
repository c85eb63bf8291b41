#include "granpack/input_file.hpp"

#include <array>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <unordered_set>
#include <utility>
#include <vector>

#include "granpack/display_text.hpp"
#include "granpack/errors.hpp"

namespace granpack {

std::ifstream open_input_file(const std::string& path, const std::string& field, std::ios::openmode mode) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (std::filesystem::is_directory(status)) throw InputError(field, "'" + path + "' is a directory, not a file");
  // A device or a pipe: /dev/zero would be read until memory runs out, and a pipe is read
  // twice (a scene's initial configuration is checked when the scene is read, and loaded
  // when it runs).
  if (std::filesystem::exists(status) && !std::filesystem::is_regular_file(status))
    throw InputError(field, "'" + path + "' is not a regular file");
  errno = 0;
  std::ifstream in(path, mode | std::ios::in);
  if (!in) {
    const int reason = errno;
    throw InputError(field, "cannot open '" + path + "'" + (reason != 0 ? ": " + std::string(std::strerror(reason)) : ""));
  }
  return in;
}

std::string resolve_input_path(const std::string& path, const std::string& base_dir) {
  std::filesystem::path p(path);
  if (p.is_relative()) p = std::filesystem::path(base_dir.empty() ? "." : base_dir) / p;
  std::error_code ec;
  const std::filesystem::path resolved = std::filesystem::weakly_canonical(std::filesystem::absolute(p), ec);
  return (ec ? std::filesystem::absolute(p).lexically_normal() : resolved).string();
}

std::string read_input_file(const std::string& path, const std::string& field) {
  std::ifstream in = open_input_file(path, field, std::ios::binary);
  std::string text;
  std::array<char, 1 << 16> chunk;
  // istream::read turns an exception from the stream buffer into badbit.
  do {
    in.read(chunk.data(), static_cast<std::streamsize>(chunk.size()));
    text.append(chunk.data(), static_cast<std::size_t>(in.gcount()));
  } while (in);
  if (in.bad()) throw InputError(field, "error while reading '" + path + "'");
  return text;
}

nlohmann::json parse_json_text(const std::string& text, const std::string& field, const std::string& what) {
  using nlohmann::json;
  // Per open container: an object's keys so far and its last, an array's elements so far.
  // The library keeps the last of a repeated key, so {"n": 100, ..., "n": 5000} would run
  // 5000 spheres without a word.
  struct Open {
    bool array = false;
    std::unordered_set<std::string> keys;
    std::string last;
    std::size_t elements = 0;
  };
  std::vector<Open> open;
  const json::parser_callback_t checked = [&](int depth, json::parse_event_t event, json& parsed) {
    using E = json::parse_event_t;
    // `depth` is that of the container being opened's parent: the top level opens at 0.
    if (depth >= kMaxJsonDepth && (event == E::object_start || event == E::array_start))
      throw InputError(field, what + " nests objects or arrays deeper than " + std::to_string(kMaxJsonDepth) + " levels");
    if ((event == E::object_start || event == E::array_start || event == E::value) && !open.empty() && open.back().array)
      ++open.back().elements;
    if (event == E::object_start || event == E::array_start) open.push_back(Open{event == E::array_start, {}, {}, 0});
    if ((event == E::object_end || event == E::array_end) && !open.empty()) open.pop_back();
    if (event == E::key && !open.empty() && parsed.is_string()) {
      Open& o = open.back();
      o.last = parsed.get<std::string>();
      if (!o.keys.insert(o.last).second) {
        std::string at;  // as grid.distributions[1].label
        // Appended piece by piece: `"[" + std::to_string(…)` here draws GCC 12's false -Wrestrict.
        for (const Open& c : open) {
          if (c.array) {
            at += '[';
            at += std::to_string(c.elements - 1);
            at += ']';
          } else {
            if (!at.empty()) at += '.';
            at += c.last;
          }
        }
        throw InputError(field, what + " gives \"" + printable_ascii(at) + "\" twice; a key may appear once in an object");
      }
    }
    return true;
  };
  try {
    return json::parse(text, checked);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number like 1e400
    std::string reason = e.what();
    if (reason.rfind("[json.exception.", 0) == 0 && reason.find("] ") != std::string::npos)
      reason.erase(0, reason.find("] ") + 2);
    // The library quotes the offending bytes, which need not be text.
    throw InputError(field, what + " is not valid JSON: " + printable_ascii(reason));
  }
}

nlohmann::json read_json_input_file(const std::string& path, const std::string& field) {
  return parse_json_text(read_input_file(path, field), field, path);
}

}  // namespace granpack
