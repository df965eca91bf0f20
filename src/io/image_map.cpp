// map_image: an uncompressed NIfTI, MetaImage or NRRD file mapped read-only, its samples used in
// place (image_map.hpp). The headers go through the readers read_image uses: NIfTI through
// detail/nifti.cpp, MetaImage and NRRD through the header checks of detail/meta_nrrd_check.cpp
// (where the data lie, how they are coded) and ITK's header reading (geometry and pixel type,
// exactly as read_with_itk takes them). Whatever is not plainly the stored samples in this
// machine's byte order is left to read_image.

#include "anatomesh/io/image_map.hpp"

#include "anatomesh/core/error.hpp"
#include "detail/image_io_detail.hpp"
#include "detail/meta_nrrd_check.hpp"
#include "detail/nifti.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <string>
#include <string_view>

namespace fs = std::filesystem;

namespace anatomesh {
namespace {

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool ends_with(const std::string& s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string quoted(const fs::path& p) { return "'" + p.string() + "'"; }

/// An open file descriptor, closed on scope exit.
struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

/// Up to `n` bytes from the start of the file.
std::string prefix(int fd, std::size_t n) {
  std::string s(n, '\0');
  std::size_t got = 0;
  while (got < n) {
    const ssize_t k = ::pread(fd, s.data() + got, n - got, static_cast<off_t>(got));
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) break;
    got += static_cast<std::size_t>(k);
  }
  s.resize(got);
  return s;
}

std::optional<PixelType> pixel_of(detail::RawComponent c) {
  using detail::RawComponent;
  switch (c) {
  case RawComponent::u8: return PixelType::u8;
  case RawComponent::i16: return PixelType::i16;
  case RawComponent::u16: return PixelType::u16;
  case RawComponent::i32: return PixelType::i32;
  case RawComponent::f32: return PixelType::f32;
  case RawComponent::f64: return PixelType::f64;
  default: return std::nullopt;
  }
}

std::optional<PixelType> pixel_of(detail::NiftiSample s) {
  using detail::NiftiSample;
  switch (s) {
  case NiftiSample::u8: return PixelType::u8;
  case NiftiSample::i16: return PixelType::i16;
  case NiftiSample::u16: return PixelType::u16;
  case NiftiSample::i32: return PixelType::i32;
  case NiftiSample::f32: return PixelType::f32;
  case NiftiSample::f64: return PixelType::f64;
  default: return std::nullopt;
  }
}

/// Where the samples are and what they are.
struct Layout {
  std::uint64_t offset = 0;
  PixelType type = PixelType::u8;
  ImageGeometry geometry;
};

std::optional<Layout> nifti_layout(int fd, std::uint64_t size, const fs::path& path,
                                   const ImageReadOptions& opt) {
  const std::string head = prefix(fd, detail::nifti2_header_bytes + 4);
  if (head.size() >= 2 && static_cast<unsigned char>(head[0]) == 0x1f &&
      static_cast<unsigned char>(head[1]) == 0x8b)
    return std::nullopt; // gzip despite the name: read_image inflates it
  const auto bytes = std::as_bytes(std::span<const char>(head.data(), head.size()));
  const detail::NiftiHeader h = detail::parse_nifti_header(bytes, size, path.string(), opt);
  const auto type = pixel_of(h.sample);
  if (!type || h.swapped || h.scaling.applied) return std::nullopt;
  if (h.data_bytes != h.voxels * pixel_type_size(*type) || h.data_offset + h.data_bytes > size)
    return std::nullopt;
  return Layout{h.data_offset, *type, h.geometry};
}

/// True when a MetaImage or NRRD header (its first `n` bytes) says the data are big-endian.
bool big_endian_header(std::string_view header, bool nrrd) {
  std::size_t pos = 0;
  while (pos < header.size()) {
    std::size_t end = header.find('\n', pos);
    if (end == std::string_view::npos) end = header.size();
    const std::string line(header.substr(pos, end - pos));
    pos = end + 1;
    const auto sep = line.find(nrrd ? ':' : '=');
    if (sep == std::string::npos) continue;
    auto trim = [](std::string s) {
      s.erase(0, s.find_first_not_of(" \t\r"));
      s.erase(s.find_last_not_of(" \t\r") + 1);
      return lower(s);
    };
    const std::string key = trim(line.substr(0, sep)), val = trim(line.substr(sep + 1));
    if (nrrd && key == "endian" && val == "big") return true;
    if (!nrrd && (key == "binarydatabyteordermsb" || key == "elementbyteordermsb") && val == "true")
      return true;
  }
  return false;
}

std::optional<Layout> meta_nrrd_layout(int fd, std::uint64_t size, const fs::path& path,
                                       const ImageReadOptions& opt, bool nrrd) {
  // A 64 KiB prefix holds any ordinary header; when it does not, read_image decides.
  const std::string head = prefix(fd, 64u << 10);
  detail::HeaderEnv env;
  env.size_of = [](const std::string&) -> std::optional<std::uint64_t> { return std::nullopt; };
  env.allow_external_data = opt.allow_external_data;
  detail::CheckedHeader h;
  try {
    h = nrrd ? detail::parse_nrrd_header(head, size, quoted(path), env)
             : detail::parse_metaimage_header(head, size, quoted(path), env);
  } catch (const Error&) {
    return std::nullopt; // a header longer than the prefix, or a refusal read_image reports
  }
  if (h.coding != detail::DataCoding::raw || h.channels != 1 || h.pieces.size() != 1)
    return std::nullopt;
  const detail::DataPiece& p = h.pieces.front();
  if (!p.name.empty() || p.line_skip != 0 || p.skip != 0 || p.bytes != h.data_bytes)
    return std::nullopt;
  const std::uint64_t offset = p.at_end ? size - std::min(size, p.bytes) : p.offset;
  if (offset > head.size() || offset + p.bytes > size) return std::nullopt;
  if (big_endian_header(std::string_view(head).substr(0, static_cast<std::size_t>(offset)), nrrd))
    return std::nullopt;
  // Geometry and pixel type as read_with_itk takes them from ITK's header.
  detail::RawHeader rh;
  detail::itk_read(path.string(), [&](const detail::RawHeader& r) -> void* {
    rh = r;
    return nullptr;
  });
  if (rh.io_class != (nrrd ? "NrrdImageIO" : "MetaImageIO") || rh.components != 1 ||
      rh.kind != detail::RawPixelKind::scalar)
    return std::nullopt;
  const auto type = pixel_of(rh.component);
  if (!type || static_cast<std::size_t>(rh.component_size) != pixel_type_size(*type)) return std::nullopt;
  Layout l{offset, *type, detail::to_geometry(rh.geometry, path)};
  if (static_cast<std::uint64_t>(l.geometry.voxel_count()) * pixel_type_size(*type) != p.bytes)
    return std::nullopt;
  return l;
}

} // namespace

MappedImage::~MappedImage() {
  if (base_) ::munmap(base_, length_);
}

void MappedImage::swap(MappedImage& o) noexcept {
  std::swap(base_, o.base_);
  std::swap(length_, o.length_);
  std::swap(samples_, o.samples_);
  std::swap(geometry_, o.geometry_);
  std::swap(type_, o.type_);
}

std::optional<MappedImage> map_image(const fs::path& path, const ImageReadOptions& opt) {
  if constexpr (std::endian::native != std::endian::little) return std::nullopt;
  const std::string name = lower(path.filename().string());
  const bool nifti = ends_with(name, ".nii"), meta = ends_with(name, ".mha"),
             nrrd = ends_with(name, ".nrrd");
  if (!nifti && !meta && !nrrd) return std::nullopt;
  Fd f{::open(path.c_str(), O_RDONLY | O_CLOEXEC)};
  if (f.fd < 0) return std::nullopt; // read_image names the reason
  struct stat st {};
  if (::fstat(f.fd, &st) != 0 || !S_ISREG(st.st_mode) || st.st_size <= 0) return std::nullopt;
  const auto size = static_cast<std::uint64_t>(st.st_size);
  const std::optional<Layout> l =
      nifti ? nifti_layout(f.fd, size, path, opt) : meta_nrrd_layout(f.fd, size, path, opt, nrrd);
  if (!l || l->offset % pixel_type_size(l->type) != 0) return std::nullopt;
  // MAP_POPULATE: the page-table entries of the cached file are made in one call, not one
  // fault per page on first access.
  void* base = ::mmap(nullptr, static_cast<std::size_t>(size), PROT_READ, MAP_PRIVATE | MAP_POPULATE,
                      f.fd, 0);
  if (base == MAP_FAILED) return std::nullopt;
  MappedImage m;
  m.base_ = base;
  m.length_ = static_cast<std::size_t>(size);
  m.samples_ = static_cast<const std::byte*>(base) + l->offset;
  m.geometry_ = l->geometry;
  m.type_ = l->type;
  return m;
}

} // namespace anatomesh
