#pragma once
// FreeSurfer MGH / MGZ images, decoded and encoded by anatomesh itself (Debian's ITK has no MGH
// IO). The format, the choices made where readers disagree and the checks are described in
// docs/formats.md ("MGH/MGZ").
//
// parse_mgh works on the whole uncompressed file in memory and is the entry point a fuzzer calls;
// read_mgh_file and write_mgh_file add the file system and gzip (.mgz).

#include "anatomesh/core/types.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace anatomesh::detail {

/// Bytes of the fixed MGH header (big-endian); the data start right after it.
inline constexpr std::size_t k_mgh_header_bytes = 284;
/// Bytes of footer and tags read after the data at most (more are ignored).
inline constexpr std::uint64_t k_mgh_max_footer_bytes = std::uint64_t{64} << 20;

/// The 284-byte header as stored (after the goodRASFlag rule: see `vox2ras`).
struct MghHeader {
  std::int32_t version = 1;
  std::array<std::int32_t, 4> dims{1, 1, 1, 1}; ///< width, height, depth, frames
  std::int32_t type = 0;                        ///< 0 UCHAR, 1 INT, 3 FLOAT, 4 SHORT
  std::int32_t dof = 0;
  std::int16_t good_ras_flag = 1;
  std::array<double, 3> voxel_size{1, 1, 1}; ///< xsize, ysize, zsize (mm)
  /// Direction columns in RAS: x_ras = (x_r, x_a, x_s), then y_ras, z_ras.
  std::array<std::array<double, 3>, 3> mdc{{{-1, 0, 0}, {0, 0, -1}, {0, 1, 0}}};
  std::array<double, 3> c_ras{0, 0, 0}; ///< RAS (mm) of voxel (w/2, h/2, d/2)

  /// Sample size on disk (1, 2 or 4 bytes).
  std::size_t element_bytes() const;
  /// width·height·depth·frames (checked when parsed).
  std::uint64_t samples() const;
  /// FreeSurfer's vox2ras (RAS mm): [M | c_ras − M·(w/2, h/2, d/2)], M = Mdc·diag(voxel size).
  Mat4d vox2ras() const;
  /// The "surface RAS" (tkr) vox2ras, independent of directions and c_ras.
  Mat4d vox2ras_tkr() const;
};

struct MghTag {
  std::int32_t id = 0;
  std::uint64_t offset = 0; ///< payload position in the file
  std::uint64_t length = 0; ///< payload bytes
};

/// The optional scan parameters after the data, and the tags after them.
struct MghFooter {
  bool present = false;
  double tr_ms = 0, flip_angle = 0, te_ms = 0, ti_ms = 0, fov = 0;
  std::vector<MghTag> tags; ///< those read before the first tag that could not be
};

struct MghFile {
  MghHeader header;
  MghFooter footer;
  /// Non-fatal findings, one line each, without the file name (goodRASFlag ≤ 0, dropped tags).
  std::vector<std::string> warnings;
  /// The samples (x fastest, then y, z, frame) with, from parse_mgh, the LPS geometry; from
  /// decode_mgh only the size (unit spacing, identity direction) and a 4D image when frames > 1.
  AnyImage image;
};

/// Parses only the 284-byte header (the prefix of the uncompressed file): checks the version,
/// the sizes (each 1..2³¹−1, the product and its bytes in 64 bits), the type and, when
/// goodRASFlag > 0, that spacing, directions and c_ras are finite, the spacing > 0 and the
/// direction matrix non-singular. goodRASFlag ≤ 0 gives FreeSurfer's coronal default (LIA,
/// spacing 1, c_ras 0) and sets `*no_ras` when given. Throws FormatError naming `name`.
MghHeader parse_mgh_header(std::span<const std::byte> prefix, const std::string& name,
                           bool* no_ras = nullptr);

/// Decodes a whole uncompressed MGH file: header, samples (checked against `opt.max_bytes` or
/// the memory before allocating), footer and tags (read defensively: a damaged footer or tag
/// is dropped with a warning, never the volume). Short data → FormatError. The geometry is not
/// checked beyond parse_mgh_header: the image carries the size only (see MghFile::image).
MghFile decode_mgh(std::span<const std::byte> file, const std::string& name,
                   const ImageReadOptions& opt = {});

/// decode_mgh plus the LPS geometry: spacing = voxel size, direction = diag(−1,−1,1)·Mdc,
/// origin = diag(−1,−1,1)·P0; frames > 1 give a 4D image with time step TR/1000 s (1 s when TR
/// is not positive). Throws FormatError when the direction cosines are not orthonormal (to
/// 1e-4): anatomesh images need orthonormal directions.
MghFile parse_mgh(std::span<const std::byte> file, const std::string& name,
                  const ImageReadOptions& opt = {});

/// LPS geometry of a header (as parse_mgh); throws FormatError naming `name`.
ImageGeometry mgh_geometry(const MghHeader& h, double tr_ms, const std::string& name);

/// parse_mgh of a gzip-compressed file (.mgz) held in memory: the decompressed stream is capped
/// at 284 + data + 64 MiB and must hold at least 284 + data bytes; corrupt data or a CRC
/// mismatch → FormatError; a stream cut after the samples only loses the footer (warning).
MghFile parse_mgz(std::span<const std::byte> compressed, const std::string& name,
                  const ImageReadOptions& opt = {});

/// Reads a .mgh / .mgz file: gzip-compressed (parse_mgz) when it starts with the gzip magic,
/// whatever its name; otherwise at most 284 + data + 64 MiB of it (parse_mgh).
MghFile read_mgh_file(const std::filesystem::path& file, const ImageReadOptions& opt);

/// Throws ParameterError when MGH cannot hold an image of geometry `g` and pixel type `pt`:
/// 3D and 4D only; u8, i16, i32, f32 natively, u16 stored exactly as i32 (read back as i32),
/// f64 refused; a 4D image's time origin must be 0 unless `allow_geometry_loss`.
void check_mgh_writable(const ImageGeometry& g, PixelType pt, const std::filesystem::path& path,
                        const ImageWriteOptions& opt);

/// The complete file (uncompressed) for `image`: header, big-endian samples, footer (TR =
/// time step·1000 ms for 4D images, else 0), no tags.
std::vector<std::byte> encode_mgh(const AnyImage& image, const std::string& name);

/// Writes `image` atomically (temporary file, header read back and checked, rename) as .mgh,
/// or gzip-compressed when `gz`. check_mgh_writable must have passed.
void write_mgh_file(const AnyImage& image, const std::filesystem::path& path, bool gz,
                    const ImageWriteOptions& opt);

} // namespace anatomesh::detail
