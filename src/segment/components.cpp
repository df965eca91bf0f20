// Connected components by run-length union-find over x-runs, in parallel slabs of rows merged
// across slab boundaries; deterministic relabelling by size (see components.hpp).
#include "anatomesh/segment/components.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/segment/connectivity.hpp"
#include "segment/detail/alloc.hpp"

#include <algorithm>
#include <array>
#include <limits>
#include <numeric>
#include <string>

namespace anatomesh {

namespace {

/// A maximal run [x0, x1) of foreground voxels on one image row.
struct Run {
  std::int32_t x0, x1;
};

/// Rows per parallel chunk when scanning and writing (fixed, independent of the thread count).
constexpr std::int64_t kRowGrain = 256;

/// One neighbouring earlier row of row (j, k): offsets (dj, dk) and whether x-runs connect
/// through a diagonal (the run is widened by one voxel on each side) or only by overlap.
struct RowLink {
  int dj, dk;
  bool diagonal;
};

/// The earlier rows that can touch a run of row (j, k) for connectivity c (6/18/26).
std::vector<RowLink> row_links(int c, bool planar) {
  std::vector<RowLink> links;
  // Same slice, previous row: faces (overlap) for 6; edges (diagonal) for 18 and 26.
  links.push_back({-1, 0, c != 6});
  if (planar) return links;
  // Previous slice: the row below in z (overlap for 6; diagonal for 18/26), and for 18/26 the
  // rows j ± 1 of the previous slice (edges in 18: overlap only; corners in 26: diagonal).
  links.push_back({0, -1, c != 6});
  if (c != 6) {
    links.push_back({-1, -1, c == 26});
    links.push_back({1, -1, c == 26});
  }
  return links;
}

/// Union–find over run indices with links from the larger to the smaller root, so that a
/// component's root is its first run in raster order whatever the order of the unions.
struct Forest {
  std::vector<std::int32_t> parent;
  std::int32_t find(std::int32_t x) {
    while (parent[static_cast<std::size_t>(x)] != x) {
      std::int32_t& p = parent[static_cast<std::size_t>(x)];
      p = parent[static_cast<std::size_t>(p)]; // path halving
      x = p;
    }
    return x;
  }
  void unite(std::int32_t a, std::int32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    parent[static_cast<std::size_t>(a)] = b; // the larger root below the smaller
  }
};

/// Runs of every row of a 3D grid (rows r = j + ny·k), in CSR form: the runs of row r are
/// runs[row_start[r] .. row_start[r+1]).
struct RunTable {
  std::int64_t nx = 0, ny = 0, nz = 0;
  std::vector<std::int64_t> row_start;
  std::vector<Run> runs;
  std::int64_t rows() const { return ny * nz; }
};

/// Extracts the runs of {fg(value)} in two parallel passes (count, then fill).
template <class Fg>
RunTable extract_runs(const std::uint8_t* data, const ImageGeometry& g, Fg fg) {
  RunTable t;
  t.nx = g.size[0];
  t.ny = g.size[1];
  t.nz = g.size[2];
  const std::int64_t rows = t.rows(), nx = t.nx;
  t.row_start.assign(static_cast<std::size_t>(rows) + 1, 0);
  parallel_for(0, rows, kRowGrain, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      const std::uint8_t* row = data + r * nx;
      std::int64_t n = 0;
      bool prev = false;
      for (std::int64_t i = 0; i < nx; ++i) {
        const bool cur = fg(row[i]);
        n += cur && !prev;
        prev = cur;
      }
      t.row_start[static_cast<std::size_t>(r) + 1] = n;
    }
  });
  for (std::int64_t r = 0; r < rows; ++r)
    t.row_start[static_cast<std::size_t>(r) + 1] += t.row_start[static_cast<std::size_t>(r)];
  const std::int64_t total = t.row_start.back();
  if (total > std::numeric_limits<std::int32_t>::max() - 1)
    throw InputError("connected components: the mask has too many runs (" +
                     std::to_string(total) + ") for 32-bit labels");
  t.runs.resize(static_cast<std::size_t>(total));
  parallel_for(0, rows, kRowGrain, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      const std::uint8_t* row = data + r * nx;
      Run* out = t.runs.data() + t.row_start[static_cast<std::size_t>(r)];
      std::int64_t i = 0;
      while (i < nx) {
        while (i < nx && !fg(row[i])) ++i;
        if (i == nx) break;
        const std::int64_t s = i;
        while (i < nx && fg(row[i])) ++i;
        *out++ = {static_cast<std::int32_t>(s), static_cast<std::int32_t>(i)};
      }
    }
  });
  return t;
}

