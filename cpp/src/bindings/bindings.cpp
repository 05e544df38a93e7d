// Python bindings (nanobind). Array accessors are zero-copy, read-only views of the engine's
// storage (kept alive with the engine); get_state() returns copies.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <nanobind/stl/unique_ptr.h>
#include <omp.h>

#include <cstring>
#include <deque>
#include <memory>
#include <type_traits>

#include "pesph/engine.hpp"
#include "bindings_views.hpp"
#include "pesph/health.hpp"

namespace nb = nanobind;

void bind_gravity(nb::module_& m);  // bindings_gravity.cpp
void bind_pm(nb::module_& m);       // bindings_pm.cpp
void bind_analysis(nb::module_& m); // bindings_analysis.cpp
void bind_subgrid(nb::class_<pesph::Engine>& cls);  // bindings_subgrid.cpp
void bind_parallel(nb::class_<pesph::Engine>& cls);  // bindings_parallel.cpp
void bind_parallel_functions(nb::module_& m);          // bindings_parallel.cpp
void bind_cooling(nb::module_& m, nb::class_<pesph::Engine>& cls);  // bindings_cooling.cpp
using namespace nb::literals;
using pesph::Engine;
using pesph::EngineParams;
using pesph::bindings::copy_to_numpy;
using pesph::bindings::from_array;
using pesph::bindings::view;

nb::dict engine_state(pesph::Engine& e, bool views);  // bindings_state.cpp
std::unique_ptr<pesph::Engine> engine_from_state(const pesph::EngineParams& prm, nb::dict state);

namespace {

/// sigma w(q) or sigma dw/dq of a kernel on an array of q (tests and Python users).
nb::object kernel_values(const std::string& name, const std::vector<double>& q, bool derivative) {
  const auto k = pesph::kernels::kernel_from_name(name);
  std::vector<double> out(q.size());
  for (std::size_t i = 0; i < q.size(); ++i) {
    double w = 0, dw = 0, s = 0;
    pesph::kernels::eval_runtime(k, q[i], w, dw, s);
    out[i] = s * (derivative ? dw : w);
  }
  return copy_to_numpy(out.data(), out.size(), 1);
}

nb::dict step_info(const pesph::StepInfo& s) {
  nb::dict d;
  d["time"] = s.time;
  d["dt"] = s.dt;
  d["step"] = s.step;
  d["n_active"] = s.n_active;
  d["n_woken"] = s.n_woken;
  d["h_iterations"] = s.h_iterations;
  d["n_lifecycle"] = s.n_lifecycle;
  return d;
}

/// The engine from NumPy arrays, without an intermediate copy: the arrays (converted to
/// contiguous float64/uint64/uint8 only where they are not already) are read in place.
std::unique_ptr<Engine> make_engine(const EngineParams& prm, nb::handle pos, nb::handle vel, nb::handle mass,
                                    nb::handle u, nb::handle h, nb::handle ids, nb::handle types, bool setup) {
  using F64 = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;
  auto m = nb::cast<F64>(mass);
  std::size_t n = 1;
  for (std::size_t d = 0; d < m.ndim(); ++d) n *= m.shape(d);
  auto checked = [](const auto& arr, std::size_t expected, const char* name) {
    std::size_t size = 1;
    for (std::size_t d = 0; d < arr.ndim(); ++d) size *= arr.shape(d);
    if (size != expected)
      throw std::invalid_argument(std::string("array '") + name + "' has " + std::to_string(size) +
                                  " values, expected " + std::to_string(expected));
    return arr.data();
  };
  auto x = nb::cast<F64>(pos), v = nb::cast<F64>(vel), uu = nb::cast<F64>(u), hh = nb::cast<F64>(h);
  auto id = nb::cast<nb::ndarray<const std::uint64_t, nb::c_contig, nb::device::cpu>>(ids);
  pesph::ParticleInput in;
  in.n = n;
  in.mass = m.data();
  in.pos = checked(x, 3 * n, "pos");
  in.vel = checked(v, 3 * n, "vel");
  in.u = checked(uu, n, "u");
  in.h = checked(hh, n, "h");
  in.ids = checked(id, n, "ids");
  nb::ndarray<const std::uint8_t, nb::c_contig, nb::device::cpu> ty;
  if (!types.is_none()) {
    ty = nb::cast<nb::ndarray<const std::uint8_t, nb::c_contig, nb::device::cpu>>(types);
    in.types = checked(ty, n, "types");
  }
  nb::gil_scoped_release release;
  return std::make_unique<Engine>(prm, in, setup);
}

}  // namespace

