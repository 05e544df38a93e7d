// The engine: owns the particles, the tree and the integer timeline, and runs kick-drift-kick
// steps with individual power-of-two time-steps. Python (pesph.driver) owns configuration, I/O and
// the output schedule; it calls step()/run_until() with the GIL released.
#pragma once
#include <array>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "diagnostics.hpp"
#include "frame.hpp"
#include "gravity.hpp"
#include "params.hpp"
#include "particles.hpp"
#include "subgrid/fof.hpp"
#include "subgrid/module.hpp"
#include "tree.hpp"

namespace pesph {

struct Conserved {
  double mass = 0, kinetic = 0, thermal = 0;  ///< kinetic from w (peculiar only outside cosmology)
  std::array<double, 3> momentum{0, 0, 0}, angular_momentum{0, 0, 0};
};

/// Return freed heap memory to the operating system (glibc's malloc_trim; no-op elsewhere).
void release_free_memory();

/// Initial particle data, borrowed by the constructor (which copies it into the engine's
/// storage): pos, vel N x 3; mass, u, h, ids N; types N or nullptr (all gas).
struct ParticleInput {
  std::size_t n = 0;
  const double *pos = nullptr, *vel = nullptr, *mass = nullptr, *u = nullptr, *h = nullptr;
  const std::uint64_t* ids = nullptr;
  const std::uint8_t* types = nullptr;
};

class Engine {
 public:
  EngineParams prm;
  Particles p;
  Tree tree;
  integertime_t ti_current = 0;
  long long step_count = 0;
  /// The timeline and the frame factors at the current epoch (frame.hpp): what the loops read
  /// for a, H and the drift/kick factors.
  Frame frame;
  /// Softenings, multipoles and the long-range (PM) protocol state (gravity.hpp).
  GravityState gravity_state;
  /// Timers and counters (diagnostics.hpp); not integration state.
  Diagnostics diag;

  /// u: physical specific internal energy (ignored for non-gas types); types: GADGET types (empty =
  /// all gas). In comoving runs vel is w = a^2 dx/dt (GADGET's file velocities times sqrt(a)).
  /// setup = false: copy the input only (its arrays: pos, vel, mass, ids, type, u, h) and leave
  /// the other arrays and the initial densities to finish_setup(), so that the caller can free
  /// its copy of the initial conditions in between (peak memory of a run's start).
  Engine(const EngineParams& params, const ParticleInput& in, bool setup = true);
  /// The rest of the construction (the other arrays, the tree, the initial densities and
  /// entropies) of an engine made with setup = false; does nothing otherwise.
  void finish_setup();
  /// Empty engine to be filled from a saved state (restart).
  explicit Engine(const EngineParams& params);
  Engine(const Engine&) = delete;  // owns its modules and module fields
  Engine& operator=(const Engine&) = delete;
  Engine(Engine&&) = default;
  Engine& operator=(Engine&&) = default;

  double time_of(integertime_t ti) const { return frame.time_of(ti); }
  double time() const { return frame.time_of(ti_current); }
  double scale_factor() const { return frame.a; }
  double hubble() const { return frame.hubble; }
  const Background& background() const { return frame.background(); }
  /// dw/dt (hydro + gravity) of every particle, N x 3, as of the last update_dpdt() (the CD10
  /// estimator, the acceleration criterion, the winds): the hydrodynamic acceleration itself
  /// when there is neither gravity nor comoving integration.
  const double* dwdt() const { return dpdt_.empty() ? p.acc.data() : dpdt_.data(); }

  // --- long-range (PM) force: Python computes it at PM steps (the largest time bin) ---
  int pm_bin() const;
  /// True when a new long-range force must be supplied now: inside a step hook at a PM step, or
  /// before the first step.
  bool long_range_due() const;
  /// Set the long-range acceleration of every particle (comoving -grad phi_long, N x 3).
  void set_long_range_acc(const std::vector<double>& acc);
  /// Particle updates since the last full tree rebuild (state: restarts rebuild identically).
  long long updates_since_rebuild = 0;
  /// Potentials of all particles from the tree at the current positions (isolated gravity
  /// diagnostics; short-range only with TreePM). Does not change the integration state.
  std::vector<double> potential_all();

