// PNG structure checks (see png_check.hpp).

#include "png_check.hpp"

#include "anatomesh/core/error.hpp"
#include "image_io_detail.hpp"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <fstream>
#include <vector>

namespace anatomesh::detail {
namespace {

constexpr std::uint8_t kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
constexpr std::uint32_t kMaxSide = 1000000; // libpng's default user limit

std::uint32_t be32(const std::uint8_t* p) {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) | p[3];
}

struct Chunk {
  std::string type;
  std::size_t data = 0; ///< offset of the data
  std::uint32_t length = 0;
};

bool letters(const std::uint8_t* t) {
  for (int k = 0; k < 4; ++k)
    if (!((t[k] >= 'A' && t[k] <= 'Z') || (t[k] >= 'a' && t[k] <= 'z'))) return false;
  return true;
}

std::string printable(const std::uint8_t* t) {
  std::string s;
  for (int k = 0; k < 4; ++k) s += (t[k] >= 32 && t[k] < 127) ? static_cast<char>(t[k]) : '?';
  return s;
}

std::vector<Chunk> chunks_of(std::span<const std::uint8_t> b, const std::string& pre) {
  std::vector<Chunk> out;
  std::size_t pos = 8;
  while (true) {
    if (b.size() - pos < 12)
      throw FormatError(pre + "truncated: " + std::to_string(b.size()) + " bytes, the chunk at byte " +
                        std::to_string(pos) + " needs at least 12" + (out.empty() ? " (no IHDR)" : " (no IEND)"));
    const std::uint32_t len = be32(b.data() + pos);
    const std::uint8_t* type = b.data() + pos + 4;
    if (!letters(type))
      throw FormatError(pre + "chunk at byte " + std::to_string(pos) + " has an invalid type '" + printable(type) + "'");
    if (len > 0x7fffffffu || len > b.size() - pos - 12)
      throw FormatError(pre + "truncated: chunk " + printable(type) + " at byte " + std::to_string(pos) + " claims " +
                        std::to_string(len) + " bytes, " + std::to_string(b.size() - pos - 12) + " remain");
    const std::uint32_t stored = be32(b.data() + pos + 8 + len);
    const auto crc = static_cast<std::uint32_t>(crc32(crc32(0L, Z_NULL, 0), type, len + 4));
    if (crc != stored) throw FormatError(pre + "chunk " + printable(type) + " at byte " + std::to_string(pos) + " has a bad CRC");
    out.push_back({printable(type), pos + 8, len});
    pos += 12 + static_cast<std::size_t>(len);
    if (out.back().type == "IEND") return out;
  }
}

std::uint64_t row_bytes(std::uint64_t width, int bits_per_pixel) {
  return (width * static_cast<std::uint64_t>(bits_per_pixel) + 7) / 8;
}

/// Rows of the decoded stream: (row count, bytes per row including the filter byte).
std::vector<std::pair<std::uint64_t, std::uint64_t>> row_plan(const PngInfo& in) {
  const int bpp = in.channels * in.bit_depth;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> plan;
  if (!in.interlaced) {
    plan.emplace_back(in.height, 1 + row_bytes(in.width, bpp));
    return plan;
  }
  static constexpr std::array<std::array<std::uint32_t, 4>, 7> passes = {
      {{0, 0, 8, 8}, {4, 0, 8, 8}, {0, 4, 4, 8}, {2, 0, 4, 4}, {0, 2, 2, 4}, {1, 0, 2, 2}, {0, 1, 1, 2}}};
  for (const auto& p : passes) {
    const std::uint64_t w = in.width > p[0] ? (in.width - p[0] + p[2] - 1) / p[2] : 0;
    const std::uint64_t h = in.height > p[1] ? (in.height - p[1] + p[3] - 1) / p[3] : 0;
    if (w > 0 && h > 0) plan.emplace_back(h, 1 + row_bytes(w, bpp));
  }
  return plan;
}

void check_ihdr(std::span<const std::uint8_t> b, const Chunk& c, PngInfo& info, const std::string& pre) {
  if (c.type != "IHDR") throw FormatError(pre + "the first chunk is " + c.type + ", not IHDR");
  if (c.length != 13) throw FormatError(pre + "IHDR has " + std::to_string(c.length) + " bytes (13 expected)");
  const std::uint8_t* d = b.data() + c.data;
  info.width = be32(d);
  info.height = be32(d + 4);
  info.bit_depth = d[8];
  info.colour_type = d[9];
  for (const auto& [side, name] : {std::pair{info.width, "width"}, std::pair{info.height, "height"}})
    if (side < 1 || side > kMaxSide)
      throw FormatError(pre + "IHDR " + name + " = " + std::to_string(side) + " (must be 1 to " +
                        std::to_string(kMaxSide) + ")");
  const int ct = info.colour_type, bd = info.bit_depth;
  bool ok = false;
  switch (ct) {
  case 0: ok = bd == 1 || bd == 2 || bd == 4 || bd == 8 || bd == 16; info.channels = 1; break;
  case 2: ok = bd == 8 || bd == 16; info.channels = 3; break;
  case 3: ok = bd == 1 || bd == 2 || bd == 4 || bd == 8; info.channels = 1; break;
  case 4: ok = bd == 8 || bd == 16; info.channels = 2; break;
  case 6: ok = bd == 8 || bd == 16; info.channels = 4; break;
  default:
    throw FormatError(pre + "IHDR colour type = " + std::to_string(ct) + " (must be 0, 2, 3, 4 or 6)");
  }
  if (!ok)
    throw FormatError(pre + "IHDR bit depth = " + std::to_string(bd) + " is not allowed for colour type " +
                      std::to_string(ct));
  if (d[10] != 0) throw FormatError(pre + "IHDR compression method = " + std::to_string(d[10]) + " (must be 0)");
  if (d[11] != 0) throw FormatError(pre + "IHDR filter method = " + std::to_string(d[11]) + " (must be 0)");
  if (d[12] > 1) throw FormatError(pre + "IHDR interlace method = " + std::to_string(d[12]) + " (must be 0 or 1)");
  info.interlaced = d[12] == 1;
  for (const auto& [rows, len] : row_plan(info)) info.decoded_bytes += rows * len;
  const std::uint64_t comps = ct == 3 ? 4 : static_cast<std::uint64_t>(info.channels);
  info.pixel_bytes = std::uint64_t{info.width} * info.height * comps * (bd == 16 ? 2 : 1);
}

} // namespace

