// Python bindings of the subgrid seam: module fields, C++ modules, the particle lifecycle and
// the source -> gas neighbour primitives (engine.hpp, subgrid/module.hpp).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/map.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cstdio>
#include <cstring>

#include "pesph/engine.hpp"
#include "pesph/subgrid/fof.hpp"
#include "bindings_views.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using pesph::Engine;

namespace {

template <class T>
nb::object to_numpy(const std::vector<T>& v) {
  T* data = new T[std::max<std::size_t>(v.size(), 1)];
  std::memcpy(data, v.data(), sizeof(T) * v.size());
  nb::capsule owner(data, [](void* ptr) noexcept { delete[] static_cast<T*>(ptr); });
  std::size_t shape[1] = {v.size()};
  return nb::cast(nb::ndarray<nb::numpy, T>(data, 1, shape, owner));
}

nb::object field_view(Engine& e, const std::string& name) {
  pesph::ModuleField* f = e.p.field(name);
  if (f == nullptr) {
    std::string list;
    for (const auto& g : e.p.fields) list += (list.empty() ? "" : ", ") + g->name;
    throw nb::key_error(("no module field '" + name + "' (declared: " + (list.empty() ? "none" : list) + ")").c_str());
  }
  return pesph::bindings::view<double, true>(e, f->data, f->dim);
}

nb::dict field_spec(const pesph::ModuleField& f) {
  nb::dict d;
  d["name"] = f.name;
  d["owner"] = f.owner;
  d["dim"] = f.dim;
  d["output"] = f.output;
  d["type_mask"] = int(f.type_mask);
  d["initial"] = f.initial;
  return d;
}

std::uint8_t mask_of(const std::vector<int>& types) {
  std::uint8_t m = 0;
  for (int t : types) {
    if (t < 0 || t > 5) throw std::invalid_argument("module field: particle types must be in 0-5");
    m = std::uint8_t(m | (1u << t));
  }
  return m;
}

Engine::FieldValues field_values(nb::dict set) {
  Engine::FieldValues out;
  for (auto [k, v] : set) out.emplace_back(nb::cast<std::string>(k), nb::cast<double>(v));
  return out;
}

std::vector<std::string> sorted_keys(nb::dict d) {
  std::vector<std::string> keys;
  for (auto [k, v] : d) keys.push_back(nb::cast<std::string>(k));
  std::sort(keys.begin(), keys.end());
  return keys;
}

}  // namespace

/// Restart state of the seam: field specifications (their data are engine arrays), the modules
/// with their parameters and scalar state, the lifecycle counters.
nb::dict subgrid_state(Engine& e) {
  // Dicts keyed "NNN_name" (restart files store dicts as HDF5 groups; the index keeps the order).
  auto key = [](std::size_t k, const std::string& name) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "%03zu_", k);
    return std::string(buf) + name;
  };
  nb::dict d;
  nb::dict specs;
  for (std::size_t k = 0; k < e.p.fields.size(); ++k) specs[key(k, e.p.fields[k]->name).c_str()] = field_spec(*e.p.fields[k]);
  d["module_fields"] = specs;
  nb::dict mods;
  for (std::size_t k = 0; k < e.modules().size(); ++k) {
    nb::dict m;
    m["name"] = e.modules()[k]->name();
    m["params"] = e.module_params()[k];
    m["state"] = e.modules()[k]->get_state();
    mods[key(k, e.modules()[k]->name()).c_str()] = m;
  }
  d["modules"] = mods;
  d["next_id"] = e.next_id;
  d["n_spawned"] = e.n_spawned;
  d["n_converted"] = e.n_converted;
  d["n_removed"] = e.n_removed;
  return d;
}

void restore_subgrid_fields(Engine& e, nb::dict state) {
  if (!state.contains("module_fields")) return;
  for (const auto& k : sorted_keys(nb::cast<nb::dict>(state["module_fields"]))) {
    nb::dict f = nb::cast<nb::dict>(nb::cast<nb::dict>(state["module_fields"])[k.c_str()]);
    e.p.declare_field(nb::cast<std::string>(f["name"]), nb::cast<std::string>(f["owner"]), nb::cast<int>(f["dim"]),
                      nb::cast<bool>(f["output"]), std::uint8_t(nb::cast<int>(f["type_mask"])),
                      nb::cast<double>(f["initial"]));
  }
}

