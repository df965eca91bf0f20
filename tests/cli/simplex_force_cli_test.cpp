// `segment simplex --external-force gradient|region|distance` end to end: each force segments an
// ellipsoid phantom on an anisotropic, oblique grid (Dice against the phantom's exact labels),
// and each bad force option exits 1 with a one-line error naming the option and no output.
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/io/image_io.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <filesystem>
#include <string>

using namespace anatomesh;
namespace fs = std::filesystem;
using anatomesh::test::run_cli;

namespace {

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

struct Case {
  fs::path dir, image, labels;
  Phantom ph;
  std::string init;
};

Case write_case(const std::string& name, std::int64_t size = 44) {
  Case c;
  c.dir = anatomesh::test::scratch_dir(name);
  PhantomOptions po;
  po.size = size;
  po.spacing = Vec3d(1.0, 1.2, 0.9);
  po.direction = Eigen::AngleAxisd(0.4, Vec3d(2, 1, -1).normalized()).toRotationMatrix();
  po.origin = Vec3d(10, -20, 5);
  po.noise_sigma = 6.0;
  po.seed = 9;
  c.ph = make_phantom(PhantomKind::ellipsoid, po);
  c.image = c.dir / "ell.nii.gz";
  write_image(AnyImage(c.ph.image), c.image.string(), {.force = true});
  const auto& g = c.ph.image.geometry();
  const Vec3d centre =
      g.index_to_world(Vec3d((g.size[0] - 1) / 2.0, (g.size[1] - 1) / 2.0, (g.size[2] - 1) / 2.0));
  c.init = "sphere:" + std::to_string(centre.x()) + "," + std::to_string(centre.y()) + "," +
           std::to_string(centre.z()) + ",7";
  return c;
}

double dice(const Image<float>& a, const Image<std::uint8_t>& b) {
  std::int64_t na = 0, nb = 0, both = 0;
  for (std::int64_t i = 0; i < b.count(); ++i) {
    na += a[i] != 0;
    nb += b[i] != 0;
    both += a[i] != 0 && b[i] != 0;
  }
  return 2.0 * static_cast<double>(both) / static_cast<double>(na + nb);
}

} // namespace

TEST(SegmentSimplexForceCli, EachForceSegmentsTheEllipsoid) {
  const Case c = write_case("simplex_force_cli_each");
  for (const std::string force : {"gradient", "region", "distance"}) {
    const fs::path out = c.dir / ("out_" + force + ".vtp");
    const fs::path lab = c.dir / ("lab_" + force + ".nii.gz");
    const auto r = run_cli("segment simplex " + q(c.image) + " " + q(out) + " --init " + c.init +
                           " --external-force " + force +
                           " --range 3 --levels 2 --vertices 2000 --labels-out " + q(lab) +
                           " --force --quiet");
    ASSERT_EQ(r.exit_code, 0) << force << ": " << r.err;
    const Image<float> labels = to_float(read_image(lab.string()));
    EXPECT_GE(dice(labels, c.ph.labels), 0.97) << force;
  }
}

TEST(SegmentSimplexForceCli, BadForceOptionsExitOneWithOneLineErrors) {
  const Case c = write_case("simplex_force_cli_bad", 20);
  const fs::path small = c.dir / "small.nii.gz";
  write_image(AnyImage(make_phantom(PhantomKind::sphere, {.size = 12}).labels), small.string(),
              {.force = true});
  const fs::path out = c.dir / "bad.vtp";
  const std::pair<std::string, std::string> cases[] = {
      {"--external-force balloon", "--external-force"},
      {"--external-force region --window 1,2", "--window"},
      {"--window 5,1", "--window"},
      {"--window 5", "--window"},
      {"--external-force region --inside 100,0", "--inside"},
      {"--external-force region --outside x,1", "--outside"},
      {"--external-force region --band -1", "--band"},
      {"--external-force gradient --edges " + q(small), "--edges"},
      {"--external-force distance --edges " + q(small), "small.nii.gz"},
      {"--external-force distance --edges " + q(c.dir / "missing.nii.gz"), "missing.nii.gz"},
  };
  for (const auto& [args, names] : cases) {
    const auto r = run_cli("segment simplex " + q(c.image) + " " + q(out) + " --init " + c.init +
                           " " + args + " --quiet");
    EXPECT_EQ(r.exit_code, 1) << args << ": " << r.err;
    EXPECT_NE(r.err.find(names), std::string::npos) << args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << args;
  }
}
