// `segment simplex --external-force gradient|region|distance` end to end: each force segments an
// ellipsoid phantom on an anisotropic, oblique grid (Dice against the phantom's exact labels),
// and each bad force option exits 1 with a one-line error naming the option and no output.
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/io/image_io.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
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
    // an option of another force is a usage error (exit 2), a bad value an input error (1)
    const bool usage = args == "--external-force region --window 1,2" ||
                       args == "--external-force gradient --edges " + q(small);
    EXPECT_EQ(r.exit_code, usage ? 2 : 1) << args << ": " << r.err;
    EXPECT_NE(r.err.find(names), std::string::npos) << args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << args;
  }
}

TEST(SegmentSimplexAdaptCli, AdaptiveMeshLevelsReportVerticesPerLevelAndTopologyEvents) {
  // --adapt with two levels on the oblique, anisotropic ellipsoid: the coarse level runs on a
  // mesh adapted to 2 × the target edge, the fine one on the target; the JSON summary gives
  // vertices and adaptation counts per level, the trace notes every topology change in place,
  // and the result still matches the exact labels.
  const Case c = write_case("simplex_adapt_cli");
  const fs::path out = c.dir / "adapt.vtp", lab = c.dir / "adapt.nii.gz", tr = c.dir / "trace.json";
  const double target = 1.5;
  const auto r = run_cli("segment simplex " + q(c.image) + " " + q(out) + " --init " + c.init +
                         " --range 3 --levels 2 --vertices 2000 --adapt --target-edge " +
                         std::to_string(target) + " --adapt-every 20 --adapt-rounds 2" +
                         " --labels-out " + q(lab) + " --trace " + q(tr) + " --json --force");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["mesh_levels"].size(), 2u);
  const auto& coarse = j["mesh_levels"][0];
  const auto& fine = j["mesh_levels"][1];
  EXPECT_EQ(coarse["level"], 1);
  EXPECT_EQ(fine["level"], 0);
  EXPECT_LT(2 * coarse["vertices_end"].get<int>(), fine["vertices_end"].get<int>());
  EXPECT_EQ(fine["vertices_end"], j["vertices"]);
  const auto& ad = j["adaptation"];
  EXPECT_EQ(ad["enabled"], true);
  EXPECT_EQ(ad["refine_levels"], "adapt");
  EXPECT_EQ(ad["global_refinements"], 0);
  EXPECT_EQ(ad["adaptations"].get<int>(),
            coarse["adaptations"].get<int>() + fine["adaptations"].get<int>());
  EXPECT_GE(ad["adaptations"].get<int>(), 2); // at least the two level starts
  EXPECT_NEAR(j["edge_mm"]["median"].get<double>(), target, 0.3 * target);
  EXPECT_NEAR(coarse["edge_mm"]["median"].get<double>(), 2 * target, 0.35 * 2 * target);
  std::ifstream in(tr);
  std::stringstream ss;
  ss << in.rdbuf();
  const auto trace = nlohmann::json::parse(ss.str());
  int events = 0, iterations = 0;
  for (const auto& e : trace) {
    if (e.contains("event")) {
      ++events;
      EXPECT_EQ(e["event"], "adapt");
      EXPECT_EQ(e["after_trace_records"].get<int>(), iterations);
      EXPECT_GT(e["vertices_after"].get<int>(), 0);
    } else {
      ++iterations;
    }
  }
  EXPECT_EQ(events, ad["adaptations"].get<int>());
  EXPECT_EQ(iterations, j["iterations"].get<int>());
  const Image<float> labels = to_float(read_image(lab.string()));
  EXPECT_GE(dice(labels, c.ph.labels), 0.95);
}

TEST(SegmentSimplexAdaptCli, BadAdaptOptionsExitOneWithOneLineErrors) {
  const Case c = write_case("simplex_adapt_cli_bad", 20);
  const fs::path out = c.dir / "bad.vtp";
  const std::pair<std::string, std::string> cases[] = {
      {"--target-edge -1", "--target-edge"},
      {"--target-edge nan", "--target-edge"},
      {"--adapt --adapt-every -3", "--adapt-every"},
      {"--adapt --adapt-rounds 5000", "--adapt-rounds"},
      {"--adapt --adapt-curvature 4", "--adapt-curvature"},
      {"--adapt --adapt-elongation 0.5", "--adapt-elongation"},
      {"--refine-levels sometimes", "--refine-levels"},
      {"--refine-levels adapt", "--refine-levels"},
  };
  for (const auto& [args, names] : cases) {
    const auto r = run_cli("segment simplex " + q(c.image) + " " + q(out) + " --init " + c.init +
                           " " + args + " --quiet");
    // 'adapt' without adaptation is a usage error (exit 2), a bad value an input error (1)
    EXPECT_EQ(r.exit_code, args == "--refine-levels adapt" ? 2 : 1) << args << ": " << r.err;
    EXPECT_NE(r.err.find(names), std::string::npos) << args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << args;
  }
}
