// Neighbour selection: from a leaf's candidate list (structure of arrays, see Tree::gather_soa)
// keep the candidates that interact with one particle, and write their separations packed into
// structure-of-arrays output buffers, so that the pair loops that follow read contiguous memory
// and vectorise.
//
// This is the hottest code of the SPH loops: a group's candidate list holds 4-5x more particles
// than any one member interacts with, so every particle tests several hundred candidates. With
// AVX-512 (the default build is -march=native, CMake option PESPH_NATIVE) eight candidates are
// tested per instruction and the survivors are left-packed with vcompresspd; elsewhere a
// branch-free scalar loop does the same. Both paths apply the same tests (they may differ only in
// the rounding of r2 where the compiler contracts the scalar sums into FMAs), and in each the i-j
// and j-i separations of a pair are exact mirror images, so pair terms stay antisymmetric.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#if defined(__AVX512F__) && defined(__AVX512VL__)
#include <immintrin.h>
#define PESPH_SELECT_AVX512 1
// GCC 12 warns inside its own AVX-512 max/min intrinsics (an undefined pass-through operand).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include "tree.hpp"

namespace pesph {

/// Lanes of padding the output buffers need beyond the number of candidates (SIMD stores
/// write whole vectors).
constexpr std::size_t select_pad = 8;

/// Packed selection: indices, separations x_i - x_j (minimum image) and squared distances.
struct Selection {
  std::vector<std::uint32_t> j;
  std::vector<double> dx, dy, dz, r2;
  std::size_t n = 0;
  void reserve(std::size_t cap) {
    if (r2.size() >= cap + select_pad) return;
    const std::size_t c = cap + select_pad;
    j.resize(c); dx.resize(c); dy.resize(c); dz.resize(c); r2.resize(c);
  }
};

/// The active gas particles of a group: their tight bounding box and largest support. The
/// group's candidate list is gathered around this box, not the group's, so that a group with a
/// single active particle (deep time-step hierarchies) gathers no more than that particle needs.
/// Returns false when the group has no active gas particle.
inline bool active_extent(const Particles& p, const TreeNode& g, bool all, std::array<double, 3>& lo,
                          std::array<double, 3>& hi, double& Hmax) {
  Hmax = 0.0;
  lo = {1e300, 1e300, 1e300};
  hi = {-1e300, -1e300, -1e300};
  bool any = false;
  for (std::uint32_t i = g.first; i < g.first + g.count; ++i) {
    if (!(all || p.active[i]) || !p.is_gas(i)) continue;
    any = true;
    Hmax = std::max(Hmax, p.h[i]);
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p.pos[3 * i + k]);
      hi[k] = std::max(hi[k], p.pos[3 * i + k]);
    }
  }
  return any && Hmax > 0.0;
}

