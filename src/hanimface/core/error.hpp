#pragma once
/// \file Exceptions thrown at the library boundary. The CLI turns each into one line and a
/// non-zero exit, so every message must name the file, the place and what was expected.

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>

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

/// "line N" for a 1-based line number.
std::string at_line(std::int64_t line);
/// "byte N" for a 0-based byte offset.
std::string at_byte(std::int64_t offset);

}  // namespace hanimface
