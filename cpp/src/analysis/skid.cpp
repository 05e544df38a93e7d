// SKID-style sliding (pesph::skid_slide, cpp/include/pesph/skid.hpp): each point climbs the
// density field of the sources (cubic-spline / M4 kernel, Monaghan & Lattanzio 1985, 3D
// normalisation 8 / (pi H^3) on the support H) along grad rho in steps of tau / 2, as Stadel's
// SKID slides its "moving particles" along the initial density gradient until they oscillate in
// a well of size tau. The field is that of the fixed source positions, so every point is
// independent: OpenMP over points, no shared state.
//
// Neighbour search: the analysis k-d tree (kdtree.hpp) over the sources, periodic: the
// n_smooth nearest give H, and their list (or a ball search of radius tau when tau is larger)
// the gradient. (A uniform cell grid, as fof_labels below uses, costs O(cells) per search when
// H spans many cells: the galaxy particles of a cosmological box are few and clustered, so the
// 64th neighbour of most of them lies megaparsecs away.)
#include "pesph/skid.hpp"

#include "pesph/kdtree.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <queue>
#include <vector>

namespace pesph {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Grid {
  int nc = 1;
  double cell = 1.0, box = 1.0;
  std::vector<std::uint32_t> start;  // CSR offsets, nc^3 + 1
  std::vector<std::uint32_t> order;  // source indices sorted by cell
  int index(double v) const {
    int i = int(v / cell);
    return i < 0 ? 0 : (i >= nc ? nc - 1 : i);
  }
};

Grid build_grid(const double* src, std::size_t n, double box, double tau) {
  Grid g;
  g.box = box;
  g.nc = std::max(1, std::min(128, int(box / tau)));
  g.cell = box / g.nc;
  const std::size_t nc3 = std::size_t(g.nc) * g.nc * g.nc;
  std::vector<std::uint32_t> cell_of(n);
  g.start.assign(nc3 + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t c = (std::size_t(g.index(src[3 * i])) * g.nc + g.index(src[3 * i + 1])) * g.nc +
                          g.index(src[3 * i + 2]);
    cell_of[i] = std::uint32_t(c);
    ++g.start[c + 1];
  }
  for (std::size_t c = 0; c < nc3; ++c) g.start[c + 1] += g.start[c];
  g.order.resize(n);
  std::vector<std::uint32_t> fill(g.start.begin(), g.start.end() - 1);
  for (std::size_t i = 0; i < n; ++i) g.order[fill[cell_of[i]]++] = std::uint32_t(i);
  return g;
}

inline double wrap(double d, double box) {
  if (d > 0.5 * box) return d - box;
  if (d < -0.5 * box) return d + box;
  return d;
}

// Visit every source in the cells at Chebyshev distance [s_lo, s_hi] from the cell of x,
// calling f(j, dx, dy, dz, r2) with dx = x - x_j (minimum image). When 2 s_hi + 1 >= nc the
// offsets would wrap onto the same cells, so every cell is visited once instead (s_lo must then
// be 0).
template <class F>
void visit_shells(const Grid& g, const double* src, const double* x, int s_lo, int s_hi, F&& f) {
  auto visit_cell = [&](int ix, int iy, int iz) {
    const std::size_t cell = (std::size_t(ix) * g.nc + iy) * g.nc + iz;
    for (std::uint32_t k = g.start[cell]; k < g.start[cell + 1]; ++k) {
      const std::uint32_t j = g.order[k];
      const double dx = wrap(x[0] - src[3 * j], g.box), dy = wrap(x[1] - src[3 * j + 1], g.box),
                   dz = wrap(x[2] - src[3 * j + 2], g.box);
      f(j, dx, dy, dz, dx * dx + dy * dy + dz * dz);
    }
  };
  if (2 * s_hi + 1 >= g.nc) {
    for (int ix = 0; ix < g.nc; ++ix)
      for (int iy = 0; iy < g.nc; ++iy)
        for (int iz = 0; iz < g.nc; ++iz) visit_cell(ix, iy, iz);
    return;
  }
  const int ci[3] = {g.index(x[0]), g.index(x[1]), g.index(x[2])};
  for (int a = -s_hi; a <= s_hi; ++a)
    for (int b = -s_hi; b <= s_hi; ++b)
      for (int c = -s_hi; c <= s_hi; ++c) {
        if (std::max(std::abs(a), std::max(std::abs(b), std::abs(c))) < s_lo) continue;
        visit_cell((ci[0] + a + g.nc) % g.nc, (ci[1] + b + g.nc) % g.nc, (ci[2] + c + g.nc) % g.nc);
      }
}

// grad rho at x of the M4-kernel density of the sources with support H: over the k nearest
// (`ngb`, when their farthest distance is H) or a ball search of radius H.
void gradient(const double* src, const double* mass, double box, const double* x, double H,
              const std::vector<std::pair<double, std::uint32_t>>* ngb, const KdTree& tree,
              double out[3]) {
  out[0] = out[1] = out[2] = 0.0;
  const double H2 = H * H, inv_H = 1.0 / H, norm = 8.0 / kPi * inv_H * inv_H * inv_H * inv_H;
  auto add = [&](std::uint32_t j, double dx, double dy, double dz, double r2) {
    if (r2 >= H2 || r2 <= 0.0) return;
    const double r = std::sqrt(r2), q = r * inv_H;
    const double dw = q < 0.5 ? -12.0 * q + 18.0 * q * q : -6.0 * (1.0 - q) * (1.0 - q);
    const double coef = mass[j] * norm * dw / r;
    out[0] += coef * dx;
    out[1] += coef * dy;
    out[2] += coef * dz;
  };
  if (ngb) {
    for (const auto& e : *ngb) {
      const std::uint32_t j = e.second;
      const double dx = wrap(x[0] - src[3 * j], box), dy = wrap(x[1] - src[3 * j + 1], box),
                   dz = wrap(x[2] - src[3 * j + 2], box);
      add(j, dx, dy, dz, dx * dx + dy * dy + dz * dz);
    }
  } else {
    tree.ball(x, H, add);
  }
}

}  // namespace

