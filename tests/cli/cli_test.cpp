// Golden CLI cases: `anatomesh info/convert/phantom/slices` end to end, compared with ITK's reader,
// analytic meshes and ground-truth labels; exit codes and bad input at the command line.
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include "itk_geometry_ref.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <regex>
#include <set>
#include <sstream>
#include <vector>

namespace fs = std::filesystem;

namespace anatomesh {
namespace {

using test::run_cli;

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

/// A float image of `size` (unit spacing, origin 0): 100 in the box [lo, hi) of voxel indices,
/// 0 elsewhere.
Image<float> box_image(const std::array<std::int64_t, 3>& size,
                       const std::array<std::int64_t, 3>& lo,
                       const std::array<std::int64_t, 3>& hi) {
  ImageGeometry g;
  g.size = {size[0], size[1], size[2], 1};
  Image<float> img(g, 0.0f);
  for (std::int64_t z = lo[2]; z < hi[2]; ++z)
    for (std::int64_t y = lo[1]; y < hi[1]; ++y)
      for (std::int64_t x = lo[0]; x < hi[0]; ++x)
        img(x, y, z) = 100.0f;
  return img;
}

fs::path real_t1() { return test::itk_examples_dir() / "KmeansTest_T1UCharRaw.nii.gz"; }
fs::path real_mask() { return test::itk_examples_dir() / "KmeansTest_T1RawSkullStrip.nii.gz"; }

nlohmann::json parse_json(const test::RunResult& r) {
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return nlohmann::json::parse(r.out);
}

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), {}};
}

int count_lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

/// No temporary files left behind in `dir`.
void expect_no_temp_files(const fs::path& dir) {
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".anatomesh-tmp"), std::string::npos)
        << e.path();
}

/// Runs `args` ("VERB [SUBVERB] --options...") as "VERB --quiet IN OUT --options..." and expects
/// a refusal: exit 1, one line "anatomesh: error: ..." that contains each of `shown`, no OUT.
void expect_refused(const std::string& args, const fs::path& in, const fs::path& out,
                    const std::vector<std::string>& shown) {
  const std::string verb = args.substr(0, args.find(" --"));
  const auto r = run_cli(verb + " --quiet " + q(in) + " " + q(out) + args.substr(verb.size()));
  EXPECT_EQ(r.exit_code, 1) << args << ": " << r.err;
  EXPECT_EQ(r.err.rfind("anatomesh: error: ", 0), 0u) << args << ": " << r.err;
  for (const auto& s : shown)
    EXPECT_NE(r.err.find(s), std::string::npos) << args << ": " << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << ": " << r.err;
  EXPECT_FALSE(fs::exists(out)) << args;
}

/// The same for options that do not go together: a usage error (exit 2).
void expect_usage(const std::string& args, const fs::path& in, const fs::path& out,
                  const std::vector<std::string>& shown) {
  const std::string verb = args.substr(0, args.find(" --"));
  const auto r = run_cli(verb + " --quiet " + q(in) + " " + q(out) + args.substr(verb.size()));
  EXPECT_EQ(r.exit_code, 2) << args << ": " << r.err;
  EXPECT_EQ(r.err.rfind("anatomesh: usage error: ", 0), 0u) << args << ": " << r.err;
  for (const auto& s : shown)
    EXPECT_NE(r.err.find(s), std::string::npos) << args << ": " << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << ": " << r.err;
  EXPECT_FALSE(fs::exists(out)) << args;
}

void expect_timing_keys(const nlohmann::json& j) {
  ASSERT_TRUE(j.contains("seconds"));
  for (const char* k : {"read", "compute", "write"}) {
    ASSERT_TRUE(j["seconds"].contains(k)) << k;
    EXPECT_GE(j["seconds"][k].get<double>(), 0.0);
  }
  ASSERT_TRUE(j.contains("threads"));
  EXPECT_GE(j["threads"].get<int>(), 1);
}

TEST(CliInfo, RealT1MatchesItkReader) {
  if (!fs::exists(real_t1())) GTEST_SKIP() << "insighttoolkit5-examples not installed";
  const auto j = parse_json(run_cli("info --json " + q(real_t1())));
  EXPECT_EQ(j["kind"], "image");
  EXPECT_EQ(j["size"], nlohmann::json({128, 128, 62}));
  EXPECT_EQ(j["spacing"], nlohmann::json({2.0, 2.0, 3.0}));
  const auto ref = test::itk_read_geometry(real_t1().string());
  for (int a = 0; a < 3; ++a) {
    EXPECT_EQ(j["size"][a].get<std::int64_t>(), ref.size[std::size_t(a)]);
    EXPECT_NEAR(j["spacing"][a].get<double>(), ref.spacing[std::size_t(a)], 1e-6);
    EXPECT_NEAR(j["origin"][a].get<double>(), ref.origin[std::size_t(a)], 1e-6);
  }
  ASSERT_EQ(j["direction"].size(), 9u);
  for (std::size_t n = 0; n < 9; ++n)
    EXPECT_NEAR(j["direction"][n].get<double>(), ref.direction[n], 1e-6) << n;
  EXPECT_NEAR(j["min"].get<double>(), ref.min, 1e-9);
  EXPECT_NEAR(j["max"].get<double>(), ref.max, 1e-9);
  EXPECT_NEAR(j["mean"].get<double>(), ref.mean, 1e-9 * std::abs(ref.mean) + 1e-12);
  EXPECT_TRUE(j.contains("pixel_type"));
  EXPECT_EQ(j["nan"], 0);
  EXPECT_EQ(j["inf"], 0);
  expect_timing_keys(j);

  // Human-readable form names the size and spacing.
  const auto h = run_cli("info " + q(real_t1()));
  EXPECT_EQ(h.exit_code, 0) << h.err;
  EXPECT_NE(h.out.find("128 x 128 x 62"), std::string::npos) << h.out;
}

struct MeshCase {
  const char* name;
  TriMesh mesh;
};

