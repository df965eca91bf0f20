// Marching cubes driver and memory handling: parts per thread welded at their seams, output
// arrays that regrow when the sampled estimate is far off, per-thread work-buffer reuse, the pool
// of merged-away part arrays, and huge-page backed reservations. The references are counts made
// here from the samples (crossed grid edges) and the topology of the result, never an earlier
// output.
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "anatomesh/mesh/measures.hpp"

#include "mesh/detail/marching_common.hpp"

#include <gtest/gtest.h>
#include <sys/mman.h>
#include <sys/resource.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>

namespace anatomesh {
namespace {

ImageGeometry oblique_left(std::int64_t nx, std::int64_t ny, std::int64_t nz) {
  ImageGeometry g;
  g.size = {nx, ny, nz, 1};
  g.spacing = Vec3d(0.8, 1.1, 1.7);
  g.direction = (Eigen::AngleAxisd(0.7, Vec3d::UnitZ()) * Eigen::AngleAxisd(-0.5, Vec3d::UnitY()) *
                 Eigen::AngleAxisd(0.3, Vec3d::UnitX()))
                    .toRotationMatrix();
  g.direction.col(1) *= -1.0; // left-handed
  g.origin = Vec3d(-12.5, 30.0, 7.25);
  return g;
}

/// A smooth field with many surface cells: 150 × 140 × 90 samples (slices of 82 KiB samples, so
/// that the edge caches are mapped blocks, and an output of well over 1 MiB per array).
Image<float> wavy_field() {
  Image<float> img(oblique_left(150, 140, 90));
  for (std::int64_t k = 0; k < 90; ++k)
    for (std::int64_t j = 0; j < 140; ++j)
      for (std::int64_t i = 0; i < 150; ++i)
        img(i, j, k) = static_cast<float>(std::sin(0.21 * double(i)) * std::sin(0.17 * double(j)) *
                                              std::sin(0.23 * double(k) + 0.4) +
                                          0.3 * std::cos(0.05 * double(i + 2 * j - k)));
  return img;
}

/// Grid edges whose end samples lie on different sides of iso (value > iso is inside), with the
/// virtual padding of `cap` (outside the image counts as below iso): one vertex each.
std::int64_t crossed_edges(const Image<float>& img, float iso, bool cap) {
  const auto& s = img.geometry().size;
  const int p = cap ? 1 : 0;
  auto inside = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    if (i < 0 || j < 0 || k < 0 || i >= s[0] || j >= s[1] || k >= s[2]) return false;
    return img(i, j, k) > iso;
  };
  std::int64_t n = 0;
  for (std::int64_t k = -p; k < s[2] + p; ++k)
    for (std::int64_t j = -p; j < s[1] + p; ++j)
      for (std::int64_t i = -p; i < s[0] + p; ++i) {
        const bool a = inside(i, j, k);
        if (i + 1 < s[0] + p && a != inside(i + 1, j, k)) ++n;
        if (j + 1 < s[1] + p && a != inside(i, j + 1, k)) ++n;
        if (k + 1 < s[2] + p && a != inside(i, j, k + 1)) ++n;
      }
  return n;
}

void expect_same(const TriMesh& a, const TriMesh& b, const std::string& what) {
  ASSERT_EQ(a.points.size(), b.points.size()) << what;
  ASSERT_EQ(a.triangles, b.triangles) << what;
  for (std::size_t i = 0; i < a.points.size(); ++i) ASSERT_EQ(a.points[i], b.points[i]) << what;
  if (a.vertex_attributes.has("normals") || b.vertex_attributes.has("normals")) {
    EXPECT_EQ(a.vertex_attributes.get<float>("normals"), b.vertex_attributes.get<float>("normals"))
        << what;
  }
}

long minor_faults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

TEST(MarchingCubesDriver, PartsWeldAtSeamsForAnyThreadCountAndRepeatedCalls) {
  // one part per thread (two threads: slabs taken from both ends; more: runs of whole slabs of
  // equal estimated cost), the first straight into the mesh's arrays and the others copied
  // behind it; the same mesh for 1–4 threads and for a second call (which reuses this thread's
  // cached work buffers), every crossed edge one vertex (a seam welded twice or not at all
  // would change the count or open the surface)
  const Image<float> img = wavy_field();
  for (bool cap : {false, true}) {
    const std::int64_t crossings = crossed_edges(img, 0.1f, cap);
    set_threads(1);
    const TriMesh one = marching_cubes(img.cview(), 0.1f, {.cap = cap, .slab_layers = 5});
    const TriMesh again = marching_cubes(img.cview(), 0.1f, {.cap = cap, .slab_layers = 5});
    set_threads(2);
    const TriMesh two = marching_cubes(img.cview(), 0.1f, {.cap = cap, .slab_layers = 5});
    // the second part now writes into the arrays that the first call's merge pooled
    const TriMesh two_again = marching_cubes(img.cview(), 0.1f, {.cap = cap, .slab_layers = 5});
    set_threads(3);
    const TriMesh three = marching_cubes(img.cview(), 0.1f, {.cap = cap, .slab_layers = 5});
    set_threads(4);
    const TriMesh four = marching_cubes(img.cview(), 0.1f, {.cap = cap, .slab_layers = 5});
    set_threads(0);
    const std::string what = cap ? "cap" : "no cap";
    expect_same(one, again, what + ", repeated call");
    expect_same(one, two, what + ", 2 threads");
    expect_same(one, two_again, what + ", 2 threads, repeated call");
    expect_same(one, three, what + ", 3 threads");
    expect_same(one, four, what + ", 4 threads");
    ASSERT_GT(crossings, 200000) << "the field must give a large output";
    // MC33 adds a few cell-interior vertices beyond the crossed edges
    EXPECT_GE(static_cast<std::int64_t>(one.points.size()), crossings) << what;
    EXPECT_LT(static_cast<std::int64_t>(one.points.size()), crossings + crossings / 100) << what;
    const MeshTopology t = mesh_topology(one);
    EXPECT_EQ(t.unreferenced_vertices, 0) << what;
    EXPECT_EQ(t.nonmanifold_edges, 0) << what;
    EXPECT_TRUE(t.oriented) << what;
    if (cap) {
      EXPECT_TRUE(t.closed) << what;
    }
  }
}

TEST(MarchingCubesDriver, TwoPartsMeetingAtAnySlabGiveTheSameMesh) {
  // two parts take the slabs from both ends until they meet: part 1 makes its slabs top down
  // into one output (each slab's top refers to the slab above, made just before) and the merge
  // puts them back in order behind part 0. Every meeting point, even none for one of the parts,
  // gives the one-part mesh.
  const Image<float> img = wavy_field();
  for (bool cap : {false, true}) {
    const MarchingCubesOptions opt{.cap = cap, .slab_layers = 7};
    const std::int64_t slabs = (img.geometry().size[2] + (cap ? 2 : 0) - 1 + 6) / 7;
    set_threads(1);
    const TriMesh one = detail::marching_cubes_parts(img.cview(), 0.1f, opt, 1, -1);
    for (std::int64_t bottom :
         {std::int64_t{0}, std::int64_t{1}, std::int64_t{2}, slabs / 2, slabs - 1, slabs}) {
      const TriMesh two = detail::marching_cubes_parts(img.cview(), 0.1f, opt, 2, bottom);
      expect_same(one, two,
                  (cap ? "cap, " : "no cap, ") + std::to_string(bottom) + " slabs from below");
    }
    set_threads(0);
  }
}

TEST(MarchingCubesDriver, OutputRegrowsWhenTheSampledEstimateIsFarOff) {
  // plates of inside samples on the slices k ≡ 2 (mod 4) only: the estimate (made for two or
  // more parts) samples every 4th slice from k = 0 and sees no crossing, so the arrays start at
  // their minimum and must regrow (through huge-page reservations) many times; still every
  // crossed edge one vertex, closed
  const std::int64_t nx = 130, ny = 120, nz = 64;
  Image<float> img(oblique_left(nx, ny, nz), -1.0f);
  for (std::int64_t k = 2; k < nz; k += 4)
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i)
        if ((i / 3 + j / 5 + k) % 2 == 0) img(i, j, k) = 1.0f;
  const std::int64_t crossings = crossed_edges(img, 0.0f, true);
  ASSERT_GT(crossings, 100000);
  set_threads(1);
  const TriMesh one = marching_cubes(img.cview(), 0.0f, {.cap = true});
  set_threads(2);
  const TriMesh two = marching_cubes(img.cview(), 0.0f, {.cap = true});
  set_threads(0);
  expect_same(one, two, "plates");
  EXPECT_GE(static_cast<std::int64_t>(one.points.size()), crossings);
  EXPECT_LT(static_cast<std::int64_t>(one.points.size()), crossings + crossings / 100);
  const MeshTopology t = mesh_topology(one);
  EXPECT_TRUE(t.closed);
  EXPECT_TRUE(t.oriented);
  EXPECT_EQ(t.nonmanifold_vertices, 0);
}

