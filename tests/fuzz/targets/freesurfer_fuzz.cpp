// FreeSurfer triangle surface (lh.white, ...) parser from memory.
#include "fuzz_common.hpp"

#include "detail/mesh_io_detail.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace anatomesh;
  return fuzz::guarded([&] {
    const detail::RawMesh m = detail::parse_freesurfer_surface(fuzz::as_text(data, size), "lh.fuzz");
    fuzz::check_mesh(m.mesh);
  });
}
