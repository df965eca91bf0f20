// NIfTI-1 / NIfTI-2 reader: header validation, orientation (ITK 5.2's choice of sform or qform),
// intensity scaling and data decoding (raw, gzip through zlib). See nifti.hpp and
// docs/formats.md ("NIfTI").

#include "nifti.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/memory.hpp"
#include "image_io_detail.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fcntl.h>
#include <functional>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

namespace anatomesh::detail {
namespace {

using M34 = std::array<std::array<double, 4>, 3>;

std::string q(const std::string& name) { return "'" + name + "'"; }

[[noreturn]] void fail(const std::string& name, const std::string& what) {
  throw FormatError(q(name) + ": " + what);
}

std::string num(double v) { return error_number(v); }

/// Reads header fields in the file's byte order.
class Fields {
public:
  Fields(std::span<const std::byte> b, bool swap) : b_(b), swap_(swap) {}
  template <class T> T get(std::size_t off) const {
    unsigned char tmp[sizeof(T)];
    std::memcpy(tmp, b_.data() + off, sizeof(T));
    if (swap_) std::reverse(tmp, tmp + sizeof(T));
    T v;
    std::memcpy(&v, tmp, sizeof(T));
    return v;
  }

private:
  std::span<const std::byte> b_;
  bool swap_;
};

void read_fields_v1(const Fields& f, NiftiHeader& h) {
  for (std::size_t i = 0; i < 8; ++i) {
    h.dim[i] = f.get<std::int16_t>(40 + 2 * i);
    h.pixdim[i] = f.get<float>(76 + 4 * i);
  }
  h.intent_code = f.get<std::int16_t>(68);
  h.datatype = f.get<std::int16_t>(70);
  h.bitpix = f.get<std::int16_t>(72);
  h.vox_offset = f.get<float>(108);
  h.scl_slope = f.get<float>(112);
  h.scl_inter = f.get<float>(116);
  h.xyzt_units = f.get<std::uint8_t>(123);
  h.qform_code = f.get<std::int16_t>(252);
  h.sform_code = f.get<std::int16_t>(254);
  for (std::size_t i = 0; i < 3; ++i) {
    h.quatern[i] = f.get<float>(256 + 4 * i);
    h.qoffset[i] = f.get<float>(268 + 4 * i);
    for (std::size_t c = 0; c < 4; ++c) h.srow[i][c] = f.get<float>(280 + 16 * i + 4 * c);
  }
}

void read_fields_v2(const Fields& f, NiftiHeader& h) {
  h.datatype = f.get<std::int16_t>(12);
  h.bitpix = f.get<std::int16_t>(14);
  for (std::size_t i = 0; i < 8; ++i) {
    h.dim[i] = f.get<std::int64_t>(16 + 8 * i);
    h.pixdim[i] = f.get<double>(104 + 8 * i);
  }
  h.vox_offset = static_cast<double>(f.get<std::int64_t>(168));
  h.scl_slope = f.get<double>(176);
  h.scl_inter = f.get<double>(184);
  h.qform_code = f.get<std::int32_t>(344);
  h.sform_code = f.get<std::int32_t>(348);
  for (std::size_t i = 0; i < 3; ++i) {
    h.quatern[i] = f.get<double>(352 + 8 * i);
    h.qoffset[i] = f.get<double>(376 + 8 * i);
    for (std::size_t c = 0; c < 4; ++c) h.srow[i][c] = f.get<double>(400 + 32 * i + 8 * c);
  }
  h.xyzt_units = f.get<std::int32_t>(500);
  h.intent_code = f.get<std::int32_t>(504);
}

std::string printable(std::span<const std::byte> b) {
  std::string s;
  for (const std::byte c : b) {
    const auto u = static_cast<unsigned char>(c);
    if (u >= 32 && u < 127) {
      s += static_cast<char>(u);
    } else {
      static const char* hex = "0123456789abcdef";
      s += "\\x";
      s += hex[u >> 4];
      s += hex[u & 15];
    }
  }
  return s;
}

/// sizeof_hdr, byte order and magic: fills version and swapped, reads the fields.
void read_header_struct(std::span<const std::byte> bytes, const std::string& name, NiftiHeader& h,
                        bool pair) {
  if (bytes.size() < 4) fail(name, "truncated NIfTI header (" + std::to_string(bytes.size()) + " bytes)");
  std::uint32_t size;
  std::memcpy(&size, bytes.data(), 4);
  const std::uint32_t swapped = __builtin_bswap32(size);
  if (size == 348 || swapped == 348) {
    h.version = 1;
  } else if (size == 540 || swapped == 540) {
    h.version = 2;
  } else {
    fail(name, "not a NIfTI file: sizeof_hdr = " + std::to_string(static_cast<std::int32_t>(size)) +
                   " (NIfTI-1 has 348, NIfTI-2 540)");
  }
  h.swapped = size != 348 && size != 540;
  const std::size_t need = h.version == 1 ? nifti1_header_bytes : nifti2_header_bytes;
  if (bytes.size() < need)
    fail(name, "truncated NIfTI-" + std::to_string(h.version) + " header (" +
                   std::to_string(bytes.size()) + " bytes, the header needs " + std::to_string(need) + ")");
  h.pair = pair;
  if (h.version == 1) {
    const auto m = bytes.subspan(344, 4);
    if (!pair && std::memcmp(m.data(), "ni1\0", 4) == 0)
      fail(name, "the NIfTI magic 'ni1' marks the header of a .hdr/.img pair: read the pair through "
                 "its .hdr file");
    if (pair && std::memcmp(m.data(), "n+1\0", 4) == 0)
      fail(name, "a single-file NIfTI header (magic 'n+1') in a .hdr/.img pair: name it .nii");
    if (std::memcmp(m.data(), pair ? "ni1\0" : "n+1\0", 4) != 0)
      fail(name, "no NIfTI magic at byte 344 (found '" + printable(m) +
                     "', expected '" + (pair ? "ni1" : "n+1") +
                     "'): an Analyze 7.5 header, whose orientation is ambiguous, or a "
                     "corrupt NIfTI-1 file; convert it with a tool that knows its orientation");
    read_fields_v1(Fields(bytes, h.swapped), h);
  } else {
    const auto m = bytes.subspan(4, 8);
    const char* magic = pair ? "ni2\0\r\n\032\n" : "n+2\0\r\n\032\n";
    if (std::memcmp(m.data(), pair ? "n+2\0" : "ni2\0", 4) == 0)
      fail(name, pair ? "a single-file NIfTI-2 header (magic 'n+2') in a .hdr/.img pair: name it .nii"
                      : "the NIfTI magic 'ni2' marks the header of a .hdr/.img pair: read the pair "
                        "through its .hdr file");
    if (std::memcmp(m.data(), magic, 4) != 0)
      fail(name, "no NIfTI-2 magic at byte 4 (found '" + printable(m) + "', expected '" +
                     (pair ? "ni2" : "n+2") + "')");
    if (std::memcmp(m.data(), magic, 8) != 0)
      fail(name, "damaged NIfTI-2 magic '" + printable(m) +
                     "' (expected " + (pair ? "ni2" : "n+2") +
                     "\\0\\r\\n\\x1a\\n): the file was altered by a text-mode transfer");
    read_fields_v2(Fields(bytes, h.swapped), h);
  }
}

/// dim[]: 1..7 dimensions, sizes ≥ 1, checked products. Returns the image dimension (trailing
/// axes of size 1 beyond the third dropped, as ITK does).
int check_dims(NiftiHeader& h, const std::string& name) {
  const std::int64_t nd = h.dim[0];
  if (nd < 1 || nd > 7)
    fail(name, "invalid NIfTI header: dim[0] = " + std::to_string(nd) +
                   " (the number of dimensions must be 1 to 7)");
  std::uint64_t count = 1;
  for (std::size_t i = 1; i <= static_cast<std::size_t>(nd); ++i) {
    const std::int64_t n = h.dim[i];
    if (n < 1)
      fail(name, "invalid NIfTI header: dim[" + std::to_string(i) + "] = " + std::to_string(n) +
                     " (axis sizes must be at least 1)");
    if (n > std::numeric_limits<std::int32_t>::max())
      fail(name, "invalid NIfTI header: dim[" + std::to_string(i) + "] = " + std::to_string(n) +
                     " (at most 2147483647 samples along an axis)");
    if (__builtin_mul_overflow(count, static_cast<std::uint64_t>(n), &count) || count > (std::uint64_t{1} << 60))
      fail(name, "invalid NIfTI header: the dimensions multiply to more than 2^60 samples");
  }
  h.voxels = count;
  int real = static_cast<int>(nd);
  while (real > 3 && h.dim[static_cast<std::size_t>(real)] == 1) --real;
  if (real == 1)
    fail(name, "a 1-dimensional NIfTI image (dim[0] = 1, dim[1] = " + std::to_string(h.dim[1]) +
                   "): only 2D, 3D and 4D images are read");
  if (real > 4)
    fail(name, "a " + std::to_string(real) + "-dimensional NIfTI image (dim[" + std::to_string(real) +
                   "] = " + std::to_string(h.dim[static_cast<std::size_t>(real)]) + ", intent_code " +
                   std::to_string(h.intent_code) +
                   "): vector, tensor and 5D data are not read (only 2D, 3D and 4D scalar images)");
  return real;
}

struct TypeInfo {
  int code;
  const char* name;
  int bytes;
  bool readable;
  NiftiSample sample;
};

constexpr TypeInfo kTypes[] = {
    {2, "uint8", 1, true, NiftiSample::u8},         {4, "int16", 2, true, NiftiSample::i16},
    {8, "int32", 4, true, NiftiSample::i32},        {16, "float32", 4, true, NiftiSample::f32},
    {32, "complex64", 8, false, NiftiSample::u8},   {64, "float64", 8, true, NiftiSample::f64},
    {128, "RGB24", 3, true, NiftiSample::rgb24},    {256, "int8", 1, true, NiftiSample::i8},
    {512, "uint16", 2, true, NiftiSample::u16},     {768, "uint32", 4, true, NiftiSample::u32},
    {1024, "int64", 8, true, NiftiSample::i64},     {1280, "uint64", 8, true, NiftiSample::u64},
    {1536, "float128", 16, false, NiftiSample::u8}, {1792, "complex128", 16, false, NiftiSample::u8},
    {2048, "complex256", 32, false, NiftiSample::u8}, {2304, "RGBA32", 4, true, NiftiSample::rgba32},
};

void check_datatype(NiftiHeader& h, const std::string& name) {
  const TypeInfo* t = nullptr;
  for (const auto& k : kTypes)
    if (k.code == h.datatype) t = &k;
  if (!t)
    fail(name, "invalid NIfTI header: datatype = " + std::to_string(h.datatype) +
                   " (not a NIfTI sample type; readable: 2, 4, 8, 16, 64, 128, 256, 512, 768, 1024, "
                   "1280, 2304)");
  if (!t->readable) {
    const bool complex = std::string(t->name).rfind("complex", 0) == 0;
    fail(name, std::string("datatype = ") + std::to_string(h.datatype) + " (" + t->name + ") is not read" +
                   (complex ? ": complex samples have no single intensity; save the magnitude or the "
                              "real part as a real-valued image"
                            : ": 128-bit floats are not supported; save as float64"));
  }
  h.sample = t->sample;
  h.sample_bytes = t->bytes;
  if (h.bitpix != 8 * t->bytes)
    h.warnings.push_back("bitpix = " + std::to_string(h.bitpix) + " does not match datatype " +
                         std::to_string(h.datatype) + " (" + t->name + ", " + std::to_string(8 * t->bytes) +
                         " bits); the datatype is used");
  if (__builtin_mul_overflow(h.voxels, static_cast<std::uint64_t>(t->bytes), &h.data_bytes) ||
      h.data_bytes > (std::uint64_t{1} << 62))
    fail(name, "invalid NIfTI header: the data would be more than 2^62 bytes");
}

/// Voxel sizes (pixdim[1..3]; a zero size of a one-sample axis is taken as 1, as niftilib does)
/// and qfac.
std::array<double, 3> check_pixdim(NiftiHeader& h, const std::string& name, double& qfac) {
  for (std::size_t i = 0; i <= 3; ++i)
    if (!std::isfinite(h.pixdim[i]))
      fail(name, "the NIfTI header gives no voxel size: pixdim[" + std::to_string(i) + "] = " +
                     num(h.pixdim[i]) + " (it must be finite" +
                     (i ? ", the spacing of axis " + std::to_string(i - 1) + ")" : std::string(", qfac)")));
  std::array<double, 3> d{};
  for (std::size_t i = 1; i <= 3; ++i) {
    const double p = h.pixdim[i];
    const bool used = static_cast<std::int64_t>(i) <= h.dim[0] && h.dim[i] > 1;
    if (p < 0)
      fail(name, "negative voxel size: pixdim[" + std::to_string(i) + "] = " + num(p) +
                     " (the spacing of axis " + std::to_string(i - 1) + " must be positive)");
    if (p == 0 && used)
      fail(name, "the NIfTI header gives no voxel size: pixdim[" + std::to_string(i) + "] = 0 (the spacing of axis " +
                     std::to_string(i - 1) + " must be finite and non-zero)");
    d[i - 1] = p == 0 ? 1.0 : p;
  }
  qfac = h.pixdim[0];
  if (h.qform_code > 0) {
    if (qfac == 0) {
      h.warnings.push_back("pixdim[0] (qfac) = 0 is taken as 1");
      qfac = 1;
    } else if (qfac != 1 && qfac != -1) {
      fail(name, "invalid NIfTI header: pixdim[0] (qfac) = " + num(qfac) + " (must be -1 or 1)");
    }
  } else {
    qfac = qfac < 0 ? -1 : 1;
  }
  return d;
}

void check_vox_offset(NiftiHeader& h, const std::string& name) {
  const double v = h.vox_offset;
  const double least = h.pair ? 0 : h.version == 1 ? 352 : 544;
  const std::string says = "vox_offset = " + num(v);
  if (!std::isfinite(v) || v != std::floor(v))
    fail(name, "invalid NIfTI header: " + says + " (must be a whole number of bytes)");
  if (v < least)
    fail(name, "invalid NIfTI header: " + says + (h.pair ? " (must not be negative)" :
                   " (the data of a single-file NIfTI-" + std::to_string(h.version) + " start at byte " +
                   num(least) + " or later)"));
  if (v > 9.0e15) fail(name, "invalid NIfTI header: " + says + " (beyond any file)");
  h.data_offset = static_cast<std::uint64_t>(v);
  if (h.data_offset % 16 != 0 && !h.pair)
    h.warnings.push_back(says + " is not a multiple of 16 (the data are read from byte " +
                         std::to_string(h.data_offset) + ")");
}

void decide_scaling(NiftiHeader& h, const std::string& name) {
  const double s = h.scl_slope, b = h.scl_inter;
  if (!std::isfinite(s) || s == 0) {
    if (std::isinf(s) || (std::isfinite(b) && b != 0))
      h.warnings.push_back("scl_slope = " + num(s) + ": the values are read unscaled (scl_inter = " +
                           num(b) + " ignored), as the NIfTI standard says");
    return;
  }
  if (!std::isfinite(b))
    fail(name, "invalid NIfTI header: scl_inter = " + num(b) + " with scl_slope = " + num(s) +
                   " (the intercept of a scaled image must be finite)");
  if (s == 1 && b == 0) return;
  if (h.sample == NiftiSample::rgb24 || h.sample == NiftiSample::rgba32) {
    h.warnings.push_back("scl_slope = " + num(s) + ", scl_inter = " + num(b) +
                         " are not applied to RGB samples (NIfTI standard)");
    return;
  }
  h.scaling.applied = true;
  h.scaling.slope = s;
  h.scaling.intercept = b;
  h.scaling.stored_type = nifti_sample_name(h.sample);
}

// ---------------------------------------------------------------- orientation

M34 qform_matrix(const NiftiHeader& h, const std::array<double, 3>& d, double qfac,
                 const std::string& name) {
  double b = h.quatern[0], c = h.quatern[1], e = h.quatern[2];
  const double s = b * b + c * c + e * e;
  if (1 - s < -3 * static_cast<double>(std::numeric_limits<float>::epsilon()))
    fail(name, "invalid NIfTI qform: quatern_b, c, d = " + num(b) + ", " + num(c) + ", " + num(e) +
                   " is not a rotation (b² + c² + d² = " + num(s) + " > 1)");
  double a;
  if (1 - s < 1e-7) { // a 180° rotation: normalise (b, c, d), as niftilib does
    const double r = 1 / std::sqrt(s);
    b *= r, c *= r, e *= r;
    a = 0;
  } else {
    a = std::sqrt(1 - s);
  }
  const double R[3][3] = {{a * a + b * b - c * c - e * e, 2 * (b * c - a * e), 2 * (b * e + a * c)},
                          {2 * (b * c + a * e), a * a + c * c - b * b - e * e, 2 * (c * e - a * b)},
                          {2 * (b * e - a * c), 2 * (c * e + a * b), a * a + e * e - b * b - c * c}};
  const double scale[3] = {d[0], d[1], qfac * d[2]};
  M34 m{};
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) m[r][k] = R[r][k] * scale[k];
    m[r][3] = h.qoffset[static_cast<std::size_t>(r)];
  }
  return m;
}