/// Unites the overlapping runs of row `r` and an earlier row `q` (two-pointer sweep).
void link_rows(const RunTable& t, Forest& f, std::int64_t r, std::int64_t q, bool diagonal) {
  const std::int32_t e = diagonal ? 1 : 0;
  std::int64_t a = t.row_start[static_cast<std::size_t>(r)];
  const std::int64_t ae = t.row_start[static_cast<std::size_t>(r) + 1];
  std::int64_t b = t.row_start[static_cast<std::size_t>(q)];
  const std::int64_t be = t.row_start[static_cast<std::size_t>(q) + 1];
  while (a < ae && b < be) {
    const Run& ra = t.runs[static_cast<std::size_t>(a)];
    const Run& rb = t.runs[static_cast<std::size_t>(b)];
    // Touching when rb.x0 < ra.x1 + e and ra.x0 < rb.x1 + e.
    if (rb.x0 < ra.x1 + e && ra.x0 < rb.x1 + e)
      f.unite(static_cast<std::int32_t>(a), static_cast<std::int32_t>(b));
    // Advance the run that ends first (the other may still touch the next one).
    if (ra.x1 < rb.x1) ++a;
    else ++b;
  }
}

/// The earlier row of r = j + ny·k at link l, or −1 when outside the grid.
std::int64_t linked_row(const RunTable& t, std::int64_t r, const RowLink& l) {
  const std::int64_t j = r % t.ny + l.dj, k = r / t.ny + l.dk;
  if (j < 0 || j >= t.ny || k < 0) return -1;
  return j + t.ny * k;
}

/// Labels the runs: returns, per run, its component in order of first appearance (0-based),
/// and the component count. Slabs of rows are united in parallel, then joined at their seams.
std::vector<std::int32_t> label_runs(const RunTable& t, int connectivity, std::int32_t& count) {
  const std::vector<RowLink> links = row_links(connectivity, t.nz == 1);
  Forest f;
  f.parent.resize(t.runs.size());
  std::iota(f.parent.begin(), f.parent.end(), 0);
  const std::int64_t rows = t.rows();
  // Fixed slabs (independent of the thread count): 8 whole z-slices in 3D, 64 rows in 2D.
  const std::int64_t slab = t.nz > 1 ? 8 * t.ny : 64;
  parallel_for(0, (rows + slab - 1) / slab, 1, [&](std::int64_t s0, std::int64_t s1) {
    for (std::int64_t s = s0; s < s1; ++s) {
      const std::int64_t r0 = s * slab, r1 = std::min(rows, r0 + slab);
      for (std::int64_t r = r0; r < r1; ++r)
        for (const RowLink& l : links) {
          const std::int64_t q = linked_row(t, r, l);
          if (q >= r0) link_rows(t, f, r, q, l.diagonal);
        }
    }
  });
  // Seams: the links of each slab's first rows that reach into the previous slab.
  const std::int64_t reach = t.nz > 1 ? t.ny + 1 : 1;
  for (std::int64_t r0 = slab; r0 < rows; r0 += slab)
    for (std::int64_t r = r0; r < std::min(rows, r0 + reach); ++r)
      for (const RowLink& l : links) {
        const std::int64_t q = linked_row(t, r, l);
        if (q >= 0 && q < r0) link_rows(t, f, r, q, l.diagonal);
      }
  // Roots are the smallest run of their component, so one ascending pass resolves everything.
  std::vector<std::int32_t> comp(t.runs.size());
  count = 0;
  for (std::size_t i = 0; i < t.runs.size(); ++i) {
    const auto p = static_cast<std::size_t>(f.parent[i]);
    if (p == i) {
      comp[i] = count++;
    } else {
      f.parent[i] = f.parent[p]; // already a root
      comp[i] = comp[static_cast<std::size_t>(f.parent[i])];
    }
  }
  return comp;
}

