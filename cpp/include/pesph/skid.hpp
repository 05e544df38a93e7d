// SKID-style sliding of particles to the maxima of a fixed density field (the hot loop of
// pesph.analysis.galaxies; Stadel's SKID, Kereš et al. 2005 §2.3). See cpp/src/analysis/skid.cpp.
#pragma once
#include <cstddef>

namespace pesph {

/// Slide the M points `x` (M x 3, comoving, in [0, box)) along the gradient of the cubic-spline
/// kernel density of the N sources (`src`, N x 3, in [0, box); `mass`), support H(x) = max(the
/// distance to the n_smooth-th source, tau), in steps of tau/2, until a point moved less than
/// tau over the last `history` steps or `max_steps` were made. Periodic box of edge `box`.
/// `x` is overwritten with the final positions (wrapped into [0, box)). threads <= 0: OpenMP
/// default. Deterministic for any thread count (every point is independent). `steps` (M values,
/// or nullptr): the number of steps each point made. h_max > 0 caps the support at
/// max(h_max, tau): a point with no source within it stops where it is.
void skid_slide(const double* src, const double* mass, std::size_t n, double* x, std::size_t m,
                double box, double tau, int n_smooth, int max_steps, int history, int threads,
                int* steps = nullptr, double h_max = 0.0);

}  // namespace pesph

namespace pesph {

/// Plummer-softened potential -G sum_j m_j / sqrt(r_ij^2 + eps^2) at the M `targets` of the N
/// sources (both N x 3 comoving, minimum image in a periodic box of edge `box`; distances
/// scaled by `a` to physical, eps physical), written to `phi` (M values, units of G * mass /
/// length). Direct summation, OpenMP over targets; for the unbinding of galaxies.
void softened_potential(const double* targets, std::size_t m, const double* src, const double* mass,
                        std::size_t n, double box, double a, double eps, double G, double* phi,
                        int threads);

}  // namespace pesph

namespace pesph {

/// Friends-of-friends labels (Davis et al. 1985) of n points (n x 3, in [0, box)) with linking
/// length `link` in a periodic box: union-find over the pairs closer than `link`, found on a
/// cell grid, so memory is O(n) whatever the clustering. labels[i] = smallest index of i's group.
void fof_labels(const double* pos, std::size_t n, double box, double link, long long* labels);

}  // namespace pesph

namespace pesph {

/// Barnes & Hut (1986) tree potential -G sum_j m_j / sqrt(r_ij^2 + eps^2) at the M `targets` of
/// the N sources (comoving, periodic box of edge `box`), in one open-space frame of minimum-image
/// offsets from `centre` (the sources must lie within half a box of it), distances scaled by `a`
/// to physical, eps physical; monopoles with opening angle `theta` (0: direct summation). A
/// target that is a source gets its own -G m / eps term.
void tree_potential(const double* targets, std::size_t m, const double* src, const double* mass,
                    std::size_t n, double box, double a, double eps, double G, double theta,
                    const double* centre, double* phi, int threads);

/// Parameters of skid_unbind (units: comoving box and positions, physical eps [kpc], hubble
/// [km/s per physical kpc], G in the units of mass and (km/s)^2 kpc).
struct UnbindParams {
  double box = 1.0, a = 1.0, hubble = 0.0, eps = 1.0, G = 1.0, theta = 0.5, fraction = 0.1;
  int min_members = 16, threads = 0;
};

/// SKID's unbinding of groups of galaxy particles (Stadel's SKID; Kereš et al. 2005 §2.3): group
/// g's members are gal[member[member_off[g] .. member_off[g+1])] (positions, peculiar velocities
/// [km/s], masses); its background the matter b[bg[bg_off[g] .. bg_off[g+1])] around it that is
/// not a member. Each member's specific energy is |v - v_cm|^2 / 2 + phi, v physical (peculiar
/// plus the Hubble flow about the members' centre of mass), phi the Plummer-softened tree
/// potential of the background (computed once) and of the remaining members (recomputed after
/// each removal). While some member has E > 0, the most unbound `fraction` of those (at least
/// one; fraction 0: one at a time) are removed; a group left with fewer than min_members loses
/// every member. keep[k] (one per entry of `member`): 1 if bound. iterations[g]: potential
/// evaluations of group g. OpenMP over groups; deterministic for any thread count.
void skid_unbind(const double* gpos, const double* gvel, const double* gmass, const long long* member,
                 const long long* member_off, std::size_t n_groups, const double* bpos,
                 const double* bmass, const long long* bg, const long long* bg_off,
                 const UnbindParams& prm, unsigned char* keep, long long* iterations);

}  // namespace pesph
