// MetaImage and NRRD header checks (see meta_nrrd_check.hpp; the rules are in docs/formats.md).

#include "meta_nrrd_check.hpp"

#include "anatomesh/core/error.hpp"
#include "image_io_detail.hpp"

#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>

namespace fs = std::filesystem;

namespace anatomesh::detail {

// ================================================================ shared text helpers

namespace text {

std::string_view trim(std::string_view s) {
  const auto blank = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f'; };
  while (!s.empty() && blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && blank(s.back())) s.remove_suffix(1);
  return s;
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return out;
}

std::vector<std::string_view> tokens(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    const std::size_t b = i;
    while (i < s.size() && s[i] != ' ' && s[i] != '\t' && s[i] != '\r') ++i;
    if (i > b) out.push_back(s.substr(b, i - b));
  }
  return out;
}

std::optional<std::uint64_t> to_u64(std::string_view s) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty() || s.size() > 40) return std::nullopt;
  std::uint64_t v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return std::nullopt; // overflow too
  return v;
}

std::optional<std::int64_t> to_i64(std::string_view s) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty() || s.size() > 40) return std::nullopt;
  std::int64_t v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return std::nullopt;
  return v;
}

std::optional<double> to_double(std::string_view s) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty() || s.size() > 64) return std::nullopt;
  double v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec == std::errc::result_out_of_range) return std::numeric_limits<double>::infinity();
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return std::nullopt;
  return v;
}

std::optional<std::uint64_t> mul(std::uint64_t a, std::uint64_t b) {
  std::uint64_t r = 0;
  if (__builtin_mul_overflow(a, b, &r)) return std::nullopt;
  return r;
}

/// a · b₀ · b₁ ⋯, or nullopt when the product overflows 64 bits.
std::optional<std::uint64_t> product(std::uint64_t a, const std::vector<std::uint64_t>& bs) {
  for (const auto b : bs)
    if (__builtin_mul_overflow(a, b, &a)) return std::nullopt;
  return a;
}

std::string clip(std::string_view s) {
  std::string out;
  for (const char c : s.substr(0, 60)) out += (c >= 32 && c < 127) ? c : '?';
  if (s.size() > 60) out += "...";
  return out;
}

std::optional<std::string> path_problem(const std::string& name) {
  if (name.empty()) return "an empty name";
  if (name.front() == '/') return "an absolute path";
  const fs::path p(name);
  for (const auto& part : p)
    if (part == "..") return "a '..' component";
  return std::nullopt;
}

void check_data_name(const std::string& name, const std::string& shown, const std::string& key,
                     bool allow_external) {
  if (name.empty()) throw FormatError(shown + ": " + key + " names no file");
  if (allow_external) return;
  if (const auto why = path_problem(name))
    throw FormatError(shown + ": " + key + " '" + clip(name) + "' lies outside the header's folder (" +
                      *why + "); refused: data files are read from the header's folder only "
                      "(--allow-external-data, ImageReadOptions::allow_external_data, reads it)");
}

std::optional<std::string> expand_pattern(std::string_view fmt, std::int64_t k) {
  std::string out;
  int conversions = 0;
  for (std::size_t i = 0; i < fmt.size(); ++i) {
    if (fmt[i] != '%') {
      out += fmt[i];
      continue;
    }
    if (i + 1 < fmt.size() && fmt[i + 1] == '%') {
      out += '%';
      ++i;
      continue;
    }
    std::size_t j = i + 1;
    const bool zero = j < fmt.size() && fmt[j] == '0';
    std::size_t width = 0;
    while (j < fmt.size() && fmt[j] >= '0' && fmt[j] <= '9' && width < 100)
      width = width * 10 + static_cast<std::size_t>(fmt[j++] - '0');
    if (j >= fmt.size() || (fmt[j] != 'd' && fmt[j] != 'i' && fmt[j] != 'u') || width >= 100)
      return std::nullopt;
    if (++conversions > 1) return std::nullopt;
    std::string num = std::to_string(k < 0 ? -k : k);
    const std::size_t sign = k < 0 ? 1 : 0;
    if (zero && num.size() + sign < width) num.insert(0, width - num.size() - sign, '0');
    if (k < 0) num.insert(0, 1, '-');
    if (num.size() < width) num.insert(0, width - num.size(), ' ');
    out += num;
    i = j;
  }
  if (conversions != 1) return std::nullopt;
  return out;
}

bool orthonormal_columns(const std::vector<std::vector<double>>& cols, double tol) {
  for (std::size_t a = 0; a < cols.size(); ++a)
    for (std::size_t b = a; b < cols.size(); ++b) {
      double d = 0;
      for (std::size_t k = 0; k < cols[a].size() && k < cols[b].size(); ++k) d += cols[a][k] * cols[b][k];
      if (std::abs(d - (a == b ? 1.0 : 0.0)) > tol) return false;
    }
  return true;
}

} // namespace text

using namespace text;