/// Why ITK 5.2 would not use this sform ("" when it would): singular, sheared (columns not
/// orthogonal to 1e-4 after normalising) or column lengths ≠ pixdim (1e-3).
std::string sform_problem(const M34& S, const std::array<double, 3>& d) {
  const double det = S[0][0] * (S[1][1] * S[2][2] - S[1][2] * S[2][1]) -
                     S[0][1] * (S[1][0] * S[2][2] - S[1][2] * S[2][0]) +
                     S[0][2] * (S[1][0] * S[2][1] - S[1][1] * S[2][0]);
  if (!(std::abs(det) > 1e-5)) return "its 3×3 part is singular (determinant " + num(det) + ")";
  double n[3], R[3][3];
  for (int c = 0; c < 3; ++c) {
    n[c] = std::sqrt(S[0][c] * S[0][c] + S[1][c] * S[1][c] + S[2][c] * S[2][c]);
    for (int r = 0; r < 3; ++r) R[r][c] = S[r][c] / n[c];
  }
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const double dot = R[i][0] * R[j][0] + R[i][1] * R[j][1] + R[i][2] * R[j][2];
      if (std::abs(dot - (i == j ? 1.0 : 0.0)) > 1e-4)
        return "it is sheared (its columns are not orthogonal to 1e-4), which an image grid cannot hold";
    }
  for (int c = 0; c < 3; ++c)
    if (std::abs(n[c] - d[static_cast<std::size_t>(c)]) > 1e-3)
      return "its column lengths (" + num(n[0]) + ", " + num(n[1]) + ", " + num(n[2]) +
             " mm) differ from the voxel size pixdim[1..3] (" + num(d[0]) + ", " + num(d[1]) + ", " +
             num(d[2]) + ")";
  return {};
}

