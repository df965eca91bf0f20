#pragma once
/// \file
/// Internal and external forces on 2-simplex meshes (Delingette 1999; ALGORITHMS.md §5–§6).
///
/// Internal force f_int = f_tg + f_nr, decoupled:
/// - tangential (metric control) f_tg = Σ_j (ε̃_j − ε_j) P_Nj: uniform spacing (ε̃ = 1/3),
///   curvature-adaptive spacing (ε̃ weighted toward the more curved neighbours) or shape memory
///   (ε̃ = ε⁰ of a reference mesh);
/// - normal (shape regularity) f_nr = (L(r, d, φ*) − h) n, where the target angle φ* sets the
///   continuity: C0 (no normal force), C1 (φ* = 0, membrane), C2 (φ* = mean φ over the rigidity
///   neighbourhood Q_s, thin plate), G2 (φ* = asin(r · mean H over Q_s), branch kept on the side of
///   φ), shape prior (φ* = φ⁰, and the exact reference point F̃ + L(r, d̃, φ⁰) n so that the
///   reference shape is reproduced up to a similarity).
///   Q_s(i) = vertices at topological distance 1..s (rigidity s ≥ 1; larger = stiffer).
/// External forces (the `ExternalForce` interface; `make_external_force` builds one per image
/// level) act along the normal: f_ext = ((Closest(p) − p)·n) n, with Closest from
/// - gradient: scanning the normal line nearest-first over ±range for a gradient maximum
///   (magnitude threshold, polarity and direction consistency, non-maximum suppression,
///   parabolic refinement, optional intensity window on the inner side);
/// - region: the nearest sign change (inside → outside) of the log-likelihood ratio of two
///   Gaussian intensity models along the same line;
/// - distance: the nearest edge point of an exact Euclidean feature transform of an edge set.
/// A balloon force applies where nothing is found. Cost per vertex and iteration: O(range/step)
/// trilinear samples for the line scans, O(1) (eight lookups) for the distance map, whose set-up
/// is O(N) (edge detection + feature transform). The gradient scan prunes without changing its
/// result: a trilinear sample's magnitude never exceeds its cell's largest corner, so bit masks
/// built once (hot cells; 4³-cell bricks and cells, each dilated by a line's reach; O(N) set-up)
/// reject a vertex whose whole line is far from any supra-threshold gradient after one or two
/// lookups, and single samples in cold cells without reading the gradient; only samples near an
/// edge pay for the eight gradient reads (SSE lanes, float). The cell bits are stored by
/// 4×4×4-cell bricks so that a line reads one or two cache lines of them. The scan order is
/// nearest-first and lazy: a vertex on its boundary takes three samples, k = −1, 0, 1, taken
/// together (three independent chains of loads and arithmetic) with their gradient rows
/// prefetched a few vertices ahead; at convergence (every vertex on its boundary) that is
/// about 100 ns per vertex and search on the bench meshes (bench/deform_bench
/// BM_ConvergedSearch). The results are bit-identical to a plain scan of every sample
/// (tests/deform/simplex_search_test.cpp). All in world mm; images are sampled through the
/// full index→world geometry, so anisotropic, oblique and left-handed grids are exact.
/// Degenerate cases: vertices with a zero normal get no force; a constant image has no edge
/// (InputError for the distance force); identical inside/outside models are refused.

#include "anatomesh/deform/simplex_mesh.hpp"
#include "anatomesh/image/image.hpp"

#include <array>
#include <limits>
#include <memory>
#include <optional>
#include <string_view>
#include <utility>
#include <vector>

