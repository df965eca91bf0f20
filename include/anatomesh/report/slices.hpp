#pragma once
/// \file
/// Orthogonal slice pictures of an image (axial, coronal, sagittal side by side), with an optional
/// label overlay, for reports and quick visual checks.
///
/// Method. Each panel is a plane through a world point (LPS mm) spanned by two *world* axes, so
/// that the picture is the same whatever the image's direction matrix (oblique, left-handed) or
/// spacing: pixel (c, r) of a panel sits at  p = top_left + c·pixel_mm·right + r·pixel_mm·down,
/// and is sampled by trilinear interpolation of the image at world_to_index(p) (labels: nearest
/// voxel). Pixels are square in millimetres, so anisotropic voxels (e.g. 2×2×3 mm) never look
/// squashed. Orientation follows 3D Slicer and the radiological convention:
///   - axial    (viewed from the feet):  right = patient left (+x), down = patient posterior (+y);
///   - coronal  (viewed from the front): right = patient left (+x), down = patient inferior (−z);
///   - sagittal (viewed from the left):  right = patient posterior (+y), down = inferior (−z),
/// i.e. anterior is up in axial, superior is up in coronal and sagittal, anterior is on the left
/// in sagittal, and patient left is on the picture's right in axial and coronal.
/// A panel covers the projection of the image's bounding box (voxel corners) onto its plane;
/// samples outside the image are drawn black. Grey values map [window_lo, window_hi] → [0, 255]
/// (default window: the 1st and 99.5th percentiles of the finite samples). Labels are blended
/// with a fixed colour table (label 0 transparent).
///
/// Complexity: O(pixels) per panel (a few hundred thousand samples), plus one O(N log N)
/// percentile pass over the image when no window is given.
/// Degenerate cases: a world point outside the image gives black panels (not an error); NaN
/// samples are drawn black; a constant image gets window [v − 0.5, v + 0.5].
///
/// Mesh contours (`draw_mesh_contour`): the exact intersection of a triangle mesh with each panel's
/// plane, drawn as lines over the picture — the way to look at a deformable model's result without
/// voxelising it (a voxelised label map shows the mesh only to within a voxel).

#include "anatomesh/core/types.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string_view>
#include <vector>

namespace anatomesh::report {

/// An 8-bit RGB picture, rows top to bottom, 3 bytes per pixel.
struct RgbImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;

  RgbImage() = default;
  RgbImage(int w, int h) : width(w), height(h), rgb(std::size_t(w) * std::size_t(h) * 3, 0) {}
  std::uint8_t* at(int x, int y) { return rgb.data() + (std::size_t(y) * std::size_t(width) + std::size_t(x)) * 3; }
  const std::uint8_t* at(int x, int y) const {
    return rgb.data() + (std::size_t(y) * std::size_t(width) + std::size_t(x)) * 3;
  }
};

enum class SliceOrientation { axial, coronal, sagittal };
std::string_view slice_orientation_name(SliceOrientation o);

/// The world frame of one panel: pixel (c, r) (column, row; centres) lies at
/// `top_left + c·pixel_mm·right + r·pixel_mm·down` (LPS mm).
struct SlicePlane {
  SliceOrientation orientation = SliceOrientation::axial;
  Vec3d top_left{0, 0, 0};
  Vec3d right{1, 0, 0}, down{0, 1, 0}; ///< unit world directions
  double pixel_mm = 1;
  int width = 0, height = 0;

  /// World point (mm) of the centre of pixel (c, r) (continuous).
  Vec3d pixel_to_world(double c, double r) const { return top_left + pixel_mm * (c * right + r * down); }
  /// Continuous pixel (c, r) of the projection of world point `p` onto the plane.
  Vec2d world_to_pixel(const Vec3d& p) const {
    const Vec3d d = p - top_left;
    return {d.dot(right) / pixel_mm, d.dot(down) / pixel_mm};
  }
};

/// The panel plane through `world_point` covering the projection of `g`'s bounding box.
/// \pre pixel_mm > 0 (ParameterError otherwise).
SlicePlane make_slice_plane(const ImageGeometry& g, SliceOrientation o, const Vec3d& world_point,
                            double pixel_mm);

/// Samples `image` (frame 0 of a 4D image) on `plane` by trilinear interpolation; NaN outside.
/// Result: width·height values, row-major, top row first.
std::vector<float> sample_slice(const Image<float>& image, const SlicePlane& plane);
/// Samples a label map on `plane` (nearest voxel); −1 outside.
std::vector<std::int32_t> sample_labels(const Image<std::int32_t>& labels, const SlicePlane& plane);

/// Colour of label `l` (> 0) in the overlay colour table (cycles after 12 entries).
std::array<std::uint8_t, 3> label_colour(std::int32_t l);

struct SliceViewOptions {
  /// The point (LPS mm) all three planes pass through; default: the centre of the image.
  std::optional<Vec3d> world_point;
  /// Pixel size (mm); 0 = the smallest spacing, reduced if needed so that the largest panel side
  /// has at least `min_panel_pixels` pixels. Must be ≥ 0.
  double pixel_mm = 0;
  int min_panel_pixels = 256; ///< 16..4096
  /// Grey window [lo, hi] (intensity units, lo < hi); default: percentiles 1 and 99.5.
  std::optional<std::array<double, 2>> window;
  double overlay_opacity = 0.45; ///< 0..1, label colour weight
  int gap_pixels = 4;            ///< black gap between panels, 0..64
};

/// One panel's place in the composite picture.
struct SlicePanel {
  SlicePlane plane;
  int x0 = 0, y0 = 0; ///< top-left corner of the panel in the composite picture
};

struct SliceView {
  RgbImage image;                  ///< axial | coronal | sagittal, vertically centred
  std::array<SlicePanel, 3> panels; ///< in that order
  Vec3d world_point{0, 0, 0};
  std::array<double, 2> window{0, 1};
};

/// Renders the three orthogonal slices of `image` (with `labels` blended on top when given; the
/// label map may lie on another grid: it is sampled in world space). Throws ParameterError for
/// options out of range, InputError when the image has no finite sample and no window is given.
SliceView render_orthogonal_slices(const Image<float>& image, const Image<std::int32_t>* labels,
                                   const SliceViewOptions& options = {});

/// A segment of a mesh contour in a panel, in continuous pixel coordinates (column, row) of the
/// panel (pixel centres at integers, as `SlicePlane::world_to_pixel`).
struct ContourSegment {
  Vec2d a, b;
};

/// The intersection of a triangle mesh (world LPS mm) with the plane of `plane`: one segment per
/// triangle that the plane crosses. A vertex exactly on the plane counts as lying on its positive
/// side (symbolic perturbation), so a closed mesh gives closed polylines and no triangle yields a
/// point or a doubled segment. O(triangles).
std::vector<ContourSegment> mesh_contour(const TriMesh& mesh, const SlicePlane& plane);

/// Draws the contour of `mesh` on every panel of `view` (1-pixel anti-aliasing-free lines, clipped
/// to each panel) in `colour`. The mesh is in world LPS mm, like the panels.
void draw_mesh_contour(SliceView& view, const TriMesh& mesh,
                       std::array<std::uint8_t, 3> colour = {255, 255, 0});

/// The world centre of an image's voxel grid (mm).
Vec3d image_centre(const ImageGeometry& g);

/// Writes an RGB PNG atomically (through VTK). Throws ParameterError for an empty picture, IoError
/// when the output exists without `force` or cannot be written.
void write_png(const RgbImage& picture, const std::filesystem::path& path, bool force);

} // namespace anatomesh::report
