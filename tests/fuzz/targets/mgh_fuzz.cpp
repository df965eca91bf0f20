// FreeSurfer MGH (and MGZ: an input starting with the gzip magic is inflated first, capped).
#include "fuzz_common.hpp"

#include "detail/gzip_reader.hpp"
#include "detail/mgh.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace anatomesh;
  return fuzz::guarded([&] {
    auto in = fuzz::as_bytes(data, size);
    std::vector<std::byte> inflated;
    if (detail::has_gzip_magic(in)) {
      inflated = fuzz::gunzip_capped(in, 1 << 22);
      in = inflated;
    }
    const detail::MghFile f = detail::parse_mgh(in, "fuzz.mgh", {.max_bytes = fuzz::k_max_bytes});
    fuzz::check_image(f.image);
  });
}
