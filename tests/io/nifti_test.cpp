// The NIfTI-1 / NIfTI-2 reader (src/io/detail/nifti.cpp): the header rules, orientation (ITK
// 5.2's choice, checked against ITK's own reader), scaling, data decoding, every datatype written
// by nibabel (values and geometry computed independently in the test), and bad input.
#include "anatomesh/core/error.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"
#include "io/detail/nifti.hpp"
#include "itk_reference.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <zlib.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

std::vector<char> slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}
void spit(const fs::path& p, const std::vector<char>& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::vector<char> gzip(const std::vector<char>& in) {
  z_stream zs{};
  deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);
  std::vector<char> out(in.size() + 1024);
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  zs.avail_in = static_cast<uInt>(in.size());
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  deflate(&zs, Z_FINISH);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

/// A NIfTI-1 or NIfTI-2 file built field by field at the offsets of the spec's tables (in
/// either byte order). Default: 4×5×6 int16, pixdim (2,3,4), vox_offset 352 (544), data 0..119,
/// an identity qform (code 1) and no sform.
struct Builder {
  int version = 1;
  bool big = false;
  std::vector<char> h;
  std::vector<char> data;

  explicit Builder(int v = 1, bool big_endian = false) : version(v), big(big_endian) {
    h.assign(v == 1 ? 352 : 544, 0);
    put<std::int32_t>(0, v == 1 ? 348 : 540);
    if (v == 1) std::memcpy(h.data() + 344, "n+1\0", 4);
    else std::memcpy(h.data() + 4, "n+2\0\r\n\032\n", 8);
    dims({3, 4, 5, 6});
    datatype(4, 16);
    pixdim({1, 2, 3, 4});
    vox_offset(v == 1 ? 352 : 544);
    qform(1, {0, 0, 0}, {0, 0, 0});
    data_i16(120, [](int k) { return k; });
  }
  template <class T> void put(std::size_t off, T v) {
    unsigned char t[sizeof(T)];
    std::memcpy(t, &v, sizeof(T));
    if (big) std::reverse(t, t + sizeof(T));
    std::memcpy(h.data() + off, t, sizeof(T));
  }
  void real(std::size_t off1, std::size_t off2, double v) {
    if (version == 1) put<float>(off1, static_cast<float>(v));
    else put<double>(off2, v);
  }
  void dims(std::vector<std::int64_t> d) {
    for (std::size_t i = 0; i < 8; ++i) {
      const std::int64_t v = i < d.size() ? d[i] : 1;
      if (version == 1) put<std::int16_t>(40 + 2 * i, static_cast<std::int16_t>(v));
      else put<std::int64_t>(16 + 8 * i, v);
    }
  }
  void datatype(int code, int bitpix) {
    put<std::int16_t>(version == 1 ? 70 : 12, static_cast<std::int16_t>(code));
    put<std::int16_t>(version == 1 ? 72 : 14, static_cast<std::int16_t>(bitpix));
  }
  void pixdim(std::vector<double> p) {
    for (std::size_t i = 0; i < p.size(); ++i) real(76 + 4 * i, 104 + 8 * i, p[i]);
  }
  void vox_offset(double v) {
    if (version == 1) put<float>(108, static_cast<float>(v));
    else put<std::int64_t>(168, static_cast<std::int64_t>(v));
  }
  void scaling(double slope, double inter) {
    real(112, 176, slope);
    real(116, 184, inter);
  }
  void qform(int code, std::array<double, 3> bcd, std::array<double, 3> offset) {
    if (version == 1) put<std::int16_t>(252, static_cast<std::int16_t>(code));
    else put<std::int32_t>(344, code);
    for (std::size_t i = 0; i < 3; ++i) {
      real(256 + 4 * i, 352 + 8 * i, bcd[i]);
      real(268 + 4 * i, 376 + 8 * i, offset[i]);
    }
  }
  void sform(int code, std::array<std::array<double, 4>, 3> rows) {
    if (version == 1) put<std::int16_t>(254, static_cast<std::int16_t>(code));
    else put<std::int32_t>(348, code);
    for (std::size_t r = 0; r < 3; ++r)
      for (std::size_t c = 0; c < 4; ++c) real(280 + 16 * r + 4 * c, 400 + 32 * r + 8 * c, rows[r][c]);
  }
  void units(int xyzt) {
    if (version == 1) put<std::uint8_t>(123, static_cast<std::uint8_t>(xyzt));
    else put<std::int32_t>(500, xyzt);
  }
  template <class F> void data_i16(int n, F f) {
    data.assign(static_cast<std::size_t>(2 * n), 0);
    for (int k = 0; k < n; ++k) {
      unsigned char t[2];
      const auto v = static_cast<std::int16_t>(f(k));
      std::memcpy(t, &v, 2);
      if (big) std::swap(t[0], t[1]);
      std::memcpy(data.data() + 2 * k, t, 2);
    }
  }
  std::vector<char> bytes() const {
    std::vector<char> b = h;
    b.insert(b.end(), data.begin(), data.end());
    return b;
  }
  fs::path write(const fs::path& dir, const std::string& name, bool gz = false) const {
    spit(dir / name, gz ? gzip(bytes()) : bytes());
    return dir / name;
  }
};

ImageReadResult parse_bytes(const std::vector<char>& b, const std::string& name = "mem.nii") {
  return detail::read_nifti_memory(std::as_bytes(std::span<const char>(b)), name);
}

template <class E, class F> std::string expect_error(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type: " << e.what();
    return e.what();
  }
  ADD_FAILURE() << "no exception";
  return {};
}

/// A FormatError naming `name`, in one line, saying `says`.
void expect_format_error(const std::vector<char>& bytes, const std::string& says, const std::string& name = "bad.nii") {
  const std::string msg = expect_error<FormatError>([&] { parse_bytes(bytes, name); });
  EXPECT_NE(msg.find("'" + name + "'"), std::string::npos) << msg;
  EXPECT_NE(msg.find(says), std::string::npos) << "expected \"" << says << "\" in: " << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
}

bool has_warning(const ImageReadResult& r, const std::string& part) {
  for (const auto& w : r.warnings)
    if (w.find(part) != std::string::npos) return true;
  return false;
}

