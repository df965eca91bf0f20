// Mesh I/O: dispatch by extension (and FreeSurfer names and magic), the VTK-backed formats (.vtp,
// .vtk, .stl) after our checks, the memory parsers of the others, VTK error capture,
// TriMesh ↔ vtkPolyData, coordinate-system tags (3D Slicer's "SPACE=...").
#include "anatomesh/io/mesh_io.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"
#include "detail/mesh_io_detail.hpp"
#include "detail/vtp_blocks.hpp"

#include <vtkCallbackCommand.h>
#include <vtkCellArray.h>
#include <vtkCellData.h>
#include <vtkCommand.h>
#include <vtkDataArray.h>
#include <vtkDoubleArray.h>
#include <vtkFieldData.h>
#include <vtkFloatArray.h>
#include <vtkIdTypeArray.h>
#include <vtkIntArray.h>
#include <vtkLogger.h>
#include <vtkNew.h>
#include <vtkObjectFactory.h>
#include <vtkOutputWindow.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkPolyDataReader.h>
#include <vtkPolyDataWriter.h>
#include <vtkSTLReader.h>
#include <vtkSTLWriter.h>
#include <vtkSmartPointer.h>
#include <vtkStringArray.h>
#include <vtkXMLPolyDataReader.h>
#include <vtkXMLPolyDataWriter.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>
#include <limits>
#include <mutex>
#include <new>
#include <sstream>
#include <vector>

