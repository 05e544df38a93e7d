// The engine: owns the particles, the tree and the integer timeline, and runs kick-drift-kick
// steps with individual power-of-two time-steps. Python (pesph.driver) owns configuration, I/O and
// the output schedule; it calls step()/run_until() with the GIL released.
#pragma once
#include <array>
#include <map>
#include <string>
#include <vector>

#include "params.hpp"
#include "particles.hpp"
#include "tree.hpp"

namespace pesph {

struct StepInfo {
  double time = 0.0, dt = 0.0;
  long long step = 0;
  std::size_t n_active = 0, n_woken = 0, h_iterations = 0;
};

struct Conserved {
  double mass = 0, kinetic = 0, thermal = 0;
  std::array<double, 3> momentum{0, 0, 0}, angular_momentum{0, 0, 0};
};

class Engine {
 public:
  EngineParams prm;
  Particles p;
  Tree tree;
  integertime_t ti_current = 0;
  long long step_count = 0;
  std::map<std::string, double> timers;  ///< cumulative wall seconds per phase
  StepInfo last;

  Engine(const EngineParams& params, const std::vector<double>& pos, const std::vector<double>& vel,
         const std::vector<double>& mass, const std::vector<double>& u, const std::vector<double>& h,
         const std::vector<std::uint64_t>& ids);
  /// Empty engine to be filled from a saved state (restart).
  explicit Engine(const EngineParams& params);

  double time_of(integertime_t ti) const { return prm.time_begin + double(ti) * dt_tick(); }
  double dt_tick() const { return (prm.time_end - prm.time_begin) / double(max_ticks); }
  double time() const { return time_of(ti_current); }

  StepInfo step();
  /// The step in two halves, so that subgrid modules (cooling, star formation) can act on the
  /// active particles between the force computation and the kicks (GADGET-2's order):
  /// step_forces() drifts, builds the tree and computes densities and forces; step_finish() kicks,
  /// assigns new time-steps and applies the limiter. Returns false from step_forces() at the end.
  bool step_forces(StepInfo& info);
  void step_finish(StepInfo& info);
  /// Add to dA/dt of particles active in the current step (e.g. radiative cooling over the step
  /// that just ended, as an entropy rate); only valid between step_forces() and step_finish().
  void add_entropy_rate(const std::vector<std::uint32_t>& idx, const std::vector<double>& dAdt);
  /// Cap the next step of active particles (e.g. a fraction of the cooling time); only valid
  /// between step_forces() and step_finish(); the cap applies to the step assigned now.
  void limit_timestep(const std::vector<std::uint32_t>& idx, const std::vector<double>& dt);
  Conserved conserved() const;
  /// Bytes held by the particle arrays, the tree and the scratch buffers.
  std::size_t memory_bytes();

  /// Feedback hook (Durier & Dalla Vecchia 2012): end the particles' steps now and put them on the
  /// shortest step in use, so their forces and steps are recomputed at the next sync point.
  void wake(const std::vector<std::uint32_t>& idx);
  /// Set the specific internal energy of particles (energy injection) and wake them.
  void set_u(const std::vector<std::uint32_t>& idx, const std::vector<double>& u_new);

  /// Recompute densities and smoothing lengths of every particle at the current positions.
  void compute_density_all();
  std::vector<int> max_neighbour_bin_difference();
  std::size_t neighbour_count(std::size_t i);

 private:
  // phases (density.cpp, force.cpp, timestep.cpp, engine.cpp)
  void rebuild_tree();
  std::size_t density(bool all);          ///< h iteration + sums for active (or all) particles
  void update_thermo(std::size_t i);      ///< P, u, c, x, P/y^2 from (predicted) A, rho, Y
  void update_viscosity(std::size_t i, double dt_since);  ///< alpha and Balsara (seed §2.3)
  void force();
  void assign_timesteps();                ///< closing kick, new bins, opening kick (active)
  timebin_t criteria_bin(std::size_t i) const;
  void enforce_initial_hierarchy();
  void assign_opening_kicks();
  std::size_t limiter_wakeup();
  void drift_to(integertime_t ti_new);
  void truncate_step(std::size_t j, timebin_t new_bin);
  void initialise();
  void guess_smoothing_lengths(std::int32_t node, double inherited);
  std::vector<std::int32_t> active_leaves() const;

  bool in_step_ = false;     ///< between step_forces() and step_finish()
  void check_hook_call(const char* what, const std::vector<std::uint32_t>& idx,
                       const std::vector<double>& values) const;
  std::vector<double> mS_;  ///< scratch: m_j A_j^(1/gamma) for the density loop
};

}  // namespace pesph
