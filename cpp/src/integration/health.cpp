// Threaded scan for NaN/inf in the particle state (see health.hpp).
#include "pesph/health.hpp"

#include <cmath>
#include <limits>

namespace pesph {

namespace {

/// 0 if particle i is finite, else 1 + the index of the first bad field in `names`.
inline int bad_field(const Particles& p, std::size_t i, double gamma) {
  for (int k = 0; k < 3; ++k) if (!std::isfinite(p.pos[3 * i + k])) return 1;
  for (int k = 0; k < 3; ++k) if (!std::isfinite(p.vel[3 * i + k])) return 2;
  for (int k = 0; k < 3; ++k) if (!std::isfinite(p.acc[3 * i + k])) return 3;
  if (p.has_gravity)
    for (int k = 0; k < 3; ++k) if (!std::isfinite(p.gacc[3 * i + k])) return 4;
  if (p.is_gas(i)) {
    if (!std::isfinite(p.u_of(i, gamma))) return 5;
    if (!std::isfinite(p.entropy[i])) return 6;
    if (!std::isfinite(p.h[i])) return 7;
  }
  return 0;
}

const char* const field_names[] = {"", "pos", "vel", "acc", "gacc", "u", "entropy", "h"};

double field_value(const Particles& p, std::size_t i, int f, double gamma) {
  auto first_bad = [&](const std::vector<double>& v) {
    for (int k = 0; k < 3; ++k) if (!std::isfinite(v[3 * i + k])) return v[3 * i + k];
    return v[3 * i];
  };
  switch (f) {
    case 1: return first_bad(p.pos);
    case 2: return first_bad(p.vel);
    case 3: return first_bad(p.acc);
    case 4: return first_bad(p.gacc);
    case 5: return p.u_of(i, gamma);
    case 6: return p.entropy[i];
    default: return p.h[i];
  }
}

}  // namespace

NonFinite find_non_finite(const Particles& p, bool all, double gamma) {
  const std::size_t none = std::numeric_limits<std::size_t>::max();
  std::size_t first = none;
  const long long n = (long long)p.n;
  // Threads only pay off for large arrays: below that the parallel region's start-up costs more
  // than the scan of one byte (the active flag) per particle.
#pragma omp parallel for schedule(static) reduction(min : first) if (n > 65536)
  for (long long s = 0; s < n; ++s) {
    const std::size_t i = std::size_t(s);
    if (!all && !p.active[i]) continue;
    if (i < first && bad_field(p, i, gamma) != 0) first = i;
  }
  NonFinite r;
  if (first == none) return r;
  r.found = true;
  r.index = first;
  const int f = bad_field(p, first, gamma);
  r.field = field_names[f];
  r.value = field_value(p, first, f, gamma);
  return r;
}

}  // namespace pesph
