#include "procedurals/cpp/spline.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace celhair::procedurals {
namespace {

// Natural cubic spline (eqs. 4-8) on knots 0, 1, ..., n-1: node second derivatives
// M from M[i-1] + 4 M[i] + M[i+1] = 6 (y[i+1] - 2 y[i] + y[i-1]), M[0] = M[n-1] = 0.
void natural_cubic(const double* y, size_t n, double* out) {
  std::vector<double> m(n, 0.0);
  if (n > 2) {
    const size_t k = n - 2;  // interior unknowns M[1..n-2]
    std::vector<double> cp(k), dp(k);
    for (size_t i = 0; i < k; ++i) {
      const double rhs = 6.0 * (y[i + 2] - 2.0 * y[i + 1] + y[i]);
      const double denom = 4.0 - (i ? cp[i - 1] : 0.0);
      cp[i] = 1.0 / denom;
      dp[i] = (rhs - (i ? dp[i - 1] : 0.0)) / denom;
    }
    m[k] = dp[k - 1];
    for (size_t i = k - 1; i-- > 0;) dp[i] -= cp[i] * dp[i + 1];
    for (size_t i = 0; i < k; ++i) m[i + 1] = dp[i];
  }
  for (size_t j = 0; j + 1 < n; ++j) {
    out[4 * j + 0] = (m[j + 1] - m[j]) / 6.0;
    out[4 * j + 1] = m[j] / 2.0;
    out[4 * j + 2] = (y[j + 1] - y[j]) - (2.0 * m[j] + m[j + 1]) / 6.0;
    out[4 * j + 3] = y[j];
  }
}

void catmull_rom(const double* y, size_t n, double* out) {
  for (size_t j = 0; j + 1 < n; ++j) {
    const double p1 = y[j], p2 = y[j + 1];
    const double p0 = j > 0 ? y[j - 1] : 2.0 * p1 - p2;      // pinned end
    const double p3 = j + 2 < n ? y[j + 2] : 2.0 * p2 - p1;  // pinned end
    out[4 * j + 0] = 0.5 * (-p0 + 3.0 * p1 - 3.0 * p2 + p3);
    out[4 * j + 1] = 0.5 * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3);
    out[4 * j + 2] = 0.5 * (-p0 + p2);
    out[4 * j + 3] = p1;
  }
}

void linear(const double* y, size_t n, double* out) {
  for (size_t j = 0; j + 1 < n; ++j) {
    out[4 * j + 0] = 0.0;
    out[4 * j + 1] = 0.0;
    out[4 * j + 2] = y[j + 1] - y[j];
    out[4 * j + 3] = y[j];
  }
}

// Bezier control points of a power-form cubic (the corrected eq. 14).
void to_bezier(const double k[4], double v[4]) {
  const double a = k[0], b = k[1], c = k[2], d = k[3];
  v[0] = d;
  v[1] = d + c / 3.0;
  v[2] = d + 2.0 * c / 3.0 + b / 3.0;
  v[3] = a + b + c + d;
}

double norm3(double x, double y, double z) { return std::sqrt(x * x + y * y + z * z); }

