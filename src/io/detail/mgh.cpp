// FreeSurfer MGH / MGZ: our own decoder and encoder (docs/formats.md, "MGH/MGZ").
//
// Layout: a 284-byte big-endian header, the samples (x fastest, then y, z, frame), then an
// optional footer (TR, flip angle, TE, TI, FoV as f32) and tags (i32 id, a length, a payload).
// FreeSurfer's vox2ras is [M | c_ras − M·(w/2, h/2, d/2)] with M = [x_ras y_ras z_ras]·diag(size):
// c_ras is the RAS position of index N/2 (not of the grid centre (N−1)/2). anatomesh's LPS world
// is diag(−1, −1, 1)·RAS.

#include "mgh.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"
#include "gzip_reader.hpp"
#include "image_io_detail.hpp"

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>

namespace fs = std::filesystem;

namespace anatomesh::detail {
namespace {

std::string quoted(const std::string& s) { return "'" + s + "'"; }

std::string num(double v) { return error_number(v); }

// ---------------------------------------------------------------- big-endian access

template <class T> T load_be(const std::byte* p) {
  std::array<std::byte, sizeof(T)> b;
  std::memcpy(b.data(), p, sizeof(T));
  if constexpr (std::endian::native == std::endian::little)
    for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
  T v;
  std::memcpy(&v, b.data(), sizeof(T));
  return v;
}

template <class T> void store_be(std::byte* p, T v) {
  std::array<std::byte, sizeof(T)> b;
  std::memcpy(b.data(), &v, sizeof(T));
  if constexpr (std::endian::native == std::endian::little)
    for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
  std::memcpy(p, b.data(), sizeof(T));
}

const char* type_name(std::int32_t type) {
  switch (type) {
  case 0: return "UCHAR";
  case 1: return "INT";
  case 2: return "LONG";
  case 3: return "FLOAT";
  case 4: return "SHORT";
  case 5: return "BITMAP";
  case 6: return "TENSOR";
  case 7: return "FLOAT_COMPLEX";
  case 8: return "DOUBLE_COMPLEX";
  case 9: return "RGB";
  case 10: return "USHRT";
  default: return "unknown";
  }
}

bool known_tag(std::int32_t id) {
  switch (id) {
  case 1: case 2: case 3: case 4: case 5: case 10: case 11: case 12: case 13: case 14:
  case 20: case 21: case 30: case 31: case 32: case 33: case 40: case 41: case 42: case 43:
  case 44: return true;
  default: return false;
  }
}

/// Old tags whose payload size is implied by their type: FreeSurfer stores no length.
bool tag_without_length(std::int32_t id) {
  return id == 1 || id == 2 || id == 10 || id == 11 || id == 12 || id == 20;
}

Mat3d direction_columns(const MghHeader& h) {
  Mat3d m;
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r)
      m(r, c) = h.mdc[static_cast<std::size_t>(c)][static_cast<std::size_t>(r)];
  return m;
}

Vec3d half_dims(const MghHeader& h) { return Vec3d(h.dims[0], h.dims[1], h.dims[2]) / 2.0; }

std::string vec_text(const std::array<double, 3>& v) {
  return "(" + num(v[0]) + ", " + num(v[1]) + ", " + num(v[2]) + ")";
}

// ---------------------------------------------------------------- footer and tags

/// Reads the scan parameters and tags after the data at `pos`; damage is reported in `warn`
/// and ends the reading, never the volume.
void parse_footer(std::span<const std::byte> file, std::uint64_t pos, MghFooter& f,
                  std::vector<std::string>& warn) {
  const std::uint64_t size = file.size();
  if (pos == size) return;
  if (size - pos < 20) {
    warn.push_back("the MGH footer is cut short (" + std::to_string(size - pos) +
                   " of 20 bytes): TR, flip angle, TE, TI and FoV are ignored");
    return;
  }
  const std::byte* p = file.data() + pos;
  f.present = true;
  f.tr_ms = load_be<float>(p);
  f.flip_angle = load_be<float>(p + 4);
  f.te_ms = load_be<float>(p + 8);
  f.ti_ms = load_be<float>(p + 12);
  f.fov = load_be<float>(p + 16);
  pos += 20;
  while (size - pos >= 4) {
    const std::int32_t id = load_be<std::int32_t>(file.data() + pos);
    const std::string at = " at byte " + std::to_string(pos);
    if (!known_tag(id)) {
      warn.push_back("unknown MGH tag id " + std::to_string(id) + at + ": it and the " +
                     std::to_string(size - pos - 4) + " bytes after it are ignored");
      return;
    }
    if (tag_without_length(id)) {
      warn.push_back("MGH tag " + std::to_string(id) + at +
                     " has no length (an old tag type): it and the tags after it are ignored");
      return;
    }
    const std::uint64_t len_bytes = id == 30 ? 4 : 8;
    if (size - pos - 4 < len_bytes) {
      warn.push_back("MGH tag " + std::to_string(id) + at + " is cut short: it is ignored");
      return;
    }
    const std::byte* lp = file.data() + pos + 4;
    const std::int64_t len = id == 30 ? load_be<std::int32_t>(lp) : load_be<std::int64_t>(lp);
    const std::uint64_t payload = pos + 4 + len_bytes;
    if (len < 0 || static_cast<std::uint64_t>(len) > size - payload) {
      warn.push_back("MGH tag " + std::to_string(id) + at + " claims " + std::to_string(len) +
                     " bytes but " + std::to_string(size - payload) +
                     " remain in the file: it and the tags after it are ignored");
      return;
    }
    f.tags.push_back({id, payload, static_cast<std::uint64_t>(len)});
    pos = payload + static_cast<std::uint64_t>(len);
  }
}

// ---------------------------------------------------------------- samples

template <class T>
Image<T> decode_samples(std::span<const std::byte> data, const ImageGeometry& g) {
  Image<T> im(g);
  const auto n = static_cast<std::size_t>(im.count());
  T* out = im.data();
  for (std::size_t i = 0; i < n; ++i) out[i] = load_be<T>(data.data() + i * sizeof(T));
  return im;
}

std::int32_t mgh_type_of(PixelType pt) {
  switch (pt) {
  case PixelType::u8: return 0;
  case PixelType::i16: return 4;
  case PixelType::u16:
  case PixelType::i32: return 1;
  case PixelType::f32: return 3;
  case PixelType::f64: break;
  }
  return -1;
}

/// Streams the encoded file (header, samples, footer) to `sink` in chunks of about 1 MiB.
void emit_mgh(const AnyImage& image, const std::function<void(const std::byte*, std::size_t)>& sink,
              const std::string& name) {
  const ImageGeometry& g = geometry(image);
  const std::int32_t type = mgh_type_of(pixel_type(image));
  if (type < 0)
    throw ParameterError("cannot write " + quoted(name) + ": MGH cannot hold pixel type " +
                         std::string(pixel_type_name(pixel_type(image))));
  std::vector<std::byte> hdr(k_mgh_header_bytes, std::byte{0});
  std::byte* p = hdr.data();
  store_be<std::int32_t>(p, 1);
  for (std::size_t a = 0; a < 4; ++a)
    store_be<std::int32_t>(p + 4 + 4 * a, static_cast<std::int32_t>(g.size[a]));
  store_be<std::int32_t>(p + 20, type);
  store_be<std::int32_t>(p + 24, 0);
  store_be<std::int16_t>(p + 28, 1);
  const Vec3d flip(-1, -1, 1);
  const Mat3d ras_dir = flip.asDiagonal() * g.direction;
  const Vec3d half(static_cast<double>(g.size[0]) / 2.0, static_cast<double>(g.size[1]) / 2.0,
                   static_cast<double>(g.size[2]) / 2.0);
  const Vec3d c_ras = flip.asDiagonal() * g.index_to_world(half);
  for (int a = 0; a < 3; ++a) {
    store_be<float>(p + 30 + 4 * a, static_cast<float>(g.spacing[a]));
    for (int r = 0; r < 3; ++r) store_be<float>(p + 42 + 12 * a + 4 * r, static_cast<float>(ras_dir(r, a)));
    store_be<float>(p + 78 + 4 * a, static_cast<float>(c_ras[a]));
  }
  sink(hdr.data(), hdr.size());
  std::visit(
      [&](const auto& im) {
        using T = typename std::decay_t<decltype(im)>::value_type;
        using D = std::conditional_t<std::is_same_v<T, std::uint16_t>, std::int32_t, T>;
        constexpr std::size_t chunk = (std::size_t{1} << 20) / sizeof(D);
        std::vector<std::byte> buf(chunk * sizeof(D));
        const auto n = static_cast<std::size_t>(im.count());
        for (std::size_t s = 0; s < n; s += chunk) {
          const std::size_t m = std::min(chunk, n - s);
          for (std::size_t i = 0; i < m; ++i)
            store_be<D>(buf.data() + i * sizeof(D), static_cast<D>(im.data()[s + i]));
          sink(buf.data(), m * sizeof(D));
        }
      },
      image);
  std::array<std::byte, 20> footer{};
  store_be<float>(footer.data(), g.dimension == 4 ? static_cast<float>(g.time_step * 1000.0) : 0.0f);
  sink(footer.data(), footer.size());
}

std::vector<std::byte> read_whole(const fs::path& file, std::uint64_t max_bytes) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw IoError("cannot read " + quoted(file.string()) + ": permission denied or unreadable");
  std::error_code ec;
  const std::uint64_t size = fs::file_size(file, ec);
  if (ec) throw IoError("cannot read " + quoted(file.string()) + ": " + ec.message());
  std::vector<std::byte> buf(static_cast<std::size_t>(std::min(size, max_bytes)));
  in.read(reinterpret_cast<char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
  if (static_cast<std::uint64_t>(in.gcount()) != buf.size())
    throw IoError("cannot read " + quoted(file.string()) + ": read error");
  return buf;
}

} // namespace

