// Image reading and writing through ITK's ImageIO classes.
//
// Reading: the IO is created from the file's content (ImageIOFactory), must match the format its
// extension names, and its header is read first (ReadImageInformation). The pixel data is then
// sized and checked against the memory limit before anything is allocated, and read straight into
// our buffer. Component types map as follows (documented in image_io.hpp):
//   u8, i16, u16, i32, f32, f64   → the same type
//   i8                            → i16 (exact)
//   u32, i64, u64                 → i32 when every value fits, otherwise f64 (exact up to 2^53)
//   long double                   → f64
//   RGB / RGBA (u8 or u16)        → grey of the same type, luminance 0.2125 R + 0.7154 G + 0.0721 B
//                                   (ITK's weights; alpha ignored)
//   any other multi-component     → FormatError
// NIfTI (.nii, .nii.gz) is read by anatomesh's own reader (detail/nifti.cpp), never by ITK; the
// other formats' headers are checked by our own code before ITK reads them.
//
// Writing: to a temporary file in the target folder whose name ends with the final name (ITK
// chooses the format by extension), or, for formats with a detached data file (.mhd, .nhdr), to a
// temporary sub-folder holding files with their final names (so the header's data-file reference
// stays right), then renamed into place. The written header is read back before the rename: when
// the format could not hold the geometry or the pixel type, the write is refused.

#include "anatomesh/io/image_io.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"
#include "detail/image_io_detail.hpp"
#include "detail/nifti.hpp" // NIfTI-1/2: own reader (writing stays with ITK)
#include "detail/inr.hpp" // INRIMAGE: own decoder
#include "detail/mgh.hpp" // MGH/MGZ: own decoder and encoder
#include "detail/meta_nrrd_check.hpp" // MetaImage/NRRD pre-checks
#include "detail/png_check.hpp"       // PNG pre-check
#include "detail/tiff_check.hpp"      // TIFF pre-check

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <unistd.h>

namespace fs = std::filesystem;

