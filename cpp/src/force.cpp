// Force loop: pressure force of both formulations, artificial viscosity and conduction, for
// active particles. One-sided ("gather-scatter" symmetric criterion r < max(H_i, H_j)): every
// active particle sums the full pair force of each neighbour itself, with pair terms written
// so that the i-j and j-i evaluations are bitwise mirror images; momentum is then conserved to
// round-off when all particles are active, and the loop needs no atomics.
//
// Pressure force, general Hopkins (2013) form (seed eqs. 4-5), with h from the number constraint:
//   m_i dv_i/dt = - sum_j x_i x_j [ (P_i/y_i^2) f_ij grad_i W_ij(H_i) + (P_j/y_j^2) f_ji grad_i W_ij(H_j) ]
//   f_ij = 1 - q_i / x_j
//   DESPH (Springel & Hernquist 2002): x = m, y = rho, P = A rho^gamma.
//   PESPH (Hopkins 2013, seed eqs. 6-9): x = m A^(1/gamma), y = Y, P = Y^gamma.
// Artificial viscosity (seed eqs. 11-12, GADGET-2 signal-velocity form, Springel 2005 eq. 14):
//   Pi_ij = -(alpha_ij/2) v_sig w_ij / rho_ij * (B_i + B_j)/2 for w_ij = v_ij.r_ij/|r_ij| < 0,
//   v_sig = c_i + c_j - 3 w_ij, rho_ij the mean kernel (mass) density, alpha_ij = (alpha_i+alpha_j)/2,
//   B the Balsara factor (1 when off or for CD10).
//   dv_i/dt -= sum_j m_j Pi_ij grad_i Wbar_ij,  du_i/dt += 1/2 sum_j m_j Pi_ij v_ij.grad_i Wbar_ij.
// Artificial conduction (seed eq. 22, Read & Hayfield 2012), in its energy form, which is
//   pairwise antisymmetric: du_i/dt += sum_j (m_j/rho_ij) alpha_c v_sig,c L_ij (u_i - u_j) dWbar/dr,
//   v_sig,c = max(c_i + c_j - 3 w_ij, 0), L_ij = |P_i - P_j|/(P_i + P_j).
// du/dt is converted to dA/dt with the formulation's thermodynamic density (rho or Y/S):
//   dA/dt = (gamma-1) rho_thermo^(1-gamma) du/dt = (A/u) du/dt.
// Comoving runs (GADGET-2 conventions, Springel 2005 §3.2): every quantity is comoving (x, H,
// rho_c, A, c_c = sqrt(gamma P_c / rho_c)) except the pair velocity, which is the physical
// relative velocity including the Hubble flow, (w_ij.r/|r|)/a + H a |r|, in units of the comoving
// sound speed (divided by a^-3(gamma-1)/2): vdotr = visc_v w_ij.r + visc_h r^2. With that one
// change the pressure and viscous accelerations are the comoving f_c of dw/dt = a^-3(gamma-1) f_c
// and the entropy rate is the comoving r_c of dA/dt = a^-(3(gamma-1)/2+1) r_c (cosmology.hpp).
#include <algorithm>
#include <cmath>

#include "pesph/engine.hpp"

