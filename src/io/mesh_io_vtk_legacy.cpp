// Structural check of legacy VTK polydata files before vtkPolyDataReader reads them:
// VTK 9.1's legacy reader crashes (reads past its buffers) on truncated binary files, so every
// section's size is verified here first. Covers what VTK writes for polydata: POINTS, VERTICES,
// LINES, POLYGONS, TRIANGLE_STRIPS (file versions 4.x and 5.x), POINT_DATA / CELL_DATA with
// SCALARS, COLOR_SCALARS, LOOKUP_TABLE, VECTORS, NORMALS, TEXTURE_COORDINATES, TENSORS, FIELD,
// METADATA, and global FIELD data.
#include "detail/mesh_io_detail.hpp"

#include "anatomesh/core/error.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <fstream>
#include <sstream>

namespace anatomesh::detail {
namespace fs = std::filesystem;

namespace {

class Scanner {
public:
  Scanner(std::string data, fs::path path) : s_(std::move(data)), path_(std::move(path)) {}

  [[noreturn]] void fail(const std::string& why) const {
    throw FormatError(quoted(path_) + ": corrupt or truncated legacy VTK file (" + why + ")");
  }
  bool at_end() {
    skip_space();
    return i_ >= s_.size();
  }
  std::string line() {
    const auto e = s_.find('\n', i_);
    std::string l = s_.substr(i_, e == std::string::npos ? std::string::npos : e - i_);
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
    return s_.substr(b, i_ - b);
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
  std::string s_;
  fs::path path_;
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

} // namespace

std::string check_vtk_legacy(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open " + quoted(path));
  std::ostringstream buf;
  buf << in.rdbuf();
  Scanner sc(buf.str(), path);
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
        sc.values(a, sc.upper(sc.token("offsets type")), "OFFSETS");
        if (sc.keyword("CONNECTIVITY") != "CONNECTIVITY") sc.fail("expected CONNECTIVITY in " + kw);
        sc.values(b, sc.upper(sc.token("connectivity type")), "CONNECTIVITY");
      } else {
        sc.values(b, "INT", kw.c_str());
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

} // namespace anatomesh::detail