namespace anatomesh {
namespace fs = std::filesystem;

namespace detail {

void flip_lps_ras(TriMesh& mesh) {
  for (auto& p : mesh.points) {
    p.x() = -p.x();
    p.y() = -p.y();
  }
  for (auto* set : {&mesh.vertex_attributes, &mesh.face_attributes})
    if (auto* a = set->find("normals"); a && a->components == 3)
      std::visit(
          [](auto& v) {
            for (std::size_t i = 0; i + 2 < v.size(); i += 3) {
              v[i] = -v[i];
              v[i + 1] = -v[i + 1];
            }
          },
          a->values);
}

} // namespace detail

namespace {

using detail::quoted;

// ---- VTK messages: never printed, turned into exceptions ------------------------------------

/// Output window that swallows VTK's messages (the library never prints) and remembers the last
/// error of this thread, for errors raised by VTK objects we do not observe (XML parsers).
class SilentOutputWindow : public vtkOutputWindow {
public:
  static SilentOutputWindow* New();
  vtkTypeMacro(SilentOutputWindow, vtkOutputWindow)
  void DisplayText(const char*) override {}
  void DisplayErrorText(const char* text) override { last_error() = text ? text : "error"; }
  void DisplayWarningText(const char*) override {}
  void DisplayGenericWarningText(const char*) override {}
  void DisplayDebugText(const char*) override {}
  static std::string& last_error() {
    thread_local std::string e;
    return e;
  }
};
vtkStandardNewMacro(SilentOutputWindow);

void install_silent_output() {
  static std::once_flag once;
  std::call_once(once, [] {
    vtkNew<SilentOutputWindow> w;
    vtkOutputWindow::SetInstance(w);
    vtkLogger::SetStderrVerbosity(vtkLogger::VERBOSITY_OFF);
  });
}

/// Collects ErrorEvents of one VTK algorithm (and any error shown while it runs). The observer
/// goes with this object: the algorithm, which outlives it, must not call back into it later
/// (a reader's CanReadFile checked under one VtkErrors and its Update under another).
class VtkErrors {
public:
  explicit VtkErrors(vtkObject* obj) : obj_(obj) {
    install_silent_output();
    SilentOutputWindow::last_error().clear();
    cb_->SetClientData(this);
    cb_->SetCallback([](vtkObject*, unsigned long, void* self, void* call) {
      auto* me = static_cast<VtkErrors*>(self);
      if (me->first_.empty()) me->first_ = call ? static_cast<const char*>(call) : "error";
    });
    tag_ = obj->AddObserver(vtkCommand::ErrorEvent, cb_);
  }
  ~VtkErrors() { obj_->RemoveObserver(tag_); }
  VtkErrors(const VtkErrors&) = delete;
  VtkErrors& operator=(const VtkErrors&) = delete;
  bool failed() const { return !first_.empty() || !SilentOutputWindow::last_error().empty(); }
  /// The first error, reduced to one line without VTK's "ERROR: In file, line ..." prefix.
  std::string message() const {
    std::string m = first_.empty() ? SilentOutputWindow::last_error() : first_;
    if (const auto p = m.rfind("): "); p != std::string::npos) m = m.substr(p + 3);
    std::replace(m.begin(), m.end(), '\n', ' ');
    while (!m.empty() && m.back() == ' ') m.pop_back();
    return m.substr(0, 300);
  }

private:
  vtkObject* obj_;
  unsigned long tag_ = 0;
  vtkNew<vtkCallbackCommand> cb_;
  std::string first_;
};

// ---- TriMesh ↔ vtkPolyData ------------------------------------------------------------------

template <class T> vtkSmartPointer<vtkDataArray> make_array(const std::vector<T>& v, int comps) {
  vtkSmartPointer<vtkDataArray> a;
  if constexpr (std::is_same_v<T, float>) a = vtkSmartPointer<vtkFloatArray>::New();
  else if constexpr (std::is_same_v<T, double>) a = vtkSmartPointer<vtkDoubleArray>::New();
  else a = vtkSmartPointer<vtkIntArray>::New();
  a->SetNumberOfComponents(comps);
  a->SetNumberOfTuples(static_cast<vtkIdType>(v.size() / static_cast<std::size_t>(comps)));
  std::copy(v.begin(), v.end(), static_cast<T*>(a->GetVoidPointer(0)));
  return a;
}

void add_arrays(const AttributeSet& set, vtkDataSetAttributes* out) {
  for (const auto& [name, attr] : set.items()) {
    auto a = std::visit([&](const auto& v) { return make_array(v, attr.components); }, attr.values);
    a->SetName(name.c_str());
    if (name == "normals" && attr.components == 3) out->SetNormals(a);
    else out->AddArray(a);
  }
}

vtkSmartPointer<vtkPolyData> to_vtk(const TriMesh& mesh) {
  auto pd = vtkSmartPointer<vtkPolyData>::New();
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  pts->SetNumberOfPoints(static_cast<vtkIdType>(mesh.points.size()));
  for (std::size_t i = 0; i < mesh.points.size(); ++i)
    pts->SetPoint(static_cast<vtkIdType>(i), mesh.points[i].data());
  pd->SetPoints(pts);
  vtkNew<vtkIdTypeArray> offsets, conn;
  offsets->SetNumberOfValues(static_cast<vtkIdType>(mesh.triangles.size() + 1));
  conn->SetNumberOfValues(static_cast<vtkIdType>(3 * mesh.triangles.size()));
  for (std::size_t t = 0; t <= mesh.triangles.size(); ++t)
    offsets->SetValue(static_cast<vtkIdType>(t), static_cast<vtkIdType>(3 * t));
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k)
      conn->SetValue(static_cast<vtkIdType>(3 * t + static_cast<std::size_t>(k)),
                     mesh.triangles[t][static_cast<std::size_t>(k)]);
  vtkNew<vtkCellArray> polys;
  polys->SetData(offsets, conn);
  pd->SetPolys(polys);
  add_arrays(mesh.vertex_attributes, pd->GetPointData());
  add_arrays(mesh.face_attributes, pd->GetCellData());
  return pd;
}

bool is_integer_type(int t) {
  return t == VTK_CHAR || t == VTK_SIGNED_CHAR || t == VTK_UNSIGNED_CHAR || t == VTK_SHORT ||
         t == VTK_UNSIGNED_SHORT || t == VTK_INT || t == VTK_UNSIGNED_INT || t == VTK_LONG ||
         t == VTK_UNSIGNED_LONG || t == VTK_LONG_LONG || t == VTK_UNSIGNED_LONG_LONG ||
         t == VTK_ID_TYPE;
}

/// Copies array `a` into `set` as `name`, taking tuples `rows` (all tuples when empty).
void import_array(vtkDataArray* a, const std::string& name, const std::vector<vtkIdType>& rows,
                  AttributeSet& set) {
  const int comps = a->GetNumberOfComponents();
  if (comps < 1) return;
  const std::size_t n = rows.empty() ? static_cast<std::size_t>(a->GetNumberOfTuples()) : rows.size();
  auto fill = [&](auto& out) {
    for (std::size_t i = 0; i < n; ++i) {
      const vtkIdType r = rows.empty() ? static_cast<vtkIdType>(i) : rows[i];
      for (int c = 0; c < comps; ++c)
        out[i * static_cast<std::size_t>(comps) + static_cast<std::size_t>(c)] =
            static_cast<std::decay_t<decltype(out[0])>>(a->GetComponent(r, c));
    }
  };
  const int t = a->GetDataType();
  if (t == VTK_FLOAT) {
    fill(set.add<float>(name, comps, n));
  } else if (t == VTK_DOUBLE) {
    fill(set.add<double>(name, comps, n));
  } else if (is_integer_type(t)) {
    double lo[2];
    bool fits = true;
    for (int c = 0; c < comps && fits; ++c) {
      a->GetRange(lo, c);
      fits = lo[0] >= std::numeric_limits<std::int32_t>::min() &&
             lo[1] <= std::numeric_limits<std::int32_t>::max();
    }
    if (fits) fill(set.add<std::int32_t>(name, comps, n));
    else fill(set.add<double>(name, comps, n));
  }
}

void import_attributes(vtkDataSetAttributes* in, const std::vector<vtkIdType>& rows,
                       vtkIdType expected, AttributeSet& set) {
  if (!in) return;
  vtkDataArray* normals = in->GetNormals();
  for (int i = 0; i < in->GetNumberOfArrays(); ++i) {
    vtkDataArray* a = in->GetArray(i);
    if (!a || a->GetNumberOfTuples() != expected) continue;
    std::string name = a->GetName() ? a->GetName() : "";
    if (a == normals || ((name == "Normals" || name == "normals") && a->GetNumberOfComponents() == 3))
      name = "normals";
    if (name.empty()) name = a == in->GetScalars() ? "scalars" : "array" + std::to_string(i);
    if (set.has(name)) continue;
    import_array(a, name, rows, set);
  }
}

TriMesh from_vtk(vtkPolyData* pd, const fs::path& path) {
  TriMesh m;
  const vtkIdType np = pd->GetNumberOfPoints();
  if (np > std::numeric_limits<std::int32_t>::max())
    throw FormatError(quoted(path) + ": " + std::to_string(np) + " points, more than 2^31 − 1");
  m.points.resize(static_cast<std::size_t>(np));
  for (vtkIdType i = 0; i < np; ++i) pd->GetPoint(i, m.points[static_cast<std::size_t>(i)].data());

  std::vector<vtkIdType> face_rows; // cell id of the source cell of each triangle
  auto add = [&](vtkIdType a, vtkIdType b, vtkIdType c, vtkIdType cell) {
    for (const vtkIdType v : {a, b, c})
      if (v < 0 || v >= np)
        throw TopologyError(quoted(path) + ": cell " + std::to_string(cell) + " has point index " +
                            std::to_string(v) + " outside [0, " + std::to_string(np - 1) + "]");
    if (a == b || b == c || a == c) return; // degenerate after triangulation: dropped
    m.triangles.push_back({static_cast<std::int32_t>(a), static_cast<std::int32_t>(b),
                           static_cast<std::int32_t>(c)});
    face_rows.push_back(cell);
  };
  const vtkIdType polys_first = pd->GetNumberOfVerts() + pd->GetNumberOfLines();
  vtkIdType n = 0;
  const vtkIdType* ids = nullptr;
  if (vtkCellArray* polys = pd->GetPolys()) {
    vtkIdType k = 0;
    for (polys->InitTraversal(); polys->GetNextCell(n, ids); ++k)
      for (vtkIdType j = 2; j < n; ++j) add(ids[0], ids[j - 1], ids[j], polys_first + k);
  }
  if (vtkCellArray* strips = pd->GetStrips()) {
    vtkIdType k = 0;
    const vtkIdType first = polys_first + pd->GetNumberOfPolys();
    for (strips->InitTraversal(); strips->GetNextCell(n, ids); ++k)
      for (vtkIdType j = 2; j < n; ++j) {
        if (j % 2 == 0) add(ids[j - 2], ids[j - 1], ids[j], first + k);
        else add(ids[j - 1], ids[j - 2], ids[j], first + k);
      }
  }
  import_attributes(pd->GetPointData(), {}, np, m.vertex_attributes);
  if (!face_rows.empty())
    import_attributes(pd->GetCellData(), face_rows, pd->GetNumberOfCells(), m.face_attributes);
  return m;
}

// ---- helpers ----------------------------------------------------------------------------------

std::string lower_extension(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}

constexpr const char* kKnown = ".vtp .vtk .stl .ply .obj .off .gii, FreeSurfer surfaces";
constexpr const char* kWritable = ".vtp .vtk .stl .ply .obj .off";

bool is_writable_extension(const std::string& e) {
  return e == ".vtp" || e == ".vtk" || e == ".stl" || e == ".ply" || e == ".obj" || e == ".off";
}

/// FreeSurfer surface names: lh.* / rh.* (with an extension no other format claims) or the
/// surface suffixes.
bool is_freesurfer_name(const fs::path& p, const std::string& ext) {
  for (const char* e : {".white", ".pial", ".inflated", ".sphere", ".orig", ".smoothwm", ".fsb"})
    if (ext == e) return true;
  const std::string name = p.filename().string();
  if (name.rfind("lh.", 0) != 0 && name.rfind("rh.", 0) != 0) return false;
  for (const char* e : {".gz", ".nii", ".mgz", ".mgh", ".nrrd", ".nhdr", ".mha", ".mhd", ".png",
                        ".tif", ".tiff", ".dcm", ".inr", ".json", ".txt", ".csv", ".label",
                        ".annot", ".gii"})
    if (ext == e) return false;
  return !is_writable_extension(ext);
}

std::string read_all(const fs::path& path, std::uintmax_t size) {
  std::ifstream in(path, std::ios::binary);
  std::string s(static_cast<std::size_t>(size), '\0');
  in.read(s.data(), static_cast<std::streamsize>(size));
  if (static_cast<std::uintmax_t>(in.gcount()) != size)
    throw IoError("cannot read " + quoted(path) + " (changed while reading?)");
  return s;
}

/// The part of a .vtp file before its <AppendedData> (all of a file without one).
std::string read_vtp_head(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string head;
  constexpr std::size_t chunk = 1 << 22;
  while (in) {
    const std::size_t old = head.size();
    head.resize(old + chunk);
    in.read(head.data() + old, static_cast<std::streamsize>(chunk));
    head.resize(old + static_cast<std::size_t>(in.gcount()));
    const auto at = head.find("<AppendedData", old > 16 ? old - 16 : 0);
    if (at != std::string::npos) {
      head.resize(at);
      break;
    }
  }
  return head;
}

/// ExternalFileBinary data of a GIFTI file: a relative name inside the header's folder.
detail::ExternalReader gifti_external(const fs::path& header) {
  return [header](const std::string& file, std::uint64_t offset, std::uint64_t bytes) {
    const fs::path rel(file);
    const std::string what = quoted(header) + ": ExternalFileName '" + file.substr(0, 200) + "'";
    if (file.empty()) throw FormatError(what + " is empty");
    if (rel.is_absolute() || rel.has_root_name() || rel.has_root_directory())
      throw FormatError(what + " is an absolute path (only names relative to the header's "
                        "folder are followed)");
    for (const auto& part : rel)
      if (part == "..") throw FormatError(what + " leaves the header's folder ('..')");
    const fs::path data = header.parent_path() / rel;
    std::error_code ec;
    const auto size = fs::file_size(data, ec);
    if (ec) throw IoError(what + ": cannot read " + quoted(data));
    if (offset > size || size - offset < bytes)
      throw FormatError(what + ": " + std::to_string(bytes) + " bytes at offset " +
                        std::to_string(offset) + " needed, the file has " + std::to_string(size));
    std::ifstream in(data, std::ios::binary);
    in.seekg(static_cast<std::streamoff>(offset));
    std::string out(static_cast<std::size_t>(bytes), '\0');
    in.read(out.data(), static_cast<std::streamsize>(bytes));
    if (static_cast<std::uint64_t>(in.gcount()) != bytes)
      throw IoError(what + ": cannot read " + quoted(data));
    return out;
  };
}

std::string read_prefix(const fs::path& path, std::size_t n) {
  std::ifstream in(path, std::ios::binary);
  std::string s(n, '\0');
  in.read(s.data(), static_cast<std::streamsize>(n));
  s.resize(static_cast<std::size_t>(in.gcount()));
  return s;
}

std::string read_suffix(const fs::path& path, std::size_t n, std::uintmax_t size) {
  std::ifstream in(path, std::ios::binary);
  const auto start = size > n ? size - n : 0;
  in.seekg(static_cast<std::streamoff>(start));
  std::string s(static_cast<std::size_t>(size - start), '\0');
  in.read(s.data(), static_cast<std::streamsize>(s.size()));
  s.resize(static_cast<std::size_t>(in.gcount()));
  return s;
}

template <class Reader> void run_reader(Reader* r, const fs::path& path, const char* what) {
  VtkErrors errors(r);
  r->Update();
  if (errors.failed())
    throw FormatError(quoted(path) + ": corrupt or truncated " + what + " file (" +
                      errors.message() + ")");
}

// ---- readers ----------------------------------------------------------------------------------

detail::RawMesh read_vtp(const fs::path& path, std::uintmax_t size) {
  {
    const std::string head = read_vtp_head(path);
    detail::check_vtp_counts(head, size, path.string());
    detail::check_vtp_blocks(head, path, size);
  }
  vtkNew<vtkXMLPolyDataReader> r;
  {
    VtkErrors quiet(r);
    if (!r->CanReadFile(path.c_str()))
      throw FormatError(quoted(path) + ": not a VTK XML PolyData (.vtp) file");
  }
  r->SetFileName(path.c_str());
  run_reader(r.Get(), path, "VTK XML PolyData");
  vtkPolyData* pd = r->GetOutput();
  detail::RawMesh raw{from_vtk(pd, path), std::nullopt};
  if (vtkFieldData* fd = pd->GetFieldData())
    if (auto* s = vtkStringArray::SafeDownCast(fd->GetAbstractArray("SPACE"));
        s && s->GetNumberOfValues() > 0)
      raw.declared = detail::find_space_tag("SPACE=" + s->GetValue(0));
  return raw;
}

detail::RawMesh read_vtk_legacy(const fs::path& path, std::uintmax_t size) {
  vtkNew<vtkPolyDataReader> r;
  r->SetFileName(path.c_str());
  const std::string title = detail::check_vtk_legacy(read_all(path, size), path.string());
  r->ReadAllScalarsOn();
  r->ReadAllVectorsOn();
  r->ReadAllNormalsOn();
  r->ReadAllFieldsOn();
  run_reader(r.Get(), path, "legacy VTK");
  detail::RawMesh raw{from_vtk(r->GetOutput(), path), std::nullopt};
  raw.declared = detail::find_space_tag(title);
  return raw;
}

detail::RawMesh read_stl(const fs::path& path, std::uintmax_t size) {
  // Binary STL: 80-byte header, uint32 count, 50 bytes a triangle. Checked here because
  // vtkSTLReader accepts truncated files.
  const std::string head = read_prefix(path, 84);
  std::uint32_t count = 0;
  if (head.size() == 84) std::memcpy(&count, head.data() + 80, 4);
  const bool binary = head.size() == 84 && size == 84 + 50 * static_cast<std::uintmax_t>(count);
  std::optional<CoordinateSystem> declared;
  if (binary) {
    declared = detail::find_space_tag(std::string_view(head.data(), 80));
  } else {
    const auto first = head.find_first_not_of(" \t\r\n");
    if (first == std::string::npos || head.compare(first, 5, "solid") != 0)
      throw FormatError(quoted(path) + ": not a valid STL file (truncated or corrupt: a binary STL "
                        "of " + std::to_string(count) + " triangles has 84 + 50 × " +
                        std::to_string(count) + " bytes, this one " + std::to_string(size) +
                        ", and it does not start with ASCII 'solid')");
    const std::string tail = read_suffix(path, 512, size);
    if (tail.find("endsolid") == std::string::npos)
      throw FormatError(quoted(path) + ": truncated ASCII STL file (no 'endsolid' at the end)");
    const std::string line = read_prefix(path, 256);
    declared = detail::find_space_tag(line.substr(0, line.find('\n')));
  }
  vtkNew<vtkSTLReader> r;
  r->SetFileName(path.c_str());
  r->MergingOn();
  r->ScalarTagsOff();
  run_reader(r.Get(), path, "STL");
  detail::RawMesh raw{from_vtk(r->GetOutput(), path), declared};
  if (binary && raw.mesh.triangles.size() > count)
    throw FormatError(quoted(path) + ": STL reader returned more triangles than the header");
  return raw;
}

// ---- writers ----------------------------------------------------------------------------------

std::string header_text(CoordinateSystem c) {
  return "anatomesh " + std::string(version()) + " " + detail::space_tag(c);
}

template <class Writer> void run_writer(Writer* w, const fs::path& final_path) {
  VtkErrors errors(w);
  const int ok = w->Write();
  if (!ok || errors.failed())
    throw IoError("cannot write " + quoted(final_path) +
                  (errors.failed() ? " (" + errors.message() + ")" : ""));
}

} // namespace