PngInfo parse_png_structure(std::span<const std::uint8_t> b, const std::string& shown) {
  const std::string pre = shown + ": corrupt PNG: ";
  if (b.size() < 8 || !std::equal(kSignature, kSignature + 8, b.begin()))
    throw FormatError(shown + ": not a PNG file (no PNG signature)");
  const std::vector<Chunk> cs = chunks_of(b, pre);
  PngInfo info;
  check_ihdr(b, cs.front(), info, pre);
  bool plte = false, idat_seen = false, idat_ended = false;
  for (std::size_t k = 1; k < cs.size(); ++k) {
    const Chunk& c = cs[k];
    if (c.type == "IHDR") throw FormatError(pre + "a second IHDR chunk");
    if (c.type == "IDAT") {
      if (idat_ended) throw FormatError(pre + "IDAT chunks are not consecutive");
      idat_seen = true;
      continue;
    }
    if (idat_seen) idat_ended = true;
    if (c.type == "PLTE") {
      if (plte) throw FormatError(pre + "a second PLTE chunk");
      if (idat_seen) throw FormatError(pre + "PLTE after IDAT");
      if (info.colour_type == 0 || info.colour_type == 4)
        throw FormatError(pre + "PLTE in a grey image (colour type " + std::to_string(info.colour_type) + ")");
      if (c.length == 0 || c.length % 3 != 0 || c.length / 3 > 256 ||
          (info.colour_type == 3 && c.length / 3 > (1u << info.bit_depth)))
        throw FormatError(pre + "PLTE of " + std::to_string(c.length) + " bytes is not 1 to " +
                          std::to_string(info.colour_type == 3 ? (1u << info.bit_depth) : 256u) + " RGB entries");
      plte = true;
      continue;
    }
    if (c.type == "IEND") {
      if (c.length != 0) throw FormatError(pre + "IEND is not empty");
      continue;
    }
    if (c.type[0] >= 'A' && c.type[0] <= 'Z')
      throw FormatError(pre + "unknown critical chunk " + c.type);
  }
  if (cs.back().type != "IEND") throw FormatError(pre + "no IEND chunk");
  if (info.colour_type == 3 && !plte) throw FormatError(pre + "a palette image (colour type 3) without PLTE");
  if (!idat_seen) throw FormatError(pre + "no IDAT chunk (no pixel data)");
  return info;
}