/// Expected LPS geometry of a RAS affine (rows of 4), computed here from its definition.
void expect_geometry_of_affine(const ImageGeometry& g, const std::array<std::array<double, 4>, 3>& a,
                               double tol, const std::string& what) {
  const double flip[3] = {-1, -1, 1};
  for (int c = 0; c < 3; ++c) {
    double len = 0;
    for (int r = 0; r < 3; ++r) len += a[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)] * a[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)];
    len = std::sqrt(len);
    EXPECT_NEAR(g.spacing[c], len, tol) << what << " spacing " << c;
    for (int r = 0; r < 3; ++r)
      EXPECT_NEAR(g.direction(r, c), flip[r] * a[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)] / len, tol)
          << what << " direction " << r << "," << c;
  }
  for (int r = 0; r < 3; ++r) EXPECT_NEAR(g.origin[r], flip[r] * a[static_cast<std::size_t>(r)][3], tol) << what << " origin " << r;
}

void expect_matches_itk(const ImageReadResult& r, const fs::path& file, double tol, const std::string& what) {
  const test::RefImage ref = test::itk_reference_read(file.string());
  const ImageGeometry& g = geometry(r.image);
  ASSERT_EQ(g.dimension, ref.dimension) << what;
  for (int a = 0; a < std::min(g.dimension, 3); ++a) {
    EXPECT_NEAR(g.spacing[a], ref.spacing[static_cast<std::size_t>(a)], tol) << what << " spacing " << a;
    EXPECT_NEAR(g.origin[a], ref.origin[static_cast<std::size_t>(a)], tol) << what << " origin " << a;
    for (int b = 0; b < std::min(g.dimension, 3); ++b)
      EXPECT_NEAR(g.direction(a, b), ref.direction[static_cast<std::size_t>(a * 3 + b)], tol) << what << " direction";
  }
  if (g.dimension == 4) {
    EXPECT_NEAR(g.time_step, ref.spacing[3], 1e-9) << what;
  }
  const Image<double> d = to_double(r.image);
  ASSERT_EQ(static_cast<std::size_t>(d.count()), ref.values.size()) << what;
  int differ = 0;
  for (std::int64_t i = 0; i < d.count(); ++i) {
    const double e = ref.values[static_cast<std::size_t>(i)];
    if (!(std::abs(d[i] - e) <= 1e-6 * (1 + std::abs(e))) && !(std::isnan(d[i]) && std::isnan(e))) ++differ;
  }
  EXPECT_EQ(differ, 0) << what << ": voxels differ from ITK's reader";
}

// ------------------------------------------------------------------ nibabel

bool have_nibabel() {
  static const bool ok = std::system("/usr/bin/python3 -c 'import nibabel' >/dev/null 2>&1") == 0;
  return ok;
}

/// Runs a Python script (with nibabel) in `dir`; false when it fails.
bool run_python(const fs::path& dir, const std::string& script) {
  std::ofstream(dir / "gen.py") << script;
  const std::string cmd = "cd '" + dir.string() + "' && /usr/bin/python3 gen.py >py.out 2>py.err";
  const bool ok = std::system(cmd.c_str()) == 0;
  if (!ok) {
    const auto err = slurp(dir / "py.err");
    ADD_FAILURE() << "python failed: " << std::string(err.begin(), err.end());
  }
  return ok;
}

nlohmann::json load_json(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

} // namespace

// ================================================================== Tests A1

// A1.1: the header offsets of the spec's tables are nibabel's, the structs are 348 and 540 bytes,
// and the NIfTI-2 magic is n+2\0\r\n\x1a\n.
TEST(NiftiHeader, OffsetsMatchTheTablesAndNibabel) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel not available";
  const auto dir = test::scratch_dir("nifti_offsets");
  ASSERT_TRUE(run_python(dir, R"(
import json, nibabel.nifti1 as n1, nibabel.nifti2 as n2
out = {}
for k, dt in (('v1', n1.header_dtype), ('v2', n2.header_dtype)):
    out[k] = {name: dt.fields[name][1] for name in dt.names}
    out[k + '_size'] = dt.itemsize
h = n2.Nifti2Header()
out['magic2'] = list(h.binaryblock[4:12])
json.dump(out, open('offsets.json', 'w'))
)"));
  const auto j = load_json(dir / "offsets.json");
  EXPECT_EQ(j["v1_size"], 348);
  EXPECT_EQ(j["v2_size"], 540);
  const std::map<std::string, int> v1 = {
      {"sizeof_hdr", 0},  {"dim_info", 39},   {"dim", 40},         {"intent_p1", 56},
      {"intent_p2", 60},  {"intent_p3", 64},  {"intent_code", 68}, {"datatype", 70},
      {"bitpix", 72},     {"slice_start", 74}, {"pixdim", 76},     {"vox_offset", 108},
      {"scl_slope", 112}, {"scl_inter", 116}, {"slice_end", 120},  {"slice_code", 122},
      {"xyzt_units", 123}, {"cal_max", 124},  {"cal_min", 128},    {"slice_duration", 132},
      {"toffset", 136},   {"glmax", 140},     {"glmin", 144},      {"descrip", 148},
      {"aux_file", 228},  {"qform_code", 252}, {"sform_code", 254}, {"quatern_b", 256},
      {"quatern_c", 260}, {"quatern_d", 264}, {"qoffset_x", 268},  {"qoffset_y", 272},
      {"qoffset_z", 276}, {"srow_x", 280},    {"srow_y", 296},     {"srow_z", 312},
      {"intent_name", 328}, {"magic", 344}};
  for (const auto& [name, off] : v1) EXPECT_EQ(j["v1"][name], off) << name;
  const std::map<std::string, int> v2 = {
      {"sizeof_hdr", 0},    {"magic", 4},        {"datatype", 12},    {"bitpix", 14},
      {"dim", 16},          {"intent_p1", 80},   {"pixdim", 104},     {"vox_offset", 168},
      {"scl_slope", 176},   {"scl_inter", 184},  {"cal_max", 192},    {"cal_min", 200},
      {"slice_duration", 208}, {"toffset", 216}, {"slice_start", 224}, {"slice_end", 232},
      {"descrip", 240},     {"aux_file", 320},   {"qform_code", 344}, {"sform_code", 348},
      {"quatern_b", 352},   {"quatern_c", 360},  {"quatern_d", 368},  {"qoffset_x", 376},
      {"qoffset_y", 384},   {"qoffset_z", 392},  {"srow_x", 400},     {"srow_y", 432},
      {"srow_z", 464},      {"slice_code", 496}, {"xyzt_units", 500}, {"intent_code", 504},
      {"intent_name", 508}, {"dim_info", 524}};
  for (const auto& [name, off] : v2) EXPECT_EQ(j["v2"][name], off) << name;
  const std::vector<int> magic = {0x6E, 0x2B, 0x32, 0x00, 0x0D, 0x0A, 0x1A, 0x0A};
  EXPECT_EQ(j["magic2"].get<std::vector<int>>(), magic);
  // And the builder's default header (written at those offsets) reads as the A1 case.
  for (const int v : {1, 2}) {
    const auto r = parse_bytes(Builder(v).bytes());
    const auto& im = std::get<Image<std::int16_t>>(r.image);
    EXPECT_EQ(im.geometry().size, (std::array<std::int64_t, 4>{4, 5, 6, 1})) << v;
    EXPECT_EQ(im.geometry().spacing, Vec3d(2, 3, 4)) << v;
    EXPECT_EQ(im[119], 119) << v;
  }
}

