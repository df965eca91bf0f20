#include "fuzz_common.hpp"

#include "detail/gzip_reader.hpp"

namespace anatomesh::fuzz {

std::vector<std::byte> gunzip_capped(std::span<const std::byte> in, std::size_t cap) {
  detail::GzipReader gz(in, "fuzz input");
  std::vector<std::byte> out;
  gz.read(out, cap);
  return out;
}

} // namespace anatomesh::fuzz
