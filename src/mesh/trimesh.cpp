#include "anatomesh/mesh/trimesh.hpp"

#include "anatomesh/core/error.hpp"

namespace anatomesh {

std::size_t MeshAttribute::element_count() const {
  const std::size_t n = std::visit([](const auto& v) { return v.size(); }, values);
  return components > 0 ? n / static_cast<std::size_t>(components) : 0;
}

const MeshAttribute* AttributeSet::find(const std::string& name) const {
  auto it = items_.find(name);
  return it == items_.end() ? nullptr : &it->second;
}
MeshAttribute* AttributeSet::find(const std::string& name) {
  auto it = items_.find(name);
  return it == items_.end() ? nullptr : &it->second;
}
const MeshAttribute& AttributeSet::at(const std::string& name) const {
  auto* a = find(name);
  if (!a) throw InputError("mesh has no attribute '" + name + "'");
  return *a;
}
MeshAttribute& AttributeSet::at(const std::string& name) {
  auto* a = find(name);
  if (!a) throw InputError("mesh has no attribute '" + name + "'");
  return *a;
}

void TriMesh::validate(const std::string& what) const {
  const auto nv = static_cast<std::int64_t>(points.size());
  for (std::size_t i = 0; i < points.size(); ++i)
    if (!points[i].allFinite())
      throw InputError(what + ": point " + std::to_string(i) + " is not finite");
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    const auto& f = triangles[t];
    for (int c = 0; c < 3; ++c)
      if (f[static_cast<std::size_t>(c)] < 0 || f[static_cast<std::size_t>(c)] >= nv)
        throw TopologyError(what + ": triangle " + std::to_string(t) + " has vertex index " +
                            std::to_string(f[static_cast<std::size_t>(c)]) +
                            " outside [0, " + std::to_string(nv - 1) + "]");
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2])
      throw TopologyError(what + ": triangle " + std::to_string(t) + " repeats a vertex");
  }
  for (const auto& [name, a] : vertex_attributes.items())
    if (a.element_count() != points.size())
      throw TopologyError(what + ": vertex attribute '" + name + "' has " +
                          std::to_string(a.element_count()) + " values for " +
                          std::to_string(points.size()) + " vertices");
  for (const auto& [name, a] : face_attributes.items())
    if (a.element_count() != triangles.size())
      throw TopologyError(what + ": face attribute '" + name + "' has " +
                          std::to_string(a.element_count()) + " values for " +
                          std::to_string(triangles.size()) + " triangles");
}

} // namespace anatomesh
