// FreeSurfer MGH/MGZ (read and write) and INRIMAGE (read): headers built byte by byte in the
// tests from the format descriptions, nibabel's test.mgz, files written by nibabel from arrays
// and affines built here, our files read back by nibabel, and every refusal.
#include "anatomesh/core/error.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"
#include "io/detail/gzip_reader.hpp"
#include "io/detail/inr.hpp"
#include "io/detail/mgh.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#if __has_include(<CGAL/ImageIO.h>)
// CGAL's own INRIMAGE writer and reader as the reference (header-only; uncompressed, as no
// CGAL_USE_ZLIB is defined here).
#include <CGAL/ImageIO.h>
#define ANATOMESH_TEST_HAVE_CGAL 1
#endif

#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

using namespace anatomesh;
namespace fs = std::filesystem;
using Bytes = std::vector<std::byte>;

namespace {

// ---------------------------------------------------------------- byte builders

/// Appends big-endian (MGH) or native values.
struct Buf {
  Bytes b;
  template <class T> Buf& be(T v) {
    std::array<std::byte, sizeof(T)> x;
    std::memcpy(x.data(), &v, sizeof(T));
    if constexpr (std::endian::native == std::endian::little) std::reverse(x.begin(), x.end());
    b.insert(b.end(), x.begin(), x.end());
    return *this;
  }
  Buf& i32(std::int32_t v) { return be(v); }
  Buf& i16(std::int16_t v) { return be(v); }
  Buf& i64(std::int64_t v) { return be(v); }
  Buf& f32(float v) { return be(v); }
  Buf& text(const std::string& s) {
    for (char c : s) b.push_back(static_cast<std::byte>(c));
    return *this;
  }
  Buf& zeros(std::size_t n) {
    b.insert(b.end(), n, std::byte{0});
    return *this;
  }
};

struct MghSpec {
  std::array<std::int32_t, 4> dims{4, 4, 4, 1};
  std::int32_t type = 0;
  std::int16_t flag = 1;
  std::array<float, 3> size{1, 1, 1};
  std::array<std::array<float, 3>, 3> mdc{{{-1, 0, 0}, {0, 0, -1}, {0, 1, 0}}}; // columns x, y, z
  std::array<float, 3> c_ras{0, 0, 0};
};

/// The 284-byte header as FreeSurfer's mghWrite lays it out.
Buf mgh_header(const MghSpec& s) {
  Buf b;
  b.i32(1);
  for (auto d : s.dims) b.i32(d);
  b.i32(s.type).i32(0).i16(s.flag);
  for (float v : s.size) b.f32(v);
  for (const auto& col : s.mdc)
    for (float v : col) b.f32(v);
  for (float v : s.c_ras) b.f32(v);
  b.zeros(284 - b.b.size());
  return b;
}

std::size_t mgh_elem(std::int32_t type) { return type == 0 ? 1 : type == 4 ? 2 : 4; }

/// Header + zero samples (+ optionally the 20-byte footer).
Buf mgh_file(const MghSpec& s, bool footer = true) {
  Buf b = mgh_header(s);
  const std::size_t n = static_cast<std::size_t>(s.dims[0]) * s.dims[1] * s.dims[2] * s.dims[3];
  b.zeros(n * mgh_elem(s.type));
  if (footer) b.f32(0).f32(0).f32(0).f32(0).f32(0);
  return b;
}

void write_bytes(const fs::path& p, const Bytes& b) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

void write_gz(const fs::path& p, const Bytes& b) {
  detail::GzipWriter w(p.string(), p.string());
  w.write(b.data(), b.size());
  w.close();
}

Bytes slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::string s((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  Bytes b(s.size());
  std::memcpy(b.data(), s.data(), s.size());
  return b;
}

Bytes gunzip(const Bytes& packed) {
  detail::GzipReader z(packed, "test");
  Bytes out;
  z.read(out, std::size_t{1} << 30);
  EXPECT_TRUE(z.finished());
  return out;
}

template <class F> std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no error)";
}

const Vec3d k_flip(-1, -1, 1);

// ---------------------------------------------------------------- Python / nibabel

const char* k_python = "/usr/bin/python3";

bool have_nibabel() {
  static const bool ok = [] {
    if (!fs::exists(k_python)) return false;
    const std::string cmd = std::string(k_python) + " -c 'import nibabel' >/dev/null 2>&1";
    return std::system(cmd.c_str()) == 0;
  }();
  return ok;
}

/// Runs a Python script (written to `dir`) with arguments; returns its stdout.
std::string run_python(const fs::path& dir, const std::string& script, const std::string& args) {
  const fs::path py = dir / "script.py", out = dir / "py.out";
  std::ofstream(py) << script;
  const std::string cmd = std::string(k_python) + " '" + py.string() + "' " + args + " >'" +
                          out.string() + "' 2>&1";
  const int rc = std::system(cmd.c_str());
  std::ifstream in(out);
  std::stringstream s;
  s << in.rdbuf();
  EXPECT_EQ(rc, 0) << s.str();
  return s.str();
}

std::string json_matrix(const Mat4d& m) {
  std::ostringstream s;
  s.precision(17);
  s << "[";
  for (int r = 0; r < 4; ++r) {
    s << (r ? ",[" : "[");
    for (int c = 0; c < 4; ++c) s << (c ? "," : "") << m(r, c);
    s << "]";
  }
  s << "]";
  return s.str();
}

Mat4d lps_to_ras(const Mat4d& lps) {
  Mat4d f = Mat4d::Identity();
  f(0, 0) = -1;
  f(1, 1) = -1;
  return f * lps;
}

/// Sample n of the test pattern, in double before the cast to the pixel type (as numpy does).
double pattern(std::int64_t n, bool is_float, bool is_signed) {
  const double v = static_cast<double>((n * 37) % 251);
  if (is_float) return v * 0.37 - 20.0;
  return is_signed ? v - 100.0 : v;
}

Mat3d oblique() { return Eigen::AngleAxisd(0.5, Vec3d(1, 2, 3).normalized()).toRotationMatrix(); }

ImageGeometry oblique_geometry(int dim, bool left_handed) {
  ImageGeometry g;
  g.dimension = dim;
  g.size = {7, 5, 4, dim == 4 ? 3 : 1};
  g.spacing = {0.7, 1.3, 2.9};
  g.origin = {-12.3, 7.25, 3.1};
  g.direction = oblique();
  if (left_handed) g.direction.col(2) *= -1;
  g.time_step = 0.75;
  return g;
}

template <class T> Image<T> pattern_image(const ImageGeometry& g) {
  Image<T> im(g);
  for (std::int64_t n = 0; n < im.count(); ++n)
    im[n] = static_cast<T>(pattern(n, std::is_floating_point_v<T>, std::is_signed_v<T>));
  im[0] = std::numeric_limits<T>::lowest();
  im[1] = std::numeric_limits<T>::max();
  return im;
}

void expect_geometry(const ImageGeometry& a, const ImageGeometry& b, double tol, const std::string& what) {
  EXPECT_EQ(a.dimension, b.dimension) << what;
  EXPECT_EQ(a.size, b.size) << what;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(a.spacing[i], b.spacing[i], tol) << what << " spacing " << i;
    EXPECT_NEAR(a.origin[i], b.origin[i], tol * 10) << what << " origin " << i;
  }
  EXPECT_LE((a.direction - b.direction).cwiseAbs().maxCoeff(), tol) << what << " direction";
  if (a.dimension == 4) {
    EXPECT_NEAR(a.time_step, b.time_step, tol) << what;
  }
}

} // namespace

// ================================================================ MGH: headers built here

