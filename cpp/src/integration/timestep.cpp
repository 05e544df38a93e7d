// Time-steps on the integer timeline, kicks, the viscosity update of active particles (the switches
// themselves are in hydro/viscosity.hpp), and the Durier & Dalla Vecchia (2012) time-step limiter
// with wake-up of neighbours (Huang et al. 2019 §2.5).
#include <chrono>
#include <algorithm>
#include <cmath>
#include <limits>
#include <omp.h>

#include "pesph/engine.hpp"
#include "pesph/hydro/viscosity.hpp"
#include "pesph/select.hpp"
#include "pesph/subgrid/decoupling.hpp"

namespace pesph {
namespace {

/// Call f(thread, i, j, r2) for every pair with r_ij < max(H_i, H_j), j != i, i a "source" gas
/// particle. Same machinery as the force loop: one candidate list per SPH group gathered around
/// its sources' box, and per source the vectorised leaf-box tests and pair selection of
/// select.hpp; f is then called for the packed pairs in candidate order.
template <class Source, class F>
void for_each_pair(const Engine& e, Source is_source, F&& f) {
  const Particles& p = e.p;
  const auto& groups = e.tree.groups;
  const MinImage img = e.tree.image();
#pragma omp parallel
  {
    CandidateList cand;
    Selection sel;
    std::vector<std::uint32_t> near;
    const int t = omp_get_thread_num();
#pragma omp for schedule(dynamic, 4)
    for (std::size_t l = 0; l < groups.size(); ++l) {
      const TreeNode& group = e.tree.nodes[groups[l]];
      std::array<double, 3> lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
      double Hmax = 0.0;
      for (std::uint32_t i = group.first; i < group.first + group.count; ++i) {
        if (!p.is_gas(i) || !is_source(i)) continue;
        Hmax = std::max(Hmax, p.h[i]);
        for (int k = 0; k < 3; ++k) { lo[k] = std::min(lo[k], p.pos[3 * i + k]); hi[k] = std::max(hi[k], p.pos[3 * i + k]); }
      }
      if (Hmax <= 0.0) continue;
      e.tree.gather_soa(lo, hi, Hmax, true, true, p, cand);
      sel.reserve(cand.n);
      for (std::uint32_t i = group.first; i < group.first + group.count; ++i) {
        if (!p.is_gas(i) || !is_source(i)) continue;
        select_neighbours<true>(cand, &p.pos[3 * i], p.h[i], i, img, near, sel);
        for (std::size_t k = 0; k < sel.n; ++k) f(t, i, sel.j[k], sel.r2[k]);
      }
    }
  }
}

}  // namespace

void pairs_of_sources(const Engine& e, const std::vector<std::uint8_t>& source,
                      std::vector<std::uint8_t>& near) {
  near.assign(e.p.n, 0);
  for_each_pair(e, [&](std::uint32_t i) { return source[i] != 0; },
                [&](int, std::uint32_t, std::uint32_t k, double) { near[k] = 1; });  // a flag: races are benign
}

void Engine::update_viscosity(std::size_t i, double dt) {
  // The switches work in physical units (hydro/viscosity.hpp): c and H from the comoving values.
  viscosity::State s;
  s.alpha = p.alpha[i];
  s.c = p.csound[i] * frame.cfac;
  s.H = p.h[i] * frame.a;
  s.div_v = p.div_v[i];
  s.curl_v = p.curl_v[i];
  s.v_sig = p.v_sig[i] * frame.cfac;
  s.R = p.has_cd10 ? p.R_cd10[i] : 0.0;
  s.shear2 = p.has_cd10 ? p.shear2[i] : 0.0;
  s.ddivv_dt = p.has_cd10 ? p.ddivv_dt[i] : 0.0;
  s.dt = dt;
  s.gamma = prm.hydro.gamma;
  // Balsara first: the GADGET-3 reading of MM97 multiplies its source term by it.
  s.balsara = viscosity::balsara_factor(prm.viscosity, s);
  p.balsara[i] = s.balsara;
  p.alpha[i] = viscosity::update_alpha(prm.viscosity, s);
}

/// New bin for an active particle from the Courant and acceleration criteria (GADGET-2 forms:
/// dt = 2 C H / v_sig, dt = sqrt(2 eta L / |a|)) and dt_max, before hierarchy constraints. All
/// criteria in physical time (converted to d ln a = H dt in comoving runs; dt_max and dt_min are
/// on the timeline: d ln a in comoving runs). L is H for hydrodynamics alone; with gravity the
/// softening (GADGET), for gas min(H, softening).
timebin_t Engine::criteria_bin(std::size_t i) const {
  const bool gas = p.is_gas(i);
  double dt = std::numeric_limits<double>::infinity();
  const double h_phys = p.h[i] * frame.a;
  if (gas) dt = 2.0 * prm.time_integration.courant * h_phys / (p.v_sig[i] * frame.cfac);
  const double* g = dwdt() + 3 * i;
  const double a2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
  double L = h_phys;
  if (prm.gravity.enabled) {
    const double eps = gravity_state.eps.empty() ? 0.0 : gravity_state.eps[i] * frame.a;
    L = gas ? std::min(h_phys, eps) : eps;
  }
  // |physical acceleration| = |dw/dt| / a (cosmology.hpp)
  if (a2 > 0.0) dt = std::min(dt, std::sqrt(2.0 * prm.time_integration.eta_acc * L * frame.a / std::sqrt(a2)));
  // The cap of the thermal criterion and the hooks, as a bin: bin_of_dt(min(dt, limit)) equals
  // min(bin_of_dt(dt), bin_of_dt(limit)) because bin_of_dt is monotone.
  return std::min(bin_of_dt(dt), p.bin_limit[i]);
}

timebin_t Engine::bin_of_dt(double dt) const {
  if (std::isnan(dt)) return timebin_t(max_bin);
  double dtau = prm.cosmology.enabled ? dt * frame.hubble : dt;
  dtau = std::min(dtau, prm.time_integration.dt_max);
  dtau = std::max(dtau, prm.time_integration.dt_min);
  return timebin_t(std::clamp<int>(bin_for_ticks(dtau / frame.dt_tick()), 0, max_bin));
}

void Engine::enforce_initial_hierarchy() {
  const int lim = prm.time_integration.limiter_bins;
  for (int round = 0; round < 64; ++round) {
    std::vector<timebin_t> min_bin(p.bin.begin(), p.bin.end());
    for_each_pair(*this, [&](std::uint32_t i) { return p.is_gas(i); },
                  [&](int, std::uint32_t i, std::uint32_t j, double) {
                    min_bin[i] = std::min(min_bin[i], p.bin[j]);  // each i writes only min_bin[i]
                  });
    bool changed = false;
    for (std::size_t i = 0; i < p.n; ++i) {
      const timebin_t b = timebin_t(std::min<int>(p.bin[i], min_bin[i] + lim));
      if (b != p.bin[i]) { p.bin[i] = b; changed = true; }
    }
    if (!changed) break;
  }
}

void Engine::assign_opening_kicks() {
  for (std::size_t i = 0; i < p.n; ++i) {
    p.ti_begin[i] = ti_current;
    const double t0 = double(ti_current), mid = t0 + 0.5 * double(bin_ticks(p.bin[i]));
    for (int k = 0; k < 3; ++k) p.vel[3 * i + k] = p.vpred[3 * i + k];
    kick(i, t0, mid);
    if (p.is_gas(i))
      p.entropy[i] = std::max(p.entropy_pred[i] + frame.factor(f_entropy, t0, mid) * p.dAdt[i], 0.5 * p.entropy_pred[i]);
  }
}

void Engine::assign_timesteps(bool pm_synced) {
  const int lim = prm.time_integration.limiter_bins;
  const double now = double(ti_current);
  // vel holds the long-range kick to the middle of the PM step; the synchronised velocity adds
  // the rest of it (nothing when the PM step was just closed).
  const double pm_mid = double(gravity_state.ti_pm_begin) + 0.5 * double(bin_ticks(timebin_t(pm_bin())));
  const double kpm = (prm.gravity.long_range && !pm_synced) ? frame.factor(f_grav, pm_mid, now) : 0.0;
#pragma omp parallel for schedule(static)
  for (std::size_t i = 0; i < p.n; ++i) {
    if (!p.active[i]) continue;
    const double mid_old = double(p.ti_begin[i]) + 0.5 * double(bin_ticks(p.bin[i]));
    // Closing half-kick of the step that ends now, with the new forces (KDK).
    kick(i, mid_old, now);
    const bool gas = p.is_gas(i);
    const double A_full = gas ? std::max(p.entropy[i] + frame.factor(f_entropy, mid_old, now) * p.dAdt[i], 0.5 * p.entropy[i]) : 0.0;
    int b = criteria_bin(i);
    p.bin_limit[i] = timebin_t(max_bin);  // a hook's cap holds for one step
    b = std::min<int>(b, p.bin[i] + 1);  // grow by at most a factor 2 per step
    if (prm.time_integration.limiter && gas) b = std::min<int>(b, p.min_ngb_bin[i] + lim);
    b = align_bin(timebin_t(std::clamp(b, 0, max_bin)), ti_current);
    p.bin[i] = timebin_t(b);
    p.ti_begin[i] = ti_current;
    const double mid_new = now + 0.5 * double(bin_ticks(p.bin[i]));
    for (int k = 0; k < 3; ++k)
      p.vpred[3 * i + k] = p.vel[3 * i + k] + (prm.gravity.long_range ? kpm * p.pm_acc[3 * i + k] : 0.0);
    kick(i, now, mid_new);  // opening half-kick of the new step
    if (gas) {
      p.entropy_pred[i] = A_full;
      p.entropy[i] = std::max(A_full + frame.factor(f_entropy, now, mid_new) * p.dAdt[i], 0.5 * A_full);
    }
  }
}

void Engine::close_step_now(std::size_t j) {
  // End j's step at ti_current: undo the part of its opening half-kick beyond now (with j's
  // last acceleration), so that v and A are those at ti_current.
  const double now = double(ti_current);
  const double mid_old = double(p.ti_begin[j]) + 0.5 * double(bin_ticks(p.bin[j]));
  kick(j, mid_old, now);
  if (p.is_gas(j))
    p.entropy[j] = std::max(p.entropy[j] + frame.factor(f_entropy, mid_old, now) * p.dAdt[j],
                            0.5 * std::max(p.entropy_pred[j], 0.0) + 1e-300);
}

void Engine::open_step_now(std::size_t j, timebin_t new_bin) {
  // Start a step of bin new_bin (at most the old one, aligned to ti_current) at ti_current with
  // the opening half-kick of the current acceleration.
  const timebin_t b = align_bin(std::min(new_bin, p.bin[j]), ti_current);
  const double now = double(ti_current);
  const double mid_new = now + 0.5 * double(bin_ticks(b));
  kick(j, now, mid_new);
  if (p.is_gas(j)) {
    const double A_now = p.entropy[j];
    p.entropy[j] = std::max(A_now + frame.factor(f_entropy, now, mid_new) * p.dAdt[j], 0.5 * std::max(A_now, 0.0) + 1e-300);
  }
  p.bin[j] = b;
  p.ti_begin[j] = ti_current;
}

void Engine::truncate_step(std::size_t j, timebin_t new_bin) {
  // End j's step at ti_current and start a shorter one with the same acceleration.
  close_step_now(j);
  open_step_now(j, new_bin);
}

std::size_t Engine::limiter_wakeup() {
  if (!prm.time_integration.limiter) return 0;
  const int lim = prm.time_integration.limiter_bins;
  const int nthreads = omp_get_max_threads();
  // Only active particles whose new bin is more than limiter_bins below the largest bin among
  // their neighbours (+1: a neighbour active now may have grown one bin) can need a wake-up; in
  // most steps there are none and the neighbour pass is skipped.
  // In a distributed step (parallel/ghosts.cpp) ghosts of particles active at their owner are
  // sources too, the limits found for ghosts are applied by their owners, and each round ends with
  // an exchange of the woken particles (the rounds and their results are those of one domain).
  if (exchange_) exchange_(limiter_begin, 0);
  std::vector<std::uint8_t>& source = limiter_source_;
  source.assign(p.n, 0);
  std::size_t n_sources = 0;
  for (std::size_t i = 0; i < p.n; ++i)
    if (p.active[i] && p.is_gas(i) && p.max_ngb_bin[i] + 1 > p.bin[i] + lim) { source[i] = 1; ++n_sources; }
  if (exchange_) n_sources = std::size_t(exchange_(limiter_sum, (long long)n_sources));
  if (n_sources == 0) return 0;
  std::size_t n_changed_total = 0;
  const double* dec = decoupled_flags(p);
  for (int round = 0; round < 64; ++round) {
    std::vector<std::vector<std::pair<std::uint32_t, timebin_t>>> found(nthreads);
    // Decoupled wind particles neither limit nor are limited (subgrid/decoupling.hpp).
    for_each_pair(*this, [&](std::uint32_t i) { return source[i] != 0 && !(dec && dec[i] > 0.0); },
                  [&](int t, std::uint32_t i, std::uint32_t j, double) {
                    if (dec && dec[j] > 0.0) return;
                    if (p.bin[j] > p.bin[i] + lim) found[t].push_back({j, timebin_t(p.bin[i] + lim)});
                  });
    std::vector<timebin_t>& limit = limiter_limit_;
    limit.assign(p.n, timebin_t(127));
    for (auto& v : found)
      for (auto& [j, b] : v) limit[j] = std::min(limit[j], b);
    if (exchange_) exchange_(limiter_limits, 0);  // ghosts' limits to their owners (then 127 here)
    std::fill(source.begin(), source.end(), 0);
    std::size_t n_changed = 0;
    for (std::size_t j = 0; j < p.n; ++j) {
      if (limit[j] < p.bin[j]) {
        truncate_step(j, limit[j]);
        source[j] = 1;  // its own neighbours may now violate the hierarchy: cascade
        ++n_changed;
      }
    }
    n_changed_total += n_changed;
    if (exchange_) n_changed = std::size_t(exchange_(limiter_round, (long long)n_changed));
    if (n_changed == 0) break;
  }
  return n_changed_total;
}

void Engine::wake(const std::vector<std::uint32_t>& idx) {
  // Durier & Dalla Vecchia 2012 / Huang et al. 2019 §2.5: a particle hit by feedback ends its
  // step now; "the maximum signal velocity and the acceleration of this particle are
  // recalculated after the feedback routine to determine the time-step" (H19 §2.5): the density
  // and force loops run again for the woken gas particles at the current time (their neighbours
  // at their predicted state; gravity is unchanged by feedback), and the new step takes the
  // criteria of the new acceleration, signal velocity and entropy rate. In PESPH the pressure
  // sums Y of the neighbours, which hold the new entropy, are recomputed first. Neighbours
  // more than limiter_bins above it are then woken by the limiter cascade (with their old accelerations: they were not hit by the feedback).
  for (auto j : idx)
    if (j >= p.n) throw std::out_of_range("wake: particle index " + std::to_string(j) + " out of range");
  // Across domains the neighbours may live on other ranks: a collective version with the
  // exchanges of the step (parallel/ghosts.cpp); every rank calls wake, with its own particles.
  if (exchange_) {
    wake_across_domains(idx);
    return;
  }
  if (idx.empty()) return;
  for (auto j : idx) close_step_now(j);
  std::fill(p.active.begin(), p.active.end(), 0);
  bool any_gas = false;
  for (auto j : idx) {
    p.active[j] = 1;
    any_gas = any_gas || p.is_gas(j);
  }
  if (any_gas) {
    // counted with the force phase of the step (timings.csv "force")
    const auto t0 = std::chrono::steady_clock::now();
    // Densities at the current time of the woken gas and, in PESPH, of every gas particle whose
    // pressure sum Y_k = sum m A^(1/gamma) W holds a woken particle's new entropy (the pairs
    // within max(H_i, H_k)); then the force of the woken particles alone.
    if (prm.hydro.formulation_e == Formulation::pressure_entropy) {
      std::vector<std::uint8_t> near;
      pairs_of_sources(*this, p.active, near);
      for (std::size_t k = 0; k < p.n; ++k)
        if (near[k] && p.is_gas(k)) p.active[k] = 1;
    }
    density(false);
    for (std::size_t k = 0; k < p.n; ++k)
      if (p.active[k] && p.is_gas(k)) update_thermo(k);
    tree.update_h_max(p);
    std::fill(p.active.begin(), p.active.end(), 0);
    for (auto j : idx) p.active[j] = 1;
    force();
    update_dpdt();
    ++diag.wake_force_calls;
    diag.timers["force"] += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  for (auto j : idx) open_step_now(j, std::min(p.bin[j], criteria_bin(j)));
  if (prm.time_integration.limiter) limiter_wakeup();
  std::fill(p.active.begin(), p.active.end(), 0);
}

void Engine::set_u(const std::vector<std::uint32_t>& idx, const std::vector<double>& u_new) {
  if (idx.size() != u_new.size()) throw std::invalid_argument("set_u: indices and values differ in length");
  for (std::size_t k = 0; k < idx.size(); ++k) {
    const auto j = idx[k];
    if (j >= p.n) throw std::out_of_range("set_u: particle index " + std::to_string(j) + " out of range");
    if (!p.is_gas(j)) throw std::invalid_argument("set_u: particle " + std::to_string(j) + " is not gas");
    if (!(u_new[k] > 0.0) || !std::isfinite(u_new[k]))
      throw std::invalid_argument("set_u: internal energy must be positive and finite");
    // physical u -> comoving u_c = u a^(3(gamma-1)) (particles.hpp)
    const double A = (prm.hydro.gamma - 1.0) * (u_new[k] / frame.hfac) / std::pow(rho_thermo_of(j), prm.hydro.gamma - 1.0);
    const double c_old = p.csound[j];
    // The new entropy holds from now on: both the kicked and the predicted values take it.
    p.entropy[j] = A;
    p.entropy_pred[j] = A;
    p.dAdt[j] = 0.0;
    update_thermo(j);
    // The particle's own sound speed enters its signal velocity once (c_i + c_j - 3 w_ij).
    p.v_sig[j] = std::max(p.v_sig[j] - c_old + p.csound[j], 2.0 * p.csound[j]);
  }
  wake(idx);
}

std::vector<int> Engine::max_neighbour_bin_difference() {
  std::vector<int> out(p.n, 0);
  // Gather neighbours only (r < H_i): each i writes only out[i].
  for_each_pair(*this, [&](std::uint32_t i) { return p.is_gas(i); },
                [&](int, std::uint32_t i, std::uint32_t j, double r2) {
                  if (r2 < p.h[i] * p.h[i]) out[i] = std::max(out[i], int(p.bin[j]) - int(p.bin[i]));
                });
  return out;
}

std::size_t Engine::neighbour_count(std::size_t i) {
  // Gather neighbours of i (r < H_i, i itself included), with the loops' own search and selection.
  CandidateList cand;
  Selection sel;
  std::vector<std::uint32_t> near;
  const std::array<double, 3> pt{p.pos[3 * i], p.pos[3 * i + 1], p.pos[3 * i + 2]};
  tree.gather_soa(pt, pt, p.h[i], false, false, p, cand);
  sel.reserve(cand.n);
  select_neighbours<false>(cand, pt.data(), p.h[i], 0, tree.image(), near, sel);
  return sel.n;
}

}  // namespace pesph