TEST(CliInfo, AnalyticMeshes) {
  const auto dir = test::scratch_dir("CliInfoMeshes");
  const double r = 20;
  // Icosphere (subdivision 4): area/volume of the inscribed polyhedron are within 0.5% of the
  // sphere's; Euler 2, genus 0, closed, oriented.
  {
    const auto path = dir / "ico.vtp";
    write_mesh(make_icosphere(Vec3d(3, -4, 5), r, 4), path);
    const auto j = parse_json(run_cli("info --json " + q(path)));
    EXPECT_EQ(j["kind"], "mesh");
    EXPECT_EQ(j["triangles"], 20 * 256);
    EXPECT_EQ(j["vertices"], 10 * 256 + 2);
    EXPECT_NEAR(j["area_mm2"].get<double>(), 4 * M_PI * r * r, 0.005 * 4 * M_PI * r * r);
    EXPECT_NEAR(j["volume_mm3"].get<double>(), 4.0 / 3 * M_PI * r * r * r,
                0.008 * 4.0 / 3 * M_PI * r * r * r);
    EXPECT_LT(j["area_mm2"].get<double>(), 4 * M_PI * r * r); // inscribed
    EXPECT_EQ(j["euler"], 2);
    EXPECT_EQ(j["genus"], 0);
    EXPECT_EQ(j["components"], 1);
    EXPECT_EQ(j["boundary_edges"], 0);
    EXPECT_EQ(j["nonmanifold_edges"], 0);
    EXPECT_EQ(j["closed"], true);
    EXPECT_EQ(j["oriented"], true);
    EXPECT_NEAR(j["bounds"]["min"][0].get<double>(), 3 - r, 1e-6);
    EXPECT_NEAR(j["bounds"]["max"][2].get<double>(), 5 + r, 1e-6);
    expect_timing_keys(j);
  }
  // Torus: genus 1, Euler 0.
  {
    const auto path = dir / "torus.stl";
    write_mesh(make_torus(30, 10, 48, 24), path);
    const auto j = parse_json(run_cli("info --json " + q(path)));
    EXPECT_EQ(j["euler"], 0);
    EXPECT_EQ(j["genus"], 1);
    EXPECT_EQ(j["closed"], true);
    // Polyhedral torus: area within 1% of 4π²Rr.
    EXPECT_NEAR(j["area_mm2"].get<double>(), 4 * M_PI * M_PI * 300, 0.01 * 4 * M_PI * M_PI * 300);
  }
  // Open cylinder: 2 boundary loops, 2·n_around boundary edges, not closed, Euler 0.
  {
    const auto path = dir / "cyl.ply";
    write_mesh(make_cylinder(10, 40, 32, 5), path);
    const auto j = parse_json(run_cli("info --json " + q(path)));
    EXPECT_EQ(j["boundary_loops"], 2);
    EXPECT_EQ(j["boundary_edges"], 64);
    EXPECT_EQ(j["closed"], false);
    EXPECT_EQ(j["euler"], 0);
    // no enclosed volume: the divergence sum of an open mesh moves with the origin (this one
    // gave 0 mm^3 for a cylinder about the origin, and anything after a shift)
    EXPECT_TRUE(j["volume_mm3"].is_null()) << j["volume_mm3"];
    const auto text = run_cli("info " + q(path));
    EXPECT_NE(text.out.find("volume:      undefined (the mesh is not closed and oriented)"),
              std::string::npos)
        << text.out;
  }
}

