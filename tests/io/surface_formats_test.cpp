// FreeSurfer surfaces and GIFTI: files written by nibabel in the test (the reference writer and
// reader), nibabel's own GIFTI test files, hand-built GIFTI variants with analytic values, bad
// files, and the CLI reading a FreeSurfer surface.
#include "anatomesh/core/error.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/measures.hpp"

#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cstdlib>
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

bool have_nibabel() {
  static const bool ok = std::system("/usr/bin/python3 -c 'import nibabel' >/dev/null 2>&1") == 0;
  return ok;
}

/// Runs a Python script with Debian's python3 (nibabel); returns its stdout.
std::string python(const fs::path& dir, const std::string& script) {
  write_bytes(dir / "script.py", script);
  const std::string cmd = "/usr/bin/python3 '" + (dir / "script.py").string() + "' >'" +
                          (dir / "py.out").string() + "' 2>'" + (dir / "py.err").string() + "'";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << file_bytes(dir / "py.err");
  return file_bytes(dir / "py.out");
}

std::vector<double> numbers(const std::string& text) {
  std::istringstream in(text);
  std::vector<double> v;
  for (double x; in >> x;)
    v.push_back(x);
  return v;
}

const char* kTetrahedron =
    "import numpy as np, nibabel.freesurfer.io as f, sys\n"
    "c = np.array([[0,0,0],[10,0,0],[0,10,0],[0,0,10]], float)\n"
    "t = np.array([[0,2,1],[0,1,3],[0,3,2],[1,2,3]])\n"
    "def vi(head):\n"
    "    return {'head': head, 'valid': '1  # volume info valid', 'filename': 'mri/T1.mgz',\n"
    "            'volume': [256,256,256], 'voxelsize': [1,1,1], 'xras': [-1,0,0],\n"
    "            'yras': [0,0,-1], 'zras': [0,1,0], 'cras': [1.5,-20.25,12]}\n"
    "stamp = 'created by anatomesh test'\n";

template <class E> std::string expect_error(const fs::path& path, const char* needle = "") {
  try {
    (void)read_mesh(path);
    ADD_FAILURE() << "no error for " << path;
  } catch (const E& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("'" + path.string() + "'"), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    EXPECT_NE(msg.find(needle), std::string::npos) << needle << " in: " << msg;
    return msg;
  } catch (const std::exception& e) {
    ADD_FAILURE() << path << ": wrong exception type: " << e.what();
  }
  return {};
}

fs::path gifti_data() {
  return test::nibabel_data_dir().parent_path().parent_path() / "gifti" / "tests" / "data";
}

} // namespace

TEST(FreeSurferSurface, NibabelTetrahedronWithVolumeInfo) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel absent";
  const auto dir = test::scratch_dir("fs_nibabel");
  const fs::path path = dir / "lh.white";
  const std::string coords =
      python(dir, std::string(kTetrahedron) +
                      "f.write_geometry(sys.argv[0].replace('script.py', 'lh.white'), c, t, "
                      "create_stamp=stamp, volume_info=vi([2,0,20]))\n"
                      "v, _ = f.read_geometry(sys.argv[0].replace('script.py', 'lh.white'))\n"
                      "print(' '.join(repr(float(x)) for x in v.ravel()))\n");
  ASSERT_EQ(fs::file_size(path), 308u);
  const auto ref = numbers(coords); // nibabel's tkr-RAS
  ASSERT_EQ(ref.size(), 12u);
  const MeshReadResult r = read_mesh_ex(path);
  ASSERT_EQ(r.mesh.vertex_count(), 4u);
  ASSERT_EQ(r.mesh.triangle_count(), 4u);
  EXPECT_TRUE(r.coordinates_declared);
  EXPECT_EQ(r.file_coordinates, CoordinateSystem::RAS);
  EXPECT_NE(r.source_space.find("scanner RAS"), std::string::npos) << r.source_space;
  EXPECT_NE(r.source_space.find("1.5,-20.25,12"), std::string::npos) << r.source_space;
  // Vertex 1: tkr (10, 0, 0) -> scanner (11.5, -20.25, 12) -> LPS (-11.5, 20.25, 12).
  EXPECT_NEAR(r.mesh.points[1].x(), -11.5, 1e-12);
  EXPECT_NEAR(r.mesh.points[1].y(), 20.25, 1e-12);
  EXPECT_NEAR(r.mesh.points[1].z(), 12.0, 1e-12);
  const Vec3d cras(1.5, -20.25, 12);
  for (std::size_t i = 0; i < 4; ++i) {
    const Vec3d scanner = Vec3d(ref[3 * i], ref[3 * i + 1], ref[3 * i + 2]) + cras;
    EXPECT_EQ(r.mesh.points[i], Vec3d(-scanner.x(), -scanner.y(), scanner.z())) << i;
  }
  EXPECT_EQ(r.mesh.triangles[0], (std::array<std::int32_t, 3>{0, 2, 1}));
  // The outward order stays outward (tkr -> scanner is a shift, RAS -> LPS a rotation).
  EXPECT_NEAR(mesh_volume(r.mesh), 1000.0 / 6.0, 1e-9);
}

