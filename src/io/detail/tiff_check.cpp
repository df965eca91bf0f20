// TIFF structure checks (see tiff_check.hpp).

#include "tiff_check.hpp"

#include "anatomesh/core/error.hpp"
#include "image_io_detail.hpp"

#include <fstream>
#include <limits>
#include <set>
#include <vector>

namespace anatomesh::detail {
namespace {

constexpr std::uint64_t kU64Max = std::numeric_limits<std::uint64_t>::max();

/// a·b, saturating at 2^64 - 1.
std::uint64_t mul_sat(std::uint64_t a, std::uint64_t b) {
  if (a != 0 && b > kU64Max / a) return kU64Max;
  return a * b;
}

/// Bytes of one value of TIFF field type `t` (TIFF 6.0 §2, BigTIFF types 16–18); 0 = unknown.
std::uint64_t type_size(std::uint32_t t) {
  switch (t) {
  case 1: case 2: case 6: case 7: return 1;
  case 3: case 8: return 2;
  case 4: case 9: case 11: case 13: return 4;
  case 5: case 10: case 12: case 16: case 17: case 18: return 8;
  default: return 0;
  }
}

struct Entry {
  std::uint32_t tag = 0, type = 0;
  std::uint64_t count = 0;
  std::uint64_t data = 0; ///< file offset of the values (inline or not)
};

struct Page {
  std::uint64_t width = 0, height = 0, samples = 1, bits = 8, rows_per_strip = 0;
  bool has_width = false, has_height = false, has_rows_per_strip = false, tiled = false;
  std::vector<std::uint64_t> offsets, counts;
  bool has_offsets = false, has_counts = false;
};

class TiffScanner {
public:
  TiffScanner(const std::filesystem::path& file, const std::string& shown)
      : in_(file, std::ios::binary), shown_(shown) {
    if (!in_) throw IoError("cannot read " + shown + ": permission denied or unreadable");
    std::error_code ec;
    size_ = std::filesystem::file_size(file, ec);
    if (ec) throw IoError("cannot read " + shown + ": " + ec.message());
  }

  TiffInfo scan() {
    if (size_ < 8) fail("too short for a TIFF header (" + std::to_string(size_) + " bytes)");
    const std::string bo = bytes(0, 2);
    if (bo == "MM") info_.big_endian = true;
    else if (bo != "II") fail("byte order mark is not 'II' or 'MM'");
    const std::uint64_t version = uint(2, 2);
    std::uint64_t first = 0;
    if (version == 42) {
      first = uint(4, 4);
    } else if (version == 43) {
      info_.bigtiff = true;
      if (size_ < 16) fail("too short for a BigTIFF header (" + std::to_string(size_) + " bytes)");
      if (uint(4, 2) != 8 || uint(6, 2) != 0)
        fail("BigTIFF header with offset size " + std::to_string(uint(4, 2)) + " (must be 8)");
      first = uint(8, 8);
    } else {
      fail("version " + std::to_string(version) + " (42 for TIFF, 43 for BigTIFF)");
    }
    if (first == 0) fail("no image directory (the first IFD offset is 0)");
    std::set<std::uint64_t> seen;
    for (std::uint64_t off = first; off != 0;) {
      if (info_.pages >= kMaxTiffPages)
        fail("more than " + std::to_string(kMaxTiffPages) + " image directories (IFDs)");
      if (!seen.insert(off).second)
        fail("the IFD chain loops back to the IFD at byte " + std::to_string(off));
      Page p;
      off = directory(off, p);
      check_page(p, info_.pages);
      if (info_.pages == 0) {
        info_.width = p.width;
        info_.height = p.height;
        info_.samples = p.samples;
        info_.bits = p.bits;
      } else if (p.width != info_.width || p.height != info_.height) {
        info_.same_size = false;
      }
      ++info_.pages;
    }
    const std::uint64_t page = mul_sat(mul_sat(mul_sat(info_.width, info_.height), info_.samples),
                                       (info_.bits + 7) / 8);
    info_.pixel_bytes = info_.same_size ? mul_sat(page, info_.pages) : page;
    return info_;
  }

private:
  [[noreturn]] void fail(const std::string& why) const {
    throw FormatError(shown_ + ": corrupt TIFF file: " + why);
  }

