// MetaImage header check (.mha / .mhd) from memory, data files through a virtual file system;
// the last input byte's low bit allows external data paths.
#include "header_env.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace anatomesh;
  const bool external = size > 0 && (data[size - 1] & 1) != 0;
  return fuzz::guarded([&] {
    detail::parse_metaimage_header(fuzz::as_text(data, size), size, "'fuzz.mha'",
                                   fuzz::header_env(external));
  });
}