/// One class per YAML section (params.hpp: HydroParams, ...), with the YAML key names, and
/// EngineParams with one attribute per section; the resolved enums stay in C++.
static void bind_params(nb::module_& m) {
  using pesph::EngineParams;
  nb::class_<EngineParams> cls(m, "EngineParams",
                               "The engine's parameters: one attribute per YAML section (the snake_case "
                               "of its name), whose fields are the section's keys (docs/engine-api.md).");
  cls.def(nb::init<>());
  nb::list names;
  EngineParams::sections([&](const char* section, const char* attr, auto member) {
    using S = typename std::remove_reference_t<decltype(std::declval<EngineParams>().*member)>;
    static std::deque<std::string> class_names;  // nanobind keeps the pointer
    class_names.push_back(std::string(section) + "Params");
    nb::class_<S> sec(m, class_names.back().c_str());
    sec.def(nb::init<>());
    S::fields([&](const char* key, auto field) { sec.def_rw(key, field); });
    cls.def_rw(attr, member);
    names.append(nb::make_tuple(section, attr));
  });
  cls.attr("SECTIONS") = nb::tuple(names);
  cls.def("validate", [](EngineParams p) { p.resolve(); }, "Check values; raises ValueError.");
}

NB_MODULE(_engine, m) {
  m.doc() = "pesph C++ engine: DESPH/PESPH SPH with individual time-steps (see docs/engine-api.md)";
  bind_gravity(m);
  bind_pm(m);
  bind_analysis(m);
  bind_parallel_functions(m);

  bind_params(m);

  nb::class_<Engine> engine_cls(m, "Engine");
  bind_subgrid(engine_cls);
  bind_parallel(engine_cls);
  bind_cooling(m, engine_cls);
  engine_cls
      .def("__init__",
           [](Engine* self, const EngineParams& prm, nb::handle pos, nb::handle vel, nb::handle mass,
              nb::handle u, nb::handle h, nb::handle ids, nb::handle types, bool setup) {
             auto e = make_engine(prm, pos, vel, mass, u, h, ids, types, setup);
             new (self) Engine(std::move(*e));
           },
           "params"_a, "pos"_a, "vel"_a, "mass"_a, "u"_a, "h"_a, "ids"_a, "types"_a = nb::none(),
           "setup"_a = true,
           "u is the physical specific internal energy (ignored for types != 0); in comoving runs "
           "vel is w = a^2 dx/dt and positions are comoving. setup=False copies the input only: "
           "call finish_setup() (after freeing the input arrays) before anything else.")
      .def("finish_setup",
           [](Engine& e) {
             nb::gil_scoped_release release;
             e.finish_setup();
           },
           "Finish an engine made with setup=False: the other arrays, tree, initial densities.")
      .def("step",
           [](Engine& e, nb::object hook) {
             pesph::StepInfo s;
             bool more;
             {
               nb::gil_scoped_release release;
               more = e.step_forces(s);
             }
             if (more) {
               if (!hook.is_none()) hook(nb::cast(&e, nb::rv_policy::reference));
               nb::gil_scoped_release release;
               e.step_finish(s);
             }
             return step_info(s);
           },
           "hook"_a = nb::none(),
           "One step. `hook(engine)`, if given, runs after the forces and before the kicks: it may "
           "read the active particles and call add_entropy_rate() (subgrid modules).")
      .def("add_entropy_rate",
           [](Engine& e, std::vector<std::uint32_t> idx, std::vector<double> r) { e.add_entropy_rate(idx, r); },
           "indices"_a, "dAdt"_a)
      .def("limit_timestep",
           [](Engine& e, std::vector<std::uint32_t> idx, std::vector<double> dt) { e.limit_timestep(idx, dt); },
           "indices"_a, "dt"_a, "Inside a step hook: cap the next step of active particles (code time).")
      .def("find_non_finite",
           [](Engine& e, bool all) -> nb::object {
             pesph::NonFinite r;
             if (e.p.n > 65536) {
               nb::gil_scoped_release release;
               r = pesph::find_non_finite(e.p, all, e.prm.hydro.gamma);
             } else {
               r = pesph::find_non_finite(e.p, all, e.prm.hydro.gamma);  // microseconds: keep the GIL
             }
             if (!r.found) return nb::none();
             nb::dict d;
             d["index"] = r.index;
             d["id"] = e.p.ids[r.index];
             d["type"] = int(e.p.type[r.index]);
             d["field"] = r.field;
             d["value"] = r.value;
             return d;
           },
           "all"_a = false,
           "First particle (lowest index) with a NaN or inf in pos, vel, acc, gacc, u, entropy or h "
           "among the active particles of the last step (all particles if all=True): a dict with "
           "index, id, type, field and value, or None when the state is finite.")
      .def("run_until",
           [](Engine& e, double t_stop, long long max_steps) {
             long long done = 0;
             while (e.time() < t_stop && e.ti_current < pesph::max_ticks && (max_steps < 0 || done < max_steps)) {
               {
                 nb::gil_scoped_release release;
                 e.step();
               }
               ++done;
               if (PyErr_CheckSignals() != 0) throw nb::python_error();  // Ctrl-C at a step boundary
             }
             return done;
           },
           "t"_a, "max_steps"_a = -1,
           "Step until time >= t (on the timeline); returns the number of steps. Ctrl-C raises "
           "KeyboardInterrupt between steps, leaving a consistent state.")
      .def_prop_ro("time", &Engine::time, "t, or the scale factor a in comoving runs")
      .def_prop_ro("scale_factor", &Engine::scale_factor)
      .def_prop_ro("hubble", &Engine::hubble, "H(a) in internal units (0 outside cosmology)")
      .def("factor",
           [](const Engine& e, const std::string& kind, double ti0, double ti1) {
             static const char* names[] = {"time", "grav", "drift", "hydro", "entropy"};
             for (int k = 0; k < pesph::n_factors; ++k)
               if (kind == names[k]) return e.frame.factor(k, ti0, ti1);
             throw std::invalid_argument("unknown factor '" + kind + "' (time, grav, drift, hydro, entropy)");
           },
           "kind"_a, "ti0"_a, "ti1"_a,
           "Integral between two ticks: time = int dt, grav = int dt/a, drift = int dt/a^2, hydro = "
           "int a^-3(gamma-1) dt, entropy = int a^-(3(gamma-1)/2+1) dt (the interval outside cosmology).")
      .def_prop_ro("next_sync_tick", &Engine::next_sync_tick, "Tick at which the next step ends.")
      .def("tick_of_time", &Engine::tick_of_time, "t"_a, "Nearest tick of time t (a in comoving runs).")
      .def("drift_to_tick",
           [](Engine& e, pesph::integertime_t ti) { nb::gil_scoped_release r; e.drift_to_tick(ti); }, "ti"_a,
           "Drift all particles to tick ti <= next_sync_tick without kicks (exact snapshot times).")
      .def_prop_ro("long_range_due", &Engine::long_range_due)
      .def("set_long_range_acc",
           [](Engine& e, nb::handle acc) {
             auto a = from_array<double>(acc, 3 * e.p.n, "acc");
             e.set_long_range_acc(a);
           },
           "acc"_a, "Long-range (PM) comoving accelerations of all particles, in engine order.")
      .def_prop_ro("pm_bin", &Engine::pm_bin)
      .def("potential_all",
           [](Engine& e) {
             std::vector<double> v;
             {
               nb::gil_scoped_release r;
               v = e.potential_all();
             }
             return copy_to_numpy(v.data(), v.size(), 1);
           },
           "Tree potential of every particle at the current positions (diagnostic; no state change).")
      .def_prop_ro("wake_force_calls", [](const Engine& e) { return e.diag.wake_force_calls; },
                   "force recomputations of woken particles (wake)")
      .def_prop_ro("step_count", [](const Engine& e) { return e.step_count; })
      .def_prop_ro("ti_current", [](const Engine& e) { return e.ti_current; })
      .def_prop_ro("n", [](const Engine& e) { return e.p.n; })
      .def_prop_ro("dt_tick", [](const Engine& e) { return e.frame.dt_tick(); })
      .def_prop_ro("params", [](const Engine& e) { return e.prm; })
      .def_prop_ro("pos", [](Engine& e) { return view(e, e.p.pos, 3); }, nb::keep_alive<0, 1>())
      .def_prop_ro("vel", [](Engine& e) { return view(e, e.p.vpred, 3); }, nb::keep_alive<0, 1>())
      .def_prop_ro("acc", [](Engine& e) { return view(e, e.p.acc, 3); }, nb::keep_alive<0, 1>())
      .def_prop_ro("mass", [](Engine& e) { return view(e, e.p.mass, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("ids", [](Engine& e) { return view(e, e.p.ids, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("type", [](Engine& e) { return view(e, e.p.type, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("grav_acc", [](Engine& e) { return view(e, e.p.gacc, 3); }, nb::keep_alive<0, 1>())
      .def_prop_ro("pm_acc", [](Engine& e) { return view(e, e.p.pm_acc, 3); }, nb::keep_alive<0, 1>())
      .def_prop_ro("potential", [](Engine& e) { return view(e, e.p.pot, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("u",
                   [](Engine& e) {
                     if (!e.prm.cosmology.enabled && !e.p.u.empty()) return view(e, e.p.u, 1);
                     std::vector<double> u(e.p.n);
                     const double g = e.prm.hydro.gamma;
                     for (std::size_t i = 0; i < e.p.n; ++i) u[i] = e.p.u_of(i, g) * e.frame.hfac;
                     return copy_to_numpy(u.data(), u.size(), 1);
                   },
                   nb::keep_alive<0, 1>(),
                   "Physical specific internal energy (a copy in comoving runs, where the engine holds "
                   "u_c = u a^3(gamma-1), and in runs without conduction, which compute it from the "
                   "sound speed).")
      .def_prop_ro("entropy", [](Engine& e) { return view(e, e.p.entropy_pred, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("dAdt", [](Engine& e) { return view(e, e.p.dAdt, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("dE_dA", [](Engine& e) { return view(e, e.p.dE_dA, 1); }, nb::keep_alive<0, 1>(),
                   "dE_thermal/dA of each gas particle at its last force evaluation")
      .def_prop_ro("density", [](Engine& e) { return view(e, e.p.rho, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("pressure_density",
                   [](Engine& e) {
                     std::vector<double> v(e.p.n, 0.0);
                     for (std::size_t i = 0; i < e.p.n; ++i)
                       if (e.p.is_gas(i)) v[i] = e.rho_thermo_of(i);
                     return copy_to_numpy(v.data(), v.size(), 1);
                   },
                   "The density converting A <-> u (rho in DESPH, Y/S in PESPH; a copy, computed).")
      .def_prop_ro("pressure",
                   [](Engine& e) {
                     if (!e.p.pressure.empty()) return view(e, e.p.pressure, 1);
                     std::vector<double> v(e.p.n);
                     for (std::size_t i = 0; i < e.p.n; ++i) v[i] = e.pressure_of(i);
                     return copy_to_numpy(v.data(), v.size(), 1);
                   },
                   nb::keep_alive<0, 1>(),
                   "The pressure of the scheme (a view in conduction runs, else a copy, computed).")
      .def_prop_ro("h", [](Engine& e) { return view(e, e.p.h, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("alpha", [](Engine& e) { return view(e, e.p.alpha, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("balsara", [](Engine& e) { return view(e, e.p.balsara, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("div_v", [](Engine& e) { return view(e, e.p.div_v, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("curl_v", [](Engine& e) { return view(e, e.p.curl_v, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("ddivv_dt", [](Engine& e) { return view(e, e.p.ddivv_dt, 1); }, nb::keep_alive<0, 1>(),
                   "CD10 d(div v)/dt (physical; cd10 only)")
      .def_prop_ro("timebin", [](Engine& e) { return view(e, e.p.bin, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("n_eff", [](Engine& e) { return view(e, e.p.n_eff, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("v_sig", [](Engine& e) { return view(e, e.p.v_sig, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("sound_speed", [](Engine& e) { return view(e, e.p.csound, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("active", [](Engine& e) { return view(e, e.p.active, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("gradh_q", [](Engine& e) { return view(e, e.p.gradh_q, 1); }, nb::keep_alive<0, 1>())
      .def_prop_ro("volume_weight", [](Engine& e) { return view(e, e.p.xvol, 1); }, nb::keep_alive<0, 1>())
      .def("conserved",
           [](const Engine& e) {
             const auto c = e.conserved();
             nb::dict d;
             d["mass"] = c.mass;
             d["momentum"] = c.momentum;
             d["angular_momentum"] = c.angular_momentum;
             d["kinetic"] = c.kinetic;
             d["thermal"] = c.thermal;
             d["total"] = c.kinetic + c.thermal;
             return d;
           })
      .def("timings",
           [](const Engine& e) {
             nb::dict d;
             for (const auto& [k, v] : e.diag.timers) d[k.c_str()] = v;
             return d;
           })
      .def("get_state", [](Engine& e) { return engine_state(e, false); },
           "Full integrator state (copies); Engine.from_state(params, state) continues bit for bit.")
      .def("state_views", [](Engine& e) { return engine_state(e, true); },
           "get_state() with the particle arrays as read-only views of the engine's storage "
           "instead of copies (writing a restart file without a second copy of the state); valid "
           "until the engine next changes.")
      .def_static("from_state", &engine_from_state, "params"_a, "state"_a,
                  "An engine continuing from a get_state() result (restart files).")
      .def("wake",
           [](Engine& e, std::vector<std::uint32_t> idx) { e.wake(idx); }, "indices"_a)
      .def("set_u",
           [](Engine& e, std::vector<std::uint32_t> idx, std::vector<double> u) { e.set_u(idx, u); },
           "indices"_a, "u"_a)
      .def("max_neighbour_bin_difference",
           [](Engine& e) {
             auto v = e.max_neighbour_bin_difference();
             return copy_to_numpy(v.data(), v.size(), 1);
           })
      .def("compute_density", [](Engine& e) { nb::gil_scoped_release r; e.compute_density_all(); })
      .def("neighbour_count", &Engine::neighbour_count, "i"_a)
      .def("memory_bytes", &Engine::memory_bytes,
           "Bytes held by particle arrays, tree and scratch (excludes transient per-step buffers).");

  m.def("kernel_w", [](const std::string& name, std::vector<double> q) { return kernel_values(name, q, false); },
        "name"_a, "q"_a, "sigma * w(q): W(r, H) = kernel_w(r/H) / H^3.");
  m.def("kernel_dw", [](const std::string& name, std::vector<double> q) { return kernel_values(name, q, true); },
        "name"_a, "q"_a, "sigma * dw/dq: dW/dr = kernel_dw(r/H) / H^4.");
  m.def("set_num_threads", [](int n) { omp_set_num_threads(n); }, "n"_a);
  m.def("release_free_memory", &pesph::release_free_memory,
        "Return the C heap's free pages to the system (glibc malloc_trim; no-op elsewhere).");
  m.def("get_max_threads", []() { return omp_get_max_threads(); });
  m.attr("max_bin") = pesph::max_bin;
  m.def("timeline_bin_for_ticks", [](double dt_ticks) { return int(pesph::bin_for_ticks(dt_ticks)); },
        "dt_ticks"_a, "Largest bin whose step (2^bin ticks) fits in dt_ticks.");
  m.def("timeline_align_bin",
        [](int b, pesph::integertime_t ti) { return int(pesph::align_bin(pesph::timebin_t(b), ti)); },
        "bin"_a, "ti"_a, "Largest bin <= bin whose steps may start at tick ti.");
}
