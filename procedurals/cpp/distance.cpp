#include "procedurals/cpp/distance.hpp"

#include <algorithm>
#include <cmath>

namespace celhair {
namespace {

struct Local {
  double q[4][3];  // Bezier control points minus p
  double r[3][3];  // Bezier control points of S'
};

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

// The single root of h in (lo, hi), where h(lo) < 0 < h(hi): Newton safeguarded by
// bisection.
double refine_root(const Span& s, const double p[3], double lo, double hi, double h_lo, double h_hi) {
  double t = lo - h_lo * (hi - lo) / (h_hi - h_lo);
  if (!(t > lo && t < hi)) t = 0.5 * (lo + hi);
  for (int it = 0; it < 60; ++it) {
    double h, dh;
    h_and_slope(s, p, t, h, dh);
    if (h == 0.0) return t;
    if (h < 0.0) lo = t; else hi = t;
    double next = dh > 0.0 ? t - h / dh : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    const double step = std::fabs(next - t);
    t = next;
    if (step < 1e-13 || hi - lo < 1e-13) break;
  }
  return t;
}

struct Isolator {
  const Span& s;
  const double* p;
  double best_t;
  double best_d2;

  void consider(double t) {
    const double d2 = sq_distance(s, p, t);
    if (d2 < best_d2) {
      best_d2 = d2;
      best_t = t;
    }
  }

  // c: Bernstein coefficients of h on [lo, hi].
  void isolate(const double c[6], double lo, double hi, int depth) {
    const int v = sign_changes(c);
    if (v == 0) return;
    if (v == 1) {
      if (c[0] < 0.0 && c[5] > 0.0) consider(refine_root(s, p, lo, hi, c[0], c[5]));
      else if (c[0] < 0.0 || c[5] > 0.0) {
        // A zero end coefficient: the root sits at that end, already a candidate
        // (interval ends are considered by the caller or the parent split).
        consider(c[0] == 0.0 ? lo : hi);
      }
      return;  // a single + to - change is a maximum of g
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

ClosestPoint closest_point_exact(const Span& s, const double p[3]) {
  if (s.is_point) return make(s, p, 0.0);
  Local L;
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 3; ++k) L.q[i][k] = s.bez[k][i] - p[k];
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) L.r[j][k] = 3.0 * (s.bez[k][j + 1] - s.bez[k][j]);
  // Bernstein coefficients of h = (S - p) . S' (degree 3 times degree 2):
  // c_k = sum_{i+j=k} C(3,i) C(2,j) / C(5,k) q_i . r_j.
  static const double c3[4] = {1, 3, 3, 1};
  static const double c2[3] = {1, 2, 1};
  static const double c5[6] = {1, 5, 10, 10, 5, 1};
  double c[6] = {0, 0, 0, 0, 0, 0};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 3; ++j) {
      const double dot = L.q[i][0] * L.r[j][0] + L.q[i][1] * L.r[j][1] + L.q[i][2] * L.r[j][2];
      c[i + j] += c3[i] * c2[j] * dot;
    }
  for (int k = 0; k < 6; ++k) c[k] /= c5[k];
  Isolator iso{s, p, 0.0, sq_distance(s, p, 0.0)};
  iso.consider(1.0);
  iso.isolate(c, 0.0, 1.0, 0);
  return make(s, p, iso.best_t);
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

}  // namespace celhair
