// Track: values given at frame times (the head's root positions, collider shapes),
// evaluated between frames either linearly (the paper, section 8.1) or by a cubic Hermite
// spline with Catmull-Rom tangents (C1, so velocities do not jump at frames). Outside the
// sampled range the first / last value holds.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

namespace celhair::sim {

enum class Interp : int { linear = 0, hermite = 1 };

struct Track {
  std::vector<double> times;   // F, increasing (s)
  std::vector<double> values;  // F x D, row-major
  int64_t D = 0;
  Interp interp = Interp::linear;

  struct Seg {
    int64_t f = 0;     // interval [f, f + 1]
    double u = 0.0;    // 0..1 within it
    double dt = 1.0;   // its length (s)
    bool hold = true;  // outside the range, or a single frame: constant value
  };

  bool empty() const { return D == 0 || times.empty(); }

  Seg locate(double t) const {
    Seg s;
    const int64_t F = static_cast<int64_t>(times.size());
    if (F < 2 || t <= times.front()) {
      s.f = 0;
      s.hold = true;
      return s;
    }
    if (t >= times.back()) {
      s.f = F - 1;
      s.hold = true;
      return s;
    }
    const auto it = std::upper_bound(times.begin(), times.end(), t);
    s.f = static_cast<int64_t>(it - times.begin()) - 1;
    s.dt = times[s.f + 1] - times[s.f];
    s.u = (t - times[s.f]) / s.dt;
    s.hold = false;
    return s;
  }

  double at(int64_t f, int64_t d) const { return values[f * D + d]; }

  // Catmull-Rom tangent at frame f (one-sided at the ends), value per second.
  double tangent(int64_t f, int64_t d) const {
    const int64_t F = static_cast<int64_t>(times.size());
    const int64_t a = std::max<int64_t>(f - 1, 0), b = std::min<int64_t>(f + 1, F - 1);
    return (at(b, d) - at(a, d)) / (times[b] - times[a]);
  }

  // Value and its time derivative of channel d.
  void eval(const Seg& s, int64_t d, double& value, double& rate) const {
    if (s.hold) {
      value = at(s.f, d);
      rate = 0.0;
      return;
    }
    const double p0 = at(s.f, d), p1 = at(s.f + 1, d);
    if (interp == Interp::linear) {
      value = p0 + s.u * (p1 - p0);
      rate = (p1 - p0) / s.dt;
      return;
    }
    const double m0 = tangent(s.f, d) * s.dt, m1 = tangent(s.f + 1, d) * s.dt;
    const double u = s.u, u2 = u * u, u3 = u2 * u;
    value = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1;
    const double du =
        ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * m1);
    rate = du / s.dt;
  }
};

}  // namespace celhair::sim