/// Append to `s` the candidates k in [begin, end) with r2 < R2 (Symmetric: r2 < R2 or
/// r2 < h[k]^2, and idx[k] != self).
template <bool Symmetric>
inline void select_range(const CandidateList& c, std::uint32_t begin, std::uint32_t end, const double* xi,
                         double R2, std::uint32_t self, const MinImage& img, Selection& s) {
  const double* X = c.x.data();
  const double* Y = c.y.data();
  const double* Z = c.z.data();
  const double* Hc = c.h.data();
  const std::uint32_t* I = c.idx.data();
  std::size_t m = s.n;
  std::uint32_t* oj = s.j.data();
  double *odx = s.dx.data(), *ody = s.dy.data(), *odz = s.dz.data(), *or2 = s.r2.data();
#ifdef PESPH_SELECT_AVX512
  const __m512d vxi = _mm512_set1_pd(xi[0]), vyi = _mm512_set1_pd(xi[1]), vzi = _mm512_set1_pd(xi[2]);
  const __m512d vR2 = _mm512_set1_pd(R2);
  const __m512d Lx = _mm512_set1_pd(img.L[0]), Ly = _mm512_set1_pd(img.L[1]), Lz = _mm512_set1_pd(img.L[2]);
  const __m512d hx = _mm512_set1_pd(img.half[0]), hy = _mm512_set1_pd(img.half[1]), hz = _mm512_set1_pd(img.half[2]);
  const __m512d mhx = _mm512_set1_pd(-img.half[0]), mhy = _mm512_set1_pd(-img.half[1]), mhz = _mm512_set1_pd(-img.half[2]);
  const __m256i vself = _mm256_set1_epi32(int(self));
  for (std::uint32_t k = begin; k < end; k += 8) {
    const unsigned left = end - k;
    const __mmask8 tail = left >= 8 ? __mmask8(0xFF) : __mmask8((1u << left) - 1u);
    __m512d dx = _mm512_sub_pd(vxi, _mm512_maskz_loadu_pd(tail, X + k));
    __m512d dy = _mm512_sub_pd(vyi, _mm512_maskz_loadu_pd(tail, Y + k));
    __m512d dz = _mm512_sub_pd(vzi, _mm512_maskz_loadu_pd(tail, Z + k));
    if (img.on) {  // same two-sided test as MinImage::apply
      dx = _mm512_mask_sub_pd(dx, _mm512_cmp_pd_mask(dx, hx, _CMP_GT_OQ), dx, Lx);
      dx = _mm512_mask_add_pd(dx, _mm512_cmp_pd_mask(dx, mhx, _CMP_LT_OQ), dx, Lx);
      dy = _mm512_mask_sub_pd(dy, _mm512_cmp_pd_mask(dy, hy, _CMP_GT_OQ), dy, Ly);
      dy = _mm512_mask_add_pd(dy, _mm512_cmp_pd_mask(dy, mhy, _CMP_LT_OQ), dy, Ly);
      dz = _mm512_mask_sub_pd(dz, _mm512_cmp_pd_mask(dz, hz, _CMP_GT_OQ), dz, Lz);
      dz = _mm512_mask_add_pd(dz, _mm512_cmp_pd_mask(dz, mhz, _CMP_LT_OQ), dz, Lz);
    }
    // r2 = (dx^2 + dy^2) + dz^2 with separate roundings, as in the scalar path.
    const __m512d r2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
    __mmask8 keep = _mm512_mask_cmp_pd_mask(tail, r2, vR2, _CMP_LT_OQ);
    const __m256i vj = _mm256_maskz_loadu_epi32(tail, I + k);
    if constexpr (Symmetric) {
      const __m512d h = _mm512_maskz_loadu_pd(tail, Hc + k);
      keep |= _mm512_mask_cmp_pd_mask(tail, r2, _mm512_mul_pd(h, h), _CMP_LT_OQ);
      keep &= _mm256_cmpneq_epu32_mask(vj, vself);
    }
    _mm512_storeu_pd(odx + m, _mm512_maskz_compress_pd(keep, dx));
    _mm512_storeu_pd(ody + m, _mm512_maskz_compress_pd(keep, dy));
    _mm512_storeu_pd(odz + m, _mm512_maskz_compress_pd(keep, dz));
    _mm512_storeu_pd(or2 + m, _mm512_maskz_compress_pd(keep, r2));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(oj + m), _mm256_maskz_compress_epi32(keep, vj));
    m += unsigned(__builtin_popcount(unsigned(keep)));
  }
#else
  for (std::uint32_t k = begin; k < end; ++k) {
    double dx = xi[0] - X[k], dy = xi[1] - Y[k], dz = xi[2] - Z[k];
    img.apply(dx, dy, dz);
    const double r2 = (dx * dx + dy * dy) + dz * dz;
    // Branch-free compaction: always write, advance only when kept (the test is unpredictable).
    oj[m] = I[k];
    odx[m] = dx; ody[m] = dy; odz[m] = dz; or2[m] = r2;
    bool keep = r2 < R2;
    if constexpr (Symmetric) keep = (keep | (r2 < Hc[k] * Hc[k])) & (I[k] != self);
    m += keep;
  }
#endif
  s.n = m;
}