int complementary(int c) { return c == 6 ? 26 : 6; }

void check_3d(const ImageGeometry& g, const char* who) {
  if (g.size[3] > 1)
    throw InputError(std::string(who) + ": a 2D or 3D mask is needed, got " +
                     std::to_string(g.size[3]) + " frames (label one frame at a time)");
}

/// Writes `value_of(component)` on every run of `out` (already zero elsewhere).
template <class T, class ValueOf>
void paint_runs(const RunTable& t, const std::vector<std::int32_t>& comp, T* out, ValueOf value_of) {
  parallel_for(0, t.rows(), kRowGrain, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      T* row = out + r * t.nx;
      for (std::int64_t n = t.row_start[static_cast<std::size_t>(r)];
           n < t.row_start[static_cast<std::size_t>(r) + 1]; ++n) {
        const Run& run = t.runs[static_cast<std::size_t>(n)];
        const T v = value_of(comp[static_cast<std::size_t>(n)]);
        std::fill(row + run.x0, row + run.x1, v);
      }
    }
  });
}

} // namespace

Components connected_components(ImageView<const std::uint8_t> mask, int connectivity) {
  connectivity = check_connectivity(connectivity);
  const ImageGeometry& g = mask.geometry;
  check_3d(g, "connected components");
  const RunTable t = extract_runs(mask.data, g, [](std::uint8_t v) { return v != 0; });
  std::int32_t n = 0;
  const std::vector<std::int32_t> comp = label_runs(t, connectivity, n);
  // Per-component statistics from the runs (exact integer sums of voxel indices).
  struct Acc {
    std::int64_t voxels = 0, si = 0, sj = 0, sk = 0;
    Index3 lo{0, 0, 0}, hi{0, 0, 0};
  };
  std::vector<Acc> acc(static_cast<std::size_t>(n));
  for (std::int64_t r = 0; r < t.rows(); ++r) {
    const std::int64_t j = r % t.ny, k = r / t.ny;
    for (std::int64_t m = t.row_start[static_cast<std::size_t>(r)];
         m < t.row_start[static_cast<std::size_t>(r) + 1]; ++m) {
      const Run& run = t.runs[static_cast<std::size_t>(m)];
      Acc& a = acc[static_cast<std::size_t>(comp[static_cast<std::size_t>(m)])];
      const std::int64_t len = run.x1 - run.x0;
      if (a.voxels == 0) {
        a.lo = {run.x0, j, k};
        a.hi = {run.x1 - 1, j, k};
      }
      a.voxels += len;
      a.si += (std::int64_t{run.x0} + run.x1 - 1) * len / 2;
      a.sj += j * len;
      a.sk += k * len;
      a.lo = {std::min<std::int64_t>(a.lo[0], run.x0), std::min(a.lo[1], j), a.lo[2]};
      a.hi = {std::max<std::int64_t>(a.hi[0], run.x1 - 1), std::max(a.hi[1], j), k};
    }
  }
  // Order by size, descending; ties by first appearance in raster order (stable sort).
  std::vector<std::int32_t> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::int32_t a, std::int32_t b) {
    return acc[static_cast<std::size_t>(a)].voxels > acc[static_cast<std::size_t>(b)].voxels;
  });
  std::vector<std::int32_t> relabel(static_cast<std::size_t>(n), 0);
  Components res;
  res.table.reserve(static_cast<std::size_t>(n));
  const double vv = g.voxel_volume();
  for (std::int32_t rank = 0; rank < n; ++rank) {
    const auto old = static_cast<std::size_t>(order[static_cast<std::size_t>(rank)]);
    relabel[old] = rank + 1;
    const Acc& a = acc[old];
    ComponentInfo c;
    c.label = rank + 1;
    c.voxels = a.voxels;
    c.volume_mm3 = double(a.voxels) * vv;
    const double inv = 1.0 / double(a.voxels);
    c.centroid_mm = g.index_to_world(Vec3d(double(a.si) * inv, double(a.sj) * inv, double(a.sk) * inv));
    c.bbox_min = a.lo;
    c.bbox_max = a.hi;
    res.table.push_back(c);
  }
  res.labels = detail::zero_image<std::int32_t>(g);
  paint_runs(t, comp, res.labels.data(),
             [&](std::int32_t c) { return relabel[static_cast<std::size_t>(c)]; });
  return res;
}