// ================================================================ header

std::size_t MghHeader::element_bytes() const {
  switch (type) {
  case 0: return 1;
  case 4: return 2;
  default: return 4;
  }
}

std::uint64_t MghHeader::samples() const {
  std::uint64_t n = 1;
  for (auto d : dims) n *= static_cast<std::uint64_t>(d);
  return n;
}

Mat4d MghHeader::vox2ras() const {
  const Mat3d m = direction_columns(*this) * Vec3d(voxel_size[0], voxel_size[1], voxel_size[2]).asDiagonal();
  Mat4d a = Mat4d::Identity();
  a.topLeftCorner<3, 3>() = m;
  a.topRightCorner<3, 1>() = Vec3d(c_ras[0], c_ras[1], c_ras[2]) - m * half_dims(*this);
  return a;
}

Mat4d MghHeader::vox2ras_tkr() const {
  Mat4d a = Mat4d::Zero();
  a(0, 0) = -voxel_size[0];
  a(0, 3) = voxel_size[0] * dims[0] / 2.0;
  a(1, 2) = voxel_size[2];
  a(1, 3) = -voxel_size[2] * dims[2] / 2.0;
  a(2, 1) = -voxel_size[1];
  a(2, 3) = voxel_size[1] * dims[1] / 2.0;
  a(3, 3) = 1;
  return a;
}