namespace {

std::string size_text(const std::vector<std::uint64_t>& sizes) {
  std::string s;
  for (std::size_t a = 0; a < sizes.size(); ++a) s += (a ? "×" : "") + std::to_string(sizes[a]);
  return s;
}

std::string num(double v) { return error_number(v); }

/// The rest of `bytes` after `pos`, split into non-empty trimmed lines.
std::vector<std::string> rest_lines(std::string_view bytes, std::size_t pos) {
  std::vector<std::string> out;
  while (pos < bytes.size()) {
    std::size_t nl = bytes.find('\n', pos);
    if (nl == std::string_view::npos) nl = bytes.size();
    const auto l = trim(bytes.substr(pos, nl - pos));
    if (!l.empty()) out.emplace_back(l);
    pos = nl + 1;
  }
  return out;
}

/// Pieces for a list of data files each holding `each` bytes (raw: exact sizes checked here).
void add_file_pieces(CheckedHeader& h, const std::vector<std::string>& names, std::uint64_t each,
                     std::uint64_t skip, bool at_end, const std::string& shown, const std::string& key,
                     const HeaderEnv& env, bool check_raw) {
  for (const auto& name : names) {
    check_data_name(name, shown, key, env.allow_external_data);
    const auto size = env.size_of ? env.size_of(name) : std::nullopt;
    if (!size)
      throw IoError(shown + ": its data file '" + clip(name) + "' (" + key + ") does not exist");
    DataPiece p;
    p.name = name;
    p.skip = skip;
    p.at_end = at_end;
    p.bytes = each;
    if (check_raw) {
      const bool ok = at_end ? *size >= each : (*size >= skip && *size - skip == each);
      if (!ok)
        throw FormatError(shown + ": " + (*size < each + (at_end ? 0 : skip) ? "truncated" : "too long") +
                          " data file '" + clip(name) + "' (" + std::to_string(*size) +
                          " bytes, the header needs " + (at_end ? "at least " : "") +
                          std::to_string(each + (at_end ? 0 : skip)) +
                          (skip && !at_end ? ", " + std::to_string(skip) + " of them skipped" : std::string()) + ")");
      if (at_end) p.offset = *size - each;
    }
    h.pieces.push_back(std::move(p));
  }
}

// ================================================================ MetaImage

struct MetaType {
  const char* name;
  RawComponent c;
  int size;
};

constexpr MetaType kMetaTypes[] = {
    {"MET_UCHAR", RawComponent::u8, 1},       {"MET_CHAR", RawComponent::i8, 1},
    {"MET_ASCII_CHAR", RawComponent::i8, 1},  {"MET_SHORT", RawComponent::i16, 2},
    {"MET_USHORT", RawComponent::u16, 2},     {"MET_INT", RawComponent::i32, 4},
    {"MET_UINT", RawComponent::u32, 4},       {"MET_LONG", RawComponent::i32, 4},
    {"MET_ULONG", RawComponent::u32, 4},      {"MET_LONG_LONG", RawComponent::i64, 8},
    {"MET_ULONG_LONG", RawComponent::u64, 8}, {"MET_FLOAT", RawComponent::f32, 4},
    {"MET_DOUBLE", RawComponent::f64, 8},
};

struct MetaFields {
  std::map<std::string, std::string, std::less<>> kv;
  std::string data_value;
  std::size_t data_end = 0; ///< offset just after the ElementDataFile line
};

MetaFields meta_fields(std::string_view bytes, std::uint64_t file_size, const std::string& shown) {
  const std::string pre = shown + ": MetaImage header: ";
  MetaFields f;
  std::size_t pos = 0;
  int line_no = 0;
  while (true) {
    const std::size_t nl = bytes.find('\n', pos);
    if (nl == std::string_view::npos && bytes.size() < file_size)
      throw FormatError(pre + "no ElementDataFile within the first " + std::to_string(bytes.size()) + " bytes");
    const std::string_view line = trim(bytes.substr(pos, nl == std::string_view::npos ? bytes.size() - pos : nl - pos));
    ++line_no;
    if (line.empty()) {
      if (nl == std::string_view::npos) throw FormatError(pre + "no ElementDataFile (the header must end with it)");
      pos = nl + 1;
      continue;
    }
    const std::size_t eq = line.find('=');
    if (eq == std::string_view::npos || line.find('\0') != std::string_view::npos)
      throw FormatError(pre + "line " + std::to_string(line_no) + " '" + clip(line) + "' is not 'Key = Value'");
    const std::string key(trim(line.substr(0, eq)));
    const std::string_view val = trim(line.substr(eq + 1));
    if (key == "ElementDataFile") {
      f.data_value = std::string(val);
      f.data_end = nl == std::string_view::npos ? bytes.size() : nl + 1;
      return f;
    }
    if (!f.kv.emplace(key, std::string(val)).second)
      throw FormatError(pre + key + " is given twice");
    if (nl == std::string_view::npos) throw FormatError(pre + "no ElementDataFile (the header must end with it)");
    pos = nl + 1;
  }
}

std::vector<double> meta_numbers(const MetaFields& f, const char* key, std::size_t n, const std::string& pre) {
  const auto it = f.kv.find(key);
  std::vector<double> out;
  if (it == f.kv.end()) return out;
  const auto t = tokens(it->second);
  if (t.size() != n)
    throw FormatError(pre + key + " has " + std::to_string(t.size()) + " values, NDims needs " + std::to_string(n));
  for (const auto tok : t) {
    const auto v = to_double(tok);
    if (!v) throw FormatError(pre + key + " value '" + clip(tok) + "' is not a number");
    if (!std::isfinite(*v)) throw FormatError(pre + key + " = " + clip(it->second) + " (values must be finite)");
    out.push_back(*v);
  }
  return out;
}

const std::string* meta_any(const MetaFields& f, std::initializer_list<const char*> keys, const char** which) {
  for (const char* k : keys)
    if (const auto it = f.kv.find(k); it != f.kv.end()) {
      *which = k;
      return &it->second;
    }
  return nullptr;
}

/// Geometry fields: spacing, origin, matrix.
void meta_geometry(const MetaFields& f, int nd, const std::string& pre) {
  const auto n = static_cast<std::size_t>(nd);
  const char* sp_key = f.kv.count("ElementSpacing") ? "ElementSpacing" : "ElementSize";
  for (const double s : meta_numbers(f, sp_key, n, pre))
    if (!(s > 0))
      throw FormatError(pre + sp_key + " = " + clip(f.kv.at(sp_key)) + " (spacings must be positive and finite)");
  const char* which = nullptr;
  if (meta_any(f, {"Offset", "Position", "Origin"}, &which)) meta_numbers(f, which, n, pre);
  if (meta_any(f, {"TransformMatrix", "Rotation", "Orientation"}, &which)) {
    const auto m = meta_numbers(f, which, n * n, pre);
    std::vector<std::vector<double>> cols(n, std::vector<double>(n));
    for (std::size_t r = 0; r < n; ++r)
      for (std::size_t c = 0; c < n; ++c) cols[c][r] = m[r * n + c];
    if (!orthonormal_columns(cols, 1e-4))
      throw FormatError(pre + which + " = " + clip(f.kv.at(which)) +
                        " is not orthonormal (a rotation or reflection, within 1e-4)");
  }
}

/// NDims, DimSize, ElementType, channels → sizes, component, byte counts.
void meta_layout(const MetaFields& f, CheckedHeader& h, const std::string& pre) {
  const auto nd_it = f.kv.find("NDims");
  if (nd_it == f.kv.end()) throw FormatError(pre + "NDims is missing");
  const auto nd = to_i64(nd_it->second);
  if (!nd || *nd < 1 || *nd > 4)
    throw FormatError(pre + "NDims = " + clip(nd_it->second) + " (must be 1 to 4)");
  h.dimension = static_cast<int>(*nd);
  const auto ds = f.kv.find("DimSize");
  if (ds == f.kv.end()) throw FormatError(pre + "DimSize is missing");
  const auto t = tokens(ds->second);
  if (t.size() != static_cast<std::size_t>(*nd))
    throw FormatError(pre + "DimSize = " + clip(ds->second) + " has " + std::to_string(t.size()) +
                      " values, NDims = " + std::to_string(*nd));
  for (const auto tok : t) {
    const auto v = to_u64(tok);
    if (!v || *v < 1 || *v > (1ull << 31))
      throw FormatError(pre + "DimSize value '" + clip(tok) + "' (each must be 1 to 2^31)");
    h.sizes.push_back(*v);
  }
  const auto et = f.kv.find("ElementType");
  if (et == f.kv.end()) throw FormatError(pre + "ElementType is missing");
  std::string type = et->second;
  if (type.size() > 6 && type.compare(type.size() - 6, 6, "_ARRAY") == 0) type.resize(type.size() - 6);
  for (const auto& m : kMetaTypes)
    if (type == m.name) {
      h.component = m.c;
      h.component_size = m.size;
    }
  if (h.component == RawComponent::unknown)
    throw FormatError(pre + "ElementType = " + clip(et->second) +
                      " is not a numeric type (MET_UCHAR, MET_CHAR, MET_SHORT, MET_USHORT, MET_INT, MET_UINT, "
                      "MET_LONG, MET_ULONG, MET_LONG_LONG, MET_ULONG_LONG, MET_FLOAT or MET_DOUBLE)");
  if (const auto ch = f.kv.find("ElementNumberOfChannels"); ch != f.kv.end()) {
    const auto v = to_i64(ch->second);
    if (!v || *v < 1 || *v > 64)
      throw FormatError(pre + "ElementNumberOfChannels = " + clip(ch->second) + " (must be 1 to 64)");
    h.channels = static_cast<int>(*v);
  }
  const auto count = product(static_cast<std::uint64_t>(h.channels), h.sizes);
  const auto bytes = count ? mul(*count, static_cast<std::uint64_t>(h.component_size)) : std::nullopt;
  if (!bytes || *bytes > (1ull << 62))
    throw FormatError(pre + "DimSize = " + clip(ds->second) + " holds more samples than any file can");
  h.data_bytes = *bytes;
  h.what = size_text(h.sizes) + " " + component_name(h.component) +
           (h.channels > 1 ? "×" + std::to_string(h.channels) : std::string()) + " image";
}

bool meta_bool(const MetaFields& f, const char* key, bool fallback, const std::string& pre) {
  const auto it = f.kv.find(key);
  if (it == f.kv.end()) return fallback;
  const std::string v = lower(it->second);
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  throw FormatError(pre + key + " = " + clip(it->second) + " (True or False)");
}

/// LIST [nD] and pattern data files: how many files, how many bytes each.
std::pair<std::uint64_t, std::uint64_t> meta_split(const CheckedHeader& h, std::string_view dim_token,
                                                   const std::string& pre) {
  std::uint64_t file_dims = static_cast<std::uint64_t>(h.dimension - 1);
  if (!dim_token.empty()) {
    std::string_view d = dim_token;
    if (d.back() == 'D' || d.back() == 'd') d.remove_suffix(1);
    const auto v = to_i64(d);
    if (!v || *v < 1 || *v > h.dimension)
      throw FormatError(pre + "ElementDataFile: file dimension '" + clip(dim_token) + "' (must be 1 to NDims = " +
                        std::to_string(h.dimension) + ")");
    file_dims = static_cast<std::uint64_t>(*v);
  }
  if (h.dimension == 1) file_dims = 1;
  std::uint64_t files = 1;
  for (std::size_t a = file_dims; a < h.sizes.size(); ++a) files *= h.sizes[a];
  return {files, h.data_bytes / files};
}

} // namespace

