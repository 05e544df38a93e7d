// Python binding of the analysis hot loop (cpp/include/pesph/skid.hpp), used by
// src/pesph/analysis/galaxies.py: _engine.skid_slide, _engine.softened_potential,
// _engine.tree_potential, _engine.skid_unbind and _engine.fof_labels. float64 (int64 indices),
// C-contiguous; GIL released.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstring>
#include <stdexcept>

#include "pesph/projection.hpp"
#include "pesph/skid.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using CArr = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

nb::object skid_slide_py(CArr src, CArr mass, CArr x, double box, double tau, int n_smooth,
                         int max_steps, int history, int threads, bool return_steps, double h_max) {
  if (src.ndim() != 2 || src.shape(1) != 3) throw std::invalid_argument("skid_slide: src must be (N, 3)");
  if (x.ndim() != 2 || x.shape(1) != 3) throw std::invalid_argument("skid_slide: x must be (M, 3)");
  if (mass.ndim() != 1 || mass.shape(0) != src.shape(0))
    throw std::invalid_argument("skid_slide: mass must have shape (N,)");
  if (!(box > 0.0) || !(tau > 0.0)) throw std::invalid_argument("skid_slide: box and tau must be > 0");
  const std::size_t m = x.shape(0), shape[2] = {m, 3};
  double* out = new double[3 * m + 1];
  std::memcpy(out, x.data(), sizeof(double) * 3 * m);
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  int* steps = new int[m + 1];
  nb::capsule steps_owner(steps, [](void* p) noexcept { delete[] static_cast<int*>(p); });
  {
    nb::gil_scoped_release release;
    pesph::skid_slide(src.data(), mass.data(), src.shape(0), out, m, box, tau, n_smooth,
                      max_steps, history, threads, steps, h_max);
  }
  nb::object pos = nb::cast(nb::ndarray<nb::numpy, double>(out, 2, shape, owner));
  if (!return_steps) return pos;
  const std::size_t shape1[1] = {m};
  return nb::make_tuple(pos, nb::cast(nb::ndarray<nb::numpy, int>(steps, 1, shape1, steps_owner)));
}

nb::object tree_potential_py(CArr targets, CArr src, CArr mass, double box, double a, double eps,
                             double G, double theta, CArr centre, int threads) {
  if (targets.ndim() != 2 || targets.shape(1) != 3 || src.ndim() != 2 || src.shape(1) != 3)
    throw std::invalid_argument("tree_potential: targets and src must be (M, 3) and (N, 3)");
  if (mass.ndim() != 1 || mass.shape(0) != src.shape(0))
    throw std::invalid_argument("tree_potential: mass must have shape (N,)");
  if (centre.ndim() != 1 || centre.shape(0) != 3) throw std::invalid_argument("tree_potential: centre must be (3,)");
  if (!(theta >= 0.0)) throw std::invalid_argument("tree_potential: theta must be >= 0");
  const std::size_t m = targets.shape(0), shape[1] = {m};
  double* out = new double[m + 1];
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  {
    nb::gil_scoped_release release;
    pesph::tree_potential(targets.data(), m, src.data(), mass.data(), src.shape(0), box, a, eps, G,
                          theta, centre.data(), out, threads);
  }
  return nb::cast(nb::ndarray<nb::numpy, double>(out, 1, shape, owner));
}

using IArr = nb::ndarray<const long long, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