TEST(FreeSurferSurface, HeadsAndNoFooter) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel absent";
  const auto dir = test::scratch_dir("fs_heads");
  python(dir,
         std::string(kTetrahedron) +
             "import warnings; warnings.simplefilter('ignore')\n"
             "d = sys.argv[0].replace('script.py', '')\n"
             "f.write_geometry(d + 'rh.pial', c, t, create_stamp=stamp, volume_info=vi([2,1,20]))\n"
             "f.write_geometry(d + 'plain.white', c, t, create_stamp=stamp)\n"
             "f.write_geometry(d + 'surface_no_ext', c, t, create_stamp=stamp, "
             "volume_info=vi([20]))\n");
  // [2, 1, 20]: useRealRAS, the points are scanner RAS already.
  const auto real = read_mesh_ex(dir / "rh.pial");
  EXPECT_EQ(real.mesh.points[1], Vec3d(-10, 0, 0));
  EXPECT_NE(real.source_space.find("scanner RAS"), std::string::npos) << real.source_space;
  EXPECT_NE(real.source_space.find("useRealRAS"), std::string::npos) << real.source_space;
  // No footer: tkr-RAS, said so.
  const auto plain = read_mesh_ex(dir / "plain.white");
  EXPECT_EQ(plain.mesh.points[1], Vec3d(-10, 0, 0));
  EXPECT_NE(plain.source_space.find("tkr-RAS"), std::string::npos) << plain.source_space;
  // Head [20] alone, and a name without extension: found by its magic, c_ras applied.
  ASSERT_TRUE(is_mesh_path(dir / "surface_no_ext"));
  const auto bare = read_mesh_ex(dir / "surface_no_ext");
  EXPECT_NEAR(bare.mesh.points[1].x(), -11.5, 1e-12);
  EXPECT_NEAR(bare.mesh.points[1].y(), 20.25, 1e-12);
}

