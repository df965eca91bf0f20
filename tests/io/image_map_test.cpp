// map_image against read_image of the same file: every mapped format and pixel type on an oblique,
// left-handed geometry gives read_image's geometry and its samples bit for bit (NaN included);
// files whose bytes are not the samples (compressed, big-endian, scaled NIfTI, converted types)
// are not mapped, and files read_image refuses are not mapped either.
#include "anatomesh/core/error.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/image_map.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {

ImageGeometry oblique_left_handed() {
  ImageGeometry g;
  g.size = {9, 7, 5, 1};
  g.spacing = {0.7, 1.3, 2.9};
  g.origin = {-12.3, 7.25, 3.1};
  Mat3d r = Eigen::AngleAxisd(0.5, Vec3d(1, 2, 3).normalized()).toRotationMatrix();
  r.col(2) = -r.col(2);
  g.direction = r;
  return g;
}

template <class T> Image<T> random_image(const ImageGeometry& g, unsigned seed) {
  Image<T> im(g);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  for (std::int64_t i = 0; i < im.count(); ++i) {
    if constexpr (std::is_floating_point_v<T>)
      im[i] = static_cast<T>(-50 + 100 * u(rng));
    else
      im[i] = static_cast<T>(std::numeric_limits<T>::lowest() +
                             u(rng) * (double(std::numeric_limits<T>::max()) -
                                       double(std::numeric_limits<T>::lowest())));
  }
  if constexpr (std::is_floating_point_v<T>) im[3] = std::numeric_limits<T>::quiet_NaN();
  return im;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void spit(const fs::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::binary);
  out << s;
}

/// Rewrites a MetaImage or NRRD file written by write_image (samples at its end) so that its
/// samples start at a multiple of `align`: spaces after the spacing values (MetaImage) or a
/// comment line (NRRD) lengthen the header.
void align_samples(const fs::path& p, std::size_t data_bytes, std::size_t align) {
  std::string s = slurp(p);
  std::size_t pad = (align - (s.size() - data_bytes) % align) % align;
  if (pad == 0) return;
  if (p.extension() == ".nrrd") {
    if (pad < 2) pad += align;
    s.insert(s.find('\n') + 1, "#" + std::string(pad - 2, ' ') + "\n");
  } else {
    const auto at = s.find('\n', s.find("ElementSpacing"));
    s.insert(at, std::string(pad, ' '));
  }
  spit(p, s);
}

/// Maps `file`, reads it, and compares geometry and samples.
template <class T> void expect_same_as_read(const fs::path& file) {
  SCOPED_TRACE(file.string());
  std::optional<MappedImage> m = map_image(file);
  ASSERT_TRUE(m.has_value());
  // A moved mapping keeps its samples.
  MappedImage moved = std::move(*m);
  m.reset();
  const AnyImage read = read_image(file);
  ASSERT_EQ(moved.pixel_type(), pixel_type(read));
  const Image<T>& r = std::get<Image<T>>(read);
  const ImageGeometry& a = moved.geometry();
  const ImageGeometry& b = r.geometry();
  EXPECT_EQ(a.dimension, b.dimension);
  EXPECT_EQ(a.size, b.size);
  EXPECT_EQ(a.spacing, b.spacing);
  EXPECT_EQ(a.origin, b.origin);
  EXPECT_EQ(a.direction, b.direction);
  const ImageView<const T> v = moved.view<T>();
  ASSERT_EQ(v.count(), r.count());
  EXPECT_EQ(std::memcmp(v.data, r.data(), sizeof(T) * static_cast<std::size_t>(r.count())), 0);
  using Other = std::conditional_t<std::is_same_v<T, float>, double, float>;
  EXPECT_THROW((void)moved.view<Other>(), ParameterError);
}

