// Particle lifecycle: conversions (gas -> star), spawning (a star taking part of a gas particle's
// mass, Springel & Hernquist 2003 §3.2 with several generations per gas particle) and removal.
// Requests collect during the step and are applied together before the kicks (engine.hpp).
#include <algorithm>
#include <limits>
#include <stdexcept>

#include "pesph/engine.hpp"

namespace pesph {

void Engine::check_lifecycle_request(const char* what, std::uint32_t i) const {
  const std::string w(what);
  if (!in_step_) throw std::logic_error(w + ": only valid inside a step (a module's after_forces or the step hook)");
  if (i >= p.n) throw std::out_of_range(w + ": particle index " + std::to_string(i) + " out of range");
  if (!p.active[i])
    throw std::invalid_argument(w + ": particle " + std::to_string(i) + " (ID " + std::to_string(p.ids[i]) +
                                ") is not active in this step");
  for (const auto& op : pending_ops_)
    if (op.i == i && op.kind != LifecycleOp::spawn)
      throw std::invalid_argument(w + ": particle ID " + std::to_string(p.ids[i]) +
                                  " is already being converted or removed in this step");
}

namespace {
std::vector<std::pair<ModuleField*, double>> resolve_fields(const Particles& p, const Engine::FieldValues& set,
                                                            const char* what) {
  std::vector<std::pair<ModuleField*, double>> out;
  for (const auto& [name, value] : set) {
    ModuleField* f = p.field(name);
    if (f == nullptr) throw std::invalid_argument(std::string(what) + ": no module field '" + name + "'");
    if (f->dim != 1) throw std::invalid_argument(std::string(what) + ": module field '" + name + "' is not scalar");
    out.emplace_back(f, value);
  }
  return out;
}
}  // namespace

void Engine::request_convert(std::uint32_t i, std::uint8_t new_type, const FieldValues& set) {
  check_lifecycle_request("request_convert", i);
  if (new_type > 5) throw std::invalid_argument("request_convert: type must be in 0-5");
  if (new_type == 0 && !p.is_gas(i)) throw std::invalid_argument("request_convert: only gas stays gas");
  pending_ops_.push_back({LifecycleOp::convert, i, new_type, 0.0, p.ids[i], resolve_fields(p, set, "request_convert")});
}

std::uint64_t Engine::request_spawn(std::uint32_t parent, double mass, std::uint8_t new_type, const FieldValues& set) {
  check_lifecycle_request("request_spawn", parent);
  if (new_type == 0 || new_type > 5)
    throw std::invalid_argument("request_spawn: the new particle's type must be in 1-5 (collisionless)");
  double left = p.mass[parent];
  for (const auto& op : pending_ops_)
    if (op.i == parent && op.kind == LifecycleOp::spawn) left -= op.mass;
  if (!(mass > 0.0) || !(mass < left))
    throw std::invalid_argument("request_spawn: mass must be in (0, " + std::to_string(left) +
                                ") for particle ID " + std::to_string(p.ids[parent]) + " (convert it instead)");
  const std::uint64_t id = next_id;
  next_id += id_stride;
  pending_ops_.push_back({LifecycleOp::spawn, parent, new_type, mass, id, resolve_fields(p, set, "request_spawn")});
  return id;
}

void Engine::request_remove(std::uint32_t i) {
  check_lifecycle_request("request_remove", i);
  pending_ops_.push_back({LifecycleOp::remove, i, 0, 0.0, p.ids[i], {}});
}

void Engine::make_collisionless(std::size_t i) {
  // The SPH state no longer applies: no hydrodynamic acceleration or entropy rate in later kicks,
  // no thermal energy in conserved(), no support radius in the tree's h_max. What a module wants
  // to keep of the gas (formation density, metallicity) lives in its module fields.
  // Lifecycle operations act on active particles before the kicks, and the neighbours' closing
  // and opening half-kicks of this step boundary contain their reaction to this particle's
  // hydrodynamic force. So the particle takes its share of both now: the closing half-kick to
  // now and an opening one over the half-step it had (its new step is not known yet; with one
  // time-step for all, as the neighbours' opening kicks, exactly). Dropping them lost
  // m a_hydro dt of momentum per operation: 3e-4 of sum m|v| per step in a box that spawns and
  // converts with one time-step for all, now round-off (tests/test_subgrid_seam.py).
  const double t0 = double(p.ti_begin[i]), half = 0.5 * double(bin_ticks(p.bin[i]));
  const double now = double(ti_current);
  const double kh = frame.factor(f_hydro, t0 + half, now) + frame.factor(f_hydro, now, now + half);
  for (int k = 0; k < 3; ++k) {
    p.vel[3 * i + k] += kh * p.acc[3 * i + k];
    p.acc[3 * i + k] = 0.0;
  }
  p.dAdt[i] = 0.0;
  if (!p.u.empty()) p.u[i] = 0.0;
  p.entropy[i] = p.entropy_pred[i] = 0.0;
  p.h[i] = p.h_base[i] = 0.0;
  p.alpha[i] = 0.0;
}

std::size_t Engine::apply_lifecycle() {
  if (pending_ops_.empty()) return 0;
  const std::vector<LifecycleOp> ops = std::move(pending_ops_);
  pending_ops_.clear();
  const std::size_t n0 = p.n;
  std::size_t n_new = 0, n_gone = 0;
  for (const auto& op : ops) {
    n_new += op.kind == LifecycleOp::spawn;
    n_gone += op.kind == LifecycleOp::remove;
  }
  // Spawns first: each new particle copies its parent as it is now (every array, module fields
  // included), then takes its mass out of the parent's.
  if (n_new > 0) {
    p.grow(n0 + n_new);
    std::size_t k = n0;
    for (const auto& op : ops) {
      if (op.kind != LifecycleOp::spawn) continue;
      p.for_each_array([&](const char*, auto& v, int dim) {
        if (v.empty()) return;
        for (int d = 0; d < dim; ++d) v[k * std::size_t(dim) + d] = v[std::size_t(op.i) * dim + d];
      });
      p.mass[op.i] -= op.mass;
      p.mass[k] = op.mass;
      p.ids[k] = op.id;
      p.type[k] = op.type;
      make_collisionless(k);
      for (const auto& [f, value] : op.set) f->data[k] = value;
      ++k;
      ++n_spawned;
    }
  }
  for (const auto& op : ops) {
    if (op.kind != LifecycleOp::convert) continue;
    p.type[op.i] = op.type;
    if (op.type != 0) make_collisionless(op.i);
    for (const auto& [f, value] : op.set) f->data[op.i] = value;
    ++n_converted;
  }
  if (n_gone > 0) {
    std::vector<std::uint8_t> gone(p.n, 0);
    for (const auto& op : ops)
      if (op.kind == LifecycleOp::remove) gone[op.i] = 1;
    std::vector<std::uint32_t> keep;
    keep.reserve(p.n - n_gone);
    for (std::size_t i = 0; i < p.n; ++i)
      if (!gone[i]) keep.push_back(std::uint32_t(i));
    p.permute(keep);
    p.grow(keep.size());
    n_removed += (long long)n_gone;
  }
  // The tree: removals renumber the particles, so rebuild now; spawned particles lie outside
  // every node until the next full build, which the next step does (they take part in no SPH
  // sum before it: they are collisionless); conversions only change the gas counts.
  if (n_gone > 0) {
    tree.build(p, prm);
    updates_since_rebuild = 0;
  } else {
    tree.refresh(p, prm);
    if (n_new > 0) updates_since_rebuild = std::numeric_limits<long long>::max() / 2;
  }
  tree.update_h_max(p);
  if (prm.gravity.enabled) {
    gravity_state.eps.resize(p.n);
    for (std::size_t i = 0; i < p.n; ++i) {
      const int ty = std::min<int>(p.type[i], 5);
      gravity_state.eps[i] = std::min(prm.gravity.softening[ty], prm.gravity.softening_max_physical[ty] / frame.a);
    }
  }
  return ops.size();
}

}  // namespace pesph
