// GIFTI surfaces (.surf.gii), ours: a small XML parser (elements, attributes, text, CDATA,
// entities; no DTD processing), then the POINTSET and TRIANGLE data arrays decoded from ASCII,
// Base64Binary, GZipBase64Binary or ExternalFileBinary with their data type, byte order and
// indexing order. Sizes are checked before any allocation. See docs/formats.md.
#include "anatomesh/core/error.hpp"

#include "detail/mesh_io_detail.hpp"
#include "detail/text_scan.hpp"

#include <zlib.h>

#include <Eigen/LU>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

namespace anatomesh::detail {

std::string inflate_exact(std::string_view data, std::uint64_t expected, const std::string& what) {
  if (expected > (std::uint64_t{1} << 34))
    throw FormatError(what + ": " + std::to_string(expected) +
                      " bytes declared, more than the 16 GiB cap");
  std::string out(static_cast<std::size_t>(expected) + 1, '\0');
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 32) != Z_OK) throw FormatError(what + ": cannot start zlib");
  std::size_t in_at = 0, out_at = 0;
  int rc = Z_OK;
  for (;;) {
    const std::size_t in_chunk = std::min<std::size_t>(data.size() - in_at, 1u << 30);
    const std::size_t out_chunk = std::min<std::size_t>(out.size() - out_at, 1u << 30);
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data() + in_at));
    zs.avail_in = static_cast<uInt>(in_chunk);
    zs.next_out = reinterpret_cast<Bytef*>(out.data() + out_at);
    zs.avail_out = static_cast<uInt>(out_chunk);
    rc = inflate(&zs, Z_NO_FLUSH);
    in_at += in_chunk - zs.avail_in;
    out_at += out_chunk - zs.avail_out;
    if (rc != Z_OK || out_at == out.size()) break;
  }
  const std::string zmsg = zs.msg ? zs.msg : "error";
  inflateEnd(&zs);
  if (out_at > expected)
    throw FormatError(what + ": compressed data inflate to more than the " +
                      std::to_string(expected) + " bytes declared");
  if (rc == Z_BUF_ERROR || (rc == Z_OK && out_at < expected))
    throw FormatError(what + ": compressed data cut: " + std::to_string(out_at) + " of " +
                      std::to_string(expected) + " bytes");
  if (rc != Z_STREAM_END)
    throw FormatError(what + ": corrupt compressed data (zlib: " + zmsg + ")");
  if (out_at != expected)
    throw FormatError(what + ": compressed data inflate to " + std::to_string(out_at) + " bytes, " +
                      std::to_string(expected) + " expected");
  out.resize(static_cast<std::size_t>(expected));
  return out;
}

namespace {

// ---- XML ------------------------------------------------------------------------------------

struct XmlNode {
  std::string name;
  std::vector<std::pair<std::string, std::string>> attrs;
  std::string text;
  std::vector<XmlNode> children;

  const std::string* attr(std::string_view n) const {
    for (const auto& [k, v] : attrs)
      if (k == n) return &v;
    return nullptr;
  }
  const XmlNode* child(std::string_view n) const {
    for (const auto& c : children)
      if (c.name == n) return &c;
    return nullptr;
  }
};

class XmlParser {
public:
  XmlParser(std::string_view s, const std::string& name) : s_(s), name_(name) {}

