#pragma once
// Private helpers shared by image_io.cpp and dicom.cpp (anatomesh side of the ITK firewall).

#include "anatomesh/io/image_io.hpp"
#include "itk_backend.hpp"

#include <cstdint>
#include <filesystem>
#include <string>

namespace anatomesh::detail {

/// Our geometry from ITK's header; throws FormatError naming `file` for 1D, >4D or invalid
/// geometry.
ImageGeometry to_geometry(const RawGeometry& r, const std::filesystem::path& file);
RawGeometry to_raw(const ImageGeometry& g);

/// "128×128×62" (the meaningful axes of `g`).
std::string size_string(const ImageGeometry& g);
const char* component_name(RawComponent c);

/// Throws InputError naming `file` when `bytes` exceeds `opt.max_bytes` (or the physical memory
/// when 0). `what` describes the image ("512×512×100 i16 image").
void check_memory(std::uint64_t bytes, const ImageReadOptions& opt,
                  const std::filesystem::path& file, const std::string& what);

/// Reads one file through ITK (any registered IO) into an AnyImage, with the component mapping
/// of image_io.cpp. `header_out`, when given, receives ITK's header (DICOM tags included).
/// `expect_io` (e.g. "NiftiImageIO"; empty = any) must be the IO that reads it.
AnyImage read_with_itk(const std::filesystem::path& file, const ImageReadOptions& opt,
                       const std::string& expect_io, RawHeader* header_out = nullptr);

/// Reads a DICOM series from a folder, or a single DICOM file.
ImageReadResult read_dicom(const std::filesystem::path& path, const ImageReadOptions& opt);

/// True when the file has the "DICM" magic at byte 128.
bool has_dicom_magic(const std::filesystem::path& file);

} // namespace anatomesh::detail
