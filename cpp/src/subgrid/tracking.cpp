// "tracking": per-particle thermal histories for the accretion analysis of Huang et al. (2019,
// §5.3; Kereš et al. 2005 §3, 2009a), evaluated inside the step with the GIL released.
//
// Every active gas particle compares its temperature at the kernel density (H19 §4.2: the
// subgrid models and the analysis use the kernel density rho = sum_j m_j W_ij, never PESPH's
// entropy-weighted one) with the largest it has had, and records the new maximum and the time
// (scale factor in comoving runs) when it was reached:
//
//   T = temperature_factor * A * (rho / a^3)^(gamma - 1)        [K]
//
// (u = A rho_phys^(gamma-1)/(gamma-1) and T = (gamma-1) mu m_p u / k_B, so temperature_factor =
// mu m_p U_v^2 / k_B with U_v the velocity unit in cm/s: the constant mean molecular weight of
// the snapshot Temperature fields; A is the entropic function, frame-independent; rho comoving
// in comoving runs). It uses A predicted to the current time and the density just computed, so
// the state is that of the synchronisation point where the particle is active.
//
// H19 §5.3 let T_max change only while the particle is outside the star-forming region (the
// effective equation of state of the two-phase ISM, Springel & Hernquist 2003, is not a
// temperature the gas reaches): with `skip_star_forming` = 1 a particle whose "StarForming"
// field (set by the star_formation module earlier in the same after_forces) is 1 keeps its
// values. The fields are declared for gas and stars (GADGET types 0 and 4): a star formed from
// a gas particle keeps the values of its parent at the moment it formed (conversion keeps the
// particle's fields, spawning copies them).
//
// Accretion (H19 §5.3), with `accretion` = 1: at each on-the-fly galaxy find (Engine::fof_due:
// the first step, then every PM step or every `fof_interval` steps, the cadence of the winds'
// galaxy masses, whose find it shares through Engine::shared_fof) a gas particle is a galaxy
// member when its friends-of-friends group (every particle type, linking length `link`,
// comoving) holds more than `min_mass` of gas and stars (code mass; H19's resolved galaxies,
// M_gal > 64 m_gas) and the particle is star-forming or cold and dense (n_H > `galaxy_nh`
// cm^-3 physical and T < `galaxy_temperature` K: the galaxy gas of the SKID groups the
// analysis finds, Kereš et al. 2005 §2.3). A member that was not one at the previous find is
// accreted: AccretionTime = the time (scale factor in comoving runs), AccretionCount += 1,
// AccretionMaximumTemperature = MaximumTemperatureSinceAccretion, which then restarts from 0
// (H19: "Once a particle accretes we reset its T_max to zero and only allow T_max to change if
// the particle leaves the star-forming region"; it follows the same rule as
// MaximumTemperature). InGalaxy holds the membership of the last find; at the first find of a
// run there is no previous one, so it only sets InGalaxy. n_H = nh_factor * rho / a^3 with
// nh_factor = X_H / m_p times the code density unit in g cm^-3. The inactive gas enters the find
// with its state predicted to the current time (A, rho: engine.cpp drift_to).
//
// Parameters: temperature_factor (> 0), gamma (> 1), skip_star_forming (0 or 1); accretion (0
// or 1), link (> 0), fof_interval (>= 0), min_mass (code mass), nh_factor (> 0), galaxy_nh,
// galaxy_temperature.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "pesph/engine.hpp"
#include "pesph/subgrid/module.hpp"

