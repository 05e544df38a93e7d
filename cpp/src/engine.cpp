// Engine set-up and the step: drift -> tree -> density -> force -> kick/time-steps -> limiter.
#include "pesph/engine.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <omp.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace pesph {

Engine::Engine(const EngineParams& params) : prm(params) {
  prm.resolve();
  p.has_gravity = prm.gravity.enabled;
  p.has_long_range = prm.gravity.long_range;
  p.has_cd10 = prm.viscosity.scheme_e == Viscosity::cd10;
  p.has_Y = prm.hydro.formulation_e == Formulation::pressure_entropy;
  p.has_pressure = prm.conduction.enabled;
  for (const char* k : {"tree", "density", "force", "gravity", "kick_drift", "timestep"}) diag.timers[k] = 0.0;
  frame = Frame(prm.cosmology, prm.time_integration, prm.hydro.gamma);
}

void Engine::prepare_gravity() {
  // Softening of each particle at this epoch and the node multipoles at the current positions.
  auto& gs = gravity_state;
  const auto& g = prm.gravity;
  gs.eps.resize(p.n);
  for (std::size_t i = 0; i < p.n; ++i) {
    const int ty = std::min<int>(p.type[i], 5);
    gs.eps[i] = std::min(g.softening[ty], g.softening_max_physical[ty] / frame.a);
  }
  compute_moments(tree, p.pos.data(), p.mass.data(), gs.eps.data(), gs.moments);
}

void Engine::gravity_forces(bool all, bool barnes_hut) {
  if (!prm.gravity.enabled) return;
  Timer t(diag.timers, "gravity");
  prepare_gravity();
  std::vector<double> old;
  if (!barnes_hut) {
    old.assign(p.gacc.begin(), p.gacc.end());
    if (prm.gravity.long_range)
      for (std::size_t k = 0; k < 3 * p.n; ++k) old[k] += p.pm_acc[k];
  }
  std::vector<std::uint8_t> on;
  if (all) on.assign(p.n, 1);
  const std::uint8_t* sel = all ? on.data() : p.active.data();
  tree_gravity(tree, gravity_state.moments, p.pos.data(), p.mass.data(), gravity_state.eps.data(), sel,
               barnes_hut ? nullptr : old.data(), prm.gravity, p.gacc.data(), p.pot.data());
  add_external_potential(prm.external_potential, prm.gravity.G, p.pos.data(), all ? nullptr : sel, p.n,
                         p.gacc.data(), p.pot.data());
}

std::vector<double> Engine::potential_all() {
  std::vector<double> pot(p.n, 0.0);
  if (!prm.gravity.enabled) return pot;
  std::vector<double> acc(3 * p.n, 0.0), old(p.gacc.begin(), p.gacc.end());
  if (prm.gravity.long_range)
    for (std::size_t k = 0; k < 3 * p.n; ++k) old[k] += p.pm_acc[k];
  prepare_gravity();
  tree_gravity(tree, gravity_state.moments, p.pos.data(), p.mass.data(), gravity_state.eps.data(), nullptr,
               old.data(),
               prm.gravity, acc.data(), pot.data());
  add_external_potential(prm.external_potential, prm.gravity.G, p.pos.data(), nullptr, p.n, acc.data(),
                         pot.data());
  return pot;
}

void Engine::update_dpdt() {
  // dw/dt = a^-3(gamma-1) f_hydro + (g_tree + g_PM) / a (cosmology.hpp); = the sum otherwise.
  if (!prm.cosmology.enabled && !prm.gravity.enabled) {
    // Then dw/dt is the hydrodynamic acceleration itself: no copy (24 bytes per particle);
    // readers take p.acc where dpdt_ is empty.
    std::vector<double>().swap(dpdt_);
    return;
  }
  dpdt_.resize(3 * p.n);
  const double gf = prm.cosmology.enabled ? 1.0 / frame.a : 1.0, hf = frame.hfac;
  const bool grav = prm.gravity.enabled, lr = prm.gravity.long_range;
#pragma omp parallel for schedule(static)
  for (std::size_t k = 0; k < 3 * p.n; ++k)
    dpdt_[k] = hf * p.acc[k] + (grav ? gf * (p.gacc[k] + (lr ? p.pm_acc[k] : 0.0)) : 0.0);
}

