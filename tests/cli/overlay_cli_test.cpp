// `anatomesh overlay`: slices with a mesh contour (the drawing itself is tested against the
// analytic circle in tests/report/slices_contour_test.cpp). Here: the command writes the picture,
// its summary counts the plane ∩ mesh segments of the three panels, and bad inputs fail with a
// one-line error naming the file or parameter and leave no output.
#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>

using namespace anatomesh;
using anatomesh::test::run_cli;

namespace {
std::string q(const std::filesystem::path& p) {
  return "'" + p.string() + "'";
}
} // namespace

TEST(OverlayCli, DrawsTheMeshContourAndRejectsBadInput) {
  const auto dir = test::scratch_dir("overlay_cli");
  ImageGeometry g;
  g.size = {40, 40, 30, 1};
  g.spacing = {1.0, 1.0, 1.5};
  g.origin = {-20.0, -20.0, -22.0};
  Image<float> img(g, 0.0f);
  for (std::int64_t i = 0; i < img.count(); ++i)
    img[i] = float(i % 97);
  write_image(AnyImage(img), dir / "img.nii.gz", {.force = true});
  write_mesh(make_icosphere(Vec3d(0, 0, 0), 12.0, 3), dir / "sphere.vtp", {.force = true});

  auto r = run_cli("overlay --json " + q(dir / "img.nii.gz") + " " + q(dir / "sphere.vtp") + " " +
                   q(dir / "out.png"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["contour_segments"].get<int>(), 3 * 30);
  EXPECT_TRUE(std::filesystem::exists(dir / "out.png"));
  // The provenance sidecar names both inputs and says where each panel lies in the world, as
  // `slices` does: the axial panel through the sphere's centre is the plane z = 0.
  ASSERT_TRUE(std::filesystem::exists(dir / "out.png.json"));
  const auto side = nlohmann::json::parse(std::ifstream(dir / "out.png.json"));
  ASSERT_EQ(side["inputs"].size(), 2u) << side.dump();
  EXPECT_NE(side["inputs"][1]["path"].get<std::string>().find("sphere.vtp"), std::string::npos);
  EXPECT_EQ(side["metrics"]["contour_segments"], j["contour_segments"]);
  ASSERT_EQ(side["metrics"]["panels"].size(), 3u);
  EXPECT_EQ(side["metrics"]["panels"][0]["orientation"], "axial");
  EXPECT_NEAR(side["metrics"]["panels"][0]["top_left"][2].get<double>(), 0.0, 1e-9);
  EXPECT_EQ(j["panels"], side["metrics"]["panels"]);
  // No overwrite without --force.
  r = run_cli("overlay " + q(dir / "img.nii.gz") + " " + q(dir / "sphere.vtp") + " " +
              q(dir / "out.png"));
  EXPECT_EQ(r.exit_code, 1);
  // A missing mesh, a wrong output extension, a bad window: exit 1, one line naming it, no output.
  r = run_cli("overlay " + q(dir / "img.nii.gz") + " " + q(dir / "nope.vtp") + " " +
              q(dir / "a.png"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("nope.vtp"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "a.png"));
  r = run_cli("overlay " + q(dir / "img.nii.gz") + " " + q(dir / "sphere.vtp") + " " +
              q(dir / "a.jpg"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("a.jpg"), std::string::npos) << r.err;
  r = run_cli("overlay " + q(dir / "img.nii.gz") + " " + q(dir / "sphere.vtp") + " " +
              q(dir / "a.png") + " --window 5,1");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--window"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "a.png"));
}

TEST(OverlayCli, WarnsWhenTheMeshLiesBesideTheImage) {
  // A mesh 500 mm to the side draws over black panels: the picture is still written, with a
  // warning giving both extents; a mesh inside the image gets no warning.
  const auto dir = test::scratch_dir("overlay_beside");
  ImageGeometry g;
  g.size = {20, 20, 20, 1};
  write_image(AnyImage(Image<float>(g, 1.0f)), dir / "img.nrrd");
  write_mesh(make_icosphere(Vec3d(510, 10, 10), 5.0, 2), dir / "far.vtp");
  write_mesh(make_icosphere(Vec3d(10, 10, 10), 5.0, 2), dir / "near.vtp");
  auto r = run_cli("overlay " + q(dir / "img.nrrd") + " " + q(dir / "far.vtp") + " " +
                   q(dir / "far.png"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("warning"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("far.vtp"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("x 505..515"), std::string::npos) << r.err;
  EXPECT_TRUE(std::filesystem::exists(dir / "far.png"));
  r = run_cli("overlay " + q(dir / "img.nrrd") + " " + q(dir / "near.vtp") + " " +
              q(dir / "near.png"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err.find("warning"), std::string::npos) << r.err;
}
