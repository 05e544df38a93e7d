// Particles in structure-of-arrays form, kept in tree (Morton) order so that neighbours are
// close in memory. Vectors (position, velocities, acceleration) are stored interleaved (N x 3)
// because every neighbour access reads all three components; scalars are separate arrays.
// Reordering permutes in place, so storage moves only when the particle number grows past the
// capacity (spawning, `grow`): then every array is reallocated together, the old buffers are
// handed to the `Retired` set that Python views of the previous generation hold (their memory
// stays valid, their contents stale), and `generation` counts up. Any change of the particle
// number also counts `generation` up, which is how Python detects stale views (pesph.particles).
//
// Particle types follow GADGET: 0 gas, 1 dark matter, 4 stars. Every type lives in the same
// arrays so that one tree serves neighbours and gravity; the SPH fields of collisionless
// particles are unused (zero). Subgrid modules add their own per-particle fields by name
// (`declare_field`); the engine permutes, grows, restarts and writes them with the rest.
//
// Frames: in comoving runs positions, smoothing lengths and densities are comoving, velocities
// are the canonical momentum per unit mass w = a^2 dx/dt, u and c are the "comoving" values
// A rho_c^(gamma-1)/(gamma-1) and sqrt(gamma A rho_c^(gamma-1)) (physical = comoving * a^-3(gamma-1)
// and a^-3(gamma-1)/2); the entropic function A is frame-independent. Outside cosmology comoving
// = physical. Units: the caller's (default kpc, 1e10 Msun, km/s; h-scaled in cosmology).
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "timeline.hpp"