// A1.2: qform 1, qfac −1, (b,c,d) = (0,0,√0.5), qoffset (10,20,30).
TEST(NiftiHeader, QformWithNegativeQfac) {
  for (const int v : {1, 2}) {
    Builder b(v);
    b.pixdim({-1, 2, 3, 4});
    b.qform(1, {0, 0, std::sqrt(0.5)}, {10, 20, 30});
    const auto r = parse_bytes(b.bytes());
    const ImageGeometry& g = geometry(r.image);
    // RAS [[0,−3,0,10],[2,0,0,20],[0,0,−4,30]]
    expect_geometry_of_affine(g, {{{0, -3, 0, 10}, {2, 0, 0, 20}, {0, 0, -4, 30}}}, 1e-7, "v" + std::to_string(v));
    EXPECT_NEAR(g.origin[0], -10, 1e-7);
    EXPECT_NEAR(g.origin[1], -20, 1e-7);
    EXPECT_NEAR(g.origin[2], 30, 1e-7);
    EXPECT_NEAR(g.direction(1, 0), -1, 1e-7); // i → (0,−1,0)
    EXPECT_NEAR(g.direction(0, 1), 1, 1e-7);  // j → (1,0,0)
    EXPECT_NEAR(g.direction(2, 2), -1, 1e-7); // k → (0,0,−1)
    EXPECT_TRUE(r.warnings.empty());
  }
}

// A1.3 and the other rows of the orientation table: the transform ITK 5.2 picks (checked against
// ITK's own reader of the same file), and a warning when sform and qform disagree.
TEST(NiftiHeader, OrientationChoiceIsItks) {
  const auto dir = test::scratch_dir("nifti_orient");
  using Rows = std::array<std::array<double, 4>, 3>;
  const Rows offset789 = {{{2, 0, 0, 7}, {0, 3, 0, 8}, {0, 0, 4, 9}}};
  struct Case {
    const char* name;
    int sform_code, qform_code;
    Rows sform;
    std::vector<double> pixdim;
    Vec3d origin;           // expected LPS origin
    const char* warning;    // expected warning ("" = none)
  };
  const Rows sheared = {{{2, 0.5, 0, 7}, {0, 3, 0, 8}, {0, 0, 4, 9}}};
  for (const Case& c : {
           Case{"code2_vs_qform.nii", 2, 1, offset789, {1, 2, 3, 4}, {-1, -0, 0}, "differ by up to"},
           Case{"code1_vs_qform.nii", 1, 1, offset789, {1, 2, 3, 4}, {-7, -8, 9}, "differ by up to"},
           Case{"sheared_vs_qform.nii", 1, 1, sheared, {1, 2, 3, 4}, {-1, -0, 0}, "sheared"},
           Case{"norms_pixdim.nii", 1, 0, offset789, {1, 2, 3, 4.0005}, {-7, -8, 9}, ""},
       }) {
    Builder b;
    b.pixdim(c.pixdim);
    b.qform(c.qform_code, {0, 0, 0}, {1, 0, 0});
    b.sform(c.sform_code, c.sform);
    const fs::path f = b.write(dir, c.name);
    const ImageReadResult r = read_image_ex(f);
    const ImageGeometry& g = geometry(r.image);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(g.origin[a], c.origin[a], 1e-9) << c.name;
    EXPECT_NEAR(g.spacing[2], c.pixdim[3], 1e-6) << c.name; // spacing = pixdim, as ITK
    if (*c.warning) {
      EXPECT_TRUE(has_warning(r, c.warning)) << c.name;
    } else {
      EXPECT_TRUE(r.warnings.empty()) << c.name << ": " << (r.warnings.empty() ? "" : r.warnings[0]);
    }
    expect_matches_itk(r, f, 1e-6, c.name);
  }
  // Where ITK throws ("No orthonormal definition found"), we refuse in one line.
  Builder sh;
  sh.qform(0, {0, 0, 0}, {0, 0, 0});
  sh.sform(1, sheared);
  expect_format_error(sh.bytes(), "sheared");
  Builder norms;
  norms.pixdim({1, 1, 1, 1});
  norms.qform(0, {0, 0, 0}, {0, 0, 0});
  norms.sform(1, offset789);
  expect_format_error(norms.bytes(), "column lengths");
}

// A1.4: a NaN in the sform (ITK would abort()) or the qform is refused; a NaN in an unused
// transform is not.
TEST(NiftiHeader, NonFiniteTransformsRefused) {
  for (const int v : {1, 2}) {
    Builder b(v);
    b.sform(1, {{{2, 0, 0, kNaN}, {0, 3, 0, 0}, {0, 0, 4, 0}}});
    expect_format_error(b.bytes(), "srow_x[3] = nan");
    Builder q(v);
    q.qform(1, {kNaN, 0, 0}, {kInf, 0, 0});
    expect_format_error(q.bytes(), "quatern_b = nan");
    Builder unused(v);
    unused.qform(0, {kNaN, 0, 0}, {kInf, 0, 0});
    unused.sform(1, {{{2, 0, 0, 1}, {0, 3, 0, 2}, {0, 0, 4, 3}}});
    EXPECT_NEAR(geometry(parse_bytes(unused.bytes()).image).origin[0], -1, 1e-12);
  }
}

