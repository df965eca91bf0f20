// `anatomesh surface --iso` on an uncompressed float file (samples used in place from the mapped
// file) against the same image in a compressed file (read into memory): the same mesh, vertex for
// vertex, and the same measures; and a NaN sample is refused in one line naming the file either way.
#include "support/paths.hpp"

#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/image_map.hpp"
#include "anatomesh/io/mesh_io.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#include <cmath>
#include <filesystem>
#include <limits>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

/// Two overlapping Gaussian blobs on an oblique, left-handed 24×20×18 grid.
Image<float> blobs() {
  ImageGeometry g;
  g.size = {24, 20, 18, 1};
  g.spacing = {0.8, 1.1, 1.7};
  g.origin = {5.5, -3.25, 11.0};
  Mat3d r = Eigen::AngleAxisd(0.3, Vec3d(2, -1, 1).normalized()).toRotationMatrix();
  r.col(1) = -r.col(1);
  g.direction = r;
  Image<float> im(g);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const double a = std::hypot(i - 9.0, j - 9.0, k - 8.5) / 5.0;
        const double b = std::hypot(i - 15.5, j - 10.0, k - 9.0) / 4.0;
        im(i, j, k) = static_cast<float>(std::exp(-a * a) + std::exp(-b * b));
      }
  return im;
}

} // namespace

TEST(SurfaceMappedCli, MappedFileGivesTheMeshOfTheReadFile) {
  const fs::path dir = test::scratch_dir("surface_mapped");
  const Image<float> im = blobs();
  // .nii: the samples start at byte 352, aligned for float, so the file is mapped.
  const fs::path raw = dir / "raw.nii", packed = dir / "packed.nii.gz";
  write_image(im, raw, {.force = true, .compress = false});
  write_image(im, packed, {.force = true, .compress = true});
  ASSERT_TRUE(map_image(raw).has_value()) << "the uncompressed file must take the mapped path";
  ASSERT_FALSE(map_image(packed).has_value());
  for (const char* extra : {"", " --no-normals", " --method mt", " --cap"}) {
    SCOPED_TRACE(extra);
    const fs::path a = dir / "a.vtp", b = dir / "b.vtp";
    const auto ra = test::run_cli("surface " + q(raw) + " " + q(a) + " --iso 0.6 --json --force" + extra);
    const auto rb = test::run_cli("surface " + q(packed) + " " + q(b) + " --iso 0.6 --json --force" + extra);
    ASSERT_EQ(ra.exit_code, 0) << ra.err;
    ASSERT_EQ(rb.exit_code, 0) << rb.err;
    EXPECT_EQ(nlohmann::json::parse(ra.out)["metrics"], nlohmann::json::parse(rb.out)["metrics"]);
    const TriMesh ma = read_mesh(a), mb = read_mesh(b);
    ASSERT_GT(ma.triangle_count(), 100u);
    ASSERT_EQ(ma.points.size(), mb.points.size());
    ASSERT_EQ(ma.triangles, mb.triangles);
    for (std::size_t v = 0; v < ma.points.size(); ++v) ASSERT_EQ(ma.points[v], mb.points[v]) << v;
  }
}

TEST(SurfaceMappedCli, NanSampleIsRefusedInOneLineNamingTheFile) {
  const fs::path dir = test::scratch_dir("surface_mapped_nan");
  Image<float> im = blobs();
  im(3, 4, 5) = std::numeric_limits<float>::quiet_NaN();
  for (const char* name : {"nan.mha", "nan.nii", "nan.nrrd"}) {
    const fs::path in = dir / name, out = dir / "out.ply";
    write_image(im, in, {.force = true, .compress = false});
    if (fs::path(name).extension() == ".nii") {
      ASSERT_TRUE(map_image(in).has_value());
    }
    const auto r = test::run_cli("surface " + q(in) + " " + q(out) + " --iso 0.6");
    EXPECT_EQ(r.exit_code, 1) << name;
    EXPECT_NE(r.err.find(q(in)), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out)) << name;
  }
}
