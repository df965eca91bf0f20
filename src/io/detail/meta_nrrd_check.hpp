#pragma once
// Our own validation of MetaImage (.mha/.mhd) and NRRD (.nrrd/.nhdr) headers, run before ITK sees
// the file (ITK 5.2's MetaIO and NrrdIO accept short data, follow absolute data paths, loop on a
// negative NDims and read unknown element types as garbage; docs/formats.md lists the rules).
//
// Two layers:
//  - parse_metaimage_header / parse_nrrd_header are memory-only: they take the header bytes (the
//    start of the file, or all of it), the file's size and callbacks for the sizes of the data
//    files the header names, so that a fuzzer can drive them without a file system. They check
//    every field and every byte count that needs no decoding, and return what is left to check
//    (compressed streams, text encodings, line skips);
//  - check_metaimage_file / check_nrrd_file read the file, resolve data files relative to the
//    header's folder (refusing paths outside it unless `allow_external_data`), call the parser,
//    the memory limit, and then inflate every compressed piece with a cap to prove it yields
//    exactly the bytes the header promises.
// No ITK here (itk_backend.hpp explains why): this code compiles with anatomesh's headers.

#include "anatomesh/io/image_io.hpp"
#include "itk_backend.hpp"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace anatomesh::detail {

/// How a piece of pixel data is stored.
enum class DataCoding { raw, zlib, gzip, ascii, hex };

/// One stretch of pixel data: in the header's own file (`name` empty) or in a named data file.
struct DataPiece {
  std::string name;            ///< as the header writes it; "" = the header's own file
  std::uint64_t offset = 0;    ///< first byte of the data (after the header and any byte skip)
  std::uint64_t line_skip = 0; ///< NRRD: lines to skip after `offset` (checked by the file layer)
  std::uint64_t skip = 0;      ///< bytes to skip then (raw: in the file; gzip: of the decoded stream)
  bool at_end = false;         ///< the data are the file's last bytes (byte skip / HeaderSize -1)
  std::uint64_t stored = 0;    ///< zlib (MetaImage): the compressed bytes, CompressedDataSize
  std::uint64_t bytes = 0;     ///< decoded bytes this piece must yield
};

/// What a checked header promises.
struct CheckedHeader {
  int dimension = 0;                ///< axes in the file (MetaImage NDims, NRRD dimension)
  std::vector<std::uint64_t> sizes; ///< per axis
  RawComponent component = RawComponent::unknown;
  int component_size = 0;           ///< bytes of one sample on disk
  int channels = 1;                 ///< MetaImage ElementNumberOfChannels
  std::uint64_t data_bytes = 0;     ///< decoded pixel bytes in all
  DataCoding coding = DataCoding::raw;
  std::vector<DataPiece> pieces;    ///< in file order
  std::string what;                 ///< "4×5×6 u8 image", for the memory message
};

/// The environment of a header: what the parsers ask about the outside world.
struct HeaderEnv {
  /// Size in bytes of the data file the header names (exactly as written), or nullopt when it
  /// does not exist. Called only for names that passed the path rules.
  std::function<std::optional<std::uint64_t>(const std::string& name)> size_of;
  /// Called once the header is parsed, before any byte count is compared: throws when the pixel
  /// data (`bytes`, described by `what`) exceed the memory limit. May be empty.
  std::function<void(std::uint64_t bytes, const std::string& what)> memory;
  /// Accept absolute data-file paths and paths with a `..` component.
  bool allow_external_data = false;
};

/// Checks a MetaImage header. `bytes`: the file's first bytes (at least the whole header; all of
/// a detached .mhd), `file_size`: the file's size, `shown`: the quoted file name for messages.
/// Throws FormatError (or IoError for a missing data file, or what `env.memory` throws).
CheckedHeader parse_metaimage_header(std::string_view bytes, std::uint64_t file_size,
                                     const std::string& shown, const HeaderEnv& env);

/// Checks a NRRD header (attached .nrrd or detached .nhdr); the same contract.
CheckedHeader parse_nrrd_header(std::string_view bytes, std::uint64_t file_size,
                                const std::string& shown, const HeaderEnv& env);

/// The file layers: read `file`, check it as above (data files relative to its folder, the
/// memory limit of `opt`), then decode-check every compressed or text piece. Throw FormatError /
/// IoError / InputError naming the file; return normally when ITK may read it.
void check_metaimage_file(const std::filesystem::path& file, const ImageReadOptions& opt);
void check_nrrd_file(const std::filesystem::path& file, const ImageReadOptions& opt);

/// Inflates a zlib or gzip stream (`gzip`: gzip only; otherwise zlib or gzip) read from `in_bytes`
/// bytes of `file` at `offset`, with a cap of `expect` + 1 output bytes. Returns the output byte
/// count, or nullopt when the stream is corrupt, ends before its end marker or leaves input.
std::optional<std::uint64_t> inflate_count(const std::filesystem::path& file, std::uint64_t offset,
                                           std::optional<std::uint64_t> in_bytes,
                                           std::uint64_t expect, bool gzip, bool allow_trailing);

} // namespace anatomesh::detail