MghHeader parse_mgh_header(std::span<const std::byte> prefix, const std::string& name, bool* no_ras) {
  const std::string q = quoted(name);
  if (prefix.size() < k_mgh_header_bytes)
    throw FormatError(q + ": truncated MGH header (" + std::to_string(prefix.size()) +
                      " bytes, 284 needed)");
  const std::byte* p = prefix.data();
  MghHeader h;
  h.version = load_be<std::int32_t>(p);
  if (h.version != 1)
    throw FormatError(q + ": not an MGH file: version = " + std::to_string(h.version) + " (must be 1)");
  static const char* const dim_names[4] = {"width", "height", "depth", "frames"};
  std::uint64_t samples = 1;
  for (std::size_t a = 0; a < 4; ++a) {
    h.dims[a] = load_be<std::int32_t>(p + 4 + 4 * a);
    if (h.dims[a] < 1)
      throw FormatError(q + ": MGH " + dim_names[a] + " = " + std::to_string(h.dims[a]) +
                        " (must be 1 to 2147483647)");
    if (__builtin_mul_overflow(samples, static_cast<std::uint64_t>(h.dims[a]), &samples))
      throw FormatError(q + ": MGH sizes overflow 64 bits");
  }
  h.type = load_be<std::int32_t>(p + 20);
  if (h.type != 0 && h.type != 1 && h.type != 3 && h.type != 4)
    throw FormatError(q + ": unsupported MGH type " + std::to_string(h.type) + " (" +
                      type_name(h.type) + "); anatomesh reads 0 UCHAR, 1 INT, 3 FLOAT and 4 SHORT");
  std::uint64_t bytes;
  if (__builtin_mul_overflow(samples, static_cast<std::uint64_t>(h.element_bytes()), &bytes) ||
      bytes > (std::uint64_t{1} << 62)) // keeps every count and offset far from overflow
    throw FormatError(q + ": MGH data size overflows 64 bits");
  h.dof = load_be<std::int32_t>(p + 24);
  h.good_ras_flag = load_be<std::int16_t>(p + 28);
  if (no_ras) *no_ras = h.good_ras_flag <= 0;
  if (h.good_ras_flag <= 0) return h; // FreeSurfer's coronal default (the MghHeader defaults)
  static const char* const size_names[3] = {"xsize", "ysize", "zsize"};
  static const char* const mdc_names[9] = {"x_r", "x_a", "x_s", "y_r", "y_a", "y_s", "z_r", "z_a", "z_s"};
  static const char* const c_names[3] = {"c_r", "c_a", "c_s"};
  for (std::size_t a = 0; a < 3; ++a) {
    h.voxel_size[a] = load_be<float>(p + 30 + 4 * a);
    if (!std::isfinite(h.voxel_size[a]) || !(h.voxel_size[a] > 0))
      throw FormatError(q + ": MGH " + size_names[a] + " = " + num(h.voxel_size[a]) +
                        " (the voxel size must be finite and > 0)");
    for (std::size_t r = 0; r < 3; ++r) {
      h.mdc[a][r] = load_be<float>(p + 42 + 12 * a + 4 * r);
      if (!std::isfinite(h.mdc[a][r]))
        throw FormatError(q + ": MGH " + mdc_names[3 * a + r] + " = " + num(h.mdc[a][r]) +
                          " (direction cosines must be finite)");
    }
    h.c_ras[a] = load_be<float>(p + 78 + 4 * a);
    if (!std::isfinite(h.c_ras[a]))
      throw FormatError(q + ": MGH " + c_names[a] + " = " + num(h.c_ras[a]) + " (must be finite)");
  }
  const Mat3d d = direction_columns(h);
  const double scale = d.col(0).norm() * d.col(1).norm() * d.col(2).norm();
  if (!(std::abs(d.determinant()) > 1e-9 * scale))
    throw FormatError(q + ": the MGH direction matrix is singular (x_ras = " + vec_text(h.mdc[0]) +
                      ", y_ras = " + vec_text(h.mdc[1]) + ", z_ras = " + vec_text(h.mdc[2]) + ")");
  return h;
}

