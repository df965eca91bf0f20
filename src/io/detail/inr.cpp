// INRIMAGE-4 reader (docs/formats.md, "INRIMAGE").
//
// Header: the line "#INRIMAGE-4#{", KEY=VALUE lines up to the first empty line or line starting
// with '#', then '#' comment lines and padding, up to a line starting with "##}"; the samples
// follow right after that line's '\n' (x fastest, interlaced when VDIM > 1). CGAL pads the header
// to a multiple of 256 bytes but does not require it when reading; strict mode does.

#include "inr.hpp"

#include "anatomesh/core/error.hpp"
#include "gzip_reader.hpp"
#include "image_io_detail.hpp"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <set>
#include <string_view>

namespace fs = std::filesystem;

namespace anatomesh::detail {
namespace {

constexpr std::string_view k_magic = "#INRIMAGE-4#{";
constexpr std::int64_t k_max_dim = std::int64_t{1} << 31;
constexpr std::uint64_t k_max_bytes = std::uint64_t{1} << 62; // keeps every count in int64

std::string quoted(const std::string& s) { return "'" + s + "'"; }

std::string_view trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

/// Reads one header line's key and value and fills `h`; throws FormatError on a bad value.
class KeyParser {
public:
  KeyParser(InrHeader& h, const std::string& name, std::vector<std::string>* warn)
      : h_(h), q_(quoted(name)), warn_(warn) {}

  void line(std::string_view text, int number) {
    const auto eq = text.find('=');
    if (eq == std::string_view::npos) {
      note("line " + std::to_string(number) + " of the INRIMAGE header has no '=': ignored");
      return;
    }
    const std::string key(text.substr(0, eq));
    const std::string_view v = trim(text.substr(eq + 1));
    if (!known(key)) {
      note("unknown INRIMAGE key " + key + ": ignored");
      return;
    }
    if (!seen_.insert(key).second) fail(key + " is given twice");
    if (key == "XDIM") h_.xdim = dim(key, v);
    else if (key == "YDIM") h_.ydim = dim(key, v);
    else if (key == "ZDIM") h_.zdim = dim(key, v);
    else if (key == "VDIM") h_.vdim = dim(key, v);
    else if (key == "TYPE") type(v);
    else if (key == "PIXSIZE") pixsize(v);
    else if (key == "SCALE") {
      if (v != "2**0") note("SCALE = " + std::string(v) + " is ignored (samples are read as stored)");
    } else if (key == "CPU") cpu(v);
    else if (key == "VX") h_.vx = voxel(key, v);
    else if (key == "VY") h_.vy = voxel(key, v);
    else if (key == "VZ") h_.vz = voxel(key, v);
    else if (key == "XO") h_.xo = integer(key, v);
    else if (key == "YO") h_.yo = integer(key, v);
    else if (key == "ZO") h_.zo = integer(key, v);
    else if (key == "TX") h_.tx = real(key, v);
    else if (key == "TY") h_.ty = real(key, v);
    else if (key == "TZ") h_.tz = real(key, v);
    else if (real(key, v) != 0) // RX, RY, RZ
      fail(key + " = " + std::string(v) +
           ": INRIMAGE rotations are not supported (only RX = RY = RZ = 0)");
  }

  bool has(const std::string& key) const { return seen_.count(key) != 0; }
  [[noreturn]] void fail(const std::string& what) const {
    throw FormatError(q_ + ": invalid INRIMAGE header: " + what);
  }

private:
  InrHeader& h_;
  std::string q_;
  std::vector<std::string>* warn_;
  std::set<std::string> seen_;