Image<std::uint8_t> largest_component(ImageView<const std::uint8_t> mask, int connectivity) {
  connectivity = check_connectivity(connectivity);
  const ImageGeometry& g = mask.geometry;
  check_3d(g, "largest component");
  const RunTable t = extract_runs(mask.data, g, [](std::uint8_t v) { return v != 0; });
  std::int32_t n = 0;
  const std::vector<std::int32_t> comp = label_runs(t, connectivity, n);
  if (n == 0) throw InputError("largest component: the mask is empty");
  std::vector<std::int64_t> size(static_cast<std::size_t>(n), 0);
  for (std::size_t m = 0; m < t.runs.size(); ++m)
    size[static_cast<std::size_t>(comp[m])] += t.runs[m].x1 - t.runs[m].x0;
  // The first of the largest in raster order, as label 1 of connected_components.
  const auto best = static_cast<std::int32_t>(std::max_element(size.begin(), size.end()) - size.begin());
  Image<std::uint8_t> out = detail::zero_image<std::uint8_t>(g);
  paint_runs(t, comp, out.data(), [&](std::int32_t c) { return std::uint8_t(c == best); });
  return out;
}

Image<std::uint8_t> fill_holes(ImageView<const std::uint8_t> mask, int connectivity) {
  connectivity = check_connectivity(connectivity);
  const ImageGeometry& g = mask.geometry;
  check_3d(g, "fill holes");
  const RunTable t = extract_runs(mask.data, g, [](std::uint8_t v) { return v == 0; });
  std::int32_t n = 0;
  const std::vector<std::int32_t> comp = label_runs(t, complementary(connectivity), n);
  // A background component touching the image border is not a hole.
  std::vector<std::uint8_t> open(static_cast<std::size_t>(n), 0);
  const bool planar = t.nz == 1;
  for (std::int64_t r = 0; r < t.rows(); ++r) {
    const std::int64_t j = r % t.ny, k = r / t.ny;
    const bool border_row = j == 0 || j == t.ny - 1 || (!planar && (k == 0 || k == t.nz - 1));
    for (std::int64_t m = t.row_start[static_cast<std::size_t>(r)];
         m < t.row_start[static_cast<std::size_t>(r) + 1]; ++m) {
      const Run& run = t.runs[static_cast<std::size_t>(m)];
      if (border_row || run.x0 == 0 || run.x1 == t.nx)
        open[static_cast<std::size_t>(comp[static_cast<std::size_t>(m)])] = 1;
    }
  }
  // Output: 1 everywhere except on the open background runs.
  Image<std::uint8_t> out(g, 1);
  std::uint8_t* o = out.data();
  parallel_for(0, t.rows(), kRowGrain, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r)
      for (std::int64_t m = t.row_start[static_cast<std::size_t>(r)];
           m < t.row_start[static_cast<std::size_t>(r) + 1]; ++m) {
        const Run& run = t.runs[static_cast<std::size_t>(m)];
        if (open[static_cast<std::size_t>(comp[static_cast<std::size_t>(m)])])
          std::fill(o + r * t.nx + run.x0, o + r * t.nx + run.x1, std::uint8_t{0});
      }
  });
  return out;
}

} // namespace anatomesh