std::optional<MeshFormat> mesh_read_format(const fs::path& path) {
  const std::string e = lower_extension(path);
  if (e == ".vtp") return MeshFormat::vtp;
  if (e == ".vtk") return MeshFormat::vtk;
  if (e == ".stl") return MeshFormat::stl;
  if (e == ".ply") return MeshFormat::ply;
  if (e == ".obj") return MeshFormat::obj;
  if (e == ".off") return MeshFormat::off;
  if (e == ".gii") return MeshFormat::gifti;
  if (is_freesurfer_name(path, e)) return MeshFormat::freesurfer;
  // Any other name: FreeSurfer's magic decides (its files have no extension).
  std::error_code ec;
  if (fs::is_regular_file(path, ec) && detail::has_freesurfer_magic(read_prefix(path, 3)))
    return MeshFormat::freesurfer;
  return std::nullopt;
}

bool is_mesh_path(const fs::path& path) { return mesh_read_format(path).has_value(); }

namespace {

/// Validates the mesh in the file's coordinates and converts it to LPS.
MeshReadResult finish_read(detail::RawMesh raw, const std::string& name,
                           const MeshReadOptions& options) {
  MeshReadResult result;
  result.coordinates_declared = raw.declared.has_value();
  result.file_coordinates = raw.declared.value_or(options.assume);
  result.source_space = std::move(raw.source_space);
  result.mesh = std::move(raw.mesh);
  result.mesh.validate(quoted(name));
  if (result.file_coordinates == CoordinateSystem::RAS) detail::flip_lps_ras(result.mesh);
  return result;
}

/// `s` with control characters (from names or values quoted out of a bad file) as blanks.
std::string one_line(std::string s) {
  for (auto& c : s)
    if (static_cast<unsigned char>(c) < 0x20) c = ' ';
  return s;
}

bool has_control(const char* s) {
  for (; *s; ++s)
    if (static_cast<unsigned char>(*s) < 0x20) return true;
  return false;
}

detail::RawMesh parse_dispatch(std::string_view bytes, MeshFormat format, const std::string& name,
                               const detail::ExternalReader& external);

/// Our parsers, with every message kept to one line whatever the file quoted into it.
detail::RawMesh parse_own(std::string_view bytes, MeshFormat format, const std::string& name,
                          const detail::ExternalReader& external) {
  try {
    return parse_dispatch(bytes, format, name, external);
  } catch (const FormatError& e) {
    if (!has_control(e.what())) throw;
    throw FormatError(one_line(e.what()));
  } catch (const TopologyError& e) {
    if (!has_control(e.what())) throw;
    throw TopologyError(one_line(e.what()));
  } catch (const InputError& e) {
    if (!has_control(e.what())) throw;
    throw InputError(one_line(e.what()));
  }
}

detail::RawMesh parse_dispatch(std::string_view bytes, MeshFormat format, const std::string& name,
                               const detail::ExternalReader& external) {
  switch (format) {
  case MeshFormat::ply: return detail::parse_ply(bytes, name);
  case MeshFormat::obj: return detail::parse_obj(bytes, name);
  case MeshFormat::off: return detail::parse_off(bytes, name);
  case MeshFormat::freesurfer: return detail::parse_freesurfer_surface(bytes, name);
  case MeshFormat::gifti: return detail::parse_gifti(bytes, name, external);
  default: break;
  }
  throw ParameterError("parse_mesh: " + quoted(name) + ": .vtp, .vtk and .stl are read from files");
}

} // namespace