// ================================================================ decoding

MghFile decode_mgh(std::span<const std::byte> file, const std::string& name, const ImageReadOptions& opt) {
  MghFile out;
  bool no_ras = false;
  out.header = parse_mgh_header(file, name, &no_ras);
  const MghHeader& h = out.header;
  if (no_ras)
    out.warnings.push_back("goodRASFlag = " + std::to_string(h.good_ras_flag) +
                           ": the MGH header has no RAS information; FreeSurfer's coronal default "
                           "is used (LIA directions, 1 mm voxels, c_ras 0)");
  const std::uint64_t data_bytes = h.samples() * h.element_bytes();
  ImageGeometry g;
  g.dimension = h.dims[3] > 1 ? 4 : 3;
  for (std::size_t a = 0; a < 4; ++a) g.size[a] = h.dims[a];
  check_memory(data_bytes, opt, name, size_string(g) + " " + type_name(h.type) + " MGH image");
  const std::uint64_t have = file.size() - k_mgh_header_bytes;
  if (have < data_bytes)
    throw FormatError(quoted(name) + ": truncated MGH data (" + std::to_string(have) +
                      " bytes after the header, the header needs " + std::to_string(data_bytes) + ")");
  const auto data = file.subspan(k_mgh_header_bytes, static_cast<std::size_t>(data_bytes));
  switch (h.type) {
  case 0: out.image = decode_samples<std::uint8_t>(data, g); break;
  case 1: out.image = decode_samples<std::int32_t>(data, g); break;
  case 3: out.image = decode_samples<float>(data, g); break;
  default: out.image = decode_samples<std::int16_t>(data, g); break;
  }
  parse_footer(file, k_mgh_header_bytes + data_bytes, out.footer, out.warnings);
  return out;
}