// Tests A2 (1): conformed 256³, LIA, 1 mm, c_ras (1.5, −20.25, 12.0).
TEST(MghHeader, WorkedExampleConformed256) {
  MghSpec s;
  s.dims = {256, 256, 256, 1};
  s.mdc = {{{-1, 0, 0}, {0, 0, -1}, {0, 1, 0}}};
  s.c_ras = {1.5f, -20.25f, 12.0f};
  const Buf file = mgh_file(s);
  const detail::MghFile m = detail::parse_mgh(file.b, "conformed.mgh");
  Mat4d expect;
  expect << -1, 0, 0, 129.5, 0, 0, 1, -148.25, 0, -1, 0, 140, 0, 0, 0, 1;
  EXPECT_LE((m.header.vox2ras() - expect).cwiseAbs().maxCoeff(), 1e-9);
  Mat4d tkr;
  tkr << -1, 0, 0, 128, 0, 0, 1, -128, 0, -1, 0, 128, 0, 0, 0, 1;
  EXPECT_LE((m.header.vox2ras_tkr() - tkr).cwiseAbs().maxCoeff(), 1e-9);
  // scanner = tkr + c_ras for conformed volumes
  EXPECT_LE((m.header.vox2ras().col(3).head<3>() - tkr.col(3).head<3>() - Vec3d(1.5, -20.25, 12.0))
                .cwiseAbs().maxCoeff(), 1e-9);
  const Vec4d at_half = m.header.vox2ras() * Vec4d(128, 128, 128, 1);
  EXPECT_LE((at_half.head<3>() - Vec3d(1.5, -20.25, 12.0)).cwiseAbs().maxCoeff(), 1e-9);
  const Vec4d at_centre = m.header.vox2ras() * Vec4d(127.5, 127.5, 127.5, 1);
  EXPECT_LE((at_centre.head<3>() - Vec3d(2.0, -20.75, 12.5)).cwiseAbs().maxCoeff(), 1e-9);
  // LPS geometry: LPS = diag(−1, −1, 1)·RAS
  const ImageGeometry& g = geometry(m.image);
  EXPECT_EQ(g.dimension, 3);
  EXPECT_EQ(g.size, (std::array<std::int64_t, 4>{256, 256, 256, 1}));
  EXPECT_LE((g.origin - Vec3d(-129.5, 148.25, 140)).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LE((g.spacing - Vec3d(1, 1, 1)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE((g.index_to_world(Vec3d(127.5, 127.5, 127.5)) - k_flip.cwiseProduct(Vec3d(2.0, -20.75, 12.5)))
                .cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LE((g.index_to_world_4x4() - [&] {
              Mat4d f = Mat4d::Identity();
              f(0, 0) = f(1, 1) = -1;
              return Mat4d(f * expect);
            }()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_EQ(pixel_type(m.image), PixelType::u8);
  EXPECT_TRUE(m.warnings.empty());
}

// Tests A2 (3): goodRASFlag 0 → FreeSurfer's coronal (LIA) default and a warning; the bytes
// 30–89 are not read (NaN there is no error).
TEST(MghHeader, GoodRasFlagZeroIsFreeSurferLia) {
  MghSpec s;
  s.dims = {4, 4, 4, 1};
  s.flag = 0;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  s.size = {nan, 7, 0};
  s.mdc = {{{nan, 5, 5}, {5, 5, 5}, {5, 5, 5}}};
  s.c_ras = {100, nan, 3};
  const Buf file = mgh_file(s);
  const detail::MghFile m = detail::parse_mgh(file.b, "noras.mgh");
  Mat4d fs_lia; // FreeSurfer; nibabel would give [[−1,0,0,2],[0,0,−1,2],[0,1,0,−2]]
  fs_lia << -1, 0, 0, 2, 0, 0, 1, -2, 0, -1, 0, 2, 0, 0, 0, 1;
  EXPECT_LE((m.header.vox2ras() - fs_lia).cwiseAbs().maxCoeff(), 1e-12);
  ASSERT_EQ(m.warnings.size(), 1u);
  EXPECT_NE(m.warnings[0].find("goodRASFlag = 0"), std::string::npos) << m.warnings[0];
  EXPECT_LE((geometry(m.image).index_to_world_4x4() - [&] {
              Mat4d f = Mat4d::Identity();
              f(0, 0) = f(1, 1) = -1;
              return Mat4d(f * fs_lia);
            }()).cwiseAbs().maxCoeff(), 1e-12);

  // Through read_image_ex: the warning reaches the result.
  const auto dir = test::scratch_dir("mgh_noras");
  write_bytes(dir / "noras.mgh", file.b);
  const ImageReadResult r = read_image_ex(dir / "noras.mgh");
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("LIA"), std::string::npos);
  // A negative flag is "no RAS" too
  s.flag = -1;
  EXPECT_EQ(detail::parse_mgh(mgh_file(s).b, "neg.mgh").warnings.size(), 1u);
}

// Tests A2 (4): a tag claiming more bytes than remain → volume read, tags dropped; short data →
// FormatError.
TEST(MghFooter, DamagedTagsAreDroppedShortDataIsRefused) {
  MghSpec s;
  s.dims = {3, 2, 2, 1};
  s.type = 4;
  s.mdc = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  Buf b = mgh_header(s);
  for (int n = 0; n < 12; ++n) b.i16(static_cast<std::int16_t>(n * 100 - 300));
  b.f32(2.5f).f32(0.1f).f32(3.0f).f32(4.0f).f32(256.0f);
  const std::size_t good_tag = b.b.size();
  b.i32(3).i64(5).text("hello");           // CMDLINE, complete
  b.i32(5).i64(1000).text("short payload"); // COLORTABLE claiming 1000 bytes
  detail::MghFile m = detail::parse_mgh(b.b, "tags.mgh");
  const auto& im = std::get<Image<std::int16_t>>(m.image);
  for (int n = 0; n < 12; ++n) EXPECT_EQ(im[n], n * 100 - 300);
  EXPECT_TRUE(m.footer.present);
  EXPECT_EQ(m.footer.tr_ms, 2.5);
  EXPECT_NEAR(m.footer.flip_angle, 0.1, 1e-7);
  EXPECT_EQ(m.footer.te_ms, 3.0);
  EXPECT_EQ(m.footer.ti_ms, 4.0);
  EXPECT_EQ(m.footer.fov, 256.0);
  ASSERT_EQ(m.footer.tags.size(), 1u);
  EXPECT_EQ(m.footer.tags[0].id, 3);
  EXPECT_EQ(m.footer.tags[0].offset, good_tag + 12);
  EXPECT_EQ(m.footer.tags[0].length, 5u);
  ASSERT_EQ(m.warnings.size(), 1u);
  EXPECT_NE(m.warnings[0].find("claims 1000 bytes"), std::string::npos) << m.warnings[0];

  // Only the bad tag: no tags at all, the volume intact.
  Buf only = mgh_header(s);
  only.zeros(24).f32(0).f32(0).f32(0).f32(0).f32(0).i32(41).i64(1 << 30);
  m = detail::parse_mgh(only.b, "tag_beyond.mgh");
  EXPECT_TRUE(m.footer.tags.empty());
  EXPECT_EQ(m.warnings.size(), 1u);
  EXPECT_EQ(std::get<Image<std::int16_t>>(m.image).count(), 12);
  // An unknown id, an old tag without length, a negative length, a cut footer: volume kept.
  for (const auto& tail : {Buf().i32(999).i64(4), Buf().i32(20).i32(7), Buf().i32(3).i64(-5),
                           Buf().i32(30).i16(1)}) {
    Buf f = mgh_header(s);
    f.zeros(24).f32(1).f32(0).f32(0).f32(0).f32(0);
    f.b.insert(f.b.end(), tail.b.begin(), tail.b.end());
    m = detail::parse_mgh(f.b, "odd_tag.mgh");
    EXPECT_TRUE(m.footer.tags.empty());
    EXPECT_EQ(m.warnings.size(), 1u);
    EXPECT_EQ(m.footer.tr_ms, 1.0);
  }
  Buf cut = mgh_header(s);
  cut.zeros(24).f32(1).f32(2);
  m = detail::parse_mgh(cut.b, "cut_footer.mgh");
  EXPECT_FALSE(m.footer.present);
  EXPECT_EQ(m.warnings.size(), 1u);
  // No footer at all: fine, no warning.
  m = detail::parse_mgh(mgh_file(s, false).b, "nofooter.mgh");
  EXPECT_TRUE(m.warnings.empty());

  // Short data.
  Bytes shorter = mgh_file(s, false).b;
  shorter.pop_back();
  const std::string e = error_of([&] { detail::parse_mgh(shorter, "short.mgh"); });
  EXPECT_NE(e.find("'short.mgh': truncated MGH data (23 bytes after the header, the header needs 24)"),
            std::string::npos)
      << e;
  EXPECT_THROW(detail::parse_mgh(shorter, "short.mgh"), FormatError);
  // The same through files, plain and compressed (cut inside the data).
  const auto dir = test::scratch_dir("mgh_short");
  write_bytes(dir / "short.mgh", shorter);
  EXPECT_THROW(read_image(dir / "short.mgh"), FormatError);
  write_gz(dir / "full.mgz", b.b);
  Bytes packed = slurp(dir / "full.mgz");
  EXPECT_EQ(std::get<Image<std::int16_t>>(read_image(dir / "full.mgz"))[11], 800);
  packed.resize(packed.size() / 2);
  write_bytes(dir / "cut.mgz", packed);
  const std::string ez = error_of([&] { read_image(dir / "cut.mgz"); });
  EXPECT_NE(ez.find("cut.mgz"), std::string::npos) << ez;
  EXPECT_THROW(read_image(dir / "cut.mgz"), FormatError);
  // In memory (the fuzzing entry point): the same file compressed.
  EXPECT_EQ(std::get<Image<std::int16_t>>(detail::parse_mgz(slurp(dir / "full.mgz"), "m.mgz").image)[11], 800);
  EXPECT_THROW(detail::parse_mgz(packed, "cut.mgz"), FormatError);
  Bytes trunc_header = mgh_header(s).b;
  trunc_header.resize(100);
  EXPECT_THROW(detail::parse_mgh(trunc_header, "h.mgh"), FormatError);
}

// A footer of 100 MiB (a few hundred kB compressed) is inflated only up to the 64 MiB cap.
TEST(MghFooter, CompressedFooterIsCapped) {
  MghSpec s;
  s.dims = {2, 2, 1, 1};
  s.mdc = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  Buf b = mgh_header(s);
  b.text("abcd").f32(3.0f).zeros(16);
  b.i32(3).i64(4).text("ok!!");
  b.zeros(std::size_t{100} << 20);
  const auto dir = test::scratch_dir("mgh_cap");
  write_gz(dir / "bomb.mgz", b.b);
  EXPECT_LT(fs::file_size(dir / "bomb.mgz"), std::uintmax_t{1} << 20);
  const detail::MghFile m = detail::read_mgh_file(dir / "bomb.mgz", {});
  EXPECT_EQ(std::get<Image<std::uint8_t>>(m.image)[3], 'd');
  EXPECT_EQ(m.footer.tr_ms, 3.0);
  ASSERT_GE(m.footer.tags.size(), 1u);
  EXPECT_EQ(m.footer.tags[0].id, 3);
  bool capped = false;
  for (const auto& w : m.warnings) capped = capped || w.find("beyond 64 MiB") != std::string::npos;
  EXPECT_TRUE(capped);
}

// Tests A2 (5): types outside nibabel's set.
TEST(MghHeader, UnsupportedTypesAndBadFieldsAreRefused) {
  MghSpec s;
  s.dims = {2, 2, 2, 1};
  for (int type : {6, 10, 2, 5, 7, 9, -1, 11}) {
    s.type = type;
    const Bytes b = mgh_header(s).zeros(64).b;
    const std::string e = error_of([&] { detail::parse_mgh(b, "t.mgh"); });
    EXPECT_NE(e.find("unsupported MGH type " + std::to_string(type)), std::string::npos) << e;
    EXPECT_THROW(detail::parse_mgh(b, "t.mgh"), FormatError);
  }
  EXPECT_NE(error_of([&] {
              s.type = 6;
              detail::parse_mgh(mgh_header(s).b, "t.mgh");
            }).find("TENSOR"),
            std::string::npos);
  auto refuses = [&](MghSpec spec, const std::string& field) {
    const Bytes b = mgh_file(spec).b;
    const std::string e = error_of([&] { detail::parse_mgh(b, "bad.mgh"); });
    EXPECT_NE(e.find("'bad.mgh'"), std::string::npos) << e;
    EXPECT_NE(e.find(field), std::string::npos) << e;
    EXPECT_THROW(detail::parse_mgh(b, "bad.mgh"), FormatError) << field;
  };
  MghSpec ok;
  ok.dims = {2, 2, 2, 1};
  ok.mdc = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  EXPECT_NO_THROW(detail::parse_mgh(mgh_file(ok).b, "ok.mgh"));
  MghSpec t = ok;
  t.dims[1] = 0;
  refuses(t, "height = 0");
  t = ok;
  t.dims[3] = -3;
  EXPECT_THROW(detail::parse_mgh(mgh_header(t).b, "bad.mgh"), FormatError);
  t = ok;
  t.size[2] = 0;
  refuses(t, "zsize = 0");
  t = ok;
  t.size[0] = -1;
  refuses(t, "xsize = -1");
  t = ok;
  t.mdc[1][2] = std::numeric_limits<float>::infinity();
  refuses(t, "y_s = inf");
  t = ok;
  t.c_ras[1] = std::numeric_limits<float>::quiet_NaN();
  refuses(t, "c_a = nan");
  t = ok;
  t.mdc[2] = {1, 0, 0};
  refuses(t, "singular");
  t = ok;
  t.mdc[0] = {0.8f, 0.6f, 0.1f}; // not orthonormal: refused by parse_mgh, decoded by decode_mgh
  refuses(t, "not orthonormal");
  EXPECT_NO_THROW(detail::decode_mgh(mgh_file(t).b, "bad.mgh"));
  // version
  Buf v = mgh_file(ok);
  v.b[3] = std::byte{2};
  EXPECT_NE(error_of([&] { detail::parse_mgh(v.b, "v.mgh"); }).find("version = 2"), std::string::npos);
  // sizes whose product overflows, and a size over the memory limit: refused before allocating
  t = ok;
  t.dims = {2147483647, 2147483647, 2147483647, 2147483647};
  EXPECT_NE(error_of([&] { detail::parse_mgh(mgh_header(t).b, "huge.mgh"); }).find("overflow"),
            std::string::npos);
  t.dims = {1000, 1000, 1000, 1};
  t.type = 3;
  EXPECT_THROW(detail::parse_mgh(mgh_header(t).b, "big.mgh", {.max_bytes = 1000000}), InputError);
  const auto dir = test::scratch_dir("mgh_big");
  write_bytes(dir / "big.mgh", mgh_header(t).b);
  EXPECT_THROW(read_image(dir / "big.mgh", {.max_bytes = 1000000}), InputError);
  write_gz(dir / "big.mgz", mgh_header(t).b);
  EXPECT_THROW(read_image(dir / "big.mgz", {.max_bytes = 1000000}), InputError);
  // Compression is recognised by content, not by name.
  write_bytes(dir / "plain.mgz", mgh_file(ok).b);
  EXPECT_EQ(geometry(read_image(dir / "plain.mgz")).size[0], 2);
  write_gz(dir / "packed.mgh", mgh_file(ok).b);
  EXPECT_EQ(geometry(read_image(dir / "packed.mgh")).size[0], 2);
  EXPECT_NE(error_of([&] { detail::parse_mgz(mgh_file(ok).b, "plain.mgz"); }).find("not gzip"), std::string::npos);
}

// Frames > 1 → 4D, time step TR/1000 s; types 0, 1, 3 decoded big-endian.
TEST(MghHeader, FramesAreA4dImageAndEveryTypeDecodes) {
  MghSpec s;
  s.dims = {2, 1, 1, 3};
  s.type = 1;
  s.mdc = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  Buf b = mgh_header(s);
  for (std::int32_t v : {-2147483647 - 1, 2147483647, 5, -6, 70000, 0}) b.i32(v);
  b.f32(2000.0f).zeros(16);
  detail::MghFile m = detail::parse_mgh(b.b, "f.mgh");
  const auto& im = std::get<Image<std::int32_t>>(m.image);
  EXPECT_EQ(im.geometry().dimension, 4);
  EXPECT_EQ(im.geometry().size[3], 3);
  EXPECT_DOUBLE_EQ(im.geometry().time_step, 2.0);
  EXPECT_EQ(im(0, 0, 0, 0), std::numeric_limits<std::int32_t>::min());
  EXPECT_EQ(im(1, 0, 0, 0), std::numeric_limits<std::int32_t>::max());
  EXPECT_EQ(im(0, 0, 0, 2), 70000);
  s.type = 3;
  s.dims = {2, 1, 1, 1};
  b = mgh_header(s);
  b.f32(-1.5f).f32(std::numeric_limits<float>::quiet_NaN());
  m = detail::parse_mgh(b.b, "f.mgh");
  EXPECT_EQ(std::get<Image<float>>(m.image)[0], -1.5f);
  EXPECT_TRUE(std::isnan(std::get<Image<float>>(m.image)[1]));
  s.type = 0;
  b = mgh_header(s);
  b.b.push_back(std::byte{255});
  b.b.push_back(std::byte{7});
  m = detail::parse_mgh(b.b, "f.mgh");
  EXPECT_EQ(std::get<Image<std::uint8_t>>(m.image)[0], 255);
  EXPECT_EQ(std::get<Image<std::uint8_t>>(m.image)[1], 7);
}

// ================================================================ MGH: nibabel's test.mgz

// Tests A2 (2).
TEST(MghNibabel, TestMgzEveryListedValue) {
  const fs::path f = test::nibabel_data_dir() / "test.mgz";
  if (!fs::exists(f)) GTEST_SKIP() << "missing " << f << " (Debian python3-nibabel)";
  const Bytes packed = slurp(f);
  EXPECT_EQ(packed.size(), 680u);
  const Bytes file = gunzip(packed);
  EXPECT_EQ(file.size(), 23215u);
  const detail::MghFile m = detail::decode_mgh(file, f.string());
  const auto& h = m.header;
  EXPECT_EQ(h.version, 1);
  EXPECT_EQ(h.dims, (std::array<std::int32_t, 4>{3, 4, 5, 2}));
  EXPECT_EQ(h.type, 3);
  EXPECT_EQ(h.dof, 0);
  EXPECT_EQ(h.good_ras_flag, 1);
  EXPECT_EQ(h.voxel_size, (std::array<double, 3>{1, 1, 1}));
  EXPECT_EQ(h.mdc[0], (std::array<double, 3>{1, 2, 3}));
  EXPECT_EQ(h.mdc[1], (std::array<double, 3>{2, 3, 1}));
  EXPECT_EQ(h.mdc[2], (std::array<double, 3>{3, 1, 2}));
  EXPECT_EQ(h.c_ras, (std::array<double, 3>{0, 0, 0}));
  Mat4d affine;
  affine << 1, 2, 3, -13, 2, 3, 1, -11.5, 3, 1, 2, -11.5, 0, 0, 0, 1;
  EXPECT_LE((h.vox2ras() - affine).cwiseAbs().maxCoeff(), 1e-12);
  // data end at 764; footer; tags 41 (7 bytes, "UNKNOWN") and 42 (22,400 bytes) to the end
  EXPECT_EQ(284 + h.samples() * h.element_bytes(), 764u);
  EXPECT_TRUE(m.footer.present);
  EXPECT_EQ(m.footer.tr_ms, 2.0);
  EXPECT_EQ(m.footer.flip_angle, 0.0);
  EXPECT_EQ(m.footer.te_ms, 0.0);
  EXPECT_EQ(m.footer.ti_ms, 0.0);
  EXPECT_EQ(m.footer.fov, 3.0);
  ASSERT_EQ(m.footer.tags.size(), 2u);
  EXPECT_EQ(m.footer.tags[0].id, 41);
  EXPECT_EQ(m.footer.tags[0].length, 7u);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(file.data() + m.footer.tags[0].offset), 7), "UNKNOWN");
  EXPECT_EQ(m.footer.tags[1].id, 42);
  EXPECT_EQ(m.footer.tags[1].length, 22400u);
  EXPECT_EQ(m.footer.tags[1].offset + m.footer.tags[1].length, 23215u);
  EXPECT_TRUE(m.warnings.empty());
  const auto& im = std::get<Image<float>>(m.image);
  EXPECT_EQ(im.geometry().dimension, 4);
  EXPECT_NEAR(im(0, 0, 0, 0), 1.212555, 1e-6);
  EXPECT_NEAR(im(0, 0, 0, 1), 0.9657, 1e-4);
  double sum = 0, lo = 1e300, hi = -1e300;
  for (float v : im.buffer()) {
    sum += v;
    lo = std::min(lo, double(v));
    hi = std::max(hi, double(v));
  }
  EXPECT_NEAR(sum, -15.55657383496873, 1e-12);
  EXPECT_EQ(lo, -2.4256153106689453);
  EXPECT_EQ(hi, 2.472317695617676);
  // Its direction cosines are not orthonormal: read_image refuses it, naming the file.
  const std::string e = error_of([&] { read_image(f); });
  EXPECT_NE(e.find("'" + f.string() + "'"), std::string::npos) << e;
  EXPECT_NE(e.find("not orthonormal"), std::string::npos) << e;
  EXPECT_THROW(read_image(f), FormatError);
}

// An MGH written by nibabel from an array and an affine built here: every value and the
// geometry (LPS = diag(−1, −1, 1)·RAS).
TEST(MghNibabel, FilesWrittenByNibabelReadValueByValue) {
  if (!have_nibabel()) GTEST_SKIP() << "nibabel not available for " << k_python;
  const auto dir = test::scratch_dir("mgh_from_nibabel");
  const char* script = R"(
import sys, json, numpy as np, nibabel as nib
out, dtype, shape, aff = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), np.array(json.loads(sys.argv[4]))
n = int(np.prod(shape))
v = (np.arange(n, dtype=np.int64) * 37 % 251).astype(np.float64)
if dtype == 'float32': v = v * 0.37 - 20.0
elif dtype in ('int16', 'int32'): v = v - 100.0
arr = v.reshape(shape, order='F').astype(dtype)
nib.save(nib.MGHImage(arr, aff), out)
)";
  struct Case {
    std::string dtype, ext;
    PixelType pt;
    std::vector<int> shape;
  };
  const std::vector<Case> cases = {{"uint8", ".mgh", PixelType::u8, {7, 5, 4}},
                                   {"int16", ".mgz", PixelType::i16, {7, 5, 4}},
                                   {"int32", ".mgh", PixelType::i32, {3, 6, 2}},
                                   {"float32", ".mgz", PixelType::f32, {5, 4, 3, 2}}};
  for (const auto& c : cases) {
    Mat4d ras = Mat4d::Identity();
    Mat3d rot = oblique();
    if (c.dtype == "int32") rot.col(2) *= -1; // left-handed
    ras.topLeftCorner<3, 3>() = rot * Vec3d(0.7, 1.3, 2.9).asDiagonal();
    ras.topRightCorner<3, 1>() = Vec3d(-12.3, 7.25, 3.1);
    const fs::path file = dir / ("nib_" + c.dtype + c.ext);
    std::string shape = "[";
    for (std::size_t i = 0; i < c.shape.size(); ++i) shape += (i ? "," : "") + std::to_string(c.shape[i]);
    shape += "]";
    run_python(dir, script, "'" + file.string() + "' " + c.dtype + " '" + shape + "' '" + json_matrix(ras) + "'");
    const AnyImage img = read_image(file);
    ASSERT_EQ(pixel_type(img), c.pt) << c.dtype;
    const ImageGeometry& g = geometry(img);
    EXPECT_EQ(g.dimension, static_cast<int>(c.shape.size())) << c.dtype;
    for (std::size_t a = 0; a < c.shape.size(); ++a) EXPECT_EQ(g.size[a], c.shape[a]) << c.dtype;
    // float32 in the file: 1e-5 mm
    EXPECT_LE((lps_to_ras(g.index_to_world_4x4()) - ras).cwiseAbs().maxCoeff(), 1e-5) << c.dtype;
    const Image<double> d = to_double(img);
    const bool is_float = c.pt == PixelType::f32;
    const bool is_signed = c.pt != PixelType::u8;
    std::int64_t differ = 0;
    for (std::int64_t n = 0; n < d.count(); ++n) {
      double expect = pattern(n, is_float, is_signed);
      if (is_float) expect = static_cast<float>(expect);
      if (d[n] != expect) ++differ;
    }
    EXPECT_EQ(differ, 0) << c.dtype;
  }
}

// ================================================================ MGH: writing

TEST(MghWrite, RoundTripEveryTypeObliqueAnisotropic) {
  const auto dir = test::scratch_dir("mgh_rt");
  auto check = [&]<class T>(T, int dim, bool lh, const std::string& ext) {
    const ImageGeometry g = oblique_geometry(dim, lh);
    const Image<T> in = pattern_image<T>(g);
    const std::string name = "rt_" + std::string(pixel_type_name(pixel_type_of<T>())) + "_" +
                             std::to_string(dim) + (lh ? "lh" : "rh") + ext;
    ASSERT_NO_THROW(write_image(in, dir / name)) << name;
    const AnyImage back = read_image(dir / name);
    expect_geometry(geometry(back), g, 1e-6, name);
    EXPECT_NEAR(geometry(back).handedness(), lh ? -1 : 1, 1e-6) << name;
    if constexpr (std::is_same_v<T, std::uint16_t>) {
      // stored exactly as INT
      ASSERT_EQ(pixel_type(back), PixelType::i32) << name;
      const auto& b = std::get<Image<std::int32_t>>(back);
      for (std::int64_t n = 0; n < in.count(); ++n) ASSERT_EQ(b[n], static_cast<std::int32_t>(in[n])) << name;
    } else {
      ASSERT_EQ(pixel_type(back), pixel_type_of<T>()) << name;
      const auto& b = std::get<Image<T>>(back);
      EXPECT_EQ(std::memcmp(b.data(), in.data(), sizeof(T) * static_cast<std::size_t>(in.count())), 0) << name;
    }
  };
  for (const std::string ext : {".mgh", ".mgz"})
    for (bool lh : {false, true})
      for (int dim : {3, 4}) {
        check(std::uint8_t{}, dim, lh, ext);
        check(std::int16_t{}, dim, lh, ext);
        check(std::int32_t{}, dim, lh, ext);
        check(float{}, dim, lh, ext);
        check(std::uint16_t{}, dim, lh, ext);
      }
  // The encoder's header decodes to the same geometry (memory path, no files).
  const Image<float> in = pattern_image<float>(oblique_geometry(3, true));
  const detail::MghFile m = detail::parse_mgh(detail::encode_mgh(in, "mem.mgh"), "mem.mgh");
  expect_geometry(geometry(m.image), in.geometry(), 1e-6, "memory");
  // No temporary files left behind.
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().rfind(".anatomesh-tmp", 0), std::string::npos) << e.path();
}

