// The readers behind ITK (MetaImage, NRRD, PNG, TIFF, DICOM) on malformed files: every file is
// built byte by byte here, and each class of defect must end in a one-line error naming the file
// (no crash, hang, silent default or output on stderr), while the well-formed variants read the
// values the test wrote.
#include "anatomesh/core/error.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"
#include "io/detail/meta_nrrd_check.hpp"
#include "io/detail/png_check.hpp"
#include "io/detail/tiff_check.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <zlib.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <random>
#include <vector>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {

void spit(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}
std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

/// 0, 1, ..., n-1 as bytes.
std::string arange(int n) {
  std::string s;
  for (int k = 0; k < n; ++k) s += static_cast<char>(k);
  return s;
}

std::string zlib_of(const std::string& raw) {
  uLongf n = compressBound(static_cast<uLong>(raw.size()));
  std::string out(n, '\0');
  EXPECT_EQ(compress2(reinterpret_cast<Bytef*>(out.data()), &n, reinterpret_cast<const Bytef*>(raw.data()),
                      static_cast<uLong>(raw.size()), 9),
            Z_OK);
  out.resize(n);
  return out;
}

std::string gzip_of(const std::string& raw) {
  z_stream z{};
  EXPECT_EQ(deflateInit2(&z, 9, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&z, static_cast<uLong>(raw.size())) + 32, '\0');
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(raw.data()));
  z.avail_in = static_cast<uInt>(raw.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&z, Z_FINISH), Z_STREAM_END);
  out.resize(z.total_out);
  deflateEnd(&z);
  return out;
}

/// Runs `f`, which must throw E; checks that the message is one line naming `name` and that
/// nothing was printed on stderr. Returns the message.
template <class E, class F> std::string refused(const std::string& name, F&& f) {
  testing::internal::CaptureStderr();
  std::string msg;
  try {
    f();
    ADD_FAILURE() << name << ": no exception";
  } catch (const E& e) {
    msg = e.what();
  } catch (const std::exception& e) {
    msg = e.what();
    ADD_FAILURE() << name << ": wrong exception type: " << msg;
  }
  const std::string printed = testing::internal::GetCapturedStderr();
  EXPECT_EQ(printed, "") << name;
  EXPECT_NE(msg.find(name), std::string::npos) << name << ": " << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << name << ": " << msg;
  return msg;
}

template <class F> std::string format_error(const std::string& name, F&& f) {
  return refused<FormatError>(name, std::forward<F>(f));
}

bool has(const std::string& msg, const std::string& part) { return msg.find(part) != std::string::npos; }

/// arange(24) u8 as 2×3×4 with spacing (2,3,4): the positive rows of the format tests.
void expect_arange24(const AnyImage& img, const std::string& what) {
  ASSERT_EQ(pixel_type(img), PixelType::u8) << what;
  const auto& im = std::get<Image<std::uint8_t>>(img);
  ASSERT_EQ(im.count(), 24) << what;
  EXPECT_EQ(im.geometry().size[0], 2) << what;
  EXPECT_EQ(im.geometry().size[1], 3) << what;
  EXPECT_EQ(im.geometry().size[2], 4) << what;
  for (std::int64_t k = 0; k < 24; ++k) ASSERT_EQ(im[k], k) << what << " voxel " << k;
  EXPECT_NEAR(im.geometry().spacing[0], 2, 1e-12) << what;
  EXPECT_NEAR(im.geometry().spacing[1], 3, 1e-12) << what;
  EXPECT_NEAR(im.geometry().spacing[2], 4, 1e-12) << what;
}

const std::string kMeta = "ObjectType = Image\nNDims = 3\nDimSize = 2 3 4\nElementSpacing = 2 3 4\n"
                          "ElementType = MET_UCHAR\n";
const std::string kNrrd = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 3 4\n";

// ------------------------------------------------------------------ PNG bytes

void be32(std::string& s, std::uint32_t v) {
  for (int k = 3; k >= 0; --k) s += static_cast<char>((v >> (8 * k)) & 0xff);
}
std::string chunk(const std::string& type, const std::string& data) {
  std::string c;
  be32(c, static_cast<std::uint32_t>(data.size()));
  const std::string td = type + data;
  c += td;
  be32(c, static_cast<std::uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(td.data()), static_cast<uInt>(td.size()))));
  return c;
}
std::string ihdr(std::uint32_t w, std::uint32_t h, int depth, int colour, int interlace = 0) {
  std::string d;
  be32(d, w);
  be32(d, h);
  d += static_cast<char>(depth);
  d += static_cast<char>(colour);
  d += '\0';
  d += '\0';
  d += static_cast<char>(interlace);
  return chunk("IHDR", d);
}
const std::string kPngSig = "\x89PNG\r\n\x1a\n";

/// A 5×3 grey 8-bit PNG holding 10·k.
std::string grey_png(const std::string& idat_override = {}, bool with_idat = true) {
  std::string rows;
  for (int y = 0; y < 3; ++y) {
    rows += '\0';
    for (int x = 0; x < 5; ++x) rows += static_cast<char>(10 * (y * 5 + x));
  }
  std::string png = kPngSig + ihdr(5, 3, 8, 0);
  if (with_idat) png += chunk("IDAT", idat_override.empty() ? zlib_of(rows) : idat_override);
  return png + chunk("IEND", "");
}

// ------------------------------------------------------------------ DICOM bytes

void le16(std::string& s, std::uint32_t v) {
  s += static_cast<char>(v & 0xff);
  s += static_cast<char>((v >> 8) & 0xff);
}
void le32(std::string& s, std::uint32_t v) {
  le16(s, v & 0xffff);
  le16(s, v >> 16);
}
/// An explicit-VR little-endian element.
std::string el(std::uint32_t g, std::uint32_t e, const std::string& vr, std::string value) {
  if (value.size() % 2) value += (vr == "UI" || vr == "OB" ? '\0' : ' ');
  std::string s;
  le16(s, g);
  le16(s, e);
  s += vr;
  if (vr == "OB" || vr == "OW" || vr == "SQ" || vr == "UN" || vr == "UT") {
    le16(s, 0);
    le32(s, static_cast<std::uint32_t>(value.size()));
  } else {
    le16(s, static_cast<std::uint32_t>(value.size()));
  }
  return s + value;
}
std::string us(std::uint32_t v) {
  std::string s;
  le16(s, v);
  return s;
}

struct DicomSlice {
  double z = 0;
  int instance = 1;
  std::string spacing = "0.5\\0.5";
  std::string orientation = "1\\0\\0\\0\\1\\0";
};