CheckedHeader parse_metaimage_header(std::string_view bytes, std::uint64_t file_size,
                                     const std::string& shown, const HeaderEnv& env) {
  const std::string pre = shown + ": MetaImage header: ";
  const MetaFields f = meta_fields(bytes, file_size, shown);
  CheckedHeader h;
  if (const auto o = f.kv.find("ObjectType"); o != f.kv.end() && lower(o->second) != "image")
    throw FormatError(pre + "ObjectType = " + clip(o->second) + " (only Image is read)");
  meta_layout(f, h, pre);
  meta_geometry(f, h.dimension, pre);
  if (!meta_bool(f, "BinaryData", true, pre))
    throw FormatError(pre + "BinaryData = False: text MetaImage data are not read");
  const bool compressed = meta_bool(f, "CompressedData", false, pre);
  std::optional<std::uint64_t> csize;
  if (const auto it = f.kv.find("CompressedDataSize"); it != f.kv.end()) {
    csize = to_u64(it->second);
    if (!csize) throw FormatError(pre + "CompressedDataSize = " + clip(it->second) + " is not a byte count");
  }
  std::int64_t header_size = 0;
  if (const auto it = f.kv.find("HeaderSize"); it != f.kv.end()) {
    const auto v = to_i64(it->second);
    if (!v || *v < -1) throw FormatError(pre + "HeaderSize = " + clip(it->second) + " (-1 or a byte count)");
    header_size = *v;
  }
  h.coding = compressed ? DataCoding::zlib : DataCoding::raw;
  if (env.memory) env.memory(h.data_bytes, h.what);

  const std::string& dv = f.data_value;
  const auto dt = tokens(dv);
  if (dv.empty()) throw FormatError(pre + "ElementDataFile is empty");
  const bool local = dv == "LOCAL" || dv == "Local" || dv == "local";
  const bool list = !dt.empty() && (dt[0] == "LIST" || dt[0] == "List" || dt[0] == "list");
  if (!local && !list && !trim(bytes.substr(std::min(f.data_end, bytes.size()))).empty())
    throw FormatError(pre + "ElementDataFile must be the last field (text follows it)");
  if ((list || dv.find('%') != std::string::npos) && compressed)
    throw FormatError(pre + "compressed data in several files (ElementDataFile = " + clip(dv) + ") are not read");
  if (local) {
    DataPiece p;
    p.offset = f.data_end;
    const std::uint64_t left = file_size - std::min<std::uint64_t>(file_size, p.offset);
    if (compressed) {
      if (!csize || *csize != left)
        throw FormatError(pre + "CompressedDataSize = " + (csize ? std::to_string(*csize) : std::string("(missing)")) +
                          ", but " + std::to_string(left) + " bytes of compressed data follow the header");
      p.stored = left;
    } else if (left != h.data_bytes) {
      throw FormatError(shown + ": " + (left < h.data_bytes ? "truncated" : "too long") + " MetaImage data (" +
                        std::to_string(left) + " bytes of pixel data, the header needs " +
                        std::to_string(h.data_bytes) + ")");
    }
    p.bytes = h.data_bytes;
    h.pieces.push_back(p);
    return h;
  }
  if (list) {
    if (dt.size() > 2) throw FormatError(pre + "ElementDataFile = " + clip(dv) + " (LIST [nD])");
    const auto [files, each] = meta_split(h, dt.size() == 2 ? dt[1] : std::string_view(), pre);
    const auto names = rest_lines(bytes, f.data_end);
    if (bytes.size() < file_size) throw FormatError(pre + "the LIST of data files is too long");
    if (names.size() != files)
      throw FormatError(pre + "ElementDataFile = LIST names " + std::to_string(names.size()) +
                        " files, the image needs " + std::to_string(files));
    add_file_pieces(h, names, each, 0, false, shown, "ElementDataFile", env, true);
    return h;
  }
  if (dv.find('%') != std::string::npos) {
    if (dt.size() < 3 || dt.size() > 5)
      throw FormatError(pre + "ElementDataFile = " + clip(dv) + " (pattern min max [step [nD]])");
    const auto lo = to_i64(dt[1]), hi = to_i64(dt[2]);
    const auto step = dt.size() >= 4 ? to_i64(dt[3]) : std::optional<std::int64_t>(1);
    if (!lo || !hi || !step || *step < 1 || *hi < *lo || *lo < -1000000000 || *hi > 1000000000)
      throw FormatError(pre + "ElementDataFile = " + clip(dv) + ": min, max and step must be integers, min <= max, step >= 1");
    const auto [files, each] = meta_split(h, dt.size() == 5 ? dt[4] : std::string_view(), pre);
    const std::uint64_t named = static_cast<std::uint64_t>((*hi - *lo) / *step + 1);
    if (named != files)
      throw FormatError(pre + "ElementDataFile = " + clip(dv) + " names " + std::to_string(named) +
                        " files, the image needs " + std::to_string(files));
    std::vector<std::string> names;
    for (std::int64_t k = *lo; k <= *hi; k += *step) {
      const auto n = expand_pattern(dt[0], k);
      if (!n) throw FormatError(pre + "ElementDataFile pattern '" + clip(dt[0]) + "' needs exactly one %d");
      names.push_back(*n);
    }
    add_file_pieces(h, names, each, 0, false, shown, "ElementDataFile", env, true);
    return h;
  }
  // One data file (the whole value: names may hold spaces).
  check_data_name(dv, shown, "ElementDataFile", env.allow_external_data);
  const auto size = env.size_of ? env.size_of(dv) : std::nullopt;
  if (!size) throw IoError(shown + ": its data file '" + clip(dv) + "' does not exist");
  DataPiece p;
  p.name = dv;
  p.bytes = h.data_bytes;
  if (compressed) {
    if (header_size == -1) throw FormatError(pre + "HeaderSize = -1 with compressed data");
    p.offset = static_cast<std::uint64_t>(header_size);
    const std::uint64_t left = *size - std::min(*size, p.offset);
    if (!csize || *csize != left)
      throw FormatError(pre + "CompressedDataSize = " + (csize ? std::to_string(*csize) : std::string("(missing)")) +
                        ", but its data file '" + clip(dv) + "' holds " + std::to_string(left) +
                        " bytes of compressed data");
    p.stored = left;
  } else {
    add_file_pieces(h, {dv}, h.data_bytes, header_size > 0 ? static_cast<std::uint64_t>(header_size) : 0,
                    header_size == -1, shown, "ElementDataFile", env, true);
    return h;
  }
  h.pieces.push_back(p);
  return h;
}

