#pragma once
// Names and labels as shown in tables and terminals (a scene's name, a sweep's name and its
// distributions' labels), and bytes quoted in messages.
#include <cstddef>
#include <string>
#include <string_view>

namespace granpack {

// InputError(field, ...) unless `text` has 1 to `max_characters` characters (UTF-8 code
// points), none of them a control character (C0, DEL, C1), a line or paragraph separator or
// a bidirectional override or isolate: a newline would break a table's rows, an escape reach
// the terminal, an override turn the text around.
void check_display_text(const std::string& text, const std::string& field, std::size_t max_characters);

// `text` as a message may quote it (a file's or a client's bytes need not be text, and a
// message goes to terminals and JSON): bytes outside printable ASCII as '?', and past
// `max_bytes` cut, with "..." after.
std::string printable_ascii(std::string_view text, std::size_t max_bytes = std::string_view::npos);

}  // namespace granpack