MeshReadResult parse_mesh(std::string_view bytes, MeshFormat format, const std::string& name,
                          const MeshReadOptions& options) {
  if (bytes.empty()) throw FormatError(quoted(name) + " is empty (0 bytes)");
  return finish_read(parse_own(bytes, format, name, {}), name, options);
}

MeshReadResult read_mesh_ex(const fs::path& path, const MeshReadOptions& options) {
  const std::string ext = lower_extension(path);
  std::error_code ec;
  const auto status = fs::status(path, ec);
  const auto format = mesh_read_format(path);
  if (!format)
    throw FormatError(quoted(path) + ": unknown mesh extension '" + ext + "' (known: " + kKnown +
                      ")");
  if (!fs::exists(status)) throw IoError(quoted(path) + " does not exist");
  if (!fs::is_regular_file(status)) throw IoError(quoted(path) + " is not a regular file");
  const auto size = fs::file_size(path, ec);
  if (ec) throw IoError("cannot read " + quoted(path) + ": " + ec.message());
  if (size == 0) throw FormatError(quoted(path) + " is empty (0 bytes)");
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw IoError("cannot open " + quoted(path) + " (permission?)");
  }
  install_silent_output();

  detail::RawMesh raw;
  try {
    switch (*format) {
    case MeshFormat::vtp: raw = read_vtp(path, size); break;
    case MeshFormat::vtk: raw = read_vtk_legacy(path, size); break;
    case MeshFormat::stl: raw = read_stl(path, size); break;
    default:
      raw = parse_own(read_all(path, size), *format, path.string(), gifti_external(path));
    }
    return finish_read(std::move(raw), path.string(), options);
  } catch (const std::bad_alloc&) {
    throw InputError(quoted(path) + ": out of memory reading the mesh (" + std::to_string(size) +
                     "-byte file; a count or size in it is probably corrupt)");
  }
}

