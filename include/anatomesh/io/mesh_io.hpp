#pragma once
/// \file
/// Mesh reading and writing: .vtp, .vtk (legacy polydata), .stl (binary and ASCII) through VTK;
/// .ply, .obj, .off read and written by us; FreeSurfer surfaces (lh.white, lh.pial, ...) and
/// GIFTI (.surf.gii, .gii) read by us. Points are world LPS millimetres in memory. Files are
/// written in LPS unless `coordinates = RAS` (3D Slicer's model convention: x and y negated,
/// triangle order kept since the map is a rotation). The coordinate system is written into the file where the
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
/// | .ply   | float64 written, any type read | "normals"         | none            | ours |
/// | .obj   | float64           | "normals" (vn)                 | none            | ours |
/// | .off   | float64           | none                           | none            | ours |
/// | FreeSurfer | float32, read only | none                      | none            | ours |
/// | .gii   | any numeric type, read only | none                 | none            | ours |
/// A 3 × f32 attribute named "normals" is written as the VTK normals of the data set; on reading,
/// the data set's normals (whatever their name) become "normals". Integer arrays become i32.
///
/// FreeSurfer surfaces have no extension: a path is one when its name is lh.* / rh.* or ends in
/// .white, .pial, .inflated, .sphere, .orig, .smoothwm or .fsb, or when a file with an unknown
/// extension starts with FF FF FE. Their tkr-RAS points are mapped to scanner RAS with the
/// footer's volume info when it is valid (`source_space` says which), then to LPS; GIFTI points
/// are RAS after the array's CoordinateSystemTransformMatrix. See docs/formats.md.
///
/// Bad input never reaches VTK unchecked (its readers accept truncated files and the legacy
/// reader crashes on them): binary STL sizes, the structure and cell arrays of legacy VTK files
/// and the element counts of .vtp files are verified first; VTK errors become FormatError;
/// VTK's messages are never printed (a silent vtkOutputWindow is installed, vtkLogger's stderr
/// output is switched off).

#include "anatomesh/mesh/trimesh.hpp"

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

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
  /// For formats with their own convention, which space the points were taken from, e.g.
  /// "FreeSurfer scanner RAS (tkr-RAS mapped by the file's volume info, c_ras 1.5,-20.25,12)" or
  /// "FreeSurfer tkr-RAS (...)"; empty for the others.
  std::string source_space;
};

enum class MeshFormat { vtp, vtk, stl, ply, obj, off, freesurfer, gifti };

/// The format a mesh path is read as: by extension, by FreeSurfer's file names, or (an existing
/// file with an unknown extension) by FreeSurfer's magic; nullopt when none applies.
std::optional<MeshFormat> mesh_read_format(const std::filesystem::path& path);

/// Reads a mesh; polygons with more than 3 vertices are fan-triangulated, triangle strips
/// unrolled, lines and vertices dropped, and triangles that repeat a vertex dropped (STL files
/// hold such slivers once their points are merged).
/// Throws IoError (missing), FormatError (unknown extension, corrupt, truncated), TopologyError
/// (indices out of range). An empty mesh is returned as such (callers decide).
MeshReadResult read_mesh_ex(const std::filesystem::path& path, const MeshReadOptions& = {});
TriMesh read_mesh(const std::filesystem::path& path, const MeshReadOptions& = {});

/// Memory-only entry point of the parsers written here (PLY, OBJ, OFF, FreeSurfer, GIFTI; fuzz
/// targets and tests): `bytes` is the whole file, `name` names it in messages. GIFTI data in
/// external files are refused. Throws as read_mesh_ex; ParameterError for the VTK-read formats.
MeshReadResult parse_mesh(std::string_view bytes, MeshFormat format, const std::string& name,
                          const MeshReadOptions& = {});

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

/// True when `path` is read as a mesh (mesh_read_format: reads the first bytes of an existing
/// file whose extension no format claims) or written as one.
bool is_mesh_path(const std::filesystem::path& path);

/// Throws write_mesh's FormatError when the extension of `path` is not a mesh format we write
/// (FreeSurfer and GIFTI are read only): for commands that check every output before the work.
void check_mesh_output_format(const std::filesystem::path& path);

} // namespace anatomesh
