// The `segment` and `components` commands end to end: results against the library and the
// phantom truth, JSON summaries, exit codes and one-line errors on bad input. The standard
// options (--json, --force) belong to `segment`, so they come before its method word.
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/segment/components.hpp"
#include "anatomesh/segment/region_grow.hpp"
#include "segment/segment_fixtures.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>

using namespace anatomesh;
namespace fs = std::filesystem;
using anatomesh::test::run_cli;

namespace {

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

struct Brain {
  fs::path dir, image, mask;
  Phantom ph;
};

Brain write_brain(const std::string& name) {
  Brain b;
  b.dir = anatomesh::test::scratch_dir(name);
  b.ph = make_phantom(PhantomKind::brain3,
                      {.size = 40, .spacing = {1.5, 1.3, 1.8},
                       .direction = anatomesh::test::oblique_direction(),
                       .noise_sigma = 3, .bias = 0.25, .seed = 4});
  Image<std::uint8_t> m(b.ph.labels.geometry(), 0);
  for (std::int64_t i = 0; i < m.count(); ++i) m[i] = b.ph.labels[i] > 0;
  b.image = b.dir / "brain.nii.gz";
  b.mask = b.dir / "mask.nii.gz";
  write_image(AnyImage(b.ph.image), b.image);
  write_image(AnyImage(m), b.mask);
  return b;
}

} // namespace

TEST(SegmentCli, EmOnBrain3MatchesTruth) {
  const Brain b = write_brain("segment_cli_em");
  const fs::path out = b.dir / "classes.nii.gz", gain = b.dir / "gain.nii.gz";
  const auto r = run_cli("segment --json em " + q(b.image) + " " + q(out) + " --classes 3 --mask " +
                         q(b.mask) + " --bias-smoothness 6 --bias-field " + q(gain));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["classes"].size(), 3u);
  EXPECT_TRUE(j.contains("seconds"));
  const Image<std::uint8_t> labels = cast_image<std::uint8_t>(to_float(read_image(out)));
  EXPECT_TRUE(labels.geometry().same_grid(b.ph.labels.geometry(), 1e-4));
  for (int c = 1; c <= 3; ++c)
    EXPECT_GE(anatomesh::test::dice(labels, b.ph.labels, c, c), 0.95) << c;
  EXPECT_TRUE(fs::exists(gain));
  EXPECT_TRUE(fs::exists(out.string() + ".json"));
}

