// Integer timeline of power-of-two time bins (as in SWIFT's timeline.h and GADGET's
// Ti_Current): the run [time_begin, time_end] is cut into 2^max_bin ticks; a particle in bin b
// has a step of 2^b ticks and may only start a step at a multiple of 2^b. Integer arithmetic makes
// synchronisation exact and restarts bitwise reproducible.
#pragma once
#include <cmath>
#include <cstdint>

namespace pesph {

using integertime_t = std::int64_t;
using timebin_t = std::int8_t;

constexpr int max_bin = 56;
constexpr integertime_t max_ticks = integertime_t(1) << max_bin;

/// Step length in ticks of bin b.
inline integertime_t bin_ticks(timebin_t b) { return integertime_t(1) << b; }

/// Largest bin whose step length in ticks is <= dt_ticks (0 if dt_ticks < 2; max_bin at most).
inline timebin_t bin_for_ticks(double dt_ticks) {
  if (!(dt_ticks >= 2.0)) return 0;
  // 2^b <= dt_ticks  <=>  b <= floor(log2 dt_ticks) = ilogb(dt_ticks) (exact: the binary
  // exponent; INT_MAX for infinity)
  const int e = std::ilogb(dt_ticks);
  return timebin_t(e < max_bin ? e : max_bin);
}

/// Largest bin b' <= b such that a step of bin b' may start at tick ti (ti % 2^b' == 0).
inline timebin_t align_bin(timebin_t b, integertime_t ti) {
  while (b > 0 && (ti & (bin_ticks(b) - 1)) != 0) --b;
  return b;
}

}  // namespace pesph