TEST(MarchingCubesDriver, WorkBuffersAreAlignedAndReusedPerThread) {
  const std::size_t big = std::size_t{3} << 20;
  detail::WorkBuffer a = detail::WorkBuffer::take(big);
  ASSERT_NE(a.data(), nullptr);
  EXPECT_GE(a.size(), big);
#if defined(__linux__)
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(a.data()) % (std::uintptr_t{2} << 20), 0u);
#endif
  for (std::size_t i = 0; i < big; i += 4096) a.data()[i] = std::byte{1};
  const std::byte* const where = a.data();
  detail::WorkBuffer::give_back(std::move(a));
  detail::WorkBuffer b = detail::WorkBuffer::take(big - 1000); // fits: the same block again
  EXPECT_EQ(b.data(), where);
  detail::WorkBuffer c = detail::WorkBuffer::take(big); // the cached one is in use: a new block
  EXPECT_NE(c.data(), where);
  detail::WorkBuffer small(1000); // small blocks come from the heap
  ASSERT_NE(small.data(), nullptr);
  small.data()[999] = std::byte{7};
  detail::WorkBuffer moved = std::move(small);
  EXPECT_EQ(small.data(), nullptr);
  EXPECT_EQ(moved.data()[999], std::byte{7});
  detail::WorkBuffer::give_back(std::move(b));
  detail::WorkBuffer::give_back(std::move(c));
}

