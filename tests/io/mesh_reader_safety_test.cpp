// Malformed mesh files: each case is built in the test and must give a one-line error naming the
// file (and the line or field where the format has them), never a crash, a hang, an allocation
// failure or a different mesh. Ends with a small mutation sweep over the memory-only parsers.
#include "anatomesh/core/error.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <vtkCellArray.h>
#include <vtkNew.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkPolyDataWriter.h>
#include <vtkXMLPolyDataReader.h>
#include <vtkXMLPolyDataWriter.h>

#include <bit>
#include <cstring>
#include <fstream>
#include <sstream>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {

void write_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << bytes;
}

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// Reads `path` expecting E; checks the message is one line naming the file and holding every
/// string of `needles`. Returns the message.
template <class E>
std::string expect_error(const fs::path& path, std::initializer_list<const char*> needles = {}) {
  try {
    (void)read_mesh(path);
    ADD_FAILURE() << "no error for " << path;
  } catch (const E& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("'" + path.string() + "'"), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    for (const char* n : needles)
      EXPECT_NE(msg.find(n), std::string::npos) << n << " in: " << msg;
    return msg;
  } catch (const std::exception& e) {
    ADD_FAILURE() << path << ": wrong exception type: " << e.what();
  }
  return {};
}

template <class T> void put(std::string& s, T v, bool big = false) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big != (std::endian::native == std::endian::big))
    for (std::size_t k = 0; k < sizeof(T) / 2; ++k)
      std::swap(b[k], b[sizeof(T) - 1 - k]);
  s.append(b, sizeof(T));
}