/// ITK 5.2's test of a code-2..4 sform against the qform: S·Qᵀ ≈ I (4×4, 1e-4 per entry).
bool sform_times_qform_transposed_is_identity(const M34& S, const M34& Q) {
  auto at = [](const M34& m, int r, int c) { return r < 3 ? m[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)] : (c == 3 ? 1.0 : 0.0); };
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) {
      double v = 0;
      for (int k = 0; k < 4; ++k) v += at(S, i, k) * at(Q, j, k);
      if (std::abs(v - (i == j ? 1.0 : 0.0)) > 1e-4) return false;
    }
  return true;
}

/// Largest distance (mm) between the two transforms' positions of the grid's corner voxels.
double corner_gap(const M34& A, const M34& B, const NiftiHeader& h) {
  double gap = 0;
  for (int corner = 0; corner < 8; ++corner) {
    double ijk[3];
    for (int a = 0; a < 3; ++a) {
      const std::int64_t n = a < h.dim[0] ? h.dim[static_cast<std::size_t>(a + 1)] : 1;
      ijk[a] = (corner >> a) & 1 ? static_cast<double>(n - 1) : 0.0;
    }
    double d2 = 0;
    for (std::size_t r = 0; r < 3; ++r) {
      double pa = A[r][3], pb = B[r][3];
      for (std::size_t c = 0; c < 3; ++c) pa += A[r][c] * ijk[c], pb += B[r][c] * ijk[c];
      d2 += (pa - pb) * (pa - pb);
    }
    gap = std::max(gap, std::sqrt(d2));
  }
  return gap;
}

void check_finite_transforms(const NiftiHeader& h, const std::string& name) {
  const char* qn[] = {"quatern_b", "quatern_c", "quatern_d", "qoffset_x", "qoffset_y", "qoffset_z"};
  if (h.qform_code > 0)
    for (std::size_t i = 0; i < 6; ++i) {
      const double v = i < 3 ? h.quatern[i] : h.qoffset[i - 3];
      if (!std::isfinite(v))
        fail(name, std::string("invalid NIfTI qform: ") + qn[i] + " = " + num(v) + " with qform_code " +
                       std::to_string(h.qform_code) + " (must be finite)");
    }
  const char* sn[] = {"srow_x", "srow_y", "srow_z"};
  if (h.sform_code > 0)
    for (std::size_t r = 0; r < 3; ++r)
      for (std::size_t c = 0; c < 4; ++c)
        if (!std::isfinite(h.srow[r][c]))
          fail(name, std::string("invalid NIfTI sform: ") + sn[r] + "[" + std::to_string(c) + "] = " +
                         num(h.srow[r][c]) + " with sform_code " + std::to_string(h.sform_code) +
                         " (must be finite)");
}