TEST(FreeSurferSurface, BadFiles) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel absent";
  const auto dir = test::scratch_dir("fs_bad");
  python(dir, std::string(kTetrahedron) +
                  "f.write_geometry(sys.argv[0].replace('script.py', 'lh.white'), c, t, "
                  "create_stamp=stamp)\n");
  const std::string ok = file_bytes(dir / "lh.white");
  const std::size_t faces_start = 3 + 27 + 8 + 48;
  ASSERT_EQ(ok.size(), faces_start + 48);
  write_bytes(dir / "lh.cut", ok.substr(0, faces_start + 30));
  expect_error<FormatError>(dir / "lh.cut", "truncated FreeSurfer surface");
  std::string quad = ok;
  quad[2] = '\xff';
  write_bytes(dir / "lh.quad", quad);
  expect_error<FormatError>(dir / "lh.quad", "FF FF FF");
  std::string index = ok;
  index[faces_start + 3] = 9; // first face's first index = 9
  write_bytes(dir / "lh.index", index);
  expect_error<TopologyError>(dir / "lh.index", "outside [0, 3]");
  std::string counts = ok;
  counts.replace(3 + 27, 4, std::string("\x7f\xff\xff\xff", 4));
  write_bytes(dir / "rh.counts", counts);
  expect_error<FormatError>(dir / "rh.counts", "2147483647 vertices");
  // A valid footer with a broken field names it.
  write_bytes(dir / "lh.footer",
              ok + std::string("\0\0\0\x14", 4) + "valid = 1\nvolume = 256 x 256\n");
  expect_error<FormatError>(dir / "lh.footer", "'volume'");
}

TEST(Gifti, NibabelTestFiles) {
  const fs::path data = gifti_data();
  if (!fs::exists(data / "ascii.gii")) GTEST_SKIP() << "nibabel's GIFTI test data absent: " << data;
  const auto ascii = read_mesh_ex(data / "ascii.gii");
  ASSERT_EQ(ascii.mesh.vertex_count(), 3u);
  ASSERT_EQ(ascii.mesh.triangle_count(), 1u);
  EXPECT_EQ(ascii.file_coordinates, CoordinateSystem::RAS);
  // p0 (-16.072010, -66.187515, 21.266994) RAS in its space -> LPS.
  EXPECT_NEAR(ascii.mesh.points[0].x(), 16.072010, 1e-5);
  EXPECT_NEAR(ascii.mesh.points[0].y(), 66.187515, 1e-5);
  EXPECT_NEAR(ascii.mesh.points[0].z(), 21.266994, 1e-5);
  EXPECT_NE(ascii.source_space.find("NIFTI_XFORM_TALAIRACH"), std::string::npos)
      << ascii.source_space;

  // base64bin.gii (legacy encoding names) holds 10 points and 10 triangles whose indices (6402,
  // 17923, ...) lie outside the 10 points: refused naming the index; its points read alone.
  expect_error<TopologyError>(data / "base64bin.gii", "vertex index 6402 outside [0, 9]");
  const auto dir = test::scratch_dir("gifti_nibabel");
  std::string b64 = file_bytes(data / "base64bin.gii");
  const auto tri_at = b64.find("<DataArray Intent=\"NIFTI_INTENT_TRIANGLE\"");
  ASSERT_NE(tri_at, std::string::npos);
  b64.erase(tri_at, b64.find("</DataArray>", tri_at) + 12 - tri_at);
  write_bytes(dir / "base64bin_points.gii", b64);
  EXPECT_EQ(read_mesh(dir / "base64bin_points.gii").vertex_count(), 10u);
  const auto ext = read_mesh_ex(data / "external.gii");
  EXPECT_EQ(ext.mesh.vertex_count(), 8u);
  EXPECT_EQ(ext.mesh.triangle_count(), 12u);
  expect_error<FormatError>(data / "gzipbase64.gii", "NIFTI_INTENT_POINTSET");

  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel absent (values not compared)";
  for (const fs::path& file :
       {data / "ascii.gii", dir / "base64bin_points.gii", data / "external.gii"}) {
    const std::string name = file.filename().string();
    const auto ref = numbers(python(
        dir, "import nibabel as nib, numpy as np, warnings\nwarnings.simplefilter('ignore')\n"
             "g = nib.load('" +
                 (data / "base64bin.gii").string() + "' if 'base64' in '" + name + "' else '" +
                 file.string() +
                 "')\n"
                 "p = g.agg_data('pointset')\n"
                 "t = g.agg_data('triangle') if 'base64' not in '" +
                 name +
                 "' else []\n"
                 "print(' '.join(repr(float(x)) for x in np.ravel(p)))\n"
                 "print(' '.join(str(int(x)) for x in np.ravel(t)))\n"));
    const auto r = read_mesh_ex(file);
    const std::size_t nv = r.mesh.vertex_count(), nt = r.mesh.triangle_count();
    ASSERT_EQ(ref.size(), 3 * nv + 3 * nt) << name;
    for (std::size_t i = 0; i < nv; ++i) {
      EXPECT_EQ(r.mesh.points[i].x(), -ref[3 * i]) << name << " " << i;
      EXPECT_EQ(r.mesh.points[i].y(), -ref[3 * i + 1]) << name << " " << i;
      EXPECT_EQ(r.mesh.points[i].z(), ref[3 * i + 2]) << name << " " << i;
    }
    for (std::size_t t = 0; t < nt; ++t)
      for (std::size_t k = 0; k < 3; ++k)
        EXPECT_EQ(r.mesh.triangles[t][k], static_cast<std::int32_t>(ref[3 * nv + 3 * t + k]))
            << name;
  }
}

