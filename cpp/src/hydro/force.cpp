// Force loop: pressure force of both formulations, artificial viscosity and conduction, for
// active particles. One-sided ("gather-scatter" symmetric criterion r < max(H_i, H_j)): every
// active particle sums the full pair force of each neighbour itself, with pair terms written
// so that the i-j and j-i evaluations are bitwise mirror images; momentum is then conserved to
// round-off when all particles are active, and the loop needs no atomics.
//
// Pressure force, general Hopkins (2013) form (Huang et al. 2019 eqs. 4-5), with h from the number constraint:
//   m_i dv_i/dt = - sum_j x_i x_j [ (P_i/y_i^2) f_ij grad_i W_ij(H_i) + (P_j/y_j^2) f_ji grad_i W_ij(H_j) ]
//   f_ij = 1 - q_i / x_j
//   DESPH (Springel & Hernquist 2002): x = m, y = rho, P = A rho^gamma.
//   PESPH (Hopkins 2013; Huang et al. 2019 eqs. 6-9): x = m A^(1/gamma), y = Y, P = Y^gamma.
// Artificial viscosity (Huang et al. 2019 eqs. 11-12, GADGET-2 signal-velocity form, Springel 2005 eq. 14):
//   Pi_ij = -(alpha_ij/2) v_sig w_ij / rho_ij * (B_i + B_j)/2 for w_ij = v_ij.r_ij/|r_ij| < 0,
//   v_sig = c_i + c_j - 3 w_ij, rho_ij the mean kernel (mass) density, alpha_ij = (alpha_i+alpha_j)/2,
//   B the Balsara factor (1 when off or for CD10).
//   dv_i/dt -= sum_j m_j Pi_ij grad_i Wbar_ij,  du_i/dt += 1/2 sum_j m_j Pi_ij v_ij.grad_i Wbar_ij.
// Artificial conduction (Huang et al. 2019 eq. 22, Read & Hayfield 2012), in its energy form, which is
//   pairwise antisymmetric: du_i/dt += sum_j (m_j/rho_ij) alpha_c v_sig,c L_ij (u_i - u_j) dWbar/dr,
//   v_sig,c = max(c_i + c_j - 3 w_ij, 0), L_ij = |P_i - P_j|/(P_i + P_j).
// du/dt is converted to dA/dt so that the thermal energy the scheme evolves changes by exactly
// m_i du_i/dt (the pairwise heating is antisymmetric or equals the viscous loss of kinetic
// energy, so energy is conserved): dA_i/dt = m_i (du_i/dt) / (dE/dA_i).
//   DESPH: E = sum_k m_k A_k rho_k^(gamma-1)/(gamma-1) and rho does not depend on A, so
//          dE/dA_i = m_i u_i / A_i (the local conversion).
//   PESPH: E = sum_k m_k S_k Y_k^(gamma-1)/(gamma-1), S = A^(1/gamma), Y_k = sum_j m_j S_j W_kj(H_k)
//          with H from the number constraint (independent of A), so Y_k depends on A_i for every
//          k that has i inside its support H_k (the scatter neighbours of i, and i itself):
//          dE/dA_i = (S_i / (gamma A_i)) m_i [ Y_i^(gamma-1)/(gamma-1) + sum_k x_k (P_k/Y_k^2) W_ik(H_k) ]
//          (x_k = m_k S_k, P_k/Y_k^2 = Y_k^(gamma-2); the sum includes k = i). It reduces to
//          m_i u_i/A_i where Y is smooth; where Y jumps (a blast, a contact) the local conversion
//          would create or destroy energy. The sum is the one extra kernel evaluation per pair
//          below (W at H_j; dW at H_j is needed anyway). See docs/engine-api.md "Thermal energy".
// Comoving runs (GADGET-2 conventions, Springel 2005 §3.2): every quantity is comoving (x, H,
// rho_c, A, c_c = sqrt(gamma P_c / rho_c)) except the pair velocity, which is the physical
// relative velocity including the Hubble flow, (w_ij.r/|r|)/a + H a |r|, in units of the comoving
// sound speed (divided by a^-3(gamma-1)/2): vdotr = visc_v w_ij.r + visc_h r^2. With that one
// change the pressure and viscous accelerations are the comoving f_c of dw/dt = a^-3(gamma-1) f_c
// and the entropy rate is the comoving r_c of dA/dt = a^-(3(gamma-1)/2+1) r_c (cosmology.hpp).
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "pesph/engine.hpp"
#include "pesph/select.hpp"
#include "pesph/subgrid/decoupling.hpp"

