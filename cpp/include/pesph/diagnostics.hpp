// What the engine measures about itself, apart from the integration state: wall seconds per phase
// (self time, Timer) and the counts of the last step.
#pragma once
#include <chrono>
#include <cstddef>
#include <map>
#include <string>
#include <utility>

namespace pesph {

struct StepInfo {
  double time = 0.0, dt = 0.0;
  long long step = 0;
  std::size_t n_active = 0, n_woken = 0, h_iterations = 0;
  std::size_t n_lifecycle = 0;  ///< conversions, spawns and removals applied in the step
};

struct Diagnostics {
  std::map<std::string, double> timers;  ///< cumulative self wall seconds per phase (timings.csv)
  long long wake_force_calls = 0;        ///< force recomputations of woken particles (wake)
  long long fof_finds = 0;               ///< on-the-fly FoF finds run by Engine::shared_fof
  StepInfo last;                         ///< the last completed step
};

/// Adds the wall time of a scope to timers[name], less the time of the timed scopes nested in
/// it (self time), so that the phases of timings.csv add up to at most the step's wall time:
/// e.g. a subgrid module's callback that wakes particles is charged its own work and the density
/// pass it triggers shows under "density" only once.
class Timer {
 public:
  Timer(std::map<std::string, double>& acc, std::string name)
      : acc_(acc), name_(std::move(name)), nested_before_(nested_seconds()),
        t0_(std::chrono::steady_clock::now()) {}
  ~Timer() {
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
    acc_[name_] += elapsed - (nested_seconds() - nested_before_);
    nested_seconds() = nested_before_ + elapsed;
  }

 private:
  /// Timed seconds so far on this thread (the engine times only its calling thread).
  static double& nested_seconds() {
    thread_local double s = 0.0;
    return s;
  }
  std::map<std::string, double>& acc_;
  std::string name_;
  double nested_before_;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace pesph
