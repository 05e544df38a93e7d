// Density loop: smoothing-length iteration to the neighbour-number constraint and the kernel sums
// of every formulation in one pass over the neighbours.
//
// Per active gas particle i with support H (comoving frame in cosmological runs; units of the run):
//   rho_i = sum_j m_j W_ij(H)                       kernel mass density (Springel & Hernquist 2002)
//   n_i   = sum_j W_ij(H)                           number density; constraint (Huang et al. 2019 eq. 3):
//           N_eff = (4 pi / 3) H^3 n_i = n_ngb
//   Y_i   = sum_j m_j A_j^(1/gamma) W_ij(H)         PESPH pressure "density" (Huang et al. 2019 eq. 6, Hopkins 2013)
//   and dX/dH of each for the grad-h terms (Hopkins 2013 eq. 5 / Huang et al. 2019 eq. 5).
//   div v, |curl v| with the standard SPH estimators (Monaghan 1992); with the CD10 switch, its
//   estimators (hydro/viscosity_cd10.hpp) through the one hook of the pass: their sums over the
//   same pairs (DensityPairs), then their per-particle values once H has converged.
//
// Gather only: each particle sums its own neighbours, so the loop is race-free and deterministic.
#include <algorithm>
#include <cmath>
#include <omp.h>

#include "pesph/engine.hpp"
#include "pesph/hydro/density_pairs.hpp"
#include "pesph/hydro/viscosity_cd10.hpp"
#include "pesph/select.hpp"
#include "pesph/subgrid/decoupling.hpp"