/// The RAS transform ITK 5.2 uses (see docs/formats.md), or nullopt-like `none` when both codes
/// are 0. Adds a warning when sform and qform both exist and differ.
bool choose_transform(NiftiHeader& h, const std::array<double, 3>& d, double qfac,
                      const std::string& name, M34& chosen) {
  const bool have_q = h.qform_code > 0, have_s = h.sform_code > 0;
  if (!have_q && !have_s) {
    h.transform = "none";
    h.warnings.push_back("neither qform nor sform is set (qform_code = sform_code = 0): the "
                         "orientation is unknown; read with identity directions and origin 0, as ITK does");
    return false;
  }
  M34 Q{}, S{};
  if (have_q) Q = qform_matrix(h, d, qfac, name);
  if (have_s) S = h.srow;
  const std::string problem = have_s ? sform_problem(S, d) : std::string();
  bool use_s = false;
  if (have_s && problem.empty())
    use_s = !have_q || h.sform_code == 1 || sform_times_qform_transposed_is_identity(S, Q);
  if (!use_s && !have_q)
    fail(name, "the sform (sform_code " + std::to_string(h.sform_code) + ") cannot be read: " + problem +
                   "; and there is no qform (qform_code 0). Resample the image to a grid (e.g. with "
                   "nibabel's resample_from_to) or give it a qform");
  chosen = use_s ? S : Q;
  h.transform = use_s ? "sform" : "qform";
  if (have_s && have_q) {
    const double gap = corner_gap(S, Q, h);
    if (!problem.empty())
      h.warnings.push_back("the sform (sform_code " + std::to_string(h.sform_code) + ") is ignored: " +
                           problem + "; the qform is used, as ITK does (they differ by up to " +
                           num(gap) + " mm at the grid corners)");
    else if (gap > 1e-3)
      h.warnings.push_back("sform (sform_code " + std::to_string(h.sform_code) + ") and qform (qform_code " +
                           std::to_string(h.qform_code) + ") differ by up to " + num(gap) +
                           " mm at the grid corners; the " + h.transform +
                           " is used, as ITK 5.2 chooses (nibabel would use the sform)");
  }
  return true;
}

double spatial_unit_mm(int xyzt_units) {
  switch (xyzt_units & 7) {
  case 1: return 1000.0; // metre
  case 3: return 0.001;  // micron
  default: return 1.0;   // mm, or unknown (taken as mm)
  }
}

double time_unit_s(int xyzt_units) {
  switch (xyzt_units & 0x38) {
  case 16: return 1e-3; // ms
  case 24: return 1e-6; // µs
  default: return 1.0;  // s, unknown, or a non-time unit
  }
}

void set_geometry(NiftiHeader& h, int real, const std::string& name) {
  double qfac = 1;
  const std::array<double, 3> d = check_pixdim(h, name, qfac);
  check_finite_transforms(h, name);
  M34 m{};
  const bool oriented = choose_transform(h, d, qfac, name, m);
  const double unit = spatial_unit_mm(h.xyzt_units);
  ImageGeometry& g = h.geometry;
  g.dimension = real;
  for (int a = 0; a < 4; ++a) g.size[static_cast<std::size_t>(a)] = a < real ? h.dim[static_cast<std::size_t>(a + 1)] : 1;
  const int axes = std::min(real, 3);
  for (int a = 0; a < 3; ++a) g.spacing[a] = a < axes ? d[static_cast<std::size_t>(a)] * unit : 1.0;
  g.origin = Vec3d::Zero();
  g.direction = Mat3d::Identity();
  if (oriented) {
    const double flip[3] = {-1, -1, 1}; // RAS → LPS
    for (int r = 0; r < axes; ++r) g.origin[r] = flip[r] * m[static_cast<std::size_t>(r)][3] * unit;
    for (int c = 0; c < axes; ++c) {
      Vec3d col = Vec3d::Zero();
      for (int r = 0; r < axes; ++r) col[r] = flip[r] * m[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)];
      const double len = col.norm();
      if (!(len > 1e-12))
        fail(name, std::string("the ") + h.transform + " gives axis " + std::to_string(c) +
                       " no direction within the image's " + std::to_string(real) + "D plane");
      g.direction.col(c) = col / len;
    }
  }
  if (real == 4) {
    const double dt = h.pixdim[4];
    if (!std::isfinite(dt) || dt < 0)
      fail(name, "invalid NIfTI header: pixdim[4] = " + num(dt) + " (the time step must be finite and positive)");
    if (dt == 0) h.warnings.push_back("pixdim[4] = 0: the time step is taken as 1 s");
    g.time_step = dt == 0 ? 1.0 : dt * time_unit_s(h.xyzt_units);
    g.time_origin = 0; // ITK's NIfTI reader ignores toffset
  }
  std::string why;
  if (!g.valid(&why))
    fail(name, std::string("invalid geometry in the NIfTI header (") + (oriented ? h.transform : "pixdim") +
                   "): " + why + (real == 2 ? " (a 2D image's axes must lie in the x-y plane)" : ""));
}

} // namespace

const char* nifti_sample_name(NiftiSample s) {
  switch (s) {
  case NiftiSample::u8: return "u8";
  case NiftiSample::i8: return "i8";
  case NiftiSample::i16: return "i16";
  case NiftiSample::u16: return "u16";
  case NiftiSample::i32: return "i32";
  case NiftiSample::u32: return "u32";
  case NiftiSample::i64: return "i64";
  case NiftiSample::u64: return "u64";
  case NiftiSample::f32: return "f32";
  case NiftiSample::f64: return "f64";
  case NiftiSample::rgb24: return "rgb24";
  case NiftiSample::rgba32: return "rgba32";
  }
  return "?";
}

NiftiHeader parse_nifti_header(std::span<const std::byte> bytes, std::uint64_t available,
                               const std::string& name, const ImageReadOptions& opt, bool pair) {
  NiftiHeader h;
  read_header_struct(bytes, name, h, pair);
  const int real = check_dims(h, name);
  check_datatype(h, name);
  check_vox_offset(h, name);
  decide_scaling(h, name);
  set_geometry(h, real, name);
  check_memory(nifti_decode_peak_bytes(h), opt, name,
               size_string(h.geometry) + " " + nifti_sample_name(h.sample) + " image");
  const std::uint64_t need = h.data_offset + h.data_bytes;
  if (available != nifti_size_unknown && available < need)
    fail(name, "truncated NIfTI file: " + std::to_string(available) + " bytes, the header needs " +
                   std::to_string(need) + " bytes (vox_offset " + std::to_string(h.data_offset) + " + " +
                   std::to_string(h.data_bytes) + " bytes of " + nifti_sample_name(h.sample) + " samples)");
  return h;
}

} // namespace anatomesh::detail

// ================================================================ decoding

