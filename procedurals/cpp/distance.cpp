#include "procedurals/cpp/distance.hpp"

#include <algorithm>
#include <cmath>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace celhair::procedurals {
namespace {

inline void position(const Span& s, double t, double out[3]) {
  for (int k = 0; k < 3; ++k) out[k] = s.value(k, t);
}

inline double sq_distance(const Span& s, const double p[3], double t) {
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double d = s.value(k, t) - p[k];
    d2 += d * d;
  }
  return d2;
}

// h(t) = (S - p) . S' and h'(t) = |S'|^2 + (S - p) . S''  (g' = 2h, g'' = 2h').
inline void h_and_slope(const Span& s, const double p[3], double t, double& h, double& dh) {
  h = 0.0;
  dh = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double e = s.value(k, t) - p[k];
    const double d1 = s.deriv(k, t);
    h += e * d1;
    dh += d1 * d1 + e * s.deriv2(k, t);
  }
}

ClosestPoint make(const Span& s, const double p[3], double t) {
  ClosestPoint cp;
  cp.t = t;
  position(s, t, cp.foot);
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) d2 += (cp.foot[k] - p[k]) * (cp.foot[k] - p[k]);
  cp.distance = std::sqrt(d2);
  return cp;
}

inline int sign_changes(const double c[6]) {
  // Usually no coefficient is zero (or NaN): count the changes between neighbours'
  // sign bits without branches.
#if defined(__SSE2__)
  const __m128d zero = _mm_setzero_pd();
  const __m128d c01 = _mm_loadu_pd(c), c23 = _mm_loadu_pd(c + 2), c45 = _mm_loadu_pd(c + 4);
  const unsigned pos = unsigned(_mm_movemask_pd(_mm_cmpgt_pd(c01, zero))) |
                       unsigned(_mm_movemask_pd(_mm_cmpgt_pd(c23, zero))) << 2 |
                       unsigned(_mm_movemask_pd(_mm_cmpgt_pd(c45, zero))) << 4;
  const unsigned neg = unsigned(_mm_movemask_pd(_mm_cmplt_pd(c01, zero))) |
                       unsigned(_mm_movemask_pd(_mm_cmplt_pd(c23, zero))) << 2 |
                       unsigned(_mm_movemask_pd(_mm_cmplt_pd(c45, zero))) << 4;
  // Bits set in 0..31 (no popcnt instruction in the x86-64 baseline).
  static constexpr unsigned char kBits[32] = {0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4,
                                              1, 2, 2, 3, 2, 3, 3, 4, 2, 3, 3, 4, 3, 4, 4, 5};
  if ((pos | neg) == 0x3fu) return kBits[(pos ^ (pos >> 1)) & 0x1fu];
#endif
  int changes = 0;
  int last = 0;
  for (int i = 0; i < 6; ++i) {
    const int sg = c[i] > 0.0 ? 1 : c[i] < 0.0 ? -1 : 0;
    if (sg == 0) continue;
    if (last != 0 && sg != last) ++changes;
    last = sg;
  }
  return changes;
}

// The squared distance g(t) = |S(t) - p|^2 (a sextic) and h(t) = g'(t) / 2 =
// (S - p) . S' (a quintic) in power form, and h's Bernstein coefficients. With
// S = a t^3 + b t^2 + c t + d and e = d - p, only a.e, b.e, c.e and e.e depend on
// p; the rest is the span's own (Span::g_fixed, h_fixed, hb_fixed).
struct Poly {
  double g[7];  // g[k] multiplies t^k
  double h[6];
  double ae, be, ce;

