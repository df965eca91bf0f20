#pragma once
/// \file
/// Images whose samples stay in their file: `map_image` maps an uncompressed image file into
/// memory (read only) and hands out a view of its samples, so that a command that only reads the
/// samples (an iso-surface, a statistic) needs no volume-sized allocation and no copy. The pages
/// come straight from the operating system's file cache: on the machines measured in
/// docs/performance.md a fresh 512 MiB buffer costs 0.05 to 1 s to fault in (more than reading
/// the file into it), a mapping of the cached file about 10 ms.
///
/// Only files whose stored bytes are exactly the samples `read_image` would return are mapped;
/// anything else gives `std::nullopt` and is read with `read_image` as usual.

#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"

#include <cstddef>
#include <filesystem>
#include <optional>

namespace anatomesh {

/// A read-only file mapping holding one image's samples. Move-only; the views it hands out are
/// valid while it lives. The file must not be truncated meanwhile (the pages past the new end
/// would be gone: the process gets SIGBUS, as with any mapped file).
class MappedImage {
public:
  MappedImage() = default;
  MappedImage(MappedImage&& o) noexcept { swap(o); }
  MappedImage& operator=(MappedImage&& o) noexcept {
    MappedImage t(std::move(o));
    swap(t);
    return *this;
  }
  MappedImage(const MappedImage&) = delete;
  MappedImage& operator=(const MappedImage&) = delete;
  ~MappedImage();

  PixelType pixel_type() const { return type_; }
  const ImageGeometry& geometry() const { return geometry_; }
  /// The samples as T; throws ParameterError unless T is `pixel_type()`.
  template <class T> ImageView<const T> view() const {
    if (pixel_type_of<T>() != type_) throw ParameterError("MappedImage::view: wrong pixel type");
    return {reinterpret_cast<const T*>(samples_), geometry_};
  }

private:
  friend std::optional<MappedImage> map_image(const std::filesystem::path&, const ImageReadOptions&);
  void swap(MappedImage& o) noexcept;

  void* base_ = nullptr;
  std::size_t length_ = 0;
  const std::byte* samples_ = nullptr;
  ImageGeometry geometry_;
  PixelType type_ = PixelType::u8;
};

/// Maps `path` when `read_image(path, opt)` would return its stored bytes unchanged:
///  - .nii (NIfTI-1 or -2, not gzip) without intensity scaling;
///  - .mha with `ElementDataFile = LOCAL`, not compressed;
///  - .nrrd with attached data, `encoding: raw`, no byte or line skip;
/// in each case one scalar component of a type `AnyImage` holds (u8, i16, u16, i32, f32, f64),
/// in this machine's byte order, starting at an offset aligned for the type. Header and geometry
/// are read by the same readers as `read_image` (the same checks, the same geometry). Returns
/// std::nullopt for every other file (read it with `read_image`, which also gives the error of a
/// file it refuses); may throw what `read_image` throws for a file it would refuse.
std::optional<MappedImage> map_image(const std::filesystem::path& path,
                                     const ImageReadOptions& opt = {});

} // namespace anatomesh
