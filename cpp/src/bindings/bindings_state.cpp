// Restart state of the engine: every particle array (module fields included), the timeline,
// the tree topology (so that a continuation keeps the same hierarchy between full rebuilds and
// stays bit for bit identical), the subgrid modules and the lifecycle counters.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/unique_ptr.h>

#include <memory>
#include <type_traits>

#include "bindings_views.hpp"
#include "pesph/engine.hpp"

namespace nb = nanobind;
using pesph::Engine;
using pesph::EngineParams;
using pesph::bindings::copy_to_numpy;
using pesph::bindings::from_array;

nb::dict subgrid_state(Engine& e);                           // bindings_subgrid.cpp
void restore_subgrid_fields(Engine& e, nb::dict state);
void restore_subgrid_modules(Engine& e, nb::dict state);

nb::dict engine_state(Engine& e, bool views) {
  nb::dict d;
  e.p.for_each_array([&](const char* name, auto& v, int dim) {
    d[name] = views ? pesph::bindings::view(e, v, dim)
                    : copy_to_numpy(v.data(), v.size() / std::size_t(dim), dim);
  });
  d["ti_current"] = e.ti_current;
  d["step_count"] = e.step_count;
  d["ti_pm_begin"] = e.gravity_state.ti_pm_begin;
  d["updates_since_rebuild"] = e.updates_since_rebuild;
  // The tree topology (the particle order is in the arrays): a restart continues with
  // the same hierarchy between full rebuilds, bit for bit.
  {
    const auto& nd = e.tree.nodes;
    std::vector<std::int64_t> topo(4 * nd.size());
    for (std::size_t k = 0; k < nd.size(); ++k) {
      topo[4 * k] = nd[k].first; topo[4 * k + 1] = nd[k].count;
      topo[4 * k + 2] = nd[k].child_first; topo[4 * k + 3] = nd[k].n_children;
    }
    d["tree_topology"] = copy_to_numpy(topo.data(), nd.size(), 4);
    std::vector<std::int64_t> lv(e.tree.leaves.begin(), e.tree.leaves.end());
    d["tree_leaves"] = copy_to_numpy(lv.data(), lv.size(), 1);
  }
  d["pm_initialised"] = e.gravity_state.pm_initialised;
  d["n"] = e.p.n;
  d.update(subgrid_state(e));
  return d;
}

std::unique_ptr<Engine> engine_from_state(const EngineParams& prm, nb::dict state) {
  auto e = std::make_unique<Engine>(prm);
  const auto n = nb::cast<std::size_t>(state["n"]);
  e->p.resize(n);
  restore_subgrid_fields(*e, state);
  e->p.for_each_array([&](const char* name, auto& v, int dim) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    if (!e->p.uses(name)) return;  // not used by this run: stays empty
    if (!state.contains(name) && std::string(name) == "dE_dA") return;  // older states: diagnostic only
    if (!state.contains(name) && std::string(name) == "bin_limit") {
      // older states hold the time-step cap as dt_limit; between steps it caps nothing that is
      // read before the particle's next force evaluation sets it again
      if constexpr (std::is_same_v<T, pesph::timebin_t>) v.assign(n, pesph::timebin_t(pesph::max_bin));
      return;
    }
    if (!state.contains(name))
      throw std::invalid_argument(std::string("restart state lacks array '") + name + "'");
    nb::object arr = state[name];
    if constexpr (std::is_same_v<T, float>)  // single-precision diagnostics (double in older states)
      arr = nb::module_::import_("numpy").attr("ascontiguousarray")(arr, "float32");
    v = from_array<T>(arr, n * std::size_t(dim), name);
  });
  e->ti_current = nb::cast<pesph::integertime_t>(state["ti_current"]);
  e->step_count = nb::cast<long long>(state["step_count"]);
  auto& gs = e->gravity_state;
  if (state.contains("ti_pm_begin")) gs.ti_pm_begin = nb::cast<pesph::integertime_t>(state["ti_pm_begin"]);
  if (state.contains("pm_initialised")) gs.pm_initialised = nb::cast<bool>(state["pm_initialised"]);
  // The tree is rebuilt at the start of every step; rebuild it now too so that
  // diagnostics that walk it work before the first step.
  if (state.contains("updates_since_rebuild"))
    e->updates_since_rebuild = nb::cast<long long>(state["updates_since_rebuild"]);
  if (state.contains("tree_topology") && state.contains("tree_leaves")) {
    auto topo = nb::cast<nb::ndarray<const std::int64_t, nb::c_contig, nb::device::cpu>>(state["tree_topology"]);
    auto lv = nb::cast<nb::ndarray<const std::int64_t, nb::c_contig, nb::device::cpu>>(state["tree_leaves"]);
    const std::size_t nn = topo.ndim() == 2 ? topo.shape(0) : 0;
    e->tree.nodes.assign(nn, pesph::TreeNode());
    for (std::size_t k = 0; k < nn; ++k) {
      auto& nd = e->tree.nodes[k];
      nd.first = std::uint32_t(topo.data()[4 * k]); nd.count = std::uint32_t(topo.data()[4 * k + 1]);
      nd.child_first = std::int32_t(topo.data()[4 * k + 2]); nd.n_children = std::int32_t(topo.data()[4 * k + 3]);
      if (std::size_t(nd.first) + nd.count > n || nd.child_first >= std::int32_t(nn))
        throw std::invalid_argument("restart state: inconsistent tree topology");
    }
    e->tree.leaves.assign(lv.data(), lv.data() + lv.size());
    e->tree.refresh(e->p, e->prm);
  } else {
    e->tree.build(e->p, e->prm);
  }
  e->frame.set_epoch(e->ti_current);
  restore_subgrid_modules(*e, state);
  return e;
}