/// A 4×3 MR slice of u16 values 100·instance + k.
std::string dicom_slice(const DicomSlice& d) {
  const std::string uid = "1.2.826.0.1.3680043.2.1125.1." + std::to_string(d.instance);
  std::string ds;
  ds += el(0x0008, 0x0016, "UI", "1.2.840.10008.5.1.4.1.1.4");
  ds += el(0x0008, 0x0018, "UI", uid);
  ds += el(0x0008, 0x0060, "CS", "MR");
  ds += el(0x0018, 0x0050, "DS", "2");
  ds += el(0x0020, 0x000D, "UI", "1.2.826.0.1.3680043.2.1125.2");
  ds += el(0x0020, 0x000E, "UI", "1.2.826.0.1.3680043.2.1125.3");
  ds += el(0x0020, 0x0013, "IS", std::to_string(d.instance));
  char ipp[64];
  std::snprintf(ipp, sizeof ipp, "0\\0\\%g", d.z);
  ds += el(0x0020, 0x0032, "DS", ipp);
  ds += el(0x0020, 0x0037, "DS", d.orientation);
  ds += el(0x0028, 0x0002, "US", us(1));
  ds += el(0x0028, 0x0004, "CS", "MONOCHROME2");
  ds += el(0x0028, 0x0010, "US", us(3)); // rows
  ds += el(0x0028, 0x0011, "US", us(4)); // columns
  ds += el(0x0028, 0x0030, "DS", d.spacing);
  ds += el(0x0028, 0x0100, "US", us(16));
  ds += el(0x0028, 0x0101, "US", us(16));
  ds += el(0x0028, 0x0102, "US", us(15));
  ds += el(0x0028, 0x0103, "US", us(0));
  std::string px;
  for (int k = 0; k < 12; ++k) le16(px, static_cast<std::uint32_t>(100 * d.instance + k));
  ds += el(0x7FE0, 0x0010, "OW", px);
  std::string meta;
  meta += el(0x0002, 0x0001, "OB", std::string("\0\1", 2));
  meta += el(0x0002, 0x0002, "UI", "1.2.840.10008.5.1.4.1.1.4");
  meta += el(0x0002, 0x0003, "UI", uid);
  meta += el(0x0002, 0x0010, "UI", "1.2.840.10008.1.2.1");
  meta += el(0x0002, 0x0012, "UI", "1.2.826.0.1.3680043.2.1125.9");
  std::string len;
  le32(len, static_cast<std::uint32_t>(meta.size()));
  return std::string(128, '\0') + "DICM" + el(0x0002, 0x0000, "UL", len) + meta + ds;
}

} // namespace

// ================================================================== MetaImage

TEST(ReaderSafetyMeta, NegativeNDimsIsRefusedAtOnce) {
  // MetaIO loops forever on NDims = -1.
  const auto dir = test::scratch_dir("rs_meta_ndims");
  for (const char* nd : {"-1", "0", "5", "11", "x"}) {
    const std::string name = std::string("ndims") + nd + ".mha";
    spit(dir / name, "ObjectType = Image\nNDims = " + std::string(nd) +
                         "\nDimSize = 2 3 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n" + arange(24));
    const auto t0 = std::chrono::steady_clock::now();
    const auto msg = format_error(name, [&] { read_image(dir / name); });
    EXPECT_TRUE(has(msg, "NDims")) << msg;
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
  }
}

TEST(ReaderSafetyMeta, ListOrPatternNamingMissingOrTooFewFilesIsRefused) {
  // ITK 5.2 reads the missing slices as zeros (exit 0, all-zero image).
  const auto dir = test::scratch_dir("rs_meta_list");
  for (int k = 0; k < 2; ++k) spit(dir / ("s" + std::to_string(k) + ".raw"), arange(24).substr(6 * k, 6));
  spit(dir / "list.mhd", kMeta + "ElementDataFile = LIST\ns0.raw\ns1.raw\n");
  auto msg = format_error("list.mhd", [&] { read_image(dir / "list.mhd"); });
  EXPECT_TRUE(has(msg, "names 2 files, the image needs 4")) << msg;
  spit(dir / "list4.mhd", kMeta + "ElementDataFile = LIST\ns0.raw\ns1.raw\ns2.raw\ns3.raw\n");
  msg = refused<IoError>("list4.mhd", [&] { read_image(dir / "list4.mhd"); });
  EXPECT_TRUE(has(msg, "s2.raw")) << msg;
  spit(dir / "pat.mhd", kMeta + "ElementDataFile = q%03d.raw 0 3 1\n");
  msg = refused<IoError>("pat.mhd", [&] { read_image(dir / "pat.mhd"); });
  EXPECT_TRUE(has(msg, "q000.raw")) << msg;
  spit(dir / "patcount.mhd", kMeta + "ElementDataFile = s%d.raw 0 1 1\n");
  msg = format_error("patcount.mhd", [&] { read_image(dir / "patcount.mhd"); });
  EXPECT_TRUE(has(msg, "names 2 files")) << msg;
  spit(dir / "listneg.mhd", kMeta + "ElementDataFile = LIST -1\ns0.raw\ns1.raw\n");
  format_error("listneg.mhd", [&] { read_image(dir / "listneg.mhd"); });
  // A slice file of the wrong length.
  spit(dir / "s2.raw", arange(24).substr(12, 6));
  spit(dir / "s3.raw", arange(24).substr(18, 5));
  msg = format_error("list4.mhd", [&] { read_image(dir / "list4.mhd"); });
  EXPECT_TRUE(has(msg, "s3.raw")) << msg;
}

TEST(ReaderSafetyMeta, ListPatternAndLocalReadTheValuesWritten) {
  const auto dir = test::scratch_dir("rs_meta_good");
  const std::string v = arange(24);
  for (int k = 0; k < 4; ++k) {
    spit(dir / ("sl" + std::string(k < 10 ? "00" : "0") + std::to_string(k) + ".raw"), v.substr(6 * static_cast<std::size_t>(k), 6));
  }
  spit(dir / "pattern.mhd", kMeta + "ElementDataFile = sl%03d.raw 0 3 1\n");
  expect_arange24(read_image(dir / "pattern.mhd"), "pattern");
  spit(dir / "list.mhd", kMeta + "ElementDataFile = LIST\nsl000.raw\nsl001.raw\nsl002.raw\nsl003.raw\n");
  expect_arange24(read_image(dir / "list.mhd"), "list");
  spit(dir / "local.mha", kMeta + "ElementDataFile = LOCAL\n" + v);
  expect_arange24(read_image(dir / "local.mha"), "local");
  const std::string z = zlib_of(v);
  spit(dir / "zlocal.mha", kMeta + "CompressedData = True\nCompressedDataSize = " + std::to_string(z.size()) +
                               "\nElementDataFile = LOCAL\n" + z);
  expect_arange24(read_image(dir / "zlocal.mha"), "compressed local");
}

