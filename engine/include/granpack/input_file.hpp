#pragma once
// Files a user names: scenes, sweeps, initial configurations, checkpoints, analyze's inputs.
// Anything that keeps one from being read is an InputError naming the file. A directory
// needs a check of its own: on Linux it opens as a stream and fails only at the first read,
// with an exception thrown from inside the stream buffer that json::parse lets through.
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

namespace granpack {

// Opens `path` for reading; InputError(field, ...) when it is a directory or not a regular
// file (a device, a pipe), or cannot be opened ("cannot open 'PATH': No such file or
// directory").
std::ifstream open_input_file(const std::string& path, const std::string& field,
                              std::ios::openmode mode = std::ios::in);

// The whole file; also InputError when reading fails part way.
std::string read_input_file(const std::string& path, const std::string& field);

// `path` as an absolute path, a relative one taken from `base_dir` (a scene's or a sweep's
// folder). Resolved as opening it would be: through symbolic links (link/../f is the f beside
// the link's target, which dropping "link/.." by the letters would miss), then normalised.
std::string resolve_input_path(const std::string& path, const std::string& base_dir);

// The file parsed as JSON; invalid JSON is InputError(field, "PATH is not valid JSON: ...").
nlohmann::json read_json_input_file(const std::string& path, const std::string& field);

}  // namespace granpack