  Poly() = default;
  Poly(const Span& s, const double p[3]) {
    ae = be = ce = 0.0;
    double ee = 0.0;
    for (int k = 0; k < 3; ++k) {
      const double e = s.coef[k][3] - p[k];
      ae += s.coef[k][0] * e;
      be += s.coef[k][1] * e;
      ce += s.coef[k][2] * e;
      ee += e * e;
    }
    g[0] = ee;
    g[1] = 2.0 * ce;
    g[2] = s.g_fixed[2] + 2.0 * be;
    g[3] = s.g_fixed[3] + 2.0 * ae;
    g[4] = s.g_fixed[4];
    g[5] = s.g_fixed[5];
    g[6] = s.g_fixed[6];
    h[0] = ce;
    h[1] = g[2];
    h[2] = s.h_fixed[2] + 3.0 * ae;
    h[3] = s.h_fixed[3];
    h[4] = s.h_fixed[4];
    h[5] = s.h_fixed[5];
  }
  double sq_distance(double t) const {
    return ((((((g[6] * t + g[5]) * t + g[4]) * t + g[3]) * t + g[2]) * t + g[1]) * t) + g[0];
  }
  // Horner for h and h' (t in [0, 1]). The first slope step, 0 * t + h[5], is h[5]
  // itself: h[5] = 3 a.a is never -0.
  void h_and_slope(double t, double& value, double& slope) const {
    slope = h[5];
    value = h[5] * t + h[4];
    for (int k = 3; k >= 0; --k) {
      slope = slope * t + value;
      value = value * t + h[k];
    }
  }
  // Bernstein coefficients of h on [0, 1]: b_k = sum_{i <= k} C(k, i) / C(5, i) h_i,
  // where h_0 = c.e, h_1 - c.c = 2 b.e and h_2 - 3 b.c = 3 a.e are all that p changes.
  void bernstein(const Span& s, double b[6]) const {
    b[0] = ce;
    b[1] = s.hb_fixed[1] + (ce + 0.4 * be);
    b[2] = s.hb_fixed[2] + (ce + 0.8 * be + 0.3 * ae);
    b[3] = s.hb_fixed[3] + (ce + 1.2 * be + 0.9 * ae);
    b[4] = s.hb_fixed[4] + (ce + 1.6 * be + 1.8 * ae);
    b[5] = s.hb_fixed[5] + (ce + 2.0 * be + 3.0 * ae);
  }
};

// How refine_root decides that Newton has converged to |dt| < 1e-10.
enum class Stop {
  // Measured: a step below 1e-10 is taken and ends it (closest_point_exhaustive).
  Measured,
  // Predicted one evaluation earlier: in Newton's quadratic convergence the next
  // step is about s^3 / s_prev^2 after steps s_prev and s, so it ends once that is
  // below 1e-11 (a margin of 10). Where convergence is only linear (a multiple
  // root, ratio q) the estimate is s q^2 and the error left about s q / (1 - q),
  // still below 1e-10 for q up to 0.9.
  Predicted,
};

// The single root of h in (lo, hi), where h(lo) < 0 < h(hi): Newton safeguarded by
// bisection, one iteration a call of step(), so that several spans' refinements can
// run in lockstep (closest_points_exact), each exactly as it would alone.
template <Stop stop>
struct RootRefiner {
  const Poly* poly;
  double lo, hi;
  double t;                 // the estimate; the root once step() returned true
  double last_newton_step;  // 0 where the last step was a bisection
  int iterations;

  void start(const Poly& poly_, double lo_, double hi_, double h_lo, double h_hi) {
    poly = &poly_;
    lo = lo_;
    hi = hi_;
    t = lo - h_lo * (hi - lo) / (h_hi - h_lo);
    if (!(t > lo && t < hi)) t = 0.5 * (lo + hi);
    last_newton_step = 0.0;
    iterations = 0;
  }

  // One Newton (or bisection) iteration; true when converged (or after 60).
  bool step() {
    if (iterations >= 60) return true;
    ++iterations;
    double h, dh;
    poly->h_and_slope(t, h, dh);
    if (h == 0.0) return true;
    if (h < 0.0)
      lo = t;
    else
      hi = t;
    double next = dh > 0.0 ? t - h / dh : 0.5 * (lo + hi);
    const bool newton = next > lo && next < hi;
    if (!newton) next = 0.5 * (lo + hi);
    const double step = std::fabs(next - t);
    t = next;
    if (step < 1e-10 || hi - lo < 1e-10) return true;
    if constexpr (stop == Stop::Predicted) {
      // Steps are at most 1, so the prediction can only hold below 2.2e-4.
      if (step < 2.2e-4 && newton && step * step * step < 1e-11 * last_newton_step * last_newton_step)
        return true;
      last_newton_step = newton ? step : 0.0;
    }
    return iterations >= 60;
  }
};

template <Stop stop>
double refine_root(const Poly& poly, double lo, double hi, double h_lo, double h_hi) {
  RootRefiner<stop> root;
  root.start(poly, lo, hi, h_lo, h_hi);
  while (!root.step()) {
  }
  return root.t;
}