void skid_slide(const double* src, const double* mass, std::size_t n, double* x, std::size_t m,
                double box, double tau, int n_smooth, int max_steps, int history, int threads,
                int* steps, double h_max) {
  if (n == 0 || m == 0) return;
  KdTree tree;
  tree.build(src, mass, n, box, 8);
  const int k = std::max(2, std::min(n_smooth, int(n)));
  const int hist = std::max(1, history);
  if (threads <= 0) threads = omp_get_max_threads();
#pragma omp parallel num_threads(threads)
  {
    std::vector<std::pair<double, std::uint32_t>> ngb;
    ngb.reserve(k);
    std::vector<double> past(3 * (hist + 1));
#pragma omp for schedule(dynamic, 16)
    for (long long i = 0; i < (long long)m; ++i) {
      double* p = x + 3 * i;
      for (int d = 0; d < 3; ++d) past[d] = p[d];
      int step = 1;
      for (; step <= max_steps; ++step) {
        const double dk = std::sqrt(tree.nearest(p, k, ngb));
        double H = std::max(dk, tau);
        if (h_max > 0.0) H = std::min(H, std::max(h_max, tau));
        double gr[3];
        gradient(src, mass, box, p, H, H == dk ? &ngb : nullptr, tree, gr);
        const double norm = std::sqrt(gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]);
        if (!(norm > 0.0)) break;
        for (int d = 0; d < 3; ++d) {
          double v = p[d] + 0.5 * tau * gr[d] / norm;
          v = std::fmod(v, box);
          if (v < 0.0) v += box;
          if (v >= box) v = 0.0;
          p[d] = v;
        }
        const int slot = step % (hist + 1);
        for (int d = 0; d < 3; ++d) past[3 * slot + d] = p[d];
        if (step > hist) {  // moved less than tau over the last `hist` steps
          const int old = (step - hist) % (hist + 1);
          double r2 = 0.0;
          for (int d = 0; d < 3; ++d) {
            const double dd = wrap(p[d] - past[3 * old + d], box);
            r2 += dd * dd;
          }
          if (r2 < tau * tau) break;
        }
      }
      if (steps) steps[i] = std::min(step, max_steps);
    }
  }
}

}  // namespace pesph

namespace pesph {

void softened_potential(const double* targets, std::size_t m, const double* src, const double* mass,
                        std::size_t n, double box, double a, double eps, double G, double* phi,
                        int threads) {
  if (threads <= 0) threads = omp_get_max_threads();
  const double eps2 = eps * eps, a2 = a * a;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (long long i = 0; i < (long long)m; ++i) {
    const double* t = targets + 3 * i;
    double sum = 0.0;
    for (std::size_t j = 0; j < n; ++j) {
      const double dx = wrap(t[0] - src[3 * j], box), dy = wrap(t[1] - src[3 * j + 1], box),
                   dz = wrap(t[2] - src[3 * j + 2], box);
      sum += mass[j] / std::sqrt(a2 * (dx * dx + dy * dy + dz * dz) + eps2);
    }
    phi[i] = -G * sum;
  }
}

}  // namespace pesph

