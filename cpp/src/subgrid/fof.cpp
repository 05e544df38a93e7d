// On-the-fly friends-of-friends on the engine's octree (subgrid/fof.hpp).
//
// Every leaf walks the tree from the root, keeping the leaves whose bounding box lies within the
// linking length of its own box (Tree::box_dist2, minimum image in periodic boxes) and that come
// at or after it in particle order; every particle pair (i < j) of the two leaves within the
// linking length is united. The union-find is shared by the threads and lock-free: a union
// links the larger of the two roots below the smaller with a compare-and-swap (retrying when
// another thread moved a root), finds halve the path. Since a root is always the smallest index
// of its set, the final labels are the same for any thread count or order of the unions.
#include "pesph/subgrid/fof.hpp"

#include <atomic>
#include <memory>
#include <stdexcept>

#include "pesph/engine.hpp"

namespace pesph {
namespace {

class UnionFind {
 public:
  explicit UnionFind(std::size_t n) : parent_(new std::atomic<std::uint32_t>[n]) {
    for (std::size_t i = 0; i < n; ++i) parent_[i].store(std::uint32_t(i), std::memory_order_relaxed);
  }
  std::uint32_t find(std::uint32_t x) {
    while (true) {
      std::uint32_t px = parent_[x].load(std::memory_order_relaxed);
      if (px == x) return x;
      const std::uint32_t gx = parent_[px].load(std::memory_order_relaxed);
      if (gx != px) parent_[x].compare_exchange_weak(px, gx, std::memory_order_relaxed);  // halve
      x = gx;
    }
  }
  void unite(std::uint32_t a, std::uint32_t b) {
    while (true) {
      a = find(a);
      b = find(b);
      if (a == b) return;
      if (a < b) std::swap(a, b);  // link the larger root below the smaller
      std::uint32_t expected = a;
      if (parent_[a].compare_exchange_strong(expected, b, std::memory_order_acq_rel)) return;
    }
  }

 private:
  std::unique_ptr<std::atomic<std::uint32_t>[]> parent_;
};

}  // namespace

FofResult friends_of_friends(const Engine& e, double link) {
  if (!(link > 0.0)) throw std::invalid_argument("friends_of_friends: the linking length must be > 0");
  const Particles& p = e.p;
  const Tree& tree = e.tree;
  FofResult out;
  const std::size_t n = p.n;
  if (n == 0) return out;
  if (tree.nodes.empty() || tree.nodes[0].count != n)
    throw std::logic_error("friends_of_friends: the tree does not hold every particle (call it inside a step hook)");
  const double b2 = link * link;
  const MinImage img = tree.image();
  UnionFind uf(n);
  const auto& leaves = tree.leaves;
#pragma omp parallel
  {
    std::vector<std::int32_t> stack;
#pragma omp for schedule(dynamic, 16)
    for (std::size_t l = 0; l < leaves.size(); ++l) {
      const TreeNode& L = tree.nodes[leaves[l]];
      if (L.count == 0) continue;
      stack.assign(1, 0);
      while (!stack.empty()) {
        const std::int32_t k = stack.back();
        stack.pop_back();
        const TreeNode& N = tree.nodes[k];
        if (N.count == 0 || N.first + N.count <= L.first) continue;  // only pairs i < j
        if (tree.box_dist2(L.lo, L.hi, N) > b2) continue;
        if (N.n_children > 0) {
          for (std::int32_t c = 0; c < N.n_children; ++c) stack.push_back(N.child_first + c);
          continue;
        }
        for (std::uint32_t i = L.first; i < L.first + L.count; ++i) {
          const double xi = p.pos[3 * i], yi = p.pos[3 * i + 1], zi = p.pos[3 * i + 2];
          const std::uint32_t j0 = std::max(N.first, i + 1);
          for (std::uint32_t j = j0; j < N.first + N.count; ++j) {
            double dx = xi - p.pos[3 * j], dy = yi - p.pos[3 * j + 1], dz = zi - p.pos[3 * j + 2];
            img.apply(dx, dy, dz);
            if (dx * dx + dy * dy + dz * dz <= b2) uf.unite(i, j);
          }
        }
      }
    }
  }
  out.root.resize(n);
  out.group_mass.assign(n, 0.0);
#pragma omp parallel for schedule(static)
  for (std::size_t i = 0; i < n; ++i) out.root[i] = uf.find(std::uint32_t(i));
  // Group masses summed in particle order (deterministic), then given to every member.
  std::vector<double> total(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    total[out.root[i]] += p.mass[i];
    out.n_groups += out.root[i] == i;
  }
#pragma omp parallel for schedule(static)
  for (std::size_t i = 0; i < n; ++i) out.group_mass[i] = total[out.root[i]];
  return out;
}

}  // namespace pesph

namespace pesph {

const FofResult& Engine::shared_fof(double link) {
  if (!in_step_) throw std::logic_error("shared_fof: only valid inside a step (after the forces)");
  if (!fof_shared_ || fof_shared_link_ != link) {
    fof_shared_ = std::make_unique<FofResult>(friends_of_friends(*this, link));
    fof_shared_link_ = link;
    ++diag.fof_finds;
  }
  return *fof_shared_;
}

bool Engine::fof_due(int interval) const {
  if (step_count == 0) return true;
  if (interval > 0) return step_count % interval == 0;
  return prm.gravity.long_range ? long_range_due() : true;
}

}  // namespace pesph
