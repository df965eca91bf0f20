// NIfTI-1 / NIfTI-2 (.nii, and .nii.gz when the input starts with the gzip magic): header
// validation and decoding from memory.
#include "fuzz_common.hpp"

#include "detail/nifti.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace anatomesh;
  return fuzz::guarded([&] {
    const ImageReadResult r = detail::read_nifti_memory(fuzz::as_bytes(data, size), "fuzz.nii",
                                                        {.max_bytes = fuzz::k_max_bytes});
    fuzz::check_image(r.image);
  });
}