namespace pesph {
namespace {

std::size_t find_root(std::vector<std::size_t>& parent, std::size_t i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];  // path halving
    i = parent[i];
  }
  return i;
}

}  // namespace

void fof_labels(const double* pos, std::size_t n, double box, double link, long long* labels) {
  if (n == 0) return;
  const Grid g = build_grid(pos, n, box, link);
  std::vector<std::size_t> parent(n);
  for (std::size_t i = 0; i < n; ++i) parent[i] = i;
  const double l2 = link * link;
  const int s = int(std::ceil(link / g.cell));
  for (std::size_t i = 0; i < n; ++i) {
    visit_shells(g, pos, pos + 3 * i, 0, s, [&](std::uint32_t j, double, double, double, double r2) {
      if (j <= i || r2 >= l2) return;
      const std::size_t a = find_root(parent, i), b = find_root(parent, j);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    });
  }
  for (std::size_t i = 0; i < n; ++i) labels[i] = (long long)find_root(parent, i);
}

}  // namespace pesph

namespace pesph {

void tree_potential(const double* targets, std::size_t m, const double* src, const double* mass,
                    std::size_t n, double box, double a, double eps, double G, double theta,
                    const double* centre, double* phi, int threads) {
  // one open-space frame around `centre`: minimum-image offsets, scaled to physical
  std::vector<double> y(3 * n), t(3 * m);
  for (std::size_t j = 0; j < n; ++j)
    for (int d = 0; d < 3; ++d) y[3 * j + d] = a * wrap(src[3 * j + d] - centre[d], box);
  for (std::size_t i = 0; i < m; ++i)
    for (int d = 0; d < 3; ++d) t[3 * i + d] = a * wrap(targets[3 * i + d] - centre[d], box);
  KdTree tree;
  tree.build(y.data(), mass, n, 0.0, 8);
  if (threads <= 0) threads = omp_get_max_threads();
  const double eps2 = eps * eps;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (long long i = 0; i < (long long)m; ++i) phi[i] = -G * tree.potential(&t[3 * i], eps2, theta);
}

namespace {

// One group's unbinding (skid_unbind). Positions in the physical frame of the members' centre
// of mass (minimum-image offsets from the first member, averaged), so that a background within
// half a box of that centre keeps its true offsets.
long long unbind_one(const double* gpos, const double* gvel, const double* gmass, const long long* mem,
                     std::size_t n, const double* bpos, const double* bmass, const long long* bg,
                     std::size_t nb, const UnbindParams& prm, unsigned char* keep) {
  double ref[3] = {0.0, 0.0, 0.0}, msum = 0.0;
  {
    const double* first = gpos + 3 * mem[0];
    for (std::size_t i = 0; i < n; ++i) {
      const long long j = mem[i];
      for (int d = 0; d < 3; ++d) ref[d] += gmass[j] * wrap(gpos[3 * j + d] - first[d], prm.box);
      msum += gmass[j];
    }
    for (int d = 0; d < 3; ++d) ref[d] = first[d] + (msum > 0.0 ? ref[d] / msum : 0.0);
  }
  const double eps2 = prm.eps * prm.eps;
  std::vector<double> X(3 * n), V(3 * n), M(n), phi_bg(n, 0.0), Y(3 * nb), MB(nb);
  for (std::size_t i = 0; i < n; ++i) {
    const long long j = mem[i];
    for (int d = 0; d < 3; ++d) {
      X[3 * i + d] = prm.a * wrap(gpos[3 * j + d] - ref[d], prm.box);
      V[3 * i + d] = gvel[3 * j + d];
    }
    M[i] = gmass[j];
    keep[i] = 1;
  }
  for (std::size_t i = 0; i < nb; ++i) {
    const long long j = bg[i];
    for (int d = 0; d < 3; ++d) Y[3 * i + d] = prm.a * wrap(bpos[3 * j + d] - ref[d], prm.box);
    MB[i] = bmass[j];
  }
  if (nb) {  // the matter around the group that is not a member: computed once
    KdTree bt;
    bt.build(Y.data(), MB.data(), nb, 0.0, 8);
    for (std::size_t i = 0; i < n; ++i) phi_bg[i] = bt.potential(&X[3 * i], eps2, prm.theta);
  }
  std::vector<std::uint32_t> alive(n);
  for (std::size_t i = 0; i < n; ++i) alive[i] = std::uint32_t(i);
  std::vector<double> XA, MA, E;
  std::vector<std::uint32_t> unbound;
  long long iterations = 0;
  KdTree mt;
  while (alive.size() >= std::size_t(std::max(1, prm.min_members))) {
    ++iterations;
    const std::size_t na = alive.size();
    XA.resize(3 * na);
    MA.resize(na);
    double mtot = 0.0, xc[3] = {0, 0, 0};
    for (std::size_t k = 0; k < na; ++k) {
      const std::uint32_t i = alive[k];
      for (int d = 0; d < 3; ++d) XA[3 * k + d] = X[3 * i + d];
      MA[k] = M[i];
      mtot += M[i];
      for (int d = 0; d < 3; ++d) xc[d] += M[i] * X[3 * i + d];
    }
    for (int d = 0; d < 3; ++d) xc[d] /= mtot;
    // v physical = peculiar + Hubble flow about the centre of mass; E relative to its mean
    double vc[3] = {0, 0, 0};
    for (std::size_t k = 0; k < na; ++k) {
      const std::uint32_t i = alive[k];
      for (int d = 0; d < 3; ++d) vc[d] += M[i] * (V[3 * i + d] + prm.hubble * (X[3 * i + d] - xc[d]));
    }
    for (int d = 0; d < 3; ++d) vc[d] /= mtot;
    mt.build(XA.data(), MA.data(), na, 0.0, 8);
    E.resize(na);
    unbound.clear();
    for (std::size_t k = 0; k < na; ++k) {
      const std::uint32_t i = alive[k];
      const double phi = -prm.G * (phi_bg[i] + mt.potential(&XA[3 * k], eps2, prm.theta, (long long)k));
      double v2 = 0.0;
      for (int d = 0; d < 3; ++d) {
        const double v = V[3 * i + d] + prm.hubble * (X[3 * i + d] - xc[d]) - vc[d];
        v2 += v * v;
      }
      E[k] = 0.5 * v2 + phi;
      if (E[k] > 0.0) unbound.push_back(std::uint32_t(k));
    }
    if (unbound.empty()) break;
    // the most unbound `fraction` of the unbound (at least one) leave before the potential
    // and the centre-of-mass velocity are recomputed
    const std::size_t n_drop =
        std::max<std::size_t>(1, std::size_t(std::floor(prm.fraction * double(unbound.size()))));
    std::partial_sort(unbound.begin(), unbound.begin() + n_drop, unbound.end(),
                      [&](std::uint32_t p, std::uint32_t q) { return E[p] > E[q] || (E[p] == E[q] && p < q); });
    for (std::size_t r = 0; r < n_drop; ++r) keep[alive[unbound[r]]] = 0;
    std::size_t w = 0;
    for (std::size_t k = 0; k < na; ++k)
      if (keep[alive[k]]) alive[w++] = alive[k];
    alive.resize(w);
  }
  if (alive.size() < std::size_t(std::max(1, prm.min_members)))
    for (std::size_t i = 0; i < n; ++i) keep[i] = 0;
  return iterations;
}

}  // namespace

void skid_unbind(const double* gpos, const double* gvel, const double* gmass, const long long* member,
                 const long long* member_off, std::size_t n_groups, const double* bpos,
                 const double* bmass, const long long* bg, const long long* bg_off,
                 const UnbindParams& prm, unsigned char* keep, long long* iterations) {
  int threads = prm.threads <= 0 ? omp_get_max_threads() : prm.threads;
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (long long g = 0; g < (long long)n_groups; ++g) {
    const std::size_t n = std::size_t(member_off[g + 1] - member_off[g]);
    const std::size_t nb = std::size_t(bg_off[g + 1] - bg_off[g]);
    long long it = 0;
    if (n) it = unbind_one(gpos, gvel, gmass, member + member_off[g], n, bpos, bmass, bg + bg_off[g], nb,
                           prm, keep + member_off[g]);
    if (iterations) iterations[g] = it;
  }
}

}  // namespace pesph