// A1.5: scl_slope / scl_inter with nibabel's (and the standard's) meaning.
TEST(NiftiScaling, SlopeAndInterceptSemantics) {
  for (const int v : {1, 2}) {
    Builder zero(v);
    zero.scaling(0, 5);
    auto r = parse_bytes(zero.bytes());
    EXPECT_EQ(std::get<Image<std::int16_t>>(r.image)[0], 0);
    EXPECT_FALSE(r.scaling.applied);
    EXPECT_TRUE(has_warning(r, "scl_slope = 0"));
    Builder nan(v);
    nan.scaling(kNaN, 5);
    r = parse_bytes(nan.bytes());
    EXPECT_EQ(std::get<Image<std::int16_t>>(r.image)[0], 0);
    EXPECT_TRUE(has_warning(r, "scl_slope = nan"));
    Builder plain(v); // nibabel writes NaN, NaN for unscaled images: no warning
    plain.scaling(kNaN, kNaN);
    EXPECT_TRUE(parse_bytes(plain.bytes()).warnings.empty());
    Builder inf(v);
    inf.scaling(2, kInf);
    expect_format_error(inf.bytes(), "scl_inter = inf");
    Builder two(v);
    two.scaling(2, -1);
    r = parse_bytes(two.bytes());
    ASSERT_TRUE(r.scaling.applied);
    EXPECT_EQ(r.scaling.slope, 2);
    EXPECT_EQ(r.scaling.intercept, -1);
    EXPECT_EQ(r.scaling.stored_type, "i16");
    const auto& im = std::get<Image<std::int16_t>>(r.image); // integral and fits: stays i16
    for (std::int64_t k = 0; k < 120; ++k) EXPECT_EQ(im[k], 2 * k - 1);
    Builder frac(v);
    frac.scaling(0.5, 0.25);
    r = parse_bytes(frac.bytes());
    const auto& fl = std::get<Image<float>>(r.image);
    for (std::int64_t k = 0; k < 120; ++k) EXPECT_EQ(fl[k], static_cast<float>(0.5 * k + 0.25));
    Builder wide(v); // integral, but 1000·119 − 5 does not fit i16: i32
    wide.scaling(1000, -5);
    r = parse_bytes(wide.bytes());
    const auto& w = std::get<Image<std::int32_t>>(r.image);
    EXPECT_EQ(w[119], 118995);
    Builder neg(v); // negative slope: the range flips
    neg.scaling(-1, 0);
    EXPECT_EQ(std::get<Image<std::int16_t>>(parse_bytes(neg.bytes()).image)[119], -119);
  }
}

// A1.6: 590, 492 and 352 bytes, and the gzip of the 492-byte file: "needs 592 bytes".
TEST(NiftiData, TruncatedFilesSayWhatTheHeaderNeeds) {
  const auto dir = test::scratch_dir("nifti_trunc");
  Builder b;
  b.scaling(2, 0); // on-disk size, not the rescaled type's
  const std::vector<char> full = b.bytes();
  ASSERT_EQ(full.size(), 592u);
  for (const std::size_t n : {590u, 492u, 352u}) {
    std::vector<char> cut(full.begin(), full.begin() + static_cast<std::ptrdiff_t>(n));
    expect_format_error(cut, "needs 592 bytes");
    spit(dir / "t.nii", cut);
    const auto msg = expect_error<FormatError>([&] { read_image(dir / "t.nii"); });
    EXPECT_NE(msg.find("needs 592 bytes"), std::string::npos) << msg;
    EXPECT_NE(msg.find("t.nii"), std::string::npos) << msg;
  }
  const std::vector<char> cut(full.begin(), full.begin() + 492);
  spit(dir / "t.nii.gz", gzip(cut));
  auto msg = expect_error<FormatError>([&] { read_image(dir / "t.nii.gz"); });
  EXPECT_NE(msg.find("needs 592 bytes"), std::string::npos) << msg;
  expect_format_error(gzip(cut), "needs 592 bytes", "t.nii.gz");
  // A cut compressed stream and a corrupt one name the file too.
  std::vector<char> z = gzip(full);
  z.resize(z.size() / 2);
  spit(dir / "cut.nii.gz", z);
  msg = expect_error<FormatError>([&] { read_image(dir / "cut.nii.gz"); });
  EXPECT_NE(msg.find("cut.nii.gz"), std::string::npos) << msg;
  // More data than the header says: a .nii may have trailing bytes, a .nii.gz may not.
  std::vector<char> longer = full;
  longer.push_back(7);
  EXPECT_NO_THROW(parse_bytes(longer));
  expect_format_error(gzip(longer), "longer than its header says", "l.nii.gz");
  // The full file reads, from disk and from memory, raw and compressed, with the same values.
  for (const bool gz : {false, true}) {
    const fs::path f = b.write(dir, gz ? "ok.nii.gz" : "ok.nii", gz);
    const auto im = std::get<Image<std::int16_t>>(read_image(f));
    for (std::int64_t k = 0; k < 120; ++k) ASSERT_EQ(im[k], 2 * k) << f;
  }
}

// A1.7: vox_offset must be a whole number ≥ 352 (544) within the file.
TEST(NiftiHeader, VoxOffsetRules) {
  for (const double off : {0.0, 348.0, kNaN, 1e30, 353.0, 352.5}) {
    Builder b;
    b.vox_offset(off);
    SCOPED_TRACE(off);
    expect_format_error(b.bytes(), "vox_offset");
  }
  Builder at368;
  at368.vox_offset(368);
  std::vector<char> bytes = at368.h;
  bytes.resize(368, 'x');
  bytes.insert(bytes.end(), at368.data.begin(), at368.data.end());
  const auto r = parse_bytes(bytes);
  EXPECT_EQ(std::get<Image<std::int16_t>>(r.image)[0], 0);
  EXPECT_EQ(std::get<Image<std::int16_t>>(r.image)[119], 119);
  EXPECT_TRUE(r.warnings.empty());
  Builder v2(2);
  v2.vox_offset(540);
  expect_format_error(v2.bytes(), "vox_offset = 540");
  Builder odd; // 353: not a multiple of 16 (warning), data from 353
  odd.vox_offset(353);
  std::vector<char> ob = odd.h;
  ob.resize(353, 0);
  ob.insert(ob.end(), odd.data.begin(), odd.data.end());
  const auto ro = parse_bytes(ob);
  EXPECT_EQ(std::get<Image<std::int16_t>>(ro.image)[119], 119);
  EXPECT_TRUE(has_warning(ro, "multiple of 16"));
}

