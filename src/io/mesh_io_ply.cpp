// PLY reader (ascii, binary_little_endian, binary_big_endian), ours: the header is parsed and
// every element count checked against the bytes present before anything is allocated, then the
// body is read element by element with bounds-checked loads. The writer is in mesh_io_text.cpp.
#include "anatomesh/core/error.hpp"

#include "detail/mesh_io_detail.hpp"
#include "detail/text_scan.hpp"

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

namespace anatomesh::detail {
namespace {

enum class PlyType { i8, u8, i16, u16, i32, u32, f32, f64, none };

PlyType ply_type(std::string_view t) {
  if (t == "char" || t == "int8") return PlyType::i8;
  if (t == "uchar" || t == "uint8") return PlyType::u8;
  if (t == "short" || t == "int16") return PlyType::i16;
  if (t == "ushort" || t == "uint16") return PlyType::u16;
  if (t == "int" || t == "int32") return PlyType::i32;
  if (t == "uint" || t == "uint32") return PlyType::u32;
  if (t == "float" || t == "float32") return PlyType::f32;
  if (t == "double" || t == "float64") return PlyType::f64;
  return PlyType::none;
}

std::size_t type_size(PlyType t) {
  switch (t) {
  case PlyType::i8:
  case PlyType::u8:
    return 1;
  case PlyType::i16:
  case PlyType::u16:
    return 2;
  case PlyType::i32:
  case PlyType::u32:
  case PlyType::f32:
    return 4;
  case PlyType::f64:
    return 8;
  case PlyType::none:
    break;
  }
  return 0;
}

bool is_integer(PlyType t) {
  return t != PlyType::f32 && t != PlyType::f64;
}

struct PlyProperty {
  std::string name;
  bool list = false;
  PlyType count_type = PlyType::none, type = PlyType::none;
};

struct PlyElement {
  std::string name;
  std::int64_t count = 0;
  std::vector<PlyProperty> props;
  std::int64_t min_bytes = 0; ///< binary size of one item with empty lists
};

enum class PlyFormat { ascii, little, big };

struct PlyHeader {
  PlyFormat format = PlyFormat::ascii;
  std::size_t body = 0; ///< offset of the first body byte
  std::vector<PlyElement> elements;
  std::optional<CoordinateSystem> declared;
};

PlyHeader parse_header(std::string_view bytes, const std::string& name) {
  const std::string q = quoted(name);
  if (bytes.substr(0, 4) != "ply\n" && bytes.substr(0, 5) != "ply\r\n")
    throw FormatError(q + ": not a PLY file (wrong magic, expected 'ply')");
  LineReader lines(bytes);
  std::string_view line;
  lines.next(line);
  PlyHeader h;
  bool have_format = false, ended = false;
  while (!ended && lines.next(line)) {
    const std::string where = q + ": PLY header line " + std::to_string(lines.line_no()) + ": ";
    if (has_binary(line)) throw FormatError(where + "binary data in the header");
    const auto w = words(line);
    if (w.empty()) continue;
    if (w[0] == "end_header") {
      ended = true;
    } else if (w[0] == "comment" || w[0] == "obj_info") {
      if (!h.declared) h.declared = find_space_tag(line);
    } else if (w[0] == "format") {
      if (w.size() != 3 || w[2] != "1.0") throw FormatError(where + "expected 'format <type> 1.0'");
      if (w[1] == "ascii")
        h.format = PlyFormat::ascii;
      else if (w[1] == "binary_little_endian")
        h.format = PlyFormat::little;
      else if (w[1] == "binary_big_endian")
        h.format = PlyFormat::big;
      else
        throw FormatError(where + "unknown PLY format '" + std::string(w[1].substr(0, 30)) + "'");
      have_format = true;
    } else if (w[0] == "element") {
      PlyElement e;
      if (w.size() != 3 || !parse_number(w[2], e.count) || e.count < 0 ||
          e.count > kMaxMeshElements)
        throw FormatError(where +
                          "expected 'element <name> <count>' with a count in [0, 2^31 - 1]");
      e.name = std::string(w[1]);
      h.elements.push_back(std::move(e));
    } else if (w[0] == "property") {
      if (h.elements.empty()) throw FormatError(where + "property before any element");
      PlyProperty p;
      if (w.size() == 5 && w[1] == "list") {
        p.list = true;
        p.count_type = ply_type(w[2]);
        p.type = ply_type(w[3]);
        if (p.count_type == PlyType::none || !is_integer(p.count_type) || p.type == PlyType::none)
          throw FormatError(where + "bad list property types");
        p.name = std::string(w[4]);
      } else if (w.size() == 3) {
        p.type = ply_type(w[1]);
        if (p.type == PlyType::none)
          throw FormatError(where + "unknown PLY property type '" +
                            std::string(w[1].substr(0, 20)) + "'");
        p.name = std::string(w[2]);
      } else {
        throw FormatError(where + "expected 'property <type> <name>' or 'property list ...'");
      }
      auto& e = h.elements.back();
      if (e.props.size() >= 1000) throw FormatError(where + "more than 1000 properties");
      e.min_bytes += static_cast<std::int64_t>(type_size(p.list ? p.count_type : p.type));
      e.props.push_back(std::move(p));
    } else {
      throw FormatError(where + "unknown PLY header keyword '" + std::string(w[0].substr(0, 20)) +
                        "'");
    }
  }
  if (!ended) throw FormatError(q + ": PLY header has no 'end_header'");
  if (!have_format) throw FormatError(q + ": PLY header has no 'format' line");
  h.body = lines.offset();
  // Every item takes at least min_bytes (binary) or one line of two bytes (ascii).
  const auto body = static_cast<std::int64_t>(bytes.size() - h.body);
  std::int64_t need = 0;
  for (const auto& e : h.elements) {
    if (e.count > 0 && e.props.empty())
      throw FormatError(q + ": PLY element '" + e.name + "' has no properties");
    need += e.count * (h.format == PlyFormat::ascii ? 2 : e.min_bytes);
    if (need > body)
      throw FormatError(q + ": PLY header declares " + std::to_string(e.count) + " '" + e.name +
                        "' elements, more than the " + std::to_string(body) +
                        " bytes of data can hold (truncated?)");
  }
  return h;
}

/// Reads values of the body: binary loads with bounds checks, or the words of ascii lines.
class BodyReader {
public:
  BodyReader(std::string_view bytes, const PlyHeader& h, const std::string& name)
      : s_(bytes), i_(h.body), format_(h.format), name_(name), lines_(bytes.substr(h.body)) {}

