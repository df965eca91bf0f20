// Real data: simplex-mesh brain extraction on the ITK examples' T1 (Debian insighttoolkit5-examples)
// against the shipped skull-strip mask.
#include "anatomesh/deform/simplex_deformer.hpp"
#include "anatomesh/deform/simplex_segment.hpp"
#include "anatomesh/deform/simplex_topology.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "anatomesh/mesh/voxelize.hpp"
#include "deform_fixtures.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

using namespace anatomesh;

namespace {

/// World centre (mm) of the voxels of `img` where `in(value)`: where a user would click inside
/// the object.
template <class In> Vec3d centre_of(const Image<float>& img, In in) {
  Vec3d c = Vec3d::Zero();
  std::int64_t n = 0;
  const auto& g = img.geometry();
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        if (in(img(i, j, k))) {
          c += g.index_to_world(Vec3d(double(i), double(j), double(k)));
          ++n;
        }
  return n > 0 ? Vec3d(c / double(n)) : Vec3d::Constant(std::nan(""));
}

/// Voxel counts and Dice of our labels (nonzero) against the reference voxels where `in(value)`.
struct Overlap {
  std::int64_t ours = 0, reference = 0;
  double dice = 0;
};
template <class In> Overlap overlap(const Image<std::uint8_t>& labels, const Image<float>& ref, In in) {
  Overlap o;
  std::int64_t both = 0;
  for (std::int64_t i = 0; i < labels.count(); ++i) {
    o.ours += labels[i] != 0;
    o.reference += in(ref[i]);
    both += labels[i] != 0 && in(ref[i]);
  }
  o.dice = 2.0 * double(both) / double(o.ours + o.reference);
  return o;
}

const auto nonzero = [](float v) { return v != 0; };

} // namespace

TEST(SimplexReal, BrainExtractionOnT1) {
  const auto dir = test::itk_examples_dir();
  const auto t1_path = dir / "KmeansTest_T1UCharRaw.nii.gz";
  const auto mask_path = dir / "KmeansTest_T1RawSkullStrip.nii.gz";
  if (!std::filesystem::exists(t1_path)) GTEST_SKIP() << "insighttoolkit5-examples not installed";
  const Image<float> t1 = to_float(read_image(t1_path));
  const Image<float> ref = to_float(read_image(mask_path));
  // Initial sphere: 60 mm around the centre of the brain mask (a user clicks inside the head).
  const auto& g = ref.geometry();
  const SimplexMesh m = deform_test::sphere_mesh(centre_of(ref, nonzero), 60.0, 4);
  const double sigma = 1.5;
  const VectorImage grad = gradient(t1.cview(), {.sigma_mm = sigma});
  GradientSearch search(grad.c[0], grad.c[1], grad.c[2],
                        {.range_mm = 10.0,
                         .threshold = 0.0,
                         .polarity = Polarity::bright,
                         .balloon_mm = 0.5});
  SimplexDeformOptions opt;
  opt.internal.regularity = Regularity::c2;
  opt.rigidity = 4;
  opt.alpha = 0.6;
  opt.beta = 0.2;
  opt.iterations = 200;
  SimplexDeformer d(m, &search, opt);
  d.run();
  const auto labels = voxelize(d.mesh().to_triangles(), g);
  if (const char* dump = std::getenv("ANATOMESH_DUMP")) write_image(AnyImage(labels), dump, {.force = true});
  const Overlap ov = overlap(labels, ref, nonzero);
  const double dsc = ov.dice;
  std::printf("brain extraction Dice %.4f (%d iterations, ours %lld voxels, mask %lld)\n", dsc,
              d.iterations_done(), static_cast<long long>(ov.ours), static_cast<long long>(ov.reference));
  // Issue 5 asks for 0.90. With σ = 3 mm and a range of 8 mm the model stopped ~4 mm inside the
  // mask (Dice 0.8875): the mask reaches the inner skull through the CSF, and a wide Gaussian
  // moves the brain/CSF edge inwards. σ = 1.5 mm with a 10 mm range reaches 0.925 (the same at
  // 200 and 400 iterations; 0.91-0.92 for σ 1.5-2, range 8-12). What is left is the brainstem
  // (the mask cuts it at a plane, the mesh follows it down) and sulcal CSF.
  EXPECT_GE(dsc, 0.90);
}

