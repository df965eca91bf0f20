// PNG structure and IDAT stream check from memory.
#include "fuzz_common.hpp"

#include "detail/png_check.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace anatomesh;
  return fuzz::guarded([&] {
    detail::check_png({data, size}, "'fuzz.png'", [](std::uint64_t bytes, const std::string& what) {
      if (bytes > fuzz::k_max_bytes) throw InputError("'fuzz.png': the " + what + " is too large");
    });
  });
}
