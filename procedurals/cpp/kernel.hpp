// The paper's local density function f_density(x) (eq. 10), x = D / r:
//
//   f(x) = 1 - 3 x^2          for x <= 1/3
//        = 3/2 (1 - x)^2      for 1/3 < x <= 1
//        = 0                  for x > 1
//
// A compact, C1 approximation of a Gaussian: f(0) = 1, f(1) = 0, and its slope
// |f'(x)| is 6x on [0, 1/3] and 3(1 - x) on [1/3, 1], at most 2 (at x = 1/3).
#pragma once

#include <algorithm>
#include <cmath>

namespace celhair::procedurals {

// In the precision of its argument (the marcher's kernel bound sums it in float).
template <class T>
inline T density(T x) {
  if (x > T(1)) return T(0);
  if (x > T(1) / T(3)) return T(1.5) * (T(1) - x) * (T(1) - x);
  return T(1) - T(3) * x * x;
}

// d f_density / dx (zero beyond 1 and at 0).
inline double density_slope(double x) {
  if (x > 1.0) return 0.0;
  if (x > 1.0 / 3.0) return -3.0 * (1.0 - x);
  return -6.0 * x;
}

// max |f'(x)| for x in [lo, hi] (lo <= hi, both >= 0).
inline double density_max_slope(double lo, double hi) {
  if (lo >= 1.0) return 0.0;
  hi = std::min(hi, 1.0);
  if (lo <= 1.0 / 3.0 && hi >= 1.0 / 3.0) return 2.0;
  if (hi < 1.0 / 3.0) return 6.0 * hi;
  return 3.0 * (1.0 - lo);
}

// The iso radius of an isolated skeleton as a fraction of its distribution radius:
// x with f_density(x) * weight = threshold, 0 where weight <= threshold (no surface).
// In the precision of its arguments (the renderer's float, cooking's double).
template <class T>
T iso_fraction(T weight, T threshold) {
  if (!(weight > threshold)) return T(0);
  const T q = threshold / weight;
  if (q >= T(2) / T(3)) return std::sqrt((T(1) - q) / T(3));
  return T(1) - std::sqrt(T(2) * q / T(3));
}

}  // namespace celhair::procedurals
