#pragma once
// Two 3-vectors at a time in SSE2 packed doubles, for the per-vertex passes of the simplex
// deformer (geometry, internal forces): one double per lane, lane k belonging to vertex i + k.
// Every helper performs per lane exactly the operations, in exactly the order, that Eigen's
// fixed-size expressions perform in the scalar code (cross products as a1 b2 − a2 b1,
// squaredNorm and dot as (x x' + y y') + z z', a vector times a scalar as one product per
// component). IEEE-754 rounds +, −, ×, ÷ and √ correctly in either form, so the lanes are
// bit-identical to the scalar code (the target has no FMA, hence no contraction on either side).

#if defined(__SSE2__)
#include "anatomesh/core/types.hpp"

#include <emmintrin.h>

namespace anatomesh::detail::simd2 {

using D2 = __m128d;

struct V2 { // two 3-vectors, x = (x of lane 0, x of lane 1), …
  D2 x, y, z;
};

inline D2 splat(double s) {
  return _mm_set1_pd(s);
}
inline V2 load2(const Vec3d& p0, const Vec3d& p1) {
  const D2 xy0 = _mm_loadu_pd(p0.data()), xy1 = _mm_loadu_pd(p1.data());
  return {_mm_unpacklo_pd(xy0, xy1), _mm_unpackhi_pd(xy0, xy1),
          _mm_loadh_pd(_mm_load_sd(p0.data() + 2), p1.data() + 2)};
}
inline V2 operator+(const V2& a, const V2& b) {
  return {_mm_add_pd(a.x, b.x), _mm_add_pd(a.y, b.y), _mm_add_pd(a.z, b.z)};
}
inline V2 operator-(const V2& a, const V2& b) {
  return {_mm_sub_pd(a.x, b.x), _mm_sub_pd(a.y, b.y), _mm_sub_pd(a.z, b.z)};
}
inline V2 operator*(D2 s, const V2& a) {
  return {_mm_mul_pd(s, a.x), _mm_mul_pd(s, a.y), _mm_mul_pd(s, a.z)};
}
inline V2 cross(const V2& a, const V2& b) {
  return {_mm_sub_pd(_mm_mul_pd(a.y, b.z), _mm_mul_pd(a.z, b.y)),
          _mm_sub_pd(_mm_mul_pd(a.z, b.x), _mm_mul_pd(a.x, b.z)),
          _mm_sub_pd(_mm_mul_pd(a.x, b.y), _mm_mul_pd(a.y, b.x))};
}
inline D2 dot(const V2& a, const V2& b) {
  return _mm_add_pd(_mm_add_pd(_mm_mul_pd(a.x, b.x), _mm_mul_pd(a.y, b.y)), _mm_mul_pd(a.z, b.z));
}
inline D2 squared_norm(const V2& a) {
  return dot(a, a);
}

/// Lane k of a into o.
template <int k> inline void store_lane(double& o, D2 a) {
  if constexpr (k == 0)
    _mm_store_sd(&o, a);
  else
    _mm_storeh_pd(&o, a);
}
template <int k> inline void store_lane(Vec3d& o, const V2& a) {
  if constexpr (k == 0)
    _mm_storeu_pd(o.data(), _mm_unpacklo_pd(a.x, a.y));
  else
    _mm_storeu_pd(o.data(), _mm_unpackhi_pd(a.x, a.y));
  store_lane<k>(o.data()[2], a.z);
}

} // namespace anatomesh::detail::simd2
#endif