nb::object skid_unbind_py(CArr gpos, CArr gvel, CArr gmass, IArr member, IArr member_off, CArr bpos,
                          CArr bmass, IArr bg, IArr bg_off, double box, double a, double hubble,
                          double eps, double G, double theta, double fraction, int min_members,
                          int threads) {
  const std::size_t ng = gpos.ndim() == 2 ? gpos.shape(0) : 0, nbk = bpos.ndim() == 2 ? bpos.shape(0) : 0;
  if (gpos.ndim() != 2 || gpos.shape(1) != 3 || gvel.ndim() != 2 || gvel.shape(0) != ng ||
      gvel.shape(1) != 3 || gmass.ndim() != 1 || gmass.shape(0) != ng)
    throw std::invalid_argument("skid_unbind: gpos, gvel (N, 3) and gmass (N,) must match");
  if (bpos.ndim() != 2 || bpos.shape(1) != 3 || bmass.ndim() != 1 || bmass.shape(0) != nbk)
    throw std::invalid_argument("skid_unbind: bpos (B, 3) and bmass (B,) must match");
  if (member_off.shape(0) < 1 || bg_off.shape(0) != member_off.shape(0))
    throw std::invalid_argument("skid_unbind: member_off and bg_off must have n_groups + 1 entries");
  const std::size_t n_groups = member_off.shape(0) - 1;
  const long long* mo = member_off.data();
  const long long* bo = bg_off.data();
  if (mo[0] != 0 || bo[0] != 0 || std::size_t(mo[n_groups]) != member.shape(0) ||
      std::size_t(bo[n_groups]) != bg.shape(0))
    throw std::invalid_argument("skid_unbind: offsets must start at 0 and end at the index counts");
  for (std::size_t g = 0; g < n_groups; ++g)
    if (mo[g + 1] < mo[g] || bo[g + 1] < bo[g]) throw std::invalid_argument("skid_unbind: offsets must not decrease");
  for (std::size_t k = 0; k < member.shape(0); ++k)
    if (member.data()[k] < 0 || std::size_t(member.data()[k]) >= ng)
      throw std::invalid_argument("skid_unbind: member index out of range");
  for (std::size_t k = 0; k < bg.shape(0); ++k)
    if (bg.data()[k] < 0 || std::size_t(bg.data()[k]) >= nbk)
      throw std::invalid_argument("skid_unbind: background index out of range");
  if (!(box > 0.0) || !(eps > 0.0) || !(theta >= 0.0) || !(fraction >= 0.0 && fraction <= 1.0))
    throw std::invalid_argument("skid_unbind: need box > 0, eps > 0, theta >= 0, 0 <= fraction <= 1");
  pesph::UnbindParams prm;
  prm.box = box; prm.a = a; prm.hubble = hubble; prm.eps = eps; prm.G = G; prm.theta = theta;
  prm.fraction = fraction; prm.min_members = min_members; prm.threads = threads;
  const std::size_t nm = member.shape(0), shape_k[1] = {nm}, shape_i[1] = {n_groups};
  unsigned char* keep = new unsigned char[nm + 1];
  nb::capsule keep_owner(keep, [](void* p) noexcept { delete[] static_cast<unsigned char*>(p); });
  long long* it = new long long[n_groups + 1];
  nb::capsule it_owner(it, [](void* p) noexcept { delete[] static_cast<long long*>(p); });
  {
    nb::gil_scoped_release release;
    pesph::skid_unbind(gpos.data(), gvel.data(), gmass.data(), member.data(), mo, n_groups,
                       bpos.data(), bmass.data(), bg.data(), bo, prm, keep, it);
  }
  return nb::make_tuple(nb::cast(nb::ndarray<nb::numpy, unsigned char>(keep, 1, shape_k, keep_owner)),
                        nb::cast(nb::ndarray<nb::numpy, long long>(it, 1, shape_i, it_owner)));
}

nb::object softened_potential_py(CArr targets, CArr src, CArr mass, double box, double a, double eps,
                                 double G, int threads) {
  if (targets.ndim() != 2 || targets.shape(1) != 3 || src.ndim() != 2 || src.shape(1) != 3)
    throw std::invalid_argument("softened_potential: targets and src must be (M, 3) and (N, 3)");
  if (mass.ndim() != 1 || mass.shape(0) != src.shape(0))
    throw std::invalid_argument("softened_potential: mass must have shape (N,)");
  const std::size_t m = targets.shape(0), shape[1] = {m};
  double* out = new double[m + 1];
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  {
    nb::gil_scoped_release release;
    pesph::softened_potential(targets.data(), m, src.data(), mass.data(), src.shape(0), box, a, eps,
                              G, out, threads);
  }
  return nb::cast(nb::ndarray<nb::numpy, double>(out, 1, shape, owner));
}

nb::object fof_labels_py(CArr pos, double box, double link) {
  if (pos.ndim() != 2 || pos.shape(1) != 3) throw std::invalid_argument("fof_labels: pos must be (N, 3)");
  if (!(box > 0.0) || !(link > 0.0)) throw std::invalid_argument("fof_labels: box and link must be > 0");
  const std::size_t n = pos.shape(0), shape[1] = {n};
  long long* out = new long long[n + 1];
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<long long*>(p); });
  {
    nb::gil_scoped_release release;
    pesph::fof_labels(pos.data(), n, box, link, out);
  }
  return nb::cast(nb::ndarray<nb::numpy, long long>(out, 1, shape, owner));
}