TEST(MghWrite, RefusesWhatMghCannotHold) {
  const auto dir = test::scratch_dir("mgh_refuse");
  const Image<double> f64(oblique_geometry(3, false));
  const std::string e = error_of([&] { write_image(f64, dir / "d.mgz"); });
  EXPECT_NE(e.find("MGH cannot hold pixel type f64"), std::string::npos) << e;
  EXPECT_THROW(write_image(f64, dir / "d.mgz"), ParameterError);
  EXPECT_THROW(check_image_writable(f64, dir / "d.mgh"), ParameterError);
  ImageGeometry g2;
  g2.dimension = 2;
  g2.size = {4, 3, 1, 1};
  EXPECT_THROW(write_image(Image<float>(g2), dir / "flat.mgh"), ParameterError);
  ImageGeometry g4 = oblique_geometry(4, false);
  g4.time_origin = 2.5;
  EXPECT_NE(error_of([&] { write_image(Image<float>(g4), dir / "t.mgz"); }).find("time origin"),
            std::string::npos);
  EXPECT_NO_THROW(write_image(Image<float>(g4), dir / "t.mgz", {.allow_geometry_loss = true}));
  // an existing output needs force
  EXPECT_THROW(write_image(Image<float>(g4), dir / "t.mgz", {.allow_geometry_loss = true}), IoError);
  EXPECT_NO_THROW(write_image(Image<float>(g4), dir / "t.mgz", {.force = true, .allow_geometry_loss = true}));
  EXPECT_FALSE(fs::exists(dir / "d.mgz"));
  EXPECT_FALSE(fs::exists(dir / "flat.mgh"));
  // INRIMAGE is read only
  EXPECT_THROW(write_image(Image<float>(oblique_geometry(3, false)), dir / "x.inr"), FormatError);
  EXPECT_THROW(check_image_output_format(dir / "x.inr.gz"), FormatError);
  EXPECT_NO_THROW(check_image_output_format(dir / "x.mgz"));
  EXPECT_TRUE(is_image_path("a.MGZ") && is_image_path("a.mgh") && is_image_path("a.inr.gz") &&
              is_image_path("a.inr") && is_image_path("a.mgh.gz"));
}

