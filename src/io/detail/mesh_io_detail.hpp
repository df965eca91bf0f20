#pragma once
/// \file
/// Private helpers of mesh I/O shared by the VTK-backed formats (mesh_io.cpp) and the formats we
/// parse ourselves (mesh_io_text.cpp: OFF, OBJ; mesh_io_ply.cpp; mesh_io_freesurfer.cpp;
/// mesh_io_gifti.cpp; mesh_io_vtk_legacy.cpp: the checks run before VTK). Not part of the public
/// API. Every parser here works on bytes in memory and a name for its messages, so that a fuzz
/// target can call it without a file system.

#include "anatomesh/io/mesh_io.hpp"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace anatomesh::detail {

/// "SPACE=LPS" / "SPACE=RAS": 3D Slicer's tag for the coordinate system of a model file.
std::string space_tag(CoordinateSystem c);
/// Finds a "SPACE=RAS" / "SPACE=LPS" tag (case-insensitive, spaces around '=' allowed) in text.
std::optional<CoordinateSystem> find_space_tag(std::string_view text);

/// Negates x and y of the points and of 3-component "normals" attributes (LPS ↔ RAS).
void flip_lps_ras(TriMesh& mesh);

/// "'path'" for messages.
std::string quoted(const std::filesystem::path& p);
/// The same for a name (a better match than std::quoted, which ADL also finds for strings).
inline std::string quoted(const std::string& name) {
  return quoted(std::filesystem::path(name));
}

/// A mesh as found in a file, in the file's coordinates.
struct RawMesh {
  TriMesh mesh;
  std::optional<CoordinateSystem> declared;
  std::string source_space; ///< see MeshReadResult::source_space
};

/// Largest vertex or triangle count a reader accepts (indices are int32).
inline constexpr std::int64_t kMaxMeshElements = 2147483647;

/// Appends the fan triangulation of polygon `poly` (ids already checked), dropping triangles
/// that repeat a vertex. Returns the number of triangles added.
std::size_t add_polygon(TriMesh& mesh, const std::vector<std::int32_t>& poly);

/// Object File Format (Princeton shape benchmark): `OFF`, counts, vertices, faces (polygons
/// fan-triangulated), '#' comments. Throws FormatError (bad header, truncated, not numbers),
/// TopologyError (index out of range), InputError (non-finite coordinate).
RawMesh parse_off(std::string_view bytes, const std::string& name);

/// Wavefront .obj: `v` (3 to 7 numbers: x y z [w] or x y z r g b), `vn`, `vt`, `f` (v, v/t, v//n,
/// v/t/n; negative = relative), `l`, `p`, and the grouping/material statements (ignored). Texture
/// and normal indices are checked against the `vt` / `vn` lines; per-vertex normals are kept when
/// every face corner names a normal and each vertex always the same one. Throws FormatError,
/// TopologyError (vertex index out of range), InputError (non-finite coordinate).
RawMesh parse_obj(std::string_view bytes, const std::string& name);

/// PLY (ascii, binary_little_endian, binary_big_endian): vertex x y z (any numeric type), nx ny
/// nz (kept as "normals"), face list `vertex_indices` / `vertex_index` (integer types); other
/// properties and elements are read over and dropped. Element counts are checked against the
/// bytes present before anything is allocated; the body must end exactly where the last element
/// does. Throws FormatError, TopologyError (index out of range).
RawMesh parse_ply(std::string_view bytes, const std::string& name);

/// FreeSurfer triangle surface (magic FF FF FE, big-endian), with its optional volume-info
/// footer: points in scanner RAS (tkr-RAS mapped through the footer's volume geometry) when the
/// footer is valid, in tkr-RAS otherwise; `source_space` says which. Quad files (FF FF FF,
/// FF FF FD) are refused. Throws FormatError, TopologyError.
RawMesh parse_freesurfer_surface(std::string_view bytes, const std::string& name);
/// True when the bytes start with one of the FreeSurfer surface magics.
bool has_freesurfer_magic(std::string_view head);

/// Reads `bytes` bytes at `offset` of a data file named in a GIFTI header (ExternalFileBinary);
/// throws when the file is not allowed or too short.
using ExternalReader =
    std::function<std::string(const std::string& file, std::uint64_t offset, std::uint64_t bytes)>;
/// GIFTI surface (.surf.gii): the first NIFTI_INTENT_POINTSET array (points, RAS, mapped through
/// its first CoordinateSystemTransformMatrix) and the first NIFTI_INTENT_TRIANGLE array.
/// `external` may be empty (memory input: external data refused). Throws FormatError,
/// TopologyError.
RawMesh parse_gifti(std::string_view bytes, const std::string& name,
                    const ExternalReader& external);

/// Inflates zlib or gzip data to exactly `expected` bytes (at most `expected` + 1 are produced).
/// Throws FormatError naming `what`.
std::string inflate_exact(std::string_view data, std::uint64_t expected, const std::string& what);

/// Verifies the structure, section sizes and cell arrays (counts, sizes, offsets) of a legacy
/// VTK polydata file (vtkPolyDataReader crashes on truncated binary files and silently reads a
/// different mesh from inconsistent cell arrays) and returns its title line. Throws FormatError
/// naming the line (ASCII) or byte offset (binary).
std::string check_vtk_legacy(std::string_view bytes, const std::string& name);

/// Checks the element counts of every <Piece> of a .vtp header against the file size (and the
/// compression the file declares) before vtkXMLPolyDataReader allocates them. `head` is the file
/// up to its <AppendedData> element (or all of it). Throws FormatError.
void check_vtp_counts(std::string_view head, std::uint64_t file_size, const std::string& name);

/// Writers of the text formats: `mesh` already in file coordinates, `c` written as a comment.
/// Throw IoError when the stream fails.
void write_obj(const TriMesh& mesh, const std::filesystem::path& path, CoordinateSystem c);
void write_off(const TriMesh& mesh, const std::filesystem::path& path, CoordinateSystem c);
/// PLY with double x y z, float nx ny nz when the mesh has 3 × f32 "normals", and triangles
/// (vtkPLYWriter writes float32 points and no normals).
void write_ply(const TriMesh& mesh, const std::filesystem::path& path, CoordinateSystem c,
               bool binary);

} // namespace anatomesh::detail