// Bounds used by the field's Lipschitz bound: radius and weight ranges, their
// slopes, and |grad t*| within reach. For an interior closest point,
// grad t* = S' / (|S'|^2 + (S - p).S''), so |grad t*| <= 1 / (s - D a / s) with
// s = min |S'|, a = max |S''_n| (the part of S'' normal to S': S - p is normal to S'
// at an interior closest point), D <= r_max. Where that denominator is not positive
// (a span curled tighter than its radius) a factor 1e3 / max|S'| stands in: the
// bound is then only a heuristic.
void span_bounds(Span& s) {
  for (int k = 0; k < 3; ++k) {
    s.lo[k] = std::min(std::min(s.bez[k][0], s.bez[k][1]), std::min(s.bez[k][2], s.bez[k][3]));
    s.hi[k] = std::max(std::max(s.bez[k][0], s.bez[k][1]), std::max(s.bez[k][2], s.bez[k][3]));
  }
  double aa = 0.0, ab = 0.0, ac = 0.0, bb = 0.0, bc = 0.0, cc = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double a = s.coef[k][0], b = s.coef[k][1], c = s.coef[k][2];
    aa += a * a;
    ab += a * b;
    ac += a * c;
    bb += b * b;
    bc += b * c;
    cc += c * c;
  }
  const double g[7] = {0.0, 0.0, cc, 2.0 * bc, bb + 2.0 * ac, 2.0 * ab, aa};
  for (int k = 0; k < 7; ++k) s.g_fixed[k] = g[k];
  for (int k = 0; k < 6; ++k) s.h_fixed[k] = 0.5 * (k + 1) * g[k + 1];
  // b_k = sum_{i <= k} C(k, i) / C(5, i) h_i.
  const double* h = s.h_fixed;
  const double h1 = h[1] / 5.0, h2 = h[2] / 10.0, h3 = h[3] / 10.0, h4 = h[4] / 5.0;
  s.hb_fixed[0] = h[0];
  s.hb_fixed[1] = h[0] + h1;
  s.hb_fixed[2] = h[0] + 2.0 * h1 + h2;
  s.hb_fixed[3] = h[0] + 3.0 * h1 + 3.0 * h2 + h3;
  s.hb_fixed[4] = h[0] + 4.0 * h1 + 6.0 * h2 + 4.0 * h3 + h4;
  s.hb_fixed[5] = h[0] + h[1] + h[2] + h[3] + h[4] + h[5];
  // The span lies in the hull of its control points, so within hull_offset of the
  // chord v0 v3 (distance to a segment is convex; v0 and v3 are on it).
  s.chord_len2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    s.v0[k] = s.bez[k][0];
    s.chord_dir[k] = s.bez[k][3] - s.bez[k][0];
    s.chord_len2 += s.chord_dir[k] * s.chord_dir[k];
  }
  s.hull_offset = 0.0;
  for (int i = 1; i <= 2; ++i) {
    double q[3];
    for (int k = 0; k < 3; ++k) q[k] = s.bez[k][i];
    s.hull_offset = std::max(s.hull_offset, chord_distance(s, q));
  }
  const double* rb = s.bez[3];
  const double* wb = s.bez[4];
  s.r_max = std::max(std::max(rb[0], rb[1]), std::max(rb[2], rb[3]));
  double r_lo = std::min(std::min(rb[0], rb[1]), std::min(rb[2], rb[3]));
  s.r_max = std::max(s.r_max, 0.0);
  s.r_min = std::max(r_lo, 1e-4 * s.r_max);
  s.w_abs_max = 0.0;
  s.r_slope_max = 0.0;
  s.w_slope_max = 0.0;
  for (int i = 0; i < 4; ++i) s.w_abs_max = std::max(s.w_abs_max, std::fabs(wb[i]));
  s.w_lo = std::min(std::min(wb[0], wb[1]), std::min(wb[2], wb[3]));
  s.w_hi = std::max(std::max(wb[0], wb[1]), std::max(wb[2], wb[3]));
  for (int i = 0; i < 3; ++i) {
    s.r_slope_max = std::max(s.r_slope_max, 3.0 * std::fabs(rb[i + 1] - rb[i]));
    s.w_slope_max = std::max(s.w_slope_max, 3.0 * std::fabs(wb[i + 1] - wb[i]));
  }
  // Speed and acceleration bounds on kPieces pieces of the span: on [t0, t1] the
  // speed is at least |S'(mid)| - (t1 - t0) / 2 * max|S''|, and |S''| (linear in t)
  // peaks at an end of the piece.
  // The same pieces bound A = |S'|^2 - e.S'' below (e = q - S(t*), |e| <= r_max
  // within reach): e is normal to S' at an interior closest point, so only the part
  // S''_n of S'' normal to S' counts, |e.S''| <= r_max |S''_n|. On a piece |S''_n| is
  // at most its value at the middle plus (t1 - t0) / 2 times its rate of change,
  // at most |S'''| + 2 |S''| |u'| (u = S' / |S'|, |u'| <= |S''| / |S'|), and at most
  // |S''|: A >= speed_min^2 - r_max |S''_n|, hence inv_a_max. (With |S''| in place of
  // |S''_n| a bend a few radii tight read as a curl.)
  constexpr int kPieces = 32;
  const double jerk = 6.0 * norm3(s.coef[0][0], s.coef[1][0], s.coef[2][0]);
  double speed_max = 0.0, t_grad = 0.0, inv_a = 0.0, accel_max = 0.0;
  bool curled = false;
  for (int piece = 0; piece < kPieces; ++piece) {
    const double t0 = double(piece) / kPieces, t1 = double(piece + 1) / kPieces, tm = 0.5 * (t0 + t1);
    double d1[3], d2a[3], d2b[3], d2m[3];
    for (int k = 0; k < 3; ++k) {
      d1[k] = s.deriv(k, tm);
      d2a[k] = s.deriv2(k, t0);
      d2b[k] = s.deriv2(k, t1);
      d2m[k] = s.deriv2(k, tm);
    }
    const double accel = std::max(norm3(d2a[0], d2a[1], d2a[2]), norm3(d2b[0], d2b[1], d2b[2]));
    const double speed_mid = norm3(d1[0], d1[1], d1[2]);
    const double speed_min = speed_mid - 0.5 * (t1 - t0) * accel;
    speed_max = std::max(speed_max, speed_mid + 0.5 * (t1 - t0) * accel);
    accel_max = std::max(accel_max, accel);
    double normal_accel = accel;
    if (speed_min > 0.0) {
      const double along = (d1[0] * d2m[0] + d1[1] * d2m[1] + d1[2] * d2m[2]) / (speed_mid * speed_mid);
      const double normal_mid = norm3(d2m[0] - along * d1[0], d2m[1] - along * d1[1], d2m[2] - along * d1[2]);
      const double rate = jerk + 2.0 * accel * accel / speed_min;
      // (grown a little against the projection's rounding)
      normal_accel = std::min(accel, (normal_mid + 0.5 * (t1 - t0) * rate) * (1.0 + 1e-9) + 1e-15);
    }
    const double den = speed_min > 0.0 ? speed_min - s.r_max * normal_accel / speed_min : 0.0;
    if (den > 0.0) {
      t_grad = std::max(t_grad, 1.0 / den);
      inv_a = std::max(inv_a, 1.0 / (speed_min * den));
    } else {
      curled = true;
    }
  }
  s.speed_max = speed_max;
  s.accel_max = accel_max;
  s.jerk = jerk;
  s.inv_a_max = inv_a;
  s.second_order = !curled && r_lo > 1e-4 * s.r_max;
  // d2/dt2 of a cubic channel is linear in t: its largest size is at an end.
  s.r_curv_max = std::max(std::fabs(2.0 * s.coef[3][1]), std::fabs(6.0 * s.coef[3][0] + 2.0 * s.coef[3][1]));
  s.w_curv_max = std::max(std::fabs(2.0 * s.coef[4][1]), std::fabs(6.0 * s.coef[4][0] + 2.0 * s.coef[4][1]));
  s.is_point = speed_max == 0.0;
  if (s.r_slope_max == 0.0 && s.w_slope_max == 0.0) {
    s.t_grad_max = 0.0;  // r and w do not depend on t*: its gradient never matters
  } else if (!curled) {
    s.t_grad_max = t_grad;
  } else {
    s.t_grad_max = 1e3 / std::max(speed_max, 1e-12);
  }
}

}  // namespace

