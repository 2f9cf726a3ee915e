// Skeleton splines: every node parameter (position x, y, z, radius r, weight w) of
// one curve is interpolated along a uniform parameter t (node j at t = j, eq. 5).
//
// - NaturalCubic (paper eqs. 4-8): S_j(t_j) = a t^3 + b t^2 + c t + d, C2 at the
//   nodes (eqs. 6, 7) and S'' = 0 at both ends (eq. 8); solved per channel with a
//   tridiagonal (Thomas) solve of the node second derivatives.
// - CatmullRom: uniform Catmull-Rom through the nodes, C1, the end tangents from
//   phantom nodes 2 P0 - P1 (USD's "pinned" wrap).
// - Linear: straight spans.
//
// Each span is also held as cubic Bezier control points (eqs. 12-14). The paper's
// printed eq. 13/14 drop the factors of 3 of the power form of eq. 12; the correct
// conversion used here is v0 = d, v1 = d + c/3, v2 = d + 2c/3 + b/3, v3 = a+b+c+d.
// A one-node curve is one degenerate span (a point): a sphere of its radius.
// Coincident nodes give zero-length spans with finite coefficients (no NaN).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace celhair::procedurals {

enum class SplineKind { NaturalCubic, CatmullRom, Linear };

// Channels of a span: x, y, z, radius, weight.
constexpr int kChannels = 5;

struct Span {
  // Culling data first, together in two cache lines (read for every candidate).
  // Bounds from the Bezier hull (convex-hull property, section 6.3).
  double lo[3], hi[3];  // control-point box (not grown)
  double v0[3];         // first control point (the span's start)
  double chord_dir[3];  // v3 - v0
  double chord_len2;    // |v3 - v0|^2
  double hull_offset;   // max distance of v1, v2 from the chord segment v0 v3
  double r_min, r_max;  // radius bounds over the span (r_min floored > 0)
  // The parts of closest_point_exact's polynomials that do not depend on p
  // (distance.cpp, Poly), from the position coefficients a, b, c: with e = d - p,
  // g = |S - p|^2 and h = g' / 2 at e = 0 in power form, and h's Bernstein
  // coefficients at e = 0.
  double g_fixed[7];  // {0, 0, c.c, 2 b.c, b.b + 2 a.c, 2 a.b, a.a}
  double h_fixed[6];  // {0, c.c, 3 b.c, 4 a.c + 2 b.b, 5 a.b, 3 a.a}
  double hb_fixed[6];
  // Power-form coefficients per channel: coef[ch] = {a, b, c, d} (eq. 4).
  double coef[kChannels][4];
  // Bezier control points per channel (eq. 12): bez[ch][i] = v_i.
  double bez[kChannels][4];
  uint32_t curve;       // global curve index
  uint32_t first_span;  // first span id of this span's curve
  uint32_t span_count;  // spans of this span's curve
  double w_abs_max;     // max |w| over the span
  double w_lo, w_hi;    // weight bounds over the span
  double r_slope_max;   // max |dr/dt|
  double w_slope_max;   // max |dw/dt|
  double t_grad_max;    // bound on |grad t*| within reach (see spline.cpp)
  // For the marcher's second-order step (render/cpp/marcher.cpp, local_bounds):
  double speed_max;   // max |S'|
  double accel_max;   // max |S''|
  double jerk;        // |S'''| (constant on a cubic)
  double inv_a_max;   // bound on 1 / (|S'|^2 - e.S'') within reach (see spline.cpp)
  double r_curv_max;  // max |d2r/dt2|
  double w_curv_max;  // max |d2w/dt2|
  bool second_order;  // the bounds above hold: the span does not curl within its radius
                      // and its radius stays above the floor
  bool is_point;      // all position coefficients but d are zero

  // Channel value and derivatives at t in [0, 1].
  double value(int ch, double t) const {
    const double* k = coef[ch];
    return ((k[0] * t + k[1]) * t + k[2]) * t + k[3];
  }
  double deriv(int ch, double t) const {
    const double* k = coef[ch];
    return (3.0 * k[0] * t + 2.0 * k[1]) * t + k[2];
  }
  double deriv2(int ch, double t) const { return 6.0 * coef[ch][0] * t + 2.0 * coef[ch][1]; }
};

// Squared distance from q to the span's chord segment v0 v3.
inline double chord_distance2(const Span& s, const double q[3]) {
  double e[3], along = 0.0;
  for (int k = 0; k < 3; ++k) {
    e[k] = q[k] - s.v0[k];
    along += e[k] * s.chord_dir[k];
  }
  double u = s.chord_len2 > 0.0 ? along / s.chord_len2 : 0.0;
  u = u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u);
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double v = e[k] - u * s.chord_dir[k];
    d2 += v * v;
  }
  return d2;
}

// Distance from q to the span's chord segment v0 v3.
inline double chord_distance(const Span& s, const double q[3]) {
  return __builtin_sqrt(chord_distance2(s, q));
}

// Builds the spans of every curve. points: N*3, radius and weight: N each,
// counts: nodes per curve (each >= 1). Throws std::invalid_argument on a
// non-finite value or a count < 1. The curves are curves first_curve, ... of a
// field whose node first_node is points[0] (their indices in the spans and messages).
std::vector<Span> build_spans(const float* points, const int* counts, size_t n_curves, const float* radius,
                              const float* weight, SplineKind kind, size_t first_curve = 0,
                              size_t first_node = 0);

// Power-form coefficients {a, b, c, d} of every span of ONE channel of one curve
// of n values (n - 1 spans, 1 when n == 1), double precision.
std::vector<double> spline_coefficients(const double* values, size_t n, SplineKind kind);

}  // namespace celhair::procedurals