TEST(MarchingCubesDriver, MergedAwayArraysArePooledAndHandedOutEmpty) {
  // larger than any array the other tests pool (reserve_huge rounds those up to 34 MiB)
  constexpr std::size_t n = std::size_t{3} << 20;
  std::vector<Vec3d> a;
  detail::reserve_pooled(a, n);
  ASSERT_GE(a.capacity(), n);
  a.assign(1000, Vec3d(1, 2, 3));
  const Vec3d* const where = a.data();
  detail::return_to_pool(a);
  EXPECT_TRUE(a.empty());
  EXPECT_EQ(a.capacity(), 0u);
  std::vector<Vec3d> b; // fits: the same array, emptied
  detail::reserve_pooled(b, n - 10);
  EXPECT_EQ(b.data(), where);
  EXPECT_TRUE(b.empty());
  std::vector<Vec3d> c; // the pooled one is in use: a new array
  detail::reserve_pooled(c, n);
  EXPECT_NE(c.data(), where);
  EXPECT_GE(c.capacity(), n);
  detail::return_to_pool(b);
  std::vector<Vec3d> d; // larger than any pooled array: a new one
  detail::reserve_pooled(d, 2 * b.capacity() + 2 * n);
  EXPECT_NE(d.data(), where);
  EXPECT_GE(d.capacity(), 2 * n);
  detail::return_to_pool(c);
  detail::return_to_pool(d);
}