  StepInfo step();
  /// Tick at which the next step ends (the earliest end of a particle's step).
  integertime_t next_sync_tick() const;
  /// Nearest tick of time t (scale factor in comoving runs).
  integertime_t tick_of_time(double t) const;
  /// Drift every particle (positions, predicted v, A, rho, H) to tick ti between steps, without
  /// kicks, so that a snapshot can be written at an exact output time (GADGET practice); ti must lie
  /// in [ti_current, next_sync_tick()]. The next step continues from there.
  void drift_to_tick(integertime_t ti);
  /// The step in two halves, so that subgrid modules (cooling, star formation) can act on the
  /// active particles between the force computation and the kicks (GADGET-2's order):
  /// step_forces() drifts, builds the tree and computes densities and forces; step_finish() kicks,
  /// assigns new time-steps and applies the limiter. Returns false from step_forces() at the end.
  bool step_forces(StepInfo& info);
  void step_finish(StepInfo& info);
  /// Add to dA/dt of particles active in the current step (e.g. radiative cooling over the step
  /// that just ended, as an entropy rate per unit PHYSICAL time); only valid between
  /// step_forces() and step_finish().
  void add_entropy_rate(const std::vector<std::uint32_t>& idx, const std::vector<double>& dAdt);
  /// Cap the next step of active particles (physical time, e.g. a fraction of the cooling time); only valid
  /// between step_forces() and step_finish(); the cap applies to the step assigned now.
  void limit_timestep(const std::vector<std::uint32_t>& idx, const std::vector<double>& dt);
  Conserved conserved() const;
  /// Bytes held by the particle arrays, the tree and the scratch buffers.
  std::size_t memory_bytes();
  /// The same by owner: "particles:common" (kinematics, IDs, timeline), "particles:sph",
  /// "particles:gravity", "module:NAME" (module fields), "tree", "scratch".
  std::map<std::string, std::size_t> memory_breakdown();

  /// Feedback hook (Durier & Dalla Vecchia 2012; Huang et al. 2019 §2.5): end the particles'
  /// steps now, recompute their hydrodynamic forces and signal velocities at the current time,
  /// and start them on the step their criteria give (the limiter cascade wakes neighbours).
  void wake(const std::vector<std::uint32_t>& idx);
  /// Set the (physical) specific internal energy of gas particles (energy injection) and wake them.
  void set_u(const std::vector<std::uint32_t>& idx, const std::vector<double>& u_new);

  // --- subgrid modules (subgrid/module.hpp, docs/architecture.md) ---
  /// Create the registered C++ module `name` with `params` and attach it (declares its fields);
  /// before the first step or right after a restore, in a fixed order (the call order).
  SubgridModule& add_module(const std::string& name, const ModuleParams& params);
  const std::vector<std::unique_ptr<SubgridModule>>& modules() const { return modules_; }
  const std::vector<ModuleParams>& module_params() const { return module_params_; }
  /// True between step_forces() and step_finish(): modules and Python hooks act on the active
  /// particles only then.
  bool in_step() const { return in_step_; }

  // --- the on-the-fly friends-of-friends of a step (subgrid/fof.cpp) ---
  /// The FoF groups of every particle at the current positions with linking length `link`,
  /// computed at most once per step and linking length, so that the modules that need the
  /// galaxies of a step (tracking's accretion, the winds' galaxy masses) share one find. Only
  /// inside a step (after the forces); the result is freed when the step ends.
  const FofResult& shared_fof(double link);
  /// Whether an on-the-fly galaxy find is due in the current step: the first step always; then
  /// every `interval` steps when interval > 0, else at every PM step (every step without a PM).
  bool fof_due(int interval) const;

  // --- particle lifecycle (lifecycle.cpp) ---
  // Requests are valid inside a step (after_forces of a C++ module, or the Python step hook) for
  // active particles, and are applied together once every module has run, before the kicks
  // (GADGET-2's order: a particle converted to a star takes no hydrodynamic closing kick).
  /// Turn particle i into type new_type (e.g. gas -> star, GADGET type 4).
  /// `set`: module fields (dim 1) to give the converted or new particle, by name (e.g. its
  /// formation time).
  using FieldValues = std::vector<std::pair<std::string, double>>;
  void request_convert(std::uint32_t i, std::uint8_t new_type, const FieldValues& set = {});
  /// A new particle of type new_type and mass `mass` split off particle `parent` (same position,
  /// velocity, time-step and module fields; the parent keeps m - mass). Returns the new ID.
  std::uint64_t request_spawn(std::uint32_t parent, double mass, std::uint8_t new_type,
                              const FieldValues& set = {});
  /// Remove particle i (its mass leaves the simulation; a module accounts for it).
  void request_remove(std::uint32_t i);
  /// Apply the pending requests (called by step_finish; public for tests). Returns how many.
  std::size_t apply_lifecycle();
  std::uint64_t next_id = 0;  ///< ID of the next spawned particle (restart state)
  /// Step between the IDs this engine gives spawned particles: 1 on one rank; the number of
  /// ranks in a run across domains, each starting at its own offset, so that IDs are unique
  /// over the ranks without communication (set by pesph.parallel.run).
  std::uint64_t id_stride = 1;
  long long n_spawned = 0, n_converted = 0, n_removed = 0;

