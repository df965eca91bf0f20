// Checks of the <DataArray> blocks of .vtp files (header words, sizes, appended offsets, cell
// offsets) so that vtkXMLPolyDataReader never reads past a block or allocates from a bogus size.
#include "vtp_blocks.hpp"

#include "anatomesh/core/error.hpp"
#include "mesh_io_detail.hpp"
#include "text_scan.hpp"

#include <algorithm>
#include <charconv>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

namespace anatomesh::detail {
namespace {

/// Value of attribute `key` in the tag text `tag` ("" when absent).
std::string_view attr(std::string_view tag, std::string_view key) {
  for (auto at = tag.find(key); at != std::string_view::npos; at = tag.find(key, at + 1)) {
    if (at == 0 || (tag[at - 1] != ' ' && tag[at - 1] != '\t' && tag[at - 1] != '\n' && tag[at - 1] != '\r'))
      continue;
    auto i = at + key.size();
    while (i < tag.size() && (tag[i] == ' ' || tag[i] == '\t')) ++i;
    if (i >= tag.size() || tag[i] != '=') continue;
    ++i;
    while (i < tag.size() && (tag[i] == ' ' || tag[i] == '\t')) ++i;
    if (i >= tag.size() || (tag[i] != '"' && tag[i] != '\'')) continue;
    const auto e = tag.find(tag[i], i + 1);
    if (e == std::string_view::npos) return {};
    return tag.substr(i + 1, e - i - 1);
  }
  return {};
}

std::optional<std::uint64_t> to_u64(std::string_view s) {
  std::uint64_t v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc{} || r.ptr != s.data() + s.size() || s.empty()) return std::nullopt;
  return v;
}

/// Decodes base64 text (blanks skipped, stops at '=' or any other character).
std::string base64_decode(std::string_view text) {
  std::string out;
  out.reserve(text.size() / 4 * 3 + 3);
  std::uint32_t acc = 0;
  int bits = 0;
  for (char c : text) {
    if (c == ' ' || c == '\n' || c == '\r' || c == '\t') continue;
    const int v = base64_value(c);
    if (v < 0) break;
    acc = (acc << 6) | static_cast<std::uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((acc >> bits) & 0xFF));
    }
  }
  return out;
}

/// Non-blank characters of `text`.
std::string strip(std::string_view text) {
  std::string s;
  for (char c : text)
    if (c != ' ' && c != '\n' && c != '\r' && c != '\t') s.push_back(c);
  return s;
}

/// `text` without its nested elements (VTK writes <InformationKey> elements inside arrays).
std::string without_elements(std::string_view text) {
  std::string out;
  std::size_t i = 0;
  while (i < text.size()) {
    const auto lt = text.find('<', i);
    out.append(text.substr(i, lt == std::string_view::npos ? std::string_view::npos : lt - i));
    if (lt == std::string_view::npos) break;
    const auto name_end = text.find_first_of(" \t\r\n/>", lt + 1);
    const std::string name(text.substr(lt + 1, name_end == std::string_view::npos ? 0 : name_end - lt - 1));
    const auto gt = text.find('>', lt);
    if (gt == std::string_view::npos) break;
    if (text[gt - 1] == '/' || name.empty()) {
      i = gt + 1;
      continue;
    }
    const auto close = text.find("</" + name, gt);
    if (close == std::string_view::npos) break;
    const auto close_end = text.find('>', close);
    if (close_end == std::string_view::npos) break;
    i = close_end + 1;
  }
  return out;
}

std::string read_at(const std::filesystem::path& path, std::uint64_t pos, std::uint64_t n) {
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(pos));
  std::string s(static_cast<std::size_t>(n), '\0');
  in.read(s.data(), static_cast<std::streamsize>(n));
  s.resize(static_cast<std::size_t>(in.gcount()));
  return s;
}

std::uint64_t type_size(std::string_view t) {
  if (t == "Int8" || t == "UInt8" || t == "Char") return 1;
  if (t == "Int16" || t == "UInt16") return 2;
  if (t == "Int32" || t == "UInt32" || t == "Float32") return 4;
  if (t == "Int64" || t == "UInt64" || t == "Float64") return 8;
  return 0;
}

struct Context {
  std::string q;                 // quoted file name
  std::uint64_t word = 4;        // header word size
  bool big_endian = false;
  bool compressed = false;
  std::uint64_t ratio = 1;       // most a compressed byte expands to
  const std::filesystem::path* path = nullptr;
  std::uint64_t appended_start = 0, appended_end = 0; // file positions ('_' + 1 .. end)
  bool appended_base64 = false;
  bool has_appended = false;
};

