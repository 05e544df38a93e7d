// The analysis k-d tree (cpp/include/pesph/kdtree.hpp): median splits, k-nearest search with a
// bounded max-heap visiting the nearer child first, and the Barnes & Hut (1986) monopole
// potential with Plummer softening.
#include "pesph/kdtree.hpp"

#include <algorithm>
#include <cmath>
#include <queue>

namespace pesph {

void KdTree::build(const double* pos, const double* mass, std::size_t n, double box, int bucket) {
  box_ = box;
  order_.resize(n);
  for (std::size_t i = 0; i < n; ++i) order_[i] = std::uint32_t(i);
  nodes_.clear();
  x_.clear();
  m_.clear();
  if (n == 0) return;
  // positions in original order for the median splits, copied in tree order afterwards
  x_.assign(pos, pos + 3 * n);
  m_.resize(n);
  for (std::size_t i = 0; i < n; ++i) m_[i] = mass ? mass[i] : 1.0;
  nodes_.reserve(2 * (n / std::max(1, bucket) + 1));
  build_node(0, std::uint32_t(n), std::max(1, bucket));
  std::vector<double> xs(3 * n), ms(n);
  for (std::size_t k = 0; k < n; ++k) {
    const std::uint32_t j = order_[k];
    for (int d = 0; d < 3; ++d) xs[3 * k + d] = x_[3 * j + d];
    ms[k] = m_[j];
  }
  x_.swap(xs);
  m_.swap(ms);
}

int KdTree::build_node(std::uint32_t begin, std::uint32_t end, int bucket) {
  const int id = int(nodes_.size());
  nodes_.emplace_back();
  Node nd;
  nd.begin = begin;
  nd.end = end;
  for (int d = 0; d < 3; ++d) {
    nd.lo[d] = 1e300;
    nd.hi[d] = -1e300;
    nd.com[d] = 0.0;
  }
  for (std::uint32_t k = begin; k < end; ++k) {
    const std::uint32_t j = order_[k];
    for (int d = 0; d < 3; ++d) {
      const double v = x_[3 * j + d];
      nd.lo[d] = std::min(nd.lo[d], v);
      nd.hi[d] = std::max(nd.hi[d], v);
      nd.com[d] += m_[j] * v;
    }
    nd.mass += m_[j];
  }
  int split = 0;
  for (int d = 0; d < 3; ++d) {
    nd.com[d] = nd.mass > 0.0 ? nd.com[d] / nd.mass : 0.5 * (nd.lo[d] + nd.hi[d]);
    const double side = nd.hi[d] - nd.lo[d];
    if (side > nd.size) {
      nd.size = side;
      split = d;
    }
  }
  if (end - begin > std::uint32_t(bucket) && nd.size > 0.0) {
    const std::uint32_t mid = begin + (end - begin) / 2;
    std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
                     [&](std::uint32_t a, std::uint32_t b) { return x_[3 * a + split] < x_[3 * b + split]; });
    nd.left = build_node(begin, mid, bucket);
    nd.right = build_node(mid, end, bucket);
  }
  nodes_[id] = nd;
  return id;
}

double KdTree::box_distance2(const Node& nd, const double x[3]) const {
  double r2 = 0.0;
  for (int d = 0; d < 3; ++d) {
    auto gap = [&](double y) { return std::max(0.0, std::max(nd.lo[d] - y, y - nd.hi[d])); };
    double g = gap(x[d]);
    if (box_ > 0.0) g = std::min(g, std::min(gap(x[d] + box_), gap(x[d] - box_)));
    r2 += g * g;
  }
  return r2;
}

double KdTree::nearest(const double x[3], int k, std::vector<std::pair<double, std::uint32_t>>& out) const {
  out.clear();
  if (nodes_.empty() || k <= 0) return 0.0;
  auto cmp = [](const std::pair<double, std::uint32_t>& a, const std::pair<double, std::uint32_t>& b) {
    return a.first < b.first;
  };
  // out is kept as a max-heap on the squared distance
  std::int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top) {
    const Node& nd = nodes_[stack[--top]];
    if (int(out.size()) == k && box_distance2(nd, x) >= out.front().first) continue;
    if (nd.left < 0) {
      for (std::uint32_t j = nd.begin; j < nd.end; ++j) {
        const double dx = wrap(x[0] - x_[3 * j]), dy = wrap(x[1] - x_[3 * j + 1]),
                     dz = wrap(x[2] - x_[3 * j + 2]);
        const double d2 = dx * dx + dy * dy + dz * dz;
        if (int(out.size()) < k) {
          out.emplace_back(d2, order_[j]);
          std::push_heap(out.begin(), out.end(), cmp);
        } else if (d2 < out.front().first) {
          std::pop_heap(out.begin(), out.end(), cmp);
          out.back() = {d2, order_[j]};
          std::push_heap(out.begin(), out.end(), cmp);
        }
      }
      continue;
    }
    // push the farther child first so the nearer one is searched first
    const double dl = box_distance2(nodes_[nd.left], x), dr = box_distance2(nodes_[nd.right], x);
    if (dl <= dr) {
      stack[top++] = nd.right;
      stack[top++] = nd.left;
    } else {
      stack[top++] = nd.left;
      stack[top++] = nd.right;
    }
  }
  return out.empty() ? 0.0 : out.front().first;
}

double KdTree::potential(const double x[3], double eps2, double theta, long long skip) const {
  if (nodes_.empty()) return 0.0;
  const double theta2 = theta * theta;
  double sum = 0.0;
  std::int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top) {
    const Node& nd = nodes_[stack[--top]];
    if (nd.left >= 0) {
      const double dx = x[0] - nd.com[0], dy = x[1] - nd.com[1], dz = x[2] - nd.com[2];
      const double d2 = dx * dx + dy * dy + dz * dz;
      const bool inside = x[0] >= nd.lo[0] && x[0] <= nd.hi[0] && x[1] >= nd.lo[1] &&
                          x[1] <= nd.hi[1] && x[2] >= nd.lo[2] && x[2] <= nd.hi[2];
      if (!inside && nd.size * nd.size < theta2 * d2) {
        sum += nd.mass / std::sqrt(d2 + eps2);
        continue;
      }
      stack[top++] = nd.left;
      stack[top++] = nd.right;
      continue;
    }
    for (std::uint32_t j = nd.begin; j < nd.end; ++j) {
      if ((long long)order_[j] == skip) continue;
      const double dx = x[0] - x_[3 * j], dy = x[1] - x_[3 * j + 1], dz = x[2] - x_[3 * j + 2];
      sum += m_[j] / std::sqrt(dx * dx + dy * dy + dz * dz + eps2);
    }
  }
  return sum;
}

}  // namespace pesph