void restore_subgrid_modules(Engine& e, nb::dict state) {
  if (state.contains("next_id")) e.next_id = nb::cast<std::uint64_t>(state["next_id"]);
  else
    for (std::size_t i = 0; i < e.p.n; ++i) e.next_id = std::max<std::uint64_t>(e.next_id, e.p.ids[i] + 1);
  if (state.contains("n_spawned")) e.n_spawned = nb::cast<long long>(state["n_spawned"]);
  if (state.contains("n_converted")) e.n_converted = nb::cast<long long>(state["n_converted"]);
  if (state.contains("n_removed")) e.n_removed = nb::cast<long long>(state["n_removed"]);
  if (!state.contains("modules")) return;
  for (const auto& k : sorted_keys(nb::cast<nb::dict>(state["modules"]))) {
    nb::dict m = nb::cast<nb::dict>(nb::cast<nb::dict>(state["modules"])[k.c_str()]);
    auto& mod = e.add_module(nb::cast<std::string>(m["name"]), nb::cast<pesph::ModuleParams>(m["params"]));
    mod.set_state(nb::cast<std::map<std::string, double>>(m["state"]));
  }
}

void bind_subgrid(nb::class_<Engine>& cls) {
  cls.def("friends_of_friends",
          [](Engine& e, double link, bool shared) {
            if (shared) {
              const pesph::FofResult* r;
              {
                nb::gil_scoped_release g;
                r = &e.shared_fof(link);
              }
              return nb::make_tuple(to_numpy(r->root), to_numpy(r->group_mass));
            }
            pesph::FofResult r;
            {
              nb::gil_scoped_release g;
              r = pesph::friends_of_friends(e, link);
            }
            return nb::make_tuple(to_numpy(r.root), to_numpy(r.group_mass));
          },
          "linking_length"_a, "shared"_a = false,
          "Friends-of-friends groups of all particles at the current positions (inside a step hook, "
          "where the tree holds every particle): (root, group_mass), per particle in engine order "
          "the smallest index of its group and the group's total mass (subgrid/fof.hpp). "
          "shared=True: the step's one find for this linking length (Engine::shared_fof), which "
          "the C++ modules of the step (tracking) may already have run.");
  cls.def("fof_due", &Engine::fof_due, "interval"_a,
          "Inside a step: whether an on-the-fly galaxy find is due (the first step; every "
          "`interval` steps when > 0, else every PM step, or every step without a PM).");
  cls.def_prop_ro("fof_finds", [](const Engine& e) { return e.diag.fof_finds; },
                  "On-the-fly FoF finds run through the shared step result so far (diagnostic).");
  cls.def("declare_field",
          [](Engine& e, const std::string& name, const std::string& owner, int dim, bool output,
             std::vector<int> types, double initial) {
            e.p.declare_field(name, owner, dim, output, mask_of(types), initial);
          },
          "name"_a, "owner"_a, "dim"_a = 1, "output"_a = false, "types"_a = std::vector<int>{0},
          "initial"_a = 0.0,
          "Declare a per-particle module field (idempotent for the same owner and dim). The engine "
          "permutes, grows, restarts it with its own arrays; `output` fields go into snapshots "
          "for the particle `types`.")
      .def("field", &field_view, "name"_a, nb::keep_alive<0, 1>(),
           "Writable zero-copy view of a module field, in engine order (N, or N x dim).")
      .def_prop_ro("field_specs",
                   [](const Engine& e) {
                     nb::list out;
                     for (const auto& f : e.p.fields) out.append(field_spec(*f));
                     return out;
                   })
      .def_prop_ro("generation", [](const Engine& e) { return e.p.generation; },
                   "Counts up whenever the particle number changes or the storage moves: views taken "
                   "before are stale (pesph.particles.ParticleViews checks it).")
      .def("add_module", [](Engine& e, const std::string& name, pesph::ModuleParams params) { e.add_module(name, params); },
           "name"_a, "params"_a = pesph::ModuleParams{},
           "Create and attach the registered C++ subgrid module `name` (before stepping).")
      .def_prop_ro("modules",
                   [](const Engine& e) {
                     nb::list out;
                     for (const auto& m : e.modules()) out.append(m->name());
                     return out;
                   })
      .def("module_diagnostics",
           [](const Engine& e) {
             nb::dict d;
             for (const auto& m : e.modules()) d[m->name().c_str()] = m->diagnostics();
             return d;
           })
      .def_static("registered_modules",
                  []() {
                    nb::list out;
                    for (const auto& [k, f] : pesph::module_registry()) out.append(k);
                    return out;
                  })
      .def("request_convert",
           [](Engine& e, std::uint32_t i, int type, nb::dict set) { e.request_convert(i, std::uint8_t(type), field_values(set)); },
           "i"_a, "type"_a, "set"_a = nb::dict(),
           "Inside a step hook: turn active particle i into `type` before the kicks.")
      .def("request_spawn",
           [](Engine& e, std::uint32_t i, double mass, int type, nb::dict set) {
             return e.request_spawn(i, mass, std::uint8_t(type), field_values(set));
           },
           "parent"_a, "mass"_a, "type"_a = 4, "set"_a = nb::dict(),
           "Inside a step hook: split a particle of `mass` and `type` off active particle `parent`; "
           "returns the new particle's ID.")
      .def("request_remove", [](Engine& e, std::uint32_t i) { e.request_remove(i); }, "i"_a)
      .def_prop_ro("lifecycle_counts",
                   [](const Engine& e) {
                     nb::dict d;
                     d["spawned"] = e.n_spawned;
                     d["converted"] = e.n_converted;
                     d["removed"] = e.n_removed;
                     d["next_id"] = e.next_id;
                     return d;
                   })
      .def("gas_neighbours",
           [](const Engine& e, std::vector<std::uint32_t> src, std::vector<double> radius) {
             std::vector<std::size_t> off;
             std::vector<std::uint32_t> j;
             std::vector<double> r2;
             {
               nb::gil_scoped_release r;
               e.gas_neighbours(src, radius, off, j, r2);
             }
             return nb::make_tuple(to_numpy(off), to_numpy(j), to_numpy(r2));
           },
           "sources"_a, "radius"_a,
           "Gas neighbours within radius of each source: (offsets, j, r2) in CSR form.")
      .def("nearest_gas_weights",
           [](const Engine& e, std::vector<std::uint32_t> src, int n_ngb) {
             std::vector<std::size_t> off;
             std::vector<std::uint32_t> j;
             std::vector<double> w, H;
             {
               nb::gil_scoped_release r;
               e.nearest_gas_weights(src, n_ngb, off, j, w, H);
             }
             return nb::make_tuple(to_numpy(off), to_numpy(j), to_numpy(w), to_numpy(H));
           },
           "sources"_a, "n_ngb"_a,
           "The n_ngb nearest gas neighbours of each source with normalised kernel weights: "
           "(offsets, j, w, H).")
      .def("distribute_to_gas",
           [](Engine& e, std::vector<std::uint32_t> src, int n_ngb, std::vector<std::string> fields,
              std::vector<double> amounts) {
             nb::gil_scoped_release r;
             e.distribute_to_gas(src, n_ngb, fields, amounts);
           },
           "sources"_a, "n_ngb"_a, "fields"_a, "amounts"_a,
           "Add amounts (sources x fields, flattened) to the fields ('mass' or scalar module fields) of "
           "each source's n_ngb nearest gas neighbours, kernel-weighted.")
      .def("memory_breakdown", &Engine::memory_breakdown,
           "Bytes held by owner: common particle arrays, SPH, gravity, each module's fields, tree, scratch.");
}