// ================================================================ NRRD

namespace {

struct NrrdType {
  std::initializer_list<const char*> names;
  RawComponent c;
  int size;
};

const NrrdType kNrrdTypes[] = {
    {{"signed char", "int8", "int8_t"}, RawComponent::i8, 1},
    {{"uchar", "unsigned char", "uint8", "uint8_t"}, RawComponent::u8, 1},
    {{"short", "short int", "signed short", "signed short int", "int16", "int16_t"}, RawComponent::i16, 2},
    {{"ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"}, RawComponent::u16, 2},
    {{"int", "signed int", "int32", "int32_t"}, RawComponent::i32, 4},
    {{"uint", "unsigned int", "uint32", "uint32_t"}, RawComponent::u32, 4},
    {{"longlong", "long long", "long long int", "signed long long", "signed long long int", "int64", "int64_t"},
     RawComponent::i64, 8},
    {{"ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t"}, RawComponent::u64, 8},
    {{"float"}, RawComponent::f32, 4},
    {{"double"}, RawComponent::f64, 8},
};

struct NrrdFields {
  std::map<std::string, std::string, std::less<>> kv; ///< lower-case field → value
  std::size_t header_end = 0;                          ///< first data byte (attached)
  bool blank_line = false;                             ///< the header ended with a blank line
  std::vector<std::string> list;                       ///< names after "data file: LIST"
};

NrrdFields nrrd_fields(std::string_view bytes, std::uint64_t file_size, const std::string& shown) {
  const std::string pre = shown + ": NRRD header: ";
  if (bytes.size() < 8 || bytes.substr(0, 7) != "NRRD000" || bytes[7] < '1' || bytes[7] > '9')
    throw FormatError(shown + ": not a NRRD file (no NRRD000x magic)");
  NrrdFields f;
  std::size_t pos = bytes.find('\n');
  pos = pos == std::string_view::npos ? bytes.size() : pos + 1;
  int line_no = 1;
  while (pos < bytes.size()) {
    std::size_t nl = bytes.find('\n', pos);
    if (nl == std::string_view::npos) {
      if (bytes.size() < file_size) throw FormatError(pre + "no blank line ends the header within its first " +
                                                      std::to_string(bytes.size()) + " bytes");
      nl = bytes.size();
    }
    std::string_view line = bytes.substr(pos, nl - pos);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    ++line_no;
    pos = nl + 1;
    if (line.empty()) {
      f.blank_line = true;
      break;
    }
    if (line.front() == '#') continue;
    const std::size_t colon = line.find(':');
    if (colon == std::string_view::npos)
      throw FormatError(pre + "line " + std::to_string(line_no) + " '" + clip(line) + "' is not 'field: value'");
    if (colon + 1 < line.size() && line[colon + 1] == '=') continue; // key:=value
    const std::string key = lower(trim(line.substr(0, colon)));
    const std::string val(trim(line.substr(colon + 1)));
    if (!f.kv.emplace(key, val).second) throw FormatError(pre + "field '" + clip(key) + "' is given twice");
    if ((key == "data file" || key == "datafile") && !tokens(val).empty() && lower(tokens(val)[0]) == "list") {
      if (bytes.size() < file_size) throw FormatError(pre + "the LIST of data files is too long");
      f.list = rest_lines(bytes, pos);
      pos = bytes.size();
      break;
    }
  }
  f.header_end = std::min(pos, bytes.size());
  return f;
}

const std::string* nrrd_get(const NrrdFields& f, std::initializer_list<const char*> keys) {
  for (const char* k : keys)
    if (const auto it = f.kv.find(k); it != f.kv.end()) return &it->second;
  return nullptr;
}

/// "(1,0,0)" → numbers; nullopt when malformed.
std::optional<std::vector<double>> nrrd_vector(std::string_view s) {
  if (s.size() < 2 || s.front() != '(' || s.back() != ')') return std::nullopt;
  s = s.substr(1, s.size() - 2);
  std::vector<double> out;
  while (true) {
    const std::size_t c = s.find(',');
    const auto v = to_double(trim(s.substr(0, c)));
    if (!v) return std::nullopt;
    out.push_back(*v);
    if (c == std::string_view::npos) break;
    s.remove_prefix(c + 1);
  }
  return out;
}

/// "(1,0,0) none (0, 1, 0)" → tokens (vectors may hold blanks).
std::vector<std::string> nrrd_vector_tokens(std::string_view s) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t')) ++i;
    if (i >= s.size()) break;
    std::size_t e = i;
    if (s[i] == '(') {
      e = s.find(')', i);
      e = e == std::string_view::npos ? s.size() : e + 1;
    } else {
      while (e < s.size() && s[e] != ' ' && s[e] != '\t') ++e;
    }
    std::string t;
    for (const char c : s.substr(i, e - i))
      if (c != ' ' && c != '\t') t += c;
    out.push_back(t);
    i = e;
  }
  return out;
}

