#pragma once
// INRIMAGE-4 (.inr, .inr.gz, as written by CGAL's ImageIO), decoded by anatomesh itself; read
// only. The header rules and the choices made are described in docs/formats.md ("INRIMAGE").
//
// parse_inr works on the whole uncompressed file in memory and is the entry point a fuzzer
// calls; read_inr_file adds the file system and gzip.

#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace anatomesh::detail {

/// Longest header line accepted (CGAL reads lines in 256-character pieces).
inline constexpr std::size_t k_inr_max_line = 256;
/// Longest header read from a compressed file before "##}" must have appeared.
inline constexpr std::size_t k_inr_max_header = std::size_t{1} << 20;

struct InrHeader {
  std::int64_t xdim = 1, ydim = 1, zdim = 1, vdim = 1; ///< CGAL's defaults when absent
  enum class Kind { unknown, unsigned_fixed, signed_fixed, floating } kind = Kind::unknown;
  int bits = 0; ///< PIXSIZE: 8, 16, 32 or 64
  bool big_endian = false;
  double vx = 1, vy = 1, vz = 1; ///< voxel size (mm)
  double tx = 0, ty = 0, tz = 0; ///< position of voxel (0, 0, 0) (CGAL's Image_3::tx() ...)
  std::int64_t xo = 0, yo = 0, zo = 0; ///< integer "centre" (read, not used)
  std::size_t data_offset = 0; ///< bytes of the header, up to and including "##}\n"

  /// xdim·ydim·zdim·vdim·bits/8 (checked when parsed).
  std::uint64_t data_bytes() const;
};

struct InrFile {
  InrHeader header;
  /// Non-fatal findings, one line each (unknown keys, SCALE other than 2**0).
  std::vector<std::string> warnings;
  /// 3D image: size (XDIM, YDIM, ZDIM), spacing (VX, VY, VZ), origin (TX, TY, TZ), identity
  /// direction. Samples: unsigned 8 → u8, signed 8 → i16, 16 bits → u16 / i16, signed 32 → i32,
  /// unsigned 32 and 64-bit integers → i32 when every value fits, else f64; float 32 / 64 → f32 / f64.
  AnyImage image;
};

/// Parses the header at the start of `prefix`. Returns nullopt when `prefix` ends before the
/// "##}" line and `complete` is false (more bytes may follow); throws FormatError naming `name`
/// for every other problem: a first line other than "#INRIMAGE-4#{", a line longer than 256
/// characters, a missing or invalid TYPE / PIXSIZE / CPU, sizes outside 1..2³¹, voxel sizes not
/// finite and > 0, a non-zero rotation (RX, RY, RZ), duplicated keys, no "##}" line, vector
/// pixels (VDIM > 1), and, when `strict`, a header whose length is not a multiple of 256.
std::optional<InrHeader> parse_inr_header(std::span<const std::byte> prefix, const std::string& name,
                                          bool complete, bool strict = false,
                                          std::vector<std::string>* warnings = nullptr);

/// Decodes a whole uncompressed INRIMAGE file: the bytes after the header must be exactly the
/// samples the header promises. Memory is checked (opt.max_bytes) before allocating.
InrFile parse_inr(std::span<const std::byte> file, const std::string& name,
                  const ImageReadOptions& opt = {}, bool strict = false);

/// parse_inr of a gzip-compressed file (.inr.gz) held in memory: inflated up to header + data + 1
/// bytes, which must come out as exactly header + data (the header within its first 1 MiB).
InrFile parse_inr_gz(std::span<const std::byte> compressed, const std::string& name,
                     const ImageReadOptions& opt = {}, bool strict = false);

/// Reads a .inr or .inr.gz file: gzip-compressed or not as its first bytes say (CGAL's writer
/// compresses every file when built with zlib, none without).
InrFile read_inr_file(const std::filesystem::path& file, const ImageReadOptions& opt,
                      bool strict = false);

} // namespace anatomesh::detail
