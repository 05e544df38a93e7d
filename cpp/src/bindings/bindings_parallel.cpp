// Migration between domains (cpp/src/parallel/migrate.cpp): a set of particles out of an engine as
// a {array name: copy} dict holding every array the run uses (module fields by name), and such a
// dict into an engine. pesph.parallel.exchange moves the dicts between MPI ranks.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <nanobind/stl/function.h>

#include <set>
#include <string>
#include <type_traits>

#include "bindings_views.hpp"
#include "pesph/engine.hpp"
#include "pesph/parallel/halo.hpp"
#include "pesph/subgrid/enrichment.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using pesph::Engine;

namespace {

void mark_ghosts(Engine& e, std::size_t first, std::size_t count);

nb::dict export_particles(Engine& e, const std::vector<std::uint32_t>& idx, nb::object names) {
  for (const auto i : idx)
    if (i >= e.p.n) throw std::out_of_range("export_particles: index " + std::to_string(i) + " out of range");
  std::set<std::string> only;
  if (!names.is_none())
    for (auto n : names) only.insert(nb::cast<std::string>(n));
  nb::dict d;
  e.p.for_each_array([&](const char* name, auto& v, int dim) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    if (v.empty() && !e.p.uses(name)) return;  // not used by this run
    if (!names.is_none() && !only.count(name)) return;
    std::vector<T> rows(idx.size() * std::size_t(dim));
    for (std::size_t k = 0; k < idx.size(); ++k)
      for (int c = 0; c < dim; ++c) rows[k * dim + c] = v[std::size_t(idx[k]) * dim + c];
    d[name] = pesph::bindings::copy_to_numpy(rows.data(), idx.size(), dim);
  });
  return d;
}

void import_particles(Engine& e, nb::dict d, bool ghost, bool partial) {
  if (partial && !ghost)
    throw std::invalid_argument("import_particles: partial rows only as ghosts");
  if (!d.contains("ids")) throw std::invalid_argument("import_particles: no 'ids' array");
  auto ids = nb::cast<nb::ndarray<const std::uint64_t, nb::c_contig, nb::device::cpu>>(d["ids"]);
  const std::size_t count = ids.ndim() == 0 ? 0 : ids.shape(0);
  // Check every name first, so that a mismatch leaves the engine untouched.
  std::set<std::string> used;
  e.p.for_each_array([&](const char* name, auto& v, int) {
    if (!v.empty() || e.p.uses(name)) used.insert(name);
  });
  for (auto [key, value] : d) {
    const std::string name = nb::cast<std::string>(key);
    if (!used.count(name))
      throw std::invalid_argument("import_particles: array '" + name + "' is not used by this engine "
                                  "(the ranks declared different module fields?)");
  }
  for (const auto& name : used)
    if (!partial && !d.contains(name.c_str()))
      throw std::invalid_argument("import_particles: array '" + name + "' is missing");
  for (const char* name : {"pos", "mass", "type"})
    if (partial && !d.contains(name))
      throw std::invalid_argument(std::string("import_particles: partial ghost rows need '") + name + "'");
  std::vector<std::pair<std::string, nb::object>> arrays;
  e.p.for_each_array([&](const char* name, auto& v, int dim) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    if (!used.count(name) || !d.contains(name)) return;
    (void)pesph::bindings::from_array<T>(d[name], count * std::size_t(dim), name);  // type and size
  });
  const std::size_t first = e.append_particles(count);
  e.p.for_each_array([&](const char* name, auto& v, int dim) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    if (!used.count(name)) return;
    if (!d.contains(name)) {  // partial ghost rows: the arrays not sent are zero
      std::fill(v.begin() + first * std::size_t(dim), v.begin() + (first + count) * std::size_t(dim), T{});
      return;
    }
    auto arr = nb::cast<nb::ndarray<const T, nb::c_contig, nb::device::cpu>>(d[name]);
    std::copy(arr.data(), arr.data() + count * std::size_t(dim), v.begin() + first * std::size_t(dim));
  });
  if (ghost) mark_ghosts(e, first, count);
}

/// Ghost rows take part in the SPH sums only: never active here, whatever their owner says.
void mark_ghosts(Engine& e, std::size_t first, std::size_t count) {
  if (!e.p.has_ghosts) throw std::logic_error("ghosts are only used by a distributed step (set_exchange)");
  for (std::size_t i = first; i < first + count; ++i) {
    e.p.ghost[i] = 1;
    e.p.active[i] = 0;
  }
}