/// Binary PLY of a tetrahedron: float x y z, uchar/int faces; `face_count` overrides the list
/// count of the first face, `index` its first index.
std::string binary_ply(bool big, int header_vertices = 4, int face_count = 3, int index = 0) {
  std::string s = "ply\nformat " + std::string(big ? "binary_big_endian" : "binary_little_endian") +
                  " 1.0\nelement vertex " + std::to_string(header_vertices) +
                  "\nproperty float x\nproperty float y\nproperty float z\nelement face 4\n"
                  "property list uchar int vertex_indices\nend_header\n";
  const float p[4][3] = {{0, 0, 0}, {10, 0, 0}, {0, 10, 0}, {0, 0, 10}};
  for (const auto& v : p)
    for (const float c : v)
      put(s, c, big);
  const int f[4][3] = {{index, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  for (int t = 0; t < 4; ++t) {
    put(s, static_cast<std::uint8_t>(t == 0 ? face_count : 3), big);
    for (const int i : f[t])
      put(s, static_cast<std::int32_t>(i), big);
  }
  return s;
}

const char* kAsciiTet = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
                        "property float y\nproperty float z\nelement face 4\n"
                        "property list uchar int vertex_indices\nend_header\n"
                        "0 0 0\n10 0 0\n0 10 0\n0 0 10\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

} // namespace

TEST(MeshReaderSafety, PlyValidVariantsAgree) {
  // Our PLY parser on the three encodings of one tetrahedron: same mesh, volume 1000/6.
  const auto dir = test::scratch_dir("safety_ply_ok");
  write_bytes(dir / "a.ply", kAsciiTet);
  write_bytes(dir / "le.ply", binary_ply(false));
  write_bytes(dir / "be.ply", binary_ply(true));
  for (const char* n : {"a.ply", "le.ply", "be.ply"}) {
    const TriMesh m = read_mesh(dir / n);
    ASSERT_EQ(m.vertex_count(), 4u) << n;
    ASSERT_EQ(m.triangle_count(), 4u) << n;
    EXPECT_EQ(m.points[1], Vec3d(10, 0, 0)) << n;
    EXPECT_NEAR(mesh_volume(m), 1000.0 / 6.0, 1e-9) << n;
  }
}

TEST(MeshReaderSafety, PlyHeaderDeclaresFewerVertices) {
  const auto dir = test::scratch_dir("safety_ply_fewer");
  std::string ascii = kAsciiTet;
  ascii.replace(ascii.find("vertex 4"), 8, "vertex 3");
  write_bytes(dir / "fewer.ply", ascii);
  expect_error<FormatError>(dir / "fewer.ply", {"line"});
  write_bytes(dir / "fewer_bin.ply", binary_ply(false, 3));
  expect_error<Error>(dir / "fewer_bin.ply");
}

TEST(MeshReaderSafety, PlyHugeIndexAndListCount) {
  const auto dir = test::scratch_dir("safety_ply_index");
  write_bytes(dir / "index.ply", binary_ply(false, 4, 3, 2147483647));
  expect_error<TopologyError>(dir / "index.ply", {"2147483647", "face 0"});
  write_bytes(dir / "count.ply", binary_ply(false, 4, 255));
  expect_error<FormatError>(dir / "count.ply", {"255"});
  std::string ascii = kAsciiTet;
  ascii.replace(ascii.find("3 0 2 1"), 7, "3 0 2 2147483647");
  write_bytes(dir / "index_ascii.ply", ascii);
  expect_error<TopologyError>(dir / "index_ascii.ply", {"2147483647"});
  ascii = kAsciiTet;
  ascii.replace(ascii.find("3 0 2 1"), 7, "3 0 2 4294967296");
  write_bytes(dir / "overflow_ascii.ply", ascii);
  expect_error<FormatError>(dir / "overflow_ascii.ply", {"outside its type's range"});
}

TEST(MeshReaderSafety, PlyBigEndianHeaderWithAsciiBody) {
  const auto dir = test::scratch_dir("safety_ply_be_ascii");
  std::string s = kAsciiTet;
  s.replace(s.find("ascii"), 5, "binary_big_endian");
  write_bytes(dir / "be_ascii.ply", s);
  expect_error<Error>(dir / "be_ascii.ply");
  // Counts that the body cannot hold are refused from the header, before any allocation.
  s = kAsciiTet;
  s.replace(s.find("vertex 4"), 8, "vertex 2000000000");
  write_bytes(dir / "huge.ply", s);
  expect_error<FormatError>(dir / "huge.ply", {"2000000000"});
}

TEST(MeshReaderSafety, ObjTextureAndNormalIndicesWithoutLines) {
  const auto dir = test::scratch_dir("safety_obj");
  write_bytes(dir / "vt.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/5/5 2/6/6 3/7/7\n");
  expect_error<FormatError>(dir / "vt.obj", {"line 4", "texture index 5", "0 'vt' lines"});
  write_bytes(dir / "vn.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1/5 2/1/6 3/1/7\n");
  expect_error<FormatError>(dir / "vn.obj", {"line 5", "normal index 5"});
  write_bytes(dir / "big.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 2147483647\n");
  expect_error<TopologyError>(dir / "big.obj", {"line 4"});
  // Valid references: normals per vertex kept, triangles as written.
  write_bytes(dir / "ok.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\n");
  const TriMesh m = read_mesh(dir / "ok.obj");
  ASSERT_EQ(m.triangle_count(), 1u);
  ASSERT_TRUE(m.vertex_attributes.has("normals"));
  EXPECT_EQ(m.vertex_attributes.get<float>("normals")[2], 1.0f);
}

TEST(MeshReaderSafety, LegacyVtkWrongPolygonCountLine) {
  const auto dir = test::scratch_dir("safety_vtk_count");
  const std::string head = "# vtk DataFile Version 4.2\nx\nASCII\nDATASET POLYDATA\n"
                           "POINTS 4 float\n0 0 0 1 0 0 0 1 0 1 1 0\n";
  // Two triangles written, the count line says one (VTK read one and a stray cell).
  write_bytes(dir / "one.vtk", head + "POLYGONS 1 8\n3 0 1 2\n3 1 3 2\n");
  expect_error<FormatError>(dir / "one.vtk", {"POLYGONS", "line 7"});
  write_bytes(dir / "three.vtk", head + "POLYGONS 3 8\n3 0 1 2\n3 1 3 2\n");
  expect_error<FormatError>(dir / "three.vtk", {"POLYGONS", "used up"});
  write_bytes(dir / "size.vtk", head + "POLYGONS 2 9\n3 0 1 2\n3 1 3 2 0\n");
  expect_error<FormatError>(dir / "size.vtk", {"POLYGONS"});
  write_bytes(dir / "ok.vtk", head + "POLYGONS 2 8\n3 0 1 2\n3 1 3 2\n");
  EXPECT_NEAR(mesh_area(read_mesh(dir / "ok.vtk")), 1.0, 1e-12);
}

TEST(MeshReaderSafety, LegacyVtk51DecreasingOffsets) {
  const auto dir = test::scratch_dir("safety_vtk_offsets");
  // VTK's own 5.1 writer gives the valid file; the offsets are then edited.
  vtkNew<vtkPoints> pts;
  const double xyz[4][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  for (const auto& p : xyz)
    pts->InsertNextPoint(p);
  vtkNew<vtkCellArray> cells;
  const vtkIdType a[3] = {0, 1, 2}, b[3] = {1, 3, 2};
  cells->InsertNextCell(3, a);
  cells->InsertNextCell(3, b);
  vtkNew<vtkPolyData> pd;
  pd->SetPoints(pts);
  pd->SetPolys(cells);
  vtkNew<vtkPolyDataWriter> w;
  w->SetInputData(pd);
  w->SetFileName((dir / "ok.vtk").c_str());
  w->SetFileTypeToASCII();
  ASSERT_EQ(w->Write(), 1);
  const std::string ok = file_bytes(dir / "ok.vtk");
  EXPECT_NEAR(mesh_area(read_mesh(dir / "ok.vtk")), 1.0, 1e-12);
  const auto at = ok.find("OFFSETS");
  ASSERT_NE(at, std::string::npos) << ok;
  const auto nums = ok.find('\n', at) + 1;
  ASSERT_EQ(ok.substr(nums, 5), "0 3 6");
  std::string bad = ok;
  bad.replace(nums, 5, "0 4 3"); // decreasing, same end
  write_bytes(dir / "dec.vtk", bad);
  expect_error<FormatError>(dir / "dec.vtk", {"OFFSETS", "decrease", "line"});
  bad = ok;
  bad.replace(nums, 5, "0 3 5");
  write_bytes(dir / "end.vtk", bad);
  expect_error<FormatError>(dir / "end.vtk", {"OFFSETS", "CONNECTIVITY"});
}

TEST(MeshReaderSafety, LegacyVtkBinaryCountLine) {
  const auto dir = test::scratch_dir("safety_vtk_binary");
  std::string s = "# vtk DataFile Version 4.2\nx\nBINARY\nDATASET POLYDATA\nPOINTS 3 float\n";
  for (const float v : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f})
    put(s, v, true);
  s += "\nPOLYGONS 1 4\n";
  std::string good = s, bad = s;
  for (const int v : {3, 0, 1, 2})
    put(good, static_cast<std::int32_t>(v), true);
  for (const int v : {5, 0, 1, 2})
    put(bad, static_cast<std::int32_t>(v), true);
  write_bytes(dir / "good.vtk", good + "\n");
  EXPECT_EQ(read_mesh(dir / "good.vtk").triangle_count(), 1u);
  write_bytes(dir / "bad.vtk", bad + "\n");
  expect_error<FormatError>(dir / "bad.vtk", {"POLYGONS cell 0 has 5 points", "byte"});
}

TEST(MeshReaderSafety, VtpClaimingHugeCountsRefusedBeforeAllocation) {
  const auto dir = test::scratch_dir("safety_vtp");
  write_mesh(make_icosphere(Vec3d(0, 0, 0), 5, 1), dir / "ok.vtp");
  const std::string ok = file_bytes(dir / "ok.vtp");
  const auto at = ok.find("NumberOfPoints=\"");
  ASSERT_NE(at, std::string::npos);
  const auto end = ok.find('"', at + 16);
  std::string bad = ok;
  bad.replace(at + 16, end - at - 16, "1099511627776");
  write_bytes(dir / "huge.vtp", bad);
  expect_error<FormatError>(dir / "huge.vtp", {"1099511627776"});
  bad = ok;
  bad.replace(at + 16, end - at - 16, "100000000");
  write_bytes(dir / "big.vtp", bad);
  expect_error<FormatError>(dir / "big.vtp", {"100000000 points", "-byte file"});
  bad = ok;
  const auto polys = bad.find("NumberOfPolys=\"");
  bad.replace(polys + 15, bad.find('"', polys + 15) - polys - 15, "-4");
  write_bytes(dir / "neg.vtp", bad);
  expect_error<FormatError>(dir / "neg.vtp", {"NumberOfPolys"});
}

TEST(MeshReaderSafety, MemoryParsersSurviveMutations) {
  // A small deterministic fuzz pass over the memory-only entry points: every truncation of a
  // valid file of each format and random byte changes give a mesh or an anatomesh::Error with a
  // one-line message naming the input, nothing else.
  const TriMesh m = make_icosphere(Vec3d(1, 2, 3), 4, 1);
  const auto dir = test::scratch_dir("safety_mutations");
  std::vector<std::pair<MeshFormat, std::string>> seeds;
  write_mesh(m, dir / "a.ply", {.binary = false});
  seeds.emplace_back(MeshFormat::ply, file_bytes(dir / "a.ply"));
  write_mesh(m, dir / "b.ply");
  seeds.emplace_back(MeshFormat::ply, file_bytes(dir / "b.ply"));
  seeds.emplace_back(MeshFormat::ply, binary_ply(true));
  write_mesh(m, dir / "c.obj");
  seeds.emplace_back(MeshFormat::obj, file_bytes(dir / "c.obj"));
  write_mesh(m, dir / "d.off");
  seeds.emplace_back(MeshFormat::off, file_bytes(dir / "d.off"));
  {
    std::string fsurf("\xff\xff\xfe"
                      "created by test\n\n",
                      19);
    put(fsurf, std::int32_t{4}, true);
    put(fsurf, std::int32_t{4}, true);
    for (const float v : {0.f, 0.f, 0.f, 10.f, 0.f, 0.f, 0.f, 10.f, 0.f, 0.f, 0.f, 10.f})
      put(fsurf, v, true);
    for (const int v : {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3})
      put(fsurf, static_cast<std::int32_t>(v), true);
    put(fsurf, std::int32_t{2}, true);
    put(fsurf, std::int32_t{0}, true);
    put(fsurf, std::int32_t{20}, true);
    fsurf +=
        "valid = 1  # volume info valid\nfilename = x.mgz\nvolume = 256 256 256\n"
        "voxelsize = 1 1 1\nxras   = -1 0 0\nyras   = 0 0 -1\nzras   = 0 1 0\ncras   = 1 2 3\n";
    seeds.emplace_back(MeshFormat::freesurfer, fsurf);
  }
  seeds.emplace_back(
      MeshFormat::gifti,
      "<?xml version=\"1.0\"?>\n<GIFTI Version=\"1.0\" NumberOfDataArrays=\"2\">\n"
      "<DataArray Intent=\"NIFTI_INTENT_POINTSET\" DataType=\"NIFTI_TYPE_FLOAT32\" "
      "ArrayIndexingOrder=\"RowMajorOrder\" Dimensionality=\"2\" Dim0=\"3\" Dim1=\"3\" "
      "Encoding=\"ASCII\" Endian=\"LittleEndian\"><Data>0 0 0 1 0 0 0 1 0</Data></DataArray>\n"
      "<DataArray Intent=\"NIFTI_INTENT_TRIANGLE\" DataType=\"NIFTI_TYPE_INT32\" "
      "ArrayIndexingOrder=\"RowMajorOrder\" Dimensionality=\"2\" Dim0=\"1\" Dim1=\"3\" "
      "Encoding=\"Base64Binary\" Endian=\"LittleEndian\"><Data>AAAAAAEAAAACAAAA</Data>"
      "</DataArray>\n</GIFTI>\n");
  std::uint32_t rng = 2024;
  auto next = [&rng] { return rng = rng * 1664525u + 1013904223u; };
  int parsed = 0, refused = 0;
  auto attempt = [&](MeshFormat f, const std::string& bytes) {
    try {
      (void)parse_mesh(bytes, f, "mutant");
      ++parsed;
    } catch (const Error& e) {
      const std::string msg = e.what();
      ASSERT_NE(msg.find("'mutant'"), std::string::npos) << msg;
      ASSERT_EQ(msg.find('\n'), std::string::npos) << msg;
      ++refused;
    }
  };
  for (const auto& [format, seed] : seeds) {
    ASSERT_NO_THROW((void)parse_mesh(seed, format, "seed")) << static_cast<int>(format);
    const std::size_t step = std::max<std::size_t>(1, seed.size() / 300);
    for (std::size_t cut = 0; cut < seed.size(); cut += step)
      attempt(format, seed.substr(0, cut));
    for (int k = 0; k < 600; ++k) {
      std::string mutant = seed;
      const int changes = 1 + static_cast<int>(next() % 4);
      for (int c = 0; c < changes; ++c) {
        const std::size_t at = next() % mutant.size();
        const std::uint32_t r = next();
        if (r % 3 == 0)
          mutant[at] = static_cast<char>(r >> 8);
        else if (r % 3 == 1)
          mutant.insert(at, 1, "0123456789 \n-/.e"[(r >> 8) % 16]);
        else
          mutant.erase(at, 1 + (r >> 8) % 8);
        if (mutant.empty()) mutant = "x";
      }
      attempt(format, mutant);
    }
  }
  EXPECT_GT(refused, 1000);
  EXPECT_GT(parsed, 10);
}

// ---- VTK XML data blocks: headers, appended offsets, cell offsets --------------------------

namespace {

std::string base64(const std::string& bytes) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    std::uint32_t v = static_cast<unsigned char>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= static_cast<unsigned char>(bytes[i + 1]) << 8;
    if (i + 2 < bytes.size()) v |= static_cast<unsigned char>(bytes[i + 2]);
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? k[(v >> 6) & 63] : '=';
    out += i + 2 < bytes.size() ? k[v & 63] : '=';
  }
  return out;
}

