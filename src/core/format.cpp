#include "anatomesh/core/format.hpp"

#include <cmath>

namespace anatomesh {

double display_value(double v, int decimals) {
  if (v == 0) return 0.0; // +0 for −0
  if (decimals >= 0 && std::abs(v) < 0.5 * std::pow(10.0, -decimals)) return 0.0;
  return v;
}

} // namespace anatomesh