void Engine::kick(std::size_t i, double ti0, double ti1) {
  const double kh = frame.factor(f_hydro, ti0, ti1);
  for (int k = 0; k < 3; ++k) p.vel[3 * i + k] += kh * p.acc[3 * i + k];
  if (prm.gravity.enabled) {
    const double kg = frame.factor(f_grav, ti0, ti1);
    for (int k = 0; k < 3; ++k) p.vel[3 * i + k] += kg * p.gacc[3 * i + k];
  }
}

int Engine::pm_bin() const {
  const double ticks = prm.time_integration.dt_max / frame.dt_tick();
  return std::clamp<int>(bin_for_ticks(ticks), 0, max_bin);
}

bool Engine::long_range_due() const {
  if (!prm.gravity.long_range) return false;
  if (!gravity_state.pm_initialised) return !in_step_ && step_count == 0;
  return in_step_ && (ti_current % bin_ticks(timebin_t(pm_bin()))) == 0;
}

void Engine::set_long_range_acc(const std::vector<double>& acc) {
  if (!prm.gravity.long_range)
    throw std::logic_error("set_long_range_acc: the engine was built without long_range");
  if (acc.size() != 3 * p.n) throw std::invalid_argument("set_long_range_acc: need N x 3 accelerations");
  for (double v : acc)
    if (!std::isfinite(v)) throw std::invalid_argument("set_long_range_acc: non-finite acceleration");
  if (!long_range_due()) throw std::logic_error("set_long_range_acc: no PM step is due now");
  if (!gravity_state.pm_initialised) {
    // Before the first step: the opening long-range half-kick of the first PM step.
    std::copy(acc.begin(), acc.end(), p.pm_acc.begin());
    gravity_state.ti_pm_begin = ti_current;
    const double half = 0.5 * double(bin_ticks(timebin_t(pm_bin())));
    const double kg = frame.factor(f_grav, double(ti_current), double(ti_current) + half);
    for (std::size_t k = 0; k < 3 * p.n; ++k) p.vel[k] += kg * acc[k];
    gravity_state.pm_initialised = true;
    return;
  }
  gravity_state.pm_new = acc;
  gravity_state.pm_pending = true;
}

Engine::Engine(const EngineParams& params, const ParticleInput& in, bool setup) : Engine(params) {
  const std::size_t n = in.n;
  const double *pos = in.pos, *vel = in.vel, *mass = in.mass, *u = in.u, *h = in.h;
  const std::uint64_t* ids = in.ids;
  if (n > 0 && (!pos || !vel || !mass || !u || !h || !ids))
    throw std::invalid_argument("particle input: missing array");
  auto type_of = [&](std::size_t i) -> std::uint8_t { return in.types ? in.types[i] : 0; };
  std::size_t n_gas = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const int ty = type_of(i);
    if (ty > 5) throw std::invalid_argument("particle " + std::to_string(i) + " has type " + std::to_string(ty) + " (valid: 0-5)");
    n_gas += ty == 0;
  }
  if (n == 0 || (n_gas == 0 && !prm.gravity.enabled)) throw std::invalid_argument("no gas particles");
  if (n_gas < n && !prm.gravity.enabled)
    throw std::invalid_argument("collisionless particles need gravity (Gravity.enabled)");
  if (n >= (std::size_t(1) << 32)) throw std::invalid_argument("more than 2^32 particles in one engine");
  // Only the input's arrays now (finish_setup allocates the rest).
  p.n = n;
  p.pos.assign(3 * n, 0.0); p.vel.assign(3 * n, 0.0); p.mass.assign(n, 0.0); p.ids.assign(n, 0);
  p.type.assign(n, 0); p.u.assign(n, 0.0); p.h.assign(n, 0.0);
  ++p.generation;
  for (std::size_t i = 0; i < n; ++i) {
    if (!(mass[i] > 0.0) || !std::isfinite(mass[i]))
      throw std::invalid_argument("particle " + std::to_string(i) + " (ID " + std::to_string(ids[i]) +
                                  ") has a non-positive or non-finite mass");
    const std::uint8_t ty = type_of(i);
    p.type[i] = ty;
    if (ty == 0 && (!(u[i] > 0.0) || !std::isfinite(u[i])))
      throw std::invalid_argument("particle " + std::to_string(i) + " (ID " + std::to_string(ids[i]) +
                                  ") has a non-positive or non-finite internal energy");
    for (int k = 0; k < 3; ++k) {
      double x = pos[3 * i + k];
      if (!std::isfinite(x) || !std::isfinite(vel[3 * i + k]))
        throw std::invalid_argument("particle " + std::to_string(i) + " (ID " + std::to_string(ids[i]) +
                                    ") has a non-finite position or velocity");
      if (prm.initial_conditions.periodic) {
        if (x < 0.0 || x >= prm.initial_conditions.box_size[k])
          throw std::invalid_argument("particle " + std::to_string(i) + " (ID " + std::to_string(ids[i]) +
                                      ") lies outside the periodic box");
      }
      p.pos[3 * i + k] = x;
      p.vel[3 * i + k] = vel[3 * i + k];
    }
    p.mass[i] = mass[i];
    p.ids[i] = ids[i];
    p.u[i] = ty == 0 ? u[i] : 0.0;
    p.h[i] = ty == 0 ? h[i] : 0.0;
    next_id = std::max<std::uint64_t>(next_id, ids[i] + 1);
  }
  setup_pending_ = true;
  if (setup) finish_setup();
}