namespace anatomesh {
using namespace detail;
namespace {

enum class Format { nifti, nifti_gz, nrrd, nhdr, mha, mhd, png, tiff, dicom, mgh, mgz, inr, inr_gz, unknown };

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

Format format_of(const fs::path& p) {
  const std::string n = lower(p.filename().string());
  if (ends_with(n, ".nii.gz")) return Format::nifti_gz;
  if (ends_with(n, ".nii")) return Format::nifti;
  if (ends_with(n, ".nrrd")) return Format::nrrd;
  if (ends_with(n, ".nhdr")) return Format::nhdr;
  if (ends_with(n, ".mha")) return Format::mha;
  if (ends_with(n, ".mhd")) return Format::mhd;
  if (ends_with(n, ".png")) return Format::png;
  if (ends_with(n, ".tif") || ends_with(n, ".tiff")) return Format::tiff;
  if (ends_with(n, ".dcm") || ends_with(n, ".dicom") || ends_with(n, ".ima")) return Format::dicom;
  if (ends_with(n, ".mgz") || ends_with(n, ".mgh.gz")) return Format::mgz;
  if (ends_with(n, ".mgh")) return Format::mgh;
  if (ends_with(n, ".inr.gz")) return Format::inr_gz;
  if (ends_with(n, ".inr")) return Format::inr;
  return Format::unknown;
}

const char* format_name(Format f) {
  switch (f) {
  case Format::nifti:
  case Format::nifti_gz: return "NIfTI";
  case Format::nrrd:
  case Format::nhdr: return "NRRD";
  case Format::mha:
  case Format::mhd: return "MetaImage";
  case Format::png: return "PNG";
  case Format::tiff: return "TIFF";
  case Format::dicom: return "DICOM";
  case Format::mgh:
  case Format::mgz: return "MGH";
  case Format::inr:
  case Format::inr_gz: return "INRIMAGE";
  case Format::unknown: break;
  }
  return "unknown";
}

/// The ITK ImageIO class that must read a format.
const char* io_class_of(Format f) {
  switch (f) {
  case Format::nifti:
  case Format::nifti_gz: return "NiftiImageIO";
  case Format::nrrd:
  case Format::nhdr: return "NrrdImageIO";
  case Format::mha:
  case Format::mhd: return "MetaImageIO";
  case Format::png: return "PNGImageIO";
  case Format::tiff: return "TIFFImageIO";
  case Format::dicom: return "GDCMImageIO";
  case Format::mgh: // decoded by anatomesh (detail/mgh.cpp, detail/inr.cpp), not ITK
  case Format::mgz:
  case Format::inr:
  case Format::inr_gz:
  case Format::unknown: break;
  }
  return "";
}

const char* known_extensions() {
  return ".nii, .nii.gz, .hdr/.img, .nrrd, .nhdr, .mha, .mhd, .png, .tif, .tiff, .mgh, .mgz, .inr, "
         ".inr.gz, .dcm or a DICOM folder";
}

std::string quoted(const fs::path& p) {
  std::string s(1, '\'');
  s += p.string();
  s += '\'';
  return s;
}

// ---------------------------------------------------------------- truncation checks

std::uint64_t file_size_or_zero(const fs::path& p) {
  std::error_code ec;
  const auto n = fs::file_size(p, ec);
  return ec ? 0 : static_cast<std::uint64_t>(n);
}

// MetaImage, NRRD and PNG files are checked before ITK reads them by detail/meta_nrrd_check.cpp
// and detail/png_check.cpp (hooked in read_image_ex).

// ---------------------------------------------------------------- pixel conversion

template <class T> std::size_t bytes_of(const RawHeader& h, const ImageGeometry& g) {
  return static_cast<std::size_t>(g.voxel_count()) * static_cast<std::size_t>(h.components) *
         sizeof(T);
}

template <class Out, class In> Image<Out> convert_raw(const std::vector<std::byte>& raw, const ImageGeometry& g) {
  Image<Out> out(g);
  const auto n = static_cast<std::size_t>(g.voxel_count());
  for (std::size_t i = 0; i < n; ++i) {
    In v;
    std::memcpy(&v, raw.data() + i * sizeof(In), sizeof(In));
    out[static_cast<std::int64_t>(i)] = static_cast<Out>(v);
  }
  return out;
}

/// u32 / i64 / u64: i32 when every value fits, else f64.
template <class In> AnyImage convert_wide_int(const std::vector<std::byte>& raw, const ImageGeometry& g) {
  const auto n = static_cast<std::size_t>(g.voxel_count());
  bool fits = true;
  for (std::size_t i = 0; i < n && fits; ++i) {
    In v;
    std::memcpy(&v, raw.data() + i * sizeof(In), sizeof(In));
    if constexpr (std::is_signed_v<In>)
      fits = v >= std::numeric_limits<std::int32_t>::min() && v <= std::numeric_limits<std::int32_t>::max();
    else
      fits = v <= static_cast<In>(std::numeric_limits<std::int32_t>::max());
  }
  if (fits) return convert_raw<std::int32_t, In>(raw, g);
  return convert_raw<double, In>(raw, g);
}

/// RGB or RGBA → grey with ITK's luminance weights (alpha ignored).
template <class T> AnyImage convert_rgb(const std::vector<std::byte>& raw, const ImageGeometry& g, int comps) {
  Image<T> out(g);
  const auto n = static_cast<std::size_t>(g.voxel_count());
  const T* p = reinterpret_cast<const T*>(raw.data());
  const auto c = static_cast<std::size_t>(comps);
  for (std::size_t i = 0; i < n; ++i) {
    const double y = 0.2125 * p[i * c] + 0.7154 * p[i * c + 1] + 0.0721 * p[i * c + 2];
    out[static_cast<std::int64_t>(i)] = static_cast<T>(
        std::clamp(std::nearbyint(y), 0.0, static_cast<double>(std::numeric_limits<T>::max())));
  }
  return out;
}

template <class T> RawComponent raw_of() {
  if constexpr (std::is_same_v<T, std::uint8_t>) return RawComponent::u8;
  else if constexpr (std::is_same_v<T, std::int16_t>) return RawComponent::i16;
  else if constexpr (std::is_same_v<T, std::uint16_t>) return RawComponent::u16;
  else if constexpr (std::is_same_v<T, std::int32_t>) return RawComponent::i32;
  else if constexpr (std::is_same_v<T, float>) return RawComponent::f32;
  else return RawComponent::f64;
}

std::atomic<int> g_tmpdir_counter{0};

bool close_rel(double a, double b, double tol) { return std::abs(a - b) <= tol * (1.0 + std::abs(b)); }

/// Reads back the header just written and refuses the write when the format lost the geometry
/// or the pixel type.
void verify_written(const fs::path& written, const fs::path& final_path, const AnyImage& image,
                    bool allow_geometry_loss) {
  RawHeader h;
  itk_read(written.string(), [&](const RawHeader& r) -> void* {
    h = r;
    return nullptr;
  });
  const Format f = format_of(final_path);
  if (h.io_class.empty()) throw IoError("writing " + quoted(final_path) + " produced a file ITK cannot read back");
  const PixelType pt = pixel_type(image);
  const RawComponent expect = std::visit(
      [](const auto& im) { return raw_of<typename std::decay_t<decltype(im)>::value_type>(); }, image);
  if (h.component != expect || h.components != 1)
    throw ParameterError("cannot write " + quoted(final_path) + ": " + format_name(f) +
                         " cannot hold pixel type " + std::string(pixel_type_name(pt)) +
                         " (it would be read back as " + component_name(h.component) + ")");
  const ImageGeometry& g = geometry(image);
  if (h.geometry.dimension != g.dimension || h.geometry.size != g.size)
    throw ParameterError("cannot write " + quoted(final_path) + ": " + format_name(f) +
                         " cannot hold this " + std::to_string(g.dimension) + "D " +
                         detail::size_string(g) + " image");
  if (allow_geometry_loss) return;
  // 1e-6 relative: NIfTI stores its geometry in float32, the other formats are exact.
  const double tol = 1e-6;
  std::string lost;
  const RawGeometry r = to_raw(g);
  for (int a = 0; a < 3; ++a) {
    if (!close_rel(h.geometry.spacing[a], r.spacing[a], tol)) lost = "spacing";
    if (!close_rel(h.geometry.origin[a], r.origin[a], tol)) lost = "origin";
  }
  for (int k = 0; k < 9; ++k)
    if (std::abs(h.geometry.direction[k] - r.direction[k]) > tol) lost = "direction";
  if (g.dimension == 4 && (!close_rel(h.geometry.spacing[3], r.spacing[3], tol) ||
                           !close_rel(h.geometry.origin[3], r.origin[3], tol)))
    lost = "time step or time origin";
  if (!lost.empty())
    throw ParameterError("cannot write " + quoted(final_path) + ": " + format_name(f) +
                         " cannot hold this image's " + lost +
                         " (use NIfTI, NRRD or MetaImage, or ImageWriteOptions::allow_geometry_loss)");
}

void write_raw(const AnyImage& image, const fs::path& file, const fs::path& shown, bool compress) {
  std::visit(
      [&](const auto& im) {
        using T = typename std::decay_t<decltype(im)>::value_type;
        itk_write(file.string(), shown.string(), to_raw(im.geometry()), raw_of<T>(), im.data(), compress);
      },
      image);
}

} // namespace

// ================================================================ detail

namespace detail {

ImageGeometry to_geometry(const RawGeometry& r, const fs::path& file) {
  if (r.dimension < 2 || r.dimension > 4)
    throw FormatError(quoted(file) + ": " + std::to_string(r.dimension) +
                      "-dimensional images are not supported (2, 3 or 4)");
  ImageGeometry g;
  g.dimension = r.dimension;
  for (int a = 0; a < 4; ++a) {
    const auto n = r.size[static_cast<std::size_t>(a)];
    if (n < 1) throw FormatError(quoted(file) + ": size of axis " + std::to_string(a) + " is 0");
    if (n > std::numeric_limits<std::int32_t>::max())
      throw FormatError(quoted(file) + ": size of axis " + std::to_string(a) + " is absurd (" +
                        std::to_string(n) + ")");
    g.size[static_cast<std::size_t>(a)] = a < r.dimension ? n : 1;
  }
  for (int a = 0; a < 3; ++a) {
    if (a < r.dimension) {
      g.spacing[a] = r.spacing[static_cast<std::size_t>(a)];
      g.origin[a] = r.origin[static_cast<std::size_t>(a)];
    }
    for (int b = 0; b < 3; ++b) g.direction(a, b) = r.direction[static_cast<std::size_t>(a * 3 + b)];
  }
  if (r.dimension == 4) {
    g.time_step = r.spacing[3];
    g.time_origin = r.origin[3];
  }
  std::string why;
  if (!g.valid(&why)) throw FormatError(quoted(file) + ": invalid geometry in the header: " + why);
  return g;
}

RawGeometry to_raw(const ImageGeometry& g) {
  RawGeometry r;
  r.dimension = g.dimension;
  r.size = g.size;
  for (int a = 0; a < 3; ++a) {
    r.spacing[static_cast<std::size_t>(a)] = g.spacing[a];
    r.origin[static_cast<std::size_t>(a)] = g.origin[a];
    for (int b = 0; b < 3; ++b) r.direction[static_cast<std::size_t>(a * 3 + b)] = g.direction(a, b);
  }
  r.spacing[3] = g.time_step;
  r.origin[3] = g.time_origin;
  if (g.dimension == 2) {
    // A 2D file holds only the 2×2 block; the image's third row/column must be e3.
    r.spacing[2] = 1;
    r.origin[2] = 0;
  }
  return r;
}

void check_memory(std::uint64_t bytes, const ImageReadOptions& opt, const fs::path& file,
                  const std::string& what) {
  const std::uint64_t limit = opt.max_bytes ? opt.max_bytes : physical_memory_bytes();
  if (limit && bytes > limit) {
    auto gb = [](std::uint64_t b) {
      std::ostringstream s;
      s.precision(3);
      s << static_cast<double>(b) / 1e9;
      return s.str();
    };
    throw InputError(quoted(file) + ": the " + what + " needs " + gb(bytes) + " GB, more than the " +
                     gb(limit) + " GB " + (opt.max_bytes ? "limit (max_bytes)" : "of physical memory"));
  }
}

bool has_dicom_magic(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  char buf[132] = {};
  in.read(buf, sizeof buf);
  return in.gcount() == 132 && std::memcmp(buf + 128, "DICM", 4) == 0;
}

AnyImage read_with_itk(const fs::path& file, const ImageReadOptions& opt, const std::string& expect_io,
                       RawHeader* header_out) {
  const Format f = format_of(file);
  ImageGeometry g;
  RawHeader hdr;
  std::vector<std::byte> raw;
  AnyImage direct;
  bool is_direct = false;
  itk_read(file.string(), [&](const RawHeader& h) -> void* {
    hdr = h;
    if (h.io_class.empty())
      throw FormatError(quoted(file) + ": not a readable " + format_name(f) +
                        " file (wrong magic number or corrupt header)");
    if (!expect_io.empty() && h.io_class != expect_io)
      throw FormatError(quoted(file) + ": not a " + format_name(f) + " file (its content is read by ITK's " +
                        h.io_class + ")");
    g = to_geometry(h.geometry, file);
    const bool rgb = (h.kind == RawPixelKind::rgb || h.kind == RawPixelKind::rgba) &&
                     (h.components == 3 || h.components == 4) &&
                     (h.component == RawComponent::u8 || h.component == RawComponent::u16);
    if (h.components != 1 && !rgb)
      throw FormatError(quoted(file) + ": pixels with " + std::to_string(h.components) + " components (" +
                        h.kind_name + ") are not supported; only scalar images (and RGB/RGBA, read as grey)");
    if (h.component == RawComponent::unknown || h.component_size <= 0)
      throw FormatError(quoted(file) + ": unknown pixel component type");
    // Bytes: the file's samples plus, when converted, the output buffer; overflow-safe in double.
    const double voxels = static_cast<double>(g.voxel_count());
    const double in_bytes = voxels * h.component_size * h.components;
    bool converted = rgb;
    switch (h.component) {
    case RawComponent::i8:
    case RawComponent::u32:
    case RawComponent::u64:
    case RawComponent::i64:
    case RawComponent::f80: converted = true; break;
    default: break;
    }
    const double total = in_bytes + (converted ? voxels * 8 : 0);
    const std::string what = size_string(g) + " " + component_name(h.component) +
                             (h.components > 1 ? "×" + std::to_string(h.components) : std::string()) + " image";
    check_memory(total > 1.8e19 ? std::numeric_limits<std::uint64_t>::max() : static_cast<std::uint64_t>(total),
                 opt, file, what);
    if (!converted) {
      is_direct = true;
      switch (h.component) {
      case RawComponent::u8: direct = Image<std::uint8_t>(g); break;
      case RawComponent::u16: direct = Image<std::uint16_t>(g); break;
      case RawComponent::i16: direct = Image<std::int16_t>(g); break;
      case RawComponent::i32: direct = Image<std::int32_t>(g); break;
      case RawComponent::f32: direct = Image<float>(g); break;
      case RawComponent::f64: direct = Image<double>(g); break;
      default: throw FormatError(quoted(file) + ": unsupported pixel component type");
      }
      return std::visit([](auto& im) -> void* { return im.data(); }, direct);
    }
    raw.resize(static_cast<std::size_t>(in_bytes));
    return raw.data();
  }, expect_io == "GDCMImageIO");
  if (header_out) *header_out = hdr;
  if (is_direct) return direct;
  if (hdr.components > 1)
    return hdr.component == RawComponent::u8 ? convert_rgb<std::uint8_t>(raw, g, hdr.components)
                                             : convert_rgb<std::uint16_t>(raw, g, hdr.components);
  switch (hdr.component) {
  case RawComponent::i8: return convert_raw<std::int16_t, std::int8_t>(raw, g);
  case RawComponent::u32: return convert_wide_int<std::uint32_t>(raw, g);
  case RawComponent::u64: return convert_wide_int<std::uint64_t>(raw, g);
  case RawComponent::i64: return convert_wide_int<std::int64_t>(raw, g);
  case RawComponent::f80: return convert_raw<double, long double>(raw, g);
  default: break;
  }
  throw FormatError(quoted(file) + ": unsupported pixel component type " + component_name(hdr.component));
}

} // namespace detail

// ================================================================ public API

bool is_image_path(const fs::path& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return true;
  return format_of(path) != Format::unknown || detail::is_nifti_pair_path(path); // + .hdr/.img
}

bool is_dicom_path(const fs::path& path) {
  std::error_code ec;
  return fs::is_directory(path, ec) || format_of(path) == Format::dicom;
}

ImageReadResult read_image_ex(const fs::path& path, const ImageReadOptions& opt) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw IoError("cannot read " + quoted(path) + ": no such file or folder");
  if (fs::is_directory(path, ec)) return detail::read_dicom(path, opt);
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw IoError("cannot read " + quoted(path) + ": permission denied or unreadable");
  }
  Format f = format_of(path);
  if (f == Format::unknown && detail::is_nifti_pair_path(path)) { // NIfTI .hdr/.img (detail/nifti.cpp)
    try {
      return detail::read_nifti_pair(path, opt);
    } catch (const std::bad_alloc&) {
      throw InputError("cannot read " + quoted(path) + ": out of memory");
    }
  }
  if (f == Format::unknown && detail::has_dicom_magic(path)) f = Format::dicom;
  if (f == Format::unknown)
    throw FormatError(quoted(path) + ": unknown image format (known: " + known_extensions() + ")");
  if (f == Format::dicom) return detail::read_dicom(path, opt);
  if (file_size_or_zero(path) == 0) throw FormatError(quoted(path) + ": empty file");
  try {
    ImageReadResult r;
    if (f == Format::mgh || f == Format::mgz || f == Format::inr || f == Format::inr_gz) {
      // decoded by anatomesh itself (detail/mgh.cpp, detail/inr.cpp), never by ITK
      if (f == Format::mgh || f == Format::mgz) {
        detail::MghFile m = detail::read_mgh_file(path, opt);
        r.image = std::move(m.image);
        r.warnings = std::move(m.warnings);
      } else {
        detail::InrFile m = detail::read_inr_file(path, opt);
        r.image = std::move(m.image);
        r.warnings = std::move(m.warnings);
      }
      return r;
    }
    if (f == Format::nifti || f == Format::nifti_gz) // our own reader (detail/nifti.cpp), not ITK
      return detail::read_nifti_file(path, f == Format::nifti_gz, opt);
    // Our own header checks before ITK sees the file (detail/meta_nrrd_check.hpp, png_check.hpp).
    if (f == Format::mha || f == Format::mhd) detail::check_metaimage_file(path, opt);
    if (f == Format::nrrd || f == Format::nhdr) detail::check_nrrd_file(path, opt);
    if (f == Format::png) detail::check_png_file(path, opt);
    if (f == Format::tiff) detail::check_tiff_file(path, opt); // IFD chain, strips, memory
    r.image = detail::read_with_itk(path, opt, io_class_of(f));
    return r;
  } catch (const std::bad_alloc&) {
    throw InputError("cannot read " + quoted(path) + ": out of memory");
  }
}

