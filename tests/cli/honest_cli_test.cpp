// What the CLI tells its user: refused option combinations are usage errors (exit 2), help texts
// and the README claim only what exists, --vertices says which count it used, numbers never
// print as "-0", progress is rate-limited (a short run prints nothing), and --iso says which
// value it extracted at.
#include "support/paths.hpp"

#include "anatomesh/core/format.hpp"
#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/mesh/multilabel.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

std::int64_t lines(const std::string& s) { return std::count(s.begin(), s.end(), '\n'); }

// ------------------------------------------------------------------------------------------
// Progress rate limit (injected clock)

/// Reports `fraction` = t / duration every `step` seconds of a fake clock; returns the times at
/// which the throttle let an update through (and whether the end was shown).
std::vector<double> run_stage(ProgressThrottle& th, double& now, double duration, double step,
                              const std::string& stage, bool& end_shown) {
  std::vector<double> shown;
  for (double t = 0; t < duration; t += step) {
    now += step;
    if (th.show(t / duration, stage)) shown.push_back(now);
  }
  end_shown = th.show(1.0, stage);
  return shown;
}

TEST(ProgressThrottle, ShortWorkShowsNothing) {
  double now = 100;
  ProgressThrottle th(1.0, 0.5, [&] { return now; });
  bool end = true;
  EXPECT_TRUE(run_stage(th, now, 0.8, 0.01, "marching cubes", end).empty());
  EXPECT_FALSE(end); // not even the 100 %
  // marching cubes' 11 reports (every 10 %) over 0.2 s: nothing either
  EXPECT_TRUE(run_stage(th, now, 0.2, 0.02, "marching cubes", end).empty());
  EXPECT_FALSE(end);
}

TEST(ProgressThrottle, LongWorkIsShownAtMostOncePerInterval) {
  for (const double interval : {0.5, 5.0}) {
    double now = 0;
    ProgressThrottle th(1.0, interval, [&] { return now; });
    bool end = false;
    const auto shown = run_stage(th, now, 6.5, 0.001, "label surfaces", end);
    ASSERT_FALSE(shown.empty());
    EXPECT_GE(shown.front(), 1.0); // nothing during the first second
    EXPECT_LT(shown.front(), 1.01);
    for (std::size_t i = 1; i < shown.size(); ++i)
      EXPECT_GE(shown[i] - shown[i - 1], interval - 1e-9);
    EXPECT_LE(shown.size(), std::size_t(5.5 / interval) + 1);
    EXPECT_TRUE(end); // the line that was started is completed
    if (interval == 5.0) {
      EXPECT_LE(shown.size() + 1, 3u); // a few lines off a terminal
    }
  }
}

TEST(ProgressThrottle, EachStageWaitsAgain) {
  double now = 0;
  ProgressThrottle th(1.0, 0.5, [&] { return now; });
  bool end = false;
  EXPECT_FALSE(run_stage(th, now, 3.0, 0.01, "reading", end).empty());
  // a stage of the same name after the end of the first starts over: short, so silent
  EXPECT_TRUE(run_stage(th, now, 0.5, 0.01, "reading", end).empty());
  EXPECT_FALSE(end);
  EXPECT_TRUE(run_stage(th, now, 0.5, 0.01, "writing", end).empty());
}

/// Records every update a library call reports.
class Recorder final : public Progress {
public:
  std::vector<std::pair<std::string, double>> seen;

protected:
  void on_progress(double f, const std::string& stage) override { seen.emplace_back(stage, f); }
};

TEST(ProgressThrottle, MultiLabelSurfacesReportPerLabel) {
  ImageGeometry g;
  g.size = {12, 10, 8, 1};
  Image<std::uint8_t> lab(g, 0);
  for (std::int64_t v = 0; v < lab.count(); ++v) lab[v] = std::uint8_t(1 + v % 7); // 7 labels
  Recorder rec;
  const auto r =
      multilabel_surfaces(lab.cview(), {.connectivity = 6, .labels = {}, .progress = &rec});
  ASSERT_EQ(r.surfaces.size(), 7u);
  ASSERT_GE(rec.seen.size(), 7u);
  for (const auto& [stage, f] : rec.seen) EXPECT_EQ(stage, "label surfaces");
  EXPECT_EQ(rec.seen.back().second, 1.0);
}

// ------------------------------------------------------------------------------------------
// Numbers

TEST(DisplayValue, NeverNegativeZero) {
  EXPECT_FALSE(std::signbit(display_value(-0.0)));
  EXPECT_EQ(display_value(-0.0), 0.0);
  EXPECT_FALSE(std::signbit(display_value(-1e-17, 6))); // would print "-0.000000"
  EXPECT_EQ(display_value(-4e-7, 6), 0.0);
  EXPECT_EQ(display_value(-6e-7, 6), -6e-7); // prints -0.000001
  EXPECT_EQ(display_value(-1e-17), -1e-17);  // shortest form prints it as it is
  EXPECT_EQ(display_value(-0.5), -0.5);
  EXPECT_TRUE(std::isnan(display_value(std::nan(""), 3)));
}