// A1.8: a negative voxel size and a quaternion longer than 1.
TEST(NiftiHeader, NegativePixdimAndNonUnitQuaternionRefused) {
  for (const int v : {1, 2}) {
    Builder neg(v);
    neg.pixdim({1, -2, 3, 4});
    expect_format_error(neg.bytes(), "pixdim[1] = -2");
    Builder q(v);
    q.qform(1, {0.8, 0.8, 0}, {0, 0, 0});
    expect_format_error(q.bytes(), "quatern_b, c, d");
    Builder qfac(v);
    qfac.pixdim({0.5, 2, 3, 4});
    qfac.qform(1, {0, 0, 0}, {0, 0, 0});
    expect_format_error(qfac.bytes(), "qfac");
    Builder zero(v); // qfac 0 is taken as 1
    zero.pixdim({0, 2, 3, 4});
    zero.qform(1, {0, 0, 0}, {0, 0, 0});
    const auto r = parse_bytes(zero.bytes());
    EXPECT_TRUE(has_warning(r, "qfac"));
    EXPECT_NEAR(geometry(r.image).direction(2, 2), 1, 1e-12);
  }
}

// A1.9: a NIfTI-2 file written by nibabel with affine diag(2,3,4,1).
TEST(NiftiNibabel, Nifti2DiagonalAffine) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel not available";
  const auto dir = test::scratch_dir("nifti_n2");
  ASSERT_TRUE(run_python(dir, R"(
import numpy as np, nibabel as nib
d = np.arange(120, dtype=np.int16).reshape((4, 5, 6), order='F')
nib.Nifti2Image(d, np.diag([2, 3, 4, 1]), dtype=np.int16).to_filename('n2.nii')
)"));
  const auto bytes = slurp(dir / "n2.nii");
  ASSERT_EQ(bytes.size(), 784u);
  std::int64_t off;
  std::memcpy(&off, bytes.data() + 168, 8);
  EXPECT_EQ(off, 544);
  const ImageReadResult r = read_image_ex(dir / "n2.nii");
  const auto& im = std::get<Image<std::int16_t>>(r.image);
  EXPECT_EQ(im.geometry().size, (std::array<std::int64_t, 4>{4, 5, 6, 1}));
  for (std::int64_t k = 0; k < 120; ++k) ASSERT_EQ(im[k], k);
  expect_geometry_of_affine(im.geometry(), {{{2, 0, 0, 0}, {0, 3, 0, 0}, {0, 0, 4, 0}}}, 1e-12, "n2");
}

// ================================================================== every datatype

// u8, i8, i16, u16, i32, u32, i64, f32, f64; unscaled (with the type's extremes), scaled with an
// integral and a fractional slope; .nii and .nii.gz; NIfTI-1 and NIfTI-2; written by nibabel with
// an oblique anisotropic affine as sform (code 2) and qform (code 1). Values: slope · stored +
// intercept from nibabel's stored samples; geometry: from nibabel's affine; NIfTI-1 also against
// ITK's reader.
TEST(NiftiNibabel, EveryDatatypeScaledAndUnscaled) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel not available";
  const auto dir = test::scratch_dir("nifti_types");
  ASSERT_TRUE(run_python(dir, R"(
import json, numpy as np, nibabel as nib
R = np.array([[0.36, -0.48, 0.8], [0.8, 0.6, 0.0], [-0.48, 0.64, 0.6]])
A = np.eye(4)
A[:3, :3] = R @ np.diag([0.7, 1.3, 2.9])
A[:3, 3] = [-12.3, 7.25, 3.1]
manifest = []
k = np.arange(60)
for dt in ['uint8', 'int8', 'int16', 'uint16', 'int32', 'uint32', 'int64', 'float32', 'float64']:
    info = np.iinfo(dt) if dt[0] in 'ui' else np.finfo(dt)
    for variant in ['none', 'small', 'int', 'frac']:
        if variant == 'small' and dt not in ('uint32', 'int64'):
            continue
        data = ((k * 37) % 201 - (100 if info.min < 0 else 0)).astype(dt)
        if variant == 'none':
            data[0], data[1] = info.min, info.max
        data = data.reshape((3, 4, 5), order='F')
        for version in (1, 2):
            for ext in ('.nii', '.nii.gz'):
                cls = nib.Nifti1Image if version == 1 else nib.Nifti2Image
                img = cls(data, A, dtype=data.dtype)
                img.set_qform(A, code=1)
                if variant == 'int':
                    img.header.set_slope_inter(3, -1024)
                if variant == 'frac':
                    img.header.set_slope_inter(0.25, 10.5)
                name = f'{dt}_{variant}_v{version}{ext}'
                img.to_filename(name)
                back = nib.load(name)
                raw = np.asanyarray(back.dataobj.get_unscaled()).ravel(order='F')
                manifest.append({'file': name, 'dtype': dt, 'variant': variant, 'version': version,
                                 'slope': float(back.dataobj.slope), 'inter': float(back.dataobj.inter),
                                 'stored': [repr(x) for x in raw.tolist()],
                                 'nibabel': [float(x) for x in np.asanyarray(back.dataobj).ravel(order='F')],
                                 'affine': back.affine.tolist()})
json.dump(manifest, open('manifest.json', 'w'))
)"));
  const auto manifest = load_json(dir / "manifest.json");
  ASSERT_EQ(manifest.size(), 4u * 29u);
  const std::map<std::string, std::map<std::string, PixelType>> expected_type = {
      {"none", {{"uint8", PixelType::u8}, {"int8", PixelType::i16}, {"int16", PixelType::i16},
                {"uint16", PixelType::u16}, {"int32", PixelType::i32}, {"uint32", PixelType::f64},
                {"int64", PixelType::f64}, {"float32", PixelType::f32}, {"float64", PixelType::f64}}},
      {"small", {{"uint32", PixelType::i32}, {"int64", PixelType::i32}}},
      {"int", {{"uint8", PixelType::i16}, {"int8", PixelType::i16}, {"int16", PixelType::i16},
               {"uint16", PixelType::i16}, {"int32", PixelType::i32}, {"uint32", PixelType::i32},
               {"int64", PixelType::i32}, {"float32", PixelType::f32}, {"float64", PixelType::f64}}},
      {"frac", {{"uint8", PixelType::f32}, {"int8", PixelType::f32}, {"int16", PixelType::f32},
                {"uint16", PixelType::f32}, {"int32", PixelType::f64}, {"uint32", PixelType::f64},
                {"int64", PixelType::f64}, {"float32", PixelType::f32}, {"float64", PixelType::f64}}}};
  for (const auto& e : manifest) {
    const std::string file = e["file"], dt = e["dtype"], variant = e["variant"];
    SCOPED_TRACE(file);
    ImageReadResult r;
    ASSERT_NO_THROW(r = read_image_ex(dir / file));
    EXPECT_EQ(pixel_type(r.image), expected_type.at(variant).at(dt));
    EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
    const double slope = e["slope"], inter = e["inter"];
    EXPECT_EQ(r.scaling.applied, variant == "int" || variant == "frac");
    const Image<double> d = to_double(r.image);
    const auto& stored = e["stored"];
    ASSERT_EQ(static_cast<std::size_t>(d.count()), stored.size());
    for (std::size_t i = 0; i < stored.size(); ++i) {
      const std::string s = stored[i];
      double expect;
      if (dt == "int64") expect = slope * static_cast<double>(std::stoll(s)) + inter;
      else if (dt == "uint32") expect = slope * static_cast<double>(std::stoull(s)) + inter;
      else expect = slope * std::stod(s) + inter;
      if (pixel_type(r.image) == PixelType::f32) expect = static_cast<float>(expect);
      ASSERT_EQ(d[static_cast<std::int64_t>(i)], expect) << i;
      const double nib = e["nibabel"][i];
      ASSERT_NEAR(d[static_cast<std::int64_t>(i)], nib, 1e-6 * (1 + std::abs(nib))) << i;
    }
    std::array<std::array<double, 4>, 3> a{};
    for (std::size_t rr = 0; rr < 3; ++rr)
      for (std::size_t c = 0; c < 4; ++c) a[rr][c] = e["affine"][rr][c];
    expect_geometry_of_affine(geometry(r.image), a, 1e-5, file);
    if (e["version"] == 1) expect_matches_itk(r, dir / file, 1e-5, file);
  }
}