  std::string bytes(std::uint64_t pos, std::uint64_t n) {
    if (pos > size_ || n > size_ - pos) fail("truncated at byte " + std::to_string(pos));
    std::string b(static_cast<std::size_t>(n), '\0');
    in_.clear();
    in_.seekg(static_cast<std::streamoff>(pos));
    in_.read(b.data(), static_cast<std::streamsize>(n));
    if (static_cast<std::uint64_t>(in_.gcount()) != n) fail("unreadable at byte " + std::to_string(pos));
    return b;
  }

  /// Unsigned integer of `n` bytes (1, 2, 4 or 8) at `pos`, in the file's byte order.
  std::uint64_t uint(std::uint64_t pos, unsigned n) {
    const std::string b = bytes(pos, n);
    std::uint64_t v = 0;
    for (unsigned k = 0; k < n; ++k) {
      const unsigned idx = info_.big_endian ? k : n - 1 - k;
      v = v << 8 | static_cast<unsigned char>(b[idx]);
    }
    return v;
  }

  /// Reads the IFD at `off` into `p`; returns the next IFD's offset.
  std::uint64_t directory(std::uint64_t off, Page& p) {
    const unsigned count_size = info_.bigtiff ? 8 : 2, entry_size = info_.bigtiff ? 20 : 12,
                   offset_size = info_.bigtiff ? 8 : 4;
    const std::string where = "the IFD at byte " + std::to_string(off);
    if (off > size_ || size_ - off < count_size) fail(where + " lies past the end of the file (" +
                                                      std::to_string(size_) + " bytes)");
    const std::uint64_t n = uint(off, count_size);
    if (n == 0) fail(where + " has no entries");
    const std::uint64_t need = mul_sat(n, entry_size);
    if (need > size_ || size_ - off - count_size < need + offset_size)
      fail(where + " claims " + std::to_string(n) + " entries, past the end of the file (" +
           std::to_string(size_) + " bytes)");
    for (std::uint64_t k = 0; k < n; ++k) {
      const std::uint64_t at = off + count_size + k * entry_size;
      Entry e;
      e.tag = static_cast<std::uint32_t>(uint(at, 2));
      e.type = static_cast<std::uint32_t>(uint(at + 2, 2));
      e.count = uint(at + 4, offset_size);
      const std::uint64_t ts = type_size(e.type);
      if (ts == 0) {
        if (essential(e.tag)) fail("tag " + std::to_string(e.tag) + " has the unknown field type " + std::to_string(e.type));
        continue; // libtiff ignores entries of unknown type
      }
      const std::uint64_t len = mul_sat(e.count, ts);
      e.data = at + 4 + offset_size;
      if (len > offset_size) {
        e.data = uint(at + 4 + offset_size, offset_size);
        if (e.data > size_ || len > size_ - e.data)
          fail("tag " + std::to_string(e.tag) + " of " + where + ": " + std::to_string(e.count) +
               " values at byte " + std::to_string(e.data) + " lie past the end of the file (" +
               std::to_string(size_) + " bytes)");
      }
      use(e, p);
    }
    return uint(off + count_size + n * entry_size, offset_size);
  }

  static bool essential(std::uint32_t tag) {
    switch (tag) {
    case 256: case 257: case 258: case 273: case 277: case 278: case 279:
    case 322: case 323: case 324: case 325: return true;
    default: return false;
    }
  }

  std::vector<std::uint64_t> values(const Entry& e) {
    const std::uint64_t ts = type_size(e.type);
    if (!(e.type == 1 || e.type == 3 || e.type == 4 || e.type == 13 || e.type == 16 || e.type == 18))
      fail("tag " + std::to_string(e.tag) + " has field type " + std::to_string(e.type) +
           " (an unsigned integer type is required)");
    std::vector<std::uint64_t> v;
    v.reserve(static_cast<std::size_t>(e.count));
    for (std::uint64_t k = 0; k < e.count; ++k) v.push_back(uint(e.data + k * ts, static_cast<unsigned>(ts)));
    return v;
  }

