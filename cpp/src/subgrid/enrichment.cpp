// "enrichment": delayed mass, momentum and metal return from star particles to their nearest gas
// neighbours (SNIa and AGB stars; Oppenheimer & Dave 2008 §2.3 as used by Huang et al. 2019 §4.1).
//
// The Python module pesph.subgrid.enrichment evaluates, vectorised over the star particles that
// are due, how much mass each returns since its last return (the cumulative return per unit
// initial mass of published yield tables integrated over the Chabrier 2003 IMF, between the
// star's previous and present age; docs/enrichment.md) and writes it into the star fields
//   EnrichmentPendingMass, EnrichmentPending/{Helium,Carbon,Oxygen,Silicon,Iron,Metals}
// (code mass units; the hydrogen mass is the rest, dM - dM_He - dM_Z). In after_step of the same
// step this module moves it, star by star in index order (deterministic, independent of threads):
//
//   the star's n_ngb nearest gas neighbours j with normalised kernel weights w_j
//   (Engine::nearest_gas_weights, the weights Engine::distribute_to_gas uses) receive
//   dm_j = w_j dM, and mix mass-weighted:
//     X_el,j <- (m_j X_el,j + w_j dM_el) / (m_j + dm_j)     (every element, H from the rest)
//     v_j    <- (m_j v_j + dm_j v_s) / (m_j + dm_j)          (kicked and predicted velocities)
//     m_j    <- m_j + dm_j;       the star: m_s <- m_s - sum_j dm_j.
//
// So mass, momentum and every element mass are conserved to round-off by the transfer (the star
// keeps its birth abundances; what its ejecta add beyond them is the nucleosynthesis of the
// tables). The specific entropy of the receiving gas is unchanged (slow AGB winds and the SNIa
// thermal energy are not modelled: Oppenheimer & Dave 2008 add SNIa energy, pesph does not).
// Distribute_to_gas alone cannot do this: the mixing needs the receivers' masses before the
// deposit. The deposit happens after the kicks of the step; the masses enter the next density
// and force evaluation and the tree is refreshed at the next step.
//
// Parameters: n_ngb (gas neighbours per star, >= 1).
//
// Across MPI domains (Engine::distributed) the nearest gas may live on other ranks: the module
// then calls the exchange (enrichment_returns), where pesph.parallel.enrichment moves the
// pending returns with the same neighbour choice and weights, mixing through enrichment_deposit.
#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "pesph/engine.hpp"
#include "pesph/subgrid/enrichment.hpp"
#include "pesph/subgrid/module.hpp"

namespace pesph {
namespace {

constexpr int n_el = enrichment_n_elements;  // H, He, C, O, Si, Fe, total metals (mass fractions on gas and stars)
const std::array<const char*, n_el> abundance_names = {
    "ElementAbundance/Hydrogen", "ElementAbundance/Helium", "ElementAbundance/Carbon", "ElementAbundance/Oxygen",
    "ElementAbundance/Silicon",  "ElementAbundance/Iron",   "Metallicity"};
// pending element masses of stars (hydrogen is the rest of the pending mass)
const std::array<const char*, n_el> symbols = {"H", "He", "C", "O", "Si", "Fe", "Z"};
const std::array<const char*, n_el - 1> pending_names = {
    "EnrichmentPending/Helium", "EnrichmentPending/Carbon", "EnrichmentPending/Oxygen",
    "EnrichmentPending/Silicon", "EnrichmentPending/Iron",  "EnrichmentPending/Metals"};

double* field_data(Particles& p, const char* name) {
  ModuleField* f = p.field(name);
  if (f == nullptr || f->dim != 1)
    throw std::runtime_error(std::string("enrichment: the field '") + name +
                             "' is not declared (the Python module pesph.subgrid.enrichment declares it)");
  return f->data.data();
}

class Enrichment final : public SubgridModule {
 public:
  explicit Enrichment(const ModuleParams& prm) {
    check_keys("enrichment", prm, {"n_ngb"});
    const double n = param_or(prm, "n_ngb", 32.0);
    if (!(n >= 1.0) || n != std::floor(n) || n > 1e6) throw std::invalid_argument("enrichment: n_ngb must be an integer >= 1");
    n_ngb_ = int(n);
  }
  std::string name() const override { return "enrichment"; }

