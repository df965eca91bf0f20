#pragma once
/// \file
/// Small helpers of the text mesh parsers (OFF, OBJ, PLY headers and ASCII bodies, GIFTI): lines
/// of a byte buffer, words, strict numbers. Private to src/io.

#include <cctype>
#include <charconv>
#include <cstdint>
#include <string_view>
#include <system_error>
#include <vector>

namespace anatomesh::detail {

inline bool is_blank(char c) {
  return std::isspace(static_cast<unsigned char>(c)) != 0;
}

inline std::string_view trim(std::string_view s) {
  while (!s.empty() && is_blank(s.front()))
    s.remove_prefix(1);
  while (!s.empty() && is_blank(s.back()))
    s.remove_suffix(1);
  return s;
}

/// Splits on blanks.
inline std::vector<std::string_view> words(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && is_blank(s[i]))
      ++i;
    std::size_t j = i;
    while (j < s.size() && !is_blank(s[j]))
      ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

/// The whole of `s` as a number (a leading '+' allowed; "nan" and "inf" are parsed for floating
/// types, the callers check finiteness).
template <class T> bool parse_number(std::string_view s, T& v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

/// Lines of a buffer ('\n' ends a line; a trailing '\r' is dropped), numbered from 1.
class LineReader {
public:
  explicit LineReader(std::string_view s) : s_(s) {}
  bool next(std::string_view& line) {
    if (i_ >= s_.size()) return false;
    const auto e = s_.find('\n', i_);
    const std::size_t end = e == std::string_view::npos ? s_.size() : e;
    line = s_.substr(i_, end - i_);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    i_ = e == std::string_view::npos ? s_.size() : e + 1;
    ++line_no_;
    return true;
  }
  std::int64_t line_no() const { return line_no_; }
  std::size_t offset() const { return i_; }

private:
  std::string_view s_;
  std::size_t i_ = 0;
  std::int64_t line_no_ = 0;
};

/// True when the line holds a control character other than blanks (binary data in a text file).
inline bool has_binary(std::string_view line) {
  for (const char ch : line) {
    const auto c = static_cast<unsigned char>(ch);
    if (c < 0x20 && c != '\t' && c != '\r' && c != '\n' && c != '\f' && c != '\v') return true;
  }
  return false;
}

/// The value of a base64 digit (RFC 4648 alphabet), or -1 for any other character.
inline int base64_value(char c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '+') return 62;
  if (c == '/') return 63;
  return -1;
}

} // namespace anatomesh::detail