TEST(HonestCli, InfoPrintsNoNegativeZero) {
  // nibabel writes an identity RAS affine: the LPS origin and direction have −0 entries.
  const fs::path dir = test::scratch_dir("honest_info");
  const fs::path img = dir / "zero.nii.gz";
  const std::string py = "/usr/bin/python3 -c \"import numpy as np, nibabel as nib; "
                         "nib.save(nib.Nifti1Image(np.zeros((4,5,6), np.float32), np.eye(4)), '" +
                         img.string() + "')\"";
  if (std::system(py.c_str()) != 0 || !fs::exists(img)) GTEST_SKIP() << "nibabel missing";
  const auto r = test::run_cli("info " + q(img));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("origin:"), std::string::npos) << r.out;
  const std::regex negative_zero("-0(\\.0+)?(?![0-9.])");
  EXPECT_FALSE(std::regex_search(r.out, negative_zero)) << r.out;
}

// ------------------------------------------------------------------------------------------
// Usage errors

struct Inputs {
  fs::path dir, image, labels, mesh;
};

const Inputs& inputs() {
  static const Inputs in = [] {
    Inputs i;
    i.dir = test::scratch_dir("honest_cli");
    i.image = i.dir / "sphere.nii.gz";
    i.labels = i.dir / "sphere_labels.nii.gz";
    i.mesh = i.dir / "sphere.vtp";
    const auto r = test::run_cli("phantom sphere " + q(i.image) + " --size 24 --labels " +
                                 q(i.labels));
    EXPECT_EQ(r.exit_code, 0) << r.err;
    const auto s = test::run_cli("surface " + q(i.image) + " " + q(i.mesh) + " --iso 50.5");
    EXPECT_EQ(s.exit_code, 0) << s.err;
    return i;
  }();
  return in;
}