namespace {

std::string base64(const std::string& in) {
  static const char* a = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const auto v = (std::uint32_t(std::uint8_t(in[i])) << 16) |
                   (std::uint32_t(std::uint8_t(in[i + 1])) << 8) | std::uint8_t(in[i + 2]);
    for (int k = 3; k >= 0; --k)
      out += a[(v >> (6 * k)) & 63];
  }
  if (i < in.size()) {
    std::uint32_t v = std::uint32_t(std::uint8_t(in[i])) << 16;
    if (i + 1 < in.size()) v |= std::uint32_t(std::uint8_t(in[i + 1])) << 8;
    out += a[(v >> 18) & 63];
    out += a[(v >> 12) & 63];
    out += i + 1 < in.size() ? a[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

template <class T> std::string big_endian(const std::vector<T>& v) {
  std::string s;
  for (const T x : v) {
    char b[sizeof(T)];
    std::memcpy(b, &x, sizeof(T));
    if (std::endian::native == std::endian::little)
      for (std::size_t k = 0; k < sizeof(T) / 2; ++k)
        std::swap(b[k], b[sizeof(T) - 1 - k]);
    s.append(b, sizeof(T));
  }
  return s;
}

std::string gifti(const std::string& points_attrs, const std::string& points_data,
                  const std::string& matrix, const std::string& tri_attrs,
                  const std::string& tri_data) {
  return "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<!DOCTYPE GIFTI SYSTEM \"gifti.dtd\">\n"
         "<GIFTI Version=\"1.0\" NumberOfDataArrays=\"2\"><!-- built by the test -->\n"
         "<DataArray Intent=\"NIFTI_INTENT_POINTSET\" " +
         points_attrs + ">" + matrix + "<Data>" + points_data +
         "</Data></DataArray>\n<DataArray Intent=\"NIFTI_INTENT_TRIANGLE\" " + tri_attrs +
         "><Data>" + tri_data + "</Data></DataArray>\n</GIFTI>\n";
}

} // namespace

TEST(Gifti, BigEndianColumnMajorTransformed) {
  // Points (0,0,0), (10,0,0), (0,20,0) stored column-major big-endian float64; a transform
  // scaling x by 2 and shifting z by 5; triangles as big-endian uint16... (INT32 here).
  const auto dir = test::scratch_dir("gifti_variants");
  const std::vector<double> cols = {0, 10, 0, /* y */ 0, 0, 20, /* z */ 0, 0, 0};
  const std::string attrs =
      "DataType=\"NIFTI_TYPE_FLOAT64\" ArrayIndexingOrder=\"ColumnMajorOrder\" "
      "Dimensionality=\"2\" Dim0=\"3\" Dim1=\"3\" Encoding=\"Base64Binary\" "
      "Endian=\"BigEndian\"";
  const std::string matrix =
      "<CoordinateSystemTransformMatrix><DataSpace><![CDATA[NIFTI_XFORM_UNKNOWN]]></DataSpace>"
      "<TransformedSpace><![CDATA[NIFTI_XFORM_SCANNER_ANAT]]></TransformedSpace><MatrixData>"
      "2 0 0 0  0 1 0 0  0 0 1 5  0 0 0 1</MatrixData></CoordinateSystemTransformMatrix>";
  const std::string tri_attrs =
      "DataType=\"NIFTI_TYPE_INT32\" ArrayIndexingOrder=\"RowMajorOrder\" "
      "Dimensionality=\"2\" Dim0=\"1\" Dim1=\"3\" Encoding=\"Base64Binary\" "
      "Endian=\"GIFTI_ENDIAN_BIG\"";
  const std::string tri = base64(big_endian<std::int32_t>({0, 1, 2}));
  write_bytes(dir / "v.surf.gii", gifti(attrs, base64(big_endian(cols)), matrix, tri_attrs, tri));
  const auto r = read_mesh_ex(dir / "v.surf.gii");
  ASSERT_EQ(r.mesh.vertex_count(), 3u);
  // RAS (2·x, y, z + 5) -> LPS.
  EXPECT_EQ(r.mesh.points[1], Vec3d(-20, 0, 5));
  EXPECT_EQ(r.mesh.points[2], Vec3d(0, -20, 5));
  EXPECT_NE(r.source_space.find("NIFTI_XFORM_SCANNER_ANAT"), std::string::npos) << r.source_space;
  EXPECT_NEAR(mesh_area(r.mesh), 200.0, 1e-12);

  // Bad variants, each named.
  auto bad = [&](const std::string& file, const std::string& text, const char* needle) {
    write_bytes(dir / file, text);
    expect_error<FormatError>(dir / file, needle);
  };
  bad("short.gii", gifti(attrs, base64(big_endian(cols)).substr(0, 40), matrix, tri_attrs, tri),
      "72");
  std::string huge = attrs;
  huge.replace(huge.find("Dim0=\"3\""), 8, "Dim0=\"2147483648\"");
  bad("huge.gii", gifti(huge, "AAAA", matrix, tri_attrs, tri), "Dim0");
  std::string enc = attrs;
  enc.replace(enc.find("Base64Binary"), 12, "Uuencoded");
  bad("enc.gii", gifti(enc, "AAAA", matrix, tri_attrs, tri), "Encoding");
  std::string singular = matrix;
  singular.replace(singular.find("2 0 0 0"), 7, "0 0 0 0");
  bad("singular.gii", gifti(attrs, base64(big_endian(cols)), singular, tri_attrs, tri), "singular");
  bad("xml.gii", gifti(attrs, base64(big_endian(cols)), matrix, tri_attrs, tri).substr(0, 300),
      "GIFTI XML");
  std::string ext = attrs;
  ext.replace(ext.find("Encoding=\"Base64Binary\""), 23,
              "Encoding=\"ExternalFileBinary\" ExternalFileName=\"../secret.dat\"");
  bad("dotdot.gii", gifti(ext, "", matrix, tri_attrs, tri), "..");
  ext = attrs;
  ext.replace(ext.find("Encoding=\"Base64Binary\""), 23,
              "Encoding=\"ExternalFileBinary\" ExternalFileName=\"/etc/hostname\"");
  bad("absolute.gii", gifti(ext, "", matrix, tri_attrs, tri), "absolute");
  const std::string tri_bad = base64(big_endian<std::int32_t>({0, 1, 3}));
  write_bytes(dir / "index.gii",
              gifti(attrs, base64(big_endian(cols)), matrix, tri_attrs, tri_bad));
  expect_error<TopologyError>(dir / "index.gii", "outside [0, 2]");
}

TEST(Gifti, NibabelGzipPointsetWithTransform) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel absent";
  const auto dir = test::scratch_dir("gifti_gzip");
  const auto ref = numbers(python(
      dir,
      "import nibabel as nib, numpy as np, sys\n"
      "from nibabel.gifti import GiftiImage, GiftiDataArray, GiftiCoordSystem\n"
      "p = np.array([[0,0,0],[10,0,0],[0,10,0],[0,0,10]], np.float32)\n"
      "t = np.array([[0,2,1],[0,1,3],[0,3,2],[1,2,3]], np.int32)\n"
      "cs = GiftiCoordSystem(0, 3, np.array([[1,0,0,7],[0,1,0,0],[0,0,1,0],[0,0,0,1]], float))\n"
      "a = GiftiDataArray(p, intent='NIFTI_INTENT_POINTSET', encoding='GIFTI_ENCODING_B64GZ', "
      "coordsys=cs)\n"
      "b = GiftiDataArray(t, intent='NIFTI_INTENT_TRIANGLE', encoding='GIFTI_ENCODING_B64GZ')\n"
      "nib.save(GiftiImage(darrays=[a, b]), sys.argv[0].replace('script.py', 'tet.surf.gii'))\n"
      "print(' '.join(repr(float(x)) for x in (p + [7, 0, 0]).ravel()))\n"));
  ASSERT_EQ(ref.size(), 12u);
  EXPECT_NE(file_bytes(dir / "tet.surf.gii").find("GZipBase64Binary"), std::string::npos);
  const auto r = read_mesh_ex(dir / "tet.surf.gii");
  ASSERT_EQ(r.mesh.vertex_count(), 4u);
  ASSERT_EQ(r.mesh.triangle_count(), 4u);
  for (std::size_t i = 0; i < 4; ++i)
    EXPECT_EQ(r.mesh.points[i], Vec3d(-ref[3 * i], -ref[3 * i + 1], ref[3 * i + 2])) << i;
}

TEST(SurfaceFormatsCli, InfoAndConvertFreeSurfer) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel absent";
  if (!fs::exists(test::cli_path())) GTEST_SKIP() << "CLI not built: " << test::cli_path();
  const auto dir = test::scratch_dir("fs_cli");
  python(dir, std::string(kTetrahedron) +
                  "f.write_geometry(sys.argv[0].replace('script.py', 'lh.white'), c, t, "
                  "create_stamp=stamp, volume_info=vi([2,0,20]))\n");
  const std::string in = "'" + (dir / "lh.white").string() + "'";
  const auto info = test::run_cli("info --json " + in);
  ASSERT_EQ(info.exit_code, 0) << info.err;
  EXPECT_NE(info.out.find("\"triangles\":4"), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("\"file_coordinate_system\":\"RAS\""), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("-11.5"), std::string::npos) << info.out; // min x in LPS
  EXPECT_NE(info.out.find("\"source_space\":\"FreeSurfer scanner RAS"), std::string::npos)
      << info.out;
  const std::string out = (dir / "out.vtp").string();
  const auto conv = test::run_cli("convert " + in + " '" + out + "'");
  ASSERT_EQ(conv.exit_code, 0) << conv.err;
  // The sidecar says which space the points were read in.
  EXPECT_NE(file_bytes(out + ".json").find("FreeSurfer scanner RAS"), std::string::npos);
  const MeshReadResult back = read_mesh_ex(out);
  EXPECT_EQ(back.file_coordinates, CoordinateSystem::LPS);
  EXPECT_NEAR(back.mesh.points[1].x(), -11.5, 1e-6);
  EXPECT_NEAR(back.mesh.points[1].y(), 20.25, 1e-6);
  // Writing FreeSurfer is refused naming the file, and nothing is written.
  const auto refuse = test::run_cli("convert '" + out + "' '" + (dir / "rh.pial").string() + "'");
  EXPECT_EQ(refuse.exit_code, 1) << refuse.err;
  EXPECT_NE(refuse.err.find("rh.pial"), std::string::npos) << refuse.err;
  EXPECT_FALSE(fs::exists(dir / "rh.pial"));
}
