// Naming helpers shared by the image and mesh readers and writers. Neither ITK nor VTK is
// included here, so the memory-only parsers link with this file alone (tests/fuzz).
#include "anatomesh/io/mesh_io.hpp"
#include "image_io_detail.hpp"
#include "mesh_io_detail.hpp"

#include <algorithm>
#include <cctype>
#include <string>

namespace anatomesh {

std::string_view coordinate_system_name(CoordinateSystem c) {
  return c == CoordinateSystem::RAS ? "RAS" : "LPS";
}

namespace detail {

std::string quoted(const std::filesystem::path& p) {
  // Built by append: GCC 12 reports a false -Wrestrict for "'" + std::string&& (GCC bug 105329).
  std::string out;
  const std::string s = p.string();
  out.reserve(s.size() + 2);
  out.append(1, '\'').append(s).append(1, '\'');
  return out;
}

std::string space_tag(CoordinateSystem c) {
  return "SPACE=" + std::string(coordinate_system_name(c));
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

} // namespace detail
} // namespace anatomesh