// Keeps t where g(t) is below the best so far.
inline void consider(const Poly& poly, double t, double& best_t, double& best_d2) {
  const double d2 = poly.sq_distance(t);
  if (d2 < best_d2) {
    best_d2 = d2;
    best_t = t;
  }
}

template <Stop stop>
struct Isolator {
  const Poly& poly;
  double best_t;
  double best_d2;

  void consider(double t) { procedurals::consider(poly, t, best_t, best_d2); }

  // c: Bernstein coefficients of h on [lo, hi].
  void isolate(const double c[6], double lo, double hi, int depth) {
    const int v = sign_changes(c);
    if (v == 0) return;
    if (v == 1) {
      if (c[0] < 0.0 && c[5] > 0.0)
        consider(refine_root<stop>(poly, lo, hi, c[0], c[5]));
      else if (c[0] < 0.0 || c[5] > 0.0)
        consider(c[0] == 0.0 ? lo : hi);  // a root at an end
      return;                             // a single + to - change is a maximum of g
    }
    const double mid = 0.5 * (lo + hi);
    if (depth >= 40) {
      consider(mid);
      return;
    }
    // de Casteljau at 1/2.
    double left[6], right[6], tmp[6];
    for (int i = 0; i < 6; ++i) tmp[i] = c[i];
    for (int level = 0; level < 6; ++level) {
      left[level] = tmp[0];
      right[5 - level] = tmp[5 - level];
      for (int i = 0; i < 5 - level; ++i) tmp[i] = 0.5 * (tmp[i] + tmp[i + 1]);
    }
    consider(mid);
    isolate(left, lo, mid, depth + 1);
    isolate(right, mid, hi, depth + 1);
  }
};

template <Stop stop>
ClosestPoint isolate_closest(const Span& s, const double p[3]) {
  if (s.is_point) return make(s, p, 0.0);
  const Poly poly(s, p);
  double c[6];
  poly.bernstein(s, c);
  const double d0 = poly.g[0], d1 = poly.sq_distance(1.0);
  Isolator<stop> iso{poly, d1 < d0 ? 1.0 : 0.0, std::min(d0, d1)};
  iso.isolate(c, 0.0, 1.0, 0);
  return make(s, p, iso.best_t);
}

}  // namespace

double box_distance(const Span& span, const double p[3]) {
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double e = std::max(std::max(span.lo[k] - p[k], 0.0), p[k] - span.hi[k]);
    d2 += e * e;
  }
  return std::sqrt(d2);
}

double lower_bound_distance(const Span& span, const double p[3]) {
  return std::max(box_distance(span, p), chord_distance(span, p) - span.hull_offset);
}

double segment_lower_bound_distance(const Span& s, const Segment& seg) {
  // Closest points of p(u) = a + u d1 and q(v) = v0 + v d2, u, v in [0, 1]
  // (Ericson, Real-Time Collision Detection, 5.1.9).
  const double* d1 = seg.d;
  double r[3];
  for (int k = 0; k < 3; ++k) r[k] = seg.a[k] - s.v0[k];
  const double* d2 = s.chord_dir;
  const double aa = seg.len2;
  const double e = s.chord_len2;
  const double f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2];
  const double tiny = 1e-30;
  double u = 0.0, v = 0.0;
  if (aa <= tiny) {
    v = e > tiny ? std::clamp(f / e, 0.0, 1.0) : 0.0;
  } else {
    const double c = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2];
    if (e <= tiny) {
      u = std::clamp(-c / aa, 0.0, 1.0);
    } else {
      const double bd = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2];
      const double denom = aa * e - bd * bd;
      u = denom > 0.0 ? std::clamp((bd * f - c * e) / denom, 0.0, 1.0) : 0.0;
      v = (bd * u + f) / e;
      if (v < 0.0) {
        v = 0.0;
        u = std::clamp(-c / aa, 0.0, 1.0);
      } else if (v > 1.0) {
        v = 1.0;
        u = std::clamp((bd - c) / aa, 0.0, 1.0);
      }
    }
  }
  double d2sum = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double w = r[k] + u * d1[k] - v * d2[k];
    d2sum += w * w;
  }
  // The closest points carry rounding error, which can only make the distance too
  // large: shrink it by a margin far above that error.
  const double scale = seg.len + std::sqrt(e) + std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  return std::sqrt(d2sum) - s.hull_offset - 1e-9 * scale;
}

ClosestPoint closest_point_exact(const Span& s, const double p[3]) {
  return isolate_closest<Stop::Predicted>(s, p);
}

