// "winds": the recoupling of hydrodynamically decoupled galactic-wind particles (Springel &
// Hernquist 2003 §4.2; Oppenheimer & Dave 2006 §2.2; Huang et al. 2019 §4.1).
//
// The Python module pesph.subgrid.winds launches wind particles (ezw / vzw kick, Huang et al.
// 2019 eqs. 24-26) and sets their gas field `DelayTime` to the maximal decoupling time (physical
// time, code units; 1.95e10 yr / (v_w / km s^-1) in Huang et al. 2019). While it is positive
// the SPH loops skip the particle symmetrically (subgrid/decoupling.hpp). Here, in after_forces
// of every step, each active decoupled gas particle
//   * counts the physical time of the step that just ended off its DelayTime, and
//   * recouples (DelayTime = 0) when that time is used up or when its physical kernel density
//     (summed over the coupled gas around it, density.cpp) is below `rho_recouple` (10 per cent
//     of the star-formation threshold in Huang et al. 2019),
// and the recoupled particle's `WindRecoupleTime` is set to the current time (scale factor in
// comoving runs). It runs before the Python step hook, so a particle recoupled here is an
// ordinary gas particle for the modules of that hook; it takes part in the hydrodynamics from
// its next active step on.
//
// Launching, in after_step (after the lifecycle requests, the kicks and the limiter of the step):
// the Python module marks the gas particles it launches by setting their field `WindKick` to the
// wind speed v_w (physical, code velocity units) in its after_forces; here every such particle
//   * has its kick direction taken from its state at the end of the step (below);
//   * is woken (Engine::wake: it ends its step now, its density and force are recomputed and it
//     takes the shortest step its criteria allow; with the limiter on, its neighbours more than
//     limiter_bins above it are woken too, Durier & Dalla Vecchia 2012, Huang et al. 2019 §2.5;
//     across MPI domains every rank calls it, with its own launches, since it exchanges ghosts)
//     -- before it is decoupled, so that the limiter still sees it among the gas it leaves;
//   * gets the velocity kick v_w along +-(v x a) (Springel & Hernquist 2003 §4.2 axial winds as
//     Huang et al. 2019 §4.1 use them: v the peculiar velocity, a the total acceleration dw/dt
//     of the particle before the launch; the sign is drawn with probability 1/2, an isotropic
//     direction when v x a vanishes), on both its kicked and its predicted velocity (comoving
//     runs: w = a^2 dx/dt changes by a v_w);
//   * is decoupled: DelayTime = delay_per_speed / v_w (Huang et al. 2019: 1.95e10 yr / (v_w / km
//     s^-1), i.e. the time to travel 20 kpc), WindFlag counts up, WindLaunchTime = the current
//     time (scale factor in comoving runs).
// A marked particle that became a star in the step (a conversion, or the star spawned from it,
// which copies its fields) is not launched; its mark is cleared. The random numbers are a
// counter-based hash of (seed, particle ID, step), independent of thread count and restarts.
//
// Parameters (code units of the run):
//   rho_recouple     physical density below which a wind particle recouples (> 0)
//   delay_per_speed  maximal decoupling time times wind speed (> 0; code length)
//   seed             seed of the direction draws (>= 0, an integer)
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "pesph/engine.hpp"
#include "pesph/subgrid/decoupling.hpp"
#include "pesph/subgrid/module.hpp"

