#pragma once
// The smooth benchmark field of the peers' mesh case (their make_inputs.py synth_field): four
// Gaussian blobs and a torus, sampled n³ on [-1, 1]³ at 0.5 mm spacing, origin 0.
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/image.hpp"

#include <cmath>
#include <cstdint>

namespace anatomesh::bench {

inline Image<float> synth_field(std::int64_t n) {
  ImageGeometry g;
  g.size = {n, n, n, 1};
  g.spacing = Vec3d(0.5, 0.5, 0.5);
  Image<float> img(g);
  const double blobs[4][5] = {{-0.35, -0.20, 0.00, 0.28, 1.0},
                              {0.30, 0.25, 0.10, 0.24, 1.0},
                              {0.05, -0.10, 0.40, 0.18, 0.9},
                              {0.10, 0.40, -0.35, 0.16, 1.0}};
  parallel_for(0, n, 1, [&](std::int64_t k0, std::int64_t k1) {
    for (std::int64_t k = k0; k < k1; ++k)
      for (std::int64_t j = 0; j < n; ++j)
        for (std::int64_t i = 0; i < n; ++i) {
          const double x = -1 + 2.0 * double(i) / double(n - 1);
          const double y = -1 + 2.0 * double(j) / double(n - 1);
          const double z = -1 + 2.0 * double(k) / double(n - 1);
          double f = 0;
          for (const auto& b : blobs) {
            const double r2 = (x - b[0]) * (x - b[0]) + (y - b[1]) * (y - b[1]) + (z - b[2]) * (z - b[2]);
            f += b[4] * std::exp(-r2 / (2 * b[3] * b[3]));
          }
          const double rho = std::sqrt(x * x + y * y);
          const double d2 = (rho - 0.55) * (rho - 0.55) + (z + 0.3) * (z + 0.3);
          f += std::exp(-d2 / (2 * 0.09 * 0.09));
          img(i, j, k) = static_cast<float>(f);
        }
  });
  return img;
}

} // namespace anatomesh::bench
