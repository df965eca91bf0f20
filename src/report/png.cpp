// RGB PNG output through VTK (the report module is one of the two places that include VTK).
#include "anatomesh/report/slices.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"

#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPNGWriter.h>

#include <algorithm>
#include <cstring>

namespace anatomesh::report {

void write_png(const RgbImage& picture, const std::filesystem::path& path, bool force) {
  if (picture.width <= 0 || picture.height <= 0 ||
      picture.rgb.size() != std::size_t(picture.width) * std::size_t(picture.height) * 3)
    throw ParameterError("cannot write an empty or inconsistent picture to '" + path.string() + "'");
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  if (ext != ".png")
    throw ParameterError("'" + path.string() + "': pictures are written as PNG (use a .png name)");

  vtkNew<vtkImageData> img;
  img->SetDimensions(picture.width, picture.height, 1);
  img->AllocateScalars(VTK_UNSIGNED_CHAR, 3);
  auto* dst = static_cast<unsigned char*>(img->GetScalarPointer());
  // VTK's row 0 is the bottom of the PNG: flip so that our row 0 is the top.
  const std::size_t row = std::size_t(picture.width) * 3;
  for (int y = 0; y < picture.height; ++y)
    std::memcpy(dst + std::size_t(picture.height - 1 - y) * row, picture.at(0, y), row);

  AtomicOutput out(path, force);
  vtkNew<vtkPNGWriter> writer;
  writer->SetInputData(img);
  writer->SetFileName(out.temp_path().string().c_str());
  writer->Write();
  if (writer->GetErrorCode() != 0)
    throw IoError("cannot write '" + path.string() + "' (VTK error code " +
                  std::to_string(writer->GetErrorCode()) + ")");
  out.commit();
}

} // namespace anatomesh::report
