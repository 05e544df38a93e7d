// The distributed step (docs/mpi.md): the density and force loops of a domain's active gas, and
// the short-range tree gravity of its active particles, run over its own particles plus ghosts,
// copies of the other domains' particles within reach (the SPH kernel support; r_cut of TreePM),
// which the Python layer (pesph.parallel.step) imports at the exchange points of the step. The
// pair loops and the tree walk gather into the active particle only, so nothing is sent back.
#include <chrono>
#include <stdexcept>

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
}

void Engine::density_across_domains(StepInfo& info) {
  // Wall seconds in the exchanges (communication and the Python bookkeeping around it).
  auto exchange = [this](int stage) {
    const auto t0 = std::chrono::steady_clock::now();
    const long long r = exchange_(stage, 0);
    diag.timers["exchange"] += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
  };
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
