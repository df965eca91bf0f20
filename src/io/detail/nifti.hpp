#pragma once
/// \file
/// NIfTI-1 and NIfTI-2 reader (.nii, .nii.gz), written without ITK or niftilib. Not part of the
/// public API; docs/formats.md ("NIfTI") describes what is accepted and refused and why.
///
/// Two stages, both usable on bytes in memory (for fuzz targets):
///  1. `parse_nifti_header` validates every header field the image depends on and derives the
///     sample type, the data size (on-disk type, checked 64-bit products), the intensity scaling
///     (nibabel / NIfTI semantics) and the geometry in LPS (the transform ITK 5.2 would choose:
///     see docs/formats.md). Every refusal is a one-line FormatError naming the file, the field
///     and its value; tolerable oddities become `warnings`.
///  2. `decode_nifti` reads the samples from a `NiftiSource` straight into the output image's
///     buffer (one read of the whole data; byte swapping, scaling and widening in place where
///     the output type allows), then maps them to anatomesh's pixel types.

#include "anatomesh/io/image_io.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <span>
#include <string>
#include <vector>

namespace anatomesh::detail {

/// NIfTI sample types that can be read (datatype codes 2, 256, 4, 512, 8, 768, 1024, 1280, 16,
/// 64, 128, 2304).
enum class NiftiSample { u8, i8, i16, u16, i32, u32, i64, u64, f32, f64, rgb24, rgba32 };

/// "u8", "i8", ..., "rgb24", "rgba32".
const char* nifti_sample_name(NiftiSample s);

/// `available` value of `parse_nifti_header` when the file size is not known yet (.nii.gz: the
/// decompressed size is checked while inflating).
inline constexpr std::uint64_t nifti_size_unknown = std::numeric_limits<std::uint64_t>::max();

/// The bytes `parse_nifti_header` needs from the start of a file: 348 (NIfTI-1), 540 (NIfTI-2).
inline constexpr std::size_t nifti1_header_bytes = 348, nifti2_header_bytes = 540;

struct NiftiHeader {
  // ---- fields as stored (after byte swapping), NIfTI-2 widths
  int version = 1;      ///< 1 or 2
  bool pair = false;    ///< the header of a .hdr/.img pair (magic "ni1" / "ni2")
  bool swapped = false; ///< the file's byte order is not this machine's
  std::array<std::int64_t, 8> dim{};
  std::array<double, 8> pixdim{};
  int datatype = 0, bitpix = 0;
  double vox_offset = 0; ///< as stored (NIfTI-1: float)
  double scl_slope = 0, scl_inter = 0;
  int qform_code = 0, sform_code = 0, xyzt_units = 0, intent_code = 0;
  std::array<double, 3> quatern{}, qoffset{};
  std::array<std::array<double, 4>, 3> srow{};

  // ---- derived and validated
  NiftiSample sample = NiftiSample::u8;
  int sample_bytes = 1;          ///< on disk, per voxel (RGB24: 3)
  std::uint64_t data_offset = 0; ///< where the samples start (vox_offset)
  std::uint64_t voxels = 0;      ///< ∏ dim[1..dim[0]]
  std::uint64_t data_bytes = 0;  ///< voxels × sample_bytes
  /// slope · stored + intercept, applied when scl_slope is finite and non-zero and
  /// (scl_slope, scl_inter) ≠ (1, 0); never to RGB.
  IntensityScaling scaling;
  ImageGeometry geometry;     ///< LPS millimetres; 2D, 3D or 4D
  const char* transform = ""; ///< what gave the geometry: "sform", "qform" or "none"
  std::vector<std::string> warnings;
};

/// Parses and validates a NIfTI-1 or NIfTI-2 single-file header (magic "n+1" / "n+2"), or with
/// `pair` the header of a .hdr/.img pair (magic "ni1" / "ni2"; vox_offset ≥ 0, into the .img).
/// `bytes`: the start of the (decompressed) file, at least the header struct (348 or 540 bytes;
/// more is ignored). `available`: the (decompressed) file's size, or `nifti_size_unknown`; when
/// known, vox_offset + data bytes must fit in it. The memory the decoding will need is checked
/// against `opt.max_bytes` (InputError) before the size. `name` names the file in messages.
/// \throw FormatError naming `name`, the field and its value; InputError (memory).
NiftiHeader parse_nifti_header(std::span<const std::byte> bytes, std::uint64_t available,
                               const std::string& name, const ImageReadOptions& opt = {},
                               bool pair = false);

/// The bytes the decoding of `h` may hold at once (output buffer plus a conversion buffer).
std::uint64_t nifti_decode_peak_bytes(const NiftiHeader& h);

/// Where `decode_nifti` takes the samples from: the file's bytes from `h.data_offset` on.
class NiftiSource {
public:
  virtual ~NiftiSource() = default;
  /// Fills `dst` with the next `n` bytes of sample data; throws FormatError (naming the file and
  /// the bytes the header needs) when the data end early.
  virtual void read(std::byte* dst, std::uint64_t n) = 0;
};

/// Decodes the samples of `h` (see image_io.hpp for the pixel types produced).
/// \throw FormatError from `src`; InputError when out of memory.
AnyImage decode_nifti(const NiftiHeader& h, NiftiSource& src, const std::string& name);

/// Memory-only reading of a whole file's bytes: a .nii, or a .nii.gz (recognised by the gzip
/// magic; inflated in memory, exactly vox_offset + data bytes required).
ImageReadResult read_nifti_memory(std::span<const std::byte> file, const std::string& name,
                                  const ImageReadOptions& opt = {});

/// True for names ending .hdr, .img or .img.gz (any case): a NIfTI .hdr/.img pair.
bool is_nifti_pair_path(const std::filesystem::path& path);

/// Reads a NIfTI .hdr/.img pair, given either file: the header from the .hdr, the samples from
/// the .img (or .img.gz) beside it, at vox_offset. An Analyze 7.5 .hdr (no NIfTI magic) is refused.
ImageReadResult read_nifti_pair(const std::filesystem::path& path, const ImageReadOptions& opt);

/// Reads a .nii (`gz` false: read straight into the image buffer with pread) or a .nii.gz.
/// \throw IoError (cannot open/read), FormatError, InputError (memory).
ImageReadResult read_nifti_file(const std::filesystem::path& path, bool gz,
                                const ImageReadOptions& opt);

} // namespace anatomesh::detail