  void after_step(Engine& e) override {
    if (e.distributed()) {
      // the nearest gas may be on other ranks: pesph.parallel.enrichment moves the returns, here,
      // where the serial transfer happens (before the modules after this one, e.g. the winds'
      // launches, read the masses)
      e.exchange_call(Engine::enrichment_returns, 0);
      return;
    }
    Particles& p = e.p;
    double* pend_m = field_data(p, "EnrichmentPendingMass");
    std::vector<std::uint32_t> src;
    for (std::uint32_t i = 0; i < p.n; ++i)
      if (!p.is_gas(i) && pend_m[i] > 0.0) src.push_back(i);
    last_sources_ = double(src.size());
    if (src.empty()) return;
    std::array<double*, n_el - 1> pend{};
    for (int k = 0; k < n_el - 1; ++k) pend[k] = field_data(p, pending_names[k]);
    std::vector<std::size_t> off;
    std::vector<std::uint32_t> j;
    std::vector<double> w, H;
    e.nearest_gas_weights(src, n_ngb_, off, j, w, H);
    const bool has_vpred = p.vpred.size() == p.vel.size();
    std::vector<double> dm, d_el, v, vpred;
    std::vector<std::uint32_t> gas;
    for (std::size_t k = 0; k < src.size(); ++k) {
      if (off[k + 1] == off[k]) continue;  // no gas at all: keep the pending return
      const std::uint32_t s = src[k];
      const double dM = pend_m[s];
      std::array<double, n_el> dEl{};
      for (int q = 1; q < n_el; ++q) dEl[q] = pend[q - 1][s];
      dEl[0] = dM - dEl[1] - dEl[n_el - 1];  // hydrogen: the rest of the ejecta
      const std::size_t m = off[k + 1] - off[k];
      gas.assign(j.begin() + std::ptrdiff_t(off[k]), j.begin() + std::ptrdiff_t(off[k + 1]));
      dm.resize(m);
      d_el.resize(m * n_el);
      v.resize(3 * m);
      vpred.resize(3 * m);
      double given = 0.0;
      for (std::size_t q = 0; q < m; ++q) {
        const double wq = w[off[k] + q];
        dm[q] = wq * dM;
        for (int el = 0; el < n_el; ++el) {
          d_el[n_el * q + el] = wq * dEl[el];
          returned_el_[el] += wq * dEl[el];
        }
        for (int d = 0; d < 3; ++d) {
          v[3 * q + d] = p.vel[3 * s + d];
          vpred[3 * q + d] = has_vpred ? p.vpred[3 * s + d] : p.vel[3 * s + d];
        }
        given += dm[q];
      }
      enrichment_deposit(p, gas, dm, d_el, v, vpred);
      p.mass[s] -= given;
      returned_mass_ += given;
      ++events_;
      pend_m[s] = 0.0;
      for (int q = 0; q < n_el - 1; ++q) pend[q][s] = 0.0;
    }
  }

  std::map<std::string, double> get_state() const override {
    std::map<std::string, double> s{{"returned_mass", returned_mass_}, {"events", events_}};
    for (int el = 0; el < n_el; ++el) s[std::string("returned_") + symbols[el]] = returned_el_[el];
    return s;
  }
  void set_state(const std::map<std::string, double>& s) override {
    returned_mass_ = s.at("returned_mass");
    events_ = s.at("events");
    for (int el = 0; el < n_el; ++el) returned_el_[el] = s.at(std::string("returned_") + symbols[el]);
  }
  std::map<std::string, double> diagnostics() const override {
    auto d = get_state();
    d["last_sources"] = last_sources_;
    return d;
  }

 private:
  int n_ngb_ = 32;
  double returned_mass_ = 0.0, events_ = 0.0, last_sources_ = 0.0;
  std::array<double, n_el> returned_el_{};
};

}  // namespace

void enrichment_deposit(Particles& p, const std::vector<std::uint32_t>& gas, const std::vector<double>& dm,
                        const std::vector<double>& d_el, const std::vector<double>& v,
                        const std::vector<double>& vpred) {
  const std::size_t m = gas.size();
  if (dm.size() != m || d_el.size() != n_el * m || v.size() != 3 * m || vpred.size() != 3 * m)
    throw std::invalid_argument("enrichment_deposit: need dm, 7 element masses and two velocities per deposit");
  std::array<double*, n_el> X{};
  for (int k = 0; k < n_el; ++k) X[k] = field_data(p, abundance_names[k]);
  const bool has_vpred = p.vpred.size() == p.vel.size();
  for (std::size_t q = 0; q < m; ++q) {
    const std::uint32_t g = gas[q];
    if (g >= p.n || !p.is_gas(g))
      throw std::invalid_argument("enrichment_deposit: row " + std::to_string(g) + " is not a gas particle");
    const double m_old = p.mass[g];
    const double m_new = m_old + dm[q];
    const double inv = 1.0 / m_new;
    for (int el = 0; el < n_el; ++el) X[el][g] = (m_old * X[el][g] + d_el[n_el * q + el]) * inv;
    for (int d = 0; d < 3; ++d) {
      p.vel[3 * g + d] = (m_old * p.vel[3 * g + d] + dm[q] * v[3 * q + d]) * inv;
      if (has_vpred) p.vpred[3 * g + d] = (m_old * p.vpred[3 * g + d] + dm[q] * vpred[3 * q + d]) * inv;
    }
    p.mass[g] = m_new;
  }
}

namespace {

const RegisterModule registered("enrichment",
                                [](const ModuleParams& prm) { return std::make_unique<Enrichment>(prm); });

}  // namespace
}  // namespace pesph