template <class T> void round_trip(const fs::path& dir, unsigned seed) {
  const Image<T> im = random_image<T>(oblique_left_handed(), seed);
  const std::size_t bytes = sizeof(T) * static_cast<std::size_t>(im.count());
  for (const char* ext : {".nii", ".mha", ".nrrd"}) {
    const fs::path p = dir / (std::string(pixel_type_name(pixel_type_of<T>())) + ext);
    write_image(im, p, {.force = true, .compress = false});
    // Samples at an offset unaligned for T are not mapped (read_image reads them).
    const bool aligned = (fs::file_size(p) - bytes) % sizeof(T) == 0;
    EXPECT_EQ(map_image(p).has_value(), aligned) << p;
    align_samples(p, bytes, sizeof(T));
    expect_same_as_read<T>(p);
  }
}

} // namespace

TEST(ImageMap, EveryFormatAndTypeGivesReadImagesGeometryAndSamples) {
  const fs::path dir = test::scratch_dir("image_map_types");
  round_trip<std::uint8_t>(dir, 1);
  round_trip<std::int16_t>(dir, 2);
  round_trip<std::uint16_t>(dir, 3);
  round_trip<std::int32_t>(dir, 4);
  round_trip<float>(dir, 5);
  round_trip<double>(dir, 6);
}

TEST(ImageMap, FilesWhoseBytesAreNotTheSamplesAreNotMapped) {
  const fs::path dir = test::scratch_dir("image_map_refused");
  const Image<float> im = random_image<float>(oblique_left_handed(), 7);
  // Compressed.
  for (const char* ext : {".nii.gz", ".mha", ".nrrd"}) {
    const fs::path p = dir / (std::string("z") + ext);
    write_image(im, p, {.force = true, .compress = true});
    EXPECT_FALSE(map_image(p).has_value()) << p;
    EXPECT_NO_THROW(read_image(p));
  }
  // Other formats are never mapped.
  const fs::path mhd = dir / "detached.mhd";
  write_image(im, mhd, {.force = true, .compress = false});
  EXPECT_FALSE(map_image(mhd).has_value());

  // Big-endian MetaImage: same header with MSB order and the bytes swapped.
  const fs::path le = dir / "le.mha", be = dir / "be.mha";
  write_image(im, le, {.force = true, .compress = false});
  std::string s = slurp(le);
  const std::size_t bytes = sizeof(float) * static_cast<std::size_t>(im.count());
  const std::size_t data = s.size() - bytes;
  std::string header = s.substr(0, data);
  const auto at = header.find("BinaryDataByteOrderMSB = False");
  ASSERT_NE(at, std::string::npos) << header;
  header.replace(at, std::strlen("BinaryDataByteOrderMSB = False"), "BinaryDataByteOrderMSB = True");
  std::string body = s.substr(data);
  for (std::size_t i = 0; i < body.size(); i += 4) std::swap(body[i], body[i + 3]), std::swap(body[i + 1], body[i + 2]);
  spit(be, header + body);
  EXPECT_FALSE(map_image(be).has_value());
  const auto back = std::get<Image<float>>(read_image(be));
  EXPECT_EQ(back[5], im[5]); // read_image swaps: the file is what it says

  // Scaled NIfTI (scl_slope 2 at byte 112 of the NIfTI-1 header): the samples are not the bytes.
  const fs::path nii = dir / "scaled.nii";
  write_image(im, nii, {.force = true, .compress = false});
  std::string n = slurp(nii);
  const float slope = 2;
  std::memcpy(n.data() + 112, &slope, 4);
  spit(nii, n);
  EXPECT_FALSE(map_image(nii).has_value());
  EXPECT_FLOAT_EQ(std::get<Image<float>>(read_image(nii))[5], 2 * im[5]);
}

TEST(ImageMap, FilesThatReadImageRefusesAreNotMapped) {
  const fs::path dir = test::scratch_dir("image_map_bad");
  const Image<float> im = random_image<float>(oblique_left_handed(), 8);
  for (const char* ext : {".nii", ".mha", ".nrrd"}) {
    const fs::path p = dir / (std::string("short") + ext);
    write_image(im, p, {.force = true, .compress = false});
    fs::resize_file(p, fs::file_size(p) - 4); // one sample short
    SCOPED_TRACE(p.string());
    EXPECT_THROW(read_image(p), FormatError);
    try {
      EXPECT_FALSE(map_image(p).has_value());
    } catch (const FormatError& e) {
      EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
    }
  }
}
