// Stopwatch: wall-clock laps, for the build timings a caller reads (the editor's
// per-stage breakdown of an edit). Steady clock, so laps never run backwards.
#pragma once

#include <chrono>

namespace celhair {

class Stopwatch {
 public:
  // Seconds since construction or the previous lap.
  double lap() {
    const auto now = std::chrono::steady_clock::now();
    const double seconds = std::chrono::duration<double>(now - last_).count();
    last_ = now;
    return seconds;
  }

 private:
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

}  // namespace celhair
