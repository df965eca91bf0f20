// `anatomesh filter` and `anatomesh morph` end to end: outputs equal the library calls, bad
// parameters give exit code 1 with a message naming the parameter.
#include "anatomesh/image/distance.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/gvf.hpp"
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
    int exit_code = 1; ///< 2 for an option that the chosen method does not take (usage error)
  };
  const std::string in = q(dir / "in.nii.gz"), out = q(dir / "out.nii.gz");
  const Case cases[] = {
      {"filter gaussian " + in + " " + out + " --sigma -1", "sigma"},
      {"filter gaussian " + in + " " + out + " --sigma nan", "sigma"},
      {"filter diffuse " + in + " " + out + " --iterations 0", "iterations"},
      {"filter diffuse " + in + " " + out + " --time-step 5", "time_step"},
      {"filter gvf " + in + " " + out + " --mu 0", "mu"},
      {"filter gvf " + in + " " + out + " --iterations 100000000", "iterations"},
      {"filter gvf " + in + " " + out + " --solver multigrid --tolerance 0", "tolerance"},
      {"filter gvf " + in + " " + out + " --solver mgcg --tolerance -1e-3", "tolerance"},
      {"filter gvf " + in + " " + out + " --solver multigrid --cycles 0", "cycles"},
      {"filter gvf " + in + " " + out + " --solver mgcg --cycles -4", "cycles"},
      {"filter gvf " + in + " " + out + " --tolerance 1e-4", "--tolerance", 2},
      {"filter gvf " + in + " " + out + " --solver cg --cycles 5", "--cycles", 2},
      {"filter gvf " + in + " " + out + " --solver multigrid --time-step 0.1", "--time-step", 2},
      {"filter gvf " + in + " " + out + " --solver mgcg --iterations 50", "--cycles", 2},
      {"filter gaussian " + in + " " + out + " --cycles 3", "--cycles", 2},
      {"filter resample " + in + " " + out, "--spacing", 2},
      {"filter resample " + in + " " + out + " --spacing 1,0,1", "spacing"},
      {"filter distance " + q(dir / "empty.nii.gz") + " " + out, "empty"},
      {"filter gaussian " + in + " " + out + " --signed", "--signed", 2},
      {"morph dilate " + in + " " + out, "--radius", 2},
      {"morph erode " + in + " " + out + " --radius -2", "radius"},
      {"filter gaussian " + q(dir / "missing.nii.gz") + " " + out, "missing.nii.gz"},
  };
  for (const auto& c : cases) {
    const RunResult r = run_cli(c.args);
    EXPECT_EQ(r.exit_code, c.exit_code) << c.args << "\n" << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.args << "\n" << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "out.nii.gz")) << c.args;
  }
}

TEST(FilterCli, GvfSolversMatchTheLibraryAndReportConvergence) {
  const auto dir = scratch_dir("filter_cli_gvf");
  // oblique, left-handed, anisotropic, odd-sized edge map: a blurred sphere shell
  const ImageGeometry g = make_geometry(23, 19, 13, Vec3d(0.9, 1.1, 1.8), true, true);
  Image<float> f(g);
  const Vec3d c(11 * 0.9, 9 * 1.1, 6 * 1.8);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const double r = (Vec3d(i * 0.9, j * 1.1, k * 1.8) - c).norm();
        f(i, j, k) = static_cast<float>(50.0 * std::exp(-(r - 6) * (r - 6) / 2.0));
      }
  write_image(AnyImage(f), dir / "e.nii.gz");
  const Image<float> fr = to_float(read_image(dir / "e.nii.gz"));
  // reference: the library's CG steady state (a different solver) in the LPS world frame
  const VectorImage ref = gradient_vector_flow(
      fr.cview(),
      {.mu = 0.2, .iterations = 5000, .solver = GvfSolver::conjugate_gradient, .tolerance = 1e-9});
  double vmax = 0;
  for (const auto& comp : ref.c)
    for (float x : comp.buffer()) vmax = std::max(vmax, double(std::abs(x)));
  ASSERT_GT(vmax, 0.01);
  for (const char* solver : {"multigrid", "mgcg"}) {
    const std::string out = std::string("v_") + solver + ".nii.gz";
    auto r = run_cli("filter gvf " + q(dir / "e.nii.gz") + " " + q(dir / out) + " --solver " +
                     solver + " --tolerance 1e-8 --json");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("\"converged\":true"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("\"levels\""), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("\"relative_residual\""), std::string::npos) << r.out;
    const Image<float> v = to_float(read_image(dir / out));
    ASSERT_EQ(v.geometry().size[3], 3);
    const std::int64_t n = f.count();
    double worst = 0;
    for (std::size_t comp = 0; comp < 3; ++comp)
      for (std::int64_t o = 0; o < n; ++o)
        worst = std::max(worst, std::abs(double(v[static_cast<std::int64_t>(comp) * n + o]) -
                                         ref.c[comp][o]));
    EXPECT_LT(worst, 1e-4 * vmax) << solver;
  }
  // a cap too small to converge: the output is written, with a warning naming --cycles
  auto r = run_cli("filter gvf " + q(dir / "e.nii.gz") + " " + q(dir / "v1.nii.gz") +
                   " --solver multigrid --cycles 1 --tolerance 1e-9");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("--cycles"), std::string::npos) << r.err;
  // an unknown solver is a usage error
  r = run_cli("filter gvf " + q(dir / "e.nii.gz") + " " + q(dir / "v2.nii.gz") +
              " --solver fft");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "v2.nii.gz"));
}