using Arr1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Img = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

double project_particles_py(Arr1 px, Arr1 py, Arr1 hpix, Arr1 t1, Arr1 t2, Arr1 m,
                            nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu> g,
                            Arr1 C, Img image, int exact_below, bool periodic, int threads) {
  const std::size_t n = px.shape(0);
  for (const Arr1* a : {&py, &hpix, &t1, &t2, &m})
    if (a->shape(0) != n) throw std::invalid_argument("project_particles: arrays of unequal length");
  const std::size_t nt = g.shape(0);
  if (g.shape(1) != nt || C.shape(0) != nt || nt < 2)
    throw std::invalid_argument("project_particles: g must be (nt, nt) and C (nt,), nt >= 2");
  if (image.shape(0) != image.shape(1) || image.shape(0) == 0)
    throw std::invalid_argument("project_particles: the image must be square");
  const pesph::ProjectedKernelTable table{g.data(), C.data(), nt};
  nb::gil_scoped_release release;
  return pesph::project_particles(px.data(), py.data(), hpix.data(), t1.data(), t2.data(), m.data(),
                                  n, table, image.shape(0), exact_below, periodic, image.data(),
                                  threads);
}

}  // namespace

void bind_analysis(nb::module_& m) {
  m.def("skid_slide", &skid_slide_py, "src"_a, "mass"_a, "x"_a, "box"_a, "tau"_a,
        "n_smooth"_a = 64, "max_steps"_a = 300, "history"_a = 4, "threads"_a = 0,
        "return_steps"_a = false, "h_max"_a = 0.0,
        "SKID-style sliding of the points x (M, 3) along the gradient of the M4-kernel density "
        "of the sources (support max(n_smooth-th neighbour distance, tau)) in steps of tau/2 "
        "until they move less than tau over `history` steps (pesph.analysis.galaxies). Periodic "
        "box; returns the final positions (and, with return_steps, the steps each made). "
        "h_max > 0 caps the support at max(h_max, tau).");
  m.def("tree_potential", &tree_potential_py, "targets"_a, "src"_a, "mass"_a, "box"_a, "a"_a,
        "eps"_a, "G"_a, "theta"_a, "centre"_a, "threads"_a = 0,
        "Barnes-Hut monopole tree potential -G sum_j m_j / sqrt(a^2 r_ij^2 + eps^2) at the "
        "targets, minimum-image offsets from `centre` (k-d tree, opening angle theta; 0: exact).");
  m.def("skid_unbind", &skid_unbind_py, "gpos"_a, "gvel"_a, "gmass"_a, "member"_a, "member_off"_a,
        "bpos"_a, "bmass"_a, "bg"_a, "bg_off"_a, "box"_a, "a"_a, "hubble"_a, "eps"_a, "G"_a,
        "theta"_a = 0.5, "fraction"_a = 0.1, "min_members"_a = 16, "threads"_a = 0,
        "SKID unbinding of CSR groups of galaxy particles against their CSR backgrounds: "
        "returns (keep per member entry, potential evaluations per group) "
        "(pesph.analysis.galaxies).");
  m.def("softened_potential", &softened_potential_py, "targets"_a, "src"_a, "mass"_a, "box"_a,
        "a"_a, "eps"_a, "G"_a, "threads"_a = 0,
        "Plummer-softened potential -G sum_j m_j / sqrt(a^2 r_ij^2 + eps^2) at the targets "
        "(comoving positions, minimum image; direct summation).");
  m.def("fof_labels", &fof_labels_py, "pos"_a, "box"_a, "link"_a,
        "Friends-of-friends group label (smallest member index) of every point, periodic box, "
        "O(N) memory (union-find on a cell grid).");
  m.def("project_particles", &project_particles_py, "px"_a, "py"_a, "hpix"_a, "t1"_a, "t2"_a,
        "m"_a, "g"_a, "C"_a, "image"_a, "exact_below"_a = 24, "periodic"_a = false,
        "threads"_a = 0,
        "Add SPH particles to the square mass image (in place) with the line-of-sight integral "
        "of the kernel through the slab t1 < z/H < t2 (pesph.analysis.projection; positions "
        "and supports in pixel units). Returns the mass added.");
}