void Engine::finish_setup() {
  if (!setup_pending_) return;
  setup_pending_ = false;
  const std::size_t n = p.n;
  p.for_each_array([&](const char* name, auto& v, int dim) {
    if (v.empty() && p.uses(name)) v.assign(n * std::size_t(dim), {});
  });
  ++p.generation;
  for (std::size_t i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) p.vpred[3 * i + k] = p.vel[3 * i + k];
    p.alpha[i] = prm.viscosity.scheme_e == Viscosity::constant ? prm.viscosity.alpha : prm.viscosity.alpha_min;
    p.balsara[i] = 1.0;
    p.bin_limit[i] = timebin_t(max_bin);
    p.active[i] = 1;
    p.entropy[i] = p.entropy_pred[i] = p.type[i] == 0 ? 1.0 : 0.0;  // placeholder until densities are known
  }
  initialise();
  release_free_memory();
}

void release_free_memory() {
#if defined(__GLIBC__)
  // The set-up's temporaries (Morton keys, permutation buffers, iteration scratch) are freed
  // inside glibc's heaps and arenas, which keep the pages resident; hand them back so the run's
  // resident set is what it holds, not what its set-up once needed.
  malloc_trim(0);
#endif
}

std::vector<std::int32_t> Engine::active_groups() const {
  std::vector<std::int32_t> out;
  out.reserve(tree.groups.size());
  for (auto l : tree.groups) {
    const TreeNode& nd = tree.nodes[l];
    for (std::uint32_t i = nd.first; i < nd.first + nd.count; ++i)
      if (p.active[i] && p.is_gas(i)) { out.push_back(l); break; }
  }
  return out;
}

void Engine::rebuild_tree(bool force) {
  Timer t(diag.timers, "tree");
  // Morton sort + build only when enough particles have moved through steps since the last
  // build; otherwise keep the order and refresh the bounds (steps with few active particles in
  // deep time bins would otherwise be dominated by sorting and permuting all N particles).
  if (force || tree.nodes.empty() ||
      double(updates_since_rebuild) > prm.tree.rebuild_fraction * double(p.n)) {
    tree.build(p, prm);
    updates_since_rebuild = 0;
  } else {
    tree.refresh(p, prm);
  }
}

