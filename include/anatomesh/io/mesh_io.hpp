#pragma once
/// \file
/// Mesh reading and writing through VTK: .vtp, .vtk (legacy polydata), .stl (binary and ASCII),
/// .ply, .obj; .off written by us. Points are world LPS millimetres in memory. Files are written in
/// LPS unless `coordinates = RAS` (3D Slicer's model convention: x and y negated, triangle order
/// kept since the map is a rotation). The coordinate system is written into the file where the
/// format has room (VTK legacy header, .vtp field data, .obj/.off/.ply comment, STL header) and read
/// back from there (a file that says RAS is converted to LPS on reading).

#include "anatomesh/mesh/trimesh.hpp"

#include <filesystem>
#include <string>

namespace anatomesh {

enum class CoordinateSystem { LPS, RAS };
std::string_view coordinate_system_name(CoordinateSystem c);

struct MeshReadOptions {
  /// Coordinate system assumed when the file does not say (LPS).
  CoordinateSystem assume = CoordinateSystem::LPS;
};

struct MeshReadResult {
  TriMesh mesh;
  CoordinateSystem file_coordinates = CoordinateSystem::LPS; ///< as found in (or assumed for) the file
  bool coordinates_declared = false; ///< the file said which system it uses
};

/// Reads a mesh; polygons with more than 3 vertices are triangulated, lines and vertices dropped.
/// Throws IoError (missing), FormatError (unknown extension, corrupt, truncated), TopologyError
/// (indices out of range). An empty mesh is returned as such (callers decide).
MeshReadResult read_mesh_ex(const std::filesystem::path& path, const MeshReadOptions& = {});
TriMesh read_mesh(const std::filesystem::path& path, const MeshReadOptions& = {});

struct MeshWriteOptions {
  bool force = false;
  CoordinateSystem coordinates = CoordinateSystem::LPS;
  bool binary = true; ///< STL/PLY/VTK: binary (default) or ASCII
};

/// Writes atomically. Throws TopologyError for invalid meshes, IoError on failure/existing output.
void write_mesh(const TriMesh& mesh, const std::filesystem::path& path,
                const MeshWriteOptions& = {});

bool is_mesh_path(const std::filesystem::path& path);

} // namespace anatomesh
