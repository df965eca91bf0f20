#pragma once
/// \file
/// `Image<T>`: one contiguous buffer (x fastest, 64-bit offsets) plus its `ImageGeometry`.
/// `ImageView<T>` is the non-owning view algorithms take. `AnyImage` holds an image of any of
/// the supported pixel types (u8, i16, u16, i32, f32, f64), as read from a file.

#include "anatomesh/core/error.hpp"
#include "anatomesh/image/geometry.hpp"

#include <cstdint>
#include <span>
#include <string_view>
#include <type_traits>
#include <variant>
#include <vector>

namespace anatomesh {

enum class PixelType { u8, i16, u16, i32, f32, f64 };

/// "u8", "i16", "u16", "i32", "f32", "f64".
std::string_view pixel_type_name(PixelType t);
/// Parses a name as above (also "uint8", "int16", "uint16", "int32", "float", "double");
/// throws ParameterError naming `what` on anything else.
PixelType parse_pixel_type(std::string_view name, std::string_view what = "--pixel-type");
std::size_t pixel_type_size(PixelType t);

template <class T> constexpr PixelType pixel_type_of();
template <> constexpr PixelType pixel_type_of<std::uint8_t>() { return PixelType::u8; }
template <> constexpr PixelType pixel_type_of<std::int16_t>() { return PixelType::i16; }
template <> constexpr PixelType pixel_type_of<std::uint16_t>() { return PixelType::u16; }
template <> constexpr PixelType pixel_type_of<std::int32_t>() { return PixelType::i32; }
template <> constexpr PixelType pixel_type_of<float>() { return PixelType::f32; }
template <> constexpr PixelType pixel_type_of<double>() { return PixelType::f64; }

/// Non-owning view of an image buffer with its geometry.
template <class T> struct ImageView {
  T* data = nullptr;
  ImageGeometry geometry;

  std::int64_t size(int axis) const { return geometry.size[static_cast<std::size_t>(axis)]; }
  std::int64_t count() const { return geometry.voxel_count(); }
  T& operator()(std::int64_t i, std::int64_t j, std::int64_t k = 0, std::int64_t t = 0) const {
    return data[geometry.offset(i, j, k, t)];
  }
  T& operator[](std::int64_t n) const { return data[n]; }
  std::span<T> values() const { return {data, static_cast<std::size_t>(count())}; }
  operator ImageView<const T>() const { return {data, geometry}; }
};

template <class T> class Image {
public:
  using value_type = T;

  Image() = default;
  /// Allocates `geometry.voxel_count()` samples set to `fill`. Throws ParameterError when the
  /// geometry is invalid.
  explicit Image(const ImageGeometry& geometry, T fill = T{});

  const ImageGeometry& geometry() const { return geometry_; }
  /// Changes geometry without touching data; the voxel count must stay the same.
  void set_geometry(const ImageGeometry& g);

  std::int64_t size(int axis) const { return geometry_.size[static_cast<std::size_t>(axis)]; }
  std::int64_t count() const { return static_cast<std::int64_t>(data_.size()); }
  bool empty() const { return data_.empty(); }

  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  std::vector<T>& buffer() { return data_; }
  const std::vector<T>& buffer() const { return data_; }

  T& operator()(std::int64_t i, std::int64_t j, std::int64_t k = 0, std::int64_t t = 0) {
    return data_[static_cast<std::size_t>(geometry_.offset(i, j, k, t))];
  }
  const T& operator()(std::int64_t i, std::int64_t j, std::int64_t k = 0,
                      std::int64_t t = 0) const {
    return data_[static_cast<std::size_t>(geometry_.offset(i, j, k, t))];
  }
  T& operator[](std::int64_t n) { return data_[static_cast<std::size_t>(n)]; }
  const T& operator[](std::int64_t n) const { return data_[static_cast<std::size_t>(n)]; }

  ImageView<T> view() { return {data_.data(), geometry_}; }
  ImageView<const T> view() const { return {data_.data(), geometry_}; }
  ImageView<const T> cview() const { return {data_.data(), geometry_}; }

  /// Frame t of a 4D image as a 3D image (copy).
  Image<T> frame(std::int64_t t) const;

private:
  ImageGeometry geometry_;
  std::vector<T> data_;
};

using AnyImage = std::variant<Image<std::uint8_t>, Image<std::int16_t>, Image<std::uint16_t>,
                              Image<std::int32_t>, Image<float>, Image<double>>;

PixelType pixel_type(const AnyImage& img);
const ImageGeometry& geometry(const AnyImage& img);

/// Converts with rounding and clamping to the range of U (NaN → 0 for integer U).
template <class U, class T> Image<U> cast_image(const Image<T>& in);
/// Converts an image of any type to pixel type `t`.
AnyImage cast_image(const AnyImage& in, PixelType t);
/// Converts any image to float / double (a copy, or a move when already that type).
Image<float> to_float(const AnyImage& in);
Image<double> to_double(const AnyImage& in);

/// Summary statistics over finite samples; NaN and ±Inf are counted, not included.
struct ImageStats {
  double min = 0, max = 0, mean = 0, stddev = 0;
  std::int64_t finite = 0, nan = 0, inf = 0;
};
ImageStats image_stats(const AnyImage& img);

} // namespace anatomesh