void Engine::update_thermo(std::size_t i) {
  // Thermodynamic quantities of the formulation from A (predicted), rho and Y (Huang et al. 2019 eqs. 6, 10):
  //   DESPH: x = m, y = rho, P = A rho^gamma, rho_thermo = rho;
  //   PESPH: x = m A^(1/gamma), y = Y, P = Y^gamma, rho_thermo = Y / A^(1/gamma).
  //   u = P / ((gamma-1) rho_thermo), c = sqrt(gamma P / rho_thermo).
  const double g = prm.hydro.gamma, A = p.entropy_pred[i];
  double P, y, x, rho_th;
  if (prm.hydro.formulation_e == Formulation::pressure_entropy) {
    const double S = std::pow(A, 1.0 / g);
    x = p.mass[i] * S;
    y = p.Y[i];
    P = std::pow(y, g);
    rho_th = y / S;
  } else {
    x = p.mass[i];
    y = p.rho[i];
    P = A * std::pow(y, g);
    rho_th = y;
  }
  p.xvol[i] = x;
  if (p.has_pressure) p.pressure[i] = P;
  p.P_over_y2[i] = P / (y * y);
  if (!p.u.empty()) p.u[i] = P / ((g - 1.0) * rho_th);
  p.csound[i] = std::sqrt(g * P / rho_th);
}

double Engine::rho_thermo_of(std::size_t i) const {
  // update_thermo's rho_thermo without storing it: rho (DESPH), Y/S (PESPH) with S = x/m from the
  // stored x = m S (equal to update_thermo's Y/S to round-off).
  if (prm.hydro.formulation_e == Formulation::pressure_entropy) return p.Y[i] / (p.xvol[i] / p.mass[i]);
  return p.rho[i];
}

double Engine::pressure_of(std::size_t i) const {
  // update_thermo's P: Y^gamma exactly (PESPH); DESPH rho c^2 / gamma (to round-off, from the
  // stored c: A may have been kicked since).
  if (!p.pressure.empty()) return p.pressure[i];
  if (!p.is_gas(i)) return 0.0;
  if (prm.hydro.formulation_e == Formulation::pressure_entropy) return std::pow(p.Y[i], prm.hydro.gamma);
  return p.rho[i] * p.csound[i] * p.csound[i] / prm.hydro.gamma;
}

void Engine::initialise() {
  // The internal energy from the ICs sits in p.u and is permuted with the particles by the tree.
  rebuild_tree();
  // Smoothing-length guesses where none were given, from the mean density of the smallest tree
  // node holding >= 2 n_ngb particles above each leaf (leaves alone can be flat slabs of a lattice).
  guess_smoothing_lengths(0, 0.0);
  tree.update_h_max(p);
  // u_target: the comoving u_c = u a^(3(gamma-1)) (particles.hpp), in place: p.u holds the
  // initial conditions' u until update_thermo below (the density passes do not read it).
  std::vector<double>& u_target = p.u;
  for (double& v : u_target) v /= frame.hfac;
  const double g = prm.hydro.gamma;
  xvol_free_ = true;  // update_thermo recomputes every gas particle's x below
  {
    Timer t(diag.timers, "density");
    density(true);
    // Entropy from u: A = (gamma-1) u / rho_thermo^(gamma-1). In PESPH rho_thermo = Y/S depends on
    // the entropies themselves: iterate to a fixed point (Hopkins 2013 §2).
    for (std::size_t i = 0; i < p.n; ++i)
      if (p.is_gas(i)) p.entropy_pred[i] = (g - 1.0) * u_target[i] / std::pow(p.rho[i], g - 1.0);
    if (prm.hydro.formulation_e == Formulation::pressure_entropy) {
      for (int it = 0; it < 100; ++it) {
        density(true);
        double max_change = 0.0;
        for (std::size_t i = 0; i < p.n; ++i) {
          if (!p.is_gas(i)) continue;
          const double S = std::pow(p.entropy_pred[i], 1.0 / g);
          const double A_new = (g - 1.0) * u_target[i] / std::pow(p.Y[i] / S, g - 1.0);
          max_change = std::max(max_change, std::abs(A_new / p.entropy_pred[i] - 1.0));
          p.entropy_pred[i] = A_new;
        }
        if (max_change < 1e-6) break;
      }
      density(true);
    }
  }
  xvol_free_ = false;
  if (!p.uses("u")) std::vector<double>().swap(p.u);  // the initial u is in the entropies now
  for (std::size_t i = 0; i < p.n; ++i) {
    p.entropy[i] = p.entropy_pred[i];
    if (!p.is_gas(i)) continue;
    if (p.has_cd10) p.div_v_prev[i] = p.div_v[i];
    update_thermo(i);
    p.v_sig[i] = 2.0 * p.csound[i];
    update_viscosity(i, 0.0);
  }
  tree.update_h_max(p);
  {
    Timer t(diag.timers, "force");
    force();
  }
  // Gravity: Barnes-Hut first, then once more with the relative criterion (GADGET practice).
  gravity_forces(true, true);
  gravity_forces(true, false);
  update_dpdt();
  {
    Timer t(diag.timers, "timestep");
    // First bins from the criteria alone, then enforce the limiter's hierarchy by lowering bins
    // until no neighbour pair differs by more than limiter_bins (all particles start at tick 0).
    for (std::size_t i = 0; i < p.n; ++i) p.bin[i] = criteria_bin(i);
    if (prm.time_integration.limiter) enforce_initial_hierarchy();
    // Opening half-kick of the first step.
    assign_opening_kicks();
  }
  std::fill(p.active.begin(), p.active.end(), 0);
}

