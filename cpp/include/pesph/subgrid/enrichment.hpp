// Mixing returned stellar mass into gas particles: the step of the "enrichment" module
// (cpp/src/subgrid/enrichment.cpp) that the serial module and the transfer across MPI domains
// (pesph.parallel.enrichment) share. Oppenheimer & Dave 2008 §2.3 as used by Huang et al. 2019 §4.1.
#pragma once

#include <cstdint>
#include <vector>

#include "pesph/particles.hpp"

namespace pesph {

/// Number of mass fractions mixed: H, He, C, O, Si, Fe and total metals, in this order.
constexpr int enrichment_n_elements = 7;

/// Deposit k of n: gas row gas[k] receives code mass dm[k], element masses d_el[7k .. 7k+6]
/// (the order above) and momentum dm[k] v[3k..] (kicked velocity) / dm[k] vpred[3k..]
/// (predicted velocity), mixed mass-weighted in the order given:
///   X_el <- (m X_el + d_el) / (m + dm),  v <- (m v + dm v_s) / (m + dm),  m <- m + dm.
/// Code units (comoving velocities in comoving runs: the mixing is the same there).
void enrichment_deposit(Particles& p, const std::vector<std::uint32_t>& gas, const std::vector<double>& dm,
                        const std::vector<double>& d_el, const std::vector<double>& v,
                        const std::vector<double>& vpred);

}  // namespace pesph
