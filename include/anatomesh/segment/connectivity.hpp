#pragma once
/// \file
/// Voxel neighbourhoods shared by region growing and connected components.
///
/// 3D: 6 (faces), 18 (faces + edges), 26 (faces + edges + corners). On a 2D image (size[2] = 1)
/// 6 means the 4-neighbourhood and 18 or 26 the 8-neighbourhood; 4 and 8 are accepted as
/// aliases of 6 and 26.

#include <array>
#include <string_view>
#include <vector>

namespace anatomesh {

/// Checks `c` ∈ {4, 6, 8, 18, 26}; throws ParameterError naming `what` otherwise.
int check_connectivity(int c, std::string_view what = "--connectivity");

/// Neighbour offsets (di, dj, dk) for connectivity `c`; `planar` drops the k axis.
std::vector<std::array<int, 3>> neighbour_offsets(int c, bool planar);

} // namespace anatomesh