void closest_points_exact(const Span* const* spans, size_t n, const double p[3], ClosestPoint* out) {
  // isolate_closest, its first level inline: h with at most one sign change on
  // [0, 1] (nearly every span) needs at most one root refined, and those roots are
  // refined in lockstep; a span with more changes takes the whole isolation.
  struct Lane {
    Poly poly;
    double best_t, best_d2;
    RootRefiner<Stop::Predicted> root;
  };
  Lane lanes[kClosestBatch];
  size_t refining[kClosestBatch];
  size_t n_refining = 0;
  for (size_t k = 0; k < n; ++k) {
    if (!spans[k]) continue;
    const Span& s = *spans[k];
    if (s.is_point) {
      out[k] = make(s, p, 0.0);
      continue;
    }
    Lane& lane = lanes[k];
    lane.poly = Poly(s, p);
    double c[6];
    lane.poly.bernstein(s, c);
    const double d0 = lane.poly.g[0], d1 = lane.poly.sq_distance(1.0);
    lane.best_t = d1 < d0 ? 1.0 : 0.0;
    lane.best_d2 = std::min(d0, d1);
    const int v = sign_changes(c);
    if (v > 1) {
      out[k] = closest_point_exact(s, p);
      continue;
    }
    if (v == 1) {
      if (c[0] < 0.0 && c[5] > 0.0) {
        lane.root.start(lane.poly, 0.0, 1.0, c[0], c[5]);
        refining[n_refining++] = k;
        continue;
      }
      if (c[0] < 0.0 || c[5] > 0.0) consider(lane.poly, c[0] == 0.0 ? 0.0 : 1.0, lane.best_t, lane.best_d2);
    }
    out[k] = make(s, p, lane.best_t);
  }
  // One iteration of every unconverged root a round: independent dependency chains.
  while (n_refining > 0) {
    size_t still = 0;
    for (size_t j = 0; j < n_refining; ++j) {
      const size_t k = refining[j];
      Lane& lane = lanes[k];
      if (!lane.root.step()) {
        refining[still++] = k;
        continue;
      }
      consider(lane.poly, lane.root.t, lane.best_t, lane.best_d2);
      out[k] = make(*spans[k], p, lane.best_t);
    }
    n_refining = still;
  }
}

ClosestPoint closest_point_exhaustive(const Span& s, const double p[3]) {
  return isolate_closest<Stop::Measured>(s, p);
}

ClosestPoint closest_point_paper(const Span& s, const double p[3]) {
  // Quadratic minimisation: 4 iterations.
  double t[3] = {0.0, 0.5, 1.0};
  double g[3] = {sq_distance(s, p, t[0]), sq_distance(s, p, t[1]), sq_distance(s, p, t[2])};
  for (int it = 0; it < 4; ++it) {
    const double num = (t[1] * t[1] - t[2] * t[2]) * g[0] + (t[2] * t[2] - t[0] * t[0]) * g[1] +
                       (t[0] * t[0] - t[1] * t[1]) * g[2];
    const double den = (t[1] - t[2]) * g[0] + (t[2] - t[0]) * g[1] + (t[0] - t[1]) * g[2];
    if (den == 0.0 || !std::isfinite(num / den)) break;
    const double tn = std::clamp(0.5 * num / den, 0.0, 1.0);
    const double gn = sq_distance(s, p, tn);
    int worst = 0;
    for (int i = 1; i < 3; ++i)
      if (g[i] > g[worst]) worst = i;
    if (gn < g[worst]) {
      t[worst] = tn;
      g[worst] = gn;
    }
  }
  int best = 0;
  for (int i = 1; i < 3; ++i)
    if (g[i] < g[best]) best = i;
  double tt = t[best];
  // Newton on g'(t) = 0: 4 iterations.
  for (int it = 0; it < 4; ++it) {
    double h, dh;
    h_and_slope(s, p, tt, h, dh);
    if (!(dh > 0.0)) break;
    tt = std::clamp(tt - h / dh, 0.0, 1.0);
  }
  double best_t = tt, best_d2 = sq_distance(s, p, tt);
  for (double end : {0.0, 1.0}) {
    const double d2 = sq_distance(s, p, end);
    if (d2 < best_d2) {
      best_d2 = d2;
      best_t = end;
    }
  }
  return make(s, p, best_t);
}

}  // namespace celhair::procedurals
