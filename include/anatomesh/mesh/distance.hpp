#pragma once
/// \file
/// Exact distances between meshes, label images and meshes against label images.
///
/// **Point to triangle.** `closest_point_on_triangle` is the exact Voronoi-region method
/// (Ericson, *Real-Time Collision Detection* §5.1.5): the closest point lies in the interior, on
/// an edge or at a vertex, decided from barycentric dot products; no iteration, no tolerance.
///
/// **AABB tree.** `TriangleTree` is a bounding-volume hierarchy over the triangles: nodes split
/// at the median centroid of their longest axis down to leaves of at most 8 triangles, stored in
/// flat arrays. A closest-point query descends nearest box first and prunes boxes farther than
/// the best distance so far: O(log n) typical, O(n) worst case (all triangles equidistant).
/// Build O(n log n).
///
/// **Mesh ↔ mesh.** Each mesh is sampled at its vertices AND at points on its triangles (the
/// centroids of the k² sub-triangles of a k-fold barycentric subdivision, k =
/// `triangle_subdivision`), and every sample's exact distance to the other mesh's surface is
/// taken. Statistics are unweighted over the samples: mean, RMS, 95th percentile (nearest rank)
/// and maximum. The directed Hausdorff distance is the maximum; the symmetric one is the larger
/// of the two directions. Because only samples are queried the reported maxima are lower bounds
/// of the continuous Hausdorff distance that converge as k grows (exact for vertex-attained
/// maxima, e.g. between a coarse and a fine tessellation of one surface).
///
/// **Label ↔ label.** Both images must share one sampling grid. Per label (every nonzero value
/// present in either image): voxel counts, Dice 2|A∩B|/(|A|+|B|), Jaccard |A∩B|/|A∪B|, volumes in
/// mm³ and their difference (B − A), and boundary distances in world mm: the boundary of a label
/// is its voxels with a 6-neighbour of another value (or at the image border); each boundary
/// voxel centre's exact Euclidean distance (world mm, so spacing and direction count) to the
/// nearest boundary voxel centre of the other image is found with a k-d tree (nanoflann).
/// Hausdorff = max of both directed maxima; HD95 = max of both directed 95th percentiles (the
/// MedPy / Taha & Hanbury convention); mean surface distance = mean over both sets. When a label
/// is missing from one image its distances are +infinity.
///
/// **Mesh ↔ label image.** The label's boundary is taken as its exact block (cuberille)
/// surface — the faces between label voxels and the rest — in world mm, and the mesh is compared
/// with it as mesh ↔ mesh. This is the distance a surface extracted from the label should be
/// judged by (a marching-cubes surface of a mask sits within half a voxel diagonal of it).

#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh {

/// Closest point of triangle (a, b, c) to p (exact; degenerate triangles handled as segments).
Vec3d closest_point_on_triangle(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c);

struct Box3 {
  Vec3d min{0, 0, 0}, max{0, 0, 0};
};

/// Axis-aligned bounding-box tree over the triangles of a mesh (keeps a reference: the mesh must
/// outlive the tree).
class TriangleTree {
public:
  struct Closest {
    Vec3d point{0, 0, 0};
    double distance = 0; ///< mm
    std::int32_t triangle = -1;
  };
  /// \throw InputError when the mesh has no triangles.
  explicit TriangleTree(const TriMesh& mesh);
  /// Exact closest point of the mesh surface to p.
  Closest closest(const Vec3d& p) const;
  /// Indices of triangles whose bounding box overlaps `box` (inclusive), ascending.
  std::vector<std::int32_t> overlapping(const Box3& box) const;
  const TriMesh& mesh() const { return *mesh_; }

private:
  struct Node {
    Box3 box;
    std::int32_t left = -1, right = -1; ///< children, −1 for leaves
    std::int32_t begin = 0, end = 0;    ///< leaf range in order_
  };
  const TriMesh* mesh_;
  std::vector<Node> nodes_;
  std::vector<std::int32_t> order_;
  std::vector<Box3> tri_box_;
  std::int32_t build(std::int32_t begin, std::int32_t end, std::vector<Vec3d>& centroids);
};

/// Summary of one set of distances (mm).
struct DistanceStats {
  std::int64_t samples = 0;
  double mean = 0, rms = 0, p95 = 0, max = 0;
};

/// Statistics of `d` (sorted in place): mean, RMS, nearest-rank 95th percentile, max.
DistanceStats distance_stats(std::vector<double>& d);

struct SurfaceDistanceOptions {
  /// Barycentric subdivision k of each triangle for samples on triangles (k² samples each,
  /// besides the vertices); 0 = vertices only. Range [0, 16], default 2.
  int triangle_subdivision = 2;
};

struct SurfaceDistance {
  DistanceStats a_to_b, b_to_a;
  double hausdorff = 0; ///< max(a_to_b.max, b_to_a.max), mm
  double mean = 0;      ///< mean over the samples of both directions, mm
};

/// Symmetric distances between two meshes' surfaces (exact point-to-triangle at the samples).
/// \throw InputError when a mesh has no triangles or a non-finite point.
/// \throw ParameterError triangle_subdivision outside [0, 16].
SurfaceDistance surface_distance(const TriMesh& a, const TriMesh& b,
                                 const SurfaceDistanceOptions& options = {});

/// Per-label comparison of two label images on the same grid.
struct LabelComparison {
  std::int64_t label = 0;
  std::int64_t voxels_a = 0, voxels_b = 0, intersection = 0;
  double dice = 0, jaccard = 0;
  double volume_a_mm3 = 0, volume_b_mm3 = 0, volume_difference_mm3 = 0; ///< difference = B − A
  double hausdorff_mm = 0, hd95_mm = 0, mean_surface_mm = 0; ///< +inf when one side is empty
};

/// Compares every nonzero label present in either image (ascending by label).
/// \throw InputError when the grids differ (size, spacing, origin, direction) or both are empty
/// of labels.
template <class T>
std::vector<LabelComparison> compare_labels(ImageView<const T> a, ImageView<const T> b);

/// Distances between a mesh and the block boundary of `label` in a label image (nonzero voxels
/// when label = 0). a_to_b is mesh → boundary.
/// \throw InputError when the label is absent or the mesh is empty.
SurfaceDistance mesh_label_distance(const TriMesh& mesh, ImageView<const std::uint8_t> labels,
                                    int label = 0, const SurfaceDistanceOptions& options = {});

} // namespace anatomesh