AnyImage read_image(const fs::path& path, const ImageReadOptions& opt) {
  return std::move(read_image_ex(path, opt).image);
}

void check_image_output_format(const fs::path& path) {
  const Format f = format_of(path);
  if (f == Format::inr || f == Format::inr_gz)
    throw FormatError("cannot write " + quoted(path) + ": INRIMAGE is read only (write .nii.gz, .mgz, .nrrd, ...)");
  if (f == Format::unknown || f == Format::dicom)
    throw FormatError("cannot write " + quoted(path) +
                      ": unknown or unsupported output format (known: .nii, .nii.gz, .nrrd, .nhdr, "
                      ".mha, .mhd, .png, .tif, .tiff, .mgh, .mgz)");
}

void check_image_writable(const AnyImage& image, const fs::path& path,
                          const ImageWriteOptions& opt) {
  check_image_writable(geometry(image), pixel_type(image), path, opt);
}

void check_image_writable(const ImageGeometry& g, PixelType pt, const fs::path& path,
                          const ImageWriteOptions& opt) {
  check_image_output_format(path);
  const Format f = format_of(path);
  if (f == Format::png) {
    if (g.dimension != 2)
      throw ParameterError("cannot write " + quoted(path) + ": PNG holds 2D images only (this one is " +
                           std::to_string(g.dimension) + "D, " + detail::size_string(g) + ")");
    if (pt != PixelType::u8 && pt != PixelType::u16)
      throw ParameterError("cannot write " + quoted(path) + ": PNG holds u8 or u16 pixels only (this is " +
                           std::string(pixel_type_name(pt)) + ")");
  }
  if (f == Format::tiff && g.dimension == 4)
    throw ParameterError("cannot write " + quoted(path) + ": TIFF holds 2D or 3D images only");
  if (g.dimension == 2 &&
      (std::abs(g.direction(2, 2) - 1.0) > 1e-12 || g.direction.row(2).head<2>().norm() > 1e-12 ||
       g.direction.col(2).head<2>().norm() > 1e-12) && !opt.allow_geometry_loss)
    throw ParameterError("cannot write " + quoted(path) +
                         ": a 2D image whose direction leaves the x–y plane cannot be stored in a 2D file");
  if (f == Format::mgh || f == Format::mgz) detail::check_mgh_writable(g, pt, path, opt);
  check_output_path(path, opt.force);
}