namespace anatomesh::detail {
namespace {

template <class T> AnyImage adopt(std::vector<T>&& v, const ImageGeometry& g) {
  Image<T> im;
  im.buffer() = std::move(v);
  im.set_geometry(g);
  return AnyImage(std::move(im));
}

template <class T> std::byte* bytes_of(std::vector<T>& v) { return reinterpret_cast<std::byte*>(v.data()); }

void swap_samples(std::byte* p, std::uint64_t n, int size) {
  switch (size) {
  case 2:
    for (std::uint64_t i = 0; i < n; ++i) {
      std::uint16_t v;
      std::memcpy(&v, p + 2 * i, 2);
      v = __builtin_bswap16(v);
      std::memcpy(p + 2 * i, &v, 2);
    }
    break;
  case 4:
    for (std::uint64_t i = 0; i < n; ++i) {
      std::uint32_t v;
      std::memcpy(&v, p + 4 * i, 4);
      v = __builtin_bswap32(v);
      std::memcpy(p + 4 * i, &v, 4);
    }
    break;
  case 8:
    for (std::uint64_t i = 0; i < n; ++i) {
      std::uint64_t v;
      std::memcpy(&v, p + 8 * i, 8);
      v = __builtin_bswap64(v);
      std::memcpy(p + 8 * i, &v, 8);
    }
    break;
  default: break;
  }
}

/// `count` elements of C whose last `h.data_bytes` bytes hold the stored samples, in this
/// machine's byte order; `offset` receives where they start (bytes).
template <class C>
std::vector<C> read_into_tail(const NiftiHeader& h, NiftiSource& src, std::uint64_t count,
                              std::size_t& offset) {
  std::vector<C> v = huge_vector<C>(static_cast<std::size_t>(count));
  offset = static_cast<std::size_t>(count * sizeof(C) - h.data_bytes);
  src.read(bytes_of(v) + offset, h.data_bytes);
  const bool rgb = h.sample == NiftiSample::rgb24 || h.sample == NiftiSample::rgba32;
  if (h.swapped && !rgb) swap_samples(bytes_of(v) + offset, h.voxels, h.sample_bytes);
  return v;
}

constexpr std::size_t kBlock = 2048; ///< samples converted at a time (through the stack)

/// Converts n samples S at `from` to Out at `to`, first to last, a block at a time. `from` and
/// `to` may overlap when the samples lie at the end of the buffer and Out is at least as wide,
/// or both start at the same byte: a block is copied out before its results are written, and
/// the results never reach samples of a later block.
template <class Out, class S, class F> void convert(const std::byte* from, std::byte* to, std::size_t n, F f) {
  S in[kBlock];
  Out out[kBlock];
  for (std::size_t i = 0; i < n; i += kBlock) {
    const std::size_t m = std::min(kBlock, n - i);
    std::memcpy(in, from + i * sizeof(S), m * sizeof(S));
    for (std::size_t j = 0; j < m; ++j) out[j] = f(in[j]);
    std::memcpy(to + i * sizeof(Out), out, m * sizeof(Out));
  }
}

/// Smallest and largest of n samples S at `from`.
template <class S> std::pair<double, double> sample_range(const std::byte* from, std::size_t n) {
  S in[kBlock];
  S lo = std::numeric_limits<S>::max(), hi = std::numeric_limits<S>::lowest();
  for (std::size_t i = 0; i < n; i += kBlock) {
    const std::size_t m = std::min(kBlock, n - i);
    std::memcpy(in, from + i * sizeof(S), m * sizeof(S));
    for (std::size_t j = 0; j < m; ++j) {
      lo = std::min(lo, in[j]);
      hi = std::max(hi, in[j]);
    }
  }
  return {static_cast<double>(lo), static_cast<double>(hi)};
}

/// Calls f with a value of the C++ type of stored sample `s` (not RGB).
template <class F> decltype(auto) with_stored_type(NiftiSample s, F&& f) {
  switch (s) {
  case NiftiSample::u8: return f(std::uint8_t{});
  case NiftiSample::i8: return f(std::int8_t{});
  case NiftiSample::i16: return f(std::int16_t{});
  case NiftiSample::u16: return f(std::uint16_t{});
  case NiftiSample::i32: return f(std::int32_t{});
  case NiftiSample::u32: return f(std::uint32_t{});
  case NiftiSample::i64: return f(std::int64_t{});
  case NiftiSample::u64: return f(std::uint64_t{});
  case NiftiSample::f32: return f(float{});
  default: return f(double{});
  }
}

/// Calls f with a value of the C++ type of pixel type `p`.
template <class F> AnyImage with_pixel_type(PixelType p, F&& f) {
  switch (p) {
  case PixelType::u8: return f(std::uint8_t{});
  case PixelType::i16: return f(std::int16_t{});
  case PixelType::u16: return f(std::uint16_t{});
  case PixelType::i32: return f(std::int32_t{});
  case PixelType::f32: return f(float{});
  case PixelType::f64: break;
  }
  return f(double{});
}

template <class S> constexpr bool is_pixel_type_v =
    std::is_same_v<S, std::uint8_t> || std::is_same_v<S, std::int16_t> ||
    std::is_same_v<S, std::uint16_t> || std::is_same_v<S, std::int32_t> ||
    std::is_same_v<S, float> || std::is_same_v<S, double>;

/// The float type of scaled integers: f32 for 8- and 16-bit samples, f64 for 32- and 64-bit.
template <class S> using scaled_float_t = std::conditional_t<(sizeof(S) <= 2), float, double>;

/// Grey from RGB24 / RGBA32 with ITK's luminance weights (alpha ignored).
AnyImage decode_rgb(const NiftiHeader& h, NiftiSource& src) {
  std::size_t off = 0;
  std::vector<std::uint8_t> v = read_into_tail<std::uint8_t>(h, src, h.data_bytes, off);
  const auto c = static_cast<std::size_t>(h.sample_bytes);
  const auto n = static_cast<std::size_t>(h.voxels);
  for (std::size_t i = 0; i < n; ++i) {
    const double y = 0.2125 * v[i * c] + 0.7154 * v[i * c + 1] + 0.0721 * v[i * c + 2];
    v[i] = static_cast<std::uint8_t>(std::clamp(std::nearbyint(y), 0.0, 255.0));
  }
  v.resize(n);
  v.shrink_to_fit();
  return adopt(std::move(v), h.geometry);
}

/// u32, i64, u64 unscaled: i32 when every value fits, else f64 (exact up to 2^53).
template <class S> AnyImage decode_wide_int(const NiftiHeader& h, NiftiSource& src) {
  using C = std::conditional_t<sizeof(S) == 4, std::int32_t, double>;
  const auto n = static_cast<std::size_t>(h.voxels);
  std::size_t off = 0;
  std::vector<C> v = read_into_tail<C>(h, src, n, off);
  std::byte* b = bytes_of(v);
  const auto [lo, hi] = sample_range<S>(b, n); // exact for every value that could fit i32
  const bool fits = lo >= std::numeric_limits<std::int32_t>::min() && hi <= std::numeric_limits<std::int32_t>::max();
  if (fits) {
    if constexpr (sizeof(S) == 4) return adopt(std::move(v), h.geometry); // same bits
    std::vector<std::int32_t> out = huge_vector<std::int32_t>(n);
    convert<std::int32_t, S>(b, bytes_of(out), n, [](S x) { return static_cast<std::int32_t>(x); });
    return adopt(std::move(out), h.geometry);
  }
  if constexpr (sizeof(S) == 8) {
    convert<double, S>(b, b, n, [](S x) { return static_cast<double>(x); });
    return adopt(std::move(v), h.geometry);
  }
  std::vector<double> out = huge_vector<double>(n);
  convert<double, S>(b, bytes_of(out), n, [](S x) { return static_cast<double>(x); });
  return adopt(std::move(out), h.geometry);
}

AnyImage decode_unscaled(const NiftiHeader& h, NiftiSource& src) {
  return with_stored_type(h.sample, [&](auto tag) -> AnyImage {
    using S = decltype(tag);
    const auto n = static_cast<std::size_t>(h.voxels);
    std::size_t off = 0;
    if constexpr (is_pixel_type_v<S>) {
      return adopt(read_into_tail<S>(h, src, n, off), h.geometry);
    } else if constexpr (std::is_same_v<S, std::int8_t>) {
      std::vector<std::int16_t> v = read_into_tail<std::int16_t>(h, src, n, off);
      convert<std::int16_t, std::int8_t>(bytes_of(v) + off, bytes_of(v), n,
                                         [](std::int8_t x) { return static_cast<std::int16_t>(x); });
      return adopt(std::move(v), h.geometry);
    } else {
      return decode_wide_int<S>(h, src);
    }
  });
}

/// Float result: F = slope · stored + intercept, in place in one buffer of F.
template <class F, class S> AnyImage decode_scaled_float(const NiftiHeader& h, NiftiSource& src) {
  const double a = h.scaling.slope, b = h.scaling.intercept;
  const auto n = static_cast<std::size_t>(h.voxels);
  std::size_t off = 0;
  std::vector<F> v = read_into_tail<F>(h, src, n, off);
  convert<F, S>(bytes_of(v) + off, bytes_of(v), n,
                [a, b](S x) { return static_cast<F>(a * static_cast<double>(x) + b); });
  return adopt(std::move(v), h.geometry);
}

/// The integer pixel types a scaled integer image may keep, in order of preference.
template <class S> std::vector<PixelType> integer_candidates() {
  PixelType own = PixelType::i32;
  if constexpr (std::is_same_v<S, std::uint8_t>) own = PixelType::u8;
  if constexpr (std::is_same_v<S, std::int8_t> || std::is_same_v<S, std::int16_t>) own = PixelType::i16;
  if constexpr (std::is_same_v<S, std::uint16_t>) own = PixelType::u16;
  std::vector<PixelType> c{own};
  for (PixelType p : {PixelType::i16, PixelType::i32})
    if (std::find(c.begin(), c.end(), p) == c.end()) c.push_back(p);
  return c;
}

bool holds(PixelType p, double lo, double hi) {
  auto in = [&](auto tag) {
    using T = decltype(tag);
    return lo >= static_cast<double>(std::numeric_limits<T>::lowest()) &&
           hi <= static_cast<double>(std::numeric_limits<T>::max());
  };
  switch (p) {
  case PixelType::u8: return in(std::uint8_t{});
  case PixelType::i16: return in(std::int16_t{});
  case PixelType::u16: return in(std::uint16_t{});
  case PixelType::i32: return in(std::int32_t{});
  default: return true;
  }
}

/// Integer samples with integral slope and intercept: an integer type when every scaled value
/// fits one of `integer_candidates` (exactly), else the float type of S. The samples are read
/// into a buffer of S when S is a pixel type (then scaled in place when the result keeps S).
template <class S> AnyImage decode_scaled_integral(const NiftiHeader& h, NiftiSource& src) {
  constexpr bool own = is_pixel_type_v<S>;
  using C = std::conditional_t<own, S, std::byte>;
  const double a = h.scaling.slope, b = h.scaling.intercept;
  const auto n = static_cast<std::size_t>(h.voxels);
  std::size_t off = 0;
  std::vector<C> carrier = read_into_tail<C>(h, src, own ? h.voxels : h.data_bytes, off);
  std::byte* raw = bytes_of(carrier);
  const auto [lo, hi] = sample_range<S>(raw, n);
  const double ylo = std::min(a * lo + b, a * hi + b), yhi = std::max(a * lo + b, a * hi + b);
  const bool exact = std::abs(a) * std::max(std::abs(lo), std::abs(hi)) + std::abs(b) <= 9007199254740992.0;
  PixelType out = sizeof(S) <= 2 ? PixelType::f32 : PixelType::f64;
  if (exact)
    for (PixelType p : integer_candidates<S>())
      if (holds(p, ylo, yhi)) {
        out = p;
        break;
      }
  // Integer results need no rounding: in 32-bit integers when every product fits (faster). The
  // slope and intercept must fit too (all-zero samples bound nothing).
  const bool int32 = std::abs(a) * std::max(std::abs(lo), std::abs(hi)) + std::abs(b) < 2147483647.0 &&
                     std::abs(a) < 2147483647.0 && std::abs(b) < 2147483647.0;
  return with_pixel_type(out, [&](auto tag) -> AnyImage {
    using Out = decltype(tag);
    auto run = [&](std::byte* to, auto f) { convert<Out, S>(raw, to, n, f); };
    std::vector<Out> v;
    if constexpr (!own || !std::is_same_v<Out, S>) v = huge_vector<Out>(n);
    std::byte* to = v.empty() ? raw : bytes_of(v);
    if (std::is_integral_v<Out> && int32) {
      const auto ai = static_cast<std::int32_t>(a), bi = static_cast<std::int32_t>(b);
      run(to, [ai, bi](S x) { return static_cast<Out>(static_cast<std::int32_t>(x) * ai + bi); });
    } else {
      run(to, [a, b](S x) { return static_cast<Out>(a * static_cast<double>(x) + b); });
    }
    if constexpr (own && std::is_same_v<Out, S>) {
      return adopt(std::move(carrier), h.geometry);
    } else {
      carrier = {};
      return adopt(std::move(v), h.geometry);
    }
  });
}

AnyImage decode_scaled(const NiftiHeader& h, NiftiSource& src) {
  const double a = h.scaling.slope, b = h.scaling.intercept;
  const bool integral = a == std::trunc(a) && b == std::trunc(b);
  return with_stored_type(h.sample, [&](auto tag) -> AnyImage {
    using S = decltype(tag);
    if constexpr (std::is_floating_point_v<S>) return decode_scaled_float<S, S>(h, src);
    else if (integral) return decode_scaled_integral<S>(h, src);
    else return decode_scaled_float<scaled_float_t<S>, S>(h, src);
  });
}

} // namespace

std::uint64_t nifti_decode_peak_bytes(const NiftiHeader& h) {
  const std::uint64_t n = h.voxels, stored = h.data_bytes;
  switch (h.sample) {
  case NiftiSample::rgb24:
  case NiftiSample::rgba32: return stored + n;
  default: break;
  }
  const bool small = h.sample_bytes <= 2;
  if (!h.scaling.applied) {
    switch (h.sample) {
    case NiftiSample::i8: return 2 * n;
    case NiftiSample::u32:
    case NiftiSample::i64:
    case NiftiSample::u64: return stored + (h.sample == NiftiSample::u32 ? 8 : 4) * n;
    default: return stored;
    }
  }
  if (h.sample == NiftiSample::f32 || h.sample == NiftiSample::f64) return stored;
  const double a = h.scaling.slope, b = h.scaling.intercept;
  if (a == std::trunc(a) && b == std::trunc(b)) return stored + (small ? 4 : 8) * n;
  return (small ? 4 : 8) * n;
}

AnyImage decode_nifti(const NiftiHeader& h, NiftiSource& src, const std::string& name) {
  try {
    if (h.sample == NiftiSample::rgb24 || h.sample == NiftiSample::rgba32) return decode_rgb(h, src);
    return h.scaling.applied ? decode_scaled(h, src) : decode_unscaled(h, src);
  } catch (const std::bad_alloc&) {
    throw InputError(q(name) + ": out of memory for the " + size_string(h.geometry) + " image");
  }
}

// ================================================================ sources

namespace {

std::string needs(const NiftiHeader& h) {
  return "the header needs " + std::to_string(h.data_offset + h.data_bytes) + " bytes (vox_offset " +
         std::to_string(h.data_offset) + " + " + std::to_string(h.data_bytes) + " bytes of " +
         nifti_sample_name(h.sample) + " samples)";
}

class MemorySource final : public NiftiSource {
public:
  MemorySource(std::span<const std::byte> data, const NiftiHeader& h, const std::string& name)
      : data_(data), h_(h), name_(name) {}
  void read(std::byte* dst, std::uint64_t n) override {
    if (n > data_.size() - pos_)
      fail(name_, "truncated NIfTI data: " + std::to_string(data_.size()) + " bytes, " + needs(h_));
    std::memcpy(dst, data_.data() + pos_, static_cast<std::size_t>(n));
    pos_ += static_cast<std::size_t>(n);
  }

private:
  std::span<const std::byte> data_;
  std::size_t pos_ = 0;
  const NiftiHeader& h_;
  const std::string& name_;
};

/// pread until `n` bytes or the end of the file; the bytes read.
std::uint64_t pread_full(int fd, std::byte* dst, std::uint64_t n, std::uint64_t at, const std::string& name) {
  std::uint64_t done = 0;
  while (done < n) {
    const std::size_t chunk = static_cast<std::size_t>(std::min<std::uint64_t>(n - done, 1u << 30));
    const ssize_t r = ::pread(fd, dst + done, chunk, static_cast<off_t>(at + done));
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) throw IoError("cannot read " + q(name) + ": " + std::strerror(errno));
    if (r == 0) break;
    done += static_cast<std::uint64_t>(r);
  }
  return done;
}

class FileSource final : public NiftiSource {
public:
  FileSource(int fd, const NiftiHeader& h, const std::string& name) : fd_(fd), h_(h), name_(name) {}
  void read(std::byte* dst, std::uint64_t n) override {
    const std::uint64_t got = pread_full(fd_, dst, n, h_.data_offset + pos_, name_);
    if (got < n)
      fail(name_, "truncated NIfTI file: it ends after " + std::to_string(h_.data_offset + pos_ + got) +
                      " bytes, " + needs(h_));
    pos_ += n;
  }

private:
  int fd_;
  std::uint64_t pos_ = 0;
  const NiftiHeader& h_;
  const std::string& name_;
};

/// zlib inflation of a gzip (or zlib) stream, several gzip members in a row included, from an
/// input function, straight into the caller's buffers.
class Inflater {
public:
  using Input = std::function<std::size_t(unsigned char*, std::size_t)>; ///< 0 at the end
  Inflater(Input in, const std::string& name) : in_(std::move(in)), name_(name), buf_(1 << 18) {
    if (inflateInit2(&zs_, 15 + 32) != Z_OK) throw InputError(q(name) + ": cannot start zlib");
  }
  ~Inflater() { inflateEnd(&zs_); }
  Inflater(const Inflater&) = delete;
  Inflater& operator=(const Inflater&) = delete;

