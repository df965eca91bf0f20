#pragma once
// ITK's own NIfTI reader as the in-test reference for `anatomesh info` (declared without Eigen or
// ITK types: ITK 5.2's bundled Eigen clashes with the system Eigen, so ITK lives in its own
// translation unit, itk_geometry_ref_test.cpp).
#include <array>
#include <cstdint>
#include <string>

namespace anatomesh::test {

struct ItkGeometry {
  std::array<std::int64_t, 3> size{};
  std::array<double, 3> spacing{}, origin{};
  std::array<double, 9> direction{}; ///< row-major
  double min = 0, max = 0, mean = 0;
};

/// itk::ImageFileReader<itk::Image<double, 3>> on `file`.
ItkGeometry itk_read_geometry(const std::string& file);

} // namespace anatomesh::test
