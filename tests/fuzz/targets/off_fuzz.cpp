// OFF mesh parser from memory.
#include "fuzz_common.hpp"

#include "detail/mesh_io_detail.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace anatomesh;
#ifdef ANATOMESH_FUZZ_PLANTED_BUG
  // Test-only (target fuzz_planted_bug): a read one byte past the input behind a 4-byte prefix
  // one mutation away from the seeds, which the fuzzer must find.
  if (size >= 4 && data[0] == 'O' && data[1] == 'F' && data[2] == 'F' && data[3] == '!') {
    volatile std::uint8_t past = data[size];
    (void)past;
  }
#endif
  return fuzz::guarded([&] {
    const detail::RawMesh m = detail::parse_off(fuzz::as_text(data, size), "fuzz.off");
    fuzz::check_mesh(m.mesh);
  });
}
