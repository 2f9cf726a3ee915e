// Closest point on one cubic span to a point p: minimise g(t) = |S(t) - p|^2 over
// t in [0, 1] (eq. 11, a sextic, no closed form).
//
// - closest_point_paper: the paper's section 6.2.1 (after its ref. [16]): quadratic
//   minimisation from t = {0, 1/2, 1}, 4 iterations (parabola through three
//   samples, keep the best three of four), then 4 Newton iterations on g'(t) = 0,
//   clamped to [0, 1], and the span's end points compared; fixed iteration counts
//   whether converged or not.
// - closest_point_exact (default): every local minimum is isolated on the quintic
//   h(t) = (S(t) - p) . S'(t) written in Bernstein form (12 dot products of the
//   Bezier control points); Descartes' rule of signs on the Bernstein
//   coefficients proves an interval root-free (0 sign changes) or holding exactly
//   one root (1 change), else it is halved by de Casteljau (up to depth 40).
//   Each single root is refined by Newton safeguarded by bisection to
//   |dt| < 1e-10, stopped as soon as quadratic convergence predicts the next
//   step below 1e-11 (one evaluation before measuring a step that small). Error
//   bound: every local minimum is found, and the returned distance exceeds the
//   true minimum distance by at most max|S'| * 1e-10 (max|S'| * 2^-40 at a
//   multiple root), in double arithmetic: for hair-sized spans (|S'| ~ 0.1 m)
//   about 1e-11 m, far below float32 resolution of the inputs and outputs.
#pragma once

#include "procedurals/cpp/spline.hpp"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace celhair::procedurals {

struct ClosestPoint {
  double t;         // parameter on the span, [0, 1]
  double distance;  // |S(t) - p|
  double foot[3];   // S(t)
};

ClosestPoint closest_point_paper(const Span& span, const double p[3]);
ClosestPoint closest_point_exact(const Span& span, const double p[3]);
// closest_point_exact(*spans[k], p) into out[k] for each k < n (n <= kClosestBatch)
// whose spans[k] is not null, the same results bit for bit, with the spans' Newton
// refinements run in lockstep: their dependency chains are independent, so the CPU
// overlaps them (a field evaluation finds about three spans' closest points).
constexpr size_t kClosestBatch = 32;
void closest_points_exact(const Span* const* spans, size_t n, const double p[3], ClosestPoint* out);
// The same isolation with Newton stopped by a measured step below 1e-10 (what
// closest_point_exact did before): the reference its tests compare it with,
// within the bound above.
ClosestPoint closest_point_exhaustive(const Span& span, const double p[3]);

// Distance from p to the span's control-point box: a lower bound of the distance
// from p to the span (convex-hull property).
double box_distance(const Span& span, const double p[3]);

// A tighter lower bound: the larger of box_distance and the distance to the chord
// less the hull's offset from it.
double lower_bound_distance(const Span& span, const double p[3]);

// A segment [a, b] with what segment_lower_bound_distance needs of it alone,
// computed once for the many spans one Lipschitz bound visits.
struct Segment {
  double a[3];
  double d[3];  // b - a
  double len2;  // |b - a|^2
  double len;   // |b - a|
  Segment(const double a_[3], const double b_[3]) {
    for (int k = 0; k < 3; ++k) {
      a[k] = a_[k];
      d[k] = b_[k] - a_[k];
    }
    len2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    len = __builtin_sqrt(len2);
  }
};

// A lower bound of the distance from every point of the segment to the span:
// the distance between the segment and the span's chord (two segments, a convex
// problem solved in closed form) less the hull's offset from the chord.
double segment_lower_bound_distance(const Span& span, const Segment& segment);

// Whether lower_bound_distance(span, p) < limit, without square roots.
inline bool may_be_within(const Span& s, const double p[3], double limit) {
#if defined(__SSE2__)
  // x and y in one register, z alone; the sums keep the scalar code's order, so
  // the result is the same bit for bit.
  const __m128d pxy = _mm_loadu_pd(p);
  const __m128d exy = _mm_max_pd(
      _mm_max_pd(_mm_sub_pd(_mm_loadu_pd(s.lo), pxy), _mm_sub_pd(pxy, _mm_loadu_pd(s.hi))), _mm_setzero_pd());
  const double ez = p[2] < s.lo[2] ? s.lo[2] - p[2] : (p[2] > s.hi[2] ? p[2] - s.hi[2] : 0.0);
  const __m128d sq = _mm_mul_pd(exy, exy);
  const double d2v = (_mm_cvtsd_f64(sq) + _mm_cvtsd_f64(_mm_unpackhi_pd(sq, sq))) + ez * ez;
  if (d2v >= limit * limit) return false;
  const __m128d dxy = _mm_loadu_pd(s.chord_dir);
  const __m128d rxy = _mm_sub_pd(pxy, _mm_loadu_pd(s.v0));
  const double rz = p[2] - s.v0[2];
  const __m128d pr = _mm_mul_pd(rxy, dxy);
  const double along_v = (_mm_cvtsd_f64(pr) + _mm_cvtsd_f64(_mm_unpackhi_pd(pr, pr))) + rz * s.chord_dir[2];
  double u_v = s.chord_len2 > 0.0 ? along_v / s.chord_len2 : 0.0;
  u_v = u_v < 0.0 ? 0.0 : (u_v > 1.0 ? 1.0 : u_v);
  const __m128d vxy = _mm_sub_pd(rxy, _mm_mul_pd(_mm_set1_pd(u_v), dxy));
  const double vz = rz - u_v * s.chord_dir[2];
  const __m128d vv = _mm_mul_pd(vxy, vxy);
  const double c2v = (_mm_cvtsd_f64(vv) + _mm_cvtsd_f64(_mm_unpackhi_pd(vv, vv))) + vz * vz;
  const double reach_v = limit + s.hull_offset;
  return c2v < reach_v * reach_v;
#else
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double e = p[k] < s.lo[k] ? s.lo[k] - p[k] : (p[k] > s.hi[k] ? p[k] - s.hi[k] : 0.0);
    d2 += e * e;
  }
  const double lim2 = limit * limit;
  if (d2 >= lim2) return false;
  const double c2 = chord_distance2(s, p);
  const double reach = limit + s.hull_offset;
  return c2 < reach * reach;
#endif
}

}  // namespace celhair::procedurals
