#pragma once
// Our own validation of a PNG file before ITK's PNGImageIO (libpng) reads it: libpng reports a
// malformed file through longjmp and ITK 5.2 then aborts, so every structural rule is checked
// here first (docs/formats.md, "PNG"):
//   - the 8-byte signature; every chunk's length (< 2^31, inside the file) and CRC-32;
//   - IHDR first, 13 bytes: width and height 1..1,000,000 (libpng's default limit), a legal
//     bit depth for the colour type, compression 0, filter 0, interlace 0 or 1;
//   - PLTE present for colour type 3 (and not for 0 or 4), 1..256 entries, before IDAT;
//   - at least one IDAT, consecutive; IEND last and empty;
//   - the concatenated IDAT stream inflates (zlib) to exactly height·(1 + row bytes) bytes, or
//     the Adam7 total for interlaced images, with every filter byte 0..4.
// Memory-only (bytes in, PngInfo out) so that a fuzzer can call it.

#include "anatomesh/io/image_io.hpp"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <span>
#include <string>

namespace anatomesh::detail {

struct PngInfo {
  std::uint32_t width = 0, height = 0;
  int bit_depth = 0, colour_type = 0;
  bool interlaced = false;
  int channels = 0;                ///< samples per pixel (grey 1, grey+alpha 2, RGB 3, RGBA 4, palette 1)
  std::uint64_t decoded_bytes = 0; ///< what the IDAT stream must inflate to
  std::uint64_t pixel_bytes = 0;   ///< ITK's buffer for the decoded image (samples of 8 or 16 bits)
};

/// Checks the chunk structure and IHDR (no inflating). Throws FormatError naming `shown`.
PngInfo parse_png_structure(std::span<const std::uint8_t> bytes, const std::string& shown);

/// Inflates the IDAT stream of a file parse_png_structure accepted and checks its length and
/// filter bytes. Throws FormatError naming `shown`.
void check_png_data(std::span<const std::uint8_t> bytes, const PngInfo& info, const std::string& shown);

/// Both, with `memory(pixel_bytes, what)` called between them (it throws when the decoded image
/// would exceed the memory limit, so that nothing is inflated or allocated for it).
PngInfo check_png(std::span<const std::uint8_t> bytes, const std::string& shown,
                  const std::function<void(std::uint64_t, const std::string&)>& memory);

/// The file layer: reads `file` whole and runs check_png with the memory limit of `opt`.
void check_png_file(const std::filesystem::path& file, const ImageReadOptions& opt);

} // namespace anatomesh::detail
