// ITK-only translation unit for itk_geometry_ref.hpp.
#include "itk_geometry_ref.hpp"

#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkMetaImageIOFactory.h>
#include <itkNiftiImageIOFactory.h>
#include <itkNrrdImageIOFactory.h>

#include <algorithm>
#include <mutex>

namespace anatomesh::test {

ItkGeometry itk_read_geometry(const std::string& file) {
  static std::once_flag once;
  std::call_once(once, [] {
    itk::NiftiImageIOFactory::RegisterOneFactory();
    itk::NrrdImageIOFactory::RegisterOneFactory();
    itk::MetaImageIOFactory::RegisterOneFactory();
  });
  using I = itk::Image<double, 3>;
  auto reader = itk::ImageFileReader<I>::New();
  reader->SetFileName(file);
  reader->Update();
  const I* im = reader->GetOutput();
  ItkGeometry g;
  const auto sz = im->GetLargestPossibleRegion().GetSize();
  for (unsigned a = 0; a < 3; ++a) {
    g.size[a] = std::int64_t(sz[a]);
    g.spacing[a] = im->GetSpacing()[a];
    g.origin[a] = im->GetOrigin()[a];
    for (unsigned b = 0; b < 3; ++b) g.direction[a * 3 + b] = im->GetDirection()(a, b);
  }
  const double* p = im->GetBufferPointer();
  const std::size_t n = im->GetLargestPossibleRegion().GetNumberOfPixels();
  double sum = 0;
  g.min = p[0];
  g.max = p[0];
  for (std::size_t i = 0; i < n; ++i) {
    g.min = std::min(g.min, p[i]);
    g.max = std::max(g.max, p[i]);
    sum += p[i];
  }
  g.mean = sum / double(n);
  return g;
}

} // namespace anatomesh::test
