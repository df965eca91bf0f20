#pragma once
/// \file
/// Image reading and writing through ITK (the only place ITK is used for images).
///
/// Formats, chosen by extension: NIfTI (.nii, .nii.gz; 3D and 4D), NRRD (.nrrd, .nhdr),
/// MetaImage (.mha, .mhd), PNG and TIFF (2D; TIFF also 3D), and DICOM series read from a folder;
/// FreeSurfer MGH (.mgh, .mgz; 3D/4D, read and write; u16 is written as i32, f64 is refused) and
/// INRIMAGE (.inr, .inr.gz; read only) are decoded by anatomesh itself, not ITK (docs/formats.md).
/// Geometry is exact in LPS millimetres: spacing, origin, the full direction matrix (oblique and
/// left-handed too) and the pixel type survive every round trip. NIfTI-1 and NIfTI-2 (.nii,
/// .nii.gz, and .hdr/.img pairs, read only) are read by anatomesh itself (RAS → LPS, the sform or qform chosen as ITK 5.2 chooses; docs/formats.md) and
/// written through ITK (NIfTI-1).
/// Every failure is a FormatError/IoError naming the file; no reader allocates before checking that
/// the header's pixel data fits in memory.
///
/// Pixel types read: u8, i16, u16, i32, f32, f64 as stored; i8 → i16; u32, i64, u64 → i32 when
/// every value fits, else f64; RGB/RGBA (u8/u16, e.g. PNG) → grey of the same type with ITK's
/// luminance weights (0.2125, 0.7154, 0.0721; alpha ignored); other multi-component pixels
/// (vectors, tensors) → FormatError. NaN/±Inf float samples survive. Truncated uncompressed
/// NIfTI/MetaImage files and truncated .nii.gz are detected.
///
/// NIfTI intensity scaling (scl_slope, scl_inter; `ImageReadResult::scaling`): the image holds
/// slope · stored + intercept whenever the slope is finite and non-zero and (slope, intercept) ≠
/// (1, 0) (a zero or non-finite slope means unscaled, with a warning when an intercept is thereby
/// ignored; a non-finite intercept with a valid slope is a FormatError; RGB is never scaled). Pixel
/// type of scaled data: integer samples with integral slope and intercept keep an integer type when
/// every scaled value fits it exactly — the first of {the unscaled mapping above (u8, i8 → i16,
/// i16, u16, i32; u32, i64, u64 → i32), i16, i32} that holds them all; otherwise f32 for 8- and
/// 16-bit samples and f64 for 32- and 64-bit ones; float samples keep f32 / f64. So a CT stored
/// as int16 with scl_inter −1024 is read as i16 Hounsfield units.
///
/// DICOM: a folder's largest series (most files; a warning names the skipped ones), slices sorted
/// by position along row × column; the output is i16 when every rescale slope/intercept is
/// integral and every value fits, else f32. Unequal steps (> 1% of the mean), gaps (step > slice
/// thickness + 1%) and gantry tilt are reported in DicomSeriesInfo and refused unless
/// `allow_irregular_slices`. Compressed transfer syntaxes that this GDCM cannot decode give a
/// FormatError suggesting `gdcmconv --raw`.
///
/// Writing: the header is read back before the temporary file is renamed; a format that would
/// lose the pixel type, the size or (unless `allow_geometry_loss`) the geometry beyond 1e-6
/// relative is refused with ParameterError (PNG/TIFF keep no origin/direction; ITK's NIfTI IO keeps
/// no time origin). .mhd/.nhdr are written with their data file into a temporary sub-folder and
/// moved into place, so the header names the final data file.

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
  /// MetaImage/NRRD: read data files that the header names by an absolute path or through `..`
  /// (or a link leading out of the header's folder). When false (the default) such headers are
  /// refused: a header could otherwise make the reader load any file on the machine.
  bool allow_external_data = false;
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

/// Intensity scaling a reader applied: image value = slope · stored value + intercept.
struct IntensityScaling {
  bool applied = false;      ///< false: the values are as stored
  double slope = 1, intercept = 0;
  std::string stored_type;   ///< the file's sample type ("i16", "u8", ...), when applied
};

struct ImageReadResult {
  AnyImage image;
  DicomSeriesInfo dicom; ///< filled when the input was a DICOM folder or file
  /// Things about the file the reader accepted but the user should know (one line each, in
  /// words, without the file name): e.g. a NIfTI whose sform and qform disagree.
  std::vector<std::string> warnings;
  IntensityScaling scaling; ///< NIfTI scl_slope/scl_inter (DICOM's rescale is in `dicom`)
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
/// True for what read_image reads as DICOM: a folder (a series) or a file ending .dcm, .dicom or
/// .ima (any case).
bool is_dicom_path(const std::filesystem::path& path);

/// Throws write_image's FormatError when the extension of `path` names no format it can write:
/// for commands that check every output before the work (so that a later output cannot fail on
/// its name after an earlier one was written).
void check_image_output_format(const std::filesystem::path& path);

/// Throws what write_image would throw for `image` and `path` before writing anything (format,
/// what the format can hold, geometry, an existing output without `force`): for commands with
/// several outputs, to check them all before the first is written.
void check_image_writable(const AnyImage& image, const std::filesystem::path& path,
                          const ImageWriteOptions& = {});
/// The same for an image of geometry `g` and pixel type `pt` that is not yet an AnyImage.
void check_image_writable(const ImageGeometry& g, PixelType pt, const std::filesystem::path& path,
                          const ImageWriteOptions& = {});

} // namespace anatomesh