/// Overwrite ghost rows idx with the rows of an export_particles dict (every used array; with
/// `partial`, only the arrays the dict holds, and the active flags as given).
void update_ghosts(Engine& e, const std::vector<std::uint32_t>& idx, nb::dict d, bool partial) {
  for (const auto i : idx)
    if (i >= e.p.n || !e.p.ghost[i])
      throw std::invalid_argument("update_ghosts: row " + std::to_string(i) + " is not a ghost");
  e.p.for_each_array([&](const char* name, auto& v, int dim) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    if (v.empty()) return;
    if (partial && !d.contains(name)) return;
    if (!d.contains(name)) throw std::invalid_argument(std::string("update_ghosts: array '") + name + "' is missing");
    const auto rows = pesph::bindings::from_array<T>(d[name], idx.size() * std::size_t(dim), name);
    for (std::size_t k = 0; k < idx.size(); ++k)
      for (int c = 0; c < dim; ++c) v[std::size_t(idx[k]) * dim + c] = rows[k * dim + c];
  });
  for (const auto i : idx) {
    e.p.ghost[i] = 1;
    if (!partial) e.p.active[i] = 0;
  }
}

}  // namespace

void bind_parallel(nb::class_<Engine>& cls) {
  cls.def("export_particles", &export_particles, "idx"_a, "names"_a = nb::none(),
          "Copies of every array the run uses (module fields by name; or only those in names) for "
          "particles idx, as {name: array}; between steps (docs/mpi.md).")
      .def("import_particles", &import_particles, "arrays"_a, "ghost"_a = false, "partial"_a = false,
           "Append the particles of an export_particles dict (every used array, no others); call "
           "after_migration() once all imports and removals are done. ghost=True: as ghosts (inside "
           "the distributed step's import_ghosts exchange); partial=True (ghosts only): the arrays "
           "given, at least pos, mass and type, the others zero (the tree walk's ghosts of "
           "collisionless particles).")
      .def_rw("next_id", &Engine::next_id, "ID of the next spawned particle")
      .def_rw("id_stride", &Engine::id_stride,
              "step between spawned IDs (the number of ranks in a run across domains)")
      .def("update_ghosts", &update_ghosts, "idx"_a, "arrays"_a, "partial"_a = false,
           "Overwrite ghost rows idx with an export_particles dict (the update_ghosts exchange); "
           "partial: only the arrays given (the limiter's exchanges).")
      .def_prop_ro("limiter_limit", [](Engine& e) { return pesph::bindings::view<pesph::timebin_t, true>(e, e.limiter_limit_, 1); },
                   nb::keep_alive<0, 1>(), "writable: the bin limits of the limiter's current round (exchanges only)")
      .def_prop_ro("limiter_source", [](Engine& e) { return pesph::bindings::view<std::uint8_t, true>(e, e.limiter_source_, 1); },
                   nb::keep_alive<0, 1>(), "writable: the sources of the limiter's next round (exchanges only)")
      .def("set_exchange",
           [](Engine& e, nb::object fn) {
             if (fn.is_none()) {
               e.set_exchange(nullptr);
               return;
             }
             // fn is called with the engine's own Python object (found, not held), so that fn
             // need not keep a reference to the engine: no reference cycle through the callback.
             auto holder = std::make_shared<nb::object>(fn);
             Engine* self = &e;
             e.set_exchange([holder, self](int stage, long long value) -> long long {
               nb::gil_scoped_acquire gil;
               return nb::cast<long long>((*holder)(nb::find(self), stage, value));
             });
           },
           "fn"_a.none(),
           "Run the following steps across domains: fn(engine, stage, value) -> int is called at the exchange "
           "points (Engine.ExchangeStage; pesph.parallel.step); None: back to a serial step.")
      .def_prop_ro("distributed", &Engine::distributed)
      .def_prop_ro("active_flags", [](Engine& e) { return pesph::bindings::view<std::uint8_t, true>(e, e.p.active, 1); },
                   nb::keep_alive<0, 1>(), "writable view of the active flags (the exchanges of Engine.wake)")
      .def_prop_ro("vel_kicked", [](Engine& e) { return pesph::bindings::view(e, e.p.vel, 3); }, nb::keep_alive<0, 1>(),
                   "velocities at the last kick (Engine.vel: predicted to the current time)")
      .def("enrichment_deposit",
           [](Engine& e, const std::vector<std::uint32_t>& gas, const std::vector<double>& dm,
              const std::vector<double>& d_el, const std::vector<double>& v, const std::vector<double>& vpred) {
             pesph::enrichment_deposit(e.p, gas, dm, d_el, v, vpred);
           },
           "gas"_a, "dm"_a, "d_el"_a, "v"_a, "vpred"_a,
           "Mix stellar returns into gas rows (cpp/include/pesph/subgrid/enrichment.hpp; d_el: 7 element "
           "masses per deposit, v and vpred: 3 per deposit, flattened); between steps.")
      .def("take_mass",
           [](Engine& e, const std::vector<std::uint32_t>& rows, const std::vector<double>& amount) {
             if (amount.size() != rows.size()) throw std::invalid_argument("take_mass: one amount per row");
             for (std::size_t k = 0; k < rows.size(); ++k) {
               if (rows[k] >= e.p.n) throw std::out_of_range("take_mass: row out of range");
               if (!(e.p.mass[rows[k]] - amount[k] > 0.0))
                 throw std::invalid_argument("take_mass: particle ID " + std::to_string(e.p.ids[rows[k]]) +
                                             " would have no mass left");
             }
             for (std::size_t k = 0; k < rows.size(); ++k) e.p.mass[rows[k]] -= amount[k];
           },
           "rows"_a, "amount"_a, "Subtract code mass from particle rows (the stars' side of a return); between steps.")
      .def_prop_ro("ghost", [](Engine& e) { return pesph::bindings::view(e, e.p.ghost, 1); }, nb::keep_alive<0, 1>(),
                   "1 for ghost rows (copies of other domains' particles, inside a distributed step)")
      .def("remove_ghosts", &Engine::remove_ghosts, nb::call_guard<nb::gil_scoped_release>())
      .def("remove_particles", &Engine::remove_particles, "idx"_a, nb::call_guard<nb::gil_scoped_release>(),
           "Remove particles idx (the others keep their order); between steps.")
      .def("after_migration", &Engine::after_migration, nb::call_guard<nb::gil_scoped_release>(),
           "Rebuild the tree (and gravity's softenings) after removals and imports.");
}

