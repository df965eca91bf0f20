#pragma once
// The firewall between anatomesh and ITK. ITK 5.2 bundles its own Eigen 3.3 (itkeigen/) with the
// same include guards as the system Eigen 3.4 that anatomesh's public headers use, so no
// translation unit may include both. This header uses neither: itk_backend.cpp includes ITK (and
// none of anatomesh's Eigen headers); image_io.cpp and dicom.cpp include anatomesh (and no ITK).

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace anatomesh::detail {

/// Sample component types as ITK reports them (sizes fixed: LONG is mapped by its size).
enum class RawComponent { u8, i8, u16, i16, u32, i32, u64, i64, f32, f64, f80, unknown };
enum class RawPixelKind { scalar, rgb, rgba, other };

/// Geometry without Eigen: direction is the 3×3 matrix row-major (column c = axis c's world
/// direction); spacing[3] / origin[3] are the time step / time origin of 4D images.
struct RawGeometry {
  int dimension = 3;
  std::array<std::int64_t, 4> size{1, 1, 1, 1};
  std::array<double, 4> spacing{1, 1, 1, 1};
  std::array<double, 4> origin{0, 0, 0, 0};
  std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1};
};

struct RawHeader {
  std::string io_class;     ///< e.g. "NiftiImageIO"
  RawComponent component = RawComponent::unknown;
  int component_size = 0;   ///< bytes
  int components = 1;       ///< per pixel
  RawPixelKind kind = RawPixelKind::scalar;
  std::string kind_name;    ///< ITK's name of the pixel type ("scalar", "rgb", "vector", ...)
  RawGeometry geometry;     ///< dimension < 2 or > 4 is reported as is (size truncated)
  int itk_dimensions = 0;
  /// DICOM only (GDCMImageIO): selected tags "gggg|eeee" → value.
  std::map<std::string, std::string> tags;
};

/// Registers the NIfTI, NRRD, MetaImage, PNG, TIFF and GDCM IO factories once (thread-safe) and
/// silences ITK's warning window (the library never prints).
void register_image_io_factories();

/// Creates the ImageIO for `file` from its content, reads the header and calls `buffer_for`
/// with it. When `buffer_for` returns a pointer, the pixel data (voxels × components ×
/// component_size bytes, components interleaved, x fastest) is read into it. Throws FormatError
/// naming the file when no IO can read it or ITK fails (message: `itk_failure_prefix` + ITK's
/// first line). `io_class` is "" and nothing is read when no registered IO can read the file.
/// `direct_gdcm` skips the factory and uses GDCMImageIO directly (its CanReadFile parses the whole
/// file, which is slow on some series).
void itk_read(const std::string& file, const std::function<void*(const RawHeader&)>& buffer_for,
              bool direct_gdcm = false);

/// Writes a scalar image (component type one of u8, i16, u16, i32, f32, f64) with ITK's writer
/// chosen by `file`'s extension. Throws IoError naming `shown_name` on failure.
void itk_write(const std::string& file, const std::string& shown_name, const RawGeometry& g,
               RawComponent component, const void* data, bool compress);

/// A DICOM folder's series: UID → file names (ITK's GDCMSeriesFileNames order).
std::vector<std::pair<std::string, std::vector<std::string>>> itk_dicom_series(const std::string& dir);

} // namespace anatomesh::detail