  /// Starts item `index` of element `e` (ascii: reads its line).
  void begin_item(const PlyElement& e, std::int64_t index) {
    element_ = &e;
    index_ = index;
    if (format_ != PlyFormat::ascii) return;
    std::string_view line;
    do {
      if (!lines_.next(line)) fail("end of data");
      if (has_binary(line)) fail("binary data in an ascii PLY body");
      words_ = words(line);
    } while (words_.empty());
    word_ = 0;
  }
  void end_item() {
    if (format_ == PlyFormat::ascii && word_ != words_.size())
      fail(std::to_string(words_.size()) + " values on the line, the header's properties take " +
           std::to_string(word_));
  }
  double real(PlyType t) {
    if (format_ == PlyFormat::ascii) {
      const std::string_view w = next_word();
      if (is_integer(t)) return static_cast<double>(ascii_integer(w, t));
      double v = 0;
      if (!parse_number(w, v)) fail("'" + std::string(w.substr(0, 20)) + "' is not a number");
      return v;
    }
    switch (t) {
    case PlyType::i8:
      return load<std::int8_t>();
    case PlyType::u8:
      return load<std::uint8_t>();
    case PlyType::i16:
      return load<std::int16_t>();
    case PlyType::u16:
      return load<std::uint16_t>();
    case PlyType::i32:
      return load<std::int32_t>();
    case PlyType::u32:
      return load<std::uint32_t>();
    case PlyType::f32:
      return static_cast<double>(load<float>());
    default:
      return load<double>();
    }
  }
  std::int64_t integer(PlyType t) {
    if (format_ == PlyFormat::ascii) return ascii_integer(next_word(), t);
    return static_cast<std::int64_t>(real(t));
  }
  /// A list's count, checked against the data left.
  std::int64_t list_count(const PlyProperty& p) {
    const std::int64_t n = integer(p.count_type);
    const auto left = format_ == PlyFormat::ascii
                          ? static_cast<std::int64_t>(words_.size() - word_)
                          : static_cast<std::int64_t>((s_.size() - i_) / type_size(p.type));
    if (n < 0 || n > left)
      fail("list '" + p.name + "' has " + std::to_string(n) + " entries, only " +
           std::to_string(left) + " values left");
    return n;
  }
  void finish() {
    if (format_ == PlyFormat::ascii) {
      std::string_view line;
      while (lines_.next(line))
        if (!trim(line).empty())
          throw FormatError(quoted(name_) + ": ascii PLY has data after its last element (line " +
                            std::to_string(lines_.line_no()) + " of the body): the header " +
                            "declares fewer elements than the file holds");
    } else if (i_ != s_.size()) {
      throw FormatError(quoted(name_) + ": binary PLY has " + std::to_string(s_.size() - i_) +
                        " bytes after its last element: the header declares fewer elements " +
                        "than the file holds, or the element sizes are wrong");
    }
  }
  [[noreturn]] void fail(const std::string& why) const {
    std::string where = element_ ? "'" + element_->name + "' " + std::to_string(index_) : "body";
    if (format_ == PlyFormat::ascii)
      where += " (line " + std::to_string(lines_.line_no()) + " of the body)";
    else
      where += " (byte " + std::to_string(i_) + ")";
    throw FormatError(quoted(name_) + ": corrupt or truncated PLY file at element " + where + ": " +
                      why);
  }

private:
  template <class T> T load() {
    if (s_.size() - i_ < sizeof(T)) fail("end of data");
    T v;
    char b[sizeof(T)];
    std::memcpy(b, s_.data() + i_, sizeof(T));
    const bool swap = (format_ == PlyFormat::big) != (std::endian::native == std::endian::big);
    if (swap)
      for (std::size_t k = 0; k < sizeof(T) / 2; ++k)
        std::swap(b[k], b[sizeof(T) - 1 - k]);
    std::memcpy(&v, b, sizeof(T));
    i_ += sizeof(T);
    return v;
  }
  std::string_view next_word() {
    if (word_ >= words_.size()) fail("fewer values on the line than the header's properties");
    return words_[word_++];
  }
  std::int64_t ascii_integer(std::string_view w, PlyType t) {
    std::int64_t v = 0;
    if (!parse_number(w, v)) fail("'" + std::string(w.substr(0, 20)) + "' is not an integer");
    const auto bits = 8 * type_size(t);
    const bool sign = t == PlyType::i8 || t == PlyType::i16 || t == PlyType::i32;
    const std::int64_t lo = sign ? -(std::int64_t{1} << (bits - 1)) : 0;
    const std::int64_t hi =
        sign ? (std::int64_t{1} << (bits - 1)) - 1 : (std::int64_t{1} << bits) - 1;
    if (v < lo || v > hi) fail("value " + std::to_string(v) + " outside its type's range");
    return v;
  }