// Our .mgz read by nibabel: affine and every value.
TEST(MghNibabel, OurFilesReadByNibabel) {
  if (!have_nibabel()) GTEST_SKIP() << "nibabel not available for " << k_python;
  const auto dir = test::scratch_dir("mgh_to_nibabel");
  const char* script = R"(
import sys, json, numpy as np, nibabel as nib
im = nib.load(sys.argv[1])
d = np.asanyarray(im.dataobj)
print(json.dumps({'shape': list(d.shape), 'dtype': str(d.dtype.newbyteorder('=')), 'affine': im.affine.tolist(),
                  'tr': float(im.header['tr']), 'values': [float(x) for x in d.ravel(order='F')]}))
)";
  auto check = [&](const AnyImage& img, const std::string& name, const std::string& dtype) {
    const fs::path file = dir / name;
    write_image(img, file);
    const auto j = nlohmann::json::parse(run_python(dir, script, "'" + file.string() + "'"));
    const ImageGeometry& g = geometry(img);
    ASSERT_EQ(j["shape"].size(), static_cast<std::size_t>(g.dimension)) << name;
    for (int a = 0; a < g.dimension; ++a) EXPECT_EQ(j["shape"][static_cast<std::size_t>(a)].get<std::int64_t>(), g.size[a]) << name;
    EXPECT_EQ(j["dtype"].get<std::string>(), dtype) << name;
    Mat4d aff;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) aff(r, c) = j["affine"][static_cast<std::size_t>(r)][static_cast<std::size_t>(c)].get<double>();
    EXPECT_LE((aff - lps_to_ras(g.index_to_world_4x4())).cwiseAbs().maxCoeff(), 1e-5) << name;
    if (g.dimension == 4) {
      EXPECT_NEAR(j["tr"].get<double>(), g.time_step * 1000, 1e-3) << name;
    }
    const Image<double> d = to_double(img);
    ASSERT_EQ(j["values"].size(), static_cast<std::size_t>(d.count())) << name;
    std::int64_t differ = 0;
    for (std::int64_t n = 0; n < d.count(); ++n)
      if (j["values"][static_cast<std::size_t>(n)].get<double>() != d[n]) ++differ;
    EXPECT_EQ(differ, 0) << name;
  };
  check(pattern_image<std::int16_t>(oblique_geometry(3, true)), "ours_i16.mgz", "int16");
  check(pattern_image<float>(oblique_geometry(4, false)), "ours_f32_4d.mgz", "float32");
  check(pattern_image<std::uint8_t>(oblique_geometry(3, false)), "ours_u8.mgh", "uint8");
  check(pattern_image<std::int32_t>(oblique_geometry(3, false)), "ours_i32.mgh", "int32");
}

