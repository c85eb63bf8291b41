#include "granpack/input_file.hpp"

#include <array>
#include <cerrno>
#include <cstring>
#include <filesystem>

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

nlohmann::json read_json_input_file(const std::string& path, const std::string& field) {
  const std::string text = read_input_file(path, field);
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(field, path + " is not valid JSON: " + e.what());
  }
}

}  // namespace granpack