namespace pesph {
namespace {

/// SplitMix64 finaliser (Steele, Lea & Flood 2014).
inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

/// Uniform number in [0, 1) from (seed, id, step, stream).
inline double uniform(std::uint64_t seed, std::uint64_t id, long long step, std::uint64_t stream) {
  const std::uint64_t h = mix64(seed ^ mix64(id ^ mix64(std::uint64_t(step) ^ mix64(stream))));
  return double(h >> 11) * 0x1.0p-53;
}

class WindRecoupling final : public SubgridModule {
 public:
  explicit WindRecoupling(const ModuleParams& prm) {
    check_keys("winds", prm, {"rho_recouple", "delay_per_speed", "seed"});
    rho_rec_ = param_or(prm, "rho_recouple", -1.0);
    delay_per_speed_ = param_or(prm, "delay_per_speed", -1.0);
    const double seed = param_or(prm, "seed", 0.0);
    if (!(rho_rec_ > 0.0) || !std::isfinite(rho_rec_))
      throw std::invalid_argument("winds: rho_recouple must be > 0 (code units)");
    if (!(delay_per_speed_ > 0.0) || !std::isfinite(delay_per_speed_))
      throw std::invalid_argument("winds: delay_per_speed must be > 0 (code units)");
    if (!(seed >= 0.0) || seed != std::floor(seed) || seed > 9.0e15)
      throw std::invalid_argument("winds: seed must be a non-negative integer");
    seed_ = std::uint64_t(seed);
  }
  std::string name() const override { return "winds"; }
  void attach(Engine& e) override {
    // Owned by the Python module of the same name (which declares them with their output
    // settings); declared here too so that the module works on its own.
    e.p.declare_field(decoupling_field, name(), 1, true, 1u << 0, 0.0);
    e.p.declare_field("WindRecoupleTime", name(), 1, true, (1u << 0) | (1u << 4), -1.0);
    e.p.declare_field("WindLaunchTime", name(), 1, true, (1u << 0) | (1u << 4), -1.0);
    e.p.declare_field("WindFlag", name(), 1, true, (1u << 0) | (1u << 4), 0.0);
    e.p.declare_field("WindKick", name(), 1, false, 1u << 0, 0.0);
  }
  void after_step(Engine& e) override {
    Particles& p = e.p;
    double* kick = p.field("WindKick")->data.data();
    std::vector<std::uint32_t> launch;
    for (std::uint32_t i = 0; i < p.n; ++i) {
      if (!(kick[i] > 0.0)) continue;
      if (p.is_gas(i)) launch.push_back(i);
      else kick[i] = 0.0;  // became a star in this step
    }
    // Across domains the wake is collective: every rank takes part, launching or not.
    if (launch.empty() && !e.distributed()) return;
    // The kick directions from the state before the launch (the end of the step).
    const double a = e.prm.cosmology.enabled ? e.scale_factor() : 1.0;
    std::vector<std::array<double, 3>> dir(launch.size());
    for (std::size_t m = 0; m < launch.size(); ++m) {
      const std::uint32_t i = launch[m];
      const double* v = &p.vpred[3 * i];
      // dw/dt; without gravity and comoving integration the engine keeps no copy (it is acc)
      const double* acc = e.dwdt() + 3 * i;
      std::array<double, 3> d{v[1] * acc[2] - v[2] * acc[1], v[2] * acc[0] - v[0] * acc[2],
                              v[0] * acc[1] - v[1] * acc[0]};
      double norm = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      const double vn = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
      const double an = std::sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]);
      if (!(norm > 1e-12 * vn * an) || !std::isfinite(norm)) {
        // v parallel to a (or either zero): an isotropic direction
        const double mu = 2.0 * uniform(seed_, p.ids[i], e.step_count, 2) - 1.0;
        const double phi = 2.0 * M_PI * uniform(seed_, p.ids[i], e.step_count, 3);
        const double st = std::sqrt(std::max(0.0, 1.0 - mu * mu));
        d = {st * std::cos(phi), st * std::sin(phi), mu};
        norm = 1.0;
      }
      const double sign = uniform(seed_, p.ids[i], e.step_count, 1) < 0.5 ? -1.0 : 1.0;
      for (int k = 0; k < 3; ++k) dir[m][k] = sign * d[k] / norm;
    }
    // Wake before decoupling (the limiter skips decoupled particles); wake() clears the active
    // flags, which the Python modules' after_step may still read: keep them.
    const std::vector<std::uint8_t> active = p.active;
    e.wake(launch);
    p.active = active;
    kick = p.field("WindKick")->data.data();  // across domains wake() moved the arrays
    double* delay = p.field(decoupling_field)->data.data();
    double* flag = p.field("WindFlag")->data.data();
    double* t_launch = p.field("WindLaunchTime")->data.data();
    const double now = e.time();
    for (std::size_t m = 0; m < launch.size(); ++m) {
      const std::uint32_t i = launch[m];
      const double vw = kick[i];
      const double dw = a * vw;  // peculiar v = w / a
      const std::array<double, 3>& d = dir[m];
      double e_kin = 0.0;  // the kinetic energy the kick adds (the engine's measure, Engine::conserved)
      for (int k = 0; k < 3; ++k) {
        p.vel[3 * i + k] += dw * d[k];
        e_kin -= p.vpred[3 * i + k] * p.vpred[3 * i + k];
        p.vpred[3 * i + k] += dw * d[k];
        e_kin += p.vpred[3 * i + k] * p.vpred[3 * i + k];
      }
      energy_injected_ += 0.5 * p.mass[i] * e_kin;
      delay[i] = delay_per_speed_ / vw;
      flag[i] += 1.0;
      t_launch[i] = now;
      kick[i] = 0.0;
      n_launched_ += 1.0;
      mass_launched_ += p.mass[i];
    }
  }
  void after_forces(Engine& e) override {
    Particles& p = e.p;
    double* delay = p.field(decoupling_field)->data.data();
    double* rec = p.field("WindRecoupleTime")->data.data();
    const double a = e.prm.cosmology.enabled ? e.scale_factor() : 1.0;
    const double a3 = a * a * a;
    const double now = e.time();
    const double ti = double(e.ti_current);
    long long n_rec = 0, n_dec = 0;
    for (std::uint32_t i = 0; i < p.n; ++i) {
      if (!p.active[i] || !p.is_gas(i) || !(delay[i] > 0.0)) continue;
      // physical time of the step that just ended (cosmology.hpp: f_time integrates dt)
      const double dt = e.frame.factor(f_time, double(p.ti_begin[i]), ti);
      delay[i] -= dt;
      if (delay[i] <= 0.0 || p.rho[i] / a3 < rho_rec_) {
        n_time_ += delay[i] <= 0.0;
        delay[i] = 0.0;
        rec[i] = now;
        ++n_rec;
      } else {
        ++n_dec;
      }
    }
    n_recoupled_ += double(n_rec);
    last_decoupled_active_ = double(n_dec);
  }
  std::map<std::string, double> get_state() const override {
    return {{"n_recoupled", n_recoupled_}, {"n_recoupled_time", n_time_}, {"n_launched", n_launched_},
            {"mass_launched", mass_launched_}, {"energy_injected", energy_injected_}};
  }
  void set_state(const std::map<std::string, double>& s) override {
    n_recoupled_ = s.at("n_recoupled");
    n_time_ = s.at("n_recoupled_time");
    n_launched_ = s.at("n_launched");
    mass_launched_ = s.at("mass_launched");
    energy_injected_ = s.at("energy_injected");
  }
  std::map<std::string, double> diagnostics() const override {
    auto d = get_state();
    d["decoupled_active"] = last_decoupled_active_;
    return d;
  }

 private:
  double rho_rec_, delay_per_speed_;
  std::uint64_t seed_ = 0;
  double n_launched_ = 0.0, mass_launched_ = 0.0, energy_injected_ = 0.0;
  double n_recoupled_ = 0.0, n_time_ = 0.0, last_decoupled_active_ = 0.0;
};

const RegisterModule registered("winds", [](const ModuleParams& prm) { return std::make_unique<WindRecoupling>(prm); });

}  // namespace
}  // namespace pesph