// A surface open at the image border has no enclosed volume (its divergence sum depends on the
// origin): surface gives null and says so, and --cap closes it and gives the volume.
TEST(CliSurface, OpenSurfaceHasNoVolumeUntilCapped) {
  const auto dir = test::scratch_dir("CliSurfaceOpenVolume");
  const auto in = dir / "border_box.nrrd";
  write_image(AnyImage(box_image({12, 12, 12}, {0, 3, 3}, {6, 9, 9})), in); // touches x = 0
  const auto open = run_cli("surface --json --iso 50 " + q(in) + " " + q(dir / "open.vtp"));
  ASSERT_EQ(open.exit_code, 0) << open.err;
  const auto jo = parse_json(open);
  EXPECT_EQ(jo["metrics"]["closed"], false);
  EXPECT_TRUE(jo["metrics"]["volume_mm3"].is_null()) << jo["metrics"]["volume_mm3"];
  const auto text =
      run_cli("surface --quiet --force --iso 50 " + q(in) + " " + q(dir / "open.vtp"));
  EXPECT_NE(text.out.find("volume undefined"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("use --cap"), std::string::npos) << text.out;
  const auto capped =
      parse_json(run_cli("surface --json --cap --iso 50 " + q(in) + " " + q(dir / "cap.vtp")));
  EXPECT_EQ(capped["metrics"]["closed"], true);
  // 6 x 6 x 6 voxels of 100 in 0, capped by a layer of 0 beyond the border: the iso-50 surface
  // is the cube of side 6 around them with its 12 edges bevelled by half a voxel (6 x 1/8 mm^3
  // each); what the corners add back is below 1 mm^3
  EXPECT_NEAR(capped["metrics"]["volume_mm3"].get<double>(), 216 - 12 * 6 * 0.125, 1.0);
}

TEST(CliInfo, NanImageReportsNanCount) {
  const auto dir = test::scratch_dir("CliInfoNan");
  ImageGeometry g;
  g.size = {6, 5, 4, 1};
  g.spacing = {0.5, 1.5, 2.5};
  Image<float> img(g, 7.0f);
  img[3] = std::numeric_limits<float>::quiet_NaN();
  img[10] = std::numeric_limits<float>::quiet_NaN();
  img[11] = std::numeric_limits<float>::infinity();
  img[12] = -2.0f;
  const auto path = dir / "nan.nrrd";
  write_image(AnyImage(img), path);
  const auto r = run_cli("info --json " + q(path));
  const auto j = parse_json(r);
  EXPECT_EQ(j["nan"], 2);
  EXPECT_EQ(j["inf"], 1);
  EXPECT_EQ(j["min"], -2.0);
  EXPECT_EQ(j["max"], 7.0);
  EXPECT_NE(r.err.find("NaN"), std::string::npos) << "a warning on stderr: " << r.err;
}

TEST(CliBadInput, NanImageRefusedWhereItWouldSpreadAndNamed) {
  // Smoothing, gradients, GVF, marching cubes and the simplex model's forces cannot use a NaN
  // or an infinity: one line naming the file, exit 1, no output. Resampling keeps them local,
  // and a distance map reads NaN as background, as masks do everywhere.
  const auto dir = test::scratch_dir("CliNanRefused");
  Image<float> img = box_image({12, 12, 12}, {3, 3, 3}, {9, 9, 9});
  img(1, 1, 1) = std::numeric_limits<float>::quiet_NaN();
  img(10, 10, 10) = std::numeric_limits<float>::infinity();
  const auto in = dir / "nan.nrrd";
  write_image(AnyImage(img), in);
  struct Case {
    std::string args, output;
  };
  for (const Case& c : {Case{"filter gaussian --sigma 1", "g.nii.gz"},
                        Case{"filter gradient --sigma 1", "d.nii.gz"},
                        Case{"filter gvf", "v.nii.gz"}, Case{"surface --iso 50", "s.stl"},
                        Case{"segment simplex --init sphere:6,6,6,2", "m.vtp"}}) {
    expect_refused(c.args, in, dir / c.output, {"nan.nrrd"});
  }
  const auto r = run_cli("filter distance --quiet " + q(in) + " " + q(dir / "dist.nrrd"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto d = std::get<Image<float>>(read_image(dir / "dist.nrrd"));
  EXPECT_GT(d(1, 1, 1), 0.0f) << "the NaN voxel is background: its distance is positive";
  EXPECT_EQ(d(5, 5, 5), 0.0f);
  EXPECT_EQ(run_cli("filter resample --quiet --spacing 2,2,2 " + q(in) + " " + q(dir / "r.nrrd"))
                .exit_code,
            0);
}

TEST(CliBadInput, NonManifoldInitialMeshIsNamedAndHasNoGenus) {
  // Three triangles on one edge: `info` says the genus is undefined (the library's −1 is no
  // genus), and `segment simplex --init-mesh` names the file in its topology error.
  const auto dir = test::scratch_dir("CliNonManifold");
  const auto obj = dir / "fin.obj";
  {
    std::ofstream o(obj);
    o << "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 0 -1 0\nf 1 2 3\nf 1 2 4\nf 1 2 5\n";
  }
  const auto info = run_cli("info " + q(obj));
  ASSERT_EQ(info.exit_code, 0) << info.err;
  EXPECT_NE(info.out.find("genus:       undefined"), std::string::npos) << info.out;
  EXPECT_EQ(parse_json(run_cli("info --json " + q(obj)))["genus"], -1);
  ImageGeometry g;
  g.size = {16, 16, 16, 1};
  const auto img = dir / "img.nrrd";
  write_image(AnyImage(Image<float>(g, 1.0f)), img);
  const auto out = dir / "m.vtp";
  const auto r =
      run_cli("segment simplex --quiet " + q(img) + " " + q(out) + " --init-mesh " + q(obj));
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("--init-mesh"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("fin.obj"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CliBadInput, InitialModelOffTheImageIsRefused) {
  // A sphere that holds the whole image (every vertex beyond its corners) and a mesh 1 m away:
  // no vertex lies over the image, the model could only follow its balloon force.
  const auto dir = test::scratch_dir("CliInitOff");
  ImageGeometry g;
  g.size = {16, 16, 16, 1};
  const auto img = dir / "img.nrrd";
  write_image(AnyImage(Image<float>(g, 1.0f)), img);
  const auto far = dir / "far.stl";
  write_mesh(make_icosphere(Vec3d(1000, 0, 0), 5.0, 2), far);
  const auto near = dir / "near.stl";
  write_mesh(make_icosphere(Vec3d(7.5, 7.5, 7.5), 4.0, 2), near);
  const auto out = dir / "m.vtp";
  for (const std::string& init :
       {std::string("--init sphere:7.5,7.5,7.5,1000"), "--init-mesh " + q(far)}) {
    const auto r = run_cli("segment simplex --quiet " + q(img) + " " + q(out) + " " + init);
    EXPECT_EQ(r.exit_code, 1) << init << ": " << r.err;
    EXPECT_NE(r.err.find(init.substr(0, init.find(' '))), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("img.nrrd"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out)) << init;
  }
  const auto ok = run_cli("segment simplex --quiet --iterations 3 " + q(img) + " " + q(out) +
                          " --init-mesh " + q(near));
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
}

TEST(CliBadInput, WrongOutputFormatIsRefusedBeforeAnyWork) {
  // An image command given a mesh name and the reverse: refused before the input is read, so
  // stderr has the error line alone (no progress) even without --quiet.
  const auto dir = test::scratch_dir("CliWrongOutput");
  const Image<float> img = box_image({12, 12, 12}, {6, 6, 6}, {7, 7, 7});
  const auto in = dir / "in.nrrd";
  write_image(AnyImage(img), in);
  for (const std::string args : {"surface --iso 50 IN OUT.nii.gz", "filter gaussian IN OUT.stl",
                                 "morph dilate --radius 1 IN OUT.vtp", "components IN OUT.obj"}) {
    std::string cmd = args;
    cmd.replace(cmd.find("IN"), 2, q(in));
    const auto pos = cmd.find("OUT");
    const std::string out = (dir / ("out" + cmd.substr(pos + 3))).string();
    cmd.replace(pos, cmd.size() - pos, q(out));
    const auto r = run_cli(cmd);
    EXPECT_EQ(r.exit_code, 1) << args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << ": " << r.err;
    EXPECT_EQ(r.err.rfind("anatomesh: error: ", 0), 0u) << args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << args;
  }
}

TEST(CliBadInput, LabelImagesOnTwoGridsAreNamedWithTheirGrids) {
  const auto dir = test::scratch_dir("CliCompareGrids");
  ImageGeometry g;
  g.size = {8, 8, 8, 1};
  ImageGeometry h = g;
  h.origin = Vec3d(2.5, 0, 0);
  const auto a = dir / "a.nrrd", b = dir / "b.nrrd";
  write_image(AnyImage(Image<std::uint8_t>(g, 1)), a);
  write_image(AnyImage(Image<std::uint8_t>(h, 1)), b);
  const auto r = run_cli("compare " + q(a) + " " + q(b));
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("a.nrrd"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("b.nrrd"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("(2.5, 0, 0)"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(run_cli("compare " + q(a) + " " + q(a)).exit_code, 0);
}

TEST(CliBadInput, SingleSliceSurfaceNamesTheFileAndCapClosesIt) {
  // One slice has no cell of marching cubes: the library's error reaches the user with the
  // file's name; with --cap the slice's thresholded region becomes a closed slab.
  const auto dir = test::scratch_dir("CliSingleSlice");
  const Image<float> img = box_image({10, 10, 1}, {3, 3, 0}, {7, 7, 1});
  const auto in = dir / "slice.nrrd";
  write_image(AnyImage(img), in);
  const auto r = run_cli("surface --quiet --iso 50 " + q(in) + " " + q(dir / "s.stl"));
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("slice.nrrd' is a single slice (10x10)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--cap"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "s.stl"));
  // the simplex mesh says the same of a slice, and counts the frames of a 4D image
  expect_refused("segment simplex --init sphere:5,5,0,2", in, dir / "m.vtp",
                 {"slice.nrrd' is a single slice (10x10)"});
  ImageGeometry g4;
  g4.dimension = 4;
  g4.size = {6, 6, 6, 3};
  const auto in4 = dir / "frames.nrrd";
  write_image(AnyImage(Image<float>(g4, 1.0f)), in4);
  expect_refused("segment simplex --init sphere:3,3,3,2", in4, dir / "m.vtp",
                 {"frames.nrrd' is 4D (3 frames)"});
  const auto c = run_cli("surface --quiet --json --cap --iso 50 " + q(in) + " " + q(dir / "c.stl"));
  const auto j = parse_json(c);
  ASSERT_TRUE(j.contains("metrics")) << c.out;
  EXPECT_EQ(j["metrics"]["closed"], true) << c.out;
  EXPECT_EQ(j["metrics"]["genus"], 0) << c.out;
}

TEST(CliBadInput, AbsurdNumbersAreRefusedInOneLineNamingTheOption) {
  // Each of these ran before: a search range of 1e9 mm overflowed the sample count (an
  // allocator's message, or a crash for 1e308), --threshold nan and --locality nan were taken
  // for "not given", a seed of 1e20 wrapped to -2^63 in the message, noise of 1e308 wrote
  // infinite samples. Now: exit 1, one line naming the option, no output.
  const auto dir = test::scratch_dir("CliAbsurdNumbers");
  const auto in = dir / "box.nrrd";
  write_image(AnyImage(box_image({16, 16, 16}, {4, 4, 4}, {12, 12, 12})), in);
  struct Case {
    std::string args, output, option, shown;
  };
  const std::string simplex = "segment simplex --init sphere:8,8,8,3 ";
  for (const Case& c :
       {Case{simplex + "--range 1e9", "m.vtp", "--range", "2e+09 search steps"},
        Case{simplex + "--range 1e308", "m.vtp", "--range", "1e+308"},
        Case{simplex + "--threshold nan", "m.vtp", "--threshold", "nan"},
        Case{simplex + "--threshold -1", "m.vtp", "--threshold", "-1"},
        Case{simplex + "--locality nan", "m.vtp", "--locality", "[0, 1]"},
        Case{"segment threshold --otsu --lower nan", "t.nrrd", "--lower", "nan"},
        Case{"segment grow --seed 1e20,8,8 --lower 50 --upper 150", "g.nrrd", "--seed", "1e20,8,8"},
        Case{"segment grow --seed-world --seed 8,8,1e20 --lower 50 --upper 150", "g.nrrd", "--seed",
             "voxel 8,8,1e+20"},
        Case{"filter resample --spacing 1e9,1,1", "r.nrrd", "spacing", "got 1e+09 on axis 0"}}) {
    expect_refused(c.args, in, dir / c.output, {c.option, c.shown});
  }
  const auto noise = run_cli("phantom sphere --quiet --size 16 --noise 1e308 " + q(dir / "p.nrrd"));
  EXPECT_EQ(noise.exit_code, 1) << noise.err;
  EXPECT_NE(noise.err.find("--noise"), std::string::npos) << noise.err;
  EXPECT_FALSE(fs::exists(dir / "p.nrrd"));
  // an option of another phantom kind was ignored, unchecked
  const auto frames = run_cli("phantom sphere --quiet --size 16 --frames 5 " + q(dir / "p.nrrd"));
  EXPECT_EQ(frames.exit_code, 2) << frames.err; // options that do not go together
  EXPECT_NE(frames.err.find("--frames: only applies to the beating phantom"), std::string::npos)
      << frames.err;
  EXPECT_FALSE(fs::exists(dir / "p.nrrd"));
  // a negative noise seed wrapped to 2^64 - 1
  const auto seed = run_cli("phantom sphere --quiet --size 16 --seed -1 " + q(dir / "p.nrrd"));
  EXPECT_EQ(seed.exit_code, 2) << seed.err;
  EXPECT_NE(seed.err.find("--seed"), std::string::npos) << seed.err;
  EXPECT_FALSE(fs::exists(dir / "p.nrrd"));
  // --multi-otsu 0 stood for "not given"
  const auto k0 =
      run_cli("segment threshold --otsu --multi-otsu 0 " + q(in) + " " + q(dir / "k.nrrd"));
  EXPECT_EQ(k0.exit_code, 2) << k0.err;
  EXPECT_NE(k0.err.find("--multi-otsu"), std::string::npos) << k0.err;
  EXPECT_FALSE(fs::exists(dir / "k.nrrd"));
  // the same range that is refused at 1e9 mm works at a sensible length
  const auto ok =
      run_cli("segment simplex --quiet --iterations 3 --range 20 --init sphere:8,8,8,3 " + q(in) +
              " " + q(dir / "ok.vtp"));
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  // usage errors print their bounds in the shortest form, not CLI11's six decimals
  const auto px = run_cli("slices --pixel-size -1 " + q(in) + " " + q(dir / "s.png"));
  EXPECT_EQ(px.exit_code, 2) << px.err;
  EXPECT_NE(px.err.find("must be in [0, 1000], got -1"), std::string::npos) << px.err;
  const auto mt = run_cli("components --max-table -5 " + q(in) + " " + q(dir / "c.nrrd"));
  EXPECT_EQ(mt.exit_code, 2) << mt.err;
  EXPECT_EQ(mt.err.find(".000000"), std::string::npos) << mt.err;
}

TEST(CliBadInput, OptionsOfAnotherMethodAreRefusedNotIgnored) {
  // Each was accepted and had no effect: a user who asks for 5-tetrahedra cells, a voxel
  // connectivity for marching cubes, histogram bins for a band threshold or an adaptation
  // cadence without adaptation would believe the result followed it.
  const auto dir = test::scratch_dir("CliOptionsOfAnotherMethod");
  const auto in = dir / "box.nrrd";
  write_image(AnyImage(box_image({16, 16, 16}, {4, 4, 4}, {12, 12, 12})), in);
  struct Case {
    std::string args, output, shown;
  };
  for (const Case& c :
       {Case{"surface --iso 50 --mt-split 5", "s.vtp", "--mt-split applies to --method mt only"},
        Case{"surface --iso 50 --connectivity 18", "s.vtp", "--connectivity applies to"},
        Case{"segment threshold --lower 50 --bins 64", "t.nrrd", "--bins: only applies"},
        Case{"segment simplex --init sphere:8,8,8,3 --adapt-rounds 5", "m.vtp",
             "--adapt-rounds: only applies with --adapt"},
        Case{"segment em --no-bias --bias-smoothness 5", "e.nrrd",
             "--bias-smoothness: there is no gain field"},
        Case{"segment em --no-bias --corrected " + q(dir / "c.nrrd"), "e.nrrd",
             "--corrected: there is no gain field"},
        Case{"segment em --mrf 0 --mrf-iterations 5", "e.nrrd", "--mrf-iterations: only applies"},
        Case{"segment simplex --init sphere:8,8,8,3 --external-force region --polarity dark",
             "m.vtp", "--polarity: only applies to the gradient and distance forces"},
        Case{"segment simplex --init sphere:8,8,8,3 --assume-ras", "m.vtp",
             "--assume-ras applies to the file of --init-mesh only"},
        Case{"convert --allow-irregular", "c.nii.gz", "--allow-irregular applies to DICOM"},
        Case{"convert --assume-ras", "c.nii.gz", "--assume-ras applies to mesh inputs only"}}) {
    expect_usage(c.args, in, dir / c.output, {c.shown});
  }
  // two label images have no mesh to read nor triangles to sample
  for (const std::string opt : {"--subdivision 4", "--assume-ras"}) {
    const auto r = run_cli("compare " + opt + " " + q(in) + " " + q(in));
    EXPECT_EQ(r.exit_code, 2) << opt << ": " << r.err;
    EXPECT_NE(r.err.find(opt.substr(0, opt.find(' ')) + " applies when A or B is a mesh"),
              std::string::npos)
        << r.err;
  }
  const auto info = run_cli("info --assume-ras " + q(in));
  EXPECT_EQ(info.exit_code, 2) << info.err; // a usage error
  EXPECT_NE(info.err.find("--assume-ras applies to mesh files only"), std::string::npos)
      << info.err;
  // where they apply they are taken
  for (const std::string& ok :
       {"surface --iso 50 --method mt --mt-split 5 IN " + q(dir / "mt.vtp"),
        "segment threshold --otsu --bins 64 IN " + q(dir / "o.nrrd"),
        "segment simplex --iterations 3 --init sphere:8,8,8,3 --adapt --adapt-rounds 1 IN " +
            q(dir / "a.vtp")}) {
    std::string cmd = ok;
    cmd.replace(cmd.find("IN"), 2, q(in));
    EXPECT_EQ(run_cli(cmd + " --quiet").exit_code, 0) << cmd;
  }
}

TEST(CliExitCodes, OneFileNamedForTwoOutputsIsRefusedBeforeAnyWork) {
  // segment simplex --trace OUT_MESH wrote the mesh, then failed on the trace after the whole
  // deformation, leaving the mesh; the same for a trace named like the mesh's sidecar.
  const auto dir = test::scratch_dir("CliTwoOutputsOneFile");
  const auto in = dir / "box.nrrd";
  write_image(AnyImage(box_image({16, 16, 16}, {4, 4, 4}, {12, 12, 12})), in);
  const auto mesh = dir / "m.vtp";
  for (const std::string& trace :
       {q(mesh), q(dir / "m.vtp.json"), q(dir / "sub" / ".." / "m.vtp")}) {
    fs::create_directories(dir / "sub");
    const auto r = run_cli("segment simplex --quiet --iterations 3 --init sphere:8,8,8,3 " + q(in) +
                           " " + q(mesh) + " --trace " + trace);
    EXPECT_EQ(r.exit_code, 1) << trace << ": " << r.err;
    EXPECT_NE(r.err.find("would be written twice"), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(mesh)) << trace;
  }
  EXPECT_EQ(run_cli("segment simplex --quiet --iterations 3 --init sphere:8,8,8,3 " + q(in) + " " +
                    q(mesh) + " --trace " + q(dir / "trace.json"))
                .exit_code,
            0);
}

TEST(CompareCli, LabelSelectsOneLabelOfTwoLabelImages) {
  // Before, --label was ignored for two label images (every label was reported) and accepted
  // for two meshes. Now it reports that label alone, with the values the full comparison gives
  // it, and is refused where it has no meaning or names a label neither image has.
  const auto dir = test::scratch_dir("CliCompareLabel");
  ImageGeometry g;
  g.size = {12, 12, 12, 1};
  Image<std::uint8_t> a(g, 0), b(g, 0);
  for (std::int64_t z = 2; z < 10; ++z)
    for (std::int64_t y = 2; y < 10; ++y)
      for (std::int64_t x = 2; x < 10; ++x) {
        a(x, y, z) = x < 6 ? 1 : 2;
        b(x, y, z) = x < 7 ? 1 : 2; // label 1 one column wider in b, label 2 one narrower
      }
  const auto pa = dir / "a.nrrd", pb = dir / "b.nrrd";
  write_image(AnyImage(a), pa);
  write_image(AnyImage(b), pb);
  const auto all = parse_json(run_cli("compare --json " + q(pa) + " " + q(pb)));
  ASSERT_EQ(all["labels"].size(), 2u) << all.dump();
  for (int label : {1, 2}) {
    const auto one = parse_json(
        run_cli("compare --json --label " + std::to_string(label) + " " + q(pa) + " " + q(pb)));
    ASSERT_EQ(one["labels"].size(), 1u) << one.dump();
    const auto& full = all["labels"][std::size_t(label - 1)];
    const auto& sel = one["labels"][0];
    EXPECT_EQ(sel["label"], label);
    EXPECT_EQ(sel["voxels_a"], full["voxels_a"]);
    EXPECT_EQ(sel["voxels_b"], full["voxels_b"]);
    EXPECT_DOUBLE_EQ(sel["dice"].get<double>(), full["dice"].get<double>());
    EXPECT_DOUBLE_EQ(sel["hausdorff_mm"].get<double>(), full["hausdorff_mm"].get<double>());
  }
  // label 1: 4 vs 5 columns of 8x8 voxels: Dice = 2*4/(4+5)
  EXPECT_NEAR(all["labels"][0]["dice"].get<double>(), 8.0 / 9.0, 1e-12);
  const auto absent = run_cli("compare --label 7 " + q(pa) + " " + q(pb));
  EXPECT_EQ(absent.exit_code, 1) << absent.err;
  EXPECT_NE(absent.err.find("--label 7"), std::string::npos) << absent.err;
  EXPECT_NE(absent.err.find("a.nrrd"), std::string::npos) << absent.err;
  const auto m = dir / "s.stl";
  write_mesh(make_icosphere(Vec3d(6, 6, 6), 3.0, 2), m);
  const auto meshes = run_cli("compare --label 1 " + q(m) + " " + q(m));
  EXPECT_EQ(meshes.exit_code, 2) << meshes.err; // a usage error
  EXPECT_NE(meshes.err.find("--label"), std::string::npos) << meshes.err;
  const auto ml = run_cli("compare --label 7 " + q(m) + " " + q(pa));
  EXPECT_EQ(ml.exit_code, 1) << ml.err;
  EXPECT_NE(ml.err.find("a.nrrd"), std::string::npos) << ml.err;
  EXPECT_EQ(run_cli("compare --label 2 " + q(m) + " " + q(pa)).exit_code, 0);
  // a mesh without triangles is named (the library can only say "second mesh")
  const auto empty = dir / "empty.ply";
  {
    std::ofstream o(empty);
    o << "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
         "property float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n";
  }
  const auto e = run_cli("compare " + q(m) + " " + q(empty));
  EXPECT_EQ(e.exit_code, 1) << e.err;
  EXPECT_NE(e.err.find("empty.ply' has no triangles"), std::string::npos) << e.err;
}

TEST(CliMeshInput, AssumeRasReadsUndeclaredFilesAsRas) {
  // An OBJ that does not say its coordinate system is LPS by default and RAS with --assume-ras
  // (x and y negated into our LPS); a file that says LPS stays LPS with the flag.
  const auto dir = test::scratch_dir("CliAssumeRas");
  const auto und = dir / "undeclared.obj";
  {
    std::ofstream o(und);
    o << "v 10 20 30\nv 11 20 30\nv 10 21 30\nf 1 2 3\n";
  }
  auto j = parse_json(run_cli("info --json " + q(und)));
  EXPECT_EQ(j["file_coordinate_system"], "LPS");
  EXPECT_EQ(j["bounds"]["min"], nlohmann::json({10.0, 20.0, 30.0}));
  j = parse_json(run_cli("info --json --assume-ras " + q(und)));
  EXPECT_EQ(j["file_coordinate_system"], "RAS");
  EXPECT_EQ(j["file_coordinates_declared"], false);
  EXPECT_EQ(j["bounds"]["min"], nlohmann::json({-11.0, -21.0, 30.0}));
  // convert writes what it read, in LPS: the flip reaches the output
  const auto out = dir / "lps.vtp";
  ASSERT_EQ(run_cli("convert --quiet --assume-ras " + q(und) + " " + q(out)).exit_code, 0);
  const TriMesh m = read_mesh(out);
  ASSERT_EQ(m.vertex_count(), 3u);
  EXPECT_EQ(m.points[0], Vec3d(-10, -20, 30));
  // a declared file is read as it says
  const auto decl = dir / "declared.vtp";
  write_mesh(make_icosphere(Vec3d(5, 6, 7), 2.0, 1), decl);
  const auto a = parse_json(run_cli("info --json " + q(decl)));
  const auto b = parse_json(run_cli("info --json --assume-ras " + q(decl)));
  EXPECT_EQ(b["file_coordinates_declared"], true);
  EXPECT_EQ(a["bounds"], b["bounds"]);
  // the commands that read meshes take the flag
  for (const char* cmd : {"compare", "overlay", "segment simplex"})
    EXPECT_NE(run_cli(std::string(cmd) + " --help").out.find("--assume-ras"), std::string::npos)
        << cmd;
}

TEST(CliConvert, ImageRoundTripWithPixelTypeKeepsObliqueGeometry) {
  const auto dir = test::scratch_dir("CliConvertImage");
  ImageGeometry g;
  g.size = {9, 7, 5, 1};
  g.spacing = {0.7, 1.3, 2.9};
  g.origin = {-12.5, 30.25, 7.0};
  const double c = std::cos(0.4), s = std::sin(0.4);
  g.direction << c, -s, 0, s, c, 0, 0, 0, -1; // oblique and left-handed
  Image<float> img(g);
  for (std::int64_t n = 0; n < img.count(); ++n) img[n] = float(n % 97) - 20.25f;
  const auto in = dir / "in.nii.gz";
  write_image(AnyImage(img), in);
  const auto out = dir / "out.nrrd";
  const auto r = run_cli("convert --json --pixel-type i16 " + q(in) + " " + q(out));
  const auto j = parse_json(r);
  EXPECT_EQ(j["pixel_type"], "i16");
  expect_timing_keys(j);
  const AnyImage back = read_image(out);
  ASSERT_EQ(pixel_type(back), PixelType::i16);
  const auto& b = std::get<Image<std::int16_t>>(back);
  EXPECT_TRUE(b.geometry().same_grid(g, 1e-5));
  for (std::int64_t n = 0; n < img.count(); ++n)
    ASSERT_EQ(b[n], std::int16_t(std::lround(img[n]))) << n;
  // Sidecar with provenance.
  const auto side = nlohmann::json::parse(slurp(fs::path(out.string() + ".json")));
  EXPECT_EQ(side["coordinate_system"], "LPS");
  ASSERT_EQ(side["inputs"].size(), 1u);
  EXPECT_EQ(side["inputs"][0]["sha256"].get<std::string>().size(), 64u);
  EXPECT_NE(side["command_line"].get<std::string>().find("convert"), std::string::npos);
  // And info on the converted file agrees.
  const auto ji = parse_json(run_cli("info --json " + q(out)));
  EXPECT_EQ(ji["pixel_type"], "i16");
  EXPECT_EQ(ji["size"], nlohmann::json({9, 7, 5}));
}

TEST(CliConvert, MeshToRasNegatesXandY) {
  const auto dir = test::scratch_dir("CliConvertMesh");
  const TriMesh m = make_icosphere(Vec3d(10, -20, 30), 5, 2);
  const auto in = dir / "in.vtp";
  write_mesh(m, in);
  const auto out = dir / "out.vtk";
  const auto j = parse_json(run_cli("convert --json --ras " + q(in) + " " + q(out)));
  EXPECT_EQ(j["coordinate_system"], "RAS");
  // Reading the RAS file (declared in its header) gives the LPS points back ...
  const auto back = read_mesh_ex(out);
  ASSERT_EQ(back.mesh.vertex_count(), m.vertex_count());
  for (std::size_t i = 0; i < m.vertex_count(); ++i)
    ASSERT_NEAR((back.mesh.points[i] - m.points[i]).norm(), 0, 1e-5);
  // ... and says that the file is in RAS.
  EXPECT_EQ(back.file_coordinates, CoordinateSystem::RAS);
  const auto side = nlohmann::json::parse(slurp(fs::path(out.string() + ".json")));
  EXPECT_EQ(side["coordinate_system"], "RAS");
  // The file itself holds RAS: in an ASCII .obj, every "v x y z" line is (−x, −y, z) of LPS.
  const auto obj = dir / "out.obj";
  EXPECT_EQ(run_cli("convert --quiet --ras " + q(in) + " " + q(obj)).exit_code, 0);
  std::istringstream text(slurp(obj));
  std::string line;
  std::size_t vi = 0;
  while (std::getline(text, line)) {
    if (line.rfind("v ", 0) != 0) continue;
    std::istringstream ls(line.substr(2));
    double x, y, z;
    ls >> x >> y >> z;
    ASSERT_LT(vi, m.vertex_count());
    EXPECT_NEAR(x, -m.points[vi][0], 1e-4);
    EXPECT_NEAR(y, -m.points[vi][1], 1e-4);
    EXPECT_NEAR(z, m.points[vi][2], 1e-4);
    ++vi;
  }
  EXPECT_EQ(vi, m.vertex_count());
}

TEST(CliConvert, RefusesImageToMeshAndMeshOptionsOnImages) {
  const auto dir = test::scratch_dir("CliConvertRefuse");
  ImageGeometry g;
  g.size = {4, 4, 4, 1};
  const auto in = dir / "in.nrrd";
  write_image(AnyImage(Image<std::uint8_t>(g, 1)), in);
  auto r = run_cli("convert " + q(in) + " " + q(dir / "out.vtp"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err.rfind("anatomesh: error: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find("in.nrrd"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out.vtp"));
  r = run_cli("convert --ras " + q(in) + " " + q(dir / "out.nii"));
  EXPECT_EQ(r.exit_code, 2); // a usage error
  EXPECT_NE(r.err.find("--ras"), std::string::npos) << r.err;
  r = run_cli("convert --pixel-type u7 " + q(in) + " " + q(dir / "out.nii"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--pixel-type"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out.nii"));
}

TEST(CliPhantom, AnalyticVolumeMatchesLabelCount) {
  const auto dir = test::scratch_dir("CliPhantom");
  const auto img = dir / "p.nii.gz", lab = dir / "p_labels.nii.gz";
  const auto r = run_cli("phantom sphere " + q(img) + " --size 40 --spacing 1,1.25,2 --labels " +
                         q(lab) + " --json");
  const auto j = parse_json(r);
  expect_timing_keys(j);
  ASSERT_EQ(j["objects"].size(), 1u);
  const double v = j["objects"][0]["volume_mm3"].get<double>();
  const double a = j["objects"][0]["area_mm2"].get<double>();
  // Analytic sphere: radius from the volume; the area must agree with it.
  const double rad = std::cbrt(v * 3 / (4 * M_PI));
  EXPECT_NEAR(a, 4 * M_PI * rad * rad, 1e-6 * a);
  const AnyImage labels = read_image(lab);
  const auto& g = geometry(labels);
  EXPECT_EQ(g.size[0], 40);
  EXPECT_NEAR(g.spacing[2], 2.0, 1e-9);
  const auto l8 = std::get<Image<std::uint8_t>>(cast_image(labels, PixelType::u8));
  std::int64_t n = 0;
  for (std::int64_t i = 0; i < l8.count(); ++i) n += l8[i] == 1;
  const double h = 0.5 * g.spacing.norm(); // half the voxel diagonal
  EXPECT_NEAR(double(n) * g.voxel_volume(), v, a * h);
  EXPECT_NEAR(double(n) * g.voxel_volume(), v, 0.06 * v);
  EXPECT_TRUE(fs::exists(fs::path(img.string() + ".json")));
  EXPECT_TRUE(fs::exists(fs::path(lab.string() + ".json")));
}

TEST(CliPhantom, BadParametersNameTheParameter) {
  const auto dir = test::scratch_dir("CliPhantomBad");
  auto r = run_cli("phantom sphere " + q(dir / "a.nii") + " --spacing 1,0,1");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--spacing"), std::string::npos) << r.err;
  r = run_cli("phantom sphere " + q(dir / "a.nii") + " --spacing 1,2");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--spacing"), std::string::npos) << r.err;
  r = run_cli("phantom blob " + q(dir / "a.nii"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("blob"), std::string::npos) << r.err;
  r = run_cli("phantom sphere " + q(dir / "a.nii") + " --noise -3");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--noise"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "a.nii"));
}

TEST(CliSlices, RealT1HasTrueAspectAndDeterministicPixels) {
  if (!fs::exists(real_t1())) GTEST_SKIP() << "insighttoolkit5-examples not installed";
  const auto dir = test::scratch_dir("CliSlices");
  const auto a = dir / "a.png", b = dir / "b.png";
  const auto j = parse_json(run_cli("slices --json --threads 0 " + q(real_t1()) + " " + q(a) +
                                    " --labels " + q(real_mask())));
  expect_timing_keys(j);
  ASSERT_EQ(j["panels"].size(), 3u);
  // The T1's grid: 128 × 2 mm along x, 62 × 3 mm along one world axis, 128 × 2 mm along another
  // (its direction matrix permutes axes): each panel's extent in mm is its pair of world extents.
  const auto ref = test::itk_read_geometry(real_t1().string());
  std::array<double, 3> extent{0, 0, 0}; // world x, y, z extents (mm) of the voxel grid
  for (int w = 0; w < 3; ++w)
    for (int a2 = 0; a2 < 3; ++a2)
      extent[std::size_t(w)] += std::abs(ref.direction[std::size_t(w * 3 + a2)]) *
                                double(ref.size[std::size_t(a2)]) * ref.spacing[std::size_t(a2)];
  const std::array<std::array<int, 2>, 3> axes{{{0, 1}, {0, 2}, {1, 2}}}; // axial, coronal, sagittal
  const char* names[] = {"axial", "coronal", "sagittal"};
  for (std::size_t n = 0; n < 3; ++n) {
    const auto& p = j["panels"][n];
    EXPECT_EQ(p["orientation"], names[n]);
    const double px = p["pixel_mm"].get<double>();
    EXPECT_NEAR(p["width"].get<double>() * px, extent[std::size_t(axes[n][0])], px + 1e-6) << n;
    EXPECT_NEAR(p["height"].get<double>() * px, extent[std::size_t(axes[n][1])], px + 1e-6) << n;
  }
  // Same picture with another thread count.
  const auto r2 = run_cli("slices --quiet --threads 2 " + q(real_t1()) + " " + q(b) + " --labels " +
                          q(real_mask()));
  EXPECT_EQ(r2.exit_code, 0) << r2.err;
  EXPECT_EQ(r2.err, "");
  EXPECT_EQ(slurp(a), slurp(b));
  EXPECT_GT(fs::file_size(a), 1000u);
  EXPECT_EQ(slurp(a).substr(1, 3), "PNG");
  // Bad options.
  auto r = run_cli("slices " + q(real_t1()) + " " + q(dir / "c.png") + " --window 5,1");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--window"), std::string::npos) << r.err;
  r = run_cli("slices " + q(real_t1()) + " " + q(dir / "c.png") + " --index 0,0,500");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--index"), std::string::npos) << r.err;
  r = run_cli("slices " + q(real_t1()) + " " + q(dir / "c.png") + " --index 1,1,1 --world 0,0,0");
  EXPECT_EQ(r.exit_code, 2);
  r = run_cli("slices " + q(real_t1()) + " " + q(dir / "c.jpg"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_FALSE(fs::exists(dir / "c.png"));
  EXPECT_FALSE(fs::exists(dir / "c.jpg"));
}

TEST(CliExitCodes, UsageErrorsExitTwo) {
  for (const char* args : {"", "nosuchcommand", "info", "info --bogus x.nii", "info --threads -3 x.nii",
                           "phantom sphere", "convert onlyone.nii"}) {
    const auto r = run_cli(args);
    EXPECT_EQ(r.exit_code, 2) << args << ": " << r.err;
    EXPECT_FALSE(r.err.empty()) << args;
    EXPECT_TRUE(r.out.empty()) << args;
  }
}

TEST(CliExitCodes, MissingFileIsOneLineNamingIt) {
  const auto dir = test::scratch_dir("CliMissing");
  for (const char* cmd : {"info", "convert", "slices"}) {
    std::string args = std::string(cmd) + " " + q(dir / "nothere.nii.gz");
    if (std::string(cmd) == "convert") args += " " + q(dir / "o.nii.gz");
    if (std::string(cmd) == "slices") args += " " + q(dir / "o.png");
    const auto r = run_cli(args);
    EXPECT_EQ(r.exit_code, 1) << cmd;
    EXPECT_EQ(r.err.rfind("anatomesh: error: ", 0), 0u) << r.err;
    EXPECT_EQ(count_lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("nothere.nii.gz"), std::string::npos) << r.err;
  }
}

TEST(CliExitCodes, ExistingOutputWithoutForceIsUntouched) {
  const auto dir = test::scratch_dir("CliForce");
  const auto out = dir / "p.nii.gz";
  {
    std::ofstream f(out);
    f << "keep me";
  }
  auto r = run_cli("phantom sphere " + q(out) + " --size 8");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("p.nii.gz"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--force"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(out), "keep me");
  expect_no_temp_files(dir);
  r = run_cli("phantom sphere " + q(out) + " --size 8 --force --quiet");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(slurp(out), "keep me");
  EXPECT_EQ(geometry(read_image(out)).size[0], 8);
}

TEST(CliExitCodes, ExistingSidecarStopsTheCommandBeforeAnyOutput) {
  // Each output's provenance sidecar <output>.json is written after the output itself: an
  // existing sidecar (without --force) must be refused before anything is written, or the
  // command would fail leaving its output behind.
  const auto dir = test::scratch_dir("CliSidecarFirst");
  const auto img = dir / "p.nii.gz", lab = dir / "p_labels.nii.gz";
  ASSERT_EQ(
      run_cli("phantom sphere " + q(img) + " --size 24 --labels " + q(lab) + " --quiet").exit_code,
      0);
  auto stale = [](const fs::path& p) {
    std::ofstream f(p);
    f << "{}";
  };
  auto expect_refused = [&](const std::string& args, const fs::path& sidecar,
                            const std::vector<fs::path>& never) {
    stale(sidecar);
    const auto r = run_cli(args);
    EXPECT_EQ(r.exit_code, 1) << args << "\n" << r.err;
    EXPECT_EQ(count_lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(sidecar.filename().string()), std::string::npos) << r.err;
    for (const auto& p : never)
      EXPECT_FALSE(fs::exists(p)) << args << ": " << p;
    EXPECT_EQ(slurp(sidecar), "{}");
    expect_no_temp_files(dir);
    fs::remove(sidecar);
  };
  // surface: the mesh's own sidecar, and the sidecar of one per-label file of --split
  const auto mesh = dir / "s.vtp";
  expect_refused("surface " + q(img) + " " + q(mesh) + " --iso 50 --quiet", dir / "s.vtp.json",
                 {mesh});
  fs::create_directories(dir / "split");
  expect_refused("surface " + q(lab) + " " + q(mesh) + " --labels all --split " + q(dir / "split") +
                     " --quiet",
                 dir / "split" / "s_1.vtp.json", {mesh, dir / "split" / "s_1.vtp"});
  // phantom: the label map's sidecar stops the image too
  const auto img2 = dir / "q.nii.gz", lab2 = dir / "q_labels.nii.gz";
  expect_refused("phantom sphere " + q(img2) + " --size 8 --labels " + q(lab2) + " --quiet",
                 dir / "q_labels.nii.gz.json", {img2, lab2});
  // segment em: an existing probability map (no sidecar of its own) stops the gain field, the
  // corrected image, the other maps and the labels
  const auto em = dir / "em.nii.gz", bias = dir / "bias.nii.gz", prob = dir / "prob_";
  const std::string em_args = "segment em " + q(img) + " " + q(em) + " --classes 2 --bias-field " +
                              q(bias) + " --probabilities " + q(prob) + " --quiet";
  expect_refused(em_args, dir / "prob_2.nii.gz", {em, bias, dir / "prob_1.nii.gz"});
  expect_refused(em_args, dir / "em.nii.gz.json",
                 {em, bias, dir / "prob_1.nii.gz", dir / "prob_2.nii.gz"});
  // and with nothing in the way, every output and sidecar is written
  const auto r = run_cli("surface " + q(lab) + " " + q(mesh) + " --labels all --split " +
                         q(dir / "split") + " --quiet");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  for (const auto& p : {mesh, fs::path(mesh.string() + ".json"), dir / "split" / "s_1.vtp",
                        dir / "split" / "s_1.vtp.json"})
    EXPECT_TRUE(fs::exists(p)) << p;
}

TEST(CliExitCodes, LaterOutputWithAnUnknownFormatStopsTheCommandFirst) {
  // A command with several outputs checks every output's format before the work: a second
  // output named with an unknown extension must not fail after the first was written.
  const auto dir = test::scratch_dir("CliLaterFormat");
  const auto img = dir / "p.nii.gz";
  ASSERT_EQ(run_cli("phantom sphere " + q(img) + " --size 24 --noise 8 --quiet").exit_code,
            0); // noise: EM needs more than one value
  auto expect_refused = [&](const std::string& args, const std::string& bad,
                            const std::vector<fs::path>& never) {
    const auto r = run_cli(args);
    EXPECT_EQ(r.exit_code, 1) << args << "\n" << r.err;
    EXPECT_EQ(count_lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(bad), std::string::npos) << r.err;
    for (const auto& p : never)
      EXPECT_FALSE(fs::exists(p)) << args << ": " << p;
    expect_no_temp_files(dir);
  };
  const auto mesh = dir / "m.vtp";
  expect_refused("segment simplex " + q(img) + " " + q(mesh) +
                     " --init sphere:12,12,12,5 --iterations 3 --labels-out " + q(dir / "l.xyz") +
                     " --quiet",
                 "l.xyz", {mesh, fs::path(mesh.string() + ".json")});
  const auto em = dir / "em.nii.gz", bias = dir / "bias.nii.gz";
  expect_refused("segment em " + q(img) + " " + q(em) + " --classes 2 --bias-field " + q(bias) +
                     " --corrected " + q(dir / "c.xyz") + " --quiet",
                 "c.xyz", {em, bias});
  expect_refused("phantom sphere " + q(dir / "q.nii.gz") + " --size 8 --labels " +
                     q(dir / "q.xyz") + " --quiet",
                 "q.xyz", {dir / "q.nii.gz"});
  // a known format that cannot hold the output (PNG is 2D only): found before the first write
  expect_refused("phantom sphere " + q(dir / "q.nii.gz") + " --size 8 --labels " +
                     q(dir / "q.png") + " --quiet",
                 "q.png", {dir / "q.nii.gz", dir / "q.nii.gz.json"});
  expect_refused("segment simplex " + q(img) + " " + q(mesh) +
                     " --init sphere:12,12,12,5 --iterations 3 --labels-out " + q(dir / "l.png") +
                     " --quiet",
                 "l.png", {mesh, fs::path(mesh.string() + ".json")});
  expect_refused("segment em " + q(img) + " " + q(em) + " --classes 2 --bias-field " + q(bias) +
                     " --corrected " + q(dir / "c.png") + " --quiet",
                 "c.png", {em, bias});
  expect_refused("segment em " + q(img) + " " + q(dir / "em.png") + " --classes 2 --bias-field " +
                     q(bias) + " --quiet",
                 "em.png", {dir / "em.png", bias});
}

TEST(CliExitCodes, TruncatedInputLeavesNoPartialOutput) {
  const auto dir = test::scratch_dir("CliTruncated");
  ImageGeometry g;
  g.size = {32, 32, 16, 1};
  Image<std::int16_t> img(g, 5);
  const auto full = dir / "full.nrrd";
  write_image(AnyImage(img), full, {.force = false, .compress = false});
  const std::string bytes = slurp(full);
  const auto cut = dir / "cut.nrrd";
  {
    std::ofstream f(cut, std::ios::binary);
    f << bytes.substr(0, bytes.size() / 2);
  }
  for (const std::string out : {"o.nii.gz", "o.mha"}) {
    const auto r = run_cli("convert " + q(cut) + " " + q(dir / out));
    EXPECT_EQ(r.exit_code, 1) << r.err;
    EXPECT_EQ(r.err.rfind("anatomesh: error: ", 0), 0u) << r.err;
    EXPECT_EQ(count_lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("cut.nrrd"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(dir / out));
  }
  const auto ri = run_cli("info " + q(cut));
  EXPECT_EQ(ri.exit_code, 1);
  expect_no_temp_files(dir);
  // A truncated mesh too.
  const auto mesh = dir / "m.stl";
  write_mesh(make_icosphere(Vec3d::Zero(), 3, 2), mesh);
  const std::string mb = slurp(mesh);
  {
    std::ofstream f(dir / "mcut.stl", std::ios::binary);
    f << mb.substr(0, mb.size() - 100);
  }
  const auto rm = run_cli("convert " + q(dir / "mcut.stl") + " " + q(dir / "m2.vtp"));
  EXPECT_EQ(rm.exit_code, 1) << rm.err;
  EXPECT_FALSE(fs::exists(dir / "m2.vtp"));
  expect_no_temp_files(dir);
}

TEST(CliExitCodes, UnknownExtensionIsRefused) {
  const auto dir = test::scratch_dir("CliUnknownExt");
  const auto in = dir / "data.xyz";
  {
    std::ofstream f(in);
    f << "hello";
  }
  auto r = run_cli("info " + q(in));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err.rfind("anatomesh: error: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find("data.xyz"), std::string::npos) << r.err;
  r = run_cli("phantom sphere " + q(dir / "out.xyz") + " --size 8");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("out.xyz"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out.xyz"));
}

TEST(CliHelp, EveryCommandHasHelpAndVersion) {
  const auto top = run_cli("--help");
  ASSERT_EQ(top.exit_code, 0) << top.err;
  // The subcommand list of the top-level help.
  std::set<std::string> commands;
  std::istringstream in(top.out);
  std::string line;
  bool in_list = false;
  while (std::getline(in, line)) {
    if (line.rfind("Subcommands:", 0) == 0) {
      in_list = true;
      continue;
    }
    std::smatch m;
    if (in_list && std::regex_match(line, m, std::regex(R"(^  ([a-z][a-z0-9-]*)\s.*)")))
      commands.insert(m[1]);
  }
  for (const char* c : {"info", "convert", "phantom", "slices"}) EXPECT_TRUE(commands.count(c)) << c;
  const auto v = run_cli("--version");
  EXPECT_EQ(v.exit_code, 0);
  EXPECT_FALSE(v.out.empty());
  for (const auto& c : commands) {
    const auto h = run_cli(c + " --help");
    EXPECT_EQ(h.exit_code, 0) << c << ": " << h.err;
    EXPECT_NE(h.out.find("--force"), std::string::npos) << c;
    EXPECT_NE(h.out.find("--threads"), std::string::npos) << c;
    EXPECT_NE(h.out.find("--json"), std::string::npos) << c;
    const auto hv = run_cli(c + " --version");
    EXPECT_EQ(hv.exit_code, 0) << c << ": " << hv.err;
    EXPECT_EQ(hv.out, v.out) << c;
  }
}

} // namespace
} // namespace anatomesh