// ================================================================ INRIMAGE

namespace {

/// CGAL's writer: keys, then '\n' padding so that "##}\n" ends on a multiple of 256.
std::string cgal_inr_header(const std::string& keys) {
  std::size_t pos = keys.size() % 256;
  std::string s = keys;
  if (pos > 252) {
    s.append(256 - pos, '\n');
    pos = 0;
  }
  s.append(252 - pos, '\n');
  return s + "##}\n";
}

Bytes inr_file(const std::string& header, const Bytes& data) {
  Bytes b(header.size());
  std::memcpy(b.data(), header.data(), header.size());
  b.insert(b.end(), data.begin(), data.end());
  return b;
}

Bytes bytes_of(std::initializer_list<int> v) {
  Bytes b;
  for (int x : v) b.push_back(static_cast<std::byte>(x));
  return b;
}

const std::string k_keys_2x2 =
    "#INRIMAGE-4#{\nXDIM=2\nYDIM=2\nZDIM=1\nVDIM=1\nTYPE=unsigned fixed\nPIXSIZE=8 bits\n"
    "SCALE=2**0\nCPU=decm\nVX=1\nVY=1\nVZ=1\n";

} // namespace

// Tests A3 (1): CGAL's header of 10×20×30 signed 16-bit, 0.5×0.5×2, TX 12.5, byte for byte.
TEST(Inr, CgalExampleHeaderByteForByte) {
  const std::string keys =
      "#INRIMAGE-4#{\nXDIM=10\nYDIM=20\nZDIM=30\nVDIM=1\nTYPE=signed fixed\nPIXSIZE=16 bits\n"
      "SCALE=2**0\nCPU=decm\nVX=0.5\nVY=0.5\nVZ=2\nTX=12.5\n";
  const std::string header = cgal_inr_header(keys);
  ASSERT_EQ(header.size(), 256u);
  EXPECT_EQ(header.substr(0, keys.size()), keys);
  EXPECT_EQ(header.substr(252), "##}\n");
  EXPECT_EQ(header.find_first_not_of('\n', keys.size()), 252u);
  Bytes data(10 * 20 * 30 * 2);
  for (std::size_t n = 0; n < 6000; ++n) {
    const auto v = static_cast<std::int16_t>(static_cast<int>(n) * 7 - 20000);
    std::memcpy(data.data() + 2 * n, &v, 2); // decm: little-endian (this test runs on one)
  }
  const Bytes file = inr_file(header, data);
  ASSERT_EQ(file.size(), 12256u);
  const detail::InrFile m = detail::parse_inr(file, "cgal.inr", {}, true);
  EXPECT_EQ(m.header.data_offset, 256u);
  EXPECT_TRUE(m.warnings.empty());
  const auto check = [&](const AnyImage& img, const std::string& what) {
    ASSERT_EQ(pixel_type(img), PixelType::i16) << what;
    const auto& im = std::get<Image<std::int16_t>>(img);
    const ImageGeometry& g = im.geometry();
    EXPECT_EQ(g.dimension, 3);
    EXPECT_EQ(g.size, (std::array<std::int64_t, 4>{10, 20, 30, 1})) << what;
    EXPECT_EQ(g.spacing, Vec3d(0.5, 0.5, 2)) << what;
    EXPECT_EQ(g.origin, Vec3d(12.5, 0, 0)) << what;
    EXPECT_EQ(g.direction, Mat3d::Identity()) << what;
    for (std::int64_t n = 0; n < 6000; ++n) ASSERT_EQ(im[n], n * 7 - 20000) << what << " " << n;
    EXPECT_EQ(im(9, 19, 29), 5999 * 7 - 20000) << what;
  };
  check(m.image, "memory");
  const auto dir = test::scratch_dir("inr_cgal");
  write_bytes(dir / "cgal.inr", file);
  write_gz(dir / "cgal.inr.gz", file);
  check(read_image(dir / "cgal.inr"), ".inr");
  check(read_image(dir / "cgal.inr.gz"), ".inr.gz");
  check(detail::parse_inr_gz(slurp(dir / "cgal.inr.gz"), "mem.inr.gz").image, "memory .inr.gz");
}