TEST(ReaderSafetyMeta, CompressedDataThatIsNotExactlyTheImageIsRefused) {
  const auto dir = test::scratch_dir("rs_meta_z");
  std::mt19937 rng(3);
  std::string raw(2 * 3 * 4 * 50, '\0');
  for (auto& c : raw) c = static_cast<char>(rng() % 7);
  const std::string hdr = "ObjectType = Image\nNDims = 3\nDimSize = 10 15 8\nElementType = MET_UCHAR\n";
  // CompressedData over raw bytes: ITK returns an all-zero image.
  spit(dir / "raw_as_z.mha", hdr + "CompressedData = True\nElementDataFile = LOCAL\n" + raw);
  auto msg = format_error("raw_as_z.mha", [&] { read_image(dir / "raw_as_z.mha"); });
  EXPECT_TRUE(has(msg, "CompressedDataSize")) << msg;
  spit(dir / "raw_as_z2.mha", hdr + "CompressedData = True\nCompressedDataSize = " + std::to_string(raw.size()) +
                                  "\nElementDataFile = LOCAL\n" + raw);
  msg = format_error("raw_as_z2.mha", [&] { read_image(dir / "raw_as_z2.mha"); });
  EXPECT_TRUE(has(msg, "compressed")) << msg;
  // A zlib stream cut in half: ITK returns 88 % garbage.
  const std::string z = zlib_of(raw);
  const std::string half = z.substr(0, z.size() / 2);
  spit(dir / "cut.mha", hdr + "CompressedData = True\nCompressedDataSize = " + std::to_string(half.size()) +
                            "\nElementDataFile = LOCAL\n" + half);
  msg = format_error("cut.mha", [&] { read_image(dir / "cut.mha"); });
  EXPECT_TRUE(has(msg, "truncated or corrupt compressed")) << msg;
  // A stream of the wrong image size (a different DimSize).
  const std::string small = zlib_of(raw.substr(0, raw.size() - 1));
  spit(dir / "short.mha", hdr + "CompressedData = True\nCompressedDataSize = " + std::to_string(small.size()) +
                              "\nElementDataFile = LOCAL\n" + small);
  msg = format_error("short.mha", [&] { read_image(dir / "short.mha"); });
  EXPECT_TRUE(has(msg, "decompresses to " + std::to_string(raw.size() - 1) + " bytes")) << msg;
  // And the exact stream reads back.
  spit(dir / "good.mha", hdr + "CompressedData = True\nCompressedDataSize = " + std::to_string(z.size()) +
                             "\nElementDataFile = LOCAL\n" + z);
  const auto img = std::get<Image<std::uint8_t>>(read_image(dir / "good.mha"));
  for (std::int64_t k = 0; k < img.count(); ++k) ASSERT_EQ(img[k], static_cast<std::uint8_t>(raw[static_cast<std::size_t>(k)]));
}

TEST(ReaderSafetyMeta, StringAndUnknownElementTypesAreRefused) {
  // MET_STRING is read as signed chars by ITK; unknown types give "UNKNOWNCOMPONENTTYPE".
  const auto dir = test::scratch_dir("rs_meta_type");
  for (const char* t : {"MET_STRING", "MET_FOO", "MET_CHAR_STRING"}) {
    const std::string name = std::string(t) + ".mha";
    spit(dir / name, "NDims = 3\nDimSize = 2 3 4\nElementType = " + std::string(t) + "\nElementDataFile = LOCAL\n" +
                         arange(24));
    const auto msg = format_error(name, [&] { read_image(dir / name); });
    EXPECT_TRUE(has(msg, "ElementType")) << msg;
    EXPECT_FALSE(has(msg, "UNKNOWNCOMPONENTTYPE")) << msg;
  }
}

TEST(ReaderSafetyMeta, HeaderFieldsOutOfRangeAreRefused) {
  const auto dir = test::scratch_dir("rs_meta_fields");
  struct Case {
    const char* name;
    std::string header;
    std::string data;
    const char* says;
  };
  const std::string v = arange(24);
  const std::string t = "NDims = 3\nDimSize = 2 3 4\nElementType = MET_UCHAR\n";
  const Case cases[] = {
      {"nan_spacing.mha", t + "ElementSpacing = nan 1 1\nElementDataFile = LOCAL\n", v, "ElementSpacing"},
      {"zero_spacing.mha", t + "ElementSpacing = 1 0 1\nElementDataFile = LOCAL\n", v, "ElementSpacing"},
      {"skew.mha", t + "TransformMatrix = 1 0 0 0.5 1 0 0 0 1\nElementDataFile = LOCAL\n", v, "orthonormal"},
      {"nan_offset.mha", t + "Offset = 0 nan 0\nElementDataFile = LOCAL\n", v, "Offset"},
      {"dim0.mha", "NDims = 3\nDimSize = 2 0 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", v, "DimSize"},
      {"dimneg.mha", "NDims = 3\nDimSize = 2 -3 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", v, "DimSize"},
      {"dimcount.mha", "NDims = 3\nDimSize = 2 3\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", v, "DimSize"},
      {"channels.mha", t + "ElementNumberOfChannels = 65\nElementDataFile = LOCAL\n", v, "ElementNumberOfChannels"},
      {"short.mha", t + "ElementDataFile = LOCAL\n", v.substr(0, 10), "truncated"},
      {"long.mha", t + "ElementDataFile = LOCAL\n", v + "xx", "too long"},
      {"nodata.mha", t, "", "ElementDataFile"},
  };
  for (const Case& c : cases) {
    spit(dir / c.name, c.header + c.data);
    const auto msg = format_error(c.name, [&] { read_image(dir / c.name); });
    EXPECT_TRUE(has(msg, c.says)) << c.name << ": " << msg;
  }
  // ElementDataFile must be the last field of a detached header.
  spit(dir / "d.raw", v);
  spit(dir / "notlast.mhd", t + "ElementDataFile = d.raw\nElementSpacing = 1 1 1\n");
  EXPECT_TRUE(has(format_error("notlast.mhd", [&] { read_image(dir / "notlast.mhd"); }), "last"));
  // A huge DimSize product is refused before anything is allocated.
  spit(dir / "huge.mha", "NDims = 3\nDimSize = 2147483648 2147483648 2147483648\nElementType = MET_DOUBLE\n"
                         "ElementDataFile = LOCAL\n");
  format_error("huge.mha", [&] { read_image(dir / "huge.mha"); });
}

TEST(ReaderSafetyMeta, DataFilesOutsideTheHeadersFolderNeedTheOption) {
  const auto dir = test::scratch_dir("rs_meta_ext");
  fs::create_directories(dir / "hdr");
  fs::create_directories(dir / "other");
  spit(dir / "other" / "data.raw", arange(24));
  const fs::path abs = fs::absolute(dir / "other" / "data.raw");
  spit(dir / "hdr" / "abs.mhd", kMeta + "ElementDataFile = " + abs.string() + "\n");
  spit(dir / "hdr" / "up.mhd", kMeta + "ElementDataFile = ../other/data.raw\n");
  for (const char* name : {"abs.mhd", "up.mhd"}) {
    const auto msg = format_error(name, [&] { read_image(dir / "hdr" / name); });
    EXPECT_TRUE(has(msg, "--allow-external-data")) << msg;
    EXPECT_TRUE(has(msg, "outside")) << msg;
    expect_arange24(read_image(dir / "hdr" / name, {.allow_external_data = true}), name);
  }
  // A link inside the folder that leads out of it.
  std::error_code ec;
  fs::create_symlink(abs, dir / "hdr" / "link.raw", ec);
  if (!ec) {
    spit(dir / "hdr" / "link.mhd", kMeta + "ElementDataFile = link.raw\n");
    EXPECT_TRUE(has(format_error("link.mhd", [&] { read_image(dir / "hdr" / "link.mhd"); }), "--allow-external-data"));
  }
  // The CLI: refused with the flag's name, read with it.
  const auto r = test::run_cli("info '" + (dir / "hdr" / "up.mhd").string() + "'");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_TRUE(has(r.err, "--allow-external-data")) << r.err;
  const auto ok = test::run_cli("info --allow-external-data '" + (dir / "hdr" / "up.mhd").string() + "'");
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
}

// ================================================================== NRRD