  XmlNode document() {
    skip_misc();
    if (!starts("<")) fail("no root element");
    XmlNode root = element(0);
    skip_misc();
    if (i_ != s_.size()) fail("content after the root element");
    return root;
  }

private:
  [[noreturn]] void fail(const std::string& why) const {
    std::int64_t line = 1;
    for (std::size_t k = 0; k < std::min(i_, s_.size()); ++k)
      line += s_[k] == '\n';
    throw FormatError(quoted(name_) + ": malformed GIFTI XML at line " + std::to_string(line) +
                      ": " + why);
  }
  bool starts(std::string_view p) const { return s_.substr(i_, p.size()) == p; }
  void skip_to(std::string_view end, const char* what) {
    const auto e = s_.find(end, i_);
    if (e == std::string_view::npos) fail(std::string("unterminated ") + what);
    i_ = e + end.size();
  }
  void skip_space() {
    while (i_ < s_.size() && is_blank(s_[i_]))
      ++i_;
  }
  /// Blanks, <?...?>, comments and <!DOCTYPE ...> (with an internal subset in [ ]).
  void skip_misc() {
    for (;;) {
      skip_space();
      if (starts("<?"))
        skip_to("?>", "processing instruction");
      else if (starts("<!--"))
        skip_to("-->", "comment");
      else if (starts("<!DOCTYPE")) {
        int depth = 0;
        for (; i_ < s_.size(); ++i_) {
          if (s_[i_] == '[')
            ++depth;
          else if (s_[i_] == ']')
            --depth;
          else if (s_[i_] == '>' && depth <= 0)
            break;
        }
        if (i_ >= s_.size()) fail("unterminated DOCTYPE");
        ++i_;
      } else
        return;
    }
  }
  std::string name() {
    const std::size_t b = i_;
    while (i_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[i_])) || s_[i_] == '_' ||
                              s_[i_] == ':' || s_[i_] == '-' || s_[i_] == '.'))
      ++i_;
    if (i_ == b) fail("expected a name");
    return std::string(s_.substr(b, i_ - b));
  }
  void append_decoded(std::string& out, std::string_view raw) {
    for (std::size_t k = 0; k < raw.size(); ++k) {
      if (raw[k] != '&') {
        out += raw[k];
        continue;
      }
      const auto semi = raw.find(';', k);
      if (semi == std::string_view::npos || semi - k > 12) fail("bad entity");
      const std::string_view ent = raw.substr(k + 1, semi - k - 1);
      if (ent == "lt")
        out += '<';
      else if (ent == "gt")
        out += '>';
      else if (ent == "amp")
        out += '&';
      else if (ent == "quot")
        out += '"';
      else if (ent == "apos")
        out += '\'';
      else if (!ent.empty() && ent[0] == '#') {
        unsigned v = 0;
        const bool hex = ent.size() > 1 && (ent[1] == 'x' || ent[1] == 'X');
        const auto digits = ent.substr(hex ? 2 : 1);
        const auto r =
            std::from_chars(digits.data(), digits.data() + digits.size(), v, hex ? 16 : 10);
        if (r.ec != std::errc() || r.ptr != digits.data() + digits.size() || v == 0 || v > 127)
          fail("unsupported character reference '&" + std::string(ent) + ";'");
        out += static_cast<char>(v);
      } else
        fail("unknown entity '&" + std::string(ent.substr(0, 12)) + ";'");
      k = semi;
    }
  }
  XmlNode element(int depth) {
    if (depth > 32) fail("elements nested deeper than 32");
    ++i_; // '<'
    XmlNode n;
    n.name = name();
    for (;;) {
      skip_space();
      if (starts("/>")) {
        i_ += 2;
        return n;
      }
      if (starts(">")) {
        ++i_;
        break;
      }
      std::string key = name();
      skip_space();
      if (!starts("=")) fail("attribute '" + key + "' without a value");
      ++i_;
      skip_space();
      if (i_ >= s_.size() || (s_[i_] != '"' && s_[i_] != '\'')) fail("unquoted attribute value");
      const char quote = s_[i_++];
      const auto e = s_.find(quote, i_);
      if (e == std::string_view::npos) fail("unterminated attribute value");
      std::string value;
      append_decoded(value, s_.substr(i_, e - i_));
      i_ = e + 1;
      n.attrs.emplace_back(std::move(key), std::move(value));
    }
    for (;;) {
      if (i_ >= s_.size()) fail("element <" + n.name + "> not closed");
      if (starts("</")) {
        i_ += 2;
        if (name() != n.name) fail("mismatched end tag for <" + n.name + ">");
        skip_space();
        if (!starts(">")) fail("bad end tag");
        ++i_;
        return n;
      }
      if (starts("<![CDATA[")) {
        const std::size_t b = i_ + 9;
        i_ = b;
        skip_to("]]>", "CDATA section");
        n.text.append(s_.substr(b, i_ - 3 - b));
      } else if (starts("<!--")) {
        skip_to("-->", "comment");
      } else if (starts("<?")) {
        skip_to("?>", "processing instruction");
      } else if (starts("<")) {
        n.children.push_back(element(depth + 1));
      } else {
        const auto e = s_.find('<', i_);
        const std::size_t end = e == std::string_view::npos ? s_.size() : e;
        append_decoded(n.text, s_.substr(i_, end - i_));
        i_ = end;
      }
    }
  }

  std::string_view s_;
  const std::string& name_;
  std::size_t i_ = 0;
};

// ---- data arrays ----------------------------------------------------------------------------

struct GiftiType {
  std::size_t size = 0;
  bool floating = false, is_signed = false;
};