template <class T> std::string le_bytes(std::initializer_list<T> values) {
  std::string s;
  for (T v : values) {
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    s.append(b, sizeof(T));
  }
  return s;
}

/// A tetrahedron as a binary inline .vtp: UInt32 header words, `points_header` / `offsets`
/// override the Points block's byte count and the Polys offsets.
std::string tetra_vtp(std::uint32_t points_header = 48, std::initializer_list<std::int32_t> offsets = {3, 6, 9, 12}) {
  const std::string pts = le_bytes<float>({0, 0, 0, 10, 0, 0, 0, 10, 0, 0, 0, 10});
  const std::string conn = le_bytes<std::int32_t>({0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3});
  const std::string offs = le_bytes<std::int32_t>(offsets);
  const auto block = [](std::uint32_t n, const std::string& data) { return base64(le_bytes<std::uint32_t>({n}) + data); };
  return "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt32\">\n<PolyData>\n<Piece NumberOfPoints=\"4\" NumberOfVerts=\"0\" NumberOfLines=\"0\" "
         "NumberOfStrips=\"0\" NumberOfPolys=\"4\">\n<Points>\n<DataArray type=\"Float32\" NumberOfComponents=\"3\" "
         "format=\"binary\">" + block(points_header, pts) + "</DataArray>\n</Points>\n<Polys>\n"
         "<DataArray type=\"Int32\" Name=\"connectivity\" format=\"binary\">" + block(48, conn) + "</DataArray>\n"
         "<DataArray type=\"Int32\" Name=\"offsets\" format=\"binary\">" +
         block(static_cast<std::uint32_t>(offs.size()), offs) + "</DataArray>\n</Polys>\n</Piece>\n</PolyData>\n</VTKFile>\n";
}

} // namespace

