// Structure checks of the data blocks of VTK XML PolyData (.vtp) files.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string_view>

namespace anatomesh::detail {

/// Checks every <DataArray> of a .vtp file before vtkXMLPolyDataReader reads it: binary block
/// headers (UInt32/UInt64 words, number of blocks, block and compressed sizes) against the bytes
/// present, appended offsets against the <AppendedData> block, array sizes against the piece's
/// NumberOfPoints / cell counts × components, and cell offsets against the connectivity size.
/// `head` is the file up to its <AppendedData> element. Throws FormatError naming the file.
void check_vtp_blocks(std::string_view head, const std::filesystem::path& path,
                      std::uint64_t file_size);

} // namespace anatomesh::detail