TEST(SegmentCli, ThresholdGrowAndComponents) {
  const Brain b = write_brain("segment_cli_misc");
  const fs::path th = b.dir / "otsu.nii.gz", grow = b.dir / "grow.nii.gz", cc = b.dir / "cc.nii.gz";
  auto r = run_cli("segment --json threshold " + q(b.image) + " " + q(th) + " --multi-otsu 3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["thresholds"].size(), 2u);
  const Vec3d ci = b.ph.image.geometry().world_to_index(b.ph.centre_mm);
  const Index3 seed{std::llround(ci.x()), std::llround(ci.y()), std::llround(ci.z())};
  const std::string s = std::to_string(seed[0]) + "," + std::to_string(seed[1]) + "," +
                        std::to_string(seed[2]);
  r = run_cli("segment --json grow " + q(b.image) + " " + q(grow) + " --seed " + s +
              " --lower 60 --upper 1000 --connectivity 26");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto lib = connected_threshold(b.ph.image.cview(), {seed},
                                       {.lower = 60, .upper = 1000, .connectivity = 26});
  const Image<std::uint8_t> cli = cast_image<std::uint8_t>(to_float(read_image(grow)));
  EXPECT_EQ(cli.buffer(), lib.buffer());
  // The same seed given in world LPS mm (--seed-world) grows the same region.
  const Vec3d w = b.ph.image.geometry().index_to_world(
      Vec3d(double(seed[0]), double(seed[1]), double(seed[2])));
  const fs::path grow_w = b.dir / "grow_world.nii.gz";
  r = run_cli("segment grow " + q(b.image) + " " + q(grow_w) + " --seed " + std::to_string(w.x()) +
              "," + std::to_string(w.y()) + "," + std::to_string(w.z()) +
              " --seed-world --lower 60 --upper 1000 --connectivity 26");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(cast_image<std::uint8_t>(to_float(read_image(grow_w))).buffer(), lib.buffer());
  r = run_cli("components " + q(grow) + " " + q(cc) + " --connectivity 6 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["components"].get<std::size_t>(),
            connected_components(lib.cview(), 6).table.size());
}

TEST(SegmentCli, BadInputGivesOneLineErrors) {
  const Brain b = write_brain("segment_cli_bad");
  const fs::path out = b.dir / "o.nii.gz";
  auto expect_fail = [](const anatomesh::test::RunResult& r, const std::string& word) {
    EXPECT_EQ(r.exit_code, 1) << r.err;
    EXPECT_NE(r.err.find("anatomesh: error:"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(word), std::string::npos) << r.err;
    EXPECT_LE(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  };
  expect_fail(run_cli("segment grow " + q(b.image) + " " + q(out) +
                      " --seed 500,1,1 --lower 1 --upper 2"),
              "--seed");
  expect_fail(run_cli("segment grow " + q(b.image) + " " + q(out) +
                      " --seed 1e4,0,0 --seed-world --lower 1 --upper 2"),
              "--seed");
  expect_fail(run_cli("segment confidence " + q(b.image) + " " + q(out) +
                      " --seed 0,0,999 --multiplier 2 --iterations 2 --radius 1"),
              "--seed");
  { // no threshold mode: a usage error (exit 2)
    const auto r = run_cli("segment threshold " + q(b.image) + " " + q(out));
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find("anatomesh: usage error:"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("--otsu"), std::string::npos) << r.err;
    EXPECT_LE(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  Image<std::uint8_t> empty(b.ph.labels.geometry(), 0);
  const fs::path em = b.dir / "empty.nii.gz";
  write_image(AnyImage(empty), em);
  expect_fail(run_cli("segment em " + q(b.image) + " " + q(out) + " --mask " + q(em)), "empty");
  expect_fail(run_cli("segment em " + q(b.image) + " " + q(out) + " --mask " + q(b.mask) +
                      " --classes 40"),
              "--classes");
  expect_fail(run_cli("segment em " + q(b.image) + " " + q(out) + " --mask " + q(b.mask) +
                      " --mrf 11"),
              "--mrf");
  expect_fail(run_cli("segment em " + q(b.image) + " " + q(out) + " --mask " + q(b.mask) +
                      " --label-rule median"),
              "--label-rule");
  expect_fail(run_cli("components " + q(b.mask) + " " + q(out) + " --connectivity 7"),
              "--connectivity");
  EXPECT_FALSE(fs::exists(out));
  // An existing output is refused without --force.
  ASSERT_EQ(run_cli("components " + q(b.mask) + " " + q(out)).exit_code, 0);
  expect_fail(run_cli("components " + q(b.mask) + " " + q(out)), "exists");
  EXPECT_EQ(run_cli("components " + q(b.mask) + " " + q(out) + " --force").exit_code, 0);
}

TEST(SegmentCli, SeedsAndEmptyRegionsAreSpokenOf) {
  // A 2-coordinate seed on a 3D image is refused (it used to mean z = 0 silently); a region
  // grown from seeds outside [lower, upper] is empty: an error naming the seed's value, no
  // output; a threshold that selects nothing writes its empty mask with a warning.
  const auto dir = test::scratch_dir("SegmentCliSeeds");
  ImageGeometry g;
  g.size = {10, 10, 10, 1};
  Image<float> img(g, 0.0f);
  for (std::int64_t z = 3; z < 7; ++z)
    for (std::int64_t y = 3; y < 7; ++y)
      for (std::int64_t x = 3; x < 7; ++x)
        img(x, y, z) = 100.0f;
  const auto in = dir / "cube.nrrd";
  write_image(AnyImage(img), in);
  const auto out = dir / "g.nii.gz";
  auto r = run_cli("segment grow --quiet " + q(in) + " " + q(out) +
                   " --seed 5,5 --lower 50 --upper 150");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("--seed"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  r = run_cli("segment grow --quiet " + q(in) + " " + q(out) +
              " --seed 5,5,5 --lower 500 --upper 900");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("has 100"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(out));
  r = run_cli("segment grow --json " + q(in) + " " + q(out) +
              " --seed 5,5,5 --lower 50 --upper 150");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["voxels"], 64);
  const auto t = dir / "t.nii.gz";
  r = run_cli("segment threshold " + q(in) + " " + q(t) + " --lower 1000");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("warning: the mask is empty"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("0..100"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(t));
}