void check_png_data(std::span<const std::uint8_t> b, const PngInfo& info, const std::string& shown) {
  const std::string pre = shown + ": corrupt PNG: ";
  const std::vector<Chunk> cs = chunks_of(b, pre);
  z_stream z{};
  if (inflateInit(&z) != Z_OK) throw FormatError(pre + "zlib failed to start");
  const auto plan = row_plan(info);
  std::size_t seg = 0;
  std::uint64_t row = 0, in_row = 0, out = 0;
  std::vector<std::uint8_t> obuf(1 << 16);
  int rc = Z_OK;
  std::string bad;
  for (const Chunk& c : cs) {
    if (c.type != "IDAT" || rc == Z_STREAM_END || !bad.empty()) continue;
    z.next_in = const_cast<Bytef*>(b.data() + c.data);
    z.avail_in = c.length;
    while ((z.avail_in > 0 || z.avail_out == 0) && rc != Z_STREAM_END && bad.empty()) {
      z.next_out = obuf.data();
      z.avail_out = static_cast<uInt>(obuf.size());
      rc = inflate(&z, Z_NO_FLUSH);
      if (rc != Z_OK && rc != Z_STREAM_END && rc != Z_BUF_ERROR) {
        bad = "the IDAT stream is not valid zlib data";
        break;
      }
      const std::size_t got = obuf.size() - z.avail_out;
      out += got;
      if (out > info.decoded_bytes) {
        bad = "the IDAT stream holds more than the " + std::to_string(info.decoded_bytes) + " bytes the image needs";
        break;
      }
      for (std::size_t i = 0; i < got && seg < plan.size();) { // check each row's filter byte
        if (in_row == 0 && obuf[i] > 4) {
          bad = "row filter type " + std::to_string(obuf[i]) + " (must be 0 to 4)";
          break;
        }
        const std::uint64_t step = std::min<std::uint64_t>(plan[seg].second - in_row, got - i);
        i += static_cast<std::size_t>(step);
        in_row += step;
        if (in_row == plan[seg].second) {
          in_row = 0;
          if (++row == plan[seg].first) row = 0, ++seg;
        }
      }
      if (rc == Z_BUF_ERROR && z.avail_in == 0) break;
    }
  }
  inflateEnd(&z);
  if (!bad.empty()) throw FormatError(pre + bad);
  if (rc != Z_STREAM_END || out != info.decoded_bytes)
    throw FormatError(pre + "truncated or corrupt IDAT stream (" + std::to_string(out) +
                      " bytes decoded, a " + std::to_string(info.width) + "×" + std::to_string(info.height) +
                      " image needs " + std::to_string(info.decoded_bytes) + ")");
}

PngInfo check_png(std::span<const std::uint8_t> bytes, const std::string& shown,
                  const std::function<void(std::uint64_t, const std::string&)>& memory) {
  const PngInfo info = parse_png_structure(bytes, shown);
  if (memory)
    memory(info.pixel_bytes, std::to_string(info.width) + "×" + std::to_string(info.height) + " PNG image");
  check_png_data(bytes, info, shown);
  return info;
}

void check_png_file(const std::filesystem::path& file, const ImageReadOptions& opt) {
  const std::string shown = "'" + file.string() + "'";
  std::ifstream in(file, std::ios::binary);
  if (!in) throw IoError("cannot read " + shown + ": permission denied or unreadable");
  std::error_code ec;
  const auto size = std::filesystem::file_size(file, ec);
  if (ec || size > (std::uint64_t{1} << 32)) throw FormatError(shown + ": PNG files over 4 GiB are not read");
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  bytes.resize(static_cast<std::size_t>(in.gcount()));
  check_png(bytes, shown, [&](std::uint64_t n, const std::string& what) { check_memory(n, opt, file, what); });
}

} // namespace anatomesh::detail
