// Stand-ins, for the libFuzzer build only, of the few helpers the parsers share with code that
// includes ITK (src/io/image_io.cpp) or VTK (src/io/mesh_io.cpp): the fuzz targets link the
// parsers without either library. Same behaviour as the originals, except that the memory limit
// is k_max_bytes when the options give none (libFuzzer's malloc limit would otherwise report the
// allocation of a legitimately large image as a finding). The GCC replay drivers link the real
// anatomesh_io and do not use this file.
#include "detail/image_io_detail.hpp"
#include "detail/mesh_io_detail.hpp"
#include "fuzz_common.hpp"

#include "anatomesh/core/error.hpp"

#include <algorithm>
#include <cctype>
#include <string>

namespace anatomesh::detail {

const char* component_name(RawComponent c) {
  switch (c) {
  case RawComponent::u8: return "u8";
  case RawComponent::i8: return "i8";
  case RawComponent::u16: return "u16";
  case RawComponent::i16: return "i16";
  case RawComponent::u32: return "u32";
  case RawComponent::i32: return "i32";
  case RawComponent::u64: return "u64";
  case RawComponent::i64: return "i64";
  case RawComponent::f32: return "f32";
  case RawComponent::f64: return "f64";
  case RawComponent::f80: return "long double";
  case RawComponent::unknown: break;
  }
  return "unknown";
}

std::string size_string(const ImageGeometry& g) {
  std::string s;
  for (int a = 0; a < g.dimension; ++a) {
    if (a) s += "×";
    s += std::to_string(g.size[static_cast<std::size_t>(a)]);
  }
  return s;
}

void check_memory(std::uint64_t bytes, const ImageReadOptions& opt, const std::filesystem::path& file,
                  const std::string& what) {
  const std::uint64_t limit = opt.max_bytes ? opt.max_bytes : fuzz::k_max_bytes;
  if (bytes > limit)
    throw InputError(quoted(file) + ": the " + what + " needs " + std::to_string(bytes) +
                     " bytes, more than the limit");
}

std::string quoted(const std::filesystem::path& p) {
  std::string out;
  const std::string s = p.string();
  out.append(1, '\'').append(s).append(1, '\'');
  return out;
}

std::string space_tag(CoordinateSystem c) {
  return c == CoordinateSystem::RAS ? "SPACE=RAS" : "SPACE=LPS";
}

std::optional<CoordinateSystem> find_space_tag(std::string_view text) {
  std::string s(text);
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::toupper(ch)); });
  for (std::size_t pos = s.find("SPACE"); pos != std::string::npos; pos = s.find("SPACE", pos + 1)) {
    std::size_t i = pos + 5;
    while (i < s.size() && s[i] == ' ') ++i;
    if (i >= s.size() || (s[i] != '=' && s[i] != ':')) continue;
    ++i;
    while (i < s.size() && s[i] == ' ') ++i;
    if (s.compare(i, 3, "RAS") == 0) return CoordinateSystem::RAS;
    if (s.compare(i, 3, "LPS") == 0) return CoordinateSystem::LPS;
  }
  return std::nullopt;
}

} // namespace anatomesh::detail