TEST(SimplexReal, BrainExtractionOnT1WithAdaptation) {
  // The same brain extraction through simplex_segment with adaptive refinement / decimation to
  // a 3 mm edge every 40 iterations, 4 rounds (the initial 5120-vertex sphere has 2.6 mm edges;
  // the brain's surface is larger than the sphere's): χ and validate() after every change, the
  // edges of the result around the target, and still Dice ≥ 0.90 against the skull-strip mask.
  // Measured: Dice 0.910 (without adaptation 0.920), 5120 -> 6440 vertices, edges p05 2.37,
  // median 3.08, p95 4.07 mm. Targets 2.5 / 3.5 mm give 0.900-0.902 / 0.914: the finer mesh
  // follows the brainstem and sulcal CSF further (rigidity counts vertex rings, so a finer mesh
  // is less stiff in mm), and the mesh keeps growing slowly after its last adaptation.
  const auto dir = test::itk_examples_dir();
  const auto t1_path = dir / "KmeansTest_T1UCharRaw.nii.gz";
  const auto mask_path = dir / "KmeansTest_T1RawSkullStrip.nii.gz";
  if (!std::filesystem::exists(t1_path)) GTEST_SKIP() << "insighttoolkit5-examples not installed";
  const Image<float> t1 = to_float(read_image(t1_path));
  const Image<float> ref = to_float(read_image(mask_path));
  const auto& g = ref.geometry();
  const SimplexMesh m = deform_test::sphere_mesh(centre_of(ref, nonzero), 60.0, 4);
  SimplexSegmentOptions so;
  so.sigma_mm = 1.5;
  so.search = {.range_mm = 10.0, .threshold = 0.0, .polarity = Polarity::bright, .balloon_mm = 0.5};
  so.deform.internal.regularity = Regularity::c2;
  so.deform.rigidity = 4;
  so.deform.alpha = 0.6;
  so.deform.beta = 0.2;
  so.deform.iterations = 200;
  const double target = 3.0;
  so.adapt = {.target_edge_mm = target, .every = 40, .rounds = 4};
  int changes = 0;
  so.on_topology = [&](const SimplexMesh& mesh, const SimplexTopologyEvent&) {
    ++changes;
    EXPECT_NO_THROW(mesh.validate());
    EXPECT_EQ(mesh.euler(), 2);
  };
  const auto res = simplex_segment(t1, m, so);
  const auto labels = voxelize(res.mesh.to_triangles(), g);
  const double dsc = overlap(labels, ref, nonzero).dice;
  const auto e = edge_length_stats(res.mesh);
  std::printf("brain extraction with adaptation: Dice %.4f (%d iterations, %zu -> %zu vertices, "
              "%d changes, edges p05 %.2f median %.2f p95 %.2f max %.2f mm)\n",
              dsc, res.iterations, m.vertex_count(), res.mesh.vertex_count(), changes, e.p05,
              e.median, e.p95, e.max);
  EXPECT_GT(changes, 0);
  EXPECT_GE(e.p05, 0.5 * target);
  EXPECT_LE(e.p95, 1.7 * target);
  EXPECT_GE(dsc, 0.90);
}

TEST(SimplexReal, LiverOnTotalSegmentatorCt) {
  // ../shared/data/totalseg-ct-abdomen: example_ct_sm (122×101×30, 3 mm, HU) with the liver label
  // 5 of example_seg (TotalSegmentator's output: a peer, not manual truth) as the reference.
  const auto dir = test::shared_data_dir() / "totalseg-ct-abdomen";
  const auto ct_path = dir / "example_ct_sm.nii.gz";
  const auto seg_path = dir / "example_seg.nii.gz";
  if (!std::filesystem::exists(ct_path) || !std::filesystem::exists(seg_path))
    GTEST_SKIP() << "../shared/data/totalseg-ct-abdomen is not present";
  const Image<float> ct = to_float(read_image(ct_path));
  const Image<float> seg = to_float(read_image(seg_path));
  const auto liver = [](float v) { return v == 5; };
  const Vec3d c = centre_of(seg, liver);
  ASSERT_TRUE(c.allFinite()) << "no liver voxels in " << seg_path;
  // A 25 mm sphere at the liver's centroid (a user's click), region force with inside/outside
  // models estimated from the mesh's bands, stiff model (rigidity 5), 1280 vertices (5120 give
  // 0.55: the finer mesh follows the leaks further).
  const SimplexMesh m = deform_test::sphere_mesh(c, 25.0, 3); // 1280 vertices
  SimplexSegmentOptions so;
  so.sigma_mm = 3.0;
  so.force = ExternalForceKind::region;
  so.search = {.range_mm = 9.0, .polarity = Polarity::bright, .balloon_mm = 0.5};
  so.deform.internal.regularity = Regularity::c2;
  so.deform.alpha = 0.6;
  so.deform.beta = 0.3;
  so.deform.rigidity = 5;
  so.deform.iterations = 200;
  const auto res = simplex_segment(ct, m, so);
  const auto labels = voxelize(res.mesh.to_triangles(), ct.geometry());
  const Overlap ov = overlap(labels, seg, liver);
  const double dsc = ov.dice;
  std::printf("liver Dice %.4f (%d iterations, ours %lld voxels, reference %lld)\n", dsc,
              res.iterations, static_cast<long long>(ov.ours), static_cast<long long>(ov.reference));
  // Measured 0.844 (the CLI with the same options: 0.825). What limits it: the liver fills the
  // 30-slice field of view from top to bottom (the closed mesh presses against both ends and
  // folds there: no self-collision handling), and it touches stomach, kidney and muscle of
  // similar HU, so the region models overlap; the result is sensitive to the iteration count
  // (the model leaks slowly).
  EXPECT_GE(dsc, 0.80);
}