TEST(MeshReaderSafety, VtpEveryWriterModeReadsBack) {
  const auto dir = test::scratch_dir("safety_vtp_modes");
  const TriMesh sphere = make_icosphere(Vec3d(1, 2, 3), 5, 2);
  write_mesh(sphere, dir / "src.vtp");
  vtkNew<vtkXMLPolyDataReader> reader;
  reader->SetFileName((dir / "src.vtp").c_str());
  reader->Update();
  struct Mode { const char* name; int data_mode; bool encode; bool compress; bool wide; };
  for (const Mode m : {Mode{"ascii", vtkXMLWriter::Ascii, false, false, false},
                       Mode{"inline", vtkXMLWriter::Binary, true, false, false},
                       Mode{"inline_z", vtkXMLWriter::Binary, true, true, false},
                       Mode{"inline_z64", vtkXMLWriter::Binary, true, true, true},
                       Mode{"raw", vtkXMLWriter::Appended, false, false, false},
                       Mode{"raw_z64", vtkXMLWriter::Appended, false, true, true},
                       Mode{"b64", vtkXMLWriter::Appended, true, false, true},
                       Mode{"b64_z", vtkXMLWriter::Appended, true, true, false}}) {
    vtkNew<vtkXMLPolyDataWriter> w;
    w->SetInputData(reader->GetOutput());
    const fs::path p = dir / (std::string(m.name) + ".vtp");
    w->SetFileName(p.c_str());
    w->SetDataMode(m.data_mode);
    w->SetEncodeAppendedData(m.encode);
    if (m.compress) w->SetCompressorTypeToZLib();
    else w->SetCompressorTypeToNone();
    if (m.wide) w->SetHeaderTypeToUInt64();
    ASSERT_EQ(w->Write(), 1) << m.name;
    const TriMesh back = read_mesh(p);
    EXPECT_EQ(back.vertex_count(), sphere.vertex_count()) << m.name;
    EXPECT_EQ(back.triangle_count(), sphere.triangle_count()) << m.name;
    EXPECT_NEAR(mesh_area(back), mesh_area(sphere), 1e-3) << m.name;
  }
}