namespace pesph {
namespace {

constexpr double four_pi_3 = 4.0 * kernels::pi / 3.0;

struct Sums {
  double rho = 0, drho = 0, n = 0, dn = 0, Y = 0, dY = 0;
  double div = 0, curl[3] = {0, 0, 0};
  viscosity::cd10::Moments cd10;  ///< CD10 runs only
};

/// Candidates of one particle within its search radius (packed separations, select.hpp), and
/// scratch for the entries inside the current H.
struct NeighbourList : Selection {
  mutable Selection inside;              ///< scratch: the entries inside the current H
  mutable std::vector<double> packed;    ///< scratch: m, m A^(1/gamma), v of those, and the hook's rows
  mutable std::size_t stride = 0;
  std::vector<std::uint32_t> ranges;     ///< scratch: the candidate ranges within reach
};

/// Keep the candidates within radius R of particle i (one distance computation per candidate;
/// the h iteration then re-sums only this short list).
inline void filter_candidates(const Particles& p, const MinImage& img, std::size_t i,
                              double R, const CandidateList& c, NeighbourList& nl) {
  nl.reserve(c.n);
  nl.inside.reserve(c.n);
  if (nl.stride < c.n + select_pad) {
    nl.stride = c.n + select_pad;
    nl.packed.resize((5 + viscosity::cd10::scratch_rows) * nl.stride);
  }
  select_neighbours<false>(c, &p.pos[3 * i], R, 0, img, nl.ranges, nl);
}

template <class K, bool Full, bool CD10>
inline void sum_neighbours(const Engine& e, std::size_t i, double H, const NeighbourList& nl,
                           const double* mS, Sums& s) {
  const Particles& p = e.p;
  const double hinv = 1.0 / H, hinv3 = hinv * hinv * hinv, hinv4 = hinv3 * hinv;
  const double H2 = H * H;
  const double vxi = p.vpred[3 * i], vyi = p.vpred[3 * i + 1], vzi = p.vpred[3 * i + 2];
  s = Sums();
  // The list reaches 1.15 H: first the indices inside H, compacted branch-free (the in/out test
  // is unpredictable), then the sums over those.
  select_within(nl, H2, nl.inside);
  const Selection& in = nl.inside;
  const std::size_t ns = in.n;
  double* __restrict m_ = nl.packed.data();
  double* __restrict mS_ = m_ + nl.stride;
  double* __restrict vx_ = mS_ + nl.stride;
  double* __restrict vy_ = vx_ + nl.stride;
  double* __restrict vz_ = vy_ + nl.stride;
  pack_field(p.mass.data(), in.j.data(), ns, m_);
  pack_field(mS, in.j.data(), ns, mS_);
  if constexpr (Full) pack_vec3(p.vpred.data(), in.j.data(), ns, vx_, vy_, vz_);
  const double* __restrict r2_ = in.r2.data();
  const double* __restrict dx_ = in.dx.data();
  const double* __restrict dy_ = in.dy.data();
  const double* __restrict dz_ = in.dz.data();
  // Standard sums, vectorised over the packed arrays (omp simd lets the compiler reassociate the
  // sums; the order is still fixed, so results are deterministic).
  double rho = 0, drho = 0, n = 0, dn = 0, Y = 0, dY = 0;
  double div = 0, c0 = 0, c1 = 0, c2 = 0;
#pragma omp simd reduction(+ : rho, drho, n, dn, Y, dY, div, c0, c1, c2)
  for (std::size_t k = 0; k < ns; ++k) {
    const double r2 = r2_[k];
    const double r = std::sqrt(r2), q = r * hinv;
    double w, dw;
    K::eval(q, w, dw);
    const double W = K::sigma * hinv3 * w;
    const double dWdH = -K::sigma * hinv4 * (3.0 * w + q * dw);
    const double mj = m_[k];
    rho += mj * W;
    drho += mj * dWdH;
    n += W;
    dn += dWdH;
    Y += mS_[k] * W;
    dY += mS_[k] * dWdH;
    if constexpr (Full) {
      // m_j (dW/dr)/r; the self term (r = 0) has dv = 0 and contributes nothing.
      const double gradfac = r2 > 0.0 ? mj * K::sigma * hinv4 * dw / r : 0.0;
      const double dx = dx_[k], dy = dy_[k], dz = dz_[k];
      const double dvx = vxi - vx_[k], dvy = vyi - vy_[k], dvz = vzi - vz_[k];
      div += gradfac * (dvx * dx + dvy * dy + dvz * dz);
      c0 += gradfac * (dvy * dz - dvz * dy);
      c1 += gradfac * (dvz * dx - dvx * dz);
      c2 += gradfac * (dvx * dy - dvy * dx);
    }
  }
  s.rho = rho; s.drho = drho; s.n = n; s.dn = dn; s.Y = Y; s.dY = dY;
  s.div = div; s.curl[0] = c0; s.curl[1] = c1; s.curl[2] = c2;
  if constexpr (Full && CD10) {
    DensityPairs nb;
    nb.i = i; nb.n = ns; nb.j = in.j.data();
    nb.r2 = r2_; nb.dx = dx_; nb.dy = dy_; nb.dz = dz_;
    nb.m = m_; nb.vx = vx_; nb.vy = vy_; nb.vz = vz_;
    nb.vxi = vxi; nb.vyi = vyi; nb.vzi = vzi; nb.hinv = hinv; nb.hinv3 = hinv3;
    nb.scratch = vz_ + nl.stride;
    nb.stride = nl.stride;
    // dw/dt, hydro + gravity (engine.cpp update_dpdt; the hydro acceleration when it is that)
    const double* dwdt = e.dwdt();
    viscosity::cd10::accumulate<K>(nb, dwdt, p.div_v_prev.data(), s.cd10);
  }
}

struct LocalBuffers {
  CandidateList cand, cand2;
  NeighbourList nl;
};

template <class K, bool CD10>
std::size_t density_loop(Engine& e, const std::vector<std::int32_t>& groups, bool all,
                         const double* mS) {
  Particles& p = e.p;
  const EngineParams& prm = e.prm;
  const double Nd = prm.kernel.n_ngb, tol = prm.kernel.n_ngb_tolerance;
  const MinImage img = e.tree.image();
  // Supports must stay below half the periodic box for the minimum image to be exact.
  double h_cap = prm.kernel.h_max;
  const auto& box = prm.initial_conditions.box_size;
  if (prm.initial_conditions.periodic) h_cap = std::min(h_cap, 0.4999 * std::min({box[0], box[1], box[2]}));
  std::size_t total_iter = 0;
  // Decoupled wind particles (subgrid/decoupling.hpp) are left out of every coupled particle's sums.
  const double* dec = decoupled_flags(p);
#pragma omp parallel reduction(+ : total_iter)
  {
    LocalBuffers buf;
#pragma omp for schedule(dynamic, 4)
    for (std::size_t l = 0; l < groups.size(); ++l) {
      const TreeNode& group = e.tree.nodes[groups[l]];
      std::array<double, 3> glo, ghi;
      double Hmax;
      if (!active_extent(p, group, all, glo, ghi, Hmax)) continue;
      // Margin so that most h iterations stay inside the one candidate list of the group.
      double Rc = 1.15 * Hmax;
      e.tree.gather_soa(glo, ghi, Rc, false, false, p, buf.cand);
      for (std::uint32_t i = group.first; i < group.first + group.count; ++i) {
        if (!(all || p.active[i]) || !p.is_gas(i)) continue;
        double H = p.h[i], lo = 0.0, hi = 0.0;  // hi = 0: no upper bracket yet
        // The group's candidates hold every particle within Rc of its active particles' box, so
        // within Rc of i; the iteration re-sums those within 1.15 H_i.
        double R_cover = std::min(Rc, 1.15 * H);
        const bool drop = dec != nullptr && !(dec[i] > 0.0);
        filter_candidates(p, img, i, R_cover, buf.cand, buf.nl);
        if (drop) drop_decoupled(buf.nl, dec);
        auto regather = [&](double radius) {  // grown past the list: gather around i alone
          const std::array<double, 3> pt{p.pos[3 * i], p.pos[3 * i + 1], p.pos[3 * i + 2]};
          R_cover = radius;
          e.tree.gather_soa(pt, pt, R_cover, false, false, p, buf.cand2);
          filter_candidates(p, img, i, R_cover, buf.cand2, buf.nl);
          if (drop) drop_decoupled(buf.nl, dec);
        };
        Sums s;
        bool at_bound = false;
        double H_summed = -1.0;  // the H at which `s` holds the full sums
        for (int it = 0; it < 100; ++it) {
          ++total_iter;
          if (H > R_cover) regather(1.25 * H);
          // Full sums every time: in a running simulation the first guess (the drifted H) almost
          // always converges, and then no second pass over the neighbours is needed.
          sum_neighbours<K, true, CD10>(e, i, H, buf.nl, mS, s);
          H_summed = H;
          const double N = four_pi_3 * H * H * H * s.n;
          if (std::abs(N - Nd) <= tol) break;
          if (N < Nd) lo = H; else hi = H;
          const double dN = 4.0 * kernels::pi * H * H * s.n + four_pi_3 * H * H * H * s.dn;
          double Hn;
          if (dN > 0.0) {
            Hn = H - (N - Nd) / dN;
            Hn = std::clamp(Hn, H / 1.5, 1.5 * H);  // trust region around Newton
          } else {
            Hn = (N < Nd) ? 1.26 * H : H / 1.26;
          }
          // Keep inside the bracket; bisect in volume if Newton leaves it.
          if (hi > 0.0 && (Hn <= lo || Hn >= hi))
            Hn = std::cbrt(0.5 * (lo * lo * lo + hi * hi * hi));
          else if (hi == 0.0 && Hn <= lo)
            Hn = 1.26 * lo;
          if (hi > 0.0 && hi - lo < 1e-7 * hi) { H = hi; break; }  // coincident particles
          Hn = std::clamp(Hn, prm.kernel.h_min, h_cap);
          if (Hn == H) { at_bound = true; break; }
          H = Hn;
        }
        if (H != H_summed) {  // the loop ended on a new H: sum once more there
          if (H > R_cover) regather(1.25 * H);
          sum_neighbours<K, true, CD10>(e, i, H, buf.nl, mS, s);
        }
        // --- store the results of particle i (only i's own entries are written: race-free) ---
        p.h[i] = H;
        p.rho[i] = s.rho;
        if (p.has_Y) p.Y[i] = s.Y;
        p.n_eff[i] = float(four_pi_3 * H * H * H * s.n);
        // Physical divergence and curl (Huang et al. 2019 §2.3): v = w/a + H a x, grad_r = grad_x / a, so
        // div v = div_x w / a^2 + 3H and |curl v| = |curl_x w| / a^2 (a = 1, H = 0 outside cosmology).
        const double ia2 = 1.0 / (e.frame.a * e.frame.a), Hub = e.frame.hubble;
        p.div_v[i] = -s.div / s.rho * ia2 + 3.0 * Hub;
        p.curl_v[i] = std::sqrt(s.curl[0] * s.curl[0] + s.curl[1] * s.curl[1] + s.curl[2] * s.curl[2]) / s.rho * ia2;
        // Hopkins 2013 eq. 5 with the number constraint (x~ = 1, y~ = n):
        // q_i = (H/3n) dy/dH / [1 + (H/3n) dn/dH], y = rho (DESPH) or Y (PESPH); f_ij = 1 - q_i/x_j.
        const double denom = 1.0 + H / (3.0 * s.n) * s.dn;
        const double dy = (prm.hydro.formulation_e == Formulation::pressure_entropy) ? s.dY : s.drho;
        p.gradh_q[i] = (denom > 1e-3 && !at_bound) ? H / (3.0 * s.n) * dy / denom : 0.0;
        if constexpr (CD10) viscosity::cd10::finalize(p, i, s.cd10, s.rho, e.frame);
      }
    }
  }
  return total_iter;
}

template <class K>
std::size_t density_dispatch_cd10(Engine& e, const std::vector<std::int32_t>& groups, bool all,
                                  const double* mS) {
  if (e.prm.viscosity.scheme_e == Viscosity::cd10) return density_loop<K, true>(e, groups, all, mS);
  return density_loop<K, false>(e, groups, all, mS);
}

}  // namespace

std::size_t Engine::density(bool all) {
  // dw/dt in the current particle order (the tree rebuild permutes particles; dpdt_ is scratch).
  if (prm.viscosity.scheme_e == Viscosity::cd10) update_dpdt();
  // The weights of Y (PESPH): m_j A_j^(1/gamma) of every gas particle at the current time. They
  // are the volume weights x_j that update_thermo keeps for every gas particle (xvol), so the
  // sums read xvol and no per-particle scratch is held. Only when some x_j no longer matches
  // the current mass and entropy (a hook changed them since the last drift, or the pass is a
  // wake-up's at the end of a step, after the full kick of A) is a scratch copy made for this
  // pass, so that the force loop still sees the x_j of the last update_thermo. In the set-up
  // (xvol_free_) every gas particle's thermodynamics is recomputed after the pass: the weights
  // are written into xvol directly. DESPH (x = m) neither sums nor stores Y: the weights are
  // the masses and the Y sums are dropped (Particles::has_Y).
  const double* weights = p.mass.data();
  if (p.has_Y) {
    const double ginv = 1.0 / prm.hydro.gamma;
    double* x = p.xvol.data();
    std::size_t stale = 0;
    if (xvol_free_) {
#pragma omp parallel for schedule(static)
      for (std::size_t j = 0; j < p.n; ++j)
        if (p.is_gas(j)) x[j] = p.mass[j] * std::pow(p.entropy_pred[j], ginv);
    } else {
#pragma omp parallel for schedule(static) reduction(+ : stale)
      for (std::size_t j = 0; j < p.n; ++j)
        if (p.is_gas(j)) stale += x[j] != p.mass[j] * std::pow(p.entropy_pred[j], ginv);
    }
    weights = x;
    if (stale > 0) {
      std::vector<double>(p.n).swap(mS_);
#pragma omp parallel for schedule(static)
      for (std::size_t j = 0; j < p.n; ++j) mS_[j] = p.is_gas(j) ? p.mass[j] * std::pow(p.entropy_pred[j], ginv) : 0.0;
      weights = mS_.data();
    }
  }
  const auto groups_used = all ? tree.groups : active_groups();
  const std::size_t it = kernels::with_kernel(prm.kernel.name_e, [&](auto kern) {
    return density_dispatch_cd10<decltype(kern)>(*this, groups_used, all, weights);
  });
  std::vector<double>().swap(mS_);
#pragma omp parallel for schedule(static)
  for (std::size_t i = 0; i < p.n; ++i) {
    if (!(all || p.active[i]) || !p.is_gas(i)) continue;
    p.h_base[i] = p.h[i];
    p.rho_base[i] = p.rho[i];
    if (p.has_Y) p.Y_base[i] = p.Y[i];
    p.ti_density[i] = ti_current;
  }
  return it;
}

}  // namespace pesph