namespace pesph {
namespace {

template <class K, bool Conduction>
void force_loop(Engine& e, const std::vector<std::int32_t>& leaves) {
  Particles& p = e.p;
  const EngineParams& prm = e.prm;
  const double dcl = prm.density_contrast_limit, alpha_c = prm.alpha_cond;
  const bool constant_alpha = prm.viscosity_e == Viscosity::constant;
  const MinImage img = e.tree.image();
  const double cv = e.visc_v_, ch = e.visc_h_;  // comoving frame factors (1, 0 outside cosmology)
#pragma omp parallel
  {
    std::vector<std::uint32_t> cand, pj;
    std::vector<double> xs, pdx, pr2;
    std::vector<LeafRange> ranges;
#pragma omp for schedule(dynamic, 4)
    for (std::size_t l = 0; l < leaves.size(); ++l) {
      const TreeNode& leaf = e.tree.nodes[leaves[l]];
      double Hmax = 0.0;
      for (std::uint32_t i = leaf.first; i < leaf.first + leaf.count; ++i)
        if (p.active[i] && p.is_gas(i)) Hmax = std::max(Hmax, p.h[i]);
      if (Hmax <= 0.0) continue;
      e.tree.gather(leaf.lo, leaf.hi, Hmax, true, p, cand, xs, &ranges);
      if (pj.size() < cand.size()) { pj.resize(cand.size()); pdx.resize(3 * cand.size()); pr2.resize(cand.size()); }
      for (std::uint32_t i = leaf.first; i < leaf.first + leaf.count; ++i) {
        if (!p.active[i] || !p.is_gas(i)) continue;
        const double xi = p.pos[3 * i], yi = p.pos[3 * i + 1], zi = p.pos[3 * i + 2];
        const double vxi = p.vpred[3 * i], vyi = p.vpred[3 * i + 1], vzi = p.vpred[3 * i + 2];
        const double Hi = p.h[i], Hi2 = Hi * Hi, hinv_i = p.h_inv[i], hinv4_i = hinv_i * hinv_i * hinv_i * hinv_i;
        const double x_i = p.xvol[i], inv_x_i = p.inv_x[i], q_over_x_i = p.q_over_x[i], Poy2_i = p.P_over_y2[i];
        const double minv_i = 1.0 / p.mass[i], c_i = p.csound[i], rho_i = p.rho[i];
        const double alpha_i = constant_alpha ? prm.alpha : p.alpha[i], B_i = p.balsara[i];
        const double P_i = p.pressure[i], u_i = p.u[i];
        double ax = 0, ay = 0, az = 0, du = 0, vsig_max = 2.0 * c_i;
        int min_bin = 127, max_bin_ngb = 0;
        // Pass 1: the interacting pairs (r < max(H_i, H_j), j != i), compacted branch-free, so
        // that the unpredictable in/out test does not stall the physics pass below.
        std::size_t npair = 0;
        for (const LeafRange& lr : ranges) {
          const TreeNode& cl = e.tree.nodes[lr.node];
          const double R = std::max(Hi, cl.h_max);
          if (e.tree.point_dist2(&p.pos[3 * i], cl) >= R * R) continue;
          for (std::uint32_t k = lr.begin; k < lr.end; ++k) {
            const std::uint32_t j = cand[k];
            double dx = xi - xs[3 * k], dy = yi - xs[3 * k + 1], dz = zi - xs[3 * k + 2];
            img.apply(dx, dy, dz);
            const double r2 = dx * dx + dy * dy + dz * dz;
            const double Hj = p.h[j];
            pj[npair] = j;
            pdx[3 * npair] = dx; pdx[3 * npair + 1] = dy; pdx[3 * npair + 2] = dz;
            pr2[npair] = r2;
            npair += (j != i) & ((r2 < Hi2) | (r2 < Hj * Hj));
          }
        }
        // Pass 2: the pair terms.
        for (std::size_t k = 0; k < npair; ++k) {
          const std::uint32_t j = pj[k];
          const double dx = pdx[3 * k], dy = pdx[3 * k + 1], dz = pdx[3 * k + 2], r2 = pr2[k];
          const double r = std::sqrt(r2), rinv = 1.0 / r;
          // Branch-free: q clamped to 1 gives W' = 0 outside a support (kernels.hpp).
          double w, dw;
          K::eval(std::min(r * hinv_i, 1.0), w, dw);
          const double Fi = K::sigma * hinv4_i * dw * rinv;  // (dW/dr)/r at H_i
          const double hinv_j = p.h_inv[j];
          K::eval(std::min(r * hinv_j, 1.0), w, dw);
          const double Fj = K::sigma * hinv_j * hinv_j * hinv_j * hinv_j * dw * rinv;
          const double x_j = p.xvol[j];
          // grad-h factors, clamping the volume-weight ratio (large entropy contrasts in PESPH).
          // Both are written with the same operands in the i-j and j-i evaluations (exact mirror).
          const double f_ij = 1.0 - q_over_x_i * std::min(x_i * p.inv_x[j], dcl);
          const double f_ji = 1.0 - p.q_over_x[j] * std::min(x_j * inv_x_i, dcl);
          const double pres = x_i * x_j * (Poy2_i * f_ij * Fi + p.P_over_y2[j] * f_ji * Fj) * minv_i;
          const double dvx = vxi - p.vpred[3 * j], dvy = vyi - p.vpred[3 * j + 1], dvz = vzi - p.vpred[3 * j + 2];
          const double vdotr = cv * (dvx * dx + dvy * dy + dvz * dz) + ch * r2;
          const double wij = vdotr * rinv;
          const double w_neg = std::min(wij, 0.0);  // approaching pairs only (viscosity)
          const double c_j = p.csound[j];
          const double vsig = c_i + c_j - 3.0 * w_neg;
          vsig_max = std::max(vsig_max, vsig);
          const double Fbar = 0.5 * (Fi + Fj);
          const double inv_rho_ij = 2.0 / (rho_i + p.rho[j]);
          const double alpha_ij = 0.5 * (alpha_i + (constant_alpha ? prm.alpha : p.alpha[j]));
          const double Pi_ij = -0.5 * alpha_ij * vsig * w_neg * inv_rho_ij * 0.5 * (B_i + p.balsara[j]);
          const double visc = p.mass[j] * Pi_ij * Fbar;
          const double fac = pres + visc;
          du += 0.5 * visc * vdotr;
          if constexpr (Conduction) {
            const double vsig_c = std::max(c_i + c_j - 3.0 * wij, 0.0);
            const double P_j = p.pressure[j];
            const double L_ij = std::abs(P_i - P_j) / (P_i + P_j);
            du += p.mass[j] * inv_rho_ij * alpha_c * vsig_c * L_ij * (u_i - p.u[j]) * Fbar * r;
          }
          ax -= fac * dx;
          ay -= fac * dy;
          az -= fac * dz;
          min_bin = std::min<int>(min_bin, p.bin[j]);
          max_bin_ngb = std::max<int>(max_bin_ngb, p.bin[j]);
        }
        p.acc[3 * i] = ax;
        p.acc[3 * i + 1] = ay;
        p.acc[3 * i + 2] = az;
        p.dAdt[i] = (u_i > 0.0 ? p.entropy_pred[i] / u_i : 0.0) * du;
        p.v_sig[i] = vsig_max;
        p.min_ngb_bin[i] = timebin_t(std::min(min_bin, 127));
        p.max_ngb_bin[i] = timebin_t(max_bin_ngb);
      }
    }
  }
}

template <class K>
void force_dispatch(Engine& e, const std::vector<std::int32_t>& leaves) {
  if (e.prm.conduction) force_loop<K, true>(e, leaves);
  else force_loop<K, false>(e, leaves);
}

}  // namespace

void Engine::force() {
  const auto leaves_used = active_leaves();
  switch (prm.kernel_e) {
    case kernels::KernelType::cubic: force_dispatch<kernels::Cubic>(*this, leaves_used); break;
    case kernels::KernelType::quintic: force_dispatch<kernels::Quintic>(*this, leaves_used); break;
    case kernels::KernelType::wendland_c2: force_dispatch<kernels::WendlandC2>(*this, leaves_used); break;
    case kernels::KernelType::wendland_c4: force_dispatch<kernels::WendlandC4>(*this, leaves_used); break;
  }
}

}  // namespace pesph