std::vector<double> spline_coefficients(const double* values, size_t n, SplineKind kind) {
  if (n == 0) return {};
  if (n == 1) return {0.0, 0.0, 0.0, values[0]};
  std::vector<double> out(4 * (n - 1));
  switch (kind) {
    case SplineKind::NaturalCubic:
      natural_cubic(values, n, out.data());
      break;
    case SplineKind::CatmullRom:
      catmull_rom(values, n, out.data());
      break;
    case SplineKind::Linear:
      linear(values, n, out.data());
      break;
  }
  return out;
}

std::vector<Span> build_spans(const float* points, const int* counts, size_t n_curves, const float* radius,
                              const float* weight, SplineKind kind, size_t first_curve, size_t first_node) {
  std::vector<Span> spans;
  size_t node = 0;
  std::vector<double> channel;
  std::vector<std::vector<double>> coefs(kChannels);
  for (size_t c = 0; c < n_curves; ++c) {
    if (counts[c] < 1) {
      throw std::invalid_argument("curve " + std::to_string(first_curve + c) + " has " +
                                  std::to_string(counts[c]) + " nodes; every curve needs at least one");
    }
    const size_t n = static_cast<size_t>(counts[c]);
    channel.resize(n);
    for (int ch = 0; ch < kChannels; ++ch) {
      for (size_t i = 0; i < n; ++i) {
        const size_t g = node + i;
        double v = ch < 3 ? points[3 * g + ch] : ch == 3 ? radius[g] : weight[g];
        if (!std::isfinite(v)) {
          static const char* names[] = {"x", "y", "z", "radius", "weight"};
          throw std::invalid_argument("node " + std::to_string(first_node + g) + " of curve " +
                                      std::to_string(first_curve + c) + " has a non-finite " + names[ch]);
        }
        channel[i] = v;
      }
      coefs[ch] = spline_coefficients(channel.data(), n, kind);
    }
    const size_t count = n == 1 ? 1 : n - 1;
    const uint32_t first = static_cast<uint32_t>(spans.size());
    for (size_t j = 0; j < count; ++j) {
      Span s{};
      for (int ch = 0; ch < kChannels; ++ch) {
        for (int i = 0; i < 4; ++i) s.coef[ch][i] = coefs[ch][4 * j + i];
        to_bezier(s.coef[ch], s.bez[ch]);
      }
      s.curve = static_cast<uint32_t>(first_curve + c);
      s.first_span = first;
      s.span_count = static_cast<uint32_t>(count);
      span_bounds(s);
      spans.push_back(s);
    }
    node += n;
  }
  return spans;
}

}  // namespace celhair::procedurals
