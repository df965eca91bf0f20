// GIFTI surface parser from memory. External data files read as zeros of the requested length
// (up to 1 MiB), except names containing "missing".
#include "fuzz_common.hpp"

#include "detail/mesh_io_detail.hpp"

#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace anatomesh;
  const detail::ExternalReader external = [](const std::string& file, std::uint64_t, std::uint64_t bytes) {
    if (file.find("missing") != std::string::npos || bytes > (1u << 20))
      throw FormatError("'" + file + "': external data refused");
    return std::string(static_cast<std::size_t>(bytes), '\0');
  };
  return fuzz::guarded([&] {
    const detail::RawMesh m = detail::parse_gifti(fuzz::as_text(data, size), "fuzz.gii", external);
    fuzz::check_mesh(m.mesh);
  });
}