TEST(MarchingCubesDriver, ReservedOutputIsFaultedInHugePages) {
  // a reservation of 40 MiB written element by element: with transparent huge pages on request
  // (Linux "madvise" or "always" mode) about 20 faults instead of 10 240 (the first 2 MiB block
  // included, where malloc's header sits)
  std::ifstream mode_file("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string mode;
  std::getline(mode_file, mode);
  if (mode.find("[madvise]") == std::string::npos && mode.find("[always]") == std::string::npos)
    GTEST_SKIP() << "transparent huge pages are not available on request here (" << mode << ")";
#if defined(__SANITIZE_ADDRESS__)
  // the shadow of 40 MiB (5 MiB, on 4 KiB pages) is faulted in too: 1,280 faults of its own
  GTEST_SKIP() << "AddressSanitizer faults its shadow memory in page by page";
#endif
  constexpr std::size_t n = (std::size_t{40} << 20) / sizeof(Tri);
  std::vector<Tri> v;
  detail::reserve_huge(v, n);
  ASSERT_GE(v.capacity(), n);
  const long before = minor_faults();
  for (std::size_t i = 0; i < n; ++i)
    v.push_back({std::int32_t(i), std::int32_t(i + 1), std::int32_t(i + 2)});
  const long faults = minor_faults() - before;
  EXPECT_LT(faults, 10240 / 8) << "first touch of 40 MiB took " << faults << " page faults";
  EXPECT_EQ(v[n - 1][2], std::int32_t(n + 1));
  EXPECT_EQ(v[0][0], 0);
}

/// Resident 4 KiB pages of [p, p + bytes) (mincore), p page-aligned.
std::size_t resident_pages(const void* p, std::size_t bytes) {
  std::vector<unsigned char> in((bytes + 4095) / 4096);
  if (mincore(const_cast<void*>(p), bytes, in.data()) != 0) return 0;
  std::size_t n = 0;
  for (unsigned char c : in)
    n += c & 1;
  return n;
}

TEST(MarchingCubesDriver, UnusedTailIsReleasedButNoUsedHugePageIsSplit) {
  // 8 MiB written, then "used" set to 100 KiB (small: its partly used page is given back page by
  // page) or to 3 MiB (the huge page holding 2–4 MiB stays whole, the rest goes back).
  constexpr std::size_t kBytes = std::size_t{8} << 20;
  for (const std::size_t used : {std::size_t{100} << 10, std::size_t{3} << 20}) {
    void* p = mmap(nullptr, kBytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    ASSERT_NE(p, MAP_FAILED);
    std::memset(p, 1, kBytes);
    ASSERT_EQ(resident_pages(p, kBytes), kBytes / 4096);
    detail::release_unused_pages(p, used, kBytes);
    const auto* c = static_cast<const unsigned char*>(p);
    // pages from p up to the used end, rounded up to the page size that is kept whole
    const auto at = reinterpret_cast<std::uintptr_t>(p);
    const std::uintptr_t page = used < detail::kHugePage ? 4096 : detail::kHugePage;
    const std::size_t kept = ((at + used + page - 1) & ~(page - 1)) - at;
    ASSERT_LT(kept, kBytes);
    EXPECT_EQ(resident_pages(p, kBytes), kept / 4096) << "used " << used;
    EXPECT_EQ(c[used - 1], 1);   // the used part keeps its contents
    EXPECT_EQ(c[kBytes - 1], 0); // a released page reads as zeros
    munmap(p, kBytes);
  }
}

TEST(MarchingCubesDriver, ReserveHugeKeepsSmallReservationsOnTheHeap) {
  std::vector<Vec3d> v;
  detail::reserve_huge(v, 100);
  EXPECT_GE(v.capacity(), 100u);
  EXPECT_LT(v.capacity(), 1000u); // not rounded up to huge blocks
  v.push_back(Vec3d(1, 2, 3));
  EXPECT_EQ(v[0], Vec3d(1, 2, 3));
}

} // namespace
} // namespace anatomesh