ImageGeometry mgh_geometry(const MghHeader& h, double tr_ms, const std::string& name) {
  const Mat3d d = direction_columns(h);
  const Mat3d gram = d.transpose() * d;
  if ((gram - Mat3d::Identity()).cwiseAbs().maxCoeff() > 1e-4)
    throw FormatError(quoted(name) + ": the MGH direction cosines are not orthonormal (x_ras = " +
                      vec_text(h.mdc[0]) + ", y_ras = " + vec_text(h.mdc[1]) + ", z_ras = " +
                      vec_text(h.mdc[2]) + "); anatomesh images need an orthonormal direction matrix");
  ImageGeometry g;
  g.dimension = h.dims[3] > 1 ? 4 : 3;
  for (std::size_t a = 0; a < 4; ++a) g.size[a] = h.dims[a];
  const Vec3d flip(-1, -1, 1);
  g.direction = flip.asDiagonal() * d;
  g.spacing = Vec3d(h.voxel_size[0], h.voxel_size[1], h.voxel_size[2]);
  const Mat4d v2r = h.vox2ras();
  g.origin = flip.asDiagonal() * v2r.topRightCorner<3, 1>();
  if (g.dimension == 4 && std::isfinite(tr_ms) && tr_ms > 0) g.time_step = tr_ms / 1000.0;
  for (int i = 0; i < 9; ++i) // no −0 from the sign flips
    if (g.direction.data()[i] == 0) g.direction.data()[i] = 0;
  for (int i = 0; i < 3; ++i)
    if (g.origin[i] == 0) g.origin[i] = 0;
  std::string why;
  if (!g.valid(&why)) throw FormatError(quoted(name) + ": invalid MGH geometry: " + why);
  return g;
}

MghFile parse_mgh(std::span<const std::byte> file, const std::string& name, const ImageReadOptions& opt) {
  MghFile out = decode_mgh(file, name, opt);
  const ImageGeometry g = mgh_geometry(out.header, out.footer.tr_ms, name);
  std::visit([&](auto& im) { im.set_geometry(g); }, out.image);
  return out;
}

namespace {

/// The decoded file and the image it becomes must fit; returns 284 + data bytes.
std::uint64_t mgh_budget(const MghHeader& h, std::uint64_t extra, const ImageReadOptions& opt,
                         const std::string& name) {
  const std::uint64_t data = h.samples() * h.element_bytes();
  check_memory(extra + 2 * data + k_mgh_header_bytes, opt, name,
               std::string(type_name(h.type)) + " MGH file and image");
  return k_mgh_header_bytes + data;
}

} // namespace

MghFile parse_mgz(std::span<const std::byte> packed, const std::string& name, const ImageReadOptions& opt) {
  std::vector<std::string> notes;
  std::vector<std::byte> bytes;
  GzipReader z(packed, name);
  z.read(bytes, k_mgh_header_bytes);
  const std::uint64_t need = mgh_budget(parse_mgh_header(bytes, name), packed.size(), opt, name);
  bytes.reserve(static_cast<std::size_t>(need));
  z.read(bytes, static_cast<std::size_t>(need - k_mgh_header_bytes + k_mgh_max_footer_bytes));
  if (bytes.size() < need)
    throw FormatError(quoted(name) + ": truncated MGZ file (" + std::to_string(bytes.size()) +
                      " bytes decompressed, the header needs " + std::to_string(need) + ")");
  if (z.truncated())
    notes.push_back("the compressed data end early, after the pixel data: footer and tags may be "
                    "incomplete");
  else if (!z.finished() && z.skip(1) == 1)
    notes.push_back("footer bytes beyond " + std::to_string(k_mgh_max_footer_bytes >> 20) +
                    " MiB are ignored");
  MghFile out = parse_mgh(bytes, name, opt);
  out.warnings.insert(out.warnings.end(), notes.begin(), notes.end());
  return out;
}

