#pragma once
/// \file
/// `TriMesh`: the interchange mesh type (I/O, surface extraction, registration, rendering).
/// Points in world millimetres (LPS), triangles as vertex indices with counter-clockwise order
/// seen from outside (outward normals), and named, typed per-vertex and per-face attributes
/// (normals, labels, scalars) with a fixed number of components.

#include "anatomesh/core/types.hpp"

#include <cstdint>
#include <map>
#include <string>
#include <variant>
#include <vector>

namespace anatomesh {

/// One named attribute: `components` values per element, stored element-major.
struct MeshAttribute {
  int components = 1;
  std::variant<std::vector<float>, std::vector<double>, std::vector<std::int32_t>> values;

  std::size_t element_count() const;
};

/// Named attributes of one element kind (vertices or faces).
class AttributeSet {
public:
  /// Adds or replaces attribute `name` with `components` zero values per element for `n` elements.
  template <class T> std::vector<T>& add(const std::string& name, int components, std::size_t n) {
    auto& a = items_[name];
    a.components = components;
    a.values = std::vector<T>(n * static_cast<std::size_t>(components), T{});
    return std::get<std::vector<T>>(a.values);
  }
  bool has(const std::string& name) const { return items_.count(name) != 0; }
  /// The attribute, or nullptr.
  const MeshAttribute* find(const std::string& name) const;
  MeshAttribute* find(const std::string& name);
  /// The values of `name` as T; throws InputError when missing or of another type.
  template <class T> const std::vector<T>& get(const std::string& name) const {
    return std::get<std::vector<T>>(at(name).values);
  }
  template <class T> std::vector<T>& get(const std::string& name) {
    return std::get<std::vector<T>>(at(name).values);
  }
  void erase(const std::string& name) { items_.erase(name); }
  void clear() { items_.clear(); }
  const std::map<std::string, MeshAttribute>& items() const { return items_; }
  std::map<std::string, MeshAttribute>& items() { return items_; }

private:
  const MeshAttribute& at(const std::string& name) const;
  MeshAttribute& at(const std::string& name);
  std::map<std::string, MeshAttribute> items_;
};

struct TriMesh {
  std::vector<Vec3d> points;
  std::vector<Tri> triangles;
  AttributeSet vertex_attributes; ///< e.g. "normals" (3 × f32), "scalars"
  AttributeSet face_attributes;   ///< e.g. "labels" (2 × i32 for interfaces), "quality"

  std::size_t vertex_count() const { return points.size(); }
  std::size_t triangle_count() const { return triangles.size(); }
  bool empty() const { return triangles.empty(); }

  /// Throws TopologyError naming `what` when an index is out of range or a triangle repeats a
  /// vertex, or an attribute's size does not match; InputError for non-finite points.
  void validate(const std::string& what = "mesh") const;
};

} // namespace anatomesh