// Tests A3 (2): 256-byte, 512-byte and (lenient) unpadded headers.
TEST(Inr, PaddedAndUnpaddedHeaders) {
  const Bytes data = bytes_of({7, 8, 9, 10});
  const std::string h256 = cgal_inr_header(k_keys_2x2);
  // 512: a user comment line long enough to push the end past 256
  const std::string h512 = cgal_inr_header(k_keys_2x2 + "#" + std::string(200, 'c') + "\n");
  const std::string unpadded = k_keys_2x2 + "##}\n";
  ASSERT_EQ(h256.size(), 256u);
  ASSERT_EQ(h512.size(), 512u);
  const std::vector<std::pair<std::string, bool>> headers = {{h256, true}, {h512, true}, {unpadded, false}};
  for (const auto& [h, strict_ok] : headers) {
    const Bytes f = inr_file(h, data);
    const detail::InrFile m = detail::parse_inr(f, "p.inr");
    EXPECT_EQ(m.header.data_offset, h.size());
    const auto& im = std::get<Image<std::uint8_t>>(m.image);
    EXPECT_EQ(im(0, 0, 0), 7);
    EXPECT_EQ(im(1, 0, 0), 8);
    EXPECT_EQ(im(0, 1, 0), 9);
    EXPECT_EQ(im(1, 1, 0), 10);
    if (strict_ok) {
      EXPECT_NO_THROW(detail::parse_inr(f, "p.inr", {}, true));
    } else {
      const std::string e = error_of([&] { detail::parse_inr(f, "p.inr", {}, true); });
      EXPECT_NE(e.find("not a multiple of 256"), std::string::npos) << e;
    }
  }
  // Lines after the empty line that ends the keys are skipped (as CGAL does), comments too.
  const std::string skipped = k_keys_2x2 + "\nXDIM=99\n#comment\n##}\n";
  EXPECT_EQ(geometry(detail::parse_inr(inr_file(skipped, data), "s.inr").image).size[0], 2);
}