MghFile read_mgh_file(const fs::path& file, const ImageReadOptions& opt) {
  const std::string name = file.string();
  const std::vector<std::byte> head = read_whole(file, k_mgh_header_bytes);
  // By content: an MGH file starts with version 1 (00 00 00 01), never with the gzip magic.
  if (has_gzip_magic(head)) return parse_mgz(read_whole(file, std::numeric_limits<std::uint64_t>::max()), name, opt);
  const std::uint64_t need = mgh_budget(parse_mgh_header(head, name), 0, opt, name);
  std::error_code ec;
  const std::uint64_t size = fs::file_size(file, ec);
  const std::uint64_t cap = need + k_mgh_max_footer_bytes;
  MghFile out = parse_mgh(read_whole(file, cap), name, opt);
  if (size > cap)
    out.warnings.push_back(std::to_string(size - cap) + " bytes of footer beyond " +
                           std::to_string(k_mgh_max_footer_bytes >> 20) + " MiB are ignored");
  return out;
}

// ================================================================ encoding

void check_mgh_writable(const ImageGeometry& g, PixelType pt, const fs::path& path,
                        const ImageWriteOptions& opt) {
  const std::string head = "cannot write " + quoted(path.string()) + ": ";
  if (g.dimension != 3 && g.dimension != 4)
    throw ParameterError(head + "MGH holds 3D or 4D images only (this one is " +
                         std::to_string(g.dimension) + "D, " + size_string(g) + ")");
  if (mgh_type_of(pt) < 0)
    throw ParameterError(head + "MGH cannot hold pixel type " + std::string(pixel_type_name(pt)) +
                         " (it holds u8, i16, i32 and f32, and u16 as i32): convert to f32 first");
  for (std::size_t a = 0; a < 4; ++a)
    if (g.size[a] > std::numeric_limits<std::int32_t>::max())
      throw ParameterError(head + "MGH sizes are 32-bit (this image is " + size_string(g) + ")");
  constexpr double fmax = std::numeric_limits<float>::max();
  const Vec3d half(static_cast<double>(g.size[0]) / 2.0, static_cast<double>(g.size[1]) / 2.0,
                   static_cast<double>(g.size[2]) / 2.0);
  const Vec3d c = g.index_to_world(half);
  for (int a = 0; a < 3; ++a)
    if (!(std::abs(g.spacing[a]) < fmax) || !(std::abs(c[a]) < fmax))
      throw ParameterError(head + "MGH stores the geometry as float32, which cannot hold this spacing or origin");
  if (g.dimension == 4) {
    if (!(g.time_step * 1000.0 < fmax))
      throw ParameterError(head + "MGH stores the frame time (TR) as float32 ms, which cannot hold " +
                           num(g.time_step) + " s");
    if (g.time_origin != 0 && !opt.allow_geometry_loss)
      throw ParameterError(head + "MGH cannot hold this image's time origin (" + num(g.time_origin) +
                           " s; use NIfTI, NRRD or MetaImage, or ImageWriteOptions::allow_geometry_loss)");
  }
}

std::vector<std::byte> encode_mgh(const AnyImage& image, const std::string& name) {
  std::vector<std::byte> out;
  emit_mgh(image, [&](const std::byte* p, std::size_t n) { out.insert(out.end(), p, p + n); }, name);
  return out;
}

