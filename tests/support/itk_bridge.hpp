#pragma once
/// Test-side conversion between anatomesh images and ITK images (geometry included), so that tests
/// and benchmarks can run ITK's filters as in-test references. The library itself never includes
/// ITK outside src/io.
#include "anatomesh/image/image.hpp"

#include <itkImage.h>

#include <algorithm>

namespace anatomesh::test {

template <class T, unsigned D = 3>
typename itk::Image<T, D>::Pointer to_itk(const Image<T>& in) {
  using I = itk::Image<T, D>;
  auto out = I::New();
  typename I::RegionType region;
  typename I::SpacingType sp;
  typename I::PointType org;
  typename I::DirectionType dir;
  const auto& g = in.geometry();
  for (unsigned a = 0; a < D; ++a) {
    region.SetSize(a, static_cast<itk::SizeValueType>(g.size[a]));
    sp[a] = a < 3 ? g.spacing[static_cast<int>(a)] : g.time_step;
    org[a] = a < 3 ? g.origin[static_cast<int>(a)] : g.time_origin;
    for (unsigned b = 0; b < D; ++b)
      dir(a, b) = (a < 3 && b < 3) ? g.direction(static_cast<int>(a), static_cast<int>(b))
                                   : (a == b ? 1.0 : 0.0);
  }
  out->SetRegions(region);
  out->SetSpacing(sp);
  out->SetOrigin(org);
  out->SetDirection(dir);
  out->Allocate();
  std::copy(in.data(), in.data() + in.count(), out->GetBufferPointer());
  return out;
}

template <class T, unsigned D>
Image<T> from_itk(const itk::Image<T, D>* in) {
  ImageGeometry g;
  g.dimension = static_cast<int>(D);
  const auto region = in->GetLargestPossibleRegion();
  for (unsigned a = 0; a < D; ++a) {
    g.size[a] = static_cast<std::int64_t>(region.GetSize(a));
    if (a < 3) {
      g.spacing[static_cast<int>(a)] = in->GetSpacing()[a];
      g.origin[static_cast<int>(a)] = in->GetOrigin()[a];
    } else {
      g.time_step = in->GetSpacing()[a];
      g.time_origin = in->GetOrigin()[a];
    }
  }
  for (unsigned a = 0; a < std::min(D, 3u); ++a)
    for (unsigned b = 0; b < std::min(D, 3u); ++b)
      g.direction(static_cast<int>(a), static_cast<int>(b)) = in->GetDirection()(a, b);
  Image<T> out(g);
  std::copy(in->GetBufferPointer(), in->GetBufferPointer() + out.count(), out.data());
  return out;
}

} // namespace anatomesh::test