TEST(ReaderSafetyNrrd, GeometryThatItkWouldReplaceByDefaultsIsRefused) {
  const auto dir = test::scratch_dir("rs_nrrd_geom");
  const std::string v = arange(24);
  struct Case {
    const char* name;
    std::string fields;
    const char* says;
  };
  const Case cases[] = {
      {"nan.nrrd", "spacings: nan 1 1\n", "spacings"},
      {"zero.nrrd", "spacings: 1 0 1\n", "spacings"},
      {"none.nrrd", "space: left-posterior-superior\nspace directions: (1,0,0) none (0,0,1)\n", "none"},
      {"allnone.nrrd", "space: left-posterior-superior\nspace directions: none none none\n", "none"},
      {"nandir.nrrd", "space: left-posterior-superior\nspace directions: (1,0,0) (0,nan,0) (0,0,1)\n", "finite"},
      {"skew.nrrd", "space: left-posterior-superior\nspace directions: (1,0,0) (1,1,0) (0,0,1)\n", "orthogonal"},
      {"nanorigin.nrrd", "space: left-posterior-superior\nspace origin: (0,nan,0)\n", "origin"},
  };
  for (const Case& c : cases) {
    spit(dir / c.name, kNrrd + c.fields + "encoding: raw\n\n" + v);
    const auto msg = format_error(c.name, [&] { read_image(dir / c.name); });
    EXPECT_TRUE(has(msg, c.says)) << c.name << ": " << msg;
  }
}

TEST(ReaderSafetyNrrd, SizesEncodingsAndCountsAreChecked) {
  const auto dir = test::scratch_dir("rs_nrrd_sizes");
  const std::string v = arange(24);
  struct Case {
    const char* name;
    std::string bytes;
    const char* says;
  };
  const Case cases[] = {
      // 2^64 + 12 wraps to 12 in an unchecked parser.
      {"wrap.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 18446744073709551628 1\nencoding: raw\n\n" + v, "sizes"},
      {"zero.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 0 4\nencoding: raw\n\n" + v, "sizes"},
      {"d16.nrrd", "NRRD0004\ntype: uint8\ndimension: 16\nsizes: 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 24\nencoding: raw\n\n" + v,
       "dimension"},
      {"d17.nrrd", "NRRD0004\ntype: uint8\ndimension: 17\nsizes: 24\nencoding: raw\n\n" + v, "dimension"},
      {"bz.nrrd", kNrrd + "encoding: bzip2\n\n" + v, "bzip2"},
      {"noendian.nrrd", "NRRD0004\ntype: int16\ndimension: 3\nsizes: 2 3 2\nencoding: raw\n\n" + v, "endian"},
      {"short.nrrd", kNrrd + "encoding: raw\n\n" + v.substr(0, 20), "truncated"},
      {"long.nrrd", kNrrd + "encoding: raw\n\n" + v + "x", "too long"},
      {"gzcut.nrrd", kNrrd + "encoding: gzip\n\n" + gzip_of(v).substr(0, 15), "compressed"},
      {"block.nrrd", "NRRD0004\ntype: block\ndimension: 1\nsizes: 24\nencoding: raw\n\n" + v, "type"},
      {"nomagic.nrrd", "NRRDXXXX\n", "NRRD"},
  };
  for (const Case& c : cases) {
    spit(dir / c.name, c.bytes);
    const auto msg = format_error(c.name, [&] { read_image(dir / c.name); });
    EXPECT_TRUE(has(msg, c.says)) << c.name << ": " << msg;
  }
  // bzip2 says what to do.
  EXPECT_TRUE(has(format_error("bz.nrrd", [&] { read_image(dir / "bz.nrrd"); }), "gzip"));
}

TEST(ReaderSafetyNrrd, DetachedDataRules) {
  const auto dir = test::scratch_dir("rs_nrrd_detached");
  fs::create_directories(dir / "hdr");
  spit(dir / "outside.raw", arange(24));
  const std::string base = kNrrd + "spacings: 2 3 4\nencoding: raw\n";
  spit(dir / "hdr" / "abs.nhdr", base + "data file: " + fs::absolute(dir / "outside.raw").string() + "\n");
  spit(dir / "hdr" / "up.nhdr", base + "data file: ../outside.raw\n");
  for (const char* name : {"abs.nhdr", "up.nhdr"}) {
    EXPECT_TRUE(has(format_error(name, [&] { read_image(dir / "hdr" / name); }), "--allow-external-data"));
    expect_arange24(read_image(dir / "hdr" / name, {.allow_external_data = true}), name);
  }
  // A missing data file: named, instead of NrrdIO's "nrrdLoad: trouble reading".
  spit(dir / "hdr" / "missing.nhdr", base + "data file: nothere.raw\n");
  const auto msg = refused<IoError>("missing.nhdr", [&] { read_image(dir / "hdr" / "missing.nhdr"); });
  EXPECT_TRUE(has(msg, "nothere.raw")) << msg;
  EXPECT_FALSE(has(msg, "trouble")) << msg;
  // LIST with 2 of 4 names.
  for (int k = 0; k < 4; ++k) spit(dir / "hdr" / ("s" + std::to_string(k) + ".raw"), arange(24).substr(6 * static_cast<std::size_t>(k), 6));
  spit(dir / "hdr" / "list2.nhdr", base + "data file: LIST\ns0.raw\ns1.raw\n");
  EXPECT_TRUE(has(format_error("list2.nhdr", [&] { read_image(dir / "hdr" / "list2.nhdr"); }), "names 2 files"));
}

TEST(ReaderSafetyNrrd, HexAsciiListPatternAndSpacingsReadTheValuesWritten) {
  const auto dir = test::scratch_dir("rs_nrrd_good");
  std::string hex, ascii;
  for (int k = 0; k < 24; ++k) {
    char b[8];
    std::snprintf(b, sizeof b, "%02x%s", k, k % 8 == 7 ? "\n" : "");
    hex += b;
    ascii += std::to_string(k) + (k % 6 == 5 ? "\n" : " ");
  }
  spit(dir / "hex.nrrd", kNrrd + "spacings: 2 3 4\nencoding: hex\n\n" + hex);
  expect_arange24(read_image(dir / "hex.nrrd"), "hex");
  spit(dir / "ascii.nrrd", kNrrd + "spacings: 2 3 4\nencoding: ascii\n\n" + ascii);
  expect_arange24(read_image(dir / "ascii.nrrd"), "ascii");
  spit(dir / "raw.nrrd", kNrrd + "spacings: 2 3 4\nencoding: raw\n\n" + arange(24));
  expect_arange24(read_image(dir / "raw.nrrd"), "spacings");
  spit(dir / "gz.nrrd", kNrrd + "spacings: 2 3 4\nencoding: gzip\n\n" + gzip_of(arange(24)));
  expect_arange24(read_image(dir / "gz.nrrd"), "gzip");
  for (int k = 0; k < 4; ++k) spit(dir / ("sl" + std::to_string(k) + ".raw"), arange(24).substr(6 * static_cast<std::size_t>(k), 6));
  spit(dir / "list.nhdr", kNrrd + "spacings: 2 3 4\nencoding: raw\ndata file: LIST\nsl0.raw\nsl1.raw\nsl2.raw\nsl3.raw\n");
  expect_arange24(read_image(dir / "list.nhdr"), "list");
  spit(dir / "pattern.nhdr", kNrrd + "spacings: 2 3 4\nencoding: raw\ndata file: sl%d.raw 0 3 1\n");
  expect_arange24(read_image(dir / "pattern.nhdr"), "pattern");
  // Short text data are refused.
  spit(dir / "hexshort.nrrd", kNrrd + "encoding: hex\n\n" + hex.substr(0, 20));
  format_error("hexshort.nrrd", [&] { read_image(dir / "hexshort.nrrd"); });
  spit(dir / "asciishort.nrrd", kNrrd + "encoding: ascii\n\n1 2 3\n");
  format_error("asciishort.nrrd", [&] { read_image(dir / "asciishort.nrrd"); });
}