/// The ranges of candidate list `c` whose leaf box comes within R of point xi, where
/// R = radius, or (Symmetric) R = max(radius, the leaf's max H): written to `out` (capacity
/// ranges + select_pad), count returned. Box distance: per axis max(|x - c| (minimum image) - half-width, 0).
template <bool Symmetric>
inline std::size_t select_ranges(const CandidateList& c, const double* xi, double radius, const MinImage& img,
                                 std::vector<std::uint32_t>& out) {
  const std::size_t nr = c.ranges.size();
  if (out.size() < nr + select_pad) out.resize(nr + select_pad);
  std::uint32_t* o = out.data();
  std::size_t m = 0;
#ifdef PESPH_SELECT_AVX512
  const __m512d px = _mm512_set1_pd(xi[0]), py = _mm512_set1_pd(xi[1]), pz = _mm512_set1_pd(xi[2]);
  const __m512d Lx = _mm512_set1_pd(img.L[0]), Ly = _mm512_set1_pd(img.L[1]), Lz = _mm512_set1_pd(img.L[2]);
  const __m512d hx = _mm512_set1_pd(img.half[0]), hy = _mm512_set1_pd(img.half[1]), hz = _mm512_set1_pd(img.half[2]);
  const __m512d vr = _mm512_set1_pd(radius), zero = _mm512_set1_pd(0.0);
  const __m512d sign = _mm512_set1_pd(-0.0);
  __m256i iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i eight = _mm256_set1_epi32(8);
  auto axis = [&](__m512d p, const double* cc, const double* ee, __m512d L, __m512d half, __mmask8 tail) {
    __m512d d = _mm512_andnot_pd(sign, _mm512_sub_pd(p, _mm512_maskz_loadu_pd(tail, cc)));  // |x - c|
    if (img.on) d = _mm512_mask_sub_pd(d, _mm512_cmp_pd_mask(d, half, _CMP_GT_OQ), L, d);
    d = _mm512_max_pd(_mm512_sub_pd(d, _mm512_maskz_loadu_pd(tail, ee)), zero);
    return _mm512_mul_pd(d, d);
  };
  for (std::size_t k = 0; k < nr; k += 8) {
    const std::size_t left = nr - k;
    const __mmask8 tail = left >= 8 ? __mmask8(0xFF) : __mmask8((1u << left) - 1u);
    const __m512d d2 = _mm512_add_pd(_mm512_add_pd(axis(px, c.bcx.data() + k, c.bex.data() + k, Lx, hx, tail),
                                                   axis(py, c.bcy.data() + k, c.bey.data() + k, Ly, hy, tail)),
                                     axis(pz, c.bcz.data() + k, c.bez.data() + k, Lz, hz, tail));
    __m512d R = vr;
    if constexpr (Symmetric) R = _mm512_max_pd(R, _mm512_maskz_loadu_pd(tail, c.bh.data() + k));
    const __mmask8 keep = _mm512_mask_cmp_pd_mask(tail, d2, _mm512_mul_pd(R, R), _CMP_LT_OQ);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(o + m), _mm256_maskz_compress_epi32(keep, iota));
    m += unsigned(__builtin_popcount(unsigned(keep)));
    iota = _mm256_add_epi32(iota, eight);
  }
#else
  const double* cs[3] = {c.bcx.data(), c.bcy.data(), c.bcz.data()};
  const double* es[3] = {c.bex.data(), c.bey.data(), c.bez.data()};
  for (std::size_t r = 0; r < nr; ++r) {
    double d2 = 0.0;
    for (int k = 0; k < 3; ++k) {
      double d = std::abs(xi[k] - cs[k][r]);
      if (img.on && d > img.half[k]) d = img.L[k] - d;
      d -= es[k][r];
      if (d > 0.0) d2 += d * d;
    }
    double R = radius;
    if constexpr (Symmetric) R = std::max(R, c.bh[r]);
    o[m] = std::uint32_t(r);
    m += d2 < R * R;
  }
#endif
  return m;
}

/// All candidates of list `c` that interact with the particle at xi (index self): the leaf
/// boxes within reach first (select_ranges), then the candidates of those leaves (select_range).
/// Symmetric: r < max(R, H_j) and j != self (force-type searches, R = H_i); otherwise r < R.
/// `s` (reserved for c.n entries) is overwritten; `near` is scratch.
template <bool Symmetric>
inline void select_neighbours(const CandidateList& c, const double* xi, double R, std::uint32_t self,
                              const MinImage& img, std::vector<std::uint32_t>& near, Selection& s) {
  s.n = 0;
  const std::size_t nr = select_ranges<Symmetric>(c, xi, R, img, near);
  for (std::size_t k = 0; k < nr; ++k) {
    const LeafRange& lr = c.ranges[near[k]];
    select_range<Symmetric>(c, lr.begin, lr.end, xi, R * R, self, img, s);
  }
}