void write_image(const AnyImage& image, const fs::path& path, const ImageWriteOptions& opt) {
  check_image_writable(image, path, opt);
  const Format f = format_of(path);
  const bool compress = opt.compress || f == Format::nifti_gz;
  try {
    if (f == Format::mgh || f == Format::mgz) { // anatomesh's own encoder (detail/mgh.cpp)
      detail::write_mgh_file(image, path, f == Format::mgz, opt);
      return;
    }
    if (f == Format::mhd || f == Format::nhdr) {
      // Detached header + data file: write both under their final names into a temporary
      // sub-folder (so the header's data-file reference is right), then move the data file(s)
      // and, last, the header into place.
      const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
      const fs::path tmpdir = dir / (".anatomesh-tmpdir-" + std::to_string(::getpid()) + "-" +
                                     std::to_string(g_tmpdir_counter++));
      fs::create_directory(tmpdir);
      struct Cleanup {
        fs::path p;
        ~Cleanup() {
          std::error_code e;
          fs::remove_all(p, e);
        }
      } cleanup{tmpdir};
      const fs::path tmp_header = tmpdir / path.filename();
      write_raw(image, tmp_header, path, compress);
      verify_written(tmp_header, path, image, opt.allow_geometry_loss);
      std::vector<fs::path> data_files;
      for (const auto& e : fs::directory_iterator(tmpdir))
        if (e.path().filename() != path.filename()) data_files.push_back(e.path());
      for (const auto& d : data_files)
        if (fs::exists(dir / d.filename()) && !opt.force)
          throw IoError("cannot write " + quoted(path) + ": its data file " + quoted(dir / d.filename()) +
                        " exists (use --force to overwrite)");
      std::error_code ec;
      for (const auto& d : data_files) {
        fs::rename(d, dir / d.filename(), ec);
        if (ec) throw IoError("cannot write " + quoted(dir / d.filename()) + ": " + ec.message());
      }
      fs::rename(tmp_header, path, ec);
      if (ec) throw IoError("cannot write " + quoted(path) + ": " + ec.message());
      return;
    }
    AtomicOutput out(path, opt.force);
    write_raw(image, out.temp_path(), path, compress);
    verify_written(out.temp_path(), path, image, opt.allow_geometry_loss);
    out.commit();
  } catch (const fs::filesystem_error& e) {
    throw IoError("cannot write " + quoted(path) + ": " + e.code().message());
  }
}

} // namespace anatomesh