std::uint64_t word_at(const Context& cx, std::string_view b, std::size_t i, std::uint64_t w) {
  std::uint64_t v = 0;
  for (std::uint64_t k = 0; k < w; ++k) {
    const auto byte = static_cast<unsigned char>(b[i * w + (cx.big_endian ? k : w - 1 - k)]);
    v = (v << 8) | byte;
  }
  return v;
}

/// One array's data: the header bytes and the data bytes present after it (the data only when
/// `need_data`; otherwise just their count, an upper bound for appended base64).
struct Block {
  std::string header;
  std::string data;
  std::uint64_t available = 0;
};

/// Encoded text of an inline array or the appended bytes from its offset, split into header and
/// data the way VTK encodes them (base64 compressed headers are encoded on their own).
Block load(const Context& cx, std::string_view inline_text, std::optional<std::uint64_t> offset,
           std::uint64_t header_bytes, bool need_data, const std::string& what) {
  Block b;
  const auto enc_len = [](std::uint64_t n) { return (n + 2) / 3 * 4; };
  if (!offset) {
    const std::string text = strip(inline_text);
    if (cx.compressed) {
      const auto hl = enc_len(header_bytes);
      b.header = base64_decode(std::string_view(text).substr(0, std::min<std::size_t>(text.size(), hl)));
      b.data = text.size() > hl ? base64_decode(std::string_view(text).substr(hl)) : std::string();
    } else {
      const std::string all = base64_decode(text);
      b.header = all.substr(0, std::min<std::size_t>(all.size(), header_bytes));
      b.data = all.size() > header_bytes ? all.substr(header_bytes) : std::string();
    }
    b.available = b.data.size();
    return b;
  }
  const std::uint64_t room = cx.appended_end - cx.appended_start;
  if (*offset >= room)
    throw FormatError(cx.q + ": VTK XML " + what + " offset=\"" + std::to_string(*offset) +
                      "\" is beyond the " + std::to_string(room) + "-byte appended data block");
  const std::uint64_t pos = cx.appended_start + *offset;
  const std::uint64_t left = room - *offset;
  if (!cx.appended_base64) {
    b.header = read_at(*cx.path, pos, std::min(left, header_bytes));
    b.available = left > header_bytes ? left - header_bytes : 0;
  } else {
    const auto hl = std::min(left, enc_len(header_bytes));
    b.header = base64_decode(read_at(*cx.path, pos, hl));
    if (!cx.compressed && b.header.size() > header_bytes) b.header.resize(header_bytes);
    const std::uint64_t chars = cx.compressed ? left - hl : left;
    const std::uint64_t bytes = chars / 4 * 3 + 3;
    b.available = cx.compressed ? bytes : (bytes > header_bytes ? bytes - header_bytes : 0);
  }
  if (need_data && !cx.compressed && b.header.size() == header_bytes) {
    const auto n = std::min(b.available, word_at(cx, b.header, 0, header_bytes));
    if (!cx.appended_base64) {
      b.data = read_at(*cx.path, pos + header_bytes, n);
    } else {
      const std::string all = base64_decode(read_at(*cx.path, pos, std::min(left, enc_len(header_bytes + n))));
      b.data = all.size() > header_bytes ? all.substr(header_bytes) : std::string();
    }
    b.available = std::max<std::uint64_t>(b.available, b.data.size());
  }
  return b;
}

/// Decoded size of a binary array (its block headers checked against the bytes present); the
/// uncompressed data in `data` when `need_data`.
std::uint64_t binary_size(const Context& cx, std::string_view text, std::optional<std::uint64_t> offset,
                          bool need_data, std::string& data, const std::string& what) {
  const std::uint64_t w = cx.word;
  const std::string bad = cx.q + ": VTK XML " + what + " ";
  if (!cx.compressed) {
    Block b = load(cx, text, offset, w, need_data, what);
    if (b.header.size() < w) throw FormatError(bad + "has no complete " + std::to_string(w) + "-byte block header");
    const auto n = word_at(cx, b.header, 0, w);
    if (n > b.available)
      throw FormatError(bad + "block header declares " + std::to_string(n) + " bytes, only " +
                        std::to_string(b.available) + " present");
    if (need_data) data = b.data.substr(0, static_cast<std::size_t>(n));
    return n;
  }
  Block first = load(cx, text, offset, w, false, what);
  if (first.header.size() < w) throw FormatError(bad + "has no complete compression header");
  const auto blocks = word_at(cx, first.header, 0, w);
  const std::uint64_t room = (offset ? cx.appended_end - cx.appended_start : text.size()) / w + 1;
  if (blocks > room)
    throw FormatError(bad + "compression header declares " + std::to_string(blocks) + " blocks, more than the data holds");
  const auto header_bytes = (3 + blocks) * w;
  Block b = load(cx, text, offset, header_bytes, false, what);
  if (b.header.size() < header_bytes) throw FormatError(bad + "compression header is truncated");
  const auto block_size = word_at(cx, b.header, 1, w), last = word_at(cx, b.header, 2, w);
  std::uint64_t packed = 0;
  for (std::uint64_t i = 0; i < blocks; ++i) {
    const auto c = word_at(cx, b.header, static_cast<std::size_t>(3 + i), w);
    if (c > b.available || packed > b.available - c)
      throw FormatError(bad + "compressed block sizes exceed the " + std::to_string(b.available) + " bytes present");
    packed += c;
  }
  if (blocks > 0 && (block_size == 0 || block_size > (1ull << 31) || last > block_size))
    throw FormatError(bad + "compression header has block size " + std::to_string(block_size) +
                      " and last block size " + std::to_string(last));
  const std::uint64_t total = blocks == 0 ? 0 : (blocks - 1) * block_size + (last ? last : block_size);
  if (cx.ratio < (1ull << 31) && total / cx.ratio > packed + blocks)
    throw FormatError(bad + "declares " + std::to_string(total) + " bytes from " + std::to_string(packed) +
                      " compressed bytes");
  return total;
}

