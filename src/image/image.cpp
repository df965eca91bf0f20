#include "anatomesh/image/image.hpp"

#include "anatomesh/core/memory.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace anatomesh {

std::string_view pixel_type_name(PixelType t) {
  switch (t) {
  case PixelType::u8: return "u8";
  case PixelType::i16: return "i16";
  case PixelType::u16: return "u16";
  case PixelType::i32: return "i32";
  case PixelType::f32: return "f32";
  case PixelType::f64: return "f64";
  }
  return "?";
}

PixelType parse_pixel_type(std::string_view n, std::string_view what) {
  if (n == "u8" || n == "uint8" || n == "uchar") return PixelType::u8;
  if (n == "i16" || n == "int16" || n == "short") return PixelType::i16;
  if (n == "u16" || n == "uint16" || n == "ushort") return PixelType::u16;
  if (n == "i32" || n == "int32" || n == "int") return PixelType::i32;
  if (n == "f32" || n == "float" || n == "float32") return PixelType::f32;
  if (n == "f64" || n == "double" || n == "float64") return PixelType::f64;
  throw ParameterError(std::string(what) + ": unknown pixel type '" + std::string(n) +
                       "' (allowed: u8, i16, u16, i32, f32, f64)");
}

std::size_t pixel_type_size(PixelType t) {
  switch (t) {
  case PixelType::u8: return 1;
  case PixelType::i16:
  case PixelType::u16: return 2;
  case PixelType::i32:
  case PixelType::f32: return 4;
  case PixelType::f64: return 8;
  }
  return 0;
}

template <class T> Image<T>::Image(const ImageGeometry& g, T fill) : geometry_(g) {
  std::string why;
  if (!g.valid(&why)) throw ParameterError("invalid image geometry: " + why);
  // Volume-sized buffers are advised for huge pages before their first touch (memory.hpp): with
  // 4 KiB pages, filling a fresh 512³ float image costs 131 k page faults, several times the fill.
  huge_reserve(data_, static_cast<std::size_t>(g.voxel_count()));
  data_.assign(static_cast<std::size_t>(g.voxel_count()), fill);
}

template <class T> void Image<T>::set_geometry(const ImageGeometry& g) {
  std::string why;
  if (!g.valid(&why)) throw ParameterError("invalid image geometry: " + why);
  if (g.voxel_count() != static_cast<std::int64_t>(data_.size()))
    throw ParameterError("set_geometry: voxel count differs from the buffer's");
  geometry_ = g;
}

template <class T> Image<T> Image<T>::frame(std::int64_t t) const {
  if (t < 0 || t >= geometry_.size[3])
    throw ParameterError("frame " + std::to_string(t) + " outside [0, " +
                         std::to_string(geometry_.size[3] - 1) + "]");
  ImageGeometry g = geometry_;
  g.size[3] = 1;
  g.dimension = std::min(geometry_.dimension, 3);
  Image<T> out(g);
  const auto n = geometry_.frame_voxels();
  std::copy(data_.begin() + t * n, data_.begin() + (t + 1) * n, out.buffer().begin());
  return out;
}

template class Image<std::uint8_t>;
template class Image<std::int16_t>;
template class Image<std::uint16_t>;
template class Image<std::int32_t>;
template class Image<float>;
template class Image<double>;

PixelType pixel_type(const AnyImage& img) {
  return std::visit([](const auto& im) { return pixel_type_of<typename std::decay_t<decltype(im)>::value_type>(); },
                    img);
}

const ImageGeometry& geometry(const AnyImage& img) {
  return std::visit([](const auto& im) -> const ImageGeometry& { return im.geometry(); }, img);
}

template <class U, class T> Image<U> cast_image(const Image<T>& in) {
  Image<U> out(in.geometry());
  const T* s = in.data();
  U* d = out.data();
  const std::int64_t n = in.count();
  if constexpr (std::is_integral_v<U>) {
    constexpr double lo = static_cast<double>(std::numeric_limits<U>::lowest());
    constexpr double hi = static_cast<double>(std::numeric_limits<U>::max());
    for (std::int64_t i = 0; i < n; ++i) {
      const double v = static_cast<double>(s[i]);
      d[i] = std::isnan(v) ? U{0} : static_cast<U>(std::clamp(std::nearbyint(v), lo, hi));
    }
  } else {
    for (std::int64_t i = 0; i < n; ++i) d[i] = static_cast<U>(s[i]);
  }
  return out;
}

#define ANATOMESH_CAST_ROW(U)                                                                      \
  template Image<U> cast_image<U, std::uint8_t>(const Image<std::uint8_t>&);                       \
  template Image<U> cast_image<U, std::int16_t>(const Image<std::int16_t>&);                       \
  template Image<U> cast_image<U, std::uint16_t>(const Image<std::uint16_t>&);                     \
  template Image<U> cast_image<U, std::int32_t>(const Image<std::int32_t>&);                       \
  template Image<U> cast_image<U, float>(const Image<float>&);                                     \
  template Image<U> cast_image<U, double>(const Image<double>&);
ANATOMESH_CAST_ROW(std::uint8_t)
ANATOMESH_CAST_ROW(std::int16_t)
ANATOMESH_CAST_ROW(std::uint16_t)
ANATOMESH_CAST_ROW(std::int32_t)
ANATOMESH_CAST_ROW(float)
ANATOMESH_CAST_ROW(double)
#undef ANATOMESH_CAST_ROW

AnyImage cast_image(const AnyImage& in, PixelType t) {
  return std::visit(
      [t](const auto& im) -> AnyImage {
        switch (t) {
        case PixelType::u8: return cast_image<std::uint8_t>(im);
        case PixelType::i16: return cast_image<std::int16_t>(im);
        case PixelType::u16: return cast_image<std::uint16_t>(im);
        case PixelType::i32: return cast_image<std::int32_t>(im);
        case PixelType::f32: return cast_image<float>(im);
        case PixelType::f64: return cast_image<double>(im);
        }
        throw ParameterError("unknown pixel type");
      },
      in);
}

Image<float> to_float(const AnyImage& in) {
  if (auto* f = std::get_if<Image<float>>(&in)) return *f;
  return std::visit([](const auto& im) { return cast_image<float>(im); }, in);
}

Image<double> to_double(const AnyImage& in) {
  if (auto* f = std::get_if<Image<double>>(&in)) return *f;
  return std::visit([](const auto& im) { return cast_image<double>(im); }, in);
}

ImageStats image_stats(const AnyImage& img) {
  return std::visit(
      [](const auto& im) {
        ImageStats s;
        double sum = 0, sum2 = 0;
        double lo = std::numeric_limits<double>::infinity(), hi = -lo;
        for (std::int64_t i = 0; i < im.count(); ++i) {
          const double v = static_cast<double>(im[i]);
          if (std::isnan(v)) {
            ++s.nan;
            continue;
          }
          if (std::isinf(v)) {
            ++s.inf;
            continue;
          }
          ++s.finite;
          sum += v;
          sum2 += v * v;
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
        if (s.finite > 0) {
          s.min = lo;
          s.max = hi;
          s.mean = sum / static_cast<double>(s.finite);
          s.stddev = std::sqrt(std::max(0.0, sum2 / static_cast<double>(s.finite) - s.mean * s.mean));
        }
        return s;
      },
      img);
}

} // namespace anatomesh
