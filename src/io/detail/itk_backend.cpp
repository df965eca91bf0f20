// The only translation unit of the image I/O that includes ITK (see itk_backend.hpp for why it
// must not include anatomesh's Eigen-based headers).

#include "itk_backend.hpp"

#include "anatomesh/core/error.hpp"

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
#include <itkOutputWindow.h>
#include <itkPNGImageIOFactory.h>
#include <itkTIFFImageIOFactory.h>
#include <nifti1_io.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstring>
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

/// ITK's output window (warnings and debug text of itk::Object and the IO classes), replaced so
/// that nothing reaches the terminal: the text is kept for StderrCapture, which reports it.
class QuietOutputWindow final : public itk::OutputWindow {
public:
  using Self = QuietOutputWindow;
  using Superclass = itk::OutputWindow;
  using Pointer = itk::SmartPointer<Self>;
  itkTypeMacro(QuietOutputWindow, OutputWindow);
  static Pointer New() {
    Pointer p = new Self;
    p->UnRegister();
    return p;
  }
  void DisplayText(const char* text) override {
    std::lock_guard<std::mutex> lock(text_mutex());
    if (text && held().size() < 65536) held() += text, held() += '\n';
  }
  /// The text shown since the last call, and cleared.
  static std::string take() {
    std::lock_guard<std::mutex> lock(text_mutex());
    std::string out;
    out.swap(held());
    return out;
  }

private:
  static std::mutex& text_mutex() {
    static std::mutex m;
    return m;
  }
  static std::string& held() {
    static std::string s;
    return s;
  }
};

/// Holds back everything the format libraries inside ITK print while a file is read or written
/// (MetaIO's parse errors on std::cerr, GDCM's multi-line dumps, niftilib's and libtiff's
/// fprintf(stderr) lines, ITK's output window): std::cerr's buffer is swapped for a string and
/// file descriptor 2 is pointed at an unnamed temporary file, both restored on destruction. One
/// at a time (both are process-wide): a recursive mutex serialises the captures of all threads.
/// `first()` is the most useful line printed, for an error message.
class StderrCapture {
public:
  StderrCapture() : lock_(mutex()) {
    std::cerr.flush();
    std::fflush(stderr);
    QuietOutputWindow::take();
    old_buf_ = std::cerr.rdbuf(buf_.rdbuf());
    tmp_ = std::tmpfile();
    saved_fd_ = tmp_ ? ::dup(2) : -1;
    if (saved_fd_ >= 0 && ::dup2(::fileno(tmp_), 2) < 0) {
      ::close(saved_fd_);
      saved_fd_ = -1;
    }
  }
  ~StderrCapture() {
    std::fflush(stderr);
    std::cerr.rdbuf(old_buf_);
    if (saved_fd_ >= 0) {
      ::dup2(saved_fd_, 2);
      ::close(saved_fd_);
    }
    if (tmp_) std::fclose(tmp_);
  }
  StderrCapture(const StderrCapture&) = delete;
  StderrCapture& operator=(const StderrCapture&) = delete;

  /// Everything printed so far (at most 64 KiB of each source).
  std::string text() {
    std::fflush(stderr);
    std::string all = buf_.str().substr(0, 65536);
    all += '\n';
    all += window_ += QuietOutputWindow::take();
    if (tmp_) {
      std::string fd_text(65536, '\0');
      const ssize_t n = ::pread(::fileno(tmp_), fd_text.data(), fd_text.size(), 0);
      fd_text.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
      all += '\n' + fd_text;
    }
    return all;
  }
  /// The first line that says something: source locations and function signatures of GDCM's
  /// and ITK's dumps ("In /build/.../gdcmReader.cxx, line 123, function ...") and "Error:" /
  /// "Warning:" prefixes are skipped; at most 200 characters; "" when nothing was printed.
  std::string first() {
    for (std::string l : lines_of(text())) {
      bool location = l.rfind("function ", 0) == 0;
      for (const char* ext : {".cxx", ".cpp", ".txx", ".hxx", ".h:", ".h,", ".c:", ".c,"})
        location = location || l.find(ext) != std::string::npos;
      if (location) continue;
      for (const char* p : {"Error:", "ERROR:", "Warning:", "WARNING:", "** ERROR", "**"})
        if (l.rfind(p, 0) == 0) l = l.substr(std::strlen(p));
      l.erase(0, l.find_first_not_of(" \t:"));
      if (l.empty()) continue;
      for (auto& c : l)
        if (static_cast<unsigned char>(c) < 32) c = ' ';
      if (l.size() > 200) l = l.substr(0, 200) + "...";
      return l;
    }
    return {};
  }

private:
  static std::recursive_mutex& mutex() {
    static std::recursive_mutex m;
    return m;
  }
  std::lock_guard<std::recursive_mutex> lock_;
  std::ostringstream buf_;
  std::streambuf* old_buf_ = nullptr;
  std::FILE* tmp_ = nullptr;
  int saved_fd_ = -1;
  std::string window_;
};

/// The message of a failed read or write: ITK's line, and what the format library printed
/// where it adds to it (one line in all).
std::string itk_message(const itk::ExceptionObject& e, StderrCapture& printed) {
  std::string m = first_line(e.GetDescription());
  if (m.size() > 300) m = m.substr(0, 300) + "...";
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
    itk::OutputWindow::SetInstance(QuietOutputWindow::New());
    nifti_set_debug_level(0);               // nor does niftilib ("** ERROR: ..." on stderr)
  });
}

void itk_read(const std::string& file, const std::function<void*(const RawHeader&)>& buffer_for,
              bool direct_gdcm) {
  register_image_io_factories();
  StderrCapture printed;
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
  StderrCapture printed;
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
  StderrCapture printed; // GDCM warns about every file it cannot parse
  try {
    auto names = itk::GDCMSeriesFileNames::New();
    names->SetUseSeriesDetails(false);
    names->SetDirectory(dir);
    for (const auto& uid : names->GetSeriesUIDs()) out.emplace_back(uid, names->GetFileNames(uid));
  } catch (const itk::ExceptionObject& e) {
    throw FormatError("cannot read the DICOM folder '" + dir + "': " + itk_message(e, printed));
  }
  return out;
}

} // namespace anatomesh::detail