TEST(MeshReaderSafety, VtpBlockHeadersAndOffsetsAreChecked) {
  const auto dir = test::scratch_dir("safety_vtp_blocks");
  write_bytes(dir / "ok.vtp", tetra_vtp());
  EXPECT_EQ(read_mesh(dir / "ok.vtp").triangle_count(), 4u);
  write_bytes(dir / "header_huge.vtp", tetra_vtp(0xFFFFFFF0u));
  expect_error<FormatError>(dir / "header_huge.vtp", {"4294967280 bytes", "48 present"});
  write_bytes(dir / "header_short.vtp", tetra_vtp(36));
  expect_error<FormatError>(dir / "header_short.vtp", {"9 values", "declares 12"});
  write_bytes(dir / "offsets_huge.vtp", tetra_vtp(48, {3, 6, 9, 0x7FFFFFFF}));
  expect_error<FormatError>(dir / "offsets_huge.vtp", {"offsets value 2147483647", "12 connectivity"});
  write_bytes(dir / "offsets_down.vtp", tetra_vtp(48, {3, 9, 6, 12}));
  expect_error<FormatError>(dir / "offsets_down.vtp", {"offsets value 6 decreases"});
  // ASCII offsets beyond the connectivity.
  const std::string asc = "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">"
                          "<PolyData><Piece NumberOfPoints=\"3\" NumberOfPolys=\"1\"><Points>"
                          "<DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\">0 0 0 1 0 0 0 1 0</DataArray>"
                          "</Points><Polys><DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">0 1 2</DataArray>"
                          "<DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\">";
  const std::string tail = "</DataArray></Polys></Piece></PolyData></VTKFile>\n";
  write_bytes(dir / "ascii_ok.vtp", asc + "3" + tail);
  EXPECT_EQ(read_mesh(dir / "ascii_ok.vtp").triangle_count(), 1u);
  write_bytes(dir / "ascii_huge.vtp", asc + "2147483647" + tail);
  expect_error<FormatError>(dir / "ascii_huge.vtp", {"offsets value 2147483647"});
  // Appended offset beyond the appended block.
  write_mesh(make_icosphere(Vec3d(0, 0, 0), 5, 1), dir / "app.vtp");
  std::string app = file_bytes(dir / "app.vtp");
  const auto at = app.find("offset=\"", app.find("<DataArray"));
  ASSERT_NE(at, std::string::npos) << "our writer writes appended data";
  const auto e = app.find('"', at + 8);
  app.replace(at + 8, e - at - 8, "99999999");
  write_bytes(dir / "app_bad.vtp", app);
  expect_error<FormatError>(dir / "app_bad.vtp", {"offset=\"99999999\"", "appended data block"});
}
