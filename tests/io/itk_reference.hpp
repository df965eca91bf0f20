#pragma once
// ITK's own readers and writers, as in-test references for the image I/O tests. Declared without
// Eigen or ITK types: ITK 5.2 bundles an Eigen whose include guards clash with the system Eigen
// that anatomesh's headers use, so ITK lives in its own translation unit
// (image_io_itk_reference_test.cpp).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace anatomesh::test {

struct RefImage {
  int dimension = 0;
  std::array<std::int64_t, 4> size{1, 1, 1, 1};
  std::array<double, 4> spacing{1, 1, 1, 1}, origin{0, 0, 0, 0};
  std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1}; ///< row-major 3×3
  std::string component;      ///< ITK's component type name of the file ("unsigned_char", ...)
  int components = 1;
  std::vector<double> values; ///< read as double (multi-component files: ITK's grey conversion)
};

/// itk::ImageFileReader<itk::Image<double, D>> with D the file's dimension.
RefImage itk_reference_read(const std::string& file);
/// The files of the first series GDCMSeriesFileNames finds in `dir`, in its order.
std::vector<std::string> itk_reference_series_files(const std::string& dir);
/// itk::ImageSeriesReader<itk::Image<double, 3>> with GDCMImageIO over `files`.
RefImage itk_reference_read_series(const std::vector<std::string>& files);

/// Writes test files with ITK's writer directly (pixel types anatomesh does not write):
/// kind "i8", "u32" (scalar 3D, `values` cast), "rgb8" (2D RGB, values = R,G,B interleaved),
/// "vec3f" (3D, 3 float components, interleaved). Geometry: size, spacing 1, origin 0, identity.
void itk_reference_write(const std::string& file, const std::string& kind,
                         const std::array<std::int64_t, 3>& size, const std::vector<double>& values);

} // namespace anatomesh::test