// Tests A3 (3): each case where CGAL returns NULL, and ours.
TEST(Inr, RefusalsAreFormatErrors) {
  const Bytes data = bytes_of({7, 8, 9, 10});
  auto refuses = [&](const std::string& header, const Bytes& d, const std::string& what) {
    const Bytes f = inr_file(header, d);
    const std::string e = error_of([&] { detail::parse_inr(f, "bad.inr"); });
    EXPECT_NE(e.find("'bad.inr'"), std::string::npos) << e;
    EXPECT_NE(e.find(what), std::string::npos) << e;
    EXPECT_THROW(detail::parse_inr(f, "bad.inr"), FormatError) << what;
  };
  auto with = [&](const std::string& from, const std::string& to) {
    std::string k = k_keys_2x2;
    const auto p = k.find(from);
    EXPECT_NE(p, std::string::npos) << from;
    k.replace(p, from.size(), to);
    return cgal_inr_header(k);
  };
  refuses(with("XDIM=2", "XDIM=-1"), data, "XDIM = -1");
  refuses(with("PIXSIZE=8 bits", "PIXSIZE=12 bits"), data, "PIXSIZE = '12 bits'");
  refuses(with("CPU=decm\n", ""), data, "no CPU");
  refuses(with("VX=1", "VX=0"), data, "VX = 0");
  refuses(cgal_inr_header(k_keys_2x2), bytes_of({7, 8, 9}), "truncated INRIMAGE data (3 bytes");
  refuses(k_keys_2x2 + std::string(300, '\n'), {}, "no end of header");
  // ours
  refuses(with("XDIM=2", "XDIM=2147483649"), data, "must be 1 to 2147483648");
  refuses(with("XDIM=2", "XDIM=2x"), data, "not an integer");
  refuses(with("TYPE=unsigned fixed", "TYPE=complex"), data, "TYPE = 'complex'");
  refuses(with("TYPE=unsigned fixed\nPIXSIZE=8 bits", "TYPE=float\nPIXSIZE=16 bits"), data, "floats are 32 or 64");
  refuses(with("CPU=decm", "CPU=vax"), data, "CPU = 'vax'");
  refuses(with("VZ=1", "VZ=nan"), data, "VZ = 'nan'");
  refuses(with("VZ=1", "VZ=1\nRX=0.5"), data, "rotations are not supported");
  refuses(with("VDIM=1", "VDIM=3"), data, "vector images");
  refuses(with("XDIM=2", "XDIM=2\nXDIM=2"), data, "given twice");
  refuses(with("TYPE=unsigned fixed\n", ""), data, "no TYPE");
  refuses(with("PIXSIZE=8 bits\n", ""), data, "no PIXSIZE");
  refuses(with("VX=1", "VX=1" + std::string(300, ' ')), data, "longer than 256");
  refuses("#INRIMAGE-5#{\n##}\n", data, "not an INRIMAGE-4 file");
  refuses(cgal_inr_header(k_keys_2x2), bytes_of({7, 8, 9, 10, 11}), "size mismatch (5 bytes");
  EXPECT_NO_THROW(detail::parse_inr(inr_file(with("VX=1", "VX=1\nRX=0"), data), "ok.inr"));
  // a size over the memory limit is refused before allocating
  const std::string huge = cgal_inr_header("#INRIMAGE-4#{\nXDIM=100000\nYDIM=100000\nTYPE=float\n"
                                           "PIXSIZE=32 bits\nCPU=pc\n");
  EXPECT_THROW(detail::parse_inr(inr_file(huge, {}), "huge.inr", {.max_bytes = 1000000}), InputError);
  // compressed: truncated and too long
  const auto dir = test::scratch_dir("inr_refuse");
  const Bytes good = inr_file(cgal_inr_header(k_keys_2x2), data);
  write_gz(dir / "ok.inr.gz", good);
  Bytes packed = slurp(dir / "ok.inr.gz");
  packed.resize(packed.size() - 12);
  write_bytes(dir / "cut.inr.gz", packed);
  EXPECT_THROW(read_image(dir / "cut.inr.gz"), FormatError);
  Bytes longer = good;
  longer.push_back(std::byte{1});
  write_gz(dir / "long.inr.gz", longer);
  EXPECT_NE(error_of([&] { read_image(dir / "long.inr.gz"); }).find("mismatch"), std::string::npos);
  write_bytes(dir / "short.inr", inr_file(cgal_inr_header(k_keys_2x2), bytes_of({1})));
  EXPECT_THROW(read_image(dir / "short.inr"), FormatError);
}

// Tests A3 (4): CPU=sgi is big-endian: bytes 01 02 are 258. Other types and byte orders.
TEST(Inr, ByteOrderAndTypes) {
  auto header = [](const std::string& type, int bits, const std::string& cpu, int xdim = 1) {
    return cgal_inr_header("#INRIMAGE-4#{\nXDIM=" + std::to_string(xdim) + "\nYDIM=1\nZDIM=1\nVDIM=1\nTYPE=" +
                           type + "\nPIXSIZE=" + std::to_string(bits) + " bits\nCPU=" + cpu + "\n");
  };
  auto read = [](const std::string& h, const Bytes& d) { return detail::parse_inr(inr_file(h, d), "t.inr").image; };
  EXPECT_EQ(std::get<Image<std::uint16_t>>(read(header("unsigned fixed", 16, "sgi"), bytes_of({1, 2})))[0], 258);
  EXPECT_EQ(std::get<Image<std::uint16_t>>(read(header("unsigned fixed", 16, "sun"), bytes_of({1, 2})))[0], 258);
  EXPECT_EQ(std::get<Image<std::int16_t>>(read(header("signed fixed", 16, "sgi"), bytes_of({1, 2})))[0], 258);
  EXPECT_EQ(std::get<Image<std::uint16_t>>(read(header("unsigned fixed", 16, "pc"), bytes_of({1, 2})))[0], 513);
  EXPECT_EQ(std::get<Image<std::uint16_t>>(read(header("unsigned fixed", 16, "alpha"), bytes_of({1, 2})))[0], 513);
  EXPECT_EQ(std::get<Image<std::int16_t>>(read(header("signed fixed", 8, "decm"), bytes_of({0xff})))[0], -1);
  EXPECT_EQ(std::get<Image<std::int32_t>>(read(header("signed fixed", 32, "sun"), bytes_of({0xff, 0xff, 0xff, 0xfe})))[0], -2);
  // unsigned 32: i32 when every value fits, else f64
  EXPECT_EQ(std::get<Image<std::int32_t>>(read(header("unsigned fixed", 32, "sun"), bytes_of({0, 1, 0, 0})))[0], 65536);
  EXPECT_EQ(std::get<Image<double>>(read(header("unsigned fixed", 32, "sun"), bytes_of({0xff, 0xff, 0xff, 0xff})))[0],
            4294967295.0);
  EXPECT_EQ(std::get<Image<std::int32_t>>(read(header("signed fixed", 64, "pc"), bytes_of({0xfb, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff})))[0], -5);
  EXPECT_EQ(std::get<Image<float>>(read(header("float", 32, "sun"), bytes_of({0x3f, 0xc0, 0, 0})))[0], 1.5f);
  EXPECT_EQ(std::get<Image<double>>(read(header("float", 64, "pc"), bytes_of({0, 0, 0, 0, 0, 0, 0xf8, 0xbf})))[0], -1.5);
}

#ifdef ANATOMESH_TEST_HAVE_CGAL
namespace {

template <class T>
void cgal_write(const fs::path& p, std::array<std::size_t, 3> dims, std::array<float, 3> voxel,
                std::array<double, 3> t, WORD_KIND kind, SIGN sign, const std::vector<T>& values) {
  _image* im = _createImage(dims[0], dims[1], dims[2], 1, voxel[0], voxel[1], voxel[2], sizeof(T), kind, sign);
  ASSERT_NE(im, nullptr);
  im->tx = t[0];
  im->ty = t[1];
  im->tz = t[2];
  std::memcpy(im->data, values.data(), sizeof(T) * values.size());
  EXPECT_EQ(_writeImage(im, p.c_str()), 0) << p;
  _freeImage(im);
}

bool cgal_reads(const fs::path& p) {
  _image* im = _readImage(p.c_str());
  if (!im) return false;
  _freeImage(im);
  return true;
}

} // namespace

