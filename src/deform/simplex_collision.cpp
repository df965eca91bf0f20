#include "anatomesh/deform/simplex_collision.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"

#include <algorithm>
#include <string>

namespace anatomesh {

SelfIntersections simplex_self_intersections(const SimplexMesh& mesh, std::int64_t max_listed) {
  return self_intersections(mesh.to_triangles(), {.max_listed = max_listed});
}

namespace {

/// Centroid of face f as to_triangles computes it (same order of additions: the same bits).
Vec3d centroid(const SimplexMesh& mesh, std::size_t f) {
  const auto cyc = mesh.face(f);
  Vec3d c = Vec3d::Zero();
  for (auto v : cyc) c += mesh.points[static_cast<std::size_t>(v)];
  return c / static_cast<double>(cyc.size());
}

using PairList = std::vector<std::array<std::int32_t, 2>>;

/// Candidate pairs of one step, in CSR form per triangle: every pair of triangles whose boxes,
/// each spanning the triangle at the old and at the candidate positions, overlap. A halved move
/// keeps every vertex and centroid on the segment between the two, so these boxes hold the
/// triangle at every position the limiter tries: the candidates hold for all its rounds.
struct Candidates {
  PairList pairs;
  std::vector<std::int32_t> offset, other; // per triangle: indices into `pairs`
};

Candidates step_candidates(const TriMesh& now, const TriMesh& before) {
  const std::size_t nt = now.triangles.size();
  std::vector<std::array<Vec3d, 2>> boxes(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    Vec3d lo = now.points[static_cast<std::size_t>(now.triangles[t][0])], hi = lo;
    for (const TriMesh* m : {&now, &before})
      for (const auto v : now.triangles[t]) {
        lo = lo.cwiseMin(m->points[static_cast<std::size_t>(v)]);
        hi = hi.cwiseMax(m->points[static_cast<std::size_t>(v)]);
      }
    boxes[t] = {lo, hi};
  }
  Candidates c;
  c.pairs = overlapping_boxes(boxes);
  c.offset.assign(nt + 1, 0);
  for (const auto& p : c.pairs) {
    ++c.offset[static_cast<std::size_t>(p[0]) + 1];
    ++c.offset[static_cast<std::size_t>(p[1]) + 1];
  }
  for (std::size_t t = 0; t < nt; ++t) c.offset[t + 1] += c.offset[t];
  c.other.resize(2 * c.pairs.size());
  std::vector<std::int32_t> fill(c.offset.begin(), c.offset.end() - 1);
  for (std::size_t k = 0; k < c.pairs.size(); ++k)
    for (const auto t : c.pairs[k]) c.other[static_cast<std::size_t>(fill[static_cast<std::size_t>(t)]++)] = static_cast<std::int32_t>(k);
  return c;
}

/// The candidate pairs that intersect (all of them, in parallel chunks, in order).
PairList test_all(const TriMesh& tm, const PairList& cands) {
  auto parts = parallel_map_chunks<PairList>(
      0, static_cast<std::int64_t>(cands.size()), 4096, [&](std::int64_t b, std::int64_t e) {
        PairList hit;
        for (std::int64_t k = b; k < e; ++k) {
          const auto& p = cands[static_cast<std::size_t>(k)];
          if (intersect_pair(tm, p[0], p[1])) hit.push_back(p);
        }
        return hit;
      });
  PairList out;
  for (auto& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}

} // namespace

CollisionLimit limit_self_intersections(SimplexMesh& mesh, std::span<const Vec3d> old_points,
                                        int halvings) {
  if (old_points.size() != mesh.points.size())
    throw ParameterError("limit_self_intersections: " + std::to_string(old_points.size()) +
                         " old positions for " + std::to_string(mesh.points.size()) + " vertices");
  if (halvings < 0 || halvings > 30)
    throw ParameterError("limit_self_intersections: halvings " + std::to_string(halvings) +
                         " outside [0, 30]");
  CollisionLimit out;
  const std::size_t nv = mesh.points.size();
  // The triangulation: face f's fan is triangles face_offsets[f] .. face_offsets[f + 1] − 1
  // around point nv + f (to_triangles).
  TriMesh tm = mesh.to_triangles();
  TriMesh before;
  {
    SimplexMesh old = mesh;
    old.points.assign(old_points.begin(), old_points.end());
    before = old.to_triangles();
  }
  const Candidates cand = step_candidates(tm, before);
  PairList pairs = test_all(tm, cand.pairs);
  ++out.rounds;
  std::vector<std::uint8_t> marked(nv, 0), face_changed(mesh.face_count(), 0),
      tri_changed(tm.triangles.size(), 0);
  std::vector<std::int32_t> changed_faces, changed_tris, marked_list;
  for (int round = 0; !pairs.empty(); ++round) {
    // Mark the vertices of the faces of every pair.
    for (const auto v : marked_list) marked[static_cast<std::size_t>(v)] = 0;
    marked_list.clear();
    for (const auto& p : pairs)
      for (const auto t : p) {
        const auto f = static_cast<std::size_t>(std::upper_bound(mesh.face_offsets.begin(),
                                                                 mesh.face_offsets.end(), t) -
                                                mesh.face_offsets.begin() - 1);
        for (const auto v : mesh.face(f))
          if (!marked[static_cast<std::size_t>(v)]) {
            marked[static_cast<std::size_t>(v)] = 1;
            marked_list.push_back(v);
          }
      }
    // Halve the marked moves for the first `halvings` rounds, then reset them. A round that
    // changes nothing means every pair left lies between faces that did not move (the old
    // surface was not clean): nothing more can be done here.
    changed_faces.clear();
    for (const auto vi : marked_list) {
      const auto v = static_cast<std::size_t>(vi);
      if (mesh.points[v] == old_points[v]) continue;
      if (round < halvings) {
        mesh.points[v] = old_points[v] + 0.5 * (mesh.points[v] - old_points[v]);
        ++out.halved;
      } else {
        mesh.points[v] = old_points[v];
        ++out.frozen;
      }
      tm.points[v] = mesh.points[v];
      for (const auto f : mesh.face_of[v])
        if (!face_changed[static_cast<std::size_t>(f)]) {
          face_changed[static_cast<std::size_t>(f)] = 1;
          changed_faces.push_back(f);
        }
    }
    if (changed_faces.empty()) return out;
    // Update the changed fans; re-test the candidates of their triangles.
    changed_tris.clear();
    for (const auto fi : changed_faces) {
      const auto f = static_cast<std::size_t>(fi);
      face_changed[f] = 0;
      tm.points[nv + f] = centroid(mesh, f);
      for (auto t = mesh.face_offsets[f]; t < mesh.face_offsets[f + 1]; ++t) {
        changed_tris.push_back(t);
        tri_changed[static_cast<std::size_t>(t)] = 1;
      }
    }
    PairList next;
    for (const auto& p : pairs)
      if (!tri_changed[static_cast<std::size_t>(p[0])] && !tri_changed[static_cast<std::size_t>(p[1])])
        next.push_back(p);
    for (const auto t : changed_tris)
      for (auto k = cand.offset[static_cast<std::size_t>(t)]; k < cand.offset[static_cast<std::size_t>(t) + 1]; ++k) {
        const auto& p = cand.pairs[static_cast<std::size_t>(cand.other[static_cast<std::size_t>(k)])];
        const std::int32_t o = p[0] == t ? p[1] : p[0];
        if (tri_changed[static_cast<std::size_t>(o)] && o < t) continue; // tested from o
        if (intersect_pair(tm, p[0], p[1])) next.push_back(p);
      }
    for (const auto t : changed_tris) tri_changed[static_cast<std::size_t>(t)] = 0;
    pairs = std::move(next);
    ++out.rounds;
  }
  return out;
}

} // namespace anatomesh
