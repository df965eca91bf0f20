// The memory check of the parsers, for the libFuzzer build only (the real one lives in
// src/io/image_io.cpp, which includes ITK): the limit is k_max_bytes when the options give none,
// since libFuzzer's malloc limit would otherwise report the allocation of a legitimately large
// image as a finding. The GCC replay drivers link the real anatomesh_io and do not use this file.
#include "detail/image_io_detail.hpp"
#include "detail/mesh_io_detail.hpp"
#include "fuzz_common.hpp"

#include "anatomesh/core/error.hpp"

#include <string>

namespace anatomesh::detail {

void check_memory(std::uint64_t bytes, const ImageReadOptions& opt, const std::filesystem::path& file,
                  const std::string& what) {
  const std::uint64_t limit = opt.max_bytes ? opt.max_bytes : fuzz::k_max_bytes;
  if (bytes > limit)
    throw InputError(quoted(file) + ": the " + what + " needs " + std::to_string(bytes) +
                     " bytes, more than the limit");
}

} // namespace anatomesh::detail