bool nrrd_domain_kind(const std::string& k) {
  const std::string l = lower(k);
  return l == "domain" || l == "space" || l == "time" || l == "???" || l == "none" || l.empty();
}

int nrrd_space_dimension(const NrrdFields& f, const std::string& pre) {
  if (const auto* sd = nrrd_get(f, {"space dimension"})) {
    const auto v = to_i64(*sd);
    if (!v || *v < 1 || *v > 16) throw FormatError(pre + "space dimension = " + clip(*sd) + " (must be 1 to 16)");
    return static_cast<int>(*v);
  }
  if (const auto* sp = nrrd_get(f, {"space"})) {
    const std::string l = lower(*sp);
    static const char* three[] = {"right-anterior-superior", "ras", "left-anterior-superior", "las",
                                  "left-posterior-superior", "lps", "scanner-xyz", "3d-right-handed",
                                  "3d-left-handed"};
    static const char* four[] = {"right-anterior-superior-time", "rast", "left-anterior-superior-time", "last",
                                 "left-posterior-superior-time", "lpst", "scanner-xyz-time",
                                 "3d-right-handed-time", "3d-left-handed-time"};
    for (const char* n : three)
      if (l == n) return 3;
    for (const char* n : four)
      if (l == n) return 4;
    throw FormatError(pre + "space = " + clip(*sp) + " is not a known space");
  }
  return 0;
}

/// space directions, space origin, spacings: finite, positive, no `none` on domain axes,
/// orthonormal directions.
void nrrd_geometry(const NrrdFields& f, const std::vector<bool>& domain, const std::string& pre) {
  const std::size_t nd = domain.size();
  const int sdim = nrrd_space_dimension(f, pre);
  const auto* dirs = nrrd_get(f, {"space directions"});
  const auto* spacings = nrrd_get(f, {"spacings"});
  if (dirs && spacings) throw FormatError(pre + "both 'space directions' and 'spacings' are given");
  if (dirs) {
    if (sdim == 0) throw FormatError(pre + "'space directions' without 'space' or 'space dimension'");
    const auto t = nrrd_vector_tokens(*dirs);
    if (t.size() != nd)
      throw FormatError(pre + "space directions has " + std::to_string(t.size()) + " entries, dimension = " +
                        std::to_string(nd));
    std::vector<std::vector<double>> cols;
    for (std::size_t a = 0; a < nd; ++a) {
      if (lower(t[a]) == "none") {
        if (domain[a])
          throw FormatError(pre + "space directions of axis " + std::to_string(a) +
                            " is 'none' (a spatial axis needs its direction and spacing)");
        continue;
      }
      const auto v = nrrd_vector(t[a]);
      if (!v || v->size() != static_cast<std::size_t>(sdim))
        throw FormatError(pre + "space directions entry '" + clip(t[a]) + "' is not a vector of " +
                          std::to_string(sdim) + " numbers");
      double n2 = 0;
      for (const double x : *v) {
        if (!std::isfinite(x)) throw FormatError(pre + "space directions entry '" + clip(t[a]) + "' is not finite");
        n2 += x * x;
      }
      if (!(n2 > 0)) throw FormatError(pre + "space directions of axis " + std::to_string(a) + " is zero");
      if (!domain[a]) throw FormatError(pre + "space directions of non-spatial axis " + std::to_string(a) + " must be 'none'");
      std::vector<double> u = *v;
      for (auto& x : u) x /= std::sqrt(n2);
      cols.push_back(u);
    }
    if (!orthonormal_columns(cols, 1e-4))
      throw FormatError(pre + "space directions = " + clip(*dirs) + " are not orthogonal (within 1e-4)");
  }
  if (spacings) {
    const auto t = tokens(*spacings);
    if (t.size() != nd)
      throw FormatError(pre + "spacings has " + std::to_string(t.size()) + " values, dimension = " + std::to_string(nd));
    for (std::size_t a = 0; a < nd; ++a) {
      const auto v = to_double(t[a]);
      if (!v) throw FormatError(pre + "spacings value '" + clip(t[a]) + "' is not a number");
      if (domain[a] && !(*v > 0 && std::isfinite(*v)))
        throw FormatError(pre + "spacings = " + clip(*spacings) + ": axis " + std::to_string(a) + " has " + num(*v) +
                          " (the spacing of a spatial axis must be positive and finite)");
    }
  }
  if (const auto* org = nrrd_get(f, {"space origin"})) {
    if (sdim == 0) throw FormatError(pre + "'space origin' without 'space' or 'space dimension'");
    const auto v = nrrd_vector(trim(*org));
    if (!v || v->size() != static_cast<std::size_t>(sdim))
      throw FormatError(pre + "space origin = " + clip(*org) + " is not a vector of " + std::to_string(sdim) + " numbers");
    for (const double x : *v)
      if (!std::isfinite(x)) throw FormatError(pre + "space origin = " + clip(*org) + " (must be finite)");
  }
}

