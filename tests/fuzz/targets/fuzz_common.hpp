#pragma once
// Shared pieces of the libFuzzer targets (tests/fuzz/targets/<parser>_fuzz.cpp). Each target feeds
// the bytes to one memory-only parser of src/io. The parser's documented refusals (anatomesh::Error
// and its subclasses: FormatError, InputError, TopologyError, IoError) are expected outcomes;
// any other exception escapes to libFuzzer (reported as a crash), and an accepted result that
// breaks the reader's contract (triangle indices out of range, an image whose buffer does not
// match its geometry) aborts.

#include "anatomesh/core/error.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <span>
#include <string_view>
#include <variant>
#include <vector>

namespace anatomesh::fuzz {

/// Memory the parsers may allocate for one input (their `max_bytes` or memory callback).
inline constexpr std::uint64_t k_max_bytes = std::uint64_t{64} << 20;

inline std::string_view as_text(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

inline std::span<const std::byte> as_bytes(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const std::byte*>(data), size};
}

[[noreturn]] inline void broken(const char* what) {
  std::fprintf(stderr, "fuzz target: accepted input breaks the reader contract: %s\n", what);
  std::abort();
}

/// Runs `f`, taking anatomesh::Error as a refusal.
template <class F> int guarded(F&& f) {
  try {
    f();
  } catch (const anatomesh::Error&) {
  }
  return 0;
}

inline void check_mesh(const TriMesh& mesh) {
  const auto n = static_cast<std::int64_t>(mesh.points.size());
  for (const auto& t : mesh.triangles)
    for (const auto v : t)
      if (v < 0 || v >= n) broken("triangle index out of range");
}

inline void check_image(const AnyImage& image) {
  std::visit(
      [](const auto& im) {
        std::string why;
        if (!im.geometry().valid(&why)) broken("invalid geometry");
        if (im.count() != im.geometry().voxel_count()) broken("buffer size differs from the geometry");
      },
      image);
}

/// Inflates a gzip stream (at most `cap` bytes); throws FormatError when it is corrupt.
std::vector<std::byte> gunzip_capped(std::span<const std::byte> in, std::size_t cap);

} // namespace anatomesh::fuzz
