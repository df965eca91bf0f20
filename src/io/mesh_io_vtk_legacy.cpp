// Structural checks before VTK reads a mesh file. Legacy VTK polydata: VTK 9.1's legacy reader
// crashes (reads past its buffers) on truncated binary files and reads a different mesh from
// inconsistent cell arrays, so every section's size, every cell count line (4.x) and every
// OFFSETS array (5.x) is verified here first. Covers what VTK writes for polydata: POINTS, VERTICES,
// LINES, POLYGONS, TRIANGLE_STRIPS (file versions 4.x and 5.x), POINT_DATA / CELL_DATA with
// SCALARS, COLOR_SCALARS, LOOKUP_TABLE, VECTORS, NORMALS, TEXTURE_COORDINATES, TENSORS, FIELD,
// METADATA, and global FIELD data. VTK XML PolyData: the element counts of each <Piece> against
// the file size, before vtkXMLPolyDataReader allocates them.
#include "detail/mesh_io_detail.hpp"
#include "detail/text_scan.hpp"

#include "anatomesh/core/error.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstring>
#include <limits>
#include <vector>

namespace anatomesh::detail {
namespace fs = std::filesystem;

namespace {

class Scanner {
public:
  Scanner(std::string_view data, std::string name) : s_(data), path_(std::move(name)) {}