/// type, dimension, sizes, kinds → layout.
std::vector<bool> nrrd_layout(const NrrdFields& f, CheckedHeader& h, const std::string& pre) {
  const auto* type = nrrd_get(f, {"type"});
  if (!type) throw FormatError(pre + "'type' is missing");
  const std::string tl = lower(*type);
  for (const auto& t : kNrrdTypes)
    for (const char* n : t.names)
      if (tl == n) {
        h.component = t.c;
        h.component_size = t.size;
      }
  if (h.component == RawComponent::unknown)
    throw FormatError(pre + "type = " + clip(*type) + " is not a numeric sample type");
  const auto* dim = nrrd_get(f, {"dimension"});
  if (!dim) throw FormatError(pre + "'dimension' is missing");
  const auto d = to_i64(*dim);
  if (!d || *d < 1 || *d > 16) throw FormatError(pre + "dimension = " + clip(*dim) + " (must be 1 to 16)");
  h.dimension = static_cast<int>(*d);
  const auto* sizes = nrrd_get(f, {"sizes"});
  if (!sizes) throw FormatError(pre + "'sizes' is missing");
  const auto t = tokens(*sizes);
  if (t.size() != static_cast<std::size_t>(*d))
    throw FormatError(pre + "sizes = " + clip(*sizes) + " has " + std::to_string(t.size()) +
                      " values, dimension = " + std::to_string(*d));
  std::optional<std::uint64_t> count = 1;
  for (const auto tok : t) {
    const auto v = to_u64(tok);
    if (!v || *v < 1 || *v > (1ull << 40))
      throw FormatError(pre + "sizes value '" + clip(tok) + "' (each must be 1 to 2^40)");
    h.sizes.push_back(*v);
    count = count ? mul(*count, *v) : std::nullopt;
  }
  const auto bytes = count ? mul(*count, static_cast<std::uint64_t>(h.component_size)) : std::nullopt;
  if (!bytes || *bytes > (1ull << 62))
    throw FormatError(pre + "sizes = " + clip(*sizes) + " hold more samples than any file can");
  h.data_bytes = *bytes;
  h.what = size_text(h.sizes) + " " + component_name(h.component) + " image";
  std::vector<bool> domain(h.sizes.size(), true);
  if (const auto* kinds = nrrd_get(f, {"kinds"})) {
    const auto k = tokens(*kinds);
    if (k.size() != h.sizes.size())
      throw FormatError(pre + "kinds has " + std::to_string(k.size()) + " values, dimension = " + std::to_string(*d));
    for (std::size_t a = 0; a < k.size(); ++a) domain[a] = nrrd_domain_kind(std::string(k[a]));
  }
  return domain;
}

/// Where the data are: attached, one file, a pattern or a LIST.
void nrrd_pieces(const NrrdFields& f, CheckedHeader& h, std::uint64_t file_size, const std::string& shown,
                 const HeaderEnv& env, std::int64_t byte_skip, std::uint64_t line_skip) {
  const std::string pre = shown + ": NRRD header: ";
  const bool raw = h.coding == DataCoding::raw;
  const bool check_raw = raw && line_skip == 0;
  const std::uint64_t skip = byte_skip > 0 ? static_cast<std::uint64_t>(byte_skip) : 0;
  const bool at_end = byte_skip == -1;
  const auto* df = nrrd_get(f, {"data file", "datafile"});
  if (!df) {
    if (!f.blank_line) throw FormatError(pre + "no data: neither a blank line before attached data nor a 'data file'");
    DataPiece p;
    p.offset = f.header_end;
    p.line_skip = line_skip;
    p.skip = skip;
    p.at_end = at_end;
    p.bytes = h.data_bytes;
    const std::uint64_t left = file_size - std::min<std::uint64_t>(file_size, p.offset);
    if (check_raw && (at_end ? left < h.data_bytes : left != skip + h.data_bytes))
      throw FormatError(shown + ": " + (left < skip + h.data_bytes ? "truncated" : "too long") + " NRRD data (" +
                        std::to_string(left) + " bytes after the header, the header needs " +
                        (at_end ? "at least " : "") + std::to_string(h.data_bytes + (at_end ? 0 : skip)) + ")");
    if (check_raw && at_end) p.offset = file_size - h.data_bytes;
    h.pieces.push_back(p);
    return;
  }
  const auto t = tokens(*df);
  std::vector<std::string> names;
  std::string_view subdim;
  if (!t.empty() && lower(t[0]) == "list") {
    if (t.size() > 2) throw FormatError(pre + "data file = " + clip(*df) + " (LIST [subdim])");
    if (t.size() == 2) subdim = t[1];
    names = f.list;
  } else if (t.size() >= 4 && t[0].find('%') != std::string_view::npos) {
    if (t.size() > 5) throw FormatError(pre + "data file = " + clip(*df) + " (format min max step [subdim])");
    const auto lo = to_i64(t[1]), hi = to_i64(t[2]), step = to_i64(t[3]);
    if (!lo || !hi || !step || *step == 0 || *lo < -1000000000 || *hi > 1000000000 || *hi < -1000000000 ||
        *lo > 1000000000 || (*step > 0 ? *hi < *lo : *hi > *lo))
      throw FormatError(pre + "data file = " + clip(*df) + ": min, max and step must be integers reaching max");
    if (t.size() == 5) subdim = t[4];
    const std::int64_t n = (*hi - *lo) / *step + 1;
    if (n > 10000000) throw FormatError(pre + "data file = " + clip(*df) + " names too many files");
    for (std::int64_t k = 0; k < n; ++k) {
      const auto name = expand_pattern(t[0], *lo + k * *step);
      if (!name) throw FormatError(pre + "data file format '" + clip(t[0]) + "' needs exactly one %d");
      names.push_back(*name);
    }
  } else {
    check_data_name(*df, shown, "data file", env.allow_external_data);
    names.push_back(*df);
    subdim = "whole";
  }
  std::uint64_t file_axes = static_cast<std::uint64_t>(h.dimension) - (h.dimension > 1 ? 1 : 0);
  if (subdim == "whole") {
    file_axes = static_cast<std::uint64_t>(h.dimension);
  } else if (!subdim.empty()) {
    const auto v = to_i64(subdim);
    if (!v || *v < 1 || *v > h.dimension)
      throw FormatError(pre + "data file subdim '" + clip(subdim) + "' (must be 1 to dimension = " +
                        std::to_string(h.dimension) + ")");
    file_axes = static_cast<std::uint64_t>(*v);
  }
  std::uint64_t files = 1;
  for (std::size_t a = file_axes; a < h.sizes.size(); ++a) files *= h.sizes[a];
  if (names.size() != files)
    throw FormatError(pre + "data file = " + clip(*df) + " names " + std::to_string(names.size()) +
                      " files, the image needs " + std::to_string(files));
  const std::size_t first = h.pieces.size();
  add_file_pieces(h, names, h.data_bytes / files, skip, at_end, shown, "data file", env, check_raw);
  for (std::size_t k = first; k < h.pieces.size(); ++k) h.pieces[k].line_skip = line_skip;
}

} // namespace

