// Health check of the particle state after a step: the first non-finite value (NaN or inf).
#pragma once
#include <cstddef>
#include <string>

#include "particles.hpp"

namespace pesph {

struct NonFinite {
  bool found = false;
  std::size_t index = 0;  ///< particle index in the engine's (tree) order
  std::string field;      ///< "pos", "vel", "acc", "gacc", "u", "entropy", "h"
  double value = 0.0;
};

/// Scan pos, vel, acc (and gacc with gravity) of the active particles, and u, entropy and h of the
/// active gas particles (all particles if `all`), for NaN or inf. Only active particles change in a
/// step's kicks, and the drift of inactive ones uses their (already checked) vel and acc, so after
/// every step this finds the first corrupted particle. Returns the lowest such index.
/// `gamma`: the adiabatic index (u of runs that do not store it: Particles::u_of).
NonFinite find_non_finite(const Particles& p, bool all, double gamma);

}  // namespace pesph
