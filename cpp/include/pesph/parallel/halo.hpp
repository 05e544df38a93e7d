// The halo of a domain decomposition (docs/mpi.md): which of a rank's particles lie within a
// radius of another domain's top-level cubes. The export list of every ghost exchange (the SPH
// neighbours of remote active gas, TreePM's short-range cut-off) and of distributed FoF.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace pesph {

/// The decomposition's cubes: lower corner (3 per cube), side, owning domain.
struct HaloCubes {
  const double* corner = nullptr;
  const double* side = nullptr;
  const std::int64_t* domain = nullptr;
  std::size_t n = 0;
};

/// (particle, domain) pairs with particle i within radius[i] (or radius[0] with `scalar_radius`)
/// of a cube of domain d != rank (among the cubes flagged in `mask`, if given), each pair once,
/// sorted by domain then particle. own_cube[i] is the cube particle i lies in; `box` > 0: a
/// periodic box of that side (minimum image), else open boundaries.
void halo_targets(const double* pos, std::size_t n, const double* radius, bool scalar_radius,
                  const std::int64_t* own_cube, const HaloCubes& cubes, const std::uint8_t* mask,
                  std::int64_t rank, double box, std::vector<std::int64_t>& idx,
                  std::vector<std::int64_t>& dom);

}  // namespace pesph