void Engine::guess_smoothing_lengths(std::int32_t node, double inherited) {
  const TreeNode& nd = tree.nodes[node];
  double guess = inherited;
  double vol = 1.0;
  for (int k = 0; k < 3; ++k) vol *= nd.hi[k] - nd.lo[k];
  if ((node == 0 || nd.n_gas >= 2 * prm.kernel.n_ngb) && vol > 0.0 && nd.n_gas > 0)
    guess = std::cbrt(3.0 * prm.kernel.n_ngb * vol / (4.0 * kernels::pi * nd.n_gas));
  if (!(guess > 0.0) || !std::isfinite(guess)) guess = 1.0;
  if (nd.n_children == 0) {
    const double g = std::clamp(guess, std::max(prm.kernel.h_min, 1e-100), prm.kernel.h_max);
    for (std::uint32_t i = nd.first; i < nd.first + nd.count; ++i)
      if (p.is_gas(i) && !(p.h[i] > 0.0)) p.h[i] = g;
    return;
  }
  for (int c = 0; c < nd.n_children; ++c) guess_smoothing_lengths(nd.child_first + c, guess);
}

void Engine::drift_to(integertime_t ti_new) {
  Timer t(diag.timers, "kick_drift");
  const double dfac = frame.factor(f_drift, double(ti_current), double(ti_new));
  frame.set_epoch(ti_new);
  const bool per = prm.initial_conditions.periodic;
  const auto L = prm.initial_conditions.box_size;
  const double tn = double(ti_new);
  const double pm_mid = double(gravity_state.ti_pm_begin) + 0.5 * double(bin_ticks(timebin_t(pm_bin())));
  const double kpm = prm.gravity.long_range ? frame.factor(f_grav, pm_mid, tn) : 0.0;
  const bool grav = prm.gravity.enabled, lr = prm.gravity.long_range;
  const bool comoving = prm.cosmology.enabled;
  // The kick and entropy factors depend on the particle only through the mid-point of its
  // step (t_mid) and the density factor through the tick of its last density evaluation (td).
  // Particles in Morton order mostly share both with their predecessor, so each thread keeps
  // the last values: the factor integrals (two table interpolations each) are then evaluated
  // about once per run of equal ticks instead of four times per particle. The arithmetic is the
  // same; only the compiler's FMA contraction may differ from the per-particle form (round-off:
  // 2e-16 relative in 0.3 % of the values after 150 cosmological steps). In late cosmological
  // steps, with few active particles, this drift of every particle is the largest O(N) cost.
#pragma omp parallel
  {
  double memo_mid = -1.0, kh = 0.0, kg = 0.0, ke = 0.0;
  double memo_td = -1.0, dlnrho_time = 0.0, dlnrho_hubble = 0.0;
#pragma omp for schedule(static)
  for (std::size_t i = 0; i < p.n; ++i) {
    for (int k = 0; k < 3; ++k) {
      double x = p.pos[3 * i + k] + p.vel[3 * i + k] * dfac;
      if (per) {
        if (x >= L[k]) x -= L[k] * std::floor(x / L[k]);
        else if (x < 0.0) x += L[k] * std::ceil(-x / L[k]);
        if (x >= L[k]) x = 0.0;  // rounding at the upper edge
      }
      p.pos[3 * i + k] = x;
    }
    // Predicted quantities at t_new (used for every particle that enters a sum as a neighbour):
    // v and A from the kicked values and the last derivatives; rho, Y and H linearly from the
    // last density evaluation with d(ln rho_c)/dt = -(div v - 3H) (linear, not exponential, so deep
    // time bins cannot run away).
    const double t_mid = double(p.ti_begin[i]) + 0.5 * double(bin_ticks(p.bin[i]));
    if (t_mid != memo_mid) {
      memo_mid = t_mid;
      kh = frame.factor(f_hydro, t_mid, tn);
      kg = grav ? frame.factor(f_grav, t_mid, tn) : 0.0;
      ke = frame.factor(f_entropy, t_mid, tn);
    }
    for (int k = 0; k < 3; ++k) p.vpred[3 * i + k] = p.vel[3 * i + k] + p.acc[3 * i + k] * kh;
    if (grav)
      for (int k = 0; k < 3; ++k) p.vpred[3 * i + k] += p.gacc[3 * i + k] * kg;
    if (lr)
      for (int k = 0; k < 3; ++k) p.vpred[3 * i + k] += p.pm_acc[3 * i + k] * kpm;
    if (!p.is_gas(i)) continue;
    p.entropy_pred[i] = std::max(p.entropy[i] + p.dAdt[i] * ke, 0.5 * p.entropy[i]);
    const double td = double(p.ti_density[i]);
    if (td != memo_td) {
      memo_td = td;
      dlnrho_time = frame.factor(f_time, td, tn);
      dlnrho_hubble = comoving ? 3.0 * (frame.tau_of(tn) - frame.tau_of(td)) : 0.0;
    }
    const double dlnrho = -(p.div_v[i] * dlnrho_time - dlnrho_hubble);
    const double fac = std::clamp(1.0 + dlnrho, 0.5, 2.0);
    p.rho[i] = p.rho_base[i] * fac;
    if (p.has_Y) p.Y[i] = p.Y_base[i] * fac;
    p.h[i] = std::min(p.h_base[i] / std::cbrt(fac), prm.kernel.h_max);
    update_thermo(i);
  }
  }
  ti_current = ti_new;
}

