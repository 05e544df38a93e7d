// A small k-d tree over a fixed set of points for the analysis loops (cpp/src/analysis/): the
// k nearest neighbours and ball searches of the SKID sliding (optionally periodic), and a
// Barnes & Hut (1986) tree potential with monopoles (node mass at the node's centre of mass,
// opened while size / distance >= theta) for the unbinding of galaxies.
//
// The tree splits at the median of the widest dimension of each node's tight bounding box
// (Bentley 1975; Friedman, Bentley & Finkel 1977 for the nearest-neighbour search), down to
// buckets of <= `bucket` points, and keeps the points copied in tree order for locality. It
// does not own the masses' meaning: node masses are sums of the masses given at build time.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace pesph {

class KdTree {
 public:
  struct Node {
    double lo[3], hi[3];  ///< tight bounding box
    double com[3];        ///< centre of mass
    double mass = 0.0;
    double size = 0.0;    ///< largest side of the box
    std::uint32_t begin = 0, end = 0;  ///< slice of the tree order
    std::int32_t left = -1, right = -1;  ///< children (-1: leaf)
  };

  /// Build over n points (n x 3) with masses (nullptr: unit masses). `box` > 0: a periodic cube
  /// of that edge for the neighbour searches (points must lie in [0, box)); 0: open space.
  void build(const double* pos, const double* mass, std::size_t n, double box = 0.0, int bucket = 8);

  std::size_t size() const { return order_.size(); }
  /// Original index of the k-th point in tree order.
  std::uint32_t original(std::size_t k) const { return order_[k]; }

  /// The k nearest points of x: (squared distance, original index) pairs, unordered, in `out`
  /// (k or fewer if the tree holds fewer). Returns the largest squared distance among them.
  double nearest(const double x[3], int k, std::vector<std::pair<double, std::uint32_t>>& out) const;

  /// Call f(j, dx, dy, dz, r2) for every point j with r2 = |x - x_j|^2 < r^2 (dx = x - x_j,
  /// minimum image when periodic).
  template <class F>
  void ball(const double x[3], double r, F&& f) const;

  /// Monopole tree potential sum_j m_j / sqrt(|x - x_j|^2 + eps^2) (open space; the caller
  /// multiplies by -G) at x, skipping the point of original index `skip` (a target that is
  /// itself a source; -1: none). A node is replaced by its monopole when x lies outside its
  /// box and size < theta * distance to its centre of mass; theta = 0 sums every pair.
  double potential(const double x[3], double eps2, double theta, long long skip = -1) const;

 private:
  std::vector<Node> nodes_;
  std::vector<std::uint32_t> order_;
  std::vector<double> x_;  ///< positions in tree order (3 per point)
  std::vector<double> m_;  ///< masses in tree order
  double box_ = 0.0;

  double wrap(double d) const {
    if (box_ > 0.0) {
      if (d > 0.5 * box_) return d - box_;
      if (d < -0.5 * box_) return d + box_;
    }
    return d;
  }
  /// Squared distance from x to the node's box (minimum image when periodic).
  double box_distance2(const Node& nd, const double x[3]) const;
  int build_node(std::uint32_t begin, std::uint32_t end, int bucket);
};

template <class F>
void KdTree::ball(const double x[3], double r, F&& f) const {
  if (nodes_.empty()) return;
  const double r2 = r * r;
  std::int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top) {
    const Node& nd = nodes_[stack[--top]];
    if (box_distance2(nd, x) >= r2) continue;
    if (nd.left < 0) {
      for (std::uint32_t k = nd.begin; k < nd.end; ++k) {
        const double dx = wrap(x[0] - x_[3 * k]), dy = wrap(x[1] - x_[3 * k + 1]),
                     dz = wrap(x[2] - x_[3 * k + 2]);
        const double d2 = dx * dx + dy * dy + dz * dz;
        if (d2 < r2) f(order_[k], dx, dy, dz, d2);
      }
    } else {
      stack[top++] = nd.left;
      stack[top++] = nd.right;
    }
  }
}

}  // namespace pesph