GiftiType gifti_type(std::string_view t) {
  if (t.substr(0, 11) == "NIFTI_TYPE_") t.remove_prefix(11);
  if (t == "UINT8") return {1, false, false};
  if (t == "INT8") return {1, false, true};
  if (t == "INT16") return {2, false, true};
  if (t == "UINT16") return {2, false, false};
  if (t == "INT32") return {4, false, true};
  if (t == "UINT32") return {4, false, false};
  if (t == "INT64") return {8, false, true};
  if (t == "UINT64") return {8, false, false};
  if (t == "FLOAT32") return {4, true, true};
  if (t == "FLOAT64") return {8, true, true};
  return {};
}

std::string base64_decode(std::string_view text, const std::string& what) {
  std::string out;
  out.reserve(text.size() / 4 * 3 + 3);
  std::uint32_t acc = 0;
  int bits = 0, pad = 0;
  for (const char c : text) {
    if (is_blank(c)) continue;
    if (c == '=') {
      ++pad;
      continue;
    }
    const int v = base64_value(c);
    if (v < 0 || pad > 0) throw FormatError(what + ": bad Base64 data");
    acc = (acc << 6) | static_cast<std::uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out += static_cast<char>((acc >> bits) & 0xFF);
    }
  }
  if (pad > 2) throw FormatError(what + ": bad Base64 padding");
  return out;
}

double load_value(const char* p, const GiftiType& t, bool swap) {
  char b[8];
  std::memcpy(b, p, t.size);
  if (swap)
    for (std::size_t k = 0; k < t.size / 2; ++k)
      std::swap(b[k], b[t.size - 1 - k]);
  auto get = [&b](auto v) {
    std::memcpy(&v, b, sizeof v);
    return static_cast<double>(v);
  };
  if (t.floating) return t.size == 4 ? get(float{}) : get(double{});
  switch (t.size) {
  case 1:
    return t.is_signed ? get(std::int8_t{}) : get(std::uint8_t{});
  case 2:
    return t.is_signed ? get(std::int16_t{}) : get(std::uint16_t{});
  case 4:
    return t.is_signed ? get(std::int32_t{}) : get(std::uint32_t{});
  default:
    return t.is_signed ? get(std::int64_t{}) : get(std::uint64_t{});
  }
}

struct GiftiArray {
  std::int64_t rows = 0, cols = 1;
  std::vector<double> values; ///< row-major
  bool floating = false;
};

std::string attr_or(const XmlNode& n, std::string_view key, std::string fallback) {
  const std::string* v = n.attr(key);
  return v ? *v : fallback;
}

/// Dimensions, checked: rows × cols with rows, cols in [0, 2^31 − 1].
void array_dims(const XmlNode& n, const std::string& what, GiftiArray& a) {
  std::int64_t dims = 0;
  if (!parse_number(attr_or(n, "Dimensionality", ""), dims) || dims < 1 || dims > 2)
    throw FormatError(what + ": Dimensionality '" + attr_or(n, "Dimensionality", "").substr(0, 20) +
                      "' (1 or 2 expected)");
  std::int64_t d[2] = {0, 1};
  for (int k = 0; k < dims; ++k) {
    const std::string key = "Dim" + std::to_string(k);
    if (!parse_number(attr_or(n, key, ""), d[k]) || d[k] < 0 || d[k] > kMaxMeshElements)
      throw FormatError(what + ": " + key + " '" + attr_or(n, key, "").substr(0, 20) +
                        "' is not a count in [0, 2^31 - 1]");
  }
  a.rows = d[0];
  a.cols = d[1];
}