// Files written by CGAL's writer in the test, read by ours; the headers CGAL refuses, ours too.
TEST(InrCgal, CgalWrittenFilesAndCgalRefusals) {
  const auto dir = test::scratch_dir("inr_cgal_ref");
  std::vector<std::int16_t> v16(6000);
  for (std::size_t n = 0; n < v16.size(); ++n) v16[n] = static_cast<std::int16_t>(static_cast<int>(n) * 7 - 20000);
  cgal_write(dir / "ex.inr", {10, 20, 30}, {0.5f, 0.5f, 2.f}, {12.5, 0, 0}, WK_FIXED, SGN_SIGNED, v16);
  const Bytes ex = slurp(dir / "ex.inr");
  ASSERT_EQ(ex.size(), 12256u);
  const std::string keys =
      "#INRIMAGE-4#{\nXDIM=10\nYDIM=20\nZDIM=30\nVDIM=1\nTYPE=signed fixed\nPIXSIZE=16 bits\n"
      "SCALE=2**0\nCPU=decm\nVX=0.5\nVY=0.5\nVZ=2\nTX=12.5\n";
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(ex.data()), 256), cgal_inr_header(keys));
  const AnyImage a = read_image(dir / "ex.inr");
  const auto& im = std::get<Image<std::int16_t>>(a);
  EXPECT_EQ(im.buffer(), v16);
  EXPECT_EQ(im.geometry().spacing, Vec3d(0.5, 0.5, 2));
  EXPECT_EQ(im.geometry().origin, Vec3d(12.5, 0, 0));

  // Other sample types and an origin on every axis.
  cgal_write(dir / "u8.inr", {2, 2, 1}, {1, 1, 1}, {0, 0, 0}, WK_FIXED, SGN_UNSIGNED,
             std::vector<std::uint8_t>{7, 8, 9, 10});
  EXPECT_EQ(std::get<Image<std::uint8_t>>(read_image(dir / "u8.inr")).buffer(),
            (std::vector<std::uint8_t>{7, 8, 9, 10}));
  const std::vector<float> vf = {-1.5f, 2.25f, 1e-3f, 7.f, -0.f, 3e30f};
  cgal_write(dir / "f32.inr", {3, 2, 1}, {0.25f, 0.75f, 3.f}, {-3.5, 4, 1e3}, WK_FLOAT, SGN_UNKNOWN, vf);
  const AnyImage fa = read_image(dir / "f32.inr");
  const auto& f = std::get<Image<float>>(fa);
  EXPECT_EQ(f.buffer(), vf);
  EXPECT_EQ(f.geometry().spacing, Vec3d(0.25, 0.75, 3));
  EXPECT_EQ(f.geometry().origin, Vec3d(-3.5, 4, 1000));
  const std::vector<double> vd = {1.0 / 3, -2e-300, 5};
  cgal_write(dir / "f64.inr.gz", {1, 1, 3}, {1, 1, 1}, {0, 0, 0}, WK_FLOAT, SGN_UNKNOWN, vd);
  EXPECT_EQ(std::get<Image<double>>(read_image(dir / "f64.inr.gz")).buffer(), vd); // not compressed
  const std::vector<std::uint16_t> vu = {0, 65535, 258};
  cgal_write(dir / "u16.inr", {3, 1, 1}, {1, 1, 1}, {0, 0, 0}, WK_FIXED, SGN_UNSIGNED, vu);
  EXPECT_EQ(std::get<Image<std::uint16_t>>(read_image(dir / "u16.inr")).buffer(), vu);
  const std::vector<std::int8_t> vs = {-128, 127, 0};
  cgal_write(dir / "s8.inr", {3, 1, 1}, {1, 1, 1}, {0, 0, 0}, WK_FIXED, SGN_SIGNED, vs);
  EXPECT_EQ(std::get<Image<std::int16_t>>(read_image(dir / "s8.inr")).buffer(),
            (std::vector<std::int16_t>{-128, 127, 0}));

  // What CGAL reads (padded, unpadded, 512-byte) we read; what it refuses (NULL) we refuse.
  const Bytes data = bytes_of({7, 8, 9, 10});
  auto file_with = [&](const std::string& name, const std::string& header, const Bytes& d) {
    write_bytes(dir / name, inr_file(header, d));
    return dir / name;
  };
  auto with = [&](const std::string& from, const std::string& to) {
    std::string k = k_keys_2x2;
    k.replace(k.find(from), from.size(), to);
    return cgal_inr_header(k);
  };
  for (const auto& [name, header] : std::vector<std::pair<std::string, std::string>>{
           {"p256.inr", cgal_inr_header(k_keys_2x2)},
           {"p512.inr", cgal_inr_header(k_keys_2x2 + "#" + std::string(200, 'c') + "\n")},
           {"unpadded.inr", k_keys_2x2 + "##}\n"}}) {
    const fs::path p = file_with(name, header, data);
    EXPECT_TRUE(cgal_reads(p)) << name;
    EXPECT_EQ(std::get<Image<std::uint8_t>>(read_image(p))[0], 7) << name;
  }
  const std::vector<std::pair<std::string, fs::path>> refused = {
      {"XDIM=-1", file_with("xdim.inr", with("XDIM=2", "XDIM=-1"), data)},
      {"PIXSIZE=12 bits", file_with("pix.inr", with("PIXSIZE=8 bits", "PIXSIZE=12 bits"), data)},
      {"no CPU", file_with("cpu.inr", with("CPU=decm\n", ""), data)},
      {"VX=0", file_with("vx.inr", with("VX=1", "VX=0"), data)},
      {"short data", file_with("short.inr", cgal_inr_header(k_keys_2x2), bytes_of({7, 8, 9}))},
      {"no ##}", file_with("noend.inr", k_keys_2x2 + std::string(300, '\n'), {})}};
  for (const auto& [what, p] : refused) {
    EXPECT_FALSE(cgal_reads(p)) << what;
    EXPECT_THROW(read_image(p), FormatError) << what;
  }
}
#endif

// ================================================================ CLI

TEST(MghInrCli, InfoAndConvert) {
  if (!fs::exists(test::cli_path())) GTEST_SKIP() << "the anatomesh executable is not built";
  const auto dir = test::scratch_dir("mgh_cli");
  const Image<std::int16_t> in = pattern_image<std::int16_t>(oblique_geometry(3, true));
  write_image(in, dir / "a.nii.gz");
  auto q = [&](const std::string& n) { return "'" + (dir / n).string() + "'"; };
  auto r = test::run_cli("convert " + q("a.nii.gz") + " " + q("b.mgz"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = test::run_cli("info " + q("b.mgz"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("7 x 5 x 4"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("i16"), std::string::npos) << r.out;
  r = test::run_cli("convert " + q("b.mgz") + " " + q("c.nii.gz"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const AnyImage c = read_image(dir / "c.nii.gz");
  ASSERT_EQ(pixel_type(c), PixelType::i16);
  EXPECT_EQ(std::memcmp(std::get<Image<std::int16_t>>(c).data(), in.data(), 2 * static_cast<std::size_t>(in.count())), 0);
  expect_geometry(geometry(c), in.geometry(), 1e-5, "nii → mgz → nii");
  // INRIMAGE
  const Bytes data = bytes_of({7, 8, 9, 10});
  write_gz(dir / "x.inr.gz", inr_file(cgal_inr_header(k_keys_2x2), data));
  r = test::run_cli("info " + q("x.inr.gz"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("u8"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("2 x 2 x 1"), std::string::npos) << r.out;
  // errors: one line naming the file, exit 1, no output
  write_bytes(dir / "bad.mgz", bytes_of({0x1f, 0x8b, 1, 2, 3}));
  r = test::run_cli("convert " + q("bad.mgz") + " " + q("out.nii.gz"));
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("bad.mgz"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out.nii.gz"));
  r = test::run_cli("convert " + q("a.nii.gz") + " " + q("d.inr"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_FALSE(fs::exists(dir / "d.inr"));
}
