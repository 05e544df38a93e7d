// The distributed step (docs/mpi.md): the density and force loops of a domain's active gas, and
// the short-range tree gravity of its active particles, run over its own particles plus ghosts,
// copies of the other domains' particles within reach (the SPH kernel support; r_cut of TreePM),
// which the Python layer (pesph.parallel.step) imports at the exchange points of the step. The
// pair loops and the tree walk gather into the active particle only, so nothing is sent back.
#include <algorithm>
#include <chrono>
#include <numeric>
#include <stdexcept>
#include <vector>

#include "pesph/engine.hpp"

namespace pesph {

void Engine::set_exchange(ExchangeFn fn) {
  // TreePM crosses domains: the tree force vanishes beyond r_cut, so the ghosts within r_cut of a
  // domain (pesph.parallel.step imports them, every type) complete its tree walk, and the PM mesh
  // is summed over the ranks (pesph.cosmology.pm_coupling). A tree force without that cut (open
  // boundaries) would need every other domain's multipoles: not built.
  if (fn && prm.gravity.enabled && !prm.gravity.long_range)
    throw std::invalid_argument("distributed step: gravity crosses domains only as TreePM in a "
                                "periodic box (docs/mpi.md)");
  exchange_ = std::move(fn);
  if (exchange_ && !p.has_ghosts) {
    p.has_ghosts = true;
    p.ghost.assign(p.n, 0);
  }
}

void Engine::remove_ghosts() {
  if (!p.has_ghosts) return;
  std::vector<std::uint32_t> keep;
  keep.reserve(p.n);
  for (std::size_t i = 0; i < p.n; ++i)
    if (!p.ghost[i]) keep.push_back(std::uint32_t(i));
  if (keep.size() == p.n) return;
  p.permute(keep);
  p.grow(keep.size());
  tree.build(p, prm);
  updates_since_rebuild = 0;
  tree.update_h_max(p);
  // dw/dt is held by the engine, not the particles: recomputed for the rows as they are now
  // (the same values: it is a function of the accelerations, kept current by update_dpdt)
  if (!dpdt_.empty()) update_dpdt();
}

namespace {
// One exchange call, its wall seconds (communication and the Python bookkeeping around it) added
// to the engine's "exchange" timer.
long long timed_exchange(Engine& e, int stage, long long value) {
  const auto t0 = std::chrono::steady_clock::now();
  const long long r = e.exchange_call(stage, value);
  e.diag.timers["exchange"] += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}
}  // namespace

void Engine::density_across_domains(StepInfo& info) {
  auto exchange = [this](int stage) { return timed_exchange(*this, stage, 0); };
  exchange(import_ghosts);
  rebuild_tree(true);  // the ghosts join the tree
  density_phase(info);
  if (exchange(check_ghosts) != 0)
    throw std::runtime_error("distributed step: the kernel support of an active particle grew past "
                             "the imported halo in one step (raise the halo margin)");
  exchange(update_ghosts);  // the force loop reads the ghosts' new density-loop values
  tree.update_h_max(p);
}

}  // namespace pesph

