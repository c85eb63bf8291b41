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

// JSON text (a file's, a request body's) as a document, or InputError(field, "WHAT is not
// valid JSON: REASON") without the library's exception tag; a number beyond a double's range
// (1e400) is such an error too. Nesting is bounded at kMaxJsonDepth levels: a deeper document
// would be copied and destroyed recursively later on, and ~1e5 levels (a file or body of a
// few hundred KB) overflow the stack.
inline constexpr int kMaxJsonDepth = 64;
nlohmann::json parse_json_text(const std::string& text, const std::string& field, const std::string& what);

// The file parsed as JSON (parse_json_text, WHAT being the path).
nlohmann::json read_json_input_file(const std::string& path, const std::string& field);

}  // namespace granpack