  // --- migration between domains (parallel/migrate.cpp, docs/mpi.md); between steps only ---
  /// Remove the particles idx (distinct indices); the others keep their relative order.
  void remove_particles(const std::vector<std::uint32_t>& idx);
  /// Append `count` zero-filled particles (the caller fills every array, module fields included);
  /// returns the index of the first.
  std::size_t append_particles(std::size_t count);
  /// Rebuild the tree (and gravity's softenings and multipoles) after removals and appends.
  void after_migration();

  // --- the distributed step (parallel/ghosts.cpp, docs/mpi.md) ---
  /// Exchange points inside the step, called as exchange(stage, value): sync_tick (returns the
  /// smallest next sync tick over all ranks), import_ghosts (append copies of the other domains'
  /// particles this domain's active gas needs, flagged `ghost`), check_ghosts (after the density
  /// loop: returns nonzero if the imported halo was too small), update_ghosts (overwrite the ghosts
  /// of particles active at their owner with their new density-loop values). Ghosts are removed
  /// at the end of the step.
  /// The limiter across domains (timestep.cpp limiter_wakeup): limiter_begin (ghosts take their
  /// owners' new bins and active flags), limiter_sum (returns the sum of value over all ranks),
  /// limiter_limits (the bin limits found for ghosts go to their owners: limiter_limit_),
  /// limiter_round (ghosts of particles woken in the round take their new bins and become
  /// sources, limiter_source_; returns the number woken over all ranks).
  /// Engine::wake across domains (parallel/ghosts.cpp wake_across_domains): wake_sum (returns the
  /// sum of value over all ranks), import_ghosts with value 1 (the SPH halo of the woken gas only:
  /// no migration, no gravity ghosts), wake_near (PESPH: ghosts marked active = 2, gas whose
  /// pressure sum holds a woken particle, are marked active at their owners); enrichment_returns
  /// (the enrichment module's after_step: the pending star returns moved over all ranks);
  /// galaxy_baryons (the tracking module's galaxy find: each own particle's field
  /// GalaxyBaryonMass set to the gas + star mass of its FoF group over all ranks).
  enum ExchangeStage : int { sync_tick = 0, import_ghosts = 1, check_ghosts = 2, update_ghosts = 3,
                             limiter_begin = 4, limiter_sum = 5, limiter_limits = 6, limiter_round = 7,
                             wake_sum = 8, wake_near = 9, enrichment_returns = 10, galaxy_baryons = 11 };
  /// Call the exchange at `stage` (0 without one): the C++ modules' collective points, e.g.
  /// enrichment_returns (the star-to-gas returns over all ranks, pesph.parallel.enrichment).
  long long exchange_call(int stage, long long value) { return exchange_ ? exchange_(stage, value) : 0; }
  std::vector<timebin_t> limiter_limit_;    ///< per row: the bin limit found in the current round
  std::vector<std::uint8_t> limiter_source_;  ///< per row: a source of the current round
  using ExchangeFn = std::function<long long(int, long long)>;
  /// Run every following step across domains through `fn` (hydrodynamics and the time-step
  /// limiter; refuses gravity, which does not cross domains yet).
  void set_exchange(ExchangeFn fn);
  bool distributed() const { return bool(exchange_); }
  /// Remove every ghost and rebuild the tree.
  void remove_ghosts();
  /// Engine::wake in a distributed step: collective (every rank calls it, idx maybe empty).
  void wake_across_domains(const std::vector<std::uint32_t>& idx);

  // --- source -> gas neighbour primitives (neighbours.cpp) ---
  /// Gas neighbours j of each source particle s with r_sj < radius[k] (sources of any type; a
  /// gas source does not count itself), as CSR lists: pairs offsets[k]..offsets[k+1] of j and r2.
  void gas_neighbours(const std::vector<std::uint32_t>& src, const std::vector<double>& radius,
                      std::vector<std::size_t>& offsets, std::vector<std::uint32_t>& j,
                      std::vector<double>& r2) const;
  /// The n_ngb nearest gas neighbours of each source with normalised kernel weights
  /// w_j = W(r_j, H_s) / sum_k W(r_k, H_s), H_s halfway between the n_ngb-th and the next
  /// distance (so exactly those n_ngb have w > 0); CSR lists as gas_neighbours, plus H_s.
  void nearest_gas_weights(const std::vector<std::uint32_t>& src, int n_ngb, std::vector<std::size_t>& offsets,
                           std::vector<std::uint32_t>& j, std::vector<double>& w, std::vector<double>& H) const;
  /// Distribute amounts[k * n_fields + f] of each source k to its n_ngb nearest gas neighbours
  /// (nearest_gas_weights), adding w_j times the amount to array `fields[f]` of neighbour j
  /// ("mass" or a module field of dim 1). Serial in source order: deterministic; the totals
  /// received equal the amounts to round-off.
  void distribute_to_gas(const std::vector<std::uint32_t>& src, int n_ngb, const std::vector<std::string>& fields,
                         const std::vector<double>& amounts);