TriMesh read_mesh(const fs::path& path, const MeshReadOptions& options) {
  return read_mesh_ex(path, options).mesh;
}

void check_mesh_output_format(const fs::path& path) {
  const std::string e = lower_extension(path);
  if (is_writable_extension(e)) return;
  if (is_mesh_path(path))
    throw FormatError(quoted(path) + ": FreeSurfer and GIFTI surfaces are read, not written "
                      "(write: " + kWritable + ")");
  throw FormatError(quoted(path) + ": unknown mesh extension '" + e + "' (write: " + kWritable + ")");
}

void write_mesh(const TriMesh& mesh, const fs::path& path, const MeshWriteOptions& options) {
  check_mesh_output_format(path);
  const std::string ext = lower_extension(path);
  mesh.validate("mesh to write to " + quoted(path));
  if (mesh.empty())
    throw InputError("mesh to write to " + quoted(path) + " has no triangles");
  if (ext == ".stl" && mesh.points.size() > 0) {
    // STL stores float32: refuse coordinates that would become infinite.
    for (const auto& p : mesh.points)
      if ((p.array().abs() > static_cast<double>(std::numeric_limits<float>::max())).any())
        throw InputError("mesh to write to " + quoted(path) +
                         " has coordinates beyond float32 range (STL stores float32)");
  }
  install_silent_output();
  AtomicOutput out(path, options.force);
  const fs::path& tmp = out.temp_path();

  const TriMesh* src = &mesh;
  TriMesh flipped;
  if (options.coordinates == CoordinateSystem::RAS) {
    flipped = mesh;
    detail::flip_lps_ras(flipped);
    src = &flipped;
  }
  const CoordinateSystem cs = options.coordinates;
  if (ext == ".obj") {
    detail::write_obj(*src, tmp, cs);
  } else if (ext == ".off") {
    detail::write_off(*src, tmp, cs);
  } else if (ext == ".ply") {
    detail::write_ply(*src, tmp, cs, options.binary);
  } else {
    vtkSmartPointer<vtkPolyData> pd = to_vtk(*src);
    if (ext == ".vtp") {
      vtkNew<vtkStringArray> space;
      space->SetName("SPACE");
      space->InsertNextValue(std::string(coordinate_system_name(cs)));
      pd->GetFieldData()->AddArray(space);
      vtkNew<vtkXMLPolyDataWriter> w;
      w->SetInputData(pd);
      w->SetFileName(tmp.c_str());
      if (options.binary) {
        w->SetDataModeToAppended();
        w->SetCompressionLevel(1); // zlib, as VTK writes it, at its fastest level: every reader reads it
      }
      else w->SetDataModeToAscii();
      run_writer(w.Get(), path);
    } else if (ext == ".vtk") {
      vtkNew<vtkPolyDataWriter> w;
      w->SetInputData(pd);
      w->SetFileName(tmp.c_str());
      w->SetFileVersion(vtkPolyDataWriter::VTK_LEGACY_READER_VERSION_4_2);
      w->SetHeader(header_text(cs).c_str());
      if (options.binary) w->SetFileTypeToBinary();
      else w->SetFileTypeToASCII();
      run_writer(w.Get(), path);
    } else if (ext == ".stl") {
      vtkNew<vtkSTLWriter> w;
      w->SetInputData(pd);
      w->SetFileName(tmp.c_str());
      w->SetHeader(header_text(cs).c_str());
      if (options.binary) w->SetFileTypeToBinary();
      else w->SetFileTypeToASCII();
      run_writer(w.Get(), path);
    }
  }
  out.commit();
}

} // namespace anatomesh
