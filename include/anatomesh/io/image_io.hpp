#pragma once
/// \file
/// Image reading and writing through ITK (the only place ITK is used for images).
///
/// Formats, chosen by extension: NIfTI (.nii, .nii.gz; 3D and 4D), NRRD (.nrrd, .nhdr),
/// MetaImage (.mha, .mhd), PNG and TIFF (2D; TIFF also 3D), and DICOM series read from a folder.
/// Geometry is exact in LPS millimetres: spacing, origin, the full direction matrix (oblique and
/// left-handed too) and the pixel type survive every round trip. NIfTI's RAS is converted by ITK.
/// Every failure is a FormatError/IoError naming the file; no reader allocates before checking that
/// the header's pixel data fits in memory.

#include "anatomesh/image/image.hpp"

#include <filesystem>
#include <string>
#include <vector>

namespace anatomesh {

struct ImageReadOptions {
  /// Refuse images whose pixel data would need more bytes than this (0 = physical memory).
  std::uint64_t max_bytes = 0;
  /// DICOM: accept series with gaps or unequal slice spacing (stacked at their mean step, the
  /// irregularity reported in `DicomSeriesInfo`). When false such series are refused.
  bool allow_irregular_slices = false;
};

/// What was found about the slices of a DICOM series (empty for other formats).
struct DicomSeriesInfo {
  std::string series_uid;
  int slices = 0;
  double min_step_mm = 0, max_step_mm = 0, mean_step_mm = 0; ///< along the slice normal
  double slice_thickness_mm = 0;
  bool unequal_spacing = false; ///< steps differ by more than 1% of the mean
  bool gaps = false;            ///< a step is larger than the slice thickness (1% tolerance)
  bool gantry_tilt = false;     ///< slice normal not parallel to the row × column normal
  double rescale_slope = 1, rescale_intercept = 0;
  std::vector<std::string> warnings; ///< one line per irregularity, in words
};

struct ImageReadResult {
  AnyImage image;
  DicomSeriesInfo dicom; ///< filled when the input was a DICOM folder or file
};

/// Reads an image file, or a DICOM series when `path` is a folder (the first series found, sorted
/// by position, rescale slope/intercept applied). Throws IoError (missing/unreadable), FormatError
/// (unknown extension, corrupt or truncated data, irregular DICOM without `allow_irregular_slices`).
ImageReadResult read_image_ex(const std::filesystem::path& path, const ImageReadOptions& = {});
/// As `read_image_ex(...).image`.
AnyImage read_image(const std::filesystem::path& path, const ImageReadOptions& = {});

struct ImageWriteOptions {
  bool force = false;   ///< overwrite an existing output
  bool compress = true; ///< use compression where the format has it (.nii.gz always compresses)
  /// PNG and TIFF hold neither origin nor direction (and spacing only approximately): by default a
  /// write that would lose any of the image's geometry (beyond 1e-6 relative) is refused with a
  /// ParameterError. Set to accept the loss (e.g. for pictures).
  bool allow_geometry_loss = false;
};

/// Writes `image` atomically (temporary file in the same folder, then rename). Throws
/// ParameterError when the format cannot hold the image (e.g. 3D to PNG, f64 to PNG), IoError on
/// write failure or an existing output without `force`.
void write_image(const AnyImage& image, const std::filesystem::path& path,
                 const ImageWriteOptions& = {});

/// True when the path's extension is one of the image formats above (or it is a folder).
bool is_image_path(const std::filesystem::path& path);

} // namespace anatomesh
