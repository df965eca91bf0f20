#pragma once
/// \file
/// Private helpers of mesh I/O shared by the VTK-backed formats (mesh_io.cpp) and the text
/// formats written by us (mesh_io_text.cpp). Not part of the public API.

#include "anatomesh/io/mesh_io.hpp"

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

namespace anatomesh::detail {

/// "SPACE=LPS" / "SPACE=RAS": 3D Slicer's tag for the coordinate system of a model file.
std::string space_tag(CoordinateSystem c);
/// Finds a "SPACE=RAS" / "SPACE=LPS" tag (case-insensitive, spaces around '=' allowed) in text.
std::optional<CoordinateSystem> find_space_tag(std::string_view text);

/// Negates x and y of the points and of 3-component "normals" attributes (LPS ↔ RAS).
void flip_lps_ras(TriMesh& mesh);

/// "'path'" for messages.
std::string quoted(const std::filesystem::path& p);

/// A mesh as found in a file, in the file's coordinates.
struct RawMesh {
  TriMesh mesh;
  std::optional<CoordinateSystem> declared;
};

/// Object File Format (Princeton shape benchmark): `OFF`, counts, vertices, faces (polygons
/// fan-triangulated), '#' comments. Throws FormatError (bad header, truncated, not numbers),
/// TopologyError (index out of range).
RawMesh read_off(const std::filesystem::path& path);

/// Scans a Wavefront .obj for the things vtkOBJReader does not check: face indices out of range
/// (TopologyError), binary garbage or no statement at all (FormatError), and the SPACE comment.
struct ObjScan {
  std::int64_t vertices = 0;
  std::int64_t faces = 0;
  std::optional<CoordinateSystem> declared;
};
ObjScan scan_obj(const std::filesystem::path& path);

/// Verifies the structure and section sizes of a legacy VTK polydata file (vtkPolyDataReader
/// crashes on truncated binary files) and returns its title line. Throws FormatError.
std::string check_vtk_legacy(const std::filesystem::path& path);

/// Writers of the text formats: `mesh` already in file coordinates, `c` written as a comment.
/// Throw IoError when the stream fails.
void write_obj(const TriMesh& mesh, const std::filesystem::path& path, CoordinateSystem c);
void write_off(const TriMesh& mesh, const std::filesystem::path& path, CoordinateSystem c);
/// PLY with double x y z, float nx ny nz when the mesh has 3 × f32 "normals", and triangles
/// (vtkPLYWriter writes float32 points and no normals).
void write_ply(const TriMesh& mesh, const std::filesystem::path& path, CoordinateSystem c,
               bool binary);

} // namespace anatomesh::detail
