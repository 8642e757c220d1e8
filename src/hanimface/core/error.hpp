#pragma once
/// \file Exceptions thrown at the library boundary. The CLI turns each into one line and a
/// non-zero exit, so every message must name the file, the place and what was expected.

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

namespace hanimface {

/// Base of every error this library throws on bad input or a failed operation.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Bad input data. `where` is "line N", "byte N" or another place within `file`.
class ParseError : public Error {
 public:
  ParseError(const std::filesystem::path& file, const std::string& where, const std::string& what);
  const std::filesystem::path& file() const { return file_; }

 private:
  std::filesystem::path file_;
};

/// A file could not be opened, read or written.
class IoError : public Error {
 public:
  using Error::Error;
};

/// `s` made safe to print as part of one terminal line: C0 controls, DEL, C1 controls and bytes
/// that are not valid UTF-8 become escapes (\r, \n, \t, \xNN), so input bytes can neither move
/// the cursor, nor start an escape sequence, nor cut the message short (NUL). Printable text,
/// UTF-8 included, is kept. Idempotent: escaped text has nothing left to escape.
std::string printable(std::string_view s);

/// An excerpt of input for a message: the first `max_bytes` bytes of `s` (never splitting a UTF-8
/// character), printable(), with "..." when something was cut. Every reader quotes input through
/// this, so a line of binary garbage or a 100 KB data URI stays a short message.
std::string excerpt(std::string_view s, std::size_t max_bytes = 40);

/// nlohmann::json's exception text made fit for a message about the input: without its
/// "[json.exception.parse_error.101] " tags (they name its classes, not the input), with the input
/// it quotes ("last read: '...'") as an excerpt, and without its "at line N, column M" when
/// `drop_line_column` (a GLB's JSON chunk, whose lines are not the file's).
std::string json_error_message(std::string_view what, bool drop_line_column = false);

/// "line N" for a 1-based line number.
std::string at_line(std::int64_t line);
/// "byte N" for a 0-based byte offset.
std::string at_byte(std::int64_t offset);

}  // namespace hanimface