GiftiArray decode_array(const XmlNode& n, const std::string& what, const ExternalReader& external) {
  GiftiArray a;
  array_dims(n, what, a);
  const std::string type_name = attr_or(n, "DataType", "");
  const GiftiType type = gifti_type(type_name);
  if (type.size == 0)
    throw FormatError(what + ": unsupported DataType '" + type_name.substr(0, 30) + "'");
  a.floating = type.floating;
  const std::string order = attr_or(n, "ArrayIndexingOrder", "RowMajorOrder");
  bool column_major = false;
  if (order == "ColumnMajorOrder" || order == "GIFTI_IND_ORD_COL_MAJOR")
    column_major = true;
  else if (order != "RowMajorOrder" && order != "GIFTI_IND_ORD_ROW_MAJOR")
    throw FormatError(what + ": unknown ArrayIndexingOrder '" + order.substr(0, 30) + "'");
  const std::string endian = attr_or(n, "Endian", "LittleEndian");
  bool big = false;
  if (endian == "BigEndian" || endian == "GIFTI_ENDIAN_BIG")
    big = true;
  else if (endian != "LittleEndian" && endian != "GIFTI_ENDIAN_LITTLE")
    throw FormatError(what + ": unknown Endian '" + endian.substr(0, 30) + "'");
  const std::string enc = attr_or(n, "Encoding", "");
  const auto count = static_cast<std::uint64_t>(a.rows) * static_cast<std::uint64_t>(a.cols);
  const std::uint64_t bytes = count * type.size;
  const XmlNode* data = n.child("Data");
  const std::string_view text = data ? std::string_view(data->text) : std::string_view();
  std::vector<double> v;
  if (enc == "ASCII" || enc == "GIFTI_ENCODING_ASCII") {
    if (count > text.size() / 2 + 1)
      throw FormatError(what + ": " + std::to_string(count) +
                        " ASCII values declared, the Data "
                        "element has " +
                        std::to_string(text.size()) + " characters");
    const auto w = words(text);
    if (w.size() != count)
      throw FormatError(what + ": " + std::to_string(w.size()) + " ASCII values, " +
                        std::to_string(count) + " expected");
    v.resize(count);
    // Values take the declared DataType (FLOAT32 text rounds to float32, as readers that store
    // the array in its type do).
    for (std::size_t i = 0; i < count; ++i) {
      if (!parse_number(w[i], v[i]))
        throw FormatError(what + ": '" + std::string(w[i].substr(0, 20)) + "' is not a number");
      if (type.floating && type.size == 4) v[i] = static_cast<double>(static_cast<float>(v[i]));
      if (!type.floating && v[i] != std::floor(v[i]))
        throw FormatError(what + ": '" + std::string(w[i].substr(0, 20)) + "' is not an integer (" +
                          type_name + ")");
    }
  } else {
    std::string raw;
    if (enc == "Base64Binary" || enc == "GIFTI_ENCODING_B64BIN") {
      if (bytes > text.size())
        throw FormatError(what + ": " + std::to_string(bytes) +
                          " bytes declared, the Base64 data "
                          "hold at most " +
                          std::to_string(text.size() * 3 / 4));
      raw = base64_decode(text, what);
    } else if (enc == "GZipBase64Binary" || enc == "GIFTI_ENCODING_B64GZ") {
      const std::string z = base64_decode(text, what);
      if (bytes > 1100 * static_cast<std::uint64_t>(z.size()) + 64)
        throw FormatError(what + ": " + std::to_string(bytes) + " bytes declared, more than " +
                          std::to_string(z.size()) + " compressed bytes can hold");
      raw = inflate_exact(z, bytes, what);
    } else if (enc == "ExternalFileBinary" || enc == "GIFTI_ENCODING_EXTBIN") {
      const std::string file = attr_or(n, "ExternalFileName", "");
      std::int64_t offset = 0;
      const std::string off = attr_or(n, "ExternalFileOffset", "");
      if (!off.empty() && (!parse_number(off, offset) || offset < 0))
        throw FormatError(what + ": bad ExternalFileOffset '" + off.substr(0, 20) + "'");
      if (!external)
        throw FormatError(what + ": data in external file '" + file.substr(0, 100) +
                          "' (not available for data in memory)");
      raw = external(file, static_cast<std::uint64_t>(offset), bytes);
    } else {
      throw FormatError(what + ": unknown Encoding '" + enc.substr(0, 30) + "'");
    }
    if (raw.size() != bytes)
      throw FormatError(what + ": " + std::to_string(raw.size()) + " bytes of data, " +
                        std::to_string(bytes) + " expected (" + std::to_string(a.rows) + " x " +
                        std::to_string(a.cols) + " " + type_name + ")");
    const bool swap = big != (std::endian::native == std::endian::big);
    v.resize(count);
    for (std::size_t i = 0; i < count; ++i)
      v[i] = load_value(raw.data() + i * type.size, type, swap);
  }
  if (column_major && a.cols > 1) {
    a.values.resize(count);
    const auto rows = static_cast<std::size_t>(a.rows), cols = static_cast<std::size_t>(a.cols);
    for (std::size_t i = 0; i < rows; ++i)
      for (std::size_t j = 0; j < cols; ++j)
        a.values[i * cols + j] = v[j * rows + i];
  } else {
    a.values = std::move(v);
  }
  return a;
}

bool intent_is(const XmlNode& n, std::string_view name, std::string_view code) {
  const std::string intent = attr_or(n, "Intent", "");
  return intent == name || intent == code || intent == std::string(name.substr(6));
}

