// INRIMAGE-4 (.inr; an input starting with the gzip magic is inflated first, capped), in the
// lenient and the strict header mode.
#include "fuzz_common.hpp"

#include "detail/gzip_reader.hpp"
#include "detail/inr.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace anatomesh;
  auto in = fuzz::as_bytes(data, size);
  std::vector<std::byte> inflated;
  if (detail::has_gzip_magic(in)) {
    try {
      inflated = fuzz::gunzip_capped(in, 1 << 22);
    } catch (const Error&) {
      return 0;
    }
    in = inflated;
  }
  for (const bool strict : {false, true}) {
    fuzz::guarded([&] {
      const detail::InrFile f = detail::parse_inr(in, "fuzz.inr", {.max_bytes = fuzz::k_max_bytes}, strict);
      fuzz::check_image(f.image);
    });
  }
  return 0;
}