// ================================================================== PNG

TEST(ReaderSafetyPng, MalformedStructureIsRefusedBeforeLibpng) {
  // Each of these made libpng longjmp and ITK abort.
  const auto dir = test::scratch_dir("rs_png");
  const std::string good = grey_png();
  std::string bad_crc = good;
  bad_crc[8 + 8 + 13 + 3] ^= 0x55; // last CRC byte of IHDR
  std::string no_plte = kPngSig + ihdr(5, 3, 8, 3) + chunk("IDAT", zlib_of(std::string(18, '\0'))) + chunk("IEND", "");
  struct Case {
    const char* name;
    std::string bytes;
    const char* says;
  };
  const Case cases[] = {
      {"cut8.png", good.substr(0, 8), "truncated"},
      {"cut20.png", good.substr(0, 20), "truncated"},
      {"cut33.png", good.substr(0, 33), "truncated"},
      {"crc.png", bad_crc, "CRC"},
      {"width0.png", kPngSig + ihdr(0, 3, 8, 0) + chunk("IDAT", zlib_of("x")) + chunk("IEND", ""), "width"},
      {"huge_side.png", kPngSig + ihdr(2147483647u, 2147483647u, 8, 0) + chunk("IDAT", zlib_of("x")) + chunk("IEND", ""),
       "width"},
      {"depth3.png", kPngSig + ihdr(5, 3, 3, 0) + chunk("IDAT", zlib_of("x")) + chunk("IEND", ""), "bit depth"},
      {"colour5.png", kPngSig + ihdr(5, 3, 8, 5) + chunk("IDAT", zlib_of("x")) + chunk("IEND", ""), "colour type"},
      {"noplte.png", no_plte, "PLTE"},
      {"noidat.png", grey_png({}, false), "IDAT"},
      {"cutidat.png", grey_png(zlib_of(std::string(18, '\0')).substr(0, 6)), "IDAT"},
      {"shortidat.png", grey_png(zlib_of(std::string(17, '\0'))), "IDAT"},
      {"filter9.png", grey_png(zlib_of(std::string(1, '\x09') + std::string(17, '\0'))), "filter"},
      {"noiend.png", good.substr(0, good.size() - 12), "IEND"},
  };
  for (const Case& c : cases) {
    spit(dir / c.name, c.bytes);
    const auto msg = format_error(c.name, [&] { read_image(dir / c.name); });
    EXPECT_TRUE(has(msg, c.says)) << c.name << ": " << msg;
  }
  // The well-formed file reads its values.
  spit(dir / "good.png", good);
  const auto img = std::get<Image<std::uint8_t>>(read_image(dir / "good.png"));
  ASSERT_EQ(img.count(), 15);
  for (std::int64_t k = 0; k < 15; ++k) EXPECT_EQ(img[k], 10 * k);
}

TEST(ReaderSafetyPng, HugeImageIsRefusedBeforeAllocating) {
  const auto dir = test::scratch_dir("rs_png_huge");
  spit(dir / "big.png", kPngSig + ihdr(100000, 100000, 16, 6) + chunk("IDAT", zlib_of("x")) + chunk("IEND", ""));
  const auto msg = refused<InputError>("big.png", [&] { read_image(dir / "big.png", {.max_bytes = 1u << 30}); });
  EXPECT_TRUE(has(msg, "100000×100000")) << msg;
  // Under a limit it allows, it is still refused (its IDAT stream is far too short), without
  // allocating.
  format_error("big.png", [&] { read_image(dir / "big.png", {.max_bytes = std::uint64_t{1} << 40}); });
}

TEST(ReaderSafetyPng, InterlacedSizesFollowAdam7) {
  // 5×3 8-bit grey, Adam7: passes of 1×1, 1×1, none, 1×1, 3×1, 2×2 and 5×1 pixels, each row
  // with its filter byte.
  std::string rows = std::string(2, '\0') + std::string(2, '\0') + std::string(2, '\0') + std::string(4, '\0') +
                     std::string(2 * 3, '\0') + std::string(6, '\0');
  const std::string png = kPngSig + ihdr(5, 3, 8, 0, 1) + chunk("IDAT", zlib_of(rows)) + chunk("IEND", "");
  const std::span<const std::uint8_t> b(reinterpret_cast<const std::uint8_t*>(png.data()), png.size());
  const auto info = detail::parse_png_structure(b, "'i.png'");
  EXPECT_TRUE(info.interlaced);
  EXPECT_EQ(info.decoded_bytes, rows.size());
  EXPECT_NO_THROW(detail::check_png_data(b, info, "'i.png'"));
}

// ================================================================== DICOM

TEST(ReaderSafetyDicom, SliceCutInHalfIsRefusedNamingTheFile) {
  // GDCM asserts (abort) on a slice whose pixel data are cut.
  const auto dir = test::scratch_dir("rs_dicom_cut");
  const std::string one = dicom_slice({});
  spit(dir / "one.dcm", one);
  const auto img = to_double(read_image(dir / "one.dcm"));
  ASSERT_EQ(img.count(), 12);
  for (std::int64_t k = 0; k < 12; ++k) EXPECT_EQ(img[k], 100 + k);
  EXPECT_NEAR(img.geometry().spacing[0], 0.5, 1e-9);
  spit(dir / "half.dcm", one.substr(0, one.size() - 12));
  EXPECT_TRUE(has(format_error("half.dcm", [&] { read_image(dir / "half.dcm"); }), "truncated"));
  spit(dir / "halfway.dcm", one.substr(0, one.size() / 2));
  format_error("halfway.dcm", [&] { read_image(dir / "halfway.dcm"); });
  // In a series.
  fs::create_directories(dir / "series");
  for (int k = 1; k <= 3; ++k) {
    const std::string s = dicom_slice({.z = 2.0 * k, .instance = k});
    spit(dir / "series" / ("s" + std::to_string(k) + ".dcm"), k == 2 ? s.substr(0, s.size() - 10) : s);
  }
  format_error("s2.dcm", [&] { read_image(dir / "series"); });
  const std::string good2 = dicom_slice({.z = 4.0, .instance = 2});
  spit(dir / "series" / "s2.dcm", good2);
  const auto vol = to_double(read_image(dir / "series"));
  ASSERT_EQ(vol.count(), 36);
  EXPECT_EQ(vol[12], 200);
  EXPECT_NEAR(vol.geometry().spacing[2], 2.0, 1e-9);
}