// 4D: the time axis as ITK gives it (pixdim[4] in seconds, ms converted); a trailing axis of size
// 1 is dropped; 2D files read as 2D.
TEST(NiftiNibabel, FourDTwoDAndUnits) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel not available";
  const auto dir = test::scratch_dir("nifti_4d");
  ASSERT_TRUE(run_python(dir, R"(
import numpy as np, nibabel as nib
A = np.array([[0, -1.5, 0, 10], [2, 0, 0, -20], [0, 0, 2.5, 30], [0, 0, 0, 1]])
d = (np.arange(3 * 4 * 5 * 6) % 97).astype(np.int16).reshape((3, 4, 5, 6), order='F')
for units, name in (('sec', 's'), ('msec', 'ms')):
    img = nib.Nifti1Image(d, A, dtype=np.int16)
    img.header.set_xyzt_units('mm', units)
    img.header['pixdim'][4] = 2.5 if units == 'sec' else 2500
    img.to_filename(f'4d_{name}.nii.gz')
one = nib.Nifti1Image(d[..., :1], A, dtype=np.int16)
one.to_filename('4d_one.nii')
flat = nib.Nifti1Image(d[:, :, 0, 0], np.diag([0.5, 0.75, 1, 1]), dtype=np.int16)
flat.to_filename('2d.nii')
img = nib.Nifti1Image(d[..., 0], A, dtype=np.int16)
img.header.set_xyzt_units('micron')
img.to_filename('um.nii')
)"));
  for (const std::string name : {"4d_s.nii.gz", "4d_ms.nii.gz"}) {
    const auto r = read_image_ex(dir / name);
    const ImageGeometry& g = geometry(r.image);
    EXPECT_EQ(g.dimension, 4) << name;
    EXPECT_EQ(g.size[3], 6) << name;
    EXPECT_NEAR(g.time_step, 2.5, 1e-12) << name; // seconds
    EXPECT_EQ(g.time_origin, 0) << name;
    EXPECT_EQ(std::get<Image<std::int16_t>>(r.image)[3 * 4 * 5 * 6 - 1], (3 * 4 * 5 * 6 - 1) % 97);
    if (name == "4d_s.nii.gz") {
      expect_matches_itk(r, dir / name, 1e-6, name);
    } else { // ITK 5.2 ignores the time unit (it reads the spatial unit bits for both)
      EXPECT_NEAR(test::itk_reference_read((dir / name).string()).spacing[3], 2500, 1e-9);
    }
  }
  const auto one = read_image_ex(dir / "4d_one.nii");
  EXPECT_EQ(geometry(one.image).dimension, 3);
  expect_matches_itk(one, dir / "4d_one.nii", 1e-6, "4d_one");
  const auto flat = read_image_ex(dir / "2d.nii");
  EXPECT_EQ(geometry(flat.image).dimension, 2);
  EXPECT_EQ(geometry(flat.image).spacing[1], 0.75);
  expect_matches_itk(flat, dir / "2d.nii", 1e-6, "2d");
  // Microns: spacing and origin in mm (ITK scales the spacing only).
  const auto um = read_image_ex(dir / "um.nii");
  EXPECT_NEAR(geometry(um.image).spacing[0], 0.002, 1e-12);
  EXPECT_NEAR(geometry(um.image).origin[0], -0.010, 1e-9);
}