namespace anatomesh {

enum class Regularity { c0, c1, c2, g2, shape };
Regularity parse_regularity(std::string_view name); ///< "c0", "c1", "c2", "g2", "shape"

/// The reference shape for shape memory / shape prior: per-vertex ε⁰ and φ⁰.
struct SimplexReference {
  std::vector<Vec3d> eps;
  std::vector<double> phi;
  static SimplexReference of(const SimplexGeometry& g) { return {g.eps, g.phi}; }
};

/// Vertices at topological distance 1..s of each vertex, in CSR form.
struct Neighborhoods {
  std::vector<std::int32_t> offsets, items;
  int rigidity = 1;
  static Neighborhoods build(const SimplexMesh& mesh, int rigidity);
};

struct InternalForceOptions {
  Regularity regularity = Regularity::c2;
  /// Use ε̃ = ε⁰ of the reference (shape memory) instead of 1/3. Implied by Regularity::shape.
  bool shape_memory = false;
  /// Curvature-adaptive metric control (ALGORITHMS §5, ITK's UpdateReferenceMetrics without the
  /// relaxation state): ε̃_j = 1/3 + gain·(|H_Nj| − H̄)/H̄ with H̄ the mean |H| of the three
  /// neighbours, clamped to [0.05, 0.9] and renormalised to sum 1. The foot is pulled toward the
  /// more curved neighbours, so vertices concentrate where |H| is large. Off (ε̃ = 1/3) where
  /// H̄·r < 1e-3 (flat areas) and with shape memory. 0 = uniform; range [0, 1); 0.05 is ITK's
  /// gain; 0.1–0.2 gives a clear concentration (on a 3:1 prolate ellipsoid the share of vertices
  /// near the tips goes from 10% to 21–38%); much larger gains crowd vertices into the most
  /// curved areas, since nothing but the clamp opposes the drift.
  double curvature_gain = 0.0;
};

/// f_int for every vertex. `reference` is required for shape memory and the shape prior.
void internal_forces(const SimplexMesh& mesh, const SimplexGeometry& g,
                     const Neighborhoods& nbh, const InternalForceOptions& opt,
                     const SimplexReference* reference, std::vector<Vec3d>& f_int);

enum class Polarity { bright, dark }; ///< object brighter / darker than its surroundings

/// Gradient line-scan search for the closest boundary point along each vertex normal.
struct GradientSearchOptions {
  double range_mm = 10.0;   ///< search ±range along the normal, > 0
  double step_mm = 0.0;     ///< sample step; 0 = half the smallest spacing
  double threshold = 0.0;   ///< minimum |∇I| (intensity units per mm); 0 = 10% of the maximum
  double min_cos = 0.5;     ///< |g·n| / |g| must exceed this
  Polarity polarity = Polarity::bright;
  double balloon_mm = 0.0;  ///< displacement along n where nothing is found (+ inflates)
  /// Optional intensity window [low, high] (image units; ±inf = open): a candidate is accepted
  /// only if the smoothed intensity `window_offset_mm` inside it (at q − offset·n) lies in the
  /// window. Needs the intensity image in the GradientSearch constructor.
  double window_low = -std::numeric_limits<double>::infinity();
  double window_high = std::numeric_limits<double>::infinity();
  double window_offset_mm = 0.0; ///< ≥ 0; 0 = two search steps, or 2σ in make_external_force
};

/// An external force: for every vertex a displacement f_ext (world mm, usually along the normal:
/// Closest(p) − p projected on n) and whether a boundary point was found (only those vertices
/// feed the global transform fit). Implementations are immutable after construction, so one
/// force may serve several deformers; compute() must be deterministic whatever the thread count.
class ExternalForce {
public:
  virtual ~ExternalForce() = default;
  /// Resizes and fills `f_ext` and `found` (one entry per vertex of `mesh`).
  virtual void compute(const SimplexMesh& mesh, const SimplexGeometry& g,
                       std::vector<Vec3d>& f_ext, std::vector<std::uint8_t>& found) const = 0;
  /// True when the force of a vertex depends only on its own position and geometry, so that
  /// compute_range() may be called on any split of the vertices; the deformer then runs it
  /// chunk by chunk inside its geometry pass (one parallel pass instead of two).
  virtual bool per_vertex() const { return false; }
  /// f_ext and found of the vertices [b, e) into arrays sized for the whole mesh, the geometry
  /// of those vertices being computed; what compute() gives them. Only where per_vertex();
  /// throws std::logic_error otherwise.
  virtual void compute_range(const SimplexMesh& mesh, const SimplexGeometry& g, std::int64_t b,
                             std::int64_t e, Vec3d* f_ext, std::uint8_t* found) const;
  /// The grid of the image the force samples, or null. The deformer numbers its vertices along
  /// the slowest memory axis of this grid, so that vertices close in number read voxels close
  /// in memory (scheduling only: see SimplexDeformer).
  virtual const ImageGeometry* grid() const { return nullptr; }
};

/// Precomputed gradient field of the (smoothed) image in world coordinates.
class GradientSearch final : public ExternalForce {
public:
  /// `gx, gy, gz`: world-frame gradient components on one grid (see image/filters.hpp gradient()).
  /// `intensity`: the smoothed image on the same grid, required only for an intensity window.
  GradientSearch(Image<float> gx, Image<float> gy, Image<float> gz, GradientSearchOptions opt,
                 Image<float> intensity = {});
  /// f_ext per vertex and whether a boundary point was found.
  void compute(const SimplexMesh& mesh, const SimplexGeometry& g, std::vector<Vec3d>& f_ext,
               std::vector<std::uint8_t>& found) const override;
  bool per_vertex() const override { return true; }
  void compute_range(const SimplexMesh& mesh, const SimplexGeometry& g, std::int64_t b,
                     std::int64_t e, Vec3d* f_ext, std::uint8_t* found) const override;
  const GradientSearchOptions& options() const { return opt_; }
  const ImageGeometry* grid() const override { return &grid_; }

private:
  /// Trilinear gradient at continuous index `x`; false outside the grid.
  bool sample_index(const Vec3d& x, Vec3d& grad) const;
  /// False if continuous index `x` is outside the grid (sample_index fails) or its
  /// interpolation cell cannot hold a sample with |∇I| > threshold (all eight corners are below
  /// it; see hot_): then the sample cannot be a boundary candidate.
  bool may_pass_threshold(const Vec3d& x) const;
  ImageGeometry grid_;
  Mat3d world_to_index_; ///< (D·S)⁻¹
  std::vector<Eigen::Vector3f> g_; ///< interleaved gradient, one cache line per voxel corner read
  /// One bit per interpolation cell: set where some corner has |∇I| above the threshold (less
  /// a 1e-5 relative margin for rounding). A trilinear sample is a convex combination of its
  /// corners, so its magnitude cannot exceed the largest corner's: a sample in a clear cell
  /// fails the threshold test, and the line search skips its eight gradient reads. Blocked
  /// layout: one 64-bit word per brick of 4×4×4 cells (bit (i&3) + 4(j&3) + 16(k&3)), the eight
  /// bricks of a block of 8×8×8 cells in one 64-byte run, blocks in x-fastest order. A search
  /// line of ±3 mm then touches one or two cache lines of bits where rows of bits along x would
  /// take one per row crossed (2 MB of bits for 256³ against 200 MB of gradient).
  std::vector<std::uint64_t> hot_;
  std::array<std::int64_t, 3> cells_{};  ///< cells per axis (size − 1, at least 1)
  std::array<std::int64_t, 3> blocks_{}; ///< blocks of 8³ cells per axis
  /// Word and bit of cell (i, j, k) in the blocked layout.
  std::pair<std::size_t, unsigned> cell_word(std::int64_t i, std::int64_t j, std::int64_t k) const {
    const std::int64_t blk = ((k >> 3) * blocks_[1] + (j >> 3)) * blocks_[0] + (i >> 3);
    const std::int64_t sub = ((i >> 2) & 1) | (((j >> 2) & 1) << 1) | (((k >> 2) & 1) << 2);
    return {static_cast<std::size_t>(8 * blk + sub),
            static_cast<unsigned>((i & 3) | ((j & 3) << 2) | ((k & 3) << 4))};
  }
  /// The bit of `bits` (blocked layout) for the cell that sample_index interpolates in at an
  /// in-grid continuous index `x` (clamped at the upper faces).
  bool cell_bit(const std::vector<std::uint64_t>& bits, const Vec3d& x) const;
  std::array<std::int64_t, 3> bricks_{}; ///< bricks of 4³ cells per axis
  /// Brick bits dilated by the bricks a whole search line can reach (ceil((range/min spacing +
  /// 1)/4) per axis, one bit per brick, 32 KB for 256³ so it stays in the L1 cache): a vertex
  /// inside the grid whose brick is clear here has no candidate on its line, and gets the
  /// balloon force after one lookup instead of one per sample.
  std::vector<std::uint64_t> near_hot_;
  /// The hot cells dilated by the cells a whole search line can reach (ceil(range/min spacing +
  /// 1) per axis, a cube; blocked layout as hot_): the exact whole-line test behind near_hot_'s
  /// coarse one. A line whose vertex cell is clear here has no sample in a hot cell.
  std::vector<std::uint64_t> near_hot_cell_;
  GradientSearchOptions opt_;
  Image<float> intensity_; ///< empty unless a window is set
};

/// Which external force simplex segmentation uses (CLI `--external-force`).
enum class ExternalForceKind { gradient, region, distance };
/// "gradient", "region", "distance"; ParameterError naming `--external-force` otherwise.
ExternalForceKind parse_external_force(std::string_view name);

/// A Gaussian intensity model N(mean, sigma²) of one region.
struct IntensityModel {
  double mean = 0.0;
  double sigma = 1.0; ///< > 0 (intensity units)
};

/// Region force (Ronfard 1994; Zhu & Yuille 1996 — the likelihood-ratio form): the image,
/// smoothed at σ, is classified along each normal line by the log-likelihood ratio
/// λ(I) = log N(I; inside) − log N(I; outside) (> 0 inside the object); the boundary is the
/// nearest point where λ changes sign from + (inner side) to − (outer side), linearly
/// interpolated between samples. Where the line holds no such change within ±range, the vertex
/// is moved by the whole range outward when λ > 0 at the vertex (it lies inside the object) and
/// inward otherwise; such vertices count as found (the region information is available
/// everywhere), so the global fit also sees them; a vertex outside the image gets the balloon
/// force only. Polarity does not apply.
/// The models are given or estimated from the current mesh (estimate_region_models): a
/// two-class Gaussian mixture fitted by EM to the voxels within `band_mm` of the surface on both
/// sides, started from the statistics of the inner and the outer band, so that a mesh lying
/// wholly inside (or outside) the object still yields both classes.
struct RegionForceOptions {
  std::optional<IntensityModel> inside, outside; ///< given models; estimated when absent
  double band_mm = 0.0; ///< estimation band, mm; 0 = the search range; > 0 otherwise
};

/// Distance-map force (Cohen & Cohen 1993): an edge set E — the given mask, or the voxels where
/// |∇(G_σ * I)| exceeds the threshold and is a local maximum along the gradient direction
/// (Canny-like non-maximum suppression), each refined to sub-voxel accuracy by a parabola along
/// the gradient — and its exact Euclidean feature transform (image/distance.hpp). Closest(p) is
/// the nearest of the refined edge points of the 8 voxels around p; f_ext = ((Closest(p) − p)·n)n.
/// It is found when |Closest(p) − p| ≤ range and, for detected edges, the edge gradient has the
/// expected polarity (sgn(g·n)); otherwise the balloon force applies.
struct DistanceForceOptions {
  /// Given edge mask (≠ 0 = edge voxel) on the image's grid; null = detect edges. Non-owning:
  /// must stay alive while the force is built.
  const Image<std::uint8_t>* edges = nullptr;
};

/// Everything needed to build one external force on one image (one pyramid level).
struct ExternalForceOptions {
  ExternalForceKind kind = ExternalForceKind::gradient;
  double sigma_mm = 1.0;          ///< Gaussian scale of the image features, mm, > 0
  GradientSearchOptions search{}; ///< line-scan parameters shared by all kinds
  RegionForceOptions region{};
  DistanceForceOptions distance{};
};

/// The Gaussian models (inside, outside) from the voxels within `band_mm` of the surface of
/// `mesh` (voxelised on the image grid): EM on a two-Gaussian mixture, initialised with the inner
/// and outer band statistics (30 iterations, σ floored at 1e-6 of the intensity range); the
/// component that dominates the inner band is `inside`. \throw InputError when either band is
/// (nearly) empty.
std::pair<IntensityModel, IntensityModel> estimate_region_models(const Image<float>& image,
                                                                 const SimplexMesh& mesh,
                                                                 double band_mm);

/// Builds the force of `opt.kind` on `image` (3D, any geometry). `mesh` is the current model,
/// used where the force estimates something from it (the region force's intensity models).
/// \throw ParameterError for bad options, InputError for an unusable image.
std::unique_ptr<ExternalForce> make_external_force(const Image<float>& image,
                                                   const SimplexMesh& mesh,
                                                   const ExternalForceOptions& opt);

} // namespace anatomesh