TEST(ReaderSafetyDicom, ZeroOrNonFiniteGeometryIsRefusedNamingTheFile) {
  const auto dir = test::scratch_dir("rs_dicom_geom");
  struct Case {
    const char* name;
    DicomSlice s;
    const char* says;
  };
  const Case cases[] = {
      {"spacing0.dcm", {.spacing = "0\\0"}, "PixelSpacing"},
      {"spacingnan.dcm", {.spacing = "nan\\1"}, "PixelSpacing"},
      {"iopnan.dcm", {.orientation = "1\\0\\0\\0\\nan\\0"}, "ImageOrientationPatient"},
      {"iopzero.dcm", {.orientation = "0\\0\\0\\0\\1\\0"}, "ImageOrientationPatient"},
  };
  for (const Case& c : cases) {
    spit(dir / c.name, dicom_slice(c.s));
    const auto msg = format_error(c.name, [&] { read_image(dir / c.name); });
    EXPECT_TRUE(has(msg, c.says)) << c.name << ": " << msg;
  }
  fs::create_directories(dir / "series");
  for (int k = 1; k <= 2; ++k) {
    DicomSlice s{.z = 2.0 * k, .instance = k};
    if (k == 2) s.spacing = "0\\0";
    spit(dir / "series" / ("s" + std::to_string(k) + ".dcm"), dicom_slice(s));
  }
  format_error("s2.dcm", [&] { read_image(dir / "series"); });
}

// ================================================================== messages

TEST(ReaderSafetyMessages, ThirdPartyOutputIsCapturedAndReducedToOneLine) {
  const auto dir = test::scratch_dir("rs_messages");
  // A TIFF cut short (libtiff prints warnings before its error), junk DICOM (GDCM dumps),
  // and a NIfTI header niftilib complains about.
  ImageGeometry g;
  g.dimension = 2;
  g.size = {64, 64, 1, 1};
  Image<std::uint16_t> im(g);
  for (std::int64_t k = 0; k < im.count(); ++k) im[k] = static_cast<std::uint16_t>(k);
  write_image(im, dir / "full.tif");
  const std::string tif = slurp(dir / "full.tif");
  spit(dir / "cut.tif", tif.substr(0, tif.size() / 3));
  std::string junk(600, 'x');
  std::memcpy(junk.data() + 128, "DICM", 4);
  spit(dir / "junk.dcm", junk);
  // A Part 10 file without an image passes our scan and is refused by GDCM itself.
  const std::string slice = dicom_slice({});
  spit(dir / "noimage.dcm", slice.substr(0, slice.find(std::string("\x08\x00\x60\x00", 4))));
  for (const char* name : {"cut.tif", "junk.dcm", "noimage.dcm"}) {
    const auto msg = format_error(name, [&] { read_image(dir / name); });
    EXPECT_FALSE(has(msg, ".cxx")) << msg;
    EXPECT_FALSE(has(msg, "0x")) << msg;
  }
}

TEST(ReaderSafetyParsers, MemoryOnlyParsersSurviveMutatedHeaders) {
  // What a fuzzer does, in miniature: every mutation ends in a value or an anatomesh::Error.
  detail::HeaderEnv env;
  env.size_of = [](const std::string& n) -> std::optional<std::uint64_t> {
    return n.size() % 3 == 0 ? std::optional<std::uint64_t>(6) : std::nullopt;
  };
  const std::string meta = kMeta + "TransformMatrix = 1 0 0 0 1 0 0 0 1\nElementDataFile = LOCAL\n" + arange(24);
  const std::string nrrd = kNrrd + "space: LPS\nspace directions: (2,0,0) (0,3,0) (0,0,4)\nendian: little\nencoding: raw\n\n" +
                           arange(24);
  const std::string png = grey_png();
  std::mt19937 rng(11);
  int values = 0, errors = 0;
  for (int round = 0; round < 3000; ++round) {
    for (int which = 0; which < 3; ++which) {
      std::string b = which == 0 ? meta : which == 1 ? nrrd : png;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits; ++e) {
        const std::size_t at = rng() % b.size();
        switch (rng() % 3) {
        case 0: b[at] = static_cast<char>(rng()); break;
        case 1: b.erase(at, 1 + rng() % 8); break;
        default: b.insert(at, std::string(1 + rng() % 3, "-0123456789 \n=:%("[rng() % 17])); break;
        }
        if (b.empty()) b = "x";
      }
      try {
        if (which == 0) detail::parse_metaimage_header(b, b.size(), "'m'", env);
        else if (which == 1) detail::parse_nrrd_header(b, b.size(), "'n'", env);
        else {
          const std::span<const std::uint8_t> s(reinterpret_cast<const std::uint8_t*>(b.data()), b.size());
          detail::check_png(s, "'p'", {});
        }
        ++values;
      } catch (const Error&) {
        ++errors;
      }
    }
  }
  EXPECT_GT(errors, 0);
  EXPECT_GT(values, 0);
}

// ================================================================== DICOM pixel module, folders

namespace {

/// `bytes` with the first occurrence of `from` replaced by `to` (the test's own element bytes).
std::string replaced(std::string bytes, const std::string& from, const std::string& to) {
  const auto at = bytes.find(from);
  EXPECT_NE(at, std::string::npos);
  if (at != std::string::npos) bytes.replace(at, from.size(), to);
  return bytes;
}

std::string us_el(std::uint32_t e, std::uint32_t v) { return el(0x0028, e, "US", us(v)); }

} // namespace

TEST(ReaderSafetyDicom, FolderWithASliceCutAfterTheMagicIsRefusedBeforeSeriesGrouping) {
  // GDCM's series grouping parses every file and asserts on one cut inside its file meta group.
  const auto dir = test::scratch_dir("rs_dicom_folder_cut");
  for (const std::size_t cut : {132u, 200u, 409u}) {
    const auto series = dir / ("cut" + std::to_string(cut));
    fs::create_directories(series);
    for (int k = 1; k <= 3; ++k) {
      const std::string s = dicom_slice({.z = 2.0 * k, .instance = k});
      ASSERT_GT(s.size(), cut);
      spit(series / ("s" + std::to_string(k) + ".dcm"), k == 3 ? s.substr(0, cut) : s);
    }
    const auto msg = format_error("s3.dcm", [&] { read_image(series); });
    EXPECT_TRUE(has(msg, "DICOM")) << msg;
  }
}