namespace pesph {
namespace {

// By-value min/max: std::min/max return references, which `omp simd` turns into per-lane arrays
// that block vectorisation of the pair loop.
inline double min_(double a, double b) { return b < a ? b : a; }
inline double max_(double a, double b) { return a < b ? b : a; }
inline double fmin1(double q) { return q < 1.0 ? q : 1.0; }

/// Read-only per-particle fields of the pair terms, as raw pointers (no aliasing with the
/// outputs, which are written once per particle after its pair loop).
struct ForceFields {
  const double *__restrict h_inv, *__restrict xvol, *__restrict inv_x, *__restrict q_over_x,
      *__restrict P_over_y2, *__restrict vpred, *__restrict csound, *__restrict rho, *__restrict alpha,
      *__restrict balsara, *__restrict mass, *__restrict pressure, *__restrict u;
  const timebin_t* __restrict bin;
  /// 1/H, 1/x and q/x of every particle (force_derived)
  ForceFields(const Particles& p, const double* hi, const double* ix, const double* qx)
      : h_inv(hi), xvol(p.xvol.data()), inv_x(ix), q_over_x(qx),
        P_over_y2(p.P_over_y2.data()), vpred(p.vpred.data()), csound(p.csound.data()), rho(p.rho.data()),
        alpha(p.alpha.data()), balsara(p.balsara.data()), mass(p.mass.data()), pressure(p.pressure.data()),
        u(p.u.data()), bin(p.bin.data()) {}
};

/// 1/H, 1/x and q/x of every gas particle for one force pass (the pair loop multiplies by them
/// instead of dividing). Not stored between passes (24 B per particle): n divisions per pass and
/// field instead of one per pair, freed when the pass ends. Three allocations, not one block of
/// 3 n: offsets of n doubles put the three gathers of a neighbour in the same cache sets when 8 n
/// is a multiple of 4 KiB (quintic-84 force loop 6-10 % slower, 48^3 box).
struct ForceDerived {
  std::unique_ptr<double[]> h_inv, inv_x, q_over_x;
};

ForceDerived force_derived(const Particles& p) {
  const std::size_t n = p.n;
  ForceDerived d{std::unique_ptr<double[]>(new double[n + 1]), std::unique_ptr<double[]>(new double[n + 1]),
                 std::unique_ptr<double[]>(new double[n + 1])};
  double *__restrict hi = d.h_inv.get(), *__restrict ix = d.inv_x.get(), *__restrict qx = d.q_over_x.get();
  const double *__restrict h = p.h.data(), *__restrict x = p.xvol.data(), *__restrict q = p.gradh_q.data();
#pragma omp parallel for simd schedule(static)
  for (std::size_t j = 0; j < n; ++j) {  // collisionless rows: never packed (gas neighbours only)
    hi[j] = 1.0 / h[j];
    ix[j] = 1.0 / x[j];
    qx[j] = q[j] / x[j];
  }
  return d;
}

/// Particle i's side of its pairs.
struct ForceSelf {
  double vx, vy, vz, hinv, hinv4, x, inv_x, q_over_x, Poy2, minv, c, rho, alpha, B, P, u;
};

/// Sums of the pair terms of one particle.
struct ForceSums {
  double ax = 0, ay = 0, az = 0, du = 0, vsig_max = 0, min_bin = 127, max_bin = 0;
  double gsum = 0;  ///< PESPH: sum_j x_j (P_j/Y_j^2) W_ij(H_j) over the neighbours (j != i)
};

/// The neighbour fields of one particle's interacting pairs, packed contiguously (pack_field).
struct PackedNeighbours {
  enum { hinv, xvol, inv_x, q_over_x, Poy2, vx, vy, vz, c, rho, alpha, B, m, bin, P, u, n_fields };
  std::vector<double> buf;
  std::size_t stride = 0;
  double* field(int f) { return buf.data() + std::size_t(f) * stride; }
  void reserve(std::size_t cap) {
    if (stride >= cap + select_pad) return;
    stride = cap + select_pad;
    buf.resize(std::size_t(n_fields) * stride);
  }
  template <bool Conduction>
  void pack(const ForceFields& f, const std::uint32_t* pj, std::size_t n) {
    pack_field(f.h_inv, pj, n, field(hinv));
    pack_field(f.xvol, pj, n, field(xvol));
    pack_field(f.inv_x, pj, n, field(inv_x));
    pack_field(f.q_over_x, pj, n, field(q_over_x));
    pack_field(f.P_over_y2, pj, n, field(Poy2));
    pack_vec3(f.vpred, pj, n, field(vx), field(vy), field(vz));
    pack_field(f.csound, pj, n, field(c));
    pack_field(f.rho, pj, n, field(rho));
    pack_field(f.alpha, pj, n, field(alpha));
    pack_field(f.balsara, pj, n, field(B));
    pack_field(f.mass, pj, n, field(m));
    double* ob = field(bin);
    for (std::size_t k = 0; k < n; ++k) ob[k] = double(f.bin[pj[k]]);
    if constexpr (Conduction) {
      pack_field(f.pressure, pj, n, field(P));
      pack_field(f.u, pj, n, field(u));
    }
  }
};

/// The pair terms of particle i with its packed interacting neighbours (select.hpp,
/// PackedNeighbours): one vectorised loop over contiguous arrays.
template <class K, bool Conduction, bool PE>
ForceSums pair_terms(PackedNeighbours& nb, const ForceSelf& me, std::size_t npair,
                     const double* __restrict pdx, const double* __restrict pdy, const double* __restrict pdz,
                     const double* __restrict pr2, double dcl, double alpha_c, double cv, double ch) {
  const double* __restrict hinv_ = nb.field(PackedNeighbours::hinv);
  const double* __restrict xvol_ = nb.field(PackedNeighbours::xvol);
  const double* __restrict inv_x_ = nb.field(PackedNeighbours::inv_x);
  const double* __restrict q_over_x_ = nb.field(PackedNeighbours::q_over_x);
  const double* __restrict Poy2_ = nb.field(PackedNeighbours::Poy2);
  const double* __restrict vx_ = nb.field(PackedNeighbours::vx);
  const double* __restrict vy_ = nb.field(PackedNeighbours::vy);
  const double* __restrict vz_ = nb.field(PackedNeighbours::vz);
  const double* __restrict c_ = nb.field(PackedNeighbours::c);
  const double* __restrict rho_ = nb.field(PackedNeighbours::rho);
  const double* __restrict alpha_ = nb.field(PackedNeighbours::alpha);
  const double* __restrict B_ = nb.field(PackedNeighbours::B);
  const double* __restrict m_ = nb.field(PackedNeighbours::m);
  const double* __restrict bin_ = nb.field(PackedNeighbours::bin);
  const double* __restrict P_ = nb.field(PackedNeighbours::P);
  const double* __restrict u_ = nb.field(PackedNeighbours::u);
  double ax = 0, ay = 0, az = 0, du = 0, gsum = 0, vsig_max = 2.0 * me.c;
  // Neighbour bins as doubles: a mixed int/double reduction blocks vectorisation.
  double min_bin = 127.0, max_bin = 0.0;
#pragma omp simd reduction(+ : ax, ay, az, du, gsum) reduction(max : vsig_max, max_bin) reduction(min : min_bin)
  for (std::size_t k = 0; k < npair; ++k) {
    const double dx = pdx[k], dy = pdy[k], dz = pdz[k], r2 = pr2[k];
    const double r = std::sqrt(r2), rinv = 1.0 / r;
    // Branch-free: q clamped to 1 gives W' = 0 outside a support (kernels.hpp).
    const double Fi = K::sigma * me.hinv4 * K::dwdq(fmin1(r * me.hinv)) * rinv;  // (dW/dr)/r at H_i
    const double hinv_j = hinv_[k];
    const double hinv3_j = hinv_j * hinv_j * hinv_j;
    double dw_j;
    const double x_j = xvol_[k];
    if constexpr (PE) {  // W at H_j too, for dE/dA_i (header)
      double w_j;
      K::eval(fmin1(r * hinv_j), w_j, dw_j);
      gsum += x_j * Poy2_[k] * K::sigma * hinv3_j * w_j;
    } else {
      dw_j = K::dwdq(fmin1(r * hinv_j));
    }
    const double Fj = K::sigma * hinv3_j * hinv_j * dw_j * rinv;
    // grad-h factors (Hopkins 2013 eq. 5). dcl is the optional clamp of the volume-weight ratio
    // (inf by default: min_ is then the identity and the force is the exact gradient).
    // Both are written with the same operands in the i-j and j-i evaluations (exact mirror).
    const double f_ij = 1.0 - me.q_over_x * min_(me.x * inv_x_[k], dcl);
    const double f_ji = 1.0 - q_over_x_[k] * min_(x_j * me.inv_x, dcl);
    const double pres = me.x * x_j * (me.Poy2 * f_ij * Fi + Poy2_[k] * f_ji * Fj) * me.minv;
    const double dvx = me.vx - vx_[k], dvy = me.vy - vy_[k], dvz = me.vz - vz_[k];
    const double vdotr = cv * (dvx * dx + dvy * dy + dvz * dz) + ch * r2;
    const double wij = vdotr * rinv;
    const double w_neg = min_(wij, 0.0);  // approaching pairs only (viscosity)
    const double c_j = c_[k];
    const double vsig = me.c + c_j - 3.0 * w_neg;
    vsig_max = max_(vsig_max, vsig);
    const double Fbar = 0.5 * (Fi + Fj);
    const double inv_rho_ij = 2.0 / (me.rho + rho_[k]);
    const double alpha_ij = 0.5 * (me.alpha + alpha_[k]);
    const double Pi_ij = -0.5 * alpha_ij * vsig * w_neg * inv_rho_ij * 0.5 * (me.B + B_[k]);
    const double visc = m_[k] * Pi_ij * Fbar;
    const double fac = pres + visc;
    du += 0.5 * visc * vdotr;
    if constexpr (Conduction) {
      const double vsig_c = max_(me.c + c_j - 3.0 * wij, 0.0);
      const double P_j = P_[k];
      const double L_ij = std::abs(me.P - P_j) / (me.P + P_j);
      du += m_[k] * inv_rho_ij * alpha_c * vsig_c * L_ij * (me.u - u_[k]) * Fbar * r;
    }
    ax -= fac * dx;
    ay -= fac * dy;
    az -= fac * dz;
    const double bj = bin_[k];
    min_bin = bj < min_bin ? bj : min_bin;
    max_bin = bj > max_bin ? bj : max_bin;
  }
  ForceSums out;
  out.ax = ax; out.ay = ay; out.az = az; out.du = du; out.vsig_max = vsig_max;
  out.min_bin = min_bin; out.max_bin = max_bin; out.gsum = gsum;
  return out;
}

template <class K, bool Conduction, bool PE>
void force_loop(Engine& e, const std::vector<std::int32_t>& groups) {
  Particles& p = e.p;
  const EngineParams& prm = e.prm;
  const double g = prm.hydro.gamma, eta_th = prm.time_integration.eta_thermal;
  // physical dA/dt = comoving rate * cfac/a (cosmology.hpp); the thermal cap is in physical time
  const double rate_phys = e.frame.cfac / e.frame.a;
  double w0, dw0;
  K::eval(0.0, w0, dw0);
  const double self_w = K::sigma * w0;  // W(0, H) H^3
  const double dcl = prm.hydro.density_contrast_limit, alpha_c = prm.conduction.alpha_cond;
  const MinImage img = e.tree.image();
  const double cv = e.frame.visc_v, ch = e.frame.visc_h;  // comoving frame factors (1, 0 outside cosmology)
  const ForceDerived derived = force_derived(p);
  const ForceFields fields(p, derived.h_inv.get(), derived.inv_x.get(), derived.q_over_x.get());
  // Decoupled wind particles (subgrid/decoupling.hpp): no pair term with any particle.
  const double* dec = decoupled_flags(p);
#pragma omp parallel
  {
    CandidateList cand;
    Selection sel;
    PackedNeighbours nb;
    std::vector<std::uint32_t> near;
#pragma omp for schedule(dynamic, 4)
    for (std::size_t l = 0; l < groups.size(); ++l) {
      const TreeNode& group = e.tree.nodes[groups[l]];
      std::array<double, 3> glo, ghi;
      double Hmax;
      if (!active_extent(p, group, false, glo, ghi, Hmax)) continue;
      e.tree.gather_soa(glo, ghi, Hmax, true, true, p, cand);
      sel.reserve(cand.n);
      nb.reserve(cand.n);
      for (std::uint32_t i = group.first; i < group.first + group.count; ++i) {
        if (!p.active[i] || !p.is_gas(i)) continue;
        if (dec != nullptr && dec[i] > 0.0) {  // feels no hydrodynamic force, limits no one
          for (int k = 0; k < 3; ++k) p.acc[3 * i + k] = 0.0;
          p.dAdt[i] = 0.0;
          p.dE_dA[i] = float(p.entropy_pred[i] > 0.0 ? p.mass[i] * p.u_of(i, g) / p.entropy_pred[i] : 0.0);
          p.bin_limit[i] = timebin_t(max_bin);
          p.v_sig[i] = 2.0 * p.csound[i];
          p.min_ngb_bin[i] = p.max_ngb_bin[i] = p.bin[i];
          continue;
        }
        // Pass 1: the interacting pairs (r < max(H_i, H_j), j != i), packed (select.hpp), so
        // that the unpredictable in/out test does not stall the physics pass below.
        select_neighbours<true>(cand, &p.pos[3 * i], p.h[i], i, img, near, sel);
        if (dec != nullptr) drop_decoupled(sel, dec);
        // Pass 2: the pair terms.
        ForceSelf me;
        me.vx = p.vpred[3 * i]; me.vy = p.vpred[3 * i + 1]; me.vz = p.vpred[3 * i + 2];
        me.hinv = fields.h_inv[i];
        me.hinv4 = me.hinv * me.hinv * me.hinv * me.hinv;
        me.x = p.xvol[i]; me.inv_x = fields.inv_x[i]; me.q_over_x = fields.q_over_x[i]; me.Poy2 = p.P_over_y2[i];
        me.minv = 1.0 / p.mass[i]; me.c = p.csound[i]; me.rho = p.rho[i];
        me.alpha = p.alpha[i]; me.B = p.balsara[i];
        me.u = Conduction ? p.u[i] : p.u_of(i, g);
        // P_i: stored for conduction (read at the neighbours too); PESPH's dE/dA needs it
        // otherwise, Y^gamma as update_thermo computed it.
        me.P = Conduction ? p.pressure[i] : PE ? std::pow(p.Y[i], g) : 0.0;
        nb.pack<Conduction>(fields, sel.j.data(), sel.n);
        const ForceSums s = pair_terms<K, Conduction, PE>(nb, me, sel.n, sel.dx.data(), sel.dy.data(), sel.dz.data(),
                                                          sel.r2.data(), dcl, alpha_c, cv, ch);
        p.acc[3 * i] = s.ax;
        p.acc[3 * i + 1] = s.ay;
        p.acc[3 * i + 2] = s.az;
        // dE/dA_i per unit mass (header): u/A in DESPH; the non-local form in PESPH.
        const double A = p.entropy_pred[i];
        double dEdA;
        if constexpr (PE) {
          const double Y = p.Y[i];
          const double hinv3 = me.hinv * me.hinv * me.hinv;
          const double sum = me.P / ((g - 1.0) * Y) + s.gsum + me.x * me.Poy2 * self_w * hinv3;
          dEdA = me.x * me.minv / (g * A) * sum;  // S_i/(gamma A_i) = x_i/(m_i gamma A_i)
        } else {
          dEdA = A > 0.0 ? me.u / A : 0.0;
        }
        const double dAdt = dEdA > 0.0 ? s.du / dEdA : 0.0;
        p.dAdt[i] = dAdt;
        p.dE_dA[i] = float(p.mass[i] * dEdA);
        // Thermal time-step criterion dt <= eta_thermal A/|dA/dt| (physical time) on the rate
        // of this evaluation; it sets the cap of the coming step (hooks may lower it further with
        // limit_timestep; assign_timesteps resets it once used). PESPH: both signs, because E is
        // non-linear in A (S = A^(1/gamma) inside Y), so a step with a large relative change of A
        // misses the energy the rate was converted for. DESPH: E is linear in A at fixed rho and a
        // heating step of any length converts exactly; only cooling rates, which could drive A
        // to the floor of the kick, are limited.
        const bool thermal = dAdt < 0.0 || (PE && dAdt > 0.0);
        p.bin_limit[i] = thermal ? e.bin_of_dt(eta_th * A / (std::abs(dAdt) * rate_phys)) : timebin_t(max_bin);
        p.v_sig[i] = s.vsig_max;
        p.min_ngb_bin[i] = timebin_t(std::min(s.min_bin, 127.0));
        p.max_ngb_bin[i] = timebin_t(s.max_bin);
      }
    }
  }
}

template <class K>
void force_dispatch(Engine& e, const std::vector<std::int32_t>& groups) {
  const bool pe = e.prm.hydro.formulation_e == Formulation::pressure_entropy;
  if (e.prm.conduction.enabled) {
    if (pe) force_loop<K, true, true>(e, groups);
    else force_loop<K, true, false>(e, groups);
  } else {
    if (pe) force_loop<K, false, true>(e, groups);
    else force_loop<K, false, false>(e, groups);
  }
}

}  // namespace

void Engine::force() {
  const auto groups_used = active_groups();
  kernels::with_kernel(prm.kernel.name_e, [&](auto kern) { force_dispatch<decltype(kern)>(*this, groups_used); });
}

}  // namespace pesph