integertime_t Engine::next_sync_tick() const {
  integertime_t ti_next = max_ticks;
  for (std::size_t i = 0; i < p.n; ++i) ti_next = std::min(ti_next, p.ti_begin[i] + bin_ticks(p.bin[i]));
  return ti_next;
}

integertime_t Engine::tick_of_time(double t) const {
  const double tau = prm.cosmology.enabled ? std::log(t) : t;
  const double ticks = std::round((tau - frame.tau_begin()) / frame.dt_tick());
  return integertime_t(std::clamp(ticks, 0.0, double(max_ticks)));
}

void Engine::drift_to_tick(integertime_t ti) {
  if (in_step_) throw std::logic_error("drift_to_tick: not inside a step");
  if (ti < ti_current || ti > next_sync_tick())
    throw std::invalid_argument("drift_to_tick: tick outside [current time, next step end]");
  if (ti > ti_current) drift_to(ti);
}

void Engine::density_phase(StepInfo& info) {
  Timer t(diag.timers, "density");
  info.h_iterations = density(false);
#pragma omp parallel for schedule(static)
  for (std::size_t i = 0; i < p.n; ++i) {
    if (!p.active[i] || !p.is_gas(i)) continue;
    update_thermo(i);
    // alpha integrates over the physical time of the step that just ended
    update_viscosity(i, frame.factor(f_time, double(p.ti_begin[i]), double(ti_current)));
  }
  tree.update_h_max(p);
}

