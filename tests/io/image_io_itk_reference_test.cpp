// ITK-only translation unit: the reference readers/writers of itk_reference.hpp (no anatomesh
// Eigen headers may be included here; see itk_reference.hpp).
#include "itk_reference.hpp"

#include <itkGDCMImageIO.h>
#include <itkGDCMImageIOFactory.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageFileWriter.h>
#include <itkImageIOFactory.h>
#include <itkImageSeriesReader.h>
#include <itkMetaImageIOFactory.h>
#include <itkNiftiImageIOFactory.h>
#include <itkNrrdImageIOFactory.h>
#include <itkPNGImageIOFactory.h>
#include <itkRGBPixel.h>
#include <itkTIFFImageIOFactory.h>
#include <itkVector.h>

#include <mutex>
#include <stdexcept>

namespace anatomesh::test {
namespace {

void register_once() {
  static std::once_flag once;
  std::call_once(once, [] {
    itk::NiftiImageIOFactory::RegisterOneFactory();
    itk::NrrdImageIOFactory::RegisterOneFactory();
    itk::MetaImageIOFactory::RegisterOneFactory();
    itk::PNGImageIOFactory::RegisterOneFactory();
    itk::TIFFImageIOFactory::RegisterOneFactory();
    itk::GDCMImageIOFactory::RegisterOneFactory();
  });
}

template <unsigned D> RefImage from_itk(const itk::Image<double, D>* im) {
  RefImage r;
  r.dimension = static_cast<int>(D);
  const auto region = im->GetLargestPossibleRegion();
  std::size_t n = 1;
  for (unsigned a = 0; a < D; ++a) {
    r.size[a] = static_cast<std::int64_t>(region.GetSize(a));
    r.spacing[a] = im->GetSpacing()[a];
    r.origin[a] = im->GetOrigin()[a];
    n *= region.GetSize(a);
  }
  for (unsigned a = 0; a < D && a < 3; ++a)
    for (unsigned b = 0; b < D && b < 3; ++b) r.direction[a * 3 + b] = im->GetDirection()(a, b);
  r.values.assign(im->GetBufferPointer(), im->GetBufferPointer() + n);
  return r;
}

template <unsigned D> RefImage read_dim(const std::string& file) {
  auto reader = itk::ImageFileReader<itk::Image<double, D>>::New();
  reader->SetFileName(file);
  reader->Update();
  return from_itk<D>(reader->GetOutput());
}

template <class P>
void write_typed(const std::string& file, const std::array<std::int64_t, 3>& size, unsigned dim,
                 const std::vector<double>& values, unsigned comps) {
  auto fill = [&](auto image) {
    using I = typename decltype(image)::ObjectType;
    typename I::RegionType region;
    for (unsigned a = 0; a < I::ImageDimension; ++a)
      region.SetSize(a, static_cast<itk::SizeValueType>(size[a]));
    image->SetRegions(region);
    image->Allocate();
    auto* p = image->GetBufferPointer();
    const std::size_t n = region.GetNumberOfPixels();
    for (std::size_t i = 0; i < n; ++i) {
      if constexpr (std::is_arithmetic_v<P>)
        p[i] = static_cast<P>(values[i]);
      else
        for (unsigned c = 0; c < comps; ++c)
          p[i][c] = static_cast<typename P::ValueType>(values[i * comps + c]);
    }
    auto w = itk::ImageFileWriter<I>::New();
    w->SetFileName(file);
    w->SetInput(image);
    w->Update();
  };
  if (dim == 2)
    fill(itk::Image<P, 2>::New());
  else
    fill(itk::Image<P, 3>::New());
}

} // namespace

RefImage itk_reference_read(const std::string& file) {
  register_once();
  auto io = itk::ImageIOFactory::CreateImageIO(file.c_str(), itk::IOFileModeEnum::ReadMode);
  if (!io) throw std::runtime_error("ITK cannot read " + file);
  io->SetFileName(file);
  io->ReadImageInformation();
  RefImage r;
  switch (io->GetNumberOfDimensions()) {
  case 2: r = read_dim<2>(file); break;
  case 3: r = read_dim<3>(file); break;
  case 4: r = read_dim<4>(file); break;
  default: throw std::runtime_error("unexpected dimension in " + file);
  }
  r.component = itk::ImageIOBase::GetComponentTypeAsString(io->GetComponentType());
  r.components = static_cast<int>(io->GetNumberOfComponents());
  return r;
}

std::vector<std::string> itk_reference_series_files(const std::string& dir) {
  register_once();
  auto names = itk::GDCMSeriesFileNames::New();
  names->SetDirectory(dir);
  const auto uids = names->GetSeriesUIDs();
  if (uids.empty()) return {};
  return names->GetFileNames(uids.front());
}

RefImage itk_reference_read_series(const std::vector<std::string>& files) {
  register_once();
  auto reader = itk::ImageSeriesReader<itk::Image<double, 3>>::New();
  reader->SetImageIO(itk::GDCMImageIO::New());
  reader->SetFileNames(files);
  reader->Update();
  return from_itk<3>(reader->GetOutput());
}

void itk_reference_write(const std::string& file, const std::string& kind,
                         const std::array<std::int64_t, 3>& size, const std::vector<double>& values) {
  register_once();
  if (kind == "i8") write_typed<signed char>(file, size, 3, values, 1);
  else if (kind == "u32") write_typed<unsigned int>(file, size, 3, values, 1);
  else if (kind == "rgb8") write_typed<itk::RGBPixel<unsigned char>>(file, size, 2, values, 3);
  else if (kind == "vec3f") write_typed<itk::Vector<float, 3>>(file, size, 3, values, 3);
  else throw std::runtime_error("unknown kind " + kind);
}

} // namespace anatomesh::test