namespace pesph {

/// A per-particle field owned by a subgrid module (cooling state, metallicities, star formation
/// times, tracking fields...): `dim` doubles per particle, in the engine's particle order.
struct ModuleField {
  std::string name;   ///< unique key (restart files; snapshots write it under this name)
  std::string owner;  ///< the module that declared it
  int dim = 1;
  bool output = false;             ///< written to snapshots
  std::uint8_t type_mask = 0x3f;   ///< particle types the field describes (bit t: GADGET type t)
  double initial = 0.0;            ///< value of particles that exist when the field is declared
  std::vector<double> data;
};

/// Buffers of earlier generations that Python views may still point to (see the file comment).
struct Retired {
  std::vector<std::shared_ptr<void>> buffers;
};

struct Particles {
  Particles() = default;
  Particles(const Particles&) = delete;  // module fields are owned (unique_ptr)
  Particles& operator=(const Particles&) = delete;
  Particles(Particles&&) = default;
  Particles& operator=(Particles&&) = default;
  std::size_t n = 0;
  // --- kinematics ---
  std::vector<double> pos;   ///< position at ti_current (N x 3), drifted exactly
  std::vector<double> vel;   ///< kicked velocity: v at the start of the step + a dt/2 (N x 3)
  std::vector<double> vpred; ///< velocity predicted to ti_current (N x 3)
  std::vector<double> acc;   ///< hydrodynamic acceleration from the last force evaluation (N x 3)
  std::vector<double> mass;
  std::vector<std::uint64_t> ids;
  std::vector<std::uint8_t> type;    ///< GADGET particle type (0 gas, 1 dark matter, ...)
  // --- gravity (comoving -grad_x phi per unit mass; engine kick factors add the a-dependence) ---
  std::vector<double> gacc;          ///< tree (short-range) gravitational acceleration (N x 3)
  std::vector<double> pm_acc;        ///< long-range PM acceleration of the current PM step (N x 3)
  std::vector<double> pot;           ///< tree (short-range) potential per unit mass
  // --- thermodynamics (A is the entropic function, P = A rho^gamma) ---
  std::vector<double> entropy;       ///< kicked A (start of step + dA/dt dt/2)
  std::vector<double> entropy_pred;  ///< A predicted to ti_current
  std::vector<double> dAdt;
  /// dE_thermal/dA_i at the last force evaluation (force.cpp); a diagnostic that nothing in the
  /// engine reads back, stored in single precision
  std::vector<float> dE_dA;
  // --- density-loop results (predicted linearly between evaluations for inactive particles) ---
  std::vector<double> h;             ///< kernel support radius H
  std::vector<double> rho;           ///< kernel mass density sum_j m_j W_ij(H_i)
  std::vector<double> Y;             ///< PESPH sum_j m_j A_j^(1/gamma) W_ij(H_i) (empty in DESPH)
  std::vector<double> h_base, rho_base, Y_base;  ///< values at ti_density
  std::vector<float> n_eff;          ///< (4 pi / 3) H^3 sum_j W_ij (a diagnostic: single precision)
  std::vector<double> div_v, curl_v, div_v_prev;
  std::vector<double> gradh_q;       ///< Hopkins 2013 eq. 5 term (H/3n)(dy/dH)/[1+(H/3n)dn/dH]
  std::vector<double> ddivv_dt;      ///< CD10 d(div v)/dt
  std::vector<double> shear2;        ///< CD10 tr(S S^T)
  std::vector<double> R_cd10;        ///< CD10 eq. 18
  // --- per-particle values used by the force loop ---
  std::vector<double> xvol;          ///< Hopkins x_i: m_i (DESPH) or m_i A_i^(1/gamma) (PESPH)
  std::vector<double> P_over_y2;     ///< P_i / y_i^2
  std::vector<double> pressure;      ///< the pressure the scheme uses (conduction runs; else Engine::pressure_of)
  /// specific internal energy A rho_thermo^(gamma-1)/(gamma-1): stored in conduction runs (read
  /// at the neighbours) and during the set-up (the initial conditions' u); else u_of()
  std::vector<double> u;
  std::vector<double> csound;
  std::vector<double> alpha, balsara;
  std::vector<double> v_sig;         ///< max signal velocity over neighbours
  /// Cap on the next step's bin from the thermal criterion (force.cpp) and hooks (limit_timestep):
  /// Engine::bin_of_dt of their time-step, kept as a bin (1 byte, not the 8 of the time-step:
  /// bin_of_dt is monotone, so min(bin_of_dt(dt), cap) is the bin of min(dt, limit) exactly).
  std::vector<timebin_t> bin_limit;
  // --- timeline ---
  std::vector<integertime_t> ti_begin;    ///< start of the particle's current step
  std::vector<integertime_t> ti_density;  ///< when rho/Y/h were last computed
  std::vector<timebin_t> bin;
  std::vector<timebin_t> min_ngb_bin, max_ngb_bin;  ///< extreme bins among force neighbours
  std::vector<std::uint8_t> active;
  /// 1 for a copy of another domain's particle, imported for this step's SPH sums (docs/mpi.md);
  /// used only in distributed runs (empty otherwise)
  std::vector<std::uint8_t> ghost;

  // --- subgrid-module fields (declared before the first step, by name) ---
  std::vector<std::unique_ptr<ModuleField>> fields;
  /// Counts up whenever the particle number changes or the storage moves.
  std::uint64_t generation = 0;
  /// Owner of the buffers Python views of the current generation point to.
  std::shared_ptr<Retired> retired = std::make_shared<Retired>();