bool Engine::step_forces(StepInfo& info) {
  info = StepInfo();
  info.time = time();
  info.step = step_count;
  if (ti_current >= max_ticks) return false;
  integertime_t ti_next = next_sync_tick();
  if (exchange_) ti_next = integertime_t(exchange_(sync_tick, (long long)ti_next));  // all domains
  const double t_prev = time();
  drift_to(ti_next);
  std::size_t n_active = 0;
  for (std::size_t i = 0; i < p.n; ++i) {
    p.active[i] = (p.ti_begin[i] + bin_ticks(p.bin[i]) == ti_current) ? 1 : 0;
    n_active += p.active[i];
  }
  if (p.has_cd10) std::copy(p.div_v.begin(), p.div_v.end(), p.div_v_prev.begin());
  for (auto& m : modules_) {
    Timer t(diag.timers, m->name());
    m->step_start(*this);
  }
  updates_since_rebuild += (long long)n_active;
  if (exchange_) {
    density_across_domains(info);  // parallel/ghosts.cpp
  } else {
    rebuild_tree(false);
    density_phase(info);
  }
  {
    Timer t(diag.timers, "force");
    force();
  }
  gravity_forces(false, false);
  update_dpdt();
  info.time = time();
  info.dt = info.time - t_prev;
  info.n_active = n_active;
  in_step_ = true;
  for (auto& m : modules_) {
    Timer t(diag.timers, m->name());
    m->after_forces(*this);
  }
  return true;
}

void Engine::step_finish(StepInfo& info) {
  {
    Timer t(diag.timers, "timestep");
    const bool pm_sync = prm.gravity.long_range && (ti_current % bin_ticks(timebin_t(pm_bin()))) == 0;
    if (pm_sync && !gravity_state.pm_pending)
      throw std::logic_error("a long-range (PM) force is due at this step but was not set "
                             "(call set_long_range_acc in the step hook when long_range_due)");
    const double half_pm = 0.5 * double(bin_ticks(timebin_t(pm_bin())));
    if (gravity_state.pm_pending) {
      // Closing long-range half-kick of the PM step that ends now, with the NEW acceleration
      // (kick-drift-kick: the closing kick uses the force at the end of the step; every particle
      // is at a step boundary here since no bin exceeds the PM bin).
      std::copy(gravity_state.pm_new.begin(), gravity_state.pm_new.end(), p.pm_acc.begin());
      const double kg = frame.factor(f_grav, double(gravity_state.ti_pm_begin) + half_pm, double(ti_current));
      for (std::size_t k = 0; k < 3 * p.n; ++k) p.vel[k] += kg * p.pm_acc[k];
      gravity_state.ti_pm_begin = ti_current;
      update_dpdt();
    }
    // Conversions and spawns the modules asked for, before the kicks (engine.hpp).
    info.n_lifecycle = apply_lifecycle();
    if (info.n_lifecycle > 0) update_dpdt();
    assign_timesteps(gravity_state.pm_pending);
    if (gravity_state.pm_pending) {
      const double kg = frame.factor(f_grav, double(ti_current), double(ti_current) + half_pm);
      for (std::size_t k = 0; k < 3 * p.n; ++k) p.vel[k] += kg * p.pm_acc[k];  // opening half-kick
      gravity_state.pm_pending = false;
      gravity_state.pm_new.clear();
    }
    info.n_woken = limiter_wakeup();
  }
  in_step_ = false;
  fof_shared_.reset();  // the step's FoF groups (shared_fof) are not valid past it
  if (exchange_) remove_ghosts();  // parallel/ghosts.cpp
  for (auto& m : modules_) {
    Timer t(diag.timers, m->name());
    m->after_step(*this);
  }
  ++step_count;
  info.step = step_count;
  diag.last = info;
}

StepInfo Engine::step() {
  StepInfo info;
  if (step_forces(info)) step_finish(info);
  return info;
}

void Engine::check_hook_call(const char* what, const std::vector<std::uint32_t>& idx,
                             const std::vector<double>& values) const {
  const std::string w(what);
  if (!in_step_) throw std::logic_error(w + ": only valid inside a step hook");
  if (idx.size() != values.size()) throw std::invalid_argument(w + ": indices and values differ in length");
  for (std::size_t k = 0; k < idx.size(); ++k) {
    if (idx[k] >= p.n || !p.active[idx[k]])
      throw std::invalid_argument(w + ": particle " + std::to_string(idx[k]) + " is not active");
    if (!std::isfinite(values[k])) throw std::invalid_argument(w + ": non-finite value");
  }
}

