#pragma once
// Incremental gzip decompression of a buffer held in memory (zlib), for the readers that decode
// compressed files themselves (MGZ, INRIMAGE .inr.gz): the caller pulls decompressed bytes as it
// learns how many it needs, so that a header can set the cap before the pixel data is inflated.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace anatomesh::detail {

/// True when `data` starts with the gzip magic bytes 1F 8B.
bool has_gzip_magic(std::span<const std::byte> data);

class GzipReader {
public:
  /// `name` (the file) is quoted at the start of every error message. Throws FormatError when
  /// `compressed` does not start with the gzip magic. `compressed` must outlive the reader.
  GzipReader(std::span<const std::byte> compressed, std::string name);
  ~GzipReader();
  GzipReader(const GzipReader&) = delete;
  GzipReader& operator=(const GzipReader&) = delete;

  /// Appends up to `n` decompressed bytes to `out` and returns how many were appended: fewer
  /// than `n` only at the end of the data (see `finished()` / `truncated()`). Members of a
  /// multi-member file are read in sequence; bytes after the last member that do not start
  /// another member are ignored (as zlib's gzread does). Throws FormatError on corrupt data,
  /// including a CRC or length mismatch in a member's trailer.
  std::size_t read(std::vector<std::byte>& out, std::size_t n);
  /// Decompresses and discards up to `n` bytes; returns how many there were.
  std::uint64_t skip(std::uint64_t n);

  /// The last member ended cleanly (trailer checked): no more data.
  bool finished() const { return finished_; }
  /// The compressed input ended inside a member: no more data, and what was read may be
  /// incomplete.
  bool truncated() const { return truncated_; }
  /// Decompressed bytes delivered so far.
  std::uint64_t position() const { return position_; }

private:
  struct State;
  std::unique_ptr<State> s_;
  std::string name_;
  bool finished_ = false, truncated_ = false;
  std::uint64_t position_ = 0;
  std::size_t fill(std::byte* dst, std::size_t n);
};

/// Writes `data` gzip-compressed (level 6) to `file`; throws IoError naming `shown` on failure.
class GzipWriter {
public:
  GzipWriter(const std::string& file, std::string shown);
  ~GzipWriter();
  GzipWriter(const GzipWriter&) = delete;
  GzipWriter& operator=(const GzipWriter&) = delete;
  void write(const void* data, std::size_t n);
  /// Flushes and closes; throws IoError when the file could not be completed.
  void close();

private:
  void* gz_ = nullptr;
  std::string shown_;
};

} // namespace anatomesh::detail