CheckedHeader parse_nrrd_header(std::string_view bytes, std::uint64_t file_size, const std::string& shown,
                                const HeaderEnv& env) {
  const std::string pre = shown + ": NRRD header: ";
  const NrrdFields f = nrrd_fields(bytes, file_size, shown);
  CheckedHeader h;
  const std::vector<bool> domain = nrrd_layout(f, h, pre);
  if (std::count(domain.begin(), domain.end(), true) == 0)
    throw FormatError(pre + "no spatial axis (kinds)");
  nrrd_geometry(f, domain, pre);
  const auto* enc = nrrd_get(f, {"encoding"});
  if (!enc) throw FormatError(pre + "'encoding' is missing");
  const std::string e = lower(*enc);
  if (e == "raw") h.coding = DataCoding::raw;
  else if (e == "gzip" || e == "gz") h.coding = DataCoding::gzip;
  else if (e == "ascii" || e == "text" || e == "txt") h.coding = DataCoding::ascii;
  else if (e == "hex") h.coding = DataCoding::hex;
  else if (e == "bzip2" || e == "bz2")
    throw FormatError(pre + "encoding = " + clip(*enc) + ": bzip2-compressed NRRD data cannot be read "
                      "(ITK's NrrdIO has no bzip2); recompress it with gzip, e.g. `unu save -e gzip`");
  else throw FormatError(pre + "encoding = " + clip(*enc) + " (raw, ascii, hex or gzip)");
  if (h.component_size > 1 && h.coding != DataCoding::ascii) {
    const auto* endian = nrrd_get(f, {"endian"});
    if (!endian) throw FormatError(pre + "'endian' is missing (needed for " + component_name(h.component) + " samples)");
    if (lower(*endian) != "little" && lower(*endian) != "big")
      throw FormatError(pre + "endian = " + clip(*endian) + " (little or big)");
  }
  std::int64_t byte_skip = 0;
  if (const auto* bs = nrrd_get(f, {"byte skip", "byteskip"})) {
    const auto v = to_i64(*bs);
    if (!v || *v < -1 || *v > (1ll << 50)) throw FormatError(pre + "byte skip = " + clip(*bs) + " (-1 or a byte count)");
    if (*v == -1 && h.coding != DataCoding::raw) throw FormatError(pre + "byte skip = -1 needs raw encoding");
    byte_skip = *v;
  }
  std::uint64_t line_skip = 0;
  if (const auto* ls = nrrd_get(f, {"line skip", "lineskip"})) {
    const auto v = to_u64(*ls);
    if (!v || *v > (1ull << 40)) throw FormatError(pre + "line skip = " + clip(*ls) + " (a line count)");
    line_skip = *v;
  }
  if (env.memory) env.memory(h.data_bytes, h.what);
  nrrd_pieces(f, h, file_size, shown, env, byte_skip, line_skip);
  return h;
}

// ================================================================ file layer

std::optional<std::uint64_t> inflate_count(const fs::path& file, std::uint64_t offset,
                                           std::optional<std::uint64_t> in_bytes, std::uint64_t expect,
                                           bool gzip, bool allow_trailing) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return std::nullopt;
  in.seekg(static_cast<std::streamoff>(offset));
  if (!in) return std::nullopt;
  z_stream z{};
  if (inflateInit2(&z, gzip ? 15 + 16 : 15 + 32) != Z_OK) return std::nullopt;
  std::vector<unsigned char> ibuf(1 << 16), obuf(1 << 16);
  std::uint64_t left = in_bytes ? *in_bytes : std::numeric_limits<std::uint64_t>::max();
  std::uint64_t out = 0;
  int rc = Z_OK;
  bool input_done = false;
  while (rc != Z_STREAM_END && out <= expect) {
    if (z.avail_in == 0 && !input_done) {
      const auto want = static_cast<std::streamsize>(std::min<std::uint64_t>(left, ibuf.size()));
      in.read(reinterpret_cast<char*>(ibuf.data()), want);
      const auto got = static_cast<std::uint64_t>(in.gcount());
      left -= got;
      z.next_in = ibuf.data();
      z.avail_in = static_cast<uInt>(got);
      if (got == 0 || left == 0) input_done = got == 0 || left == 0;
      if (got == 0) break;
    }
    z.next_out = obuf.data();
    z.avail_out = static_cast<uInt>(obuf.size());
    rc = inflate(&z, Z_NO_FLUSH);
    out += obuf.size() - z.avail_out;
    if (rc == Z_BUF_ERROR && z.avail_in == 0 && input_done) break;
    if (rc != Z_OK && rc != Z_STREAM_END && rc != Z_BUF_ERROR) break;
  }
  const bool ended = rc == Z_STREAM_END;
  const bool trailing = z.avail_in > 0 || (in_bytes && left > 0);
  inflateEnd(&z);
  if (out > expect) return out;
  if (!ended || (trailing && !allow_trailing)) return std::nullopt;
  return out;
}

namespace {

std::string quoted_path(const fs::path& p) { return "'" + p.string() + "'"; }

std::uint64_t size_or_zero(const fs::path& p) {
  std::error_code ec;
  const auto n = fs::file_size(p, ec);
  return ec ? 0 : static_cast<std::uint64_t>(n);
}

/// The file's first `cap` bytes (all of it when shorter).
std::string read_prefix(const fs::path& file, std::uint64_t cap) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw IoError("cannot read " + quoted_path(file) + ": permission denied or unreadable");
  std::string s(static_cast<std::size_t>(std::min(cap, size_or_zero(file))), '\0');
  in.read(s.data(), static_cast<std::streamsize>(s.size()));
  s.resize(static_cast<std::size_t>(in.gcount()));
  return s;
}

bool inside(const fs::path& dir, const fs::path& p) {
  std::error_code ec;
  const fs::path d = fs::weakly_canonical(dir, ec), q = fs::weakly_canonical(p, ec);
  auto a = d.begin(), b = q.begin();
  for (; a != d.end() && b != q.end(); ++a, ++b)
    if (a->empty()) break;
    else if (*a != *b) return false;
  return a == d.end() || a->empty();
}

