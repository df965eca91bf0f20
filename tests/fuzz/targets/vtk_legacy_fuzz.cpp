// Structure check of legacy VTK polydata files (.vtk) from memory.
#include "fuzz_common.hpp"

#include "detail/mesh_io_detail.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace anatomesh;
  return fuzz::guarded([&] { detail::check_vtk_legacy(fuzz::as_text(data, size), "fuzz.vtk"); });
}
