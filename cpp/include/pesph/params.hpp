// Run-time parameters of the engine. Strings from Python are parsed once into enums
// (`resolve()`), so the hot loops see only enums and numbers. One build runs every scheme.
#pragma once
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "kernels.hpp"

namespace pesph {

enum class Formulation { density_entropy, pressure_entropy };
enum class Viscosity { constant, mm97, cd10 };

struct EngineParams {
  // --- scheme (strings, as in the YAML; resolved to enums below) ---
  std::string formulation = "pressure-entropy";
  std::string kernel = "quintic";
  std::string viscosity = "mm97";
  // --- neighbours ---
  double n_ngb = 128.0;          ///< desired (4 pi/3) H^3 sum_j W_ij
  double n_ngb_tolerance = 0.5;  ///< allowed |N_eff - n_ngb|
  double h_min = 0.0, h_max = std::numeric_limits<double>::infinity();
  double gamma = 5.0 / 3.0;
  // --- artificial viscosity (seed §2.3) ---
  double alpha = 1.0;  ///< constant-alpha value
  bool balsara = true;
  double alpha_min = 0.1, alpha_max = 2.0;
  double visc_decay_length = 3.73;  ///< l in MM97 eq. 14 (tau = H/(2 l c)) and CD10 eq. 21 (tau = H/(l v_sig))
  double visc_source = 2.0;         ///< S_0 in MM97 eq. 15
  bool cd10_convergent_only = false;
  // --- artificial conduction (seed eq. 22) ---
  bool conduction = false;
  double alpha_cond = 0.25;
  // --- time integration (seed §2.5) ---
  double courant = 0.15;
  double eta_acc = 0.025;
  double dt_max = std::numeric_limits<double>::infinity();
  double dt_min = 0.0;
  bool limiter = true;
  int limiter_bins = 2;  ///< f_step = 2^limiter_bins = 4 (Durier & Dalla Vecchia 2012)
  double time_begin = 0.0, time_end = 1.0;
  // --- box and tree ---
  bool periodic = false;
  std::array<double, 3> box_size{1.0, 1.0, 1.0};
  int leaf_size = 16;
  double density_contrast_limit = 100.0;  ///< PESPH clamp of x_i/x_j in the grad-h term

  // --- resolved ---
  Formulation formulation_e = Formulation::pressure_entropy;
  kernels::KernelType kernel_e = kernels::KernelType::quintic;
  Viscosity viscosity_e = Viscosity::mm97;

  /// Parse strings into enums and check ranges; throws std::invalid_argument with a one-line message.
  void resolve() {
    if (formulation == "density-entropy" || formulation == "desph")
      formulation_e = Formulation::density_entropy;
    else if (formulation == "pressure-entropy" || formulation == "pesph")
      formulation_e = Formulation::pressure_entropy;
    else
      throw std::invalid_argument("unknown formulation '" + formulation +
                                  "' (valid: density-entropy, pressure-entropy)");
    kernel_e = kernels::kernel_from_name(kernel);
    if (viscosity == "constant") viscosity_e = Viscosity::constant;
    else if (viscosity == "mm97") viscosity_e = Viscosity::mm97;
    else if (viscosity == "cd10") viscosity_e = Viscosity::cd10;
    else throw std::invalid_argument("unknown viscosity '" + viscosity + "' (valid: constant, mm97, cd10)");
    auto need = [](bool ok, const std::string& msg) { if (!ok) throw std::invalid_argument(msg); };
    need(n_ngb >= 4.0, "n_ngb must be >= 4");
    need(n_ngb_tolerance > 0.0, "n_ngb_tolerance must be > 0");
    need(gamma > 1.0, "gamma must be > 1");
    need(courant > 0.0 && courant <= 1.0, "courant must be in (0, 1]");
    need(eta_acc > 0.0, "eta_acc must be > 0");
    need(time_end > time_begin, "time_end must be > time_begin");
    need(dt_max > 0.0, "dt_max must be > 0");
    need(limiter_bins >= 1 && limiter_bins <= 10, "limiter_bins must be in [1, 10]");
    need(leaf_size >= 1 && leaf_size <= 256, "leaf_size must be in [1, 256]");
    need(alpha_min >= 0.0 && alpha_max >= alpha_min, "need 0 <= alpha_min <= alpha_max");
    need(h_min >= 0.0 && h_max > h_min, "need 0 <= h_min < h_max");
    if (periodic)
      for (double L : box_size) need(L > 0.0 && std::isfinite(L), "box_size must be positive and finite");
  }
};

}  // namespace pesph
