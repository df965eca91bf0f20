// `anatomesh filter` and `anatomesh morph` end to end: outputs equal the library calls, bad
// parameters give exit code 1 with a message naming the parameter.
#include "anatomesh/image/distance.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/morphology.hpp"
#include "anatomesh/io/image_io.hpp"
#include "image/filter_fixtures.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

using namespace anatomesh;
using namespace anatomesh::test;

namespace {

std::string q(const std::filesystem::path& p) { return "'" + p.string() + "'"; }

} // namespace

TEST(FilterCli, GaussianDistanceAndDilateMatchTheLibrary) {
  const auto dir = scratch_dir("filter_cli");
  const ImageGeometry g = make_geometry(24, 20, 12, Vec3d(0.8, 1.2, 1.9), true, true);
  const Image<float> img = make_test_image(g, 31);
  write_image(AnyImage(img), dir / "in.nii.gz");
  auto r = run_cli("filter gaussian " + q(dir / "in.nii.gz") + " " + q(dir / "g.nii.gz") +
                   " --sigma 1.5 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"operation\""), std::string::npos);
  const Image<float> ours = to_float(read_image(dir / "g.nii.gz"));
  const Image<float> lib = gaussian(to_float(read_image(dir / "in.nii.gz")).cview(), {.sigma_mm = 1.5});
  ASSERT_EQ(ours.count(), lib.count());
  EXPECT_LT(max_abs_diff(ours, lib, lib.count()), 1e-4);

  Image<std::uint8_t> m(g, 0);
  for (std::int64_t n = 0; n < m.count(); ++n) m[n] = img[n] > 80.0f;
  write_image(AnyImage(m), dir / "m.nii.gz");
  r = run_cli("filter distance " + q(dir / "m.nii.gz") + " " + q(dir / "d.nii.gz") + " --signed");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Image<float> d = to_float(read_image(dir / "d.nii.gz"));
  const Image<std::uint8_t> mr = cast_image<std::uint8_t>(to_float(read_image(dir / "m.nii.gz")));
  const DistanceResult dl = distance_transform(mr.cview(), {.signed_distance = true});
  EXPECT_LT(max_abs_diff(d, dl.distance, d.count()), 1e-4);

  r = run_cli("morph dilate " + q(dir / "m.nii.gz") + " " + q(dir / "dil.nii.gz") +
              " --radius 2.2");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Image<float> dil = to_float(read_image(dir / "dil.nii.gz"));
  const Image<std::uint8_t> dl2 = dilate(mr.cview(), 2.2);
  EXPECT_LT(max_abs_diff(dil, dl2, dil.count()), 0.5);
  // outputs are never overwritten without --force
  r = run_cli("morph dilate " + q(dir / "m.nii.gz") + " " + q(dir / "dil.nii.gz") +
              " --radius 2.2");
  EXPECT_EQ(r.exit_code, 1);
}

TEST(FilterCli, BadParametersNameTheParameter) {
  const auto dir = scratch_dir("filter_cli_bad");
  const ImageGeometry g = make_geometry(10, 10, 6, Vec3d(1, 1, 2));
  write_image(AnyImage(make_test_image(g, 2)), dir / "in.nii.gz");
  Image<std::uint8_t> empty(g, 0);
  write_image(AnyImage(empty), dir / "empty.nii.gz");
  struct Case {
    std::string args, expect;
  };
  const std::string in = q(dir / "in.nii.gz"), out = q(dir / "out.nii.gz");
  const Case cases[] = {
      {"filter gaussian " + in + " " + out + " --sigma -1", "sigma"},
      {"filter gaussian " + in + " " + out + " --sigma nan", "sigma"},
      {"filter diffuse " + in + " " + out + " --iterations 0", "iterations"},
      {"filter diffuse " + in + " " + out + " --time-step 5", "time_step"},
      {"filter gvf " + in + " " + out + " --mu 0", "mu"},
      {"filter gvf " + in + " " + out + " --iterations 100000000", "iterations"},
      {"filter resample " + in + " " + out, "--spacing"},
      {"filter resample " + in + " " + out + " --spacing 1,0,1", "spacing"},
      {"filter distance " + q(dir / "empty.nii.gz") + " " + out, "empty"},
      {"filter gaussian " + in + " " + out + " --signed", "--signed"},
      {"morph dilate " + in + " " + out, "--radius"},
      {"morph erode " + in + " " + out + " --radius -2", "radius"},
      {"filter gaussian " + q(dir / "missing.nii.gz") + " " + out, "missing.nii.gz"},
  };
  for (const auto& c : cases) {
    const RunResult r = run_cli(c.args);
    EXPECT_EQ(r.exit_code, 1) << c.args << "\n" << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.args << "\n" << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "out.nii.gz")) << c.args;
  }
}