void expect_usage(const std::string& args, const std::string& word, const fs::path& out) {
  const auto r = test::run_cli(args);
  EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.err;
  EXPECT_EQ(r.err.rfind("anatomesh: usage error: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find(word), std::string::npos) << "expected '" << word << "' in " << r.err;
  EXPECT_EQ(lines(r.err), 1) << r.err;
  EXPECT_FALSE(fs::exists(out)) << out;
}

TEST(HonestCli, RefusedOptionCombinationsExitWithTwo) {
  const Inputs& in = inputs();
  const fs::path out = in.dir / "out.vtp", img_out = in.dir / "out.nii.gz";
  const std::string img = q(in.image), lab = q(in.labels);
  expect_usage("surface " + lab + " " + q(out) + " --labels all --method mc", "--labels", out);
  expect_usage("surface " + img + " " + q(out) + " --iso 50 --mt-split 5", "--mt-split", out);
  expect_usage("surface " + img + " " + q(out) + " --iso 50 --method dual", "--method dual", out);
  expect_usage("surface " + lab + " " + q(out) + " --label 1 --split " + q(in.dir / "s"),
               "--split", out);
  expect_usage("phantom sphere " + q(img_out) + " --frames 9", "--frames", img_out);
  expect_usage("segment threshold " + img + " " + q(img_out) + " --otsu --lower 3",
               "exactly one", img_out);
  expect_usage("segment threshold " + img + " " + q(img_out) + " --lower 3 --bins 64", "--bins",
               img_out);
  expect_usage("filter gaussian " + img + " " + q(img_out) + " --sigma 1 --spacing 1,1,1",
               "--spacing", img_out);
  expect_usage("morph erode " + lab + " " + q(img_out), "--radius", img_out);
  expect_usage("convert " + q(in.mesh) + " " + q(out) + " --pixel-type u8", "--pixel-type", out);
  expect_usage("info " + img + " --assume-ras", "--assume-ras", out);
  expect_usage("segment simplex " + img + " " + q(out) + " --init sphere:11.5,11.5,11.5,5 "
               "--edges " + lab, "--edges", out);
  // a value out of its range is still an input error (exit 1), as CLI11's own checks are 2
  const auto bad = test::run_cli("phantom sphere " + q(img_out) + " --noise -1");
  EXPECT_EQ(bad.exit_code, 1) << bad.err;
  EXPECT_EQ(bad.err.rfind("anatomesh: error: ", 0), 0u) << bad.err;
}

// ------------------------------------------------------------------------------------------
// Texts

TEST(HonestCli, HelpTextsSpeakToUsers) {
  for (const std::string cmd : {"info", "convert", "phantom", "slices", "filter", "morph",
                                "components", "segment", "surface", "overlay", "compare"}) {
    const auto r = test::run_cli(cmd + " --help");
    ASSERT_EQ(r.exit_code, 0) << cmd << r.err;
    for (const std::string word : {"lecture", "seed 0", "session"})
      EXPECT_EQ(r.out.find(word), std::string::npos) << cmd << " --help says '" << word << "'";
  }
  const auto s = test::run_cli("surface --help");
  EXPECT_NE(s.out.find("iso_used"), std::string::npos);
  EXPECT_NE(s.out.find("samples >= V are inside"), std::string::npos);
  EXPECT_NE(s.out.find("voxel_volume_mm3"), std::string::npos); // the dual's volume step
  // the README claims no simplification or tetrahedral meshes (not implemented)
  std::ifstream f(test::source_dir() / "README.md");
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string readme = ss.str();
  EXPECT_EQ(readme.find("error-bounded simplification"), std::string::npos);
  EXPECT_NE(readme.find("not implemented yet"), std::string::npos);
  EXPECT_EQ(readme.find("../shared"), std::string::npos);
}

TEST(HonestCli, VerticesSaysWhichCountTheSphereHas) {
  const Inputs& in = inputs();
  const fs::path out = in.dir / "simplex.vtp";
  const auto r = test::run_cli("segment simplex " + q(in.image) + " " + q(out) +
                               " --init sphere:11.5,11.5,11.5,5 --vertices 2000 --iterations 2 "
                               "--json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("--vertices 2000"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("1280"), std::string::npos) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["vertices_requested"], 2000);
  EXPECT_EQ(j["vertices"], 1280);
  // a count the icosphere gives exactly: no note
  const auto e = test::run_cli("segment simplex " + q(in.image) + " " + q(in.dir / "s2.vtp") +
                               " --init sphere:11.5,11.5,11.5,5 --vertices 1280 --iterations 2");
  ASSERT_EQ(e.exit_code, 0) << e.err;
  EXPECT_EQ(e.err.find("--vertices"), std::string::npos) << e.err;
}

// ------------------------------------------------------------------------------------------
// Progress and iso on real runs

TEST(HonestCli, ShortRunPrintsNothingOnStderr) {
  const Inputs& in = inputs();
  const auto r = test::run_cli("surface " + q(in.image) + " " + q(in.dir / "quiet.vtp") +
                               " --iso 50.5");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  const auto l = test::run_cli("surface " + q(in.labels) + " " + q(in.dir / "quiet_labels.vtp") +
                               " --labels all --split " + q(in.dir / "split"));
  ASSERT_EQ(l.exit_code, 0) << l.err;
  EXPECT_EQ(l.err.find("%"), std::string::npos) << l.err;
}

TEST(HonestCli, IsoOnSampleValuesSaysWhatItExtracted) {
  const Inputs& in = inputs();
  // integer labels: --iso 1 is extracted at 0.5, the same surface as --iso 0.5
  const auto a = test::run_cli("surface " + q(in.labels) + " " + q(in.dir / "a.vtp") +
                               " --iso 1 --json");
  const auto b = test::run_cli("surface " + q(in.labels) + " " + q(in.dir / "b.vtp") +
                               " --iso 0.5 --json");
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(b.exit_code, 0) << b.err;
  const auto ja = nlohmann::json::parse(a.out), jb = nlohmann::json::parse(b.out);
  EXPECT_EQ(ja["parameters"]["iso"], 1.0);
  EXPECT_EQ(ja["parameters"]["iso_used"], 0.5);
  EXPECT_GT(ja["parameters"]["samples_equal_iso"].get<std::int64_t>(), 0);
  EXPECT_EQ(ja["metrics"]["triangles"], jb["metrics"]["triangles"]);
  EXPECT_EQ(ja["metrics"]["volume_mm3"], jb["metrics"]["volume_mm3"]);
  EXPECT_NE(a.err.find("0.5"), std::string::npos) << a.err; // the note on stderr
  EXPECT_EQ(jb["parameters"]["iso_used"], 0.5);
  EXPECT_EQ(jb["parameters"]["samples_equal_iso"], 0);
  // float image (phantom intensities 0 and 100): half a float step below 100
  const auto c = test::run_cli("surface " + q(in.image) + " " + q(in.dir / "c.vtp") +
                               " --iso 100 --json");
  ASSERT_EQ(c.exit_code, 0) << c.err;
  const auto jc = nlohmann::json::parse(c.out);
  const double used = jc["parameters"]["iso_used"].get<double>();
  EXPECT_LT(used, 100.0);
  EXPECT_GT(used, double(std::nextafter(100.0f, 0.0f)));
  for (const std::string method : {"mc", "mt"}) {
    const auto m = test::run_cli("surface " + q(in.labels) + " " +
                                 q(in.dir / ("m_" + method + ".vtp")) + " --iso 1 --method " +
                                 method + " --json");
    ASSERT_EQ(m.exit_code, 0) << m.err;
    const auto jm = nlohmann::json::parse(m.out);
    EXPECT_EQ(jm["parameters"]["iso_used"], 0.5) << method;
  }
}

} // namespace
