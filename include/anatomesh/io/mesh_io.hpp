#pragma once
/// \file
/// Mesh reading and writing through VTK: .vtp, .vtk (legacy polydata), .stl (binary and ASCII),
/// .ply, .obj; .off written by us. Points are world LPS millimetres in memory. Files are written in
/// LPS unless `coordinates = RAS` (3D Slicer's model convention: x and y negated, triangle order
/// kept since the map is a rotation). The coordinate system is written into the file where the
/// format has room (VTK legacy header, .vtp field data, .obj/.off/.ply comment, STL header) and read
/// back from there (a file that says RAS is converted to LPS on reading).
///
/// The tag is 3D Slicer's: "SPACE=LPS" / "SPACE=RAS" in the legacy VTK header line, the STL
/// 80-byte header (binary) or `solid` line (ASCII), a PLY `comment`, an OBJ/OFF `#` comment, and
/// a field-data string array named "SPACE" holding "LPS" or "RAS" in .vtp — so Slicer reads our
/// files in the right system and we read Slicer's.
///
/// What each format carries:
/// | format | points            | vertex attributes              | face attributes | via |
/// |--------|-------------------|--------------------------------|-----------------|-----|
/// | .vtp   | float64           | all (f32, f64, i32; any comps) | all             | vtkXMLPolyDataReader/Writer |
/// | .vtk   | float64           | all                            | all             | vtkPolyDataReader/Writer (file version 4.2) |
/// | .stl   | float32, merged   | none                           | none            | vtkSTLReader/Writer |
/// | .ply   | float64 written, float32 read | "normals"          | none            | our writer, vtkPLYReader |
/// | .obj   | float64 written, float32 read | "normals" (vn)     | none            | our writer, vtkOBJReader |
/// | .off   | float64           | none                           | none            | ours |
/// A 3 × f32 attribute named "normals" is written as the VTK normals of the data set; on reading,
/// the data set's normals (whatever their name) become "normals". Integer arrays become i32.
///
/// Bad input never reaches VTK unchecked (its readers accept truncated files and the legacy
/// reader crashes on them): binary STL sizes, PLY headers and body sizes, the structure of legacy
/// VTK files, and OBJ statements and indices are verified first; VTK errors become FormatError;
/// VTK's messages are never printed (a silent vtkOutputWindow is installed, vtkLogger's stderr
/// output is switched off).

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

/// Reads a mesh; polygons with more than 3 vertices are fan-triangulated, triangle strips
/// unrolled, lines and vertices dropped, and triangles that repeat a vertex dropped (STL files
/// hold such slivers once their points are merged).
/// Throws IoError (missing), FormatError (unknown extension, corrupt, truncated), TopologyError
/// (indices out of range). An empty mesh is returned as such (callers decide).
MeshReadResult read_mesh_ex(const std::filesystem::path& path, const MeshReadOptions& = {});
TriMesh read_mesh(const std::filesystem::path& path, const MeshReadOptions& = {});

struct MeshWriteOptions {
  bool force = false;
  CoordinateSystem coordinates = CoordinateSystem::LPS;
  bool binary = true; ///< STL/PLY/VTK: binary (default) or ASCII
};

/// Writes atomically (temporary file beside `path`, then rename: a failure leaves nothing).
/// Throws FormatError (unknown extension), TopologyError / InputError for invalid meshes (bad
/// indices, non-finite points, no triangles, coordinates beyond float32 for STL), IoError on
/// failure or an existing output without `force`.
void write_mesh(const TriMesh& mesh, const std::filesystem::path& path,
                const MeshWriteOptions& = {});

bool is_mesh_path(const std::filesystem::path& path);

/// Throws write_mesh's FormatError when the extension of `path` is not a mesh format: for
/// commands that check every output before the work.
void check_mesh_output_format(const std::filesystem::path& path);

} // namespace anatomesh