// .hdr/.img pairs (magic ni1 / ni2), NIfTI-1 against ITK's reader; an Analyze 7.5 pair is refused.
TEST(NiftiNibabel, HeaderImagePairs) {
  if (!have_nibabel()) GTEST_SKIP() << "/usr/bin/python3 with nibabel not available";
  const auto dir = test::scratch_dir("nifti_pairs");
  ASSERT_TRUE(run_python(dir, R"(
import numpy as np, nibabel as nib
A = np.array([[0, -1.5, 0, 10], [2, 0, 0, -20], [0, 0, 2.5, 30], [0, 0, 0, 1]])
d = (np.arange(3 * 4 * 5) * 7 - 100).astype(np.int16).reshape((3, 4, 5), order='F')
p = nib.Nifti1Pair(d, A, dtype=np.int16)
p.header.set_slope_inter(2, 5)
p.to_filename('p1.hdr')
nib.Nifti2Pair(d, A, dtype=np.int16).to_filename('p2.hdr')
nib.Nifti2Pair(d, A, dtype=np.int16).to_filename('z2.hdr')
nib.AnalyzeImage(d, A, dtype=np.int16).to_filename('an.hdr')
)"));
  std::array<std::array<double, 4>, 3> a = {{{0, -1.5, 0, 10}, {2, 0, 0, -20}, {0, 0, 2.5, 30}}};
  for (const char* name : {"p1.hdr", "p1.img", "p2.hdr"}) {
    SCOPED_TRACE(name);
    ASSERT_TRUE(is_image_path(dir / name));
    const auto r = read_image_ex(dir / name);
    const Image<double> d = to_double(r.image);
    const bool scaled = name[1] == '1';
    for (std::int64_t k = 0; k < 60; ++k) ASSERT_EQ(d[k], (7.0 * k - 100) * (scaled ? 2 : 1) + (scaled ? 5 : 0));
    expect_geometry_of_affine(geometry(r.image), a, 1e-6, name);
    if (scaled) expect_matches_itk(r, dir / "p1.hdr", 1e-6, name);
  }
  // A gzip-compressed .img.gz beside the .hdr.
  spit(dir / "z2.img.gz", gzip(slurp(dir / "z2.img")));
  fs::remove(dir / "z2.img");
  EXPECT_EQ(to_double(read_image(dir / "z2.hdr"))[59], 7.0 * 59 - 100);
  // A short .img names both files; a missing one too.
  auto img = slurp(dir / "p2.img");
  img.resize(100);
  spit(dir / "p2.img", img);
  auto msg = expect_error<FormatError>([&] { read_image(dir / "p2.hdr"); });
  EXPECT_NE(msg.find("p2.img"), std::string::npos) << msg;
  EXPECT_NE(msg.find("needs 120 bytes"), std::string::npos) << msg;
  fs::remove(dir / "p2.img");
  msg = expect_error<IoError>([&] { read_image(dir / "p2.hdr"); });
  EXPECT_NE(msg.find("p2.img"), std::string::npos) << msg;
  msg = expect_error<FormatError>([&] { read_image(dir / "an.hdr"); });
  EXPECT_NE(msg.find("Analyze 7.5"), std::string::npos) << msg;
  // A pair's header named .nii is refused, and a single-file header in a pair too.
  fs::copy_file(dir / "p1.hdr", dir / "p1.nii");
  msg = expect_error<FormatError>([&] { read_image(dir / "p1.nii"); });
  EXPECT_NE(msg.find(".hdr/.img pair"), std::string::npos) << msg;
}

// ================================================================== more header rules

TEST(NiftiHeader, ByteOrderDoesNotMatter) {
  for (const int v : {1, 2}) {
    Builder little(v), big(v, true);
    for (Builder* b : {&little, &big}) {
      b->scaling(2, 3);
      b->qform(1, {0.1, 0.2, 0.3}, {5, 6, 7});
      b->sform(2, {{{2, 0, 0, 1}, {0, 3, 0, 2}, {0, 0, 4, 3}}});
      b->data_i16(120, [](int k) { return 300 * k - 20000; });
    }
    const auto a = parse_bytes(little.bytes()), b = parse_bytes(big.bytes());
    const auto& ia = std::get<Image<std::int32_t>>(a.image);
    const auto& ib = std::get<Image<std::int32_t>>(b.image);
    EXPECT_EQ(ia.buffer(), ib.buffer()) << v;
    EXPECT_EQ(ia[119], 2 * (300 * 119 - 20000) + 3);
    EXPECT_TRUE(ia.geometry().same_grid(ib.geometry(), 0)) << v;
  }
}

TEST(NiftiHeader, DimensionsAndDatatypes) {
  Builder four;
  four.dims({4, 4, 5, 6, 1});
  EXPECT_EQ(geometry(parse_bytes(four.bytes()).image).dimension, 3);
  Builder five;
  five.dims({5, 4, 5, 2, 1, 3});
  five.data_i16(120, [](int k) { return k; });
  expect_format_error(five.bytes(), "5-dimensional");
  Builder one;
  one.dims({1, 120});
  expect_format_error(one.bytes(), "1-dimensional");
  Builder zero;
  zero.dims({3, 4, 0, 6});
  expect_format_error(zero.bytes(), "dim[2] = 0");
  Builder eight;
  eight.dims({8, 4, 5, 6});
  expect_format_error(eight.bytes(), "dim[0] = 8");
  Builder huge(2);
  huge.dims({3, 2000000000, 2000000000, 2000000000});
  expect_format_error(huge.bytes(), "2^60");
  for (const int code : {32, 1792, 2048}) {
    Builder c;
    c.datatype(code, 64);
    expect_format_error(c.bytes(), "complex");
  }
  Builder f128;
  f128.datatype(1536, 128);
  expect_format_error(f128.bytes(), "float128");
  for (const int code : {0, 1, 255, 3}) {
    Builder c;
    c.datatype(code, 8);
    expect_format_error(c.bytes(), "datatype = " + std::to_string(code));
  }
  Builder bitpix; // the datatype decides; bitpix is only checked
  bitpix.datatype(4, 8);
  const auto r = parse_bytes(bitpix.bytes());
  EXPECT_EQ(std::get<Image<std::int16_t>>(r.image)[119], 119);
  EXPECT_TRUE(has_warning(r, "bitpix = 8"));
}

TEST(NiftiHeader, MagicAnalyzeAndPairs) {
  Builder analyze;
  std::memset(analyze.h.data() + 344, 0, 4);
  expect_format_error(analyze.bytes(), "Analyze 7.5");
  Builder garbage;
  std::memcpy(garbage.h.data() + 344, "n+9\x7f", 4);
  expect_format_error(garbage.bytes(), "n+9\\x7f");
  Builder pair;
  std::memcpy(pair.h.data() + 344, "ni1\0", 4);
  expect_format_error(pair.bytes(), ".hdr/.img pair");
  Builder text(2);
  std::memcpy(text.h.data() + 4, "n+2\0\n\032\n\0", 8);
  expect_format_error(text.bytes(), "text-mode");
  expect_format_error(std::vector<char>(100, 'x'), "sizeof_hdr");
  const Builder whole;
  expect_format_error(std::vector<char>(whole.h.begin(), whole.h.begin() + 300), "truncated NIfTI-1 header");
}

TEST(NiftiData, RgbIsReadAsGreyWithItksWeights) {
  Builder rgb;
  rgb.dims({3, 2, 2, 1});
  rgb.datatype(128, 24);
  rgb.data = {char(255), 0, 0, 0, char(255), 0, 0, 0, char(255), char(10), char(20), char(30)};
  const auto r = parse_bytes(rgb.bytes());
  const auto& g = std::get<Image<std::uint8_t>>(r.image);
  EXPECT_EQ(g[0], static_cast<std::uint8_t>(std::nearbyint(0.2125 * 255)));
  EXPECT_EQ(g[1], static_cast<std::uint8_t>(std::nearbyint(0.7154 * 255)));
  EXPECT_EQ(g[2], static_cast<std::uint8_t>(std::nearbyint(0.0721 * 255)));
  EXPECT_EQ(g[3], static_cast<std::uint8_t>(std::nearbyint(0.2125 * 10 + 0.7154 * 20 + 0.0721 * 30)));
  Builder rgba = rgb;
  rgba.datatype(2304, 32);
  rgba.data = {char(255), 0, 0, char(9), 0, char(255), 0, 0, 0, 0, char(255), 0, 0, 0, 0, 0};
  EXPECT_EQ(std::get<Image<std::uint8_t>>(parse_bytes(rgba.bytes()).image)[1],
            static_cast<std::uint8_t>(std::nearbyint(0.7154 * 255)));
}

TEST(NiftiData, NonFiniteFloatsSurviveAndScale) {
  Builder b;
  b.datatype(16, 32);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  const std::vector<float> v = {0.0f, nan, -inf, 1.5f};
  b.dims({3, 4, 1, 1});
  b.data.assign(16, 0);
  std::memcpy(b.data.data(), v.data(), 16);
  auto im = std::get<Image<float>>(parse_bytes(b.bytes()).image);
  EXPECT_EQ(im[0], 0.0f);
  EXPECT_TRUE(std::isnan(im[1]));
  EXPECT_EQ(im[2], -inf);
  b.scaling(2, 1);
  im = std::get<Image<float>>(parse_bytes(b.bytes()).image);
  EXPECT_EQ(im[0], 1.0f);
  EXPECT_TRUE(std::isnan(im[1]));
  EXPECT_EQ(im[2], -inf);
  EXPECT_EQ(im[3], 4.0f);
}

TEST(NiftiData, ContentDecidesCompression) {
  const auto dir = test::scratch_dir("nifti_gz_names");
  Builder b;
  spit(dir / "plain.nii.gz", b.bytes());
  spit(dir / "packed.nii", gzip(b.bytes()));
  for (const char* name : {"plain.nii.gz", "packed.nii"}) {
    const auto r = read_image_ex(dir / name);
    EXPECT_EQ(std::get<Image<std::int16_t>>(r.image)[119], 119) << name;
    EXPECT_TRUE(has_warning(r, "gzip-compressed despite")) << name;
  }
  // Two gzip members in a row (as `cat a.gz b.gz` makes) are one stream.
  const auto all = b.bytes();
  const std::vector<char> first(all.begin(), all.begin() + 400), second(all.begin() + 400, all.end());
  std::vector<char> two = gzip(first);
  const auto g2 = gzip(second);
  two.insert(two.end(), g2.begin(), g2.end());
  spit(dir / "two.nii.gz", two);
  EXPECT_EQ(std::get<Image<std::int16_t>>(read_image(dir / "two.nii.gz"))[119], 119);
}

TEST(NiftiHeader, MemoryLimitBeforeAllocating) {
  Builder big;
  big.dims({3, 2000, 2000, 2000});
  const auto msg = expect_error<InputError>([&] {
    detail::read_nifti_memory(std::as_bytes(std::span<const char>(big.bytes())), "big.nii", {.max_bytes = 1 << 20});
  });
  EXPECT_NE(msg.find("big.nii"), std::string::npos) << msg;
}

// The memory-only entry point fuzz targets call: random corruption of a valid header gives an
// anatomesh error or an image, never anything else.
TEST(NiftiHeader, CorruptHeadersGiveErrorsOnly) {
  std::mt19937 rng(12345);
  for (const int v : {1, 2}) {
    Builder base(v);
    base.scaling(2, -3);
    base.qform(1, {0.1, 0.2, 0.3}, {1, 2, 3});
    base.sform(1, {{{2, 0, 0, 1}, {0, 3, 0, 2}, {0, 0, 4, 3}}});
    const std::vector<char> good = base.bytes();
    int images = 0;
    for (int it = 0; it < 3000; ++it) {
      std::vector<char> b = good;
      const int flips = 1 + static_cast<int>(rng() % 4);
      for (int f = 0; f < flips; ++f) b[rng() % (v == 1 ? 352 : 544)] = static_cast<char>(rng());
      if (rng() % 8 == 0) b.resize(rng() % b.size());
      try {
        detail::read_nifti_memory(std::as_bytes(std::span<const char>(b)), "fuzz.nii", {.max_bytes = 64 << 20});
        ++images;
      } catch (const Error&) {
      }
    }
    EXPECT_GT(images, 0);
  }
}

// ================================================================== CLI

// `info` on a CT-like int16 file with scl_inter −1024 shows Hounsfield units.
TEST(NiftiCli, InfoShowsTheScaledRange) {
  if (!fs::exists(test::cli_path())) GTEST_SKIP() << "the anatomesh executable is not built";
  const auto dir = test::scratch_dir("nifti_cli");
  Builder b;
  b.dims({3, 16, 16, 16});
  b.data_i16(4096, [](int k) { return k; }); // 0..4095 stored
  b.scaling(1, -1024);
  b.qform(1, {0, 0, 0}, {0, 0, 0});
  const fs::path f = b.write(dir, "ct.nii.gz", true);
  const auto r = test::run_cli("info --json '" + f.string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["min"], -1024);
  EXPECT_EQ(j["max"], 3071);
  EXPECT_EQ(j["pixel_type"], "i16");
  EXPECT_EQ(j["scaling"]["intercept"], -1024);
  EXPECT_EQ(j["scaling"]["slope"], 1);
  EXPECT_EQ(j["scaling"]["stored_type"], "i16");
  const auto text = test::run_cli("info '" + f.string() + "'");
  EXPECT_NE(text.out.find("-1024 / 3071"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("stored i16 x 1 - 1024"), std::string::npos) << text.out;
  // A warning goes to stderr, one line, naming the file.
  Builder w;
  w.scaling(0, 5);
  const fs::path wf = w.write(dir, "slope0.nii");
  const auto rw = test::run_cli("info '" + wf.string() + "'");
  EXPECT_EQ(rw.exit_code, 0) << rw.err;
  EXPECT_NE(rw.err.find("anatomesh: warning: '" + wf.string() + "': scl_slope = 0"), std::string::npos) << rw.err;
}