void Engine::add_entropy_rate(const std::vector<std::uint32_t>& idx, const std::vector<double>& dAdt) {
  check_hook_call("add_entropy_rate", idx, dAdt);
  // Rates per unit physical time -> the engine's comoving rate (kick factor int a^-(3(g-1)/2+1) dt).
  const double conv = prm.cosmology.enabled ? 1.0 / (frame.cfac / frame.a) : 1.0;
  for (std::size_t k = 0; k < idx.size(); ++k) p.dAdt[idx[k]] += conv * dAdt[k];
}

void Engine::limit_timestep(const std::vector<std::uint32_t>& idx, const std::vector<double>& dt) {
  check_hook_call("limit_timestep", idx, dt);
  for (std::size_t k = 0; k < idx.size(); ++k) {
    if (!(dt[k] > 0.0)) throw std::invalid_argument("limit_timestep: time-step limits must be > 0");
    p.bin_limit[idx[k]] = std::min(p.bin_limit[idx[k]], bin_of_dt(dt[k]));
  }
}

Conserved Engine::conserved() const {
  Conserved c;
  for (std::size_t i = 0; i < p.n; ++i) {
    const double m = p.mass[i];
    const double* x = &p.pos[3 * i];
    const double* v = &p.vpred[3 * i];
    c.mass += m;
    for (int k = 0; k < 3; ++k) c.momentum[k] += m * v[k];
    c.angular_momentum[0] += m * (x[1] * v[2] - x[2] * v[1]);
    c.angular_momentum[1] += m * (x[2] * v[0] - x[0] * v[2]);
    c.angular_momentum[2] += m * (x[0] * v[1] - x[1] * v[0]);
    c.kinetic += 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    c.thermal += m * p.u_of(i, prm.hydro.gamma) * frame.hfac;  // physical u
  }
  return c;
}

std::size_t Engine::memory_bytes() {
  std::size_t b = 0;
  p.for_each_array([&](const char*, auto& v, int) {
    b += v.capacity() * sizeof(typename std::decay_t<decltype(v)>::value_type);
  });
  b += tree.nodes.capacity() * sizeof(TreeNode) + tree.leaves.capacity() * sizeof(std::int32_t);
  b += (mS_.capacity() + gravity_state.eps.capacity() + dpdt_.capacity()) * sizeof(double);
  b += gravity_state.moments.capacity() * sizeof(NodeMoments);
  b += tree.groups.capacity() * sizeof(std::int32_t);
  return b;
}

std::map<std::string, std::size_t> Engine::memory_breakdown() {
  std::map<std::string, std::size_t> b;
  auto owner_of = [&](const std::string& name) -> std::string {
    if (ModuleField* f = p.field(name)) return "module:" + f->owner;
    static const char* common[] = {"pos", "vel", "vpred", "mass", "ids", "type", "ti_begin", "bin", "active"};
    for (const char* c : common)
      if (name == c) return "particles:common";
    if (name == "gacc" || name == "pm_acc" || name == "pot") return "particles:gravity";
    return "particles:sph";
  };
  p.for_each_array([&](const char* name, auto& v, int) {
    b[owner_of(name)] += v.capacity() * sizeof(typename std::decay_t<decltype(v)>::value_type);
  });
  b["tree"] = tree.nodes.capacity() * sizeof(TreeNode) + tree.leaves.capacity() * sizeof(std::int32_t) +
              tree.groups.capacity() * sizeof(std::int32_t) + gravity_state.moments.capacity() * sizeof(NodeMoments);
  b["scratch"] = (mS_.capacity() + gravity_state.eps.capacity() + dpdt_.capacity() + gravity_state.pm_new.capacity()) *
                 sizeof(double);
  return b;
}

void Engine::compute_density_all() {
  std::fill(p.active.begin(), p.active.end(), 1);
  rebuild_tree();
  {
    Timer t(diag.timers, "density");
    xvol_free_ = true;  // every gas particle's x is recomputed below
    density(true);
    xvol_free_ = false;
  }
  for (std::size_t i = 0; i < p.n; ++i)
    if (p.is_gas(i)) update_thermo(i);
  tree.update_h_max(p);
  std::fill(p.active.begin(), p.active.end(), 0);
}

}  // namespace pesph