/// Applies the array's first CoordinateSystemTransformMatrix; returns the note on the spaces.
std::string apply_transform(const XmlNode& n, const std::string& what, TriMesh& mesh) {
  const XmlNode* t = n.child("CoordinateSystemTransformMatrix");
  if (!t) return "GIFTI RAS (no CoordinateSystemTransformMatrix)";
  const XmlNode* data = t->child("MatrixData");
  const auto w = words(data ? std::string_view(data->text) : std::string_view());
  Mat4d m;
  if (w.size() != 16)
    throw FormatError(what + ": MatrixData has " + std::to_string(w.size()) +
                      " numbers, 16 expected");
  for (int k = 0; k < 16; ++k)
    if (!parse_number(w[static_cast<std::size_t>(k)], m(k / 4, k % 4)) ||
        !std::isfinite(m(k / 4, k % 4)))
      throw FormatError(what + ": MatrixData value '" +
                        std::string(w[static_cast<std::size_t>(k)].substr(0, 20)) +
                        "' is not a finite number");
  if (std::abs(m(3, 0)) + std::abs(m(3, 1)) + std::abs(m(3, 2)) + std::abs(m(3, 3) - 1) > 1e-9)
    throw FormatError(what + ": MatrixData's last row is not 0 0 0 1");
  if (!(std::abs(m.topLeftCorner<3, 3>().determinant()) > 1e-12))
    throw FormatError(what + ": MatrixData is singular");
  for (auto& p : mesh.points)
    p = m.topLeftCorner<3, 3>() * p + m.topRightCorner<3, 1>();
  auto text = [&](const char* key) {
    const XmlNode* c = t->child(key);
    return c ? std::string(trim(c->text)) : std::string("?");
  };
  return "GIFTI RAS, " + text("DataSpace") + " mapped to " + text("TransformedSpace") +
         " by the file's CoordinateSystemTransformMatrix";
}

} // namespace

RawMesh parse_gifti(std::string_view bytes, const std::string& name,
                    const ExternalReader& external) {
  const std::string q = quoted(name);
  const XmlNode root = XmlParser(bytes, name).document();
  if (root.name != "GIFTI")
    throw FormatError(q + ": not a GIFTI file (root element <" + root.name.substr(0, 30) + ">)");
  const XmlNode *points = nullptr, *triangles = nullptr;
  std::string intents;
  for (const auto& c : root.children) {
    if (c.name != "DataArray") continue;
    if (!points && intent_is(c, "NIFTI_INTENT_POINTSET", "1008"))
      points = &c;
    else if (!triangles && intent_is(c, "NIFTI_INTENT_TRIANGLE", "1009"))
      triangles = &c;
    intents += (intents.empty() ? "" : ", ") + attr_or(c, "Intent", "?").substr(0, 40);
  }
  if (!points)
    throw FormatError(q + ": GIFTI file without a NIFTI_INTENT_POINTSET data array (found: " +
                      (intents.empty() ? std::string("no data arrays") : intents) +
                      "): not a surface");
  RawMesh raw;
  raw.declared = CoordinateSystem::RAS;
  const GiftiArray p = decode_array(*points, q + ": POINTSET array", external);
  if (p.cols != 3)
    throw FormatError(q + ": POINTSET array has " + std::to_string(p.cols) +
                      " columns, 3 expected");
  raw.mesh.points.resize(static_cast<std::size_t>(p.rows));
  for (std::size_t i = 0; i < raw.mesh.points.size(); ++i)
    raw.mesh.points[i] = Vec3d(p.values[3 * i], p.values[3 * i + 1], p.values[3 * i + 2]);
  raw.source_space = apply_transform(*points, q + ": POINTSET array", raw.mesh);
  if (triangles) {
    const GiftiArray t = decode_array(*triangles, q + ": TRIANGLE array", external);
    if (t.cols != 3)
      throw FormatError(q + ": TRIANGLE array has " + std::to_string(t.cols) +
                        " columns, 3 expected");
    if (t.floating) throw FormatError(q + ": TRIANGLE array has a floating-point DataType");
    const auto nv = static_cast<double>(raw.mesh.points.size());
    std::vector<std::int32_t> tri(3);
    for (std::size_t f = 0; f < static_cast<std::size_t>(t.rows); ++f) {
      for (std::size_t k = 0; k < 3; ++k) {
        const double id = t.values[3 * f + k];
        if (!(id >= 0 && id < nv))
          throw TopologyError(q + ": GIFTI triangle " + std::to_string(f) + " has vertex index " +
                              error_number(id) + " outside [0, " + error_number(nv - 1) + "]");
        tri[k] = static_cast<std::int32_t>(id);
      }
      add_polygon(raw.mesh, tri);
    }
  }
  return raw;
}

} // namespace anatomesh::detail
