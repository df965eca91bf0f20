// The only translation unit of the image I/O that includes ITK (see itk_backend.hpp for why it
// must not include anatomesh's Eigen-based headers).

#include "itk_backend.hpp"

#include "anatomesh/core/error.hpp"

#include <fcntl.h>
#include <itkGDCMImageIO.h>
#include <itkGDCMImageIOFactory.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkImageIOFactory.h>
#include <itkMetaDataObject.h>
#include <itkMetaImageIOFactory.h>
#include <itkNiftiImageIOFactory.h>
#include <itkNrrdImageIOFactory.h>
#include <itkPNGImageIOFactory.h>
#include <itkTIFFImageIOFactory.h>
#include <itk_zlib.h>
#include <nifti1_io.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <iostream>
#include <mutex>
#include <sstream>
#include <string_view>

namespace anatomesh::detail {
namespace {

std::once_flag g_once;

/// The non-empty lines of `text`, trimmed.
std::vector<std::string> lines_of(const std::string& text) {
  std::istringstream in(text);
  std::vector<std::string> out;
  std::string line;
  while (std::getline(in, line)) {
    line.erase(0, line.find_first_not_of(" \t\r"));
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t'))
      line.pop_back();
    if (!line.empty()) out.push_back(line);
  }
  return out;
}

/// One line for the user from an ITK exception's description: without ITK's "ITK ERROR:" /
/// "itk::ERROR:" prefix and the object's class and address ("NrrdImageIO(0x55…):"), and joined
/// with the next line where the first ends in a colon (NRRD's "Error reading X:" is followed by
/// the reason).
std::string first_line(const std::string& description) {
  const auto ls = lines_of(description);
  if (ls.empty()) return "ITK error";
  std::string_view v = ls[0];
  for (const std::string_view p : {"itk::ERROR: ", "ITK ERROR: ", "itk::ExceptionObject: "})
    if (v.substr(0, p.size()) == p) v.remove_prefix(p.size());
  // "ClassName(0x55d0c3a1b2c0): "
  if (const auto open = v.find("(0x"); open != std::string_view::npos && open > 0) {
    const bool name =
        std::all_of(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(open),
                    [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; });
    std::size_t k = open + 3;
    while (k < v.size() && std::isxdigit(static_cast<unsigned char>(v[k])))
      ++k;
    if (name && k > open + 3 && v.substr(k, 3) == "): ") v.remove_prefix(k + 3);
  }
  std::string out(v.empty() ? std::string_view(ls[0]) : v);
  for (std::size_t k = 1; k < ls.size() && !out.empty() && out.back() == ':'; ++k)
    out += " " + ls[k];
  while (!out.empty() && out.back() == ':')
    out.pop_back();
  return out;
}

/// Holds back what the format libraries inside ITK print on std::cerr (MetaIO's parse errors,
/// for one) while a file is read or written: the library never prints. `first()` is the first
/// line printed, for an error message. One at a time (std::cerr is process-wide).
class CerrCapture {
public:
  CerrCapture() : lock_(mutex()), old_(std::cerr.rdbuf(buf_.rdbuf())) {}
  ~CerrCapture() { std::cerr.rdbuf(old_); }
  CerrCapture(const CerrCapture&) = delete;
  CerrCapture& operator=(const CerrCapture&) = delete;
  /// The first line printed, or "".
  std::string first() const {
    const auto ls = lines_of(buf_.str());
    return ls.empty() ? std::string() : ls[0];
  }

private:
  static std::mutex& mutex() {
    static std::mutex m;
    return m;
  }
  std::lock_guard<std::mutex> lock_;
  std::ostringstream buf_;
  std::streambuf* old_;
};

/// The message of a failed read or write: ITK's line, and what the format library printed
/// where it adds to it.
std::string itk_message(const itk::ExceptionObject& e, const CerrCapture& printed) {
  std::string m = first_line(e.GetDescription());
  const std::string extra = printed.first();
  if (!extra.empty() && m.find(extra) == std::string::npos) m += " (" + extra + ")";
  return m;
}

RawComponent raw_component(itk::IOComponentEnum c, std::size_t size) {
  using C = itk::IOComponentEnum;
  switch (c) {
  case C::UCHAR: return RawComponent::u8;
  case C::CHAR: return RawComponent::i8;
  case C::USHORT: return RawComponent::u16;
  case C::SHORT: return RawComponent::i16;
  case C::UINT: return RawComponent::u32;
  case C::INT: return RawComponent::i32;
  case C::ULONG:
  case C::ULONGLONG: return size == 8 ? RawComponent::u64 : RawComponent::u32;
  case C::LONG:
  case C::LONGLONG: return size == 8 ? RawComponent::i64 : RawComponent::i32;
  case C::FLOAT: return RawComponent::f32;
  case C::DOUBLE: return RawComponent::f64;
  case C::LDOUBLE: return RawComponent::f80;
  default: return RawComponent::unknown;
  }
}

template <class T, unsigned D>
void write_typed(const std::string& file, const RawGeometry& g, const void* data, bool compress) {
  using I = itk::Image<T, D>;
  auto out = I::New();
  typename I::RegionType region;
  typename I::SpacingType sp;
  typename I::PointType org;
  typename I::DirectionType dir;
  itk::SizeValueType n = 1;
  for (unsigned a = 0; a < D; ++a) {
    region.SetSize(a, static_cast<itk::SizeValueType>(g.size[a]));
    n *= static_cast<itk::SizeValueType>(g.size[a]);
    sp[a] = g.spacing[a];
    org[a] = g.origin[a];
    for (unsigned b = 0; b < D; ++b)
      dir(a, b) = (a < 3 && b < 3) ? g.direction[a * 3 + b] : (a == b ? 1.0 : 0.0);
  }
  out->SetRegions(region);
  out->SetSpacing(sp);
  out->SetOrigin(org);
  out->SetDirection(dir);
  // Borrow the caller's buffer: the writer only reads it.
  out->GetPixelContainer()->SetImportPointer(static_cast<T*>(const_cast<void*>(data)), n, false);
  auto w = itk::ImageFileWriter<I>::New();
  w->SetFileName(file);
  w->SetInput(out);
  w->SetUseCompression(compress);
  w->Update();
}

template <class T>
void write_dim(const std::string& file, const RawGeometry& g, const void* data, bool compress) {
  switch (g.dimension) {
  case 2: write_typed<T, 2>(file, g, data, compress); return;
  case 3: write_typed<T, 3>(file, g, data, compress); return;
  case 4: write_typed<T, 4>(file, g, data, compress); return;
  default: throw ParameterError("dimension must be 2, 3 or 4");
  }
}

const char* kDicomTags[] = {"0020|0032", "0020|0037", "0018|0050", "0018|0088", "0028|1052",
                            "0028|1053", "0020|000e", "0002|0010", "0028|0030", "0020|0013",
                            "0008|0060"};

} // namespace

void register_image_io_factories() {
  std::call_once(g_once, [] {
    itk::NiftiImageIOFactory::RegisterOneFactory();
    itk::NrrdImageIOFactory::RegisterOneFactory();
    itk::MetaImageIOFactory::RegisterOneFactory();
    itk::PNGImageIOFactory::RegisterOneFactory();
    itk::TIFFImageIOFactory::RegisterOneFactory();
    itk::GDCMImageIOFactory::RegisterOneFactory();
    itk::Object::GlobalWarningDisplayOff(); // the library never prints
    nifti_set_debug_level(0);               // nor does niftilib ("** ERROR: ..." on stderr)
  });
}

void itk_read(const std::string& file, const std::function<void*(const RawHeader&)>& buffer_for,
              bool direct_gdcm) {
  register_image_io_factories();
  CerrCapture printed;
  try {
    itk::ImageIOBase::Pointer io;
    if (direct_gdcm)
      io = itk::GDCMImageIO::New();
    else
      io = itk::ImageIOFactory::CreateImageIO(file.c_str(), itk::IOFileModeEnum::ReadMode);
    RawHeader h;
    if (!io) {
      buffer_for(h);
      return;
    }
    h.io_class = io->GetNameOfClass();
    io->SetFileName(file);
    io->ReadImageInformation();
    h.component = raw_component(io->GetComponentType(), io->GetComponentSize());
    h.component_size = static_cast<int>(io->GetComponentSize());
    h.components = static_cast<int>(io->GetNumberOfComponents());
    const auto pt = io->GetPixelType();
    h.kind = pt == itk::IOPixelEnum::SCALAR ? RawPixelKind::scalar
             : pt == itk::IOPixelEnum::RGB  ? RawPixelKind::rgb
             : pt == itk::IOPixelEnum::RGBA ? RawPixelKind::rgba
                                            : RawPixelKind::other;
    h.kind_name = itk::ImageIOBase::GetPixelTypeAsString(pt);
    unsigned nd = io->GetNumberOfDimensions();
    h.itk_dimensions = static_cast<int>(nd);
    while (nd > 4 && io->GetDimensions(nd - 1) == 1) --nd;
    h.geometry.dimension = static_cast<int>(nd);
    for (unsigned a = 0; a < nd && a < 4; ++a) {
      h.geometry.size[a] = static_cast<std::int64_t>(io->GetDimensions(a));
      h.geometry.spacing[a] = io->GetSpacing(a);
      h.geometry.origin[a] = io->GetOrigin(a);
    }
    const unsigned ns = nd < 3 ? nd : 3;
    for (unsigned c = 0; c < ns; ++c) {
      const std::vector<double> d = io->GetDirection(c);
      for (unsigned r = 0; r < ns && r < d.size(); ++r) h.geometry.direction[r * 3 + c] = d[r];
    }
    if (h.io_class == "GDCMImageIO") {
      const auto& dict = io->GetMetaDataDictionary();
      for (const char* tag : kDicomTags) {
        std::string v;
        if (itk::ExposeMetaData<std::string>(dict, tag, v)) h.tags[tag] = v;
      }
    }
    void* buffer = buffer_for(h);
    if (!buffer) return;
    itk::ImageIORegion region(io->GetNumberOfDimensions());
    for (unsigned a = 0; a < io->GetNumberOfDimensions(); ++a) {
      region.SetIndex(a, 0);
      region.SetSize(a, io->GetDimensions(a));
    }
    io->SetIORegion(region);
    io->Read(buffer);
  } catch (const itk::ExceptionObject& e) {
    throw FormatError("cannot read '" + file + "': " + itk_message(e, printed));
  }
}

void itk_write(const std::string& file, const std::string& shown_name, const RawGeometry& g,
               RawComponent component, const void* data, bool compress) {
  register_image_io_factories();
  CerrCapture printed;
  try {
    switch (component) {
    case RawComponent::u8: write_dim<std::uint8_t>(file, g, data, compress); return;
    case RawComponent::i16: write_dim<std::int16_t>(file, g, data, compress); return;
    case RawComponent::u16: write_dim<std::uint16_t>(file, g, data, compress); return;
    case RawComponent::i32: write_dim<std::int32_t>(file, g, data, compress); return;
    case RawComponent::f32: write_dim<float>(file, g, data, compress); return;
    case RawComponent::f64: write_dim<double>(file, g, data, compress); return;
    default: throw ParameterError("cannot write '" + shown_name + "': unsupported pixel type");
    }
  } catch (const itk::ExceptionObject& e) {
    throw IoError("cannot write '" + shown_name + "': " + itk_message(e, printed));
  }
}

std::vector<std::pair<std::string, std::vector<std::string>>> itk_dicom_series(const std::string& dir) {
  register_image_io_factories();
  std::vector<std::pair<std::string, std::vector<std::string>>> out;
  try {
    auto names = itk::GDCMSeriesFileNames::New();
    names->SetUseSeriesDetails(false);
    names->SetDirectory(dir);
    for (const auto& uid : names->GetSeriesUIDs()) out.emplace_back(uid, names->GetFileNames(uid));
  } catch (const itk::ExceptionObject& e) {
    throw FormatError("cannot read the DICOM folder '" + dir + "': " + first_line(e.GetDescription()));
  }
  return out;
}

std::string gz_prefix(const std::string& file, std::size_t n) {
  gzFile f = gzopen(file.c_str(), "rb");
  if (!f) return {};
  std::string out(n, '\0');
  const int got = gzread(f, out.data(), static_cast<unsigned>(n));
  gzclose(f);
  out.resize(got > 0 ? static_cast<std::size_t>(got) : 0);
  return out;
}

bool gz_holds(const std::string& file, std::uint64_t need, std::uint64_t offset) {
  {
    std::ifstream in(file, std::ios::binary | std::ios::ate);
    const auto size = static_cast<std::int64_t>(in.tellg());
    if (size >= 18) {
      in.seekg(size - 4);
      unsigned char b[4] = {};
      in.read(reinterpret_cast<char*>(b), 4);
      const std::uint32_t isize = b[0] | (b[1] << 8) | (b[2] << 16) | (static_cast<std::uint32_t>(b[3]) << 24);
      if (isize == static_cast<std::uint32_t>(need & 0xffffffffu)) return true;
    }
  }
  gzFile f = nullptr;
  if (offset == 0) {
    f = gzopen(file.c_str(), "rb");
  } else { // zlib reads from the descriptor's position (and closes it with gzclose)
    const int fd = ::open(file.c_str(), O_RDONLY);
    if (fd < 0) return false;
    if (::lseek(fd, static_cast<off_t>(offset), SEEK_SET) < 0 || !(f = gzdopen(fd, "rb"))) {
      ::close(fd);
      return false;
    }
  }
  if (!f) return false;
  std::vector<char> buf(1 << 20);
  std::uint64_t total = 0;
  int got = 0;
  while ((got = gzread(f, buf.data(), static_cast<unsigned>(buf.size()))) > 0) total += static_cast<std::uint64_t>(got);
  int err = Z_OK;
  gzerror(f, &err);
  gzclose(f);
  return got == 0 && (err == Z_OK || err == Z_STREAM_END) && total >= need;
}

bool gz_stream(const std::string& file, std::uint64_t offset, std::uint64_t n,
               const std::function<void(const char*, std::size_t)>& sink) {
  gzFile f = gzopen(file.c_str(), "rb");
  if (!f) return false;
  std::vector<char> buf(1 << 20);
  std::uint64_t pos = 0;
  const std::uint64_t end = offset + n;
  while (pos < end) {
    const int got = gzread(f, buf.data(), static_cast<unsigned>(buf.size()));
    if (got <= 0) break;
    const std::uint64_t b = pos, e = pos + static_cast<std::uint64_t>(got);
    const std::uint64_t lo = std::max(b, offset), hi = std::min(e, end);
    if (lo < hi) sink(buf.data() + (lo - b), static_cast<std::size_t>(hi - lo));
    pos = e;
  }
  gzclose(f);
  return pos >= end;
}

} // namespace anatomesh::detail