/// The entries of `in` with r2 < H2, left-packed into `out` (reserved for in.n entries).
inline void select_within(const Selection& in, double H2, Selection& out) {
  const std::size_t n = in.n;
  std::size_t m = 0;
  const std::uint32_t* ij = in.j.data();
  const double *idx = in.dx.data(), *idy = in.dy.data(), *idz = in.dz.data(), *ir2 = in.r2.data();
  std::uint32_t* oj = out.j.data();
  double *odx = out.dx.data(), *ody = out.dy.data(), *odz = out.dz.data(), *or2 = out.r2.data();
#ifdef PESPH_SELECT_AVX512
  const __m512d vH2 = _mm512_set1_pd(H2);
  for (std::size_t k = 0; k < n; k += 8) {
    const std::size_t left = n - k;
    const __mmask8 tail = left >= 8 ? __mmask8(0xFF) : __mmask8((1u << left) - 1u);
    const __m512d r2 = _mm512_maskz_loadu_pd(tail, ir2 + k);
    const __mmask8 keep = _mm512_mask_cmp_pd_mask(tail, r2, vH2, _CMP_LT_OQ);
    _mm512_storeu_pd(or2 + m, _mm512_maskz_compress_pd(keep, r2));
    _mm512_storeu_pd(odx + m, _mm512_maskz_compress_pd(keep, _mm512_maskz_loadu_pd(tail, idx + k)));
    _mm512_storeu_pd(ody + m, _mm512_maskz_compress_pd(keep, _mm512_maskz_loadu_pd(tail, idy + k)));
    _mm512_storeu_pd(odz + m, _mm512_maskz_compress_pd(keep, _mm512_maskz_loadu_pd(tail, idz + k)));
    const __m256i vj = _mm256_maskz_loadu_epi32(tail, ij + k);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(oj + m), _mm256_maskz_compress_epi32(keep, vj));
    m += unsigned(__builtin_popcount(unsigned(keep)));
  }
#else
  for (std::size_t k = 0; k < n; ++k) {
    oj[m] = ij[k]; odx[m] = idx[k]; ody[m] = idy[k]; odz[m] = idz[k]; or2[m] = ir2[k];
    m += ir2[k] < H2;
  }
#endif
  out.n = m;
}

}  // namespace pesph

namespace pesph {

/// out[k] = base[idx[k]] for k < n (out padded by select_pad): packs one field of the selected
/// neighbours contiguously, so that the pair loops read streams instead of indexed loads (the
/// compiler does not vectorise those with hardware gathers).
inline void pack_field(const double* __restrict base, const std::uint32_t* __restrict idx, std::size_t n,
                       double* __restrict out) {
#ifdef PESPH_SELECT_AVX512
  for (std::size_t k = 0; k < n; k += 8) {
    const __m256i vi = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(idx + k));
    const std::size_t left = n - k;
    const __mmask8 tail = left >= 8 ? __mmask8(0xFF) : __mmask8((1u << left) - 1u);
    _mm512_storeu_pd(out + k, _mm512_mask_i32gather_pd(_mm512_setzero_pd(), tail, vi, base, 8));
  }
#else
  for (std::size_t k = 0; k < n; ++k) out[k] = base[idx[k]];
#endif
}

/// The three components of a 3-vector field (x, y, z interleaved) of the selected neighbours.
inline void pack_vec3(const double* __restrict base, const std::uint32_t* __restrict idx, std::size_t n,
                      double* __restrict ox, double* __restrict oy, double* __restrict oz) {
#ifdef PESPH_SELECT_AVX512
  const __m256i three = _mm256_set1_epi32(3);
  for (std::size_t k = 0; k < n; k += 8) {
    const __m256i vi = _mm256_mullo_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(idx + k)), three);
    const std::size_t left = n - k;
    const __mmask8 tail = left >= 8 ? __mmask8(0xFF) : __mmask8((1u << left) - 1u);
    _mm512_storeu_pd(ox + k, _mm512_mask_i32gather_pd(_mm512_setzero_pd(), tail, vi, base, 8));
    _mm512_storeu_pd(oy + k, _mm512_mask_i32gather_pd(_mm512_setzero_pd(), tail, vi, base + 1, 8));
    _mm512_storeu_pd(oz + k, _mm512_mask_i32gather_pd(_mm512_setzero_pd(), tail, vi, base + 2, 8));
  }
#else
  for (std::size_t k = 0; k < n; ++k) {
    ox[k] = base[3 * std::size_t(idx[k])];
    oy[k] = base[3 * std::size_t(idx[k]) + 1];
    oz[k] = base[3 * std::size_t(idx[k]) + 2];
  }
#endif
}

}  // namespace pesph
