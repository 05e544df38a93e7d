// Time-integration factors on the engine's timeline (GADGET conventions; Springel 2005, MNRAS
// 364, 1105, §3.2, and Quinn et al. 1997). In comoving runs the timeline variable is tau = ln a,
// positions are comoving x, velocities the canonical momentum per unit mass w = a^2 dx/dt, and
//   drift:         dx = w   * int dt / a^2
//   gravity kick:  dw = g_c * int dt / a            (g_c = -grad_x phi_c, phi_c = -G m / |x|)
//   hydro kick:    dw = f_c * int dt / a^(3(gamma-1))   (f_c the SPH acceleration evaluated with
//                                                    comoving rho, A, x; pressure part exact)
//   entropy:       dA = r_c * int dt / a^(3(gamma-1)/2 + 1)  (viscous/conductive heating with the
//                                                    velocity factors of force.cpp)
//   physical time: int dt
// with dt = d tau / H(a) and H(a) = H0 sqrt(Omega_r a^-4 + Omega_m a^-3 + Omega_k a^-2 + Omega_L),
// Omega_k = 1 - Omega_m - Omega_L - Omega_r. Outside cosmology every factor is the time interval.
//
// The integrals are tabulated once as cumulative functions F_n(tau) on a uniform grid (16-point
// Gauss-Legendre per cell) and interpolated with cubic Hermite polynomials using the exact
// integrand as the derivative (relative error ~1e-14 for 4096 cells over ln a in [-5, 0]).
#pragma once
#include <array>
#include <cmath>
#include <vector>

namespace pesph {

struct Background {
  bool comoving = false;
  double H0 = 0.1, omega_m = 0.3, omega_lambda = 0.7, omega_r = 0.0, omega_k = 0.0;
  double hubble(double a) const {
    return H0 * std::sqrt(omega_r / (a * a * a * a) + omega_m / (a * a * a) + omega_k / (a * a) + omega_lambda);
  }
  /// (d^2 a / dt^2) / a - H^2 = dH/dt (for the Hubble-flow part of d(div v)/dt).
  double hubble_dot(double a) const {
    return -H0 * H0 * (2.0 * omega_r / (a * a * a * a) + 1.5 * omega_m / (a * a * a) + omega_k / (a * a));
  }
};

enum Factor : int { f_time = 0, f_grav = 1, f_drift = 2, f_hydro = 3, f_entropy = 4, n_factors = 5 };

class FactorTable {
 public:
  void build(const Background& bg, double gamma, double tau_begin, double tau_end, int cells = 4096);
  /// int_{tau0}^{tau1} a^-n dt for factor k (tau0 > tau1 gives the negative).
  double integral(int k, double tau0, double tau1) const { return F(k, tau1) - F(k, tau0); }
  double integrand(int k, double tau) const {  // a^-n / H(a) = d F_k / d tau
    const double a = std::exp(tau);
    return std::pow(a, -expo_[k]) / bg_.hubble(a);
  }

 private:
  double F(int k, double tau) const;
  Background bg_;
  std::array<double, n_factors> expo_{};
  double tau0_ = 0, dtau_ = 1;
  int cells_ = 0;
  std::array<std::vector<double>, n_factors> F_, dF_;
};

}  // namespace pesph
