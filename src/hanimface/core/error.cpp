#include "hanimface/core/error.hpp"

#include <fmt/format.h>

namespace hanimface {

namespace {

/// Length of the valid UTF-8 sequence at s[i] encoding a printable character (not a C1 control,
/// not a surrogate, not overlong), 0 when there is none.
std::size_t printable_utf8(std::string_view s, std::size_t i) {
  const auto b = [&](std::size_t k) { return static_cast<unsigned char>(s[i + k]); };
  const auto cont = [&](std::size_t k) { return i + k < s.size() && (b(k) & 0xC0) == 0x80; };
  const unsigned char c = b(0);
  if (c >= 0xC2 && c <= 0xDF && cont(1)) return (c == 0xC2 && b(1) < 0xA0) ? 0 : 2;  // U+0080..9F: C1 controls
  if (c >= 0xE0 && c <= 0xEF && cont(1) && cont(2)) {
    if (c == 0xE0 && b(1) < 0xA0) return 0;   // overlong
    if (c == 0xED && b(1) >= 0xA0) return 0;  // surrogates
    return 3;
  }
  if (c >= 0xF0 && c <= 0xF4 && cont(1) && cont(2) && cont(3)) {
    if (c == 0xF0 && b(1) < 0x90) return 0;   // overlong
    if (c == 0xF4 && b(1) >= 0x90) return 0;  // above U+10FFFF
    return 4;
  }
  return 0;
}

}  // namespace

std::string printable(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c >= 0x20 && c < 0x7F) {
      out += static_cast<char>(c);
      ++i;
    } else if (c == '\n') {
      out += "\\n";
      ++i;
    } else if (c == '\r') {
      out += "\\r";
      ++i;
    } else if (c == '\t') {
      out += "\\t";
      ++i;
    } else if (const std::size_t n = c >= 0x80 ? printable_utf8(s, i) : 0; n > 0) {
      out.append(s.substr(i, n));
      i += n;
    } else {
      out += fmt::format("\\x{:02x}", c);
      ++i;
    }
  }
  return out;
}

std::string excerpt(std::string_view s, std::size_t max_bytes) {
  if (s.size() <= max_bytes) return printable(s);
  std::size_t cut = max_bytes;
  while (cut > 0 && (static_cast<unsigned char>(s[cut]) & 0xC0) == 0x80) --cut;  // not inside a character
  return printable(s.substr(0, cut)) + "...";
}

std::string json_error_message(std::string_view what, bool drop_line_column) {
  std::string out;
  std::size_t i = 0;
  while (i < what.size()) {
    const std::size_t open = what.find("[json.exception.", i);
    if (open == std::string_view::npos) break;
    const std::size_t close = what.find(']', open);
    if (close == std::string_view::npos) break;
    out.append(what.substr(i, open - i));
    i = close + 1;
    if (i < what.size() && what[i] == ' ') ++i;
  }
  out.append(what.substr(i));
  constexpr std::string_view kLastRead = "last read: '";
  if (const std::size_t q = out.find(kLastRead); q != std::string::npos) {
    const std::size_t b = q + kLastRead.size();
    // The quoted input may itself hold quotes: it ends before "; expected ..." or at the last quote.
    std::size_t e = out.find("'; expected ", b);
    if (e == std::string::npos) e = out.rfind('\'');
    const std::size_t end = e != std::string::npos && e >= b ? e : out.size();
    out = out.substr(0, b) + excerpt(std::string_view(out).substr(b, end - b)) + (end < out.size() ? out.substr(end) : "'");
  }
  if (drop_line_column) {
    constexpr std::string_view kAt = " at line ";
    if (const std::size_t a = out.find(kAt); a != std::string::npos) {
      std::size_t e = a + kAt.size();
      const auto digits = [&] {
        while (e < out.size() && out[e] >= '0' && out[e] <= '9') ++e;
      };
      digits();
      if (out.compare(e, 9, ", column ") == 0) {
        e += 9;
        digits();
        out.erase(a, e - a);
      }
    }
  }
  return out;
}

ParseError::ParseError(const std::filesystem::path& file, const std::string& where, const std::string& what)
    : Error(printable(where.empty() ? fmt::format("{}: {}", file.string(), what)
                                    : fmt::format("{}:{}: {}", file.string(), where, what))),
      file_(file) {}

std::string at_line(std::int64_t line) { return fmt::format("line {}", line); }
std::string at_byte(std::int64_t offset) { return fmt::format("byte {}", offset); }

}  // namespace hanimface