  std::uint64_t single(const Entry& e) {
    if (e.count < 1) fail("tag " + std::to_string(e.tag) + " has no value");
    Entry one = e;
    one.count = 1;
    return values(one)[0];
  }

  void use(const Entry& e, Page& p) {
    switch (e.tag) {
    case 256: p.width = single(e); p.has_width = true; break;
    case 257: p.height = single(e); p.has_height = true; break;
    case 258: {
      if (e.count < 1) fail("BitsPerSample (258) has no value");
      p.bits = 0;
      for (const auto b : values(e)) {
        if (b == 0 || b > 64) fail("BitsPerSample (258) = " + std::to_string(b) + " (1..64)");
        p.bits = std::max(p.bits, b);
      }
      break;
    }
    case 277: p.samples = single(e); break;
    case 278: p.rows_per_strip = single(e); p.has_rows_per_strip = true; break;
    case 322: case 323: p.tiled = true; break;
    case 273: case 324: p.offsets = values(e); p.has_offsets = true; break;
    case 279: case 325: p.counts = values(e); p.has_counts = true; break;
    default: break;
    }
  }

  void check_page(const Page& p, std::uint64_t index) {
    const std::string page = "page " + std::to_string(index + 1) + ": ";
    if (!p.has_width || p.width == 0)
      fail(page + (p.has_width ? "ImageWidth (256) = 0" : "no ImageWidth (256)"));
    if (!p.has_height || p.height == 0)
      fail(page + (p.has_height ? "ImageLength (257) = 0" : "no ImageLength (257)"));
    if (p.samples == 0) fail(page + "SamplesPerPixel (277) = 0");
    if (p.has_rows_per_strip && p.rows_per_strip == 0) fail(page + "RowsPerStrip (278) = 0");
    const char* what = p.tiled ? "TileOffsets (324)" : "StripOffsets (273)";
    if (!p.has_offsets || p.offsets.empty()) fail(page + "no " + what);
    if (p.has_counts && p.counts.size() != p.offsets.size())
      fail(page + std::to_string(p.offsets.size()) + " " + what + " but " + std::to_string(p.counts.size()) +
           " byte counts");
    for (std::size_t k = 0; k < p.offsets.size(); ++k) {
      const std::uint64_t o = p.offsets[k], c = p.has_counts ? p.counts[k] : 0;
      if (o > size_ || c > size_ - o)
        fail(page + (p.tiled ? "tile " : "strip ") + std::to_string(k) + " (" + std::to_string(c) +
             " bytes at byte " + std::to_string(o) + ") lies past the end of the file (" +
             std::to_string(size_) + " bytes)");
    }
  }

  std::ifstream in_;
  std::string shown_;
  std::uint64_t size_ = 0;
  TiffInfo info_;
};

} // namespace

TiffInfo check_tiff(const std::filesystem::path& file, const std::string& shown,
                    const std::function<void(std::uint64_t, const std::string&)>& memory) {
  const TiffInfo info = TiffScanner(file, shown).scan();
  const std::string what = std::to_string(info.width) + "×" + std::to_string(info.height) +
                           (info.same_size && info.pages > 1 ? "×" + std::to_string(info.pages) : std::string()) +
                           " TIFF image (" + std::to_string(info.samples) + " samples of " +
                           std::to_string(info.bits) + " bits)";
  memory(info.pixel_bytes, what);
  return info;
}

void check_tiff_file(const std::filesystem::path& file, const ImageReadOptions& opt) {
  check_tiff(file, "'" + file.string() + "'",
             [&](std::uint64_t n, const std::string& what) { check_memory(n, opt, file, what); });
}

} // namespace anatomesh::detail