  /// Recompute densities and smoothing lengths of every particle at the current positions.
  void compute_density_all();
  std::vector<int> max_neighbour_bin_difference();
  std::size_t neighbour_count(std::size_t i);
  /// The density converting A <-> u (rho in DESPH, Y/S in PESPH) and the pressure of gas particle
  /// i, as update_thermo computed them (recomputed: neither is stored, the pressure only for
  /// conduction runs, whose force loop reads it at the neighbours).
  double rho_thermo_of(std::size_t i) const;
  double pressure_of(std::size_t i) const;

 private:
  // phases (density.cpp, force.cpp, timestep.cpp, engine.cpp)
  void rebuild_tree(bool force = true);
  void prepare_gravity();                 ///< per-particle softening + node multipoles
  void gravity_forces(bool all, bool barnes_hut);
  void update_dpdt();                     ///< dw/dt of every particle (CD10 estimator, criteria)
  void kick(std::size_t i, double ti0, double ti1);  ///< v and A over [ti0, ti1] with i's rates
  std::size_t density(bool all);          ///< h iteration + sums for active (or all) particles
  void update_thermo(std::size_t i);      ///< P, u, c, x, P/y^2 from (predicted) A, rho, Y
  void update_viscosity(std::size_t i, double dt_since);  ///< alpha and Balsara (Huang et al. 2019 §2.3)
  void force();
  void assign_timesteps(bool pm_synced);  ///< closing kick, new bins, opening kick (active)
  timebin_t criteria_bin(std::size_t i) const;
 public:
  /// The bin of a time-step dt (physical time) at the current epoch: dt_max, dt_min and the
  /// timeline's resolution applied; monotone in dt. A NaN limit is no limit (max_bin).
  timebin_t bin_of_dt(double dt) const;
 private:
  void enforce_initial_hierarchy();
  void assign_opening_kicks();
  std::size_t limiter_wakeup();
  void drift_to(integertime_t ti_new);
  void truncate_step(std::size_t j, timebin_t new_bin);
  void close_step_now(std::size_t j);
  void open_step_now(std::size_t j, timebin_t new_bin);
  void initialise();
  void guess_smoothing_lengths(std::int32_t node, double inherited);
  std::vector<std::int32_t> active_groups() const;  ///< tree groups holding an active gas particle

  bool in_step_ = false;     ///< between step_forces() and step_finish()
  bool setup_pending_ = false;  ///< constructed with setup = false, finish_setup() not yet run
  std::vector<std::unique_ptr<SubgridModule>> modules_;
  std::vector<ModuleParams> module_params_;  ///< as given to add_module (restart state)
  struct LifecycleOp {
    enum Kind { convert, spawn, remove } kind;
    std::uint32_t i;
    std::uint8_t type;
    double mass;
    std::uint64_t id;
    std::vector<std::pair<ModuleField*, double>> set;
  };
  std::vector<LifecycleOp> pending_ops_;
  void check_lifecycle_request(const char* what, std::uint32_t i) const;
  void check_between_steps(const char* what) const;  ///< parallel/migrate.cpp
  ExchangeFn exchange_;                               ///< parallel/ghosts.cpp
  void density_phase(StepInfo& info);                 ///< density loop + thermodynamics (engine.cpp)
  void density_across_domains(StepInfo& info);        ///< the same with ghosts (parallel/ghosts.cpp)
  void make_collisionless(std::size_t i);
  void check_hook_call(const char* what, const std::vector<std::uint32_t>& idx,
                       const std::vector<double>& values) const;
  std::vector<double> mS_;  ///< scratch: m_j A_j^(1/gamma) for one density pass, when xvol is stale (density.cpp)
  bool xvol_free_ = false;  ///< set-up: the density pass may overwrite xvol (density.cpp)
  std::vector<double> dpdt_;  ///< dw/dt of each particle, N x 3; empty when it is p.acc
  std::unique_ptr<FofResult> fof_shared_;  ///< the step's FoF (shared_fof), freed by step_finish
  double fof_shared_link_ = 0.0;
};

/// near[k] = 1 for every particle k within max(H_i, H_k) of a gas particle i with source[i] != 0
/// (integration/timestep.cpp; the PESPH pressure sums a feedback wake-up changes: Engine::wake).
void pairs_of_sources(const Engine& e, const std::vector<std::uint8_t>& source,
                      std::vector<std::uint8_t>& near);

}  // namespace pesph