namespace pesph {
namespace {

class Tracking final : public SubgridModule {
 public:
  explicit Tracking(const ModuleParams& prm) {
    check_keys("tracking", prm, {"temperature_factor", "gamma", "skip_star_forming", "accretion",
                                 "link", "fof_interval", "min_mass", "nh_factor", "galaxy_nh",
                                 "galaxy_temperature"});
    factor_ = param_or(prm, "temperature_factor", -1.0);
    gamma_ = param_or(prm, "gamma", 5.0 / 3.0);
    skip_sf_ = param_or(prm, "skip_star_forming", 1.0) != 0.0;
    accretion_ = param_or(prm, "accretion", 0.0) != 0.0;
    link_ = param_or(prm, "link", 0.0);
    fof_interval_ = int(param_or(prm, "fof_interval", 0.0));
    min_mass_ = param_or(prm, "min_mass", 0.0);
    nh_factor_ = param_or(prm, "nh_factor", 0.0);
    galaxy_nh_ = param_or(prm, "galaxy_nh", 0.13);
    galaxy_T_ = param_or(prm, "galaxy_temperature", 3e4);
    if (!(factor_ > 0.0) || !std::isfinite(factor_))
      throw std::invalid_argument("tracking: temperature_factor must be > 0 (K per code u)");
    if (!(gamma_ > 1.0) || !std::isfinite(gamma_))
      throw std::invalid_argument("tracking: gamma must be > 1");
    if (accretion_) {
      if (!(link_ > 0.0) || !std::isfinite(link_))
        throw std::invalid_argument("tracking: accretion needs a FoF linking length link > 0");
      if (fof_interval_ < 0) throw std::invalid_argument("tracking: fof_interval must be >= 0");
      if (!(min_mass_ >= 0.0) || !(nh_factor_ > 0.0) || !(galaxy_nh_ >= 0.0) || !(galaxy_T_ > 0.0))
        throw std::invalid_argument("tracking: accretion needs min_mass >= 0, nh_factor > 0, "
                                    "galaxy_nh >= 0, galaxy_temperature > 0");
    }
  }
  std::string name() const override { return "tracking"; }
  void attach(Engine& e) override {
    constexpr std::uint8_t gas_and_stars = (1u << 0) | (1u << 4);
    e.p.declare_field("MaximumTemperature", name(), 1, true, gas_and_stars, 0.0);
    e.p.declare_field("MaximumTemperatureTime", name(), 1, true, gas_and_stars, -1.0);
    if (!accretion_) return;
    e.p.declare_field("MaximumTemperatureSinceAccretion", name(), 1, true, gas_and_stars, 0.0);
    e.p.declare_field("AccretionTime", name(), 1, true, gas_and_stars, -1.0);
    e.p.declare_field("AccretionCount", name(), 1, true, gas_and_stars, 0.0);
    e.p.declare_field("AccretionMaximumTemperature", name(), 1, true, gas_and_stars, 0.0);
    e.p.declare_field("InGalaxy", name(), 1, true, gas_and_stars, 0.0);
    // across MPI domains: the gas + star mass of each particle's group over all ranks, written
    // by the exchange stage galaxy_baryons (pesph.parallel.fof.group_masses); scratch, no output
    e.p.declare_field("GalaxyBaryonMass", name(), 1, false, 0x3F, 0.0);
  }
  void after_forces(Engine& e) override {
    const Particles& p = e.p;
    double* tmax = p.field("MaximumTemperature")->data.data();
    double* when = p.field("MaximumTemperatureTime")->data.data();
    double* since = accretion_ ? p.field("MaximumTemperatureSinceAccretion")->data.data() : nullptr;
    const ModuleField* sf = skip_sf_ ? p.field("StarForming") : nullptr;
    const double* flag = sf ? sf->data.data() : nullptr;
    const double a = e.prm.cosmology.enabled ? e.scale_factor() : 1.0;
    const double inv_a3 = 1.0 / (a * a * a);
    const double t = e.time();
    const double gm1 = gamma_ - 1.0;
    const long long n = (long long)p.n;
    long long raised = 0;
#pragma omp parallel for schedule(static) reduction(+ : raised)
    for (long long i = 0; i < n; ++i) {
      if (!p.active[i] || !p.is_gas(i)) continue;
      if (flag && flag[i] != 0.0) continue;
      const double T = factor_ * p.entropy_pred[i] * std::pow(p.rho[i] * inv_a3, gm1);
      if (T > tmax[i]) {
        tmax[i] = T;
        when[i] = t;
        ++raised;
      }
      if (since && T > since[i]) since[i] = T;
    }
    last_raised_ = double(raised);
    if (accretion_ && e.fof_due(fof_interval_)) find_accretion(e);
  }
  std::map<std::string, double> get_state() const override {
    if (!accretion_) return {};
    return {{"finds", double(finds_)}, {"accretions", double(accretions_)},
            {"mass_accreted", mass_accreted_}};
  }
  void set_state(const std::map<std::string, double>& s) override {
    auto get = [&](const char* k) { auto it = s.find(k); return it == s.end() ? 0.0 : it->second; };
    finds_ = (long long)get("finds");
    accretions_ = (long long)get("accretions");
    mass_accreted_ = get("mass_accreted");
  }
  std::map<std::string, double> diagnostics() const override {
    std::map<std::string, double> d = get_state();
    d["raised"] = last_raised_;
    if (accretion_) {
      d["last_members"] = last_members_;
      d["last_accreted"] = last_accreted_;
      d["fof_seconds"] = fof_seconds_;
      d["link"] = link_;  // the galaxy find's linking length (the driver across domains reads it)
      d["membership_seconds"] = membership_seconds_;
    }
    return d;
  }

