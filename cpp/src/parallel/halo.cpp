// The halo of a domain decomposition (pesph/parallel/halo.hpp). Per own cube, the remote cubes
// within the largest radius of it (cube to cube) are listed once; each particle is then tested
// against its own cube's list only, with the exact point-to-cube distance: O(N x a few cubes),
// against the O(N) NumPy passes over (particle x cube) blocks this replaces (1.5 us per particle
// in a 2x32^3 box; docs/performance.md).
#include "pesph/parallel/halo.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace pesph {

namespace {

/// Distance along one axis from x to the interval [lo, lo + s], minimum image if box > 0.
inline double axis_gap(double x, double lo, double s, double box) {
  double d = std::abs(x - (lo + 0.5 * s));
  if (box > 0.0) d = std::min(d, box - d);
  return std::max(d - 0.5 * s, 0.0);
}

}  // namespace

void halo_targets(const double* pos, std::size_t n, const double* radius, bool scalar_radius,
                  const std::int64_t* own_cube, const HaloCubes& cubes, const std::uint8_t* mask,
                  std::int64_t rank, double box, std::vector<std::int64_t>& idx,
                  std::vector<std::int64_t>& dom) {
  idx.clear();
  dom.clear();
  if (n == 0 || cubes.n == 0) return;
  double r_max = 0.0;
  for (std::size_t i = 0; i < (scalar_radius ? 1 : n); ++i) r_max = std::max(r_max, radius[i]);
  std::int64_t n_dom = 0;
  for (std::size_t c = 0; c < cubes.n; ++c) n_dom = std::max(n_dom, cubes.domain[c] + 1);
  // Remote cubes near each cube that holds particles of this rank.
  std::vector<std::vector<std::uint32_t>> near(cubes.n);
  std::vector<std::uint8_t> seen(cubes.n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const std::int64_t c = own_cube[i];
    if (c < 0 || std::size_t(c) >= cubes.n) throw std::invalid_argument("halo_targets: cube index out of range");
    if (seen[c]) continue;
    seen[c] = 1;
    const double* lo = cubes.corner + 3 * c;
    const double s = cubes.side[c];
    for (std::size_t q = 0; q < cubes.n; ++q) {
      if (cubes.domain[q] == rank || (mask && !mask[q])) continue;
      // cube-to-cube gap: centre separation minus the half sides, per axis
      double g2 = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double g = axis_gap(lo[k] + 0.5 * s, cubes.corner[3 * q + k], cubes.side[q], box);
        const double gk = std::max(g - 0.5 * s, 0.0);
        g2 += gk * gk;
      }
      if (g2 < r_max * r_max) near[c].push_back(std::uint32_t(q));
    }
  }
  // Per particle, the domains hit (each once); then bucketed by domain, in particle order.
  std::vector<std::int64_t> hit_i, hit_d;
  std::vector<std::int64_t> count(std::size_t(n_dom), 0);
  std::vector<std::int64_t> last(std::size_t(n_dom), -1);
  for (std::size_t i = 0; i < n; ++i) {
    const auto& list = near[own_cube[i]];
    if (list.empty()) continue;
    const double r = scalar_radius ? radius[0] : radius[i];
    const double r2 = r * r;
    const double* x = pos + 3 * i;
    for (const std::uint32_t q : list) {
      const std::int64_t d = cubes.domain[q];
      if (last[d] == std::int64_t(i)) continue;
      const double* lo = cubes.corner + 3 * q;
      const double s = cubes.side[q];
      double d2 = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double g = axis_gap(x[k], lo[k], s, box);
        d2 += g * g;
      }
      if (d2 < r2) {
        last[d] = std::int64_t(i);
        hit_i.push_back(std::int64_t(i));
        hit_d.push_back(d);
        ++count[d];
      }
    }
  }
  std::vector<std::int64_t> start(std::size_t(n_dom) + 1, 0);
  for (std::int64_t d = 0; d < n_dom; ++d) start[d + 1] = start[d] + count[d];
  idx.assign(hit_i.size(), 0);
  dom.assign(hit_i.size(), 0);
  for (std::size_t k = 0; k < hit_i.size(); ++k) {  // stable: particle order within a domain
    const std::int64_t at = start[hit_d[k]]++;
    idx[at] = hit_i[k];
    dom[at] = hit_d[k];
  }
}

}  // namespace pesph
