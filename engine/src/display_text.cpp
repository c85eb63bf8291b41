#include "granpack/display_text.hpp"

#include "granpack/errors.hpp"

namespace granpack {

void check_display_text(const std::string& text, const std::string& field, std::size_t max_characters) {
  std::size_t characters = 0;
  const auto* bytes = reinterpret_cast<const unsigned char*>(text.data());
  for (std::size_t k = 0; k < text.size(); ++k) {
    const unsigned char c = bytes[k];
    const unsigned char next = k + 1 < text.size() ? bytes[k + 1] : 0, after = k + 2 < text.size() ? bytes[k + 2] : 0;
    const bool c1 = c == 0xC2 && next >= 0x80 && next <= 0x9F;                              // U+0080–U+009F
    const bool separators = c == 0xE2 && next == 0x80 && after >= 0xA8 && after <= 0xAE;    // U+2028–U+202E
    const bool isolates = c == 0xE2 && next == 0x81 && after >= 0xA6 && after <= 0xA9;      // U+2066–U+2069
    if (c < 0x20 || c == 0x7f || c1 || separators || isolates)
      throw InputError(field, "must not hold control characters (newlines, tabs, escapes, line separators, "
                              "direction overrides)");
    characters += (c & 0xC0) != 0x80 ? 1 : 0;
  }
  if (characters == 0 || characters > max_characters)
    throw InputError(field, "must be 1 to " + std::to_string(max_characters) + " characters");
}

std::string printable_ascii(std::string_view text, std::size_t max_bytes) {
  std::string out(text.substr(0, max_bytes));
  for (char& c : out)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
  return text.size() > out.size() ? out + "..." : out;
}

}  // namespace granpack