 private:
  // One galaxy find (see the file comment): the step's FoF groups, their gas + star mass, the
  // membership of every gas particle and the accretion events.
  void find_accretion(Engine& e) {
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    const Particles& p = e.p;
    const std::size_t n = p.n;
    // gas + stellar mass of each gas particle's group: per group root, summed in particle order
    // (deterministic); across MPI domains over all ranks, per particle, by the exchange
    std::vector<double> baryons(n, 0.0);
    const double* group_baryons = nullptr;
    const FofResult* groups = nullptr;
    if (e.distributed()) {
      e.exchange_call(Engine::galaxy_baryons, 0);
      group_baryons = p.field("GalaxyBaryonMass")->data.data();
    } else {
      groups = &e.shared_fof(link_);
      for (std::size_t i = 0; i < n; ++i)
        if (p.type[i] == 0 || p.type[i] == 4) baryons[groups->root[i]] += p.mass[i];
    }
    const auto t1 = clock::now();
    const bool ghosts = p.has_ghosts;
    double* since = p.field("MaximumTemperatureSinceAccretion")->data.data();
    double* acc_time = p.field("AccretionTime")->data.data();
    double* acc_count = p.field("AccretionCount")->data.data();
    double* acc_tmax = p.field("AccretionMaximumTemperature")->data.data();
    double* in_gal = p.field("InGalaxy")->data.data();
    const ModuleField* sf = p.field("StarForming");
    const double* flag = sf ? sf->data.data() : nullptr;
    const double a = e.prm.cosmology.enabled ? e.scale_factor() : 1.0;
    const double inv_a3 = 1.0 / (a * a * a);
    const double t = e.time();
    const double gm1 = gamma_ - 1.0;
    const bool count = finds_ > 0;
    long long members = 0, accreted = 0;
    double mass = 0.0;
#pragma omp parallel for schedule(static) reduction(+ : members, accreted, mass)
    for (long long i = 0; i < (long long)n; ++i) {
      if (!p.is_gas(i) || (ghosts && p.ghost[i])) continue;  // ghosts: their owners decide
      bool member = (group_baryons ? group_baryons[i] : baryons[groups->root[i]]) > min_mass_;
      if (member && !(flag && flag[i] != 0.0)) {
        const double rho_phys = p.rho[i] * inv_a3;
        const double T = factor_ * p.entropy_pred[i] * std::pow(rho_phys, gm1);
        member = nh_factor_ * rho_phys > galaxy_nh_ && T < galaxy_T_;
      }
      if (member && in_gal[i] == 0.0 && count) {
        acc_time[i] = t;
        acc_count[i] += 1.0;
        acc_tmax[i] = since[i];
        since[i] = 0.0;
        ++accreted;
        mass += p.mass[i];
      }
      in_gal[i] = member ? 1.0 : 0.0;
      members += member;
    }
    ++finds_;
    accretions_ += accreted;
    mass_accreted_ += mass;
    last_members_ = double(members);
    last_accreted_ = double(accreted);
    const auto t2 = clock::now();
    fof_seconds_ += std::chrono::duration<double>(t1 - t0).count();
    membership_seconds_ += std::chrono::duration<double>(t2 - t1).count();
  }

  double factor_, gamma_;
  bool skip_sf_;
  bool accretion_ = false;
  double link_ = 0.0, min_mass_ = 0.0, nh_factor_ = 0.0, galaxy_nh_ = 0.13, galaxy_T_ = 3e4;
  int fof_interval_ = 0;
  double last_raised_ = 0.0;
  // restart state: finds so far (the first only sets InGalaxy), events and the mass accreted
  long long finds_ = 0, accretions_ = 0;
  double mass_accreted_ = 0.0;
  // diagnostics only
  double last_members_ = 0.0, last_accreted_ = 0.0, fof_seconds_ = 0.0, membership_seconds_ = 0.0;
};

const RegisterModule registered("tracking",
                                [](const ModuleParams& prm) { return std::make_unique<Tracking>(prm); });

}  // namespace
}  // namespace pesph