  [[noreturn]] void fail(const std::string& why) const { fail_at(i_, why); }
  /// Fails naming the line (ASCII) or byte offset (binary) of position `pos`.
  [[noreturn]] void fail_at(std::size_t pos, const std::string& why) const {
    pos = std::min(pos, s_.size());
    std::string where;
    if (binary_) {
      where = "byte " + std::to_string(pos);
    } else {
      std::int64_t line = 1;
      for (std::size_t k = 0; k < pos; ++k) line += s_[k] == '\n';
      where = "line " + std::to_string(line);
    }
    throw FormatError(quoted(path_) + ": corrupt or truncated legacy VTK file (" + where + ": " +
                      why + ")");
  }
  std::size_t position() const { return i_; }
  bool at_end() {
    skip_space();
    return i_ >= s_.size();
  }
  std::string line() {
    const auto e = s_.find('\n', i_);
    std::string l(s_.substr(i_, e == std::string::npos ? std::string::npos : e - i_));
    i_ = e == std::string::npos ? s_.size() : e + 1;
    if (!l.empty() && l.back() == '\r') l.pop_back();
    return l;
  }
  std::string token(const char* what) {
    skip_space();
    if (i_ >= s_.size()) fail(std::string("end of file before ") + what);
    const std::size_t b = i_;
    while (i_ < s_.size() && !std::isspace(static_cast<unsigned char>(s_[i_]))) ++i_;
    if (i_ - b > 255) fail(std::string("token longer than 255 characters at ") + what);
    return std::string(s_.substr(b, i_ - b));
  }
  std::string keyword(const char* what) {
    std::string t = token(what);
    std::transform(t.begin(), t.end(), t.begin(),
                   [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
    return t;
  }
  std::int64_t count(const char* what) {
    const std::string t = token(what);
    std::int64_t v = -1;
    const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
    if (r.ec != std::errc() || r.ptr != t.data() + t.size() || v < 0 || v > (std::int64_t{1} << 40))
      fail(std::string("bad count '") + t.substr(0, 20) + "' for " + what);
    return v;
  }
  /// Skips `n` values of `type` (ASCII tokens or binary bytes).
  void values(std::int64_t n, const std::string& type, const char* what) {
    if (binary_) {
      const std::int64_t size = type_size(type, what);
      // Binary data starts after the single newline that ends the keyword line.
      while (i_ < s_.size() && s_[i_] != '\n') {
        if (!std::isspace(static_cast<unsigned char>(s_[i_])))
          fail(std::string("unexpected text before binary ") + what);
        ++i_;
      }
      ++i_;
      const auto bytes = type == "BIT" ? (n + 7) / 8 : n * size;
      if (static_cast<std::int64_t>(s_.size()) - static_cast<std::int64_t>(i_) < bytes)
        fail(std::string("binary ") + what + " needs " + std::to_string(bytes) + " bytes, " +
             std::to_string(s_.size() > i_ ? s_.size() - i_ : 0) + " left");
      i_ += static_cast<std::size_t>(bytes);
    } else {
      type_size(type, what);
      for (std::int64_t k = 0; k < n; ++k) {
        const std::string t = token(what);
        double v;
        const char* b = t.data();
        if (*b == '+') ++b;
        const auto r = std::from_chars(b, t.data() + t.size(), v);
        if (r.ec != std::errc() && r.ec != std::errc::result_out_of_range)
          fail(std::string("'") + t.substr(0, 20) + "' is not a number in " + what);
      }
    }
  }
  /// Reads `n` integers of `type` (big-endian when binary); `where` gets each value's position.
  std::vector<std::int64_t> integers(std::int64_t n, const std::string& type, const char* what,
                                     std::vector<std::size_t>& where) {
    const std::int64_t size = type_size(type, what);
    const std::string t = upper(type);
    if (t == "FLOAT" || t == "DOUBLE" || t == "BIT") fail(std::string(what) + " of type " + type);
    std::vector<std::int64_t> out;
    where.clear();
    if (binary_) {
      const std::size_t start = i_;
      values(n, type, what); // checks and skips the bytes
      const std::size_t first = i_ - static_cast<std::size_t>(n * size);
      (void)start;
      out.resize(static_cast<std::size_t>(n));
      const bool is_unsigned = t.rfind("UNSIGNED", 0) == 0 || t == "VTKTYPEUINT64";
      for (std::size_t k = 0; k < out.size(); ++k) {
        const auto* p = reinterpret_cast<const unsigned char*>(s_.data() + first) + k * static_cast<std::size_t>(size);
        std::uint64_t u = 0;
        for (std::int64_t b = 0; b < size; ++b) u = (u << 8) | p[b];
        std::int64_t v;
        if (!is_unsigned && size < 8 && (u >> (8 * size - 1)) != 0) u |= ~std::uint64_t{0} << (8 * size);
        std::memcpy(&v, &u, 8);
        out[k] = v;
        where.push_back(first + k * static_cast<std::size_t>(size));
      }
      return out;
    }
    for (std::int64_t k = 0; k < n; ++k) {
      skip_space();
      where.push_back(i_);
      const std::string tok = token(what);
      std::int64_t v = 0;
      if (!parse_number(std::string_view(tok), v))
        fail(std::string("'") + tok.substr(0, 20) + "' is not an integer in " + what);
      out.push_back(v);
    }
    return out;
  }
  void set_binary(bool b) { binary_ = b; }
  std::string upper(std::string t) const {
    std::transform(t.begin(), t.end(), t.begin(),
                   [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
    return t;
  }
  std::int64_t type_size(const std::string& type, const char* what) const {
    const std::string t = upper(type);
    if (t == "BIT" || t == "UNSIGNED_CHAR" || t == "CHAR" || t == "SIGNED_CHAR") return 1;
    if (t == "SHORT" || t == "UNSIGNED_SHORT") return 2;
    if (t == "INT" || t == "UNSIGNED_INT" || t == "FLOAT" || t == "VTKIDTYPE") return 4;
    if (t == "LONG" || t == "UNSIGNED_LONG" || t == "DOUBLE" || t == "VTKTYPEINT64" ||
        t == "VTKTYPEUINT64")
      return 8;
    fail("unsupported data type '" + type.substr(0, 20) + "' in " + what);
  }
  /// METADATA blocks end with an empty line.
  void skip_metadata() {
    line(); // rest of the METADATA line
    while (i_ < s_.size()) {
      const std::string l = line();
      if (l.find_first_not_of(" \t") == std::string::npos) return;
    }
  }

private:
  void skip_space() {
    while (i_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[i_]))) ++i_;
  }
  std::string_view s_;
  std::string path_;
  std::size_t i_ = 0;
  bool binary_ = false;
};

void field_arrays(Scanner& sc, std::int64_t arrays) {
  for (std::int64_t a = 0; a < arrays; ++a) {
    const std::string name = sc.token("field array name");
    if (sc.upper(name) == "NULL_ARRAY") continue;
    if (sc.upper(name) == "METADATA") {
      sc.skip_metadata();
      --a;
      continue;
    }
    const auto comps = sc.count("field array components");
    const auto tuples = sc.count("field array tuples");
    const std::string type = sc.token("field array type");
    sc.values(comps * tuples, sc.upper(type), "field array");
  }
}

/// Legacy 4.x cell section `KW cells size`: `size` integers holding `cells` records "k i1 .. ik".
void check_cell_records(Scanner& sc, const std::string& kw, std::int64_t cells, std::int64_t size) {
  const std::size_t header = sc.position();
  std::vector<std::size_t> where;
  const auto v = sc.integers(size, "INT", kw.c_str(), where);
  std::size_t pos = 0;
  for (std::int64_t c = 0; c < cells; ++c) {
    if (pos >= v.size())
      sc.fail_at(header, kw + " " + std::to_string(cells) + " " + std::to_string(size) +
                             ": the size is used up after " + std::to_string(c) + " cells");
    const std::int64_t k = v[pos];
    if (k < 0 || k > static_cast<std::int64_t>(v.size() - pos - 1))
      sc.fail_at(where[pos], kw + " cell " + std::to_string(c) + " has " + std::to_string(k) +
                                 " points, more than the " + std::to_string(v.size() - pos - 1) +
                                 " values left of the size " + std::to_string(size));
    pos += static_cast<std::size_t>(k) + 1;
  }
  if (pos != v.size())
    sc.fail_at(header, kw + " " + std::to_string(cells) + " " + std::to_string(size) + ": the " +
                           std::to_string(cells) + " cells use " + std::to_string(pos) +
                           " values, not " + std::to_string(size) + " (wrong count line?)");
}

/// 5.x cell section: OFFSETS (cells + 1 values, from 0, non-decreasing, ending at the
/// connectivity size).
void check_offsets(Scanner& sc, const std::string& kw, std::int64_t count, std::int64_t conn) {
  std::vector<std::size_t> where;
  const auto header = sc.position();
  const auto v = sc.integers(count, sc.upper(sc.token("offsets type")), "OFFSETS", where);
  if (v.empty()) {
    if (conn != 0) sc.fail_at(header, kw + " has no OFFSETS but " + std::to_string(conn) + " connectivity values");
    return;
  }
  if (v[0] != 0) sc.fail_at(where[0], kw + " OFFSETS start at " + std::to_string(v[0]) + ", not 0");
  for (std::size_t k = 1; k < v.size(); ++k)
    if (v[k] < v[k - 1])
      sc.fail_at(where[k], kw + " OFFSETS decrease at value " + std::to_string(k) + ": " +
                               std::to_string(v[k]) + " after " + std::to_string(v[k - 1]));
  if (v.back() != conn)
    sc.fail_at(where.back(), kw + " OFFSETS end at " + std::to_string(v.back()) + ", the " +
                                 "CONNECTIVITY has " + std::to_string(conn) + " values");
}

} // namespace

std::string check_vtk_legacy(std::string_view bytes, const std::string& path) {
  Scanner sc(bytes, path);
  const std::string first = sc.line();
  if (first.rfind("# vtk DataFile Version", 0) != 0)
    throw FormatError(quoted(path) + ": not a legacy VTK file (no '# vtk DataFile Version' line)");
  int major = 0;
  {
    const std::string v = first.substr(22);
    const auto p = v.find_first_not_of(' ');
    if (p != std::string::npos) std::from_chars(v.data() + p, v.data() + v.size(), major);
  }
  const std::string title = sc.line();
  const std::string mode = sc.keyword("ASCII or BINARY");
  if (mode != "ASCII" && mode != "BINARY") sc.fail("third line is '" + mode + "', not ASCII or BINARY");
  sc.set_binary(mode == "BINARY");
  std::string kw = sc.keyword("DATASET");
  if (kw == "FIELD") { // global field data before DATASET is not written for polydata: refuse
    sc.fail("FIELD before DATASET");
  }
  if (kw != "DATASET") sc.fail("expected DATASET, found '" + kw.substr(0, 20) + "'");
  const std::string kind = sc.keyword("dataset type");
  if (kind != "POLYDATA")
    throw FormatError(quoted(path) + ": legacy VTK file holds " + kind.substr(0, 30) +
                      ", not POLYDATA");
  std::int64_t points = -1, attribute_count = 0;
  while (!sc.at_end()) {
    kw = sc.keyword("section");
    if (kw == "POINTS") {
      points = sc.count("POINTS");
      sc.values(3 * points, sc.upper(sc.token("point type")), "POINTS");
    } else if (kw == "VERTICES" || kw == "LINES" || kw == "POLYGONS" || kw == "TRIANGLE_STRIPS") {
      const auto a = sc.count(kw.c_str());
      const auto b = sc.count(kw.c_str());
      if (major >= 5) {
        if (sc.keyword("OFFSETS") != "OFFSETS") sc.fail("expected OFFSETS in " + kw);
        check_offsets(sc, kw, a, b);
        if (sc.keyword("CONNECTIVITY") != "CONNECTIVITY") sc.fail("expected CONNECTIVITY in " + kw);
        sc.values(b, sc.upper(sc.token("connectivity type")), "CONNECTIVITY");
      } else {
        check_cell_records(sc, kw, a, b);
      }
    } else if (kw == "POINT_DATA" || kw == "CELL_DATA") {
      attribute_count = sc.count(kw.c_str());
    } else if (kw == "SCALARS") {
      sc.token("scalars name");
      const std::string type = sc.upper(sc.token("scalars type"));
      // Optional component count, then LOOKUP_TABLE name.
      std::string next = sc.token("LOOKUP_TABLE");
      std::int64_t comps = 1;
      if (sc.upper(next) != "LOOKUP_TABLE") {
        std::from_chars(next.data(), next.data() + next.size(), comps);
        if (comps < 1 || comps > 4) sc.fail("bad SCALARS component count '" + next.substr(0, 20) + "'");
        next = sc.token("LOOKUP_TABLE");
      }
      if (sc.upper(next) != "LOOKUP_TABLE") sc.fail("SCALARS without LOOKUP_TABLE");
      sc.token("lookup table name");
      sc.values(attribute_count * comps, type, "SCALARS");
    } else if (kw == "COLOR_SCALARS") {
      sc.token("color scalars name");
      const auto n = sc.count("COLOR_SCALARS");
      sc.values(attribute_count * n, "UNSIGNED_CHAR", "COLOR_SCALARS");
    } else if (kw == "LOOKUP_TABLE") {
      sc.token("lookup table name");
      const auto n = sc.count("LOOKUP_TABLE");
      sc.values(4 * n, "UNSIGNED_CHAR", "LOOKUP_TABLE");
    } else if (kw == "VECTORS" || kw == "NORMALS") {
      sc.token("name");
      sc.values(3 * attribute_count, sc.upper(sc.token("type")), kw.c_str());
    } else if (kw == "TEXTURE_COORDINATES") {
      sc.token("name");
      const auto dim = sc.count("TEXTURE_COORDINATES");
      sc.values(dim * attribute_count, sc.upper(sc.token("type")), "TEXTURE_COORDINATES");
    } else if (kw == "TENSORS" || kw == "TENSORS6") {
      sc.token("name");
      sc.values((kw == "TENSORS" ? 9 : 6) * attribute_count, sc.upper(sc.token("type")), "TENSORS");
    } else if (kw == "FIELD") {
      sc.token("field name");
      field_arrays(sc, sc.count("FIELD"));
    } else if (kw == "METADATA") {
      sc.skip_metadata();
    } else {
      sc.fail("unknown section '" + kw.substr(0, 30) + "'");
    }
  }
  if (points < 0) sc.fail("no POINTS section");
  return title;
}

namespace {

/// Value of attribute `key` in the tag text `tag` ("" when absent).
std::string_view tag_attribute(std::string_view tag, std::string_view key) {
  for (std::size_t at = tag.find(key); at != std::string_view::npos; at = tag.find(key, at + 1)) {
    if (at == 0 || !is_blank(tag[at - 1])) continue;
    std::size_t i = at + key.size();
    while (i < tag.size() && is_blank(tag[i])) ++i;
    if (i >= tag.size() || tag[i] != '=') continue;
    ++i;
    while (i < tag.size() && is_blank(tag[i])) ++i;
    if (i >= tag.size() || (tag[i] != '"' && tag[i] != '\'')) continue;
    const auto e = tag.find(tag[i], i + 1);
    if (e == std::string_view::npos) return {};
    return tag.substr(i + 1, e - i - 1);
  }
  return {};
}

} // namespace

void check_vtp_counts(std::string_view head, std::uint64_t file_size, const std::string& name) {
  const std::string q = quoted(name);
  const auto file = head.find("<VTKFile");
  if (file == std::string_view::npos) return; // vtkXMLPolyDataReader refuses it
  const auto file_end = head.find('>', file);
  const std::string_view compressor =
      tag_attribute(head.substr(file, file_end == std::string_view::npos ? std::string_view::npos : file_end - file), "compressor");
  // Most a byte of the file can expand to: 1 uncompressed; zlib's ratio is at most 1032:1,
  // LZ4's 255:1; LZMA's is not bounded usefully (the 2^31 - 1 limit applies).
  std::uint64_t ratio = 1;
  if (compressor.find("ZLib") != std::string_view::npos) ratio = 1032;
  else if (compressor.find("LZ4") != std::string_view::npos) ratio = 255;
  else if (!compressor.empty()) ratio = std::uint64_t{1} << 31;
  const std::uint64_t room =
      file_size > std::numeric_limits<std::uint64_t>::max() / ratio ? std::numeric_limits<std::uint64_t>::max()
                                                                    : file_size * ratio;
  std::uint64_t points = 0, cells = 0;
  for (std::size_t at = head.find("<Piece"); at != std::string_view::npos; at = head.find("<Piece", at + 6)) {
    const auto end = head.find('>', at);
    const std::string_view tag = head.substr(at, end == std::string_view::npos ? std::string_view::npos : end - at);
    for (const char* key : {"NumberOfPoints", "NumberOfVerts", "NumberOfLines", "NumberOfStrips", "NumberOfPolys"}) {
      const std::string_view text = tag_attribute(tag, key);
      if (text.empty()) continue;
      std::int64_t n = -1;
      if (!parse_number(text, n) || n < 0)
        throw FormatError(q + ": VTK XML <Piece> " + key + "=\"" + std::string(text.substr(0, 30)) +
                          "\" is not a count");
      if (n > kMaxMeshElements)
        throw FormatError(q + ": VTK XML <Piece> declares " + key + "=" + std::to_string(n) +
                          ", more than 2^31 - 1");
      (std::string_view(key) == "NumberOfPoints" ? points : cells) += static_cast<std::uint64_t>(n);
    }
  }
  if (points > static_cast<std::uint64_t>(kMaxMeshElements))
    throw FormatError(q + ": VTK XML file declares " + std::to_string(points) + " points, more than 2^31 - 1");
  // Each point takes at least three bytes of data, each cell one (its offset).
  if (3 * points > room || cells > room)
    throw FormatError(q + ": VTK XML file declares " + std::to_string(points) + " points and " +
                      std::to_string(cells) + " cells, more than the " + std::to_string(file_size) +
                      "-byte file can hold" + (compressor.empty() ? "" : " compressed"));
}

} // namespace anatomesh::detail