void bind_parallel_functions(nb::module_& m) {
  using Arr = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
  using IArr = nb::ndarray<const std::int64_t, nb::c_contig, nb::device::cpu>;
  m.def(
      "halo_targets",
      [](Arr pos, Arr radius, IArr own_cube, Arr corner, Arr side, IArr domain, std::int64_t rank,
         double box, nb::object mask) {
        const std::size_t n = pos.ndim() == 0 ? 0 : pos.shape(0);
        if (pos.size() != 3 * n) throw std::invalid_argument("halo_targets: pos must be (N, 3)");
        const bool scalar = radius.size() == 1;
        if (!scalar && radius.size() != n) throw std::invalid_argument("halo_targets: one radius or one per particle");
        if (own_cube.size() != n) throw std::invalid_argument("halo_targets: own_cube must have N entries");
        const std::size_t nc = side.size();
        if (corner.size() != 3 * nc || domain.size() != nc)
          throw std::invalid_argument("halo_targets: corner (C, 3), side (C) and domain (C) must agree");
        std::vector<std::uint8_t> mk;
        if (!mask.is_none()) {
          auto m8 = nb::cast<nb::ndarray<const bool, nb::c_contig, nb::device::cpu>>(mask);
          if (m8.size() != nc) throw std::invalid_argument("halo_targets: mask must have one entry per cube");
          mk.assign(m8.data(), m8.data() + nc);
        }
        std::vector<std::int64_t> idx, dom;
        {
          nb::gil_scoped_release release;
          pesph::halo_targets(pos.data(), n, radius.data(), scalar, own_cube.data(),
                              pesph::HaloCubes{corner.data(), side.data(), domain.data(), nc},
                              mk.empty() ? nullptr : mk.data(), rank, box, idx, dom);
        }
        return nb::make_tuple(pesph::bindings::copy_to_numpy(idx.data(), idx.size(), 1),
                              pesph::bindings::copy_to_numpy(dom.data(), dom.size(), 1));
      },
      "pos"_a, "radius"_a, "own_cube"_a, "corner"_a, "side"_a, "domain"_a, "rank"_a, "box"_a,
      "mask"_a = nb::none(),
      "(particle index, domain) pairs of the halo (cpp/src/parallel/halo.cpp): particle i within "
      "radius (one, or one per particle) of a cube of another domain (the cubes flagged in mask), "
      "sorted by domain then index; box > 0: periodic side, else open. Used by "
      "pesph.parallel.ghosts.export_targets.");
}