  bool is_gas(std::size_t i) const { return type[i] == 0; }
  /// The module field `name`, or nullptr.
  ModuleField* field(const std::string& name) const {
    for (auto& f : fields)
      if (f->name == name) return f.get();
    return nullptr;
  }
  /// Declare a module field (idempotent for the same owner and dim; a conflict throws
  /// std::invalid_argument naming both owners). New fields hold `initial` for every particle.
  ModuleField& declare_field(const std::string& name, const std::string& owner, int dim, bool output,
                             std::uint8_t type_mask, double initial);
  /// Change the particle number to `count`, keeping the first min(n, count) particles (new ones
  /// zero-initialised; the caller fills them). Reallocates with headroom when the capacity is
  /// exceeded, retiring the old buffers.
  void grow(std::size_t count);
  /// Arrays that only some runs need are left empty otherwise (memory per particle): gravity's
  /// (gacc, pot), the PM's (pm_acc), CD10's (ddivv_dt, shear2, R_cd10, div_v_prev) and PESPH's
  /// (Y, Y_base; DESPH has no use for them) and conduction's (pressure and u, read at the
  /// neighbours).
  bool has_gravity = false, has_long_range = false, has_cd10 = false, has_ghosts = false, has_Y = true,
       has_pressure = true;
  /// u of gas particle i: the stored value, else from the sound speed, u = c^2 / (gamma (gamma-1))
  /// (update_thermo's c = sqrt(gamma P / rho_thermo), u = P / ((gamma-1) rho_thermo); equal to
  /// round-off). 0 for collisionless particles.
  double u_of(std::size_t i, double gamma) const {
    if (!u.empty()) return u[i];
    return is_gas(i) ? csound[i] * csound[i] / (gamma * (gamma - 1.0)) : 0.0;
  }
  bool uses(const std::string& name) const {
    if (field(name)) return true;
    if (name == "gacc" || name == "pot") return has_gravity;
    if (name == "pm_acc") return has_long_range;
    if (name == "ghost") return has_ghosts;
    if (name == "Y" || name == "Y_base") return has_Y;
    if (name == "pressure" || name == "u") return has_pressure;
    if (name == "ddivv_dt" || name == "shear2" || name == "R_cd10" || name == "div_v_prev") return has_cd10;
    return true;
  }
  void resize(std::size_t count);
  /// Apply new_order (new index k holds old particle new_order[k]) to every array, in place: a
  /// permutation of all n particles, or (fewer entries) the increasing indices of the particles
  /// kept by a removal, compacted to the front (grow then drops the tail).
  void permute(const std::vector<std::uint32_t>& new_order);

  /// Visit every array with its name (used by resize, permute and state save/restore).
  template <class F> void for_each_array(F&& f) {
    f("pos", pos, 3); f("vel", vel, 3); f("vpred", vpred, 3); f("acc", acc, 3);
    f("mass", mass, 1); f("ids", ids, 1); f("type", type, 1);
    f("gacc", gacc, 3); f("pm_acc", pm_acc, 3); f("pot", pot, 1);
    f("entropy", entropy, 1); f("entropy_pred", entropy_pred, 1); f("dAdt", dAdt, 1); f("dE_dA", dE_dA, 1);
    f("h", h, 1); f("rho", rho, 1); f("Y", Y, 1);
    f("h_base", h_base, 1); f("rho_base", rho_base, 1); f("Y_base", Y_base, 1);
    f("n_eff", n_eff, 1); f("div_v", div_v, 1); f("curl_v", curl_v, 1); f("div_v_prev", div_v_prev, 1);
    f("gradh_q", gradh_q, 1); f("ddivv_dt", ddivv_dt, 1); f("shear2", shear2, 1); f("R_cd10", R_cd10, 1);
    f("xvol", xvol, 1); f("P_over_y2", P_over_y2, 1); f("pressure", pressure, 1);
    f("u", u, 1); f("csound", csound, 1);
    f("alpha", alpha, 1); f("balsara", balsara, 1); f("v_sig", v_sig, 1);
    f("bin_limit", bin_limit, 1);
    f("ti_begin", ti_begin, 1); f("ti_density", ti_density, 1);
    f("bin", bin, 1); f("min_ngb_bin", min_ngb_bin, 1);
    f("max_ngb_bin", max_ngb_bin, 1); f("active", active, 1); f("ghost", ghost, 1);
    for (auto& fld : fields) f(fld->name.c_str(), fld->data, fld->dim);
  }
};

}  // namespace pesph