TEST(ReaderSafetyDicom, PixelModuleFieldsGdcmAssertsOnAreRefused) {
  const auto dir = test::scratch_dir("rs_dicom_fields");
  struct Case {
    const char* name;
    std::uint32_t element, from, to;
    const char* says;
  };
  const Case cases[] = {
      {"spp0.dcm", 0x0002, 1, 0, "SamplesPerPixel"},   {"spp2.dcm", 0x0002, 1, 2, "SamplesPerPixel"},
      {"ba12.dcm", 0x0100, 16, 12, "BitsAllocated"},   {"ba0.dcm", 0x0100, 16, 0, "BitsAllocated"},
      {"bs17.dcm", 0x0101, 16, 17, "BitsStored"},      {"bs0.dcm", 0x0101, 16, 0, "BitsStored"},
      {"hb16.dcm", 0x0102, 15, 16, "HighBit"},         {"rows0.dcm", 0x0010, 3, 0, "Rows"},
      {"cols0.dcm", 0x0011, 4, 0, "Columns"},          {"pr2.dcm", 0x0103, 0, 2, "PixelRepresentation"},
  };
  const std::string good = dicom_slice({});
  for (const Case& c : cases) {
    spit(dir / c.name, replaced(good, us_el(c.element, c.from), us_el(c.element, c.to)));
    const auto msg = format_error(c.name, [&] { read_image(dir / c.name); });
    EXPECT_TRUE(has(msg, c.says)) << c.name << ": " << msg;
  }
  // The same field in one slice of a folder: refused naming that slice, before GDCM groups it.
  fs::create_directories(dir / "series");
  for (int k = 1; k <= 3; ++k) {
    std::string s = dicom_slice({.z = 2.0 * k, .instance = k});
    if (k == 2) s = replaced(s, us_el(0x0002, 1), us_el(0x0002, 0));
    spit(dir / "series" / ("s" + std::to_string(k) + ".dcm"), s);
  }
  EXPECT_TRUE(has(format_error("s2.dcm", [&] { read_image(dir / "series"); }), "SamplesPerPixel"));
}

TEST(ReaderSafetyDicom, BrokenElementStructureIsRefused) {
  const auto dir = test::scratch_dir("rs_dicom_structure");
  const std::string good = dicom_slice({});
  // A VR that is none of PS3.5's.
  spit(dir / "vr.dcm", replaced(good, el(0x0008, 0x0060, "CS", "MR"), el(0x0008, 0x0060, "Cz", "MR")));
  EXPECT_TRUE(has(format_error("vr.dcm", [&] { read_image(dir / "vr.dcm"); }), "VR"));
  // Elements out of ascending order.
  const std::string a = el(0x0008, 0x0060, "CS", "MR"), b = el(0x0018, 0x0050, "DS", "2");
  spit(dir / "order.dcm", replaced(good, a + b, b + a));
  EXPECT_TRUE(has(format_error("order.dcm", [&] { read_image(dir / "order.dcm"); }), "order"));
  // A length running past the end of the file.
  std::string longer = el(0x0008, 0x0060, "CS", "MR");
  longer[6] = '\xf0';
  longer[7] = '\x7f';
  spit(dir / "len.dcm", replaced(good, a, longer));
  EXPECT_TRUE(has(format_error("len.dcm", [&] { read_image(dir / "len.dcm"); }), "truncated"));
  // A US field whose value is not 2 bytes.
  spit(dir / "uslen.dcm", replaced(good, us_el(0x0002, 1), el(0x0028, 0x0002, "US", us(1) + us(1))));
  EXPECT_TRUE(has(format_error("uslen.dcm", [&] { read_image(dir / "uslen.dcm"); }), "(0028,0002)"));
}

TEST(ReaderSafetyDicom, PixelSpacingBeyondOneKilometreIsRefused) {
  // 1e308 mm is finite, but the image's extent (spacing × size) overflows to infinity.
  const auto dir = test::scratch_dir("rs_dicom_spacing_huge");
  spit(dir / "huge.dcm", dicom_slice({.spacing = "1e308\\3"}));
  EXPECT_TRUE(has(format_error("huge.dcm", [&] { read_image(dir / "huge.dcm"); }), "PixelSpacing"));
  spit(dir / "km.dcm", dicom_slice({.spacing = "1e6\\3"})); // the bound itself is accepted
  EXPECT_NEAR(to_double(read_image(dir / "km.dcm")).geometry().spacing[0], 3, 1e-9);
}

TEST(ReaderSafetyDicom, DecodedSizeOverTheMemoryLimitIsRefused) {
  const auto dir = test::scratch_dir("rs_dicom_memory");
  spit(dir / "one.dcm", dicom_slice({}));
  ImageReadOptions opt;
  opt.max_bytes = 4 * 3 * 2 - 1; // one byte less than the 4×3 u16 slice
  const auto msg = refused<InputError>("one.dcm", [&] { read_image(dir / "one.dcm", opt); });
  EXPECT_TRUE(has(msg, "4×3×1")) << msg;
  opt.max_bytes = 4 * 3 * 2 * 8; // the slice and ITK's copies fit
  EXPECT_EQ(to_double(read_image(dir / "one.dcm", opt))[5], 105);
}

// ================================================================== TIFF

namespace {

struct TiffEntry {
  std::uint16_t tag, type;
  std::uint32_t count, value;
};

/// A little-endian TIFF: header, one IFD per page at the offsets given, each page's strip of
/// `pixels` bytes after the IFDs. `next_of(k, offsets)` gives page k's next-IFD offset.
std::string tiff_file(std::uint32_t w, std::uint32_t h, int pages,
                      const std::function<std::uint32_t(int, const std::vector<std::uint32_t>&)>& next_of,
                      const std::function<void(int, std::vector<TiffEntry>&)>& edit = {}) {
  const std::uint32_t n_entries = 9, ifd_size = 2 + 12 * n_entries + 4;
  std::vector<std::uint32_t> ifd_at, strip_at;
  for (int k = 0; k < pages; ++k) ifd_at.push_back(8 + static_cast<std::uint32_t>(k) * ifd_size);
  for (int k = 0; k < pages; ++k) strip_at.push_back(8 + static_cast<std::uint32_t>(pages) * ifd_size + static_cast<std::uint32_t>(k) * w * h);
  std::string s = "II";
  le16(s, 42);
  le32(s, ifd_at[0]);
  for (int k = 0; k < pages; ++k) {
    std::vector<TiffEntry> e = {{256, 3, 1, w}, {257, 3, 1, h}, {258, 3, 1, 8},   {259, 3, 1, 1},
                                {262, 3, 1, 1}, {273, 4, 1, strip_at[static_cast<std::size_t>(k)]},
                                {277, 3, 1, 1}, {278, 3, 1, h}, {279, 4, 1, w * h}};
    if (edit) edit(k, e);
    le16(s, static_cast<std::uint32_t>(e.size()));
    for (const auto& t : e) {
      le16(s, t.tag);
      le16(s, t.type);
      le32(s, t.count);
      le32(s, t.value); // SHORT values are left-justified: the low half, little endian
    }
    le32(s, next_of(k, ifd_at));
  }
  for (int k = 0; k < pages; ++k)
    for (std::uint32_t i = 0; i < w * h; ++i) s += static_cast<char>((10 * k + i) & 0xff);
  return s;
}

std::uint32_t chain(int k, const std::vector<std::uint32_t>& at) {
  return static_cast<std::size_t>(k + 1) < at.size() ? at[static_cast<std::size_t>(k) + 1] : 0;
}

} // namespace