std::vector<std::int64_t> int_values(const Context& cx, std::string_view data, std::uint64_t ts,
                                     std::string_view type) {
  std::vector<std::int64_t> v(data.size() / ts);
  const bool is_signed = type.front() == 'I';
  for (std::size_t i = 0; i < v.size(); ++i) {
    const auto u = word_at(cx, data, i, ts);
    std::int64_t s = static_cast<std::int64_t>(u);
    if (is_signed && ts < 8 && (u >> (8 * ts - 1))) s = static_cast<std::int64_t>(u) - (std::int64_t{1} << (8 * ts));
    v[i] = s;
  }
  return v;
}

std::vector<std::int64_t> ascii_values(std::string_view text, std::size_t& count) {
  std::vector<std::int64_t> v;
  count = 0;
  std::size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && (text[i] == ' ' || text[i] == '\n' || text[i] == '\r' || text[i] == '\t')) ++i;
    if (i >= text.size()) break;
    auto e = i;
    while (e < text.size() && !(text[e] == ' ' || text[e] == '\n' || text[e] == '\r' || text[e] == '\t')) ++e;
    std::int64_t x = 0;
    const auto r = std::from_chars(text.data() + i, text.data() + e, x);
    v.push_back(r.ec == std::errc{} ? x : -1);
    ++count;
    i = e;
  }
  return v;
}

void parse_file_tag(std::string_view head, Context& cx) {
  const auto file = head.find("<VTKFile");
  const auto end = head.find('>', file);
  const std::string_view tag = head.substr(file, end == std::string_view::npos ? std::string_view::npos : end - file);
  const auto ht = attr(tag, "header_type");
  if (ht == "UInt64") cx.word = 8;
  else if (!ht.empty() && ht != "UInt32")
    throw FormatError(cx.q + ": VTK XML header_type=\"" + std::string(ht.substr(0, 20)) + "\" (UInt32 or UInt64)");
  cx.big_endian = attr(tag, "byte_order") == "BigEndian";
  const auto comp = attr(tag, "compressor");
  cx.compressed = !comp.empty();
  if (comp.find("ZLib") != std::string_view::npos) cx.ratio = 1032;
  else if (comp.find("LZ4") != std::string_view::npos) cx.ratio = 255;
  else if (cx.compressed) cx.ratio = 1ull << 31;
}

void find_appended(const std::filesystem::path& path, std::uint64_t at, std::uint64_t file_size, Context& cx) {
  const std::string tag = read_at(path, at, 4096);
  const auto gt = tag.find('>');
  if (gt == std::string::npos) throw FormatError(cx.q + ": VTK XML <AppendedData> tag is not closed");
  const auto us = tag.find('_', gt);
  if (us == std::string::npos) throw FormatError(cx.q + ": VTK XML <AppendedData> has no '_' data marker");
  cx.has_appended = true;
  cx.appended_base64 = attr(std::string_view(tag).substr(0, gt), "encoding") != "raw";
  cx.appended_start = at + us + 1;
  cx.appended_end = file_size;
  if (cx.appended_base64) {
    // Base64 text ends at the closing tag, near the end of the file.
    const std::uint64_t tail = std::min<std::uint64_t>(file_size - cx.appended_start, 4096);
    const std::string t = read_at(path, file_size - tail, tail);
    const auto close = t.rfind("</AppendedData");
    if (close != std::string::npos) cx.appended_end = file_size - tail + close;
  }
}

} // namespace