namespace pesph {

void Engine::wake_across_domains(const std::vector<std::uint32_t>& idx) {
  // The serial wake (integration/timestep.cpp; Durier & Dalla Vecchia 2012, Huang et al. 2019
  // §2.5) with the exchanges of the step, so that a woken particle's density and force see its
  // neighbours on other ranks: every rank calls it at the same point (winds.cpp after_step; the
  // ghosts of the step are gone by then), with its own woken particles, possibly none.
  //   1. the number woken over the ranks (wake_sum): none anywhere, nothing to do;
  //   2. PESPH: the gas whose pressure sum Y holds a woken particle's new entropy is found where
  //      the woken particle lives (the halo of its domain holds every such pair, as in the
  //      step), ghosts among it are marked at their owners (wake_near), and it is recomputed too;
  //   3. the halo of the active set (import_ghosts, value 1: no migration, since nothing moved
  //      since the step's import, and no gravity ghosts: feedback leaves gravity unchanged),
  //      density of the active set, check_ghosts, update_ghosts, the force of the woken gas;
  //   4. the new steps and the limiter cascade (its own exchanges), ghosts removed.
  // The tree builds permute the rows: the woken particles are followed by ID, and the rows are
  // back in their order on return (the caller holds row indices).
  auto exchange = [this](int stage, long long value) { return timed_exchange(*this, stage, value); };
  long long n_gas = 0;
  for (auto j : idx) n_gas += p.is_gas(j) ? 1 : 0;
  const long long n_all = exchange(wake_sum, (long long)idx.size());
  if (n_all == 0) return;
  const long long n_gas_all = exchange(wake_sum, n_gas);
  remove_ghosts();  // none between steps; a call from inside a step would find the step's
  const std::vector<std::uint64_t> order_ids(p.ids.begin(), p.ids.begin() + std::ptrdiff_t(p.n));
  std::vector<std::uint64_t> woken_ids;
  for (auto j : idx) woken_ids.push_back(p.ids[j]);
  std::sort(woken_ids.begin(), woken_ids.end());
  // rows of the woken particles now (own rows only)
  auto mark_woken = [&](std::uint8_t value) {
    for (std::size_t i = 0; i < p.n; ++i)
      if (!p.ghost[i] && std::binary_search(woken_ids.begin(), woken_ids.end(), p.ids[i])) p.active[i] = value;
  };
  for (auto j : idx) close_step_now(j);
  std::fill(p.active.begin(), p.active.end(), 0);
  mark_woken(1);
  if (n_gas_all > 0) {
    const auto t0 = std::chrono::steady_clock::now();
    if (prm.hydro.formulation_e == Formulation::pressure_entropy) {
      exchange(import_ghosts, 1);
      rebuild_tree(true);
      tree.update_h_max(p);
      std::vector<std::uint8_t> near;
      pairs_of_sources(*this, p.active, near);
      for (std::size_t k = 0; k < p.n; ++k)
        if (near[k] && p.is_gas(k) && !p.active[k]) p.active[k] = p.ghost[k] ? 2 : 1;
      exchange(wake_near, 0);  // ghosts marked 2 -> their owners' rows active; ghost marks cleared
      for (std::size_t k = 0; k < p.n; ++k)
        if (p.ghost[k]) p.active[k] = 0;
      remove_ghosts();
    }
    exchange(import_ghosts, 1);
    rebuild_tree(true);
    density(false);
    for (std::size_t k = 0; k < p.n; ++k)
      if (p.active[k] && p.is_gas(k)) update_thermo(k);
    if (exchange(check_ghosts, 0) != 0)
      throw std::runtime_error("wake across domains: the kernel support of a woken particle grew past "
                               "the imported halo (raise the halo margin)");
    exchange(update_ghosts, 0);
    tree.update_h_max(p);
    std::fill(p.active.begin(), p.active.end(), 0);
    mark_woken(1);
    force();
    update_dpdt();
    ++diag.wake_force_calls;
    diag.timers["force"] += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  for (std::size_t i = 0; i < p.n; ++i)
    if (p.active[i]) open_step_now(i, std::min(p.bin[i], criteria_bin(i)));
  if (prm.time_integration.limiter) limiter_wakeup();
  std::fill(p.active.begin(), p.active.end(), 0);
  remove_ghosts();
  // the rows in their order of entry (the same Morton order in a periodic box, where the builds
  // above leave it unchanged; restored explicitly otherwise)
  if (!std::equal(order_ids.begin(), order_ids.end(), p.ids.begin())) {
    std::vector<std::uint32_t> by_id(p.n);
    std::iota(by_id.begin(), by_id.end(), 0u);
    std::sort(by_id.begin(), by_id.end(), [&](std::uint32_t a, std::uint32_t b) { return p.ids[a] < p.ids[b]; });
    std::vector<std::uint32_t> back(p.n);
    for (std::size_t k = 0; k < p.n; ++k) {
      const auto it = std::lower_bound(by_id.begin(), by_id.end(), order_ids[k],
                                       [&](std::uint32_t r, std::uint64_t id) { return p.ids[r] < id; });
      back[k] = *it;
    }
    p.permute(back);
    tree.build(p, prm);
    tree.update_h_max(p);
    if (!dpdt_.empty()) update_dpdt();
  }
}

}  // namespace pesph
