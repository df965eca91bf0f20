#include "anatomesh/segment/connectivity.hpp"

#include "anatomesh/core/error.hpp"

#include <cstdlib>
#include <string>

namespace anatomesh {

int check_connectivity(int c, std::string_view what) {
  if (c == 4) return 6;
  if (c == 8) return 26;
  if (c == 6 || c == 18 || c == 26) return c;
  throw ParameterError(std::string(what) + ": " + std::to_string(c) +
                       " is not a connectivity (allowed: 6, 18, 26; 4 and 8 in 2D)");
}

std::vector<std::array<int, 3>> neighbour_offsets(int c, bool planar) {
  c = check_connectivity(c);
  const int max_l1 = c == 6 ? 1 : c == 18 ? 2 : 3;
  std::vector<std::array<int, 3>> out;
  for (int dk = -1; dk <= 1; ++dk)
    for (int dj = -1; dj <= 1; ++dj)
      for (int di = -1; di <= 1; ++di) {
        const int l1 = std::abs(di) + std::abs(dj) + std::abs(dk);
        if (l1 == 0 || l1 > max_l1 || (planar && dk != 0)) continue;
        out.push_back({di, dj, dk});
      }
  return out;
}

} // namespace anatomesh