  /// Up to n bytes; fewer only at the end of the data (`cut()` then says whether the compressed
  /// stream was cut short). Throws FormatError on corrupt data.
  std::uint64_t read_some(std::byte* dst, std::uint64_t n) {
    std::uint64_t done = 0;
    while (done < n && !ended_) {
      if (zs_.avail_in == 0) fill(1);
      const auto chunk = static_cast<uInt>(std::min<std::uint64_t>(n - done, 1u << 30));
      zs_.next_out = reinterpret_cast<Bytef*>(dst + done);
      zs_.avail_out = chunk;
      const int ret = inflate(&zs_, Z_NO_FLUSH);
      const std::uint64_t got = chunk - zs_.avail_out;
      done += got;
      produced_ += got;
      if (ret == Z_STREAM_END) {
        fill(2);
        if (zs_.avail_in >= 2 && zs_.next_in[0] == 0x1f && zs_.next_in[1] == 0x8b)
          inflateReset(&zs_); // another gzip member follows
        else
          ended_ = true;    // the end (bytes after the last member are ignored, as gzip does)
      } else if (ret == Z_BUF_ERROR) {
        if (zs_.avail_in == 0 && input_done_) ended_ = cut_ = true;
      } else if (ret != Z_OK) {
        const std::string why = zs_.msg ? zs_.msg : "error " + std::to_string(ret);
        if (produced_ == 0) fail(name_, "not gzip-compressed data (zlib: " + why + ")");
        fail(name_, "corrupt gzip data after " + std::to_string(produced_) +
                        " decompressed bytes (zlib: " + why + ")");
      }
    }
    return done;
  }
  bool cut() const { return cut_; }
  std::uint64_t produced() const { return produced_; }

private:
  /// Makes at least `k` input bytes available unless the input ends.
  void fill(std::size_t k) {
    while (zs_.avail_in < k && !input_done_) {
      if (zs_.avail_in > 0 && zs_.next_in != buf_.data()) std::memmove(buf_.data(), zs_.next_in, zs_.avail_in);
      const std::size_t got = in_(buf_.data() + zs_.avail_in, buf_.size() - zs_.avail_in);
      if (got == 0) input_done_ = true;
      zs_.next_in = buf_.data();
      zs_.avail_in += static_cast<uInt>(got);
    }
  }