namespace {

bool close_rel(double a, double b, double tol) { return std::abs(a - b) <= tol * (1.0 + std::abs(b)); }

/// Reads back the header and footer just written to `tmp`, checks the size (and, for .mgz, the
/// whole gzip stream with its CRC) and that the stored float32 geometry is the image's to 1e-6
/// relative (origin: relative to the magnitudes float32 holds, c_ras and M·N/2).
void verify_mgh_written(const fs::path& tmp, bool gz, const AnyImage& image, const fs::path& shown,
                        const ImageWriteOptions& opt) {
  const std::string name = shown.string();
  std::vector<std::byte> head, tail;
  std::uint64_t size = 0;
  const ImageGeometry& g = geometry(image);
  const std::uint64_t data = static_cast<std::uint64_t>(g.voxel_count()) *
                             (pixel_type(image) == PixelType::u16 ? 4 : pixel_type_size(pixel_type(image)));
  if (gz) {
    const std::vector<std::byte> packed = read_whole(tmp, std::numeric_limits<std::uint64_t>::max());
    GzipReader z(packed, name);
    z.read(head, k_mgh_header_bytes);
    const std::uint64_t skipped = z.skip(data);
    z.read(tail, 21);
    if (!z.finished()) throw IoError("writing " + quoted(name) + " produced an incomplete gzip stream");
    size = head.size() + skipped + tail.size();
  } else {
    head = read_whole(tmp, k_mgh_header_bytes);
    std::error_code ec;
    size = fs::file_size(tmp, ec);
    std::ifstream in(tmp, std::ios::binary);
    if (size >= 20) {
      in.seekg(static_cast<std::streamoff>(size - 20));
      tail.resize(20);
      in.read(reinterpret_cast<char*>(tail.data()), 20);
    }
  }
  const std::uint64_t expect = k_mgh_header_bytes + data + 20;
  if (size != expect || tail.size() != 20)
    throw IoError("writing " + quoted(name) + " produced " + std::to_string(size) + " bytes (" +
                  std::to_string(expect) + " expected)");
  const MghHeader h = parse_mgh_header(head, name);
  if (h.type != mgh_type_of(pixel_type(image)))
    throw IoError("writing " + quoted(name) + " stored MGH type " + std::to_string(h.type));
  const ImageGeometry r = mgh_geometry(h, load_be<float>(tail.data()), name);
  if (r.size != g.size || r.dimension != g.dimension)
    throw IoError("writing " + quoted(name) + " stored the size " + size_string(r));
  if (opt.allow_geometry_loss) return;
  const Vec3d half(static_cast<double>(g.size[0]) / 2.0, static_cast<double>(g.size[1]) / 2.0,
                   static_cast<double>(g.size[2]) / 2.0);
  const double origin_scale = 1.0 + g.index_to_world(half).cwiseAbs().maxCoeff() +
                              (g.index_to_world_matrix() * half).cwiseAbs().maxCoeff();
  std::string lost;
  for (int a = 0; a < 3; ++a) {
    if (!close_rel(r.spacing[a], g.spacing[a], 1e-6)) lost = "spacing";
    if (std::abs(r.origin[a] - g.origin[a]) > 1e-6 * origin_scale) lost = "origin";
  }
  if ((r.direction - g.direction).cwiseAbs().maxCoeff() > 1e-6) lost = "direction";
  if (g.dimension == 4 && !close_rel(r.time_step, g.time_step, 1e-6)) lost = "time step";
  if (!lost.empty())
    throw ParameterError("cannot write " + quoted(name) + ": MGH (float32) cannot hold this image's " +
                         lost + " (use NIfTI, NRRD or MetaImage, or ImageWriteOptions::allow_geometry_loss)");
}

} // namespace

void write_mgh_file(const AnyImage& image, const fs::path& path, bool gz, const ImageWriteOptions& opt) {
  check_mgh_writable(geometry(image), pixel_type(image), path, opt);
  AtomicOutput out(path, opt.force);
  const std::string shown = path.string();
  if (gz) {
    GzipWriter w(out.temp_path().string(), shown);
    emit_mgh(image, [&](const std::byte* p, std::size_t n) { w.write(p, n); }, shown);
    w.close();
  } else {
    std::ofstream f(out.temp_path(), std::ios::binary | std::ios::trunc);
    if (!f) throw IoError("cannot write " + quoted(shown) + ": cannot create a file in its folder");
    emit_mgh(image, [&](const std::byte* p, std::size_t n) {
      f.write(reinterpret_cast<const char*>(p), static_cast<std::streamsize>(n));
    }, shown);
    f.close();
    if (!f) throw IoError("cannot write " + quoted(shown) + ": disk write failed");
  }
  verify_mgh_written(out.temp_path(), gz, image, path, opt);
  out.commit();
}

} // namespace anatomesh::detail