  static bool known(const std::string& k) {
    static const std::set<std::string> keys = {"XDIM", "YDIM", "ZDIM", "VDIM", "TYPE", "PIXSIZE",
                                               "SCALE", "CPU", "VX", "VY", "VZ", "XO", "YO", "ZO",
                                               "TX", "TY", "TZ", "RX", "RY", "RZ"};
    return keys.count(k) != 0;
  }
  void note(const std::string& s) {
    if (warn_) warn_->push_back(s);
  }
  std::int64_t integer(const std::string& key, std::string_view v) const {
    std::int64_t x = 0;
    const auto r = std::from_chars(v.data(), v.data() + v.size(), x);
    if (v.empty() || r.ec != std::errc() || r.ptr != v.data() + v.size())
      fail(key + " = '" + std::string(v) + "' is not an integer");
    return x;
  }
  std::int64_t dim(const std::string& key, std::string_view v) const {
    const std::int64_t x = integer(key, v);
    if (x < 1 || x > k_max_dim)
      fail(key + " = " + std::to_string(x) + " (must be 1 to " + std::to_string(k_max_dim) + ")");
    return x;
  }
  double real(const std::string& key, std::string_view v) const {
    double x = 0;
    const char* b = v.data();
    if (!v.empty() && v[0] == '+') ++b;
    const auto r = std::from_chars(b, v.data() + v.size(), x);
    if (v.empty() || r.ec != std::errc() || r.ptr != v.data() + v.size() || !std::isfinite(x))
      fail(key + " = '" + std::string(v) + "' is not a finite number");
    return x;
  }
  double voxel(const std::string& key, std::string_view v) const {
    const double x = real(key, v);
    if (!(x > 0)) fail(key + " = " + std::string(v) + " (the voxel size must be > 0)");
    return x;
  }
  void type(std::string_view v) {
    if (v == "unsigned fixed") h_.kind = InrHeader::Kind::unsigned_fixed;
    else if (v == "signed fixed") h_.kind = InrHeader::Kind::signed_fixed;
    else if (v == "float") h_.kind = InrHeader::Kind::floating;
    else fail("TYPE = '" + std::string(v) + "' (must be 'unsigned fixed', 'signed fixed' or 'float')");
  }
  void pixsize(std::string_view v) {
    static const std::string_view allowed[] = {"8 bits", "16 bits", "32 bits", "64 bits"};
    for (int i = 0; i < 4; ++i)
      if (v == allowed[i]) {
        h_.bits = 8 << i;
        return;
      }
    fail("PIXSIZE = '" + std::string(v) + "' (must be 8, 16, 32 or 64 bits)");
  }
  void cpu(std::string_view v) {
    if (v == "decm" || v == "alpha" || v == "pc") h_.big_endian = false;
    else if (v == "sun" || v == "sgi") h_.big_endian = true;
    else fail("CPU = '" + std::string(v) + "' (must be decm, alpha or pc: little-endian; sun or sgi: big-endian)");
  }
};

/// The checks that need the whole header.
void check_complete(const InrHeader& h, const KeyParser& k, bool strict) {
  if (!k.has("TYPE")) k.fail("no TYPE");
  if (!k.has("PIXSIZE")) k.fail("no PIXSIZE");
  if (!k.has("CPU")) k.fail("no CPU (the byte order is unknown)");
  if (h.kind == InrHeader::Kind::floating && h.bits < 32)
    k.fail("TYPE = float with PIXSIZE = " + std::to_string(h.bits) + " bits (floats are 32 or 64 bits)");
  if (h.vdim > 1)
    k.fail("VDIM = " + std::to_string(h.vdim) + ": vector images are not supported (scalar images only)");
  if (strict && h.data_offset % 256 != 0)
    k.fail("the header is " + std::to_string(h.data_offset) +
           " bytes, not a multiple of 256 (strict mode)");
  std::uint64_t n = static_cast<std::uint64_t>(h.bits / 8);
  for (const std::int64_t d : {h.xdim, h.ydim, h.zdim, h.vdim})
    if (__builtin_mul_overflow(n, static_cast<std::uint64_t>(d), &n)) k.fail("the data size overflows 64 bits");
  if (n > k_max_bytes) k.fail("the data size (" + std::to_string(n) + " bytes) is absurd");
}

template <class T> T load(const std::byte* p, bool swap) {
  std::array<std::byte, sizeof(T)> b;
  std::memcpy(b.data(), p, sizeof(T));
  if (swap) std::reverse(b.begin(), b.end());
  T v;
  std::memcpy(&v, b.data(), sizeof(T));
  return v;
}

template <class Out, class In>
Image<Out> decode(std::span<const std::byte> data, const ImageGeometry& g, bool swap) {
  Image<Out> im(g);
  const auto n = static_cast<std::size_t>(im.count());
  for (std::size_t i = 0; i < n; ++i) im.data()[i] = static_cast<Out>(load<In>(data.data() + i * sizeof(In), swap));
  return im;
}

/// 32/64-bit integers other than signed 32: i32 when every value fits, else f64.
template <class In> AnyImage decode_wide(std::span<const std::byte> data, const ImageGeometry& g, bool swap) {
  const std::size_t n = data.size() / sizeof(In);
  bool fits = true;
  for (std::size_t i = 0; i < n && fits; ++i) {
    const In v = load<In>(data.data() + i * sizeof(In), swap);
    if constexpr (std::is_signed_v<In>)
      fits = v >= std::numeric_limits<std::int32_t>::min() && v <= std::numeric_limits<std::int32_t>::max();
    else
      fits = v <= static_cast<In>(std::numeric_limits<std::int32_t>::max());
  }
  if (fits) return decode<std::int32_t, In>(data, g, swap);
  return decode<double, In>(data, g, swap);
}

AnyImage decode_samples(const InrHeader& h, std::span<const std::byte> data, const ImageGeometry& g) {
  const bool swap = h.big_endian != (std::endian::native == std::endian::big);
  using K = InrHeader::Kind;
  if (h.kind == K::floating) {
    if (h.bits == 32) return decode<float, float>(data, g, swap);
    return decode<double, double>(data, g, swap);
  }
  const bool s = h.kind == K::signed_fixed;
  switch (h.bits) {
  case 8: return s ? AnyImage(decode<std::int16_t, std::int8_t>(data, g, swap))
                   : AnyImage(decode<std::uint8_t, std::uint8_t>(data, g, swap));
  case 16: return s ? AnyImage(decode<std::int16_t, std::int16_t>(data, g, swap))
                    : AnyImage(decode<std::uint16_t, std::uint16_t>(data, g, swap));
  case 32: return s ? AnyImage(decode<std::int32_t, std::int32_t>(data, g, swap))
                    : decode_wide<std::uint32_t>(data, g, swap);
  default: return s ? decode_wide<std::int64_t>(data, g, swap) : decode_wide<std::uint64_t>(data, g, swap);
  }
}

std::vector<std::byte> read_bytes(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw IoError("cannot read " + quoted(file.string()) + ": permission denied or unreadable");
  std::error_code ec;
  const auto size = fs::file_size(file, ec);
  if (ec) throw IoError("cannot read " + quoted(file.string()) + ": " + ec.message());
  std::vector<std::byte> buf(static_cast<std::size_t>(size));
  in.read(reinterpret_cast<char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
  if (static_cast<std::uint64_t>(in.gcount()) != buf.size())
    throw IoError("cannot read " + quoted(file.string()) + ": read error");
  return buf;
}

} // namespace

std::uint64_t InrHeader::data_bytes() const {
  return static_cast<std::uint64_t>(xdim) * static_cast<std::uint64_t>(ydim) *
         static_cast<std::uint64_t>(zdim) * static_cast<std::uint64_t>(vdim) *
         static_cast<std::uint64_t>(bits / 8);
}

std::optional<InrHeader> parse_inr_header(std::span<const std::byte> prefix, const std::string& name,
                                          bool complete, bool strict, std::vector<std::string>* warnings) {
  const std::string_view text(reinterpret_cast<const char*>(prefix.data()), prefix.size());
  InrHeader h;
  std::vector<std::string> notes;
  KeyParser keys(h, name, &notes);
  bool in_keys = true;
  std::size_t pos = 0;
  for (int number = 1;; ++number) {
    const std::size_t nl = text.find('\n', pos);
    const std::size_t len = (nl == std::string_view::npos ? text.size() : nl) - pos;
    if (len > k_inr_max_line)
      keys.fail("line " + std::to_string(number) + " is longer than " + std::to_string(k_inr_max_line) +
                " characters");
    if (nl == std::string_view::npos) {
      if (!complete) return std::nullopt;
      if (number == 1 && text.substr(pos) != k_magic.substr(0, text.size() - pos))
        throw FormatError(quoted(name) + ": not an INRIMAGE-4 file (the first line is not " +
                          std::string(k_magic) + ")");
      keys.fail("no end of header (a line starting with ##})");
    }
    const std::string_view line = text.substr(pos, len);
    pos = nl + 1;
    if (number == 1) {
      if (line != k_magic)
        throw FormatError(quoted(name) + ": not an INRIMAGE-4 file (the first line is not " +
                          std::string(k_magic) + ")");
      continue;
    }
    if (line.substr(0, 3) == "##}") break;
    if (in_keys && (line.empty() || line[0] == '#')) in_keys = false;
    if (in_keys) keys.line(line, number);
  }
  h.data_offset = pos;
  check_complete(h, keys, strict);
  if (warnings) warnings->insert(warnings->end(), notes.begin(), notes.end());
  return h;
}

InrFile parse_inr(std::span<const std::byte> file, const std::string& name, const ImageReadOptions& opt,
                  bool strict) {
  InrFile out;
  out.header = *parse_inr_header(file, name, true, strict, &out.warnings);
  const InrHeader& h = out.header;
  ImageGeometry g;
  g.dimension = 3;
  g.size = {h.xdim, h.ydim, h.zdim, 1};
  g.spacing = Vec3d(h.vx, h.vy, h.vz);
  g.origin = Vec3d(h.tx, h.ty, h.tz);
  std::string why;
  if (!g.valid(&why)) throw FormatError(quoted(name) + ": invalid INRIMAGE geometry: " + why);
  const std::uint64_t need = h.data_bytes();
  const bool widened = h.bits == 8 && h.kind == InrHeader::Kind::signed_fixed;
  const std::uint64_t out_bytes =
      static_cast<std::uint64_t>(g.voxel_count()) * (h.bits == 64 ? 8u : widened ? 2u : h.bits / 8u);
  check_memory(out_bytes, opt, name, size_string(g) + " " + std::to_string(h.bits) + "-bit INRIMAGE image");
  const std::uint64_t have = file.size() - h.data_offset;
  if (have != need)
    throw FormatError(quoted(name) + ": " + (have < need ? "truncated INRIMAGE data (" : "INRIMAGE data size mismatch (") +
                      std::to_string(have) + " bytes after the " + std::to_string(h.data_offset) +
                      "-byte header, the header needs exactly " + std::to_string(need) + ")");
  out.image = decode_samples(h, file.subspan(h.data_offset), g);
  return out;
}

InrFile parse_inr_gz(std::span<const std::byte> packed, const std::string& name,
                     const ImageReadOptions& opt, bool strict) {
  GzipReader z(packed, name);
  std::vector<std::byte> plain;
  std::optional<InrHeader> h;
  while (!h) {
    if (plain.size() >= k_inr_max_header)
      throw FormatError(quoted(name) + ": invalid INRIMAGE header: no end of header (##}) in the first " +
                        std::to_string(k_inr_max_header >> 20) + " MiB");
    const std::size_t want = std::max<std::size_t>(4096, plain.size()); // doubling: linear in all
    const bool more = z.read(plain, want) == want;
    h = parse_inr_header(plain, name, !more, strict);
  }
  const std::uint64_t need = h->data_offset + h->data_bytes();
  check_memory(packed.size() + need + h->data_bytes(), opt, name, "INRIMAGE file and image");
  if (plain.size() <= need) {
    plain.reserve(static_cast<std::size_t>(need) + 1);
    z.read(plain, static_cast<std::size_t>(need + 1 - plain.size()));
  }
  if (plain.size() != need)
    throw FormatError(quoted(name) + ": " +
                      (plain.size() < need ? "truncated or corrupt compressed INRIMAGE file ("
                                           : "compressed INRIMAGE data size mismatch (at least ") +
                      std::to_string(plain.size()) + " bytes decompressed, the header needs exactly " +
                      std::to_string(need) + ")");
  if (z.truncated()) throw FormatError(quoted(name) + ": truncated compressed INRIMAGE file");
  return parse_inr(plain, name, opt, strict);
}

InrFile read_inr_file(const fs::path& file, const ImageReadOptions& opt, bool strict) {
  const std::string name = file.string();
  const std::vector<std::byte> bytes = read_bytes(file);
  // By content, not by name: CGAL built with zlib compresses every .inr it writes, and without
  // zlib writes .inr.gz uncompressed.
  if (has_gzip_magic(bytes)) return parse_inr_gz(bytes, name, opt, strict);
  if (auto h = parse_inr_header(bytes, name, true, strict))
    check_memory(bytes.size() + h->data_bytes() * 2, opt, name, "INRIMAGE file and image");
  return parse_inr(bytes, name, opt, strict);
}

} // namespace anatomesh::detail