  z_stream zs_{};
  Input in_;
  const std::string& name_;
  std::vector<unsigned char> buf_;
  bool input_done_ = false, ended_ = false, cut_ = false;
  std::uint64_t produced_ = 0;
};

/// The data of a .nii.gz: first what the header read already inflated beyond vox_offset, then
/// the rest of the stream. `finish()` requires the stream to end exactly after the data.
class GzSource final : public NiftiSource {
public:
  GzSource(Inflater& z, std::span<const std::byte> prefix, const NiftiHeader& h, const std::string& name)
      : z_(z), prefix_(prefix), h_(h), name_(name) {}
  void read(std::byte* dst, std::uint64_t n) override {
    const std::uint64_t from_prefix = std::min<std::uint64_t>(n, prefix_.size());
    std::memcpy(dst, prefix_.data(), static_cast<std::size_t>(from_prefix));
    prefix_ = prefix_.subspan(static_cast<std::size_t>(from_prefix));
    if (z_.read_some(dst + from_prefix, n - from_prefix) < n - from_prefix) short_data();
  }
  void finish() {
    std::byte extra;
    if (!prefix_.empty() || z_.read_some(&extra, 1) == 1)
      fail(name_, "the decompressed file is longer than its header says (more than " +
                      std::to_string(h_.data_offset + h_.data_bytes) + " bytes: vox_offset " +
                      std::to_string(h_.data_offset) + " + " + std::to_string(h_.data_bytes) + " bytes of data)");
  }
  [[noreturn]] void short_data() const {
    fail(name_, std::string(z_.cut() ? "truncated or corrupt gzip data" : "truncated NIfTI data") +
                    ": it ends after " + std::to_string(z_.produced()) + " decompressed bytes, " + needs(h_));
  }

private:
  Inflater& z_;
  std::span<const std::byte> prefix_;
  const NiftiHeader& h_;
  const std::string& name_;
};

ImageReadResult finish_result(NiftiHeader& h, AnyImage&& image) {
  ImageReadResult r;
  r.image = std::move(image);
  r.warnings = std::move(h.warnings);
  r.scaling = h.scaling;
  return r;
}

constexpr std::size_t kHeadBytes = 544;

/// The samples of `h` from a gzip stream of which `head` (the stream's first bytes) was inflated.
ImageReadResult decode_gz(Inflater& z, NiftiHeader& h, const std::vector<std::byte>& head,
                          const std::string& name) {
  std::span<const std::byte> prefix;
  if (h.data_offset < head.size())
    prefix = std::span<const std::byte>(head).subspan(static_cast<std::size_t>(h.data_offset));
  GzSource src(z, prefix, h, name);
  if (h.data_offset > head.size()) {
    std::vector<std::byte> skip(64 * 1024);
    for (std::uint64_t left = h.data_offset - head.size(); left > 0;) {
      const std::uint64_t k = std::min<std::uint64_t>(left, skip.size());
      if (z.read_some(skip.data(), k) < k) src.short_data();
      left -= k;
    }
  }
  AnyImage image = decode_nifti(h, src, name);
  src.finish();
  return finish_result(h, std::move(image));
}

ImageReadResult read_gz(Inflater::Input in, const std::string& name, const ImageReadOptions& opt) {
  Inflater z(std::move(in), name);
  std::vector<std::byte> head(kHeadBytes);
  head.resize(static_cast<std::size_t>(z.read_some(head.data(), kHeadBytes)));
  NiftiHeader h = parse_nifti_header(head, head.size() < kHeadBytes ? head.size() : nifti_size_unknown,
                                     name, opt);
  return decode_gz(z, h, head, name);
}

Inflater::Input fd_input(int fd, const std::string& name) {
  return [fd, &name](unsigned char* dst, std::size_t n) -> std::size_t {
    for (;;) {
      const ssize_t k = ::read(fd, dst, n);
      if (k < 0 && errno == EINTR) continue;
      if (k < 0) throw IoError("cannot read " + q(name) + ": " + std::strerror(errno));
      return static_cast<std::size_t>(k);
    }
  };
}

struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

} // namespace