TEST(ReaderSafetyTiff, WellFormedFilesReadTheValuesWritten) {
  const auto dir = test::scratch_dir("rs_tiff_good");
  spit(dir / "one.tif", tiff_file(5, 3, 1, chain));
  const auto img = to_double(read_image(dir / "one.tif"));
  ASSERT_EQ(img.count(), 15);
  for (std::int64_t k = 0; k < 15; ++k) EXPECT_EQ(img[k], k);
  spit(dir / "three.tif", tiff_file(5, 3, 3, chain));
  const auto vol = to_double(read_image(dir / "three.tif"));
  ASSERT_EQ(vol.count(), 45);
  EXPECT_EQ(vol[15 + 4], 10 + 4);
  EXPECT_EQ(vol[30], 20);
  // What ITK itself writes passes the pre-check and reads back.
  ImageGeometry g;
  g.size = {7, 6, 4, 1};
  Image<std::uint16_t> im(g);
  for (std::int64_t k = 0; k < im.count(); ++k) im[k] = static_cast<std::uint16_t>(1000 + 3 * k);
  write_image(im, dir / "itk.tiff", {.force = true, .allow_geometry_loss = true});
  const auto back = to_double(read_image(dir / "itk.tiff"));
  ASSERT_EQ(back.count(), im.count());
  for (std::int64_t k = 0; k < im.count(); ++k) ASSERT_EQ(back[k], 1000 + 3 * k);
}

TEST(ReaderSafetyTiff, DirectoryChainLoopsAreRefusedAtOnce) {
  // libtiff (and ITK's page count) follows a looping IFD chain forever.
  const auto dir = test::scratch_dir("rs_tiff_loop");
  spit(dir / "self.tif", tiff_file(5, 3, 1, [](int, const auto& at) { return at[0]; }));
  spit(dir / "back.tif", tiff_file(5, 3, 3, [](int k, const auto& at) { return k == 2 ? at[1] : at[static_cast<std::size_t>(k) + 1]; }));
  for (const char* name : {"self.tif", "back.tif"}) {
    const auto t0 = std::chrono::steady_clock::now();
    EXPECT_TRUE(has(format_error(name, [&] { read_image(dir / name); }), "loops")) << name;
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0) << name;
  }
}

TEST(ReaderSafetyTiff, MalformedHeadersDirectoriesAndStripsAreRefused) {
  const auto dir = test::scratch_dir("rs_tiff_bad");
  const std::string good = tiff_file(5, 3, 1, chain);
  const auto set = [](std::uint16_t tag, std::uint32_t value) {
    return [=](int, std::vector<TiffEntry>& e) {
      for (auto& t : e)
        if (t.tag == tag) t.value = value;
    };
  };
  const auto drop = [](std::uint16_t tag) {
    return [=](int, std::vector<TiffEntry>& e) { std::erase_if(e, [&](const TiffEntry& t) { return t.tag == tag; }); };
  };
  struct Case {
    const char* name;
    std::string bytes;
    const char* says;
  };
  std::string huge_count = good, past_end = good, zero_entries = good, big = good;
  huge_count[8] = '\xff';
  huge_count[9] = '\x7f';
  past_end[4] = '\x00';
  past_end[5] = '\x10';
  zero_entries[8] = zero_entries[9] = '\0';
  big[2] = 43; // BigTIFF, its offset size read from the classic first-IFD offset: 16
  big[4] = 16;
  const Case cases[] = {
      {"magic.tif", "XX" + good.substr(2), "byte order"},
      {"version.tif", good.substr(0, 2) + std::string("\x2b\x01", 2) + good.substr(4), "version"},
      {"bigtiff.tif", big, "BigTIFF"},
      {"first0.tif", good.substr(0, 4) + std::string(4, '\0') + good.substr(8), "first IFD offset is 0"},
      {"entries.tif", huge_count, "entries"},
      {"entries0.tif", zero_entries, "no entries"},
      {"ifdpast.tif", past_end, "past the end"},
      {"width0.tif", tiff_file(5, 3, 1, chain, set(256, 0)), "ImageWidth (256) = 0"},
      {"height0.tif", tiff_file(5, 3, 1, chain, set(257, 0)), "ImageLength (257) = 0"},
      {"nowidth.tif", tiff_file(5, 3, 1, chain, drop(256)), "no ImageWidth"},
      {"spp0.tif", tiff_file(5, 3, 1, chain, set(277, 0)), "SamplesPerPixel"},
      {"bps0.tif", tiff_file(5, 3, 1, chain, set(258, 0)), "BitsPerSample"},
      {"rps0.tif", tiff_file(5, 3, 1, chain, set(278, 0)), "RowsPerStrip"},
      {"nostrips.tif", tiff_file(5, 3, 1, chain, drop(273)), "no StripOffsets"},
      {"strippast.tif", tiff_file(5, 3, 1, chain, set(273, 100000)), "past the end"},
      {"stripbytes.tif", tiff_file(5, 3, 1, chain, set(279, 100000)), "past the end"},
      {"truncated.tif", good.substr(0, 20), "past the end"},
  };
  for (const Case& c : cases) {
    spit(dir / c.name, c.bytes);
    const auto msg = format_error(c.name, [&] { read_image(dir / c.name); });
    EXPECT_TRUE(has(msg, c.says)) << c.name << ": " << msg;
  }
}

TEST(ReaderSafetyTiff, DecodedSizeIsCheckedAgainstTheMemoryLimitFirst) {
  const auto dir = test::scratch_dir("rs_tiff_memory");
  // 60000 × 50000 pixels of 8 bits, 3 pages: 9e9 bytes claimed by a file of a few hundred bytes.
  const auto huge = [](int, std::vector<TiffEntry>& e) {
    for (auto& t : e) {
      if (t.tag == 256) t = {256, 4, 1, 60000};
      if (t.tag == 257) t = {257, 4, 1, 50000};
    }
  };
  spit(dir / "huge.tif", tiff_file(5, 3, 3, chain, huge));
  std::uint64_t seen = 0;
  const auto info = detail::check_tiff(dir / "huge.tif", "'huge.tif'", [&](std::uint64_t n, const std::string&) { seen = n; });
  EXPECT_EQ(info.pages, 3u);
  EXPECT_EQ(seen, std::uint64_t{60000} * 50000 * 3);
  ImageReadOptions opt;
  opt.max_bytes = std::uint64_t{1} << 30;
  const auto msg = refused<InputError>("huge.tif", [&] { read_image(dir / "huge.tif", opt); });
  EXPECT_TRUE(has(msg, "60000×50000×3")) << msg;
}

TEST(ReaderSafetyMeta, ElementNumberOfChannelsMustBeOneTo64) {
  const auto dir = test::scratch_dir("rs_meta_channels");
  // The field order of ITK's MetaImage writer, 4 × 5 × 6 MET_SHORT values.
  const std::string head = "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
                           "CompressedData = False\nTransformMatrix = 1 0 0 0 1 0 0 0 1\nOffset = 1 2 3\n"
                           "ElementSpacing = 2 3 4\nDimSize = 4 5 6\nElementType = MET_SHORT\n";
  const std::string data(4 * 5 * 6 * 2, '\1');
  for (const char* n : {"0", "65", "-1", "1.5", "x"}) {
    const std::string name = std::string("ch_") + n + ".mha";
    spit(dir / name, head + "ElementNumberOfChannels = " + n + "\nElementDataFile = LOCAL\n" + data);
    const auto msg = format_error(name, [&] { read_image(dir / name); });
    EXPECT_TRUE(has(msg, "ElementNumberOfChannels = " + std::string(n))) << msg;
    EXPECT_TRUE(has(msg, "1 to 64")) << msg;
  }
  spit(dir / "ch_1.mha", head + "ElementNumberOfChannels = 1\nElementDataFile = LOCAL\n" + data);
  EXPECT_NO_THROW(read_image(dir / "ch_1.mha"));
}
