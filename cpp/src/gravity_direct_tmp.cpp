// TEMPORARY stand-in for gravity.cpp (direct summation, spline softening, no split) so the engine
// coupling can be tested before the tree walk lands. Replaced by cpp/src/gravity.cpp.
#include <cmath>
#include "pesph/gravity.hpp"

namespace pesph {
namespace {
// GADGET-2 spline-softened 1/r^3 force factor and -1/r potential, support h = 2.8 eps.
inline void spline(double r, double h, double& f, double& pot) {
  if (r >= h || h <= 0.0) { f = 1.0 / (r * r * r); pot = -1.0 / r; return; }
  const double u = r / h, hinv = 1.0 / h, h3 = hinv * hinv * hinv;
  if (u < 0.5) {
    f = h3 * (10.666666666667 + u * u * (32.0 * u - 38.4));
    pot = hinv * (-2.8 + u * u * (5.333333333333 + u * u * (6.4 * u - 9.6)));
  } else {
    f = h3 * (21.333333333333 - 48.0 * u + 38.4 * u * u - 10.666666666667 * u * u * u - 0.066666666667 / (u * u * u));
    pot = hinv * (-3.2 + 0.066666666667 / u + u * u * (10.666666666667 + u * (-16.0 + u * (9.6 - 2.133333333333 * u))));
  }
}
}  // namespace

void compute_moments(const Tree& tree, const double*, const double*, const double*, std::vector<NodeMoments>& m) {
  m.assign(tree.nodes.size(), NodeMoments());
}

std::size_t tree_gravity(const Tree& tree, const std::vector<NodeMoments>&, const double* pos, const double* mass,
                         const double* eps, const std::uint8_t* active, const double*, const GravityParams& gp,
                         double* acc, double* pot) {
  const std::size_t n = tree.nodes.empty() ? 0 : tree.nodes[0].count;
#pragma omp parallel for schedule(dynamic, 16)
  for (std::size_t i = 0; i < n; ++i) {
    if (active && !active[i]) continue;
    double ax = 0, ay = 0, az = 0, ph = 0;
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i) continue;
      const double dx = pos[3 * j] - pos[3 * i], dy = pos[3 * j + 1] - pos[3 * i + 1], dz = pos[3 * j + 2] - pos[3 * i + 2];
      const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
      double f, p;
      spline(r, 2.8 * std::max(eps[i], eps[j]), f, p);
      ax += gp.G * mass[j] * f * dx; ay += gp.G * mass[j] * f * dy; az += gp.G * mass[j] * f * dz;
      ph += gp.G * mass[j] * p;
    }
    acc[3 * i] = ax; acc[3 * i + 1] = ay; acc[3 * i + 2] = az;
    if (pot) pot[i] = ph;
  }
  return n * n;
}
}  // namespace pesph