HeaderEnv file_env(const fs::path& file, const ImageReadOptions& opt) {
  HeaderEnv env;
  const fs::path dir = file.has_parent_path() ? file.parent_path() : fs::path(".");
  env.allow_external_data = opt.allow_external_data;
  env.size_of = [dir, file, allow = opt.allow_external_data](const std::string& name) -> std::optional<std::uint64_t> {
    const fs::path p = dir / name;
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) return std::nullopt;
    if (!allow && !inside(dir, p))
      throw FormatError(quoted_path(file) + ": its data file '" + name + "' links outside the header's folder; "
                        "refused (--allow-external-data, ImageReadOptions::allow_external_data, reads it)");
    return size_or_zero(p);
  };
  env.memory = [&opt, file](std::uint64_t bytes, const std::string& what) { check_memory(bytes, opt, file, what); };
  return env;
}

fs::path piece_path(const fs::path& file, const DataPiece& p) {
  if (p.name.empty()) return file;
  return (file.has_parent_path() ? file.parent_path() : fs::path(".")) / p.name;
}

/// Moves past `lines` newlines from `offset`; nullopt when the file ends first.
std::optional<std::uint64_t> skip_lines(const fs::path& f, std::uint64_t offset, std::uint64_t lines) {
  std::ifstream in(f, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(offset));
  std::uint64_t pos = offset;
  char c;
  while (lines > 0 && in.get(c)) {
    ++pos;
    if (c == '\n') --lines;
  }
  if (lines > 0) return std::nullopt;
  return pos;
}

/// ascii: numbers; hex: digit pairs. Counts what the file holds from `offset` (capped).
std::uint64_t count_text(const fs::path& f, std::uint64_t offset, bool hex, std::uint64_t cap, bool& bad) {
  std::ifstream in(f, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(offset));
  std::uint64_t n = 0;
  bool in_token = false;
  char c;
  while (n <= cap && in.get(c)) {
    const bool blank = c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == ',';
    if (hex) {
      if (std::isxdigit(static_cast<unsigned char>(c))) ++n;
      else if (!blank) bad = true;
      continue;
    }
    if (!blank && !in_token) ++n;
    in_token = !blank;
  }
  return hex ? n / 2 : n;
}

void check_pieces(const fs::path& file, const CheckedHeader& h, const char* format) {
  for (const DataPiece& p : h.pieces) {
    const fs::path path = piece_path(file, p);
    const std::string where = p.name.empty() ? quoted_path(file) : quoted_path(path) + " (data of " + quoted_path(file) + ")";
    std::uint64_t start = p.offset;
    if (p.line_skip > 0) {
      const auto s = skip_lines(path, p.offset, p.line_skip);
      if (!s) throw FormatError(where + ": truncated " + format + " data (fewer lines than its line skip)");
      start = *s;
    }
    switch (h.coding) {
    case DataCoding::raw: {
      if (p.line_skip == 0) break; // exact sizes checked by the parser
      const std::uint64_t left = size_or_zero(path) - std::min(size_or_zero(path), start);
      if (p.at_end ? left < p.bytes : left != p.skip + p.bytes)
        throw FormatError(where + ": " + format + " data hold " + std::to_string(left) + " bytes, the header needs " +
                          std::to_string(p.skip + p.bytes));
      break;
    }
    case DataCoding::zlib:
    case DataCoding::gzip: {
      const std::uint64_t need = p.skip + p.bytes;
      const bool meta = h.coding == DataCoding::zlib;
      const auto got = inflate_count(path, start, meta ? std::optional<std::uint64_t>(p.stored) : std::nullopt,
                                     need, !meta, !meta);
      if (!got || *got != need) {
        const std::string what = !got           ? "the stream is cut short or corrupt"
                                 : *got > need ? "it decompresses to more than " + std::to_string(need) + " bytes"
                                               : "it decompresses to " + std::to_string(*got) + " bytes";
        throw FormatError(where + ": truncated or corrupt compressed " + format + " data (" + what +
                          ", the header needs " + std::to_string(need) + ")");
      }
      break;
    }
    case DataCoding::ascii:
    case DataCoding::hex: {
      bool bad = false;
      const bool hex = h.coding == DataCoding::hex;
      const std::uint64_t need = hex ? p.bytes : p.bytes / static_cast<std::uint64_t>(h.component_size);
      const std::uint64_t got = count_text(path, start + (hex ? 0 : 0), hex, hex ? 2 * need + 2 : need + 1, bad);
      if (bad) throw FormatError(where + ": hex " + format + " data hold a character that is not a hex digit");
      if (got < need)
        throw FormatError(where + ": truncated " + format + " " + (hex ? "hex" : "text") + " data (" +
                          std::to_string(got) + (hex ? " bytes" : " values") + ", the header needs " +
                          std::to_string(need) + ")");
      break;
    }
    }
  }
}

} // namespace

/// The file's first bytes, enough to hold its header: 64 KiB when `header_end` is found in them
/// (most headers are a few hundred bytes), else up to 16 MiB (the parsers refuse a longer header).
static std::string header_prefix(const fs::path& file, std::uint64_t size, std::string_view header_end) {
  std::string bytes = read_prefix(file, 64u << 10);
  if (bytes.size() < size && bytes.find(header_end) == std::string::npos)
    bytes = read_prefix(file, 16u << 20);
  return bytes;
}

void check_metaimage_file(const fs::path& file, const ImageReadOptions& opt) {
  const std::uint64_t size = size_or_zero(file);
  // ElementDataFile is the last field; the line that holds it ends the header.
  std::string bytes = read_prefix(file, 64u << 10);
  if (const auto at = bytes.find("ElementDataFile");
      bytes.size() < size && (at == std::string::npos || bytes.find('\n', at) == std::string::npos))
    bytes = read_prefix(file, 16u << 20);
  const CheckedHeader h = parse_metaimage_header(bytes, size, quoted_path(file), file_env(file, opt));
  check_pieces(file, h, "MetaImage");
}

void check_nrrd_file(const fs::path& file, const ImageReadOptions& opt) {
  const std::uint64_t size = size_or_zero(file);
  const std::string bytes = header_prefix(file, size, "\n\n"); // a blank line ends the header
  const CheckedHeader h = parse_nrrd_header(bytes, size, quoted_path(file), file_env(file, opt));
  check_pieces(file, h, "NRRD");
}

} // namespace anatomesh::detail
