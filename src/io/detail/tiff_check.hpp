#pragma once
// Our own validation of a TIFF file before ITK's TIFFImageIO (libtiff) reads it: a directory
// chain that points back to itself makes libtiff (and ITK's page count) loop forever, and a
// huge image is allocated before any strip is read. Checked here first (docs/formats.md, "TIFF"):
//   - the header: byte order "II" or "MM", version 42 (TIFF) or 43 (BigTIFF, 8-byte offsets);
//   - the IFD chain: every IFD and its entries inside the file, at least one entry, no IFD
//     visited twice (a loop), at most kMaxTiffPages IFDs;
//   - every entry's values inside the file; ImageWidth and ImageLength present and > 0;
//     SamplesPerPixel and BitsPerSample > 0; RowsPerStrip > 0;
//   - strip (or tile) offsets present, as many byte counts as offsets, every strip inside the file;
//   - the decoded image (all pages when they share one size) within the memory limit.

#include "anatomesh/io/image_io.hpp"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

namespace anatomesh::detail {

inline constexpr std::uint64_t kMaxTiffPages = 65536;

struct TiffInfo {
  bool big_endian = false, bigtiff = false;
  std::uint64_t pages = 0;
  std::uint64_t width = 0, height = 0;   ///< of the first page
  std::uint64_t samples = 1, bits = 8;   ///< of the first page (bits: the largest BitsPerSample)
  bool same_size = true;                 ///< every page has the first page's width and height
  std::uint64_t pixel_bytes = 0;         ///< decoded size of what ITK reads (saturating)
};

/// Walks the header and the IFD chain of `file`; throws FormatError naming `shown`.
/// `memory(pixel_bytes, what)` is called before returning (it throws when the image is too big).
TiffInfo check_tiff(const std::filesystem::path& file, const std::string& shown,
                    const std::function<void(std::uint64_t, const std::string&)>& memory);

/// The file layer: check_tiff with the memory limit of `opt` (check_memory).
void check_tiff_file(const std::filesystem::path& file, const ImageReadOptions& opt);

} // namespace anatomesh::detail