  std::string_view s_;
  std::size_t i_;
  PlyFormat format_;
  const std::string& name_;
  LineReader lines_;
  std::vector<std::string_view> words_;
  std::size_t word_ = 0;
  const PlyElement* element_ = nullptr;
  std::int64_t index_ = 0;
};

int find_property(const PlyElement& e, std::initializer_list<const char*> names) {
  for (std::size_t i = 0; i < e.props.size(); ++i)
    for (const char* n : names)
      if (e.props[i].name == n) return static_cast<int>(i);
  return -1;
}

} // namespace

RawMesh parse_ply(std::string_view bytes, const std::string& name) {
  const PlyHeader h = parse_header(bytes, name);
  const std::string q = quoted(name);
  RawMesh raw;
  raw.declared = h.declared;
  BodyReader body(bytes, h, name);
  std::vector<std::int64_t> flat; // face corners
  std::vector<std::size_t> ends;
  bool have_vertices = false;
  std::vector<float>* normals = nullptr;
  for (const auto& e : h.elements) {
    const bool vertex = e.name == "vertex" && !have_vertices;
    const bool face = e.name == "face";
    int xyz[3] = {-1, -1, -1}, nxyz[3] = {-1, -1, -1}, ids = -1;
    if (vertex) {
      have_vertices = true;
      const char* axes[3][2] = {{"x", "px"}, {"y", "py"}, {"z", "pz"}};
      const char* naxes[3] = {"nx", "ny", "nz"};
      for (int k = 0; k < 3; ++k) {
        xyz[k] = find_property(e, {axes[k][0], axes[k][1]});
        nxyz[k] = find_property(e, {naxes[k]});
        if (xyz[k] < 0 || e.props[static_cast<std::size_t>(xyz[k])].list)
          throw FormatError(q + ": PLY vertex element has no scalar property '" + axes[k][0] + "'");
      }
      raw.mesh.points.assign(static_cast<std::size_t>(e.count), Vec3d::Zero());
      if (nxyz[0] >= 0 && nxyz[1] >= 0 && nxyz[2] >= 0)
        normals =
            &raw.mesh.vertex_attributes.add<float>("normals", 3, static_cast<std::size_t>(e.count));
    }
    if (face) {
      ids = find_property(e, {"vertex_indices", "vertex_index"});
      if (ids < 0 || !e.props[static_cast<std::size_t>(ids)].list ||
          !is_integer(e.props[static_cast<std::size_t>(ids)].type))
        throw FormatError(q + ": PLY face element has no integer list 'vertex_indices'");
    }
    for (std::int64_t i = 0; i < e.count; ++i) {
      body.begin_item(e, i);
      const auto row = static_cast<std::size_t>(i);
      for (std::size_t p = 0; p < e.props.size(); ++p) {
        const PlyProperty& prop = e.props[p];
        const int pi = static_cast<int>(p);
        if (prop.list) {
          const std::int64_t n = body.list_count(prop);
          for (std::int64_t k = 0; k < n; ++k) {
            if (pi == ids)
              flat.push_back(body.integer(prop.type));
            else
              body.real(prop.type);
          }
          if (pi == ids) ends.push_back(flat.size());
          continue;
        }
        const double v = body.real(prop.type);
        for (int k = 0; k < 3 && vertex; ++k) {
          if (pi == xyz[k]) raw.mesh.points[row][k] = v;
          if (normals && pi == nxyz[k])
            (*normals)[3 * row + static_cast<std::size_t>(k)] = static_cast<float>(v);
        }
      }
      body.end_item();
    }
  }
  body.finish();
  const auto nv = static_cast<std::int64_t>(raw.mesh.points.size());
  std::vector<std::int32_t> poly;
  std::size_t begin = 0;
  for (std::size_t f = 0; f < ends.size(); ++f) {
    poly.clear();
    for (std::size_t k = begin; k < ends[f]; ++k) {
      if (flat[k] < 0 || flat[k] >= nv)
        throw TopologyError(q + ": PLY face " + std::to_string(f) + " has vertex index " +
                            std::to_string(flat[k]) + " outside [0, " + std::to_string(nv - 1) +
                            "]");
      poly.push_back(static_cast<std::int32_t>(flat[k]));
    }
    begin = ends[f];
    add_polygon(raw.mesh, poly);
  }
  return raw;
}

} // namespace anatomesh::detail