ImageReadResult read_nifti_memory(std::span<const std::byte> file, const std::string& name,
                                  const ImageReadOptions& opt) {
  if (file.size() >= 2 && file[0] == std::byte{0x1f} && file[1] == std::byte{0x8b}) {
    std::size_t pos = 0;
    return read_gz(
        [file, pos](unsigned char* dst, std::size_t n) mutable {
          const std::size_t k = std::min(n, file.size() - pos);
          std::memcpy(dst, file.data() + pos, k);
          pos += k;
          return k;
        },
        name, opt);
  }
  NiftiHeader h = parse_nifti_header(file.first(std::min(file.size(), kHeadBytes)), file.size(), name, opt);
  MemorySource src(file.subspan(static_cast<std::size_t>(h.data_offset)), h, name);
  AnyImage image = decode_nifti(h, src, name);
  return finish_result(h, std::move(image));
}

ImageReadResult read_nifti_file(const std::filesystem::path& path, bool gz, const ImageReadOptions& opt) {
  const std::string name = path.string();
  Fd f{::open(name.c_str(), O_RDONLY | O_CLOEXEC)};
  if (f.fd < 0) throw IoError("cannot read " + q(name) + ": " + std::strerror(errno));
  struct stat st {};
  if (::fstat(f.fd, &st) != 0) throw IoError("cannot read " + q(name) + ": " + std::strerror(errno));
  const auto size = static_cast<std::uint64_t>(st.st_size);
  std::byte head[kHeadBytes];
  const std::uint64_t got = pread_full(f.fd, head, std::min<std::uint64_t>(size, kHeadBytes), 0, name);
  const bool compressed = got >= 2 && head[0] == std::byte{0x1f} && head[1] == std::byte{0x8b};
  ImageReadResult r;
  if (compressed) {
    r = read_gz(fd_input(f.fd, name), name, opt);
  } else {
    NiftiHeader h = parse_nifti_header(std::span<const std::byte>(head, static_cast<std::size_t>(got)), size, name, opt);
    FileSource src(f.fd, h, name);
    AnyImage image = decode_nifti(h, src, name);
    r = finish_result(h, std::move(image));
  }
  if (gz != compressed)
    r.warnings.push_back(gz ? "the file is not gzip-compressed despite its .gz name (read as .nii)"
                            : "the file is gzip-compressed despite its .nii name (read as .nii.gz)");
  return r;
}

namespace {

std::string lower_name(const std::filesystem::path& p) {
  std::string n = p.filename().string();
  for (auto& c : n) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return n;
}

bool ends_with(const std::string& s, const std::string& t) {
  return s.size() >= t.size() && s.compare(s.size() - t.size(), t.size(), t) == 0;
}

/// `path` with its pair extension (.hdr, .img, .img.gz) replaced by `ext`, keeping the case of
/// an all-upper-case extension.
std::filesystem::path pair_sibling(const std::filesystem::path& path, const std::string& ext) {
  std::string n = path.filename().string();
  const std::string l = lower_name(path);
  const std::size_t cut = ends_with(l, ".img.gz") ? 7 : 4;
  const bool upper = n.size() >= cut && std::isupper(static_cast<unsigned char>(n[n.size() - cut + 1]));
  std::string e = ext;
  if (upper)
    for (auto& c : e) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return path.parent_path() / (n.substr(0, n.size() - cut) + e);
}

} // namespace

bool is_nifti_pair_path(const std::filesystem::path& path) {
  const std::string l = lower_name(path);
  return ends_with(l, ".hdr") || ends_with(l, ".img") || ends_with(l, ".img.gz");
}

ImageReadResult read_nifti_pair(const std::filesystem::path& path, const ImageReadOptions& opt) {
  const std::filesystem::path hdr = ends_with(lower_name(path), ".hdr") ? path : pair_sibling(path, ".hdr");
  const std::string hname = hdr.string();
  Fd hf{::open(hname.c_str(), O_RDONLY | O_CLOEXEC)};
  if (hf.fd < 0) throw IoError("cannot read " + q(hname) + " (the header of a .hdr/.img pair): " + std::strerror(errno));
  std::byte head[kHeadBytes];
  const std::uint64_t got = pread_full(hf.fd, head, kHeadBytes, 0, hname);
  NiftiHeader h = parse_nifti_header(std::span<const std::byte>(head, static_cast<std::size_t>(got)),
                                     nifti_size_unknown, hname, opt, true);
  std::error_code ec;
  std::filesystem::path img = pair_sibling(hdr, ".img");
  const bool gz = !std::filesystem::exists(img, ec) && std::filesystem::exists(pair_sibling(hdr, ".img.gz"), ec);
  if (gz) img = pair_sibling(hdr, ".img.gz");
  const std::string iname = img.string();
  Fd df{::open(iname.c_str(), O_RDONLY | O_CLOEXEC)};
  if (df.fd < 0) throw IoError("cannot read " + q(iname) + ", the data file of " + q(hname) + ": " + std::strerror(errno));
  if (gz) {
    Inflater z(fd_input(df.fd, iname), iname);
    return decode_gz(z, h, {}, iname);
  }
  struct stat st {};
  if (::fstat(df.fd, &st) != 0) throw IoError("cannot read " + q(iname) + ": " + std::strerror(errno));
  if (static_cast<std::uint64_t>(st.st_size) < h.data_offset + h.data_bytes)
    fail(iname, "truncated NIfTI data file: " + std::to_string(st.st_size) + " bytes, the header " + q(hname) +
                    " needs " + std::to_string(h.data_offset + h.data_bytes) + " bytes (vox_offset " +
                    std::to_string(h.data_offset) + " + " + std::to_string(h.data_bytes) + " bytes of " +
                    nifti_sample_name(h.sample) + " samples)");
  FileSource src(df.fd, h, iname);
  AnyImage image = decode_nifti(h, src, iname);
  return finish_result(h, std::move(image));
}

} // namespace anatomesh::detail
