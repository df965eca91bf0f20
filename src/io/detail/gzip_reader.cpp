// Incremental gzip decompression from memory and gzip writing, on the system zlib.

#include "gzip_reader.hpp"

#include "anatomesh/core/error.hpp"

#include <zlib.h>

#include <algorithm>
#include <limits>
#include <new>

namespace anatomesh::detail {
namespace {

std::string quoted(const std::string& s) { return "'" + s + "'"; }

constexpr std::size_t k_max_zlib_chunk = std::size_t{1} << 30; // zlib counts in 32-bit uInt

} // namespace

bool has_gzip_magic(std::span<const std::byte> data) {
  return data.size() >= 2 && data[0] == std::byte{0x1f} && data[1] == std::byte{0x8b};
}

struct GzipReader::State {
  z_stream zs{};
  const std::byte* rest = nullptr; // input not yet handed to zlib
  std::size_t rest_size = 0;
  bool initialised = false;

  void feed() {
    if (zs.avail_in != 0 || rest_size == 0) return;
    const std::size_t n = std::min(rest_size, k_max_zlib_chunk);
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<std::byte*>(rest));
    zs.avail_in = static_cast<uInt>(n);
    rest += n;
    rest_size -= n;
  }
  bool input_left() const { return zs.avail_in > 0 || rest_size > 0; }
};

GzipReader::GzipReader(std::span<const std::byte> compressed, std::string name)
    : s_(std::make_unique<State>()), name_(std::move(name)) {
  if (!has_gzip_magic(compressed))
    throw FormatError(quoted(name_) + ": not gzip-compressed (the file does not start with 1F 8B)");
  s_->rest = compressed.data();
  s_->rest_size = compressed.size();
  const int rc = inflateInit2(&s_->zs, 16 + MAX_WBITS); // gzip wrapper only
  if (rc == Z_MEM_ERROR) throw std::bad_alloc();
  if (rc != Z_OK) throw FormatError(quoted(name_) + ": zlib cannot start decompressing");
  s_->initialised = true;
}

GzipReader::~GzipReader() {
  if (s_ && s_->initialised) inflateEnd(&s_->zs);
}

std::size_t GzipReader::fill(std::byte* dst, std::size_t n) {
  z_stream& zs = s_->zs;
  std::size_t got = 0;
  while (got < n && !finished_ && !truncated_) {
    s_->feed();
    const std::size_t want = std::min(n - got, k_max_zlib_chunk);
    zs.next_out = reinterpret_cast<Bytef*>(dst + got);
    zs.avail_out = static_cast<uInt>(want);
    const int rc = inflate(&zs, Z_NO_FLUSH);
    got += want - zs.avail_out;
    if (rc == Z_OK) continue;
    if (rc == Z_STREAM_END) {
      // Another member follows only when the next bytes are a gzip magic; anything else after
      // the last member is ignored (zlib's gzread does the same).
      s_->feed();
      if (zs.avail_in >= 2 && zs.next_in[0] == 0x1f && zs.next_in[1] == 0x8b) {
        if (inflateReset(&zs) != Z_OK)
          throw FormatError(quoted(name_) + ": zlib cannot restart on the next gzip member");
      } else {
        finished_ = true;
      }
      continue;
    }
    if (rc == Z_BUF_ERROR && !s_->input_left()) {
      truncated_ = true;
      break;
    }
    if (rc == Z_MEM_ERROR) throw std::bad_alloc();
    throw FormatError(quoted(name_) + ": corrupt gzip data after " +
                      std::to_string(position_ + got) + " decompressed bytes (" +
                      (zs.msg ? std::string(zs.msg) : "zlib error " + std::to_string(rc)) + ")");
  }
  position_ += got;
  return got;
}

std::size_t GzipReader::read(std::vector<std::byte>& out, std::size_t n) {
  constexpr std::size_t chunk = std::size_t{16} << 20; // grow the buffer as data arrives
  std::size_t total = 0;
  while (total < n && !finished_ && !truncated_) {
    const std::size_t want = std::min(n - total, chunk);
    const std::size_t old = out.size();
    out.resize(old + want);
    const std::size_t got = fill(out.data() + old, want);
    out.resize(old + got);
    total += got;
  }
  return total;
}

std::uint64_t GzipReader::skip(std::uint64_t n) {
  std::vector<std::byte> buf(std::size_t{1} << 16);
  std::uint64_t total = 0;
  while (total < n && !finished_ && !truncated_) {
    const auto want = static_cast<std::size_t>(std::min<std::uint64_t>(n - total, buf.size()));
    total += fill(buf.data(), want);
  }
  return total;
}

GzipWriter::GzipWriter(const std::string& file, std::string shown) : shown_(std::move(shown)) {
  gz_ = gzopen(file.c_str(), "wb6");
  if (!gz_) throw IoError("cannot write " + quoted(shown_) + ": cannot open the file for writing");
}

GzipWriter::~GzipWriter() {
  if (gz_) gzclose(static_cast<gzFile>(gz_));
}

void GzipWriter::write(const void* data, std::size_t n) {
  const auto* p = static_cast<const char*>(data);
  while (n > 0) {
    const std::size_t len = std::min(n, k_max_zlib_chunk);
    if (gzwrite(static_cast<gzFile>(gz_), p, static_cast<unsigned>(len)) != static_cast<int>(len))
      throw IoError("cannot write " + quoted(shown_) + ": compression or disk write failed");
    p += len;
    n -= len;
  }
}

void GzipWriter::close() {
  void* gz = gz_;
  gz_ = nullptr;
  if (gz && gzclose(static_cast<gzFile>(gz)) != Z_OK)
    throw IoError("cannot write " + quoted(shown_) + ": the compressed file could not be completed");
}

} // namespace anatomesh::detail