void check_vtp_blocks(std::string_view head, const std::filesystem::path& path, std::uint64_t file_size) {
  Context cx;
  cx.q = quoted(path);
  cx.path = &path;
  if (head.find("<VTKFile") == std::string_view::npos) return;
  parse_file_tag(head, cx);
  if (head.size() < file_size) find_appended(path, head.size(), file_size, cx);
  std::uint64_t points = 0, cells = 0, section_cells = 0;
  std::string section;
  std::uint64_t connectivity = 0; // entries of the current cell section
  bool have_connectivity = false;
  for (std::size_t at = head.find('<'); at != std::string_view::npos; at = head.find('<', at + 1)) {
    const auto end = head.find('>', at);
    if (end == std::string_view::npos) break;
    const std::string_view tag = head.substr(at, end - at);
    const auto name_end = tag.find_first_of(" \t\r\n/", 1);
    const std::string_view name = tag.substr(1, name_end == std::string_view::npos ? std::string_view::npos : name_end - 1);
    if (name == "Piece") {
      const auto num = [&](std::string_view k) { return to_u64(attr(tag, k)).value_or(0); };
      points = num("NumberOfPoints");
      cells = num("NumberOfVerts") + num("NumberOfLines") + num("NumberOfStrips") + num("NumberOfPolys");
    } else if (name == "Points" || name == "PointData" || name == "CellData" || name == "Verts" ||
               name == "Lines" || name == "Strips" || name == "Polys" || name == "FieldData") {
      section = std::string(name);
      have_connectivity = false;
      const auto piece = head.rfind("<Piece", at);
      section_cells = piece == std::string_view::npos ? 0 : to_u64(attr(head.substr(piece, head.find('>', piece) - piece), "NumberOf" + section)).value_or(0);
    } else if (name == "DataArray") {
      const std::string_view type = attr(tag, "type");
      const std::string_view array = attr(tag, "Name");
      const std::string_view format = attr(tag, "format");
      const auto ts = type_size(type);
      if (ts == 0) continue; // String and bogus types: vtkXMLPolyDataReader decides
      const std::uint64_t comps = to_u64(attr(tag, "NumberOfComponents")).value_or(1);
      const bool cell_section = section == "Verts" || section == "Lines" || section == "Strips" || section == "Polys";
      const std::string what = "<DataArray" + (array.empty() ? std::string() : " Name=\"" + std::string(array.substr(0, 40)) + "\"") +
                               "> in <" + section + ">";
      std::optional<std::uint64_t> expected;
      if (section == "Points" || section == "PointData") expected = points * comps;
      else if (section == "CellData") expected = cells * comps;
      else if (cell_section && array == "offsets") expected = section_cells;
      else if (cell_section && array == "connectivity" && section_cells == 0) expected = 0;
      const bool self_closing = !tag.empty() && tag.back() == '/';
      const auto close = self_closing ? end : head.find("</DataArray", end);
      const std::string text =
          close == std::string_view::npos ? std::string() : without_elements(head.substr(end + 1, close - end - 1));
      const bool want = cell_section && array == "offsets" && !cx.compressed;
      std::uint64_t n = 0;
      std::vector<std::int64_t> values;
      if (format == "ascii") {
        std::size_t count = 0;
        values = ascii_values(text, count);
        n = count;
      } else if (format == "binary" || format == "appended") {
        std::optional<std::uint64_t> offset;
        if (format == "appended") {
          if (!cx.has_appended) throw FormatError(cx.q + ": VTK XML " + what + " is appended but the file has no <AppendedData>");
          offset = to_u64(attr(tag, "offset"));
          if (!offset) throw FormatError(cx.q + ": VTK XML " + what + " offset=\"" + std::string(attr(tag, "offset").substr(0, 30)) + "\" is not an offset");
        }
        std::string data;
        const auto bytes = binary_size(cx, text, offset, want, data, what);
        if (bytes % ts != 0)
          throw FormatError(cx.q + ": VTK XML " + what + " holds " + std::to_string(bytes) + " bytes, not a multiple of " +
                            std::string(type) + "'s " + std::to_string(ts));
        n = bytes / ts;
        if (want) values = int_values(cx, data, ts, type);
      } else {
        continue;
      }
      // VTK 9 layouts store one offset more (a leading 0).
      if (expected && n != *expected && !(cell_section && array == "offsets" && n == *expected + 1))
        throw FormatError(cx.q + ": VTK XML " + what + " holds " + std::to_string(n) + " values, the <Piece> declares " +
                          std::to_string(*expected));
      if (cell_section && array == "connectivity") {
        connectivity = n;
        have_connectivity = true;
      }
      if (cell_section && array == "offsets" && !values.empty() && have_connectivity) {
        std::int64_t prev = 0;
        for (const auto v : values) {
          if (v < prev || static_cast<std::uint64_t>(v) > connectivity)
            throw FormatError(cx.q + ": VTK XML <" + section + "> offsets value " + std::to_string(v) +
                              (v < prev ? " decreases" : " is beyond the " + std::to_string(connectivity) + " connectivity entries"));
          prev = v;
        }
      }
    }
  }
}

} // namespace anatomesh::detail
