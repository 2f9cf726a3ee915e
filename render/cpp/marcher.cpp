#include "render/cpp/marcher.hpp"

#include <algorithm>
#include <cmath>

#if defined(__SSE2__)
#include <xmmintrin.h>
#endif

#include "procedurals/cpp/kernel.hpp"

namespace celhair::render {
namespace {

struct Ray {
  const BlobbyField& field;
  const float* origin;
  const float* dir;
  const MarchSettings& settings;
  MarchStats& stats;

  void at(float t, float p[3]) const {
    for (int k = 0; k < 3; ++k) p[k] = origin[k] + t * dir[k];
  }
  float value(float t, const std::vector<uint32_t>& spans) const {
    float p[3];
    at(t, p);
    ++stats.evaluations;
    stats.span_visits += spans.size();
    return field.value(p, spans.data(), spans.size());
  }
};

// Ids of every box overlapping [ta, tb] along the ray, ascending.
void spans_over(const std::vector<BoxHit>& hits, float ta, float tb, std::vector<uint32_t>& out) {
  out.clear();
  for (const BoxHit& h : hits) {
    if (h.t_enter <= tb && h.t_exit >= ta) out.push_back(h.id);
  }
  std::sort(out.begin(), out.end());
}

// Paper mode: halve the bracket [ta outside, tb inside] a fixed number of times.
float bisect(const Ray& ray, float ta, float tb, const std::vector<uint32_t>& spans) {
  for (int i = 0; i < ray.settings.bisection_steps; ++i) {
    const float tm = 0.5f * (ta + tb);
    ++ray.stats.steps;
    if (ray.value(tm, spans) >= 0.0f) {
      tb = tm;
    } else {
      ta = tm;
    }
  }
  return 0.5f * (ta + tb);
}

// Lipschitz mode: Illinois regula falsi on [ta outside (fa < 0), tb inside (fb >= 0)]
// until it is at most `width` wide.
float refine(const Ray& ray, float ta, float fa, float tb, float fb, const std::vector<uint32_t>& spans,
             float width) {
  int side = 0;
  for (int i = 0; i < 64 && tb - ta > width; ++i) {
    float tm = (fb - fa) > 0.0f ? tb - fb * (tb - ta) / (fb - fa) : 0.5f * (ta + tb);
    if (!(tm > ta && tm < tb)) tm = 0.5f * (ta + tb);
    ++ray.stats.steps;
    const float fm = ray.value(tm, spans);
    if (fm >= 0.0f) {
      tb = tm;
      fb = fm;
      if (side == 1) fa *= 0.5f;
      side = 1;
    } else {
      ta = tm;
      fa = fm;
      if (side == -1) fb *= 0.5f;
      side = -1;
    }
  }
  // The secant point of the final bracket: within it, and nearer the root than
  // its midpoint where f is close to linear across it.
  const float ts = (fb - fa) > 0.0f ? tb - fb * (tb - ta) / (fb - fa) : 0.5f * (ta + tb);
  return ts >= ta && ts <= tb ? ts : 0.5f * (ta + tb);
}

// The curve with the largest contribution (as BlobbyField::dominant_curve).
uint32_t dominant(const BlobbyField& field, const std::vector<Contribution>& found) {
  uint32_t best = UINT32_MAX;
  double best_value = 0.0;
  for (const Contribution& c : found) {
    if (c.value > best_value) {
      best_value = c.value;
      best = field.span_curve(c.span);
    }
  }
  return best;
}

// N = -g / |g| (f grows inwards), the reversed ray where g vanishes.
void set_normal(const float g[3], const float dir[3], MarchHit& out) {
  const float len = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
  for (int k = 0; k < 3; ++k) out.normal[k] = len > 0.0f ? -g[k] / len : -dir[k];
}

// The first root of f + slope s - M s^2 / 2 (f < 0, M >= 0; the lower second-order
// bound: the first crossing lies before it), f taken a little lower against rounding;
// +inf where it has none.
double lower_root(float f, double slope, float curvature) {
  const double q = -static_cast<double>(f) * (1.0 + 1e-6);
  const double disc = slope * slope - 2.0 * curvature * q;
  if (!(slope > 0.0 && disc >= 0.0)) return INFINITY;
  return 2.0 * q / (slope + std::sqrt(disc));
}

// The hit at t where the march has evaluated f: the dominant curve of that
// evaluation's contributions and its analytic gradient `grad` at t, as finish
// takes them (no evaluation more).
bool hit_evaluated(const BlobbyField& field, float t, const std::vector<Contribution>& found,
                   const double grad[3], const float dir[3], MarchHit& out) {
  out.curve = dominant(field, found);
  const float g[3] = {static_cast<float>(grad[0]), static_cast<float>(grad[1]), static_cast<float>(grad[2])};
  set_normal(g, dir, out);
  out.t = t;
  return true;
}

// The hit at t: normal and dominant curve from one evaluation of the contributions
// (lipschitz: analytic gradient, as hit_evaluated takes it; paper: eq. 17's forward
// differences around it).
void finish(const Ray& ray, float t, const std::vector<uint32_t>& spans, std::vector<Contribution>& found,
            MarchHit& out) {
  float p[3];
  ray.at(t, p);
  const double q[3] = {p[0], p[1], p[2]};
  ray.field.contributions(q, spans.data(), spans.size(), found);
  ++ray.stats.evaluations;
  if (ray.settings.mode != MarchMode::Paper) {
    double gd[3] = {0.0, 0.0, 0.0};
    for (const Contribution& c : found) ray.field.add_gradient(q, c, gd);
    hit_evaluated(ray.field, t, found, gd, ray.dir, out);
    return;
  }
  // eq. 17: forward differences
  out.curve = dominant(ray.field, found);
  const float h = ray.settings.normal_delta;
  double f0d = -static_cast<double>(ray.field.threshold());
  for (const Contribution& c : found) f0d += c.value;
  const float f0 = static_cast<float>(f0d);
  float g[3];
  for (int k = 0; k < 3; ++k) {
    float r[3] = {p[0], p[1], p[2]};
    r[k] += h;
    g[k] = (ray.field.value(r, spans.data(), spans.size()) - f0) / h;
  }
  ray.stats.evaluations += 3;
  set_normal(g, ray.dir, out);
  out.t = t;
}

// Kernel-shape safe step along the ray. For each active span i, reach holds
// (D0_j, k_j, r_max, w_max): the distance from p + s d to the span is at least
// D_i(s) = min_j (D0_j + k_j s), with D0_j + k_j s the supporting line of piece j's
// convex distance lower bound (span_lower_bounds_along; k_j <= 0, the smallest over
// [0, s], so D_i never grows with s). Where the curve's closest point at p + s d is
// on span i, the curve's distance there is span i's.
// kernel_solve returns the largest s <= s_max such that
//   G(s) = sum over curves of max over its active spans of w_max f_density(max(0, D_i(s)) / r_max)
// stays below the threshold (per span instead of per curve for span primitives).
// Every curve's contribution at p + s' d, 0 <= s' <= s, is at most its term of
// G(s): its distance there is at least D_i(s), its radius at most r_max, its
// weight at most w_max, and f_density decreases. Spans not active here do not
// reach any point of the current sub-interval. bound0 receives G(0), or G at the
// step's end (>= G(0)) where the whole step is safe (INFINITY and 0 returned when
// G(0) reaches the threshold: p is not proved outside). (Raising D_i after an
// evaluation to the exact distances it found, for a longer kernel step from the
// same point, was measured and dropped: render/README.md, eighth note.)
void kernel_reach(const std::vector<Capsule>& caps, const std::vector<uint32_t>& active, const float p[3],
                  const float d[3], std::vector<ReachTerm>& reach) {
  const size_t n = active.size();
  reach.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const Capsule& c = caps[active[i]];
    ReachTerm& r = reach[i];
    span_lower_lines_falling(c, p, d, r.d0, r.k);
    r.inv_r_max = c.kernel_inv_r;
    r.w_max = c.w_max;
    r.curve = c.curve;
  }
}

// min_j (D0_j + k_j s) over a span's pieces.
inline float min_line(const ReachTerm& r, float s) {
#if defined(__SSE2__)
  __m128 v = _mm_add_ps(_mm_load_ps(r.d0), _mm_mul_ps(_mm_load_ps(r.k), _mm_set1_ps(s)));
  v = _mm_min_ps(v, _mm_shuffle_ps(v, v, _MM_SHUFFLE(1, 0, 3, 2)));
  v = _mm_min_ps(v, _mm_shuffle_ps(v, v, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm_cvtss_f32(v);
#else
  return std::min(std::min(r.d0[0] + r.k[0] * s, r.d0[1] + r.k[1] * s),
                  std::min(r.d0[2] + r.k[2] * s, r.d0[3] + r.k[3] * s));
#endif
}

// The first s at which one term w_max f_density(D_i(s) / r_max) reaches `limit`:
// f_density decreases, so where D_i(s) <= x r_max with w_max f_density(x) = limit
// (iso_fraction), and D_i(s) <= x r_max once one line of the min in D_i is, i.e.
// from min_j (D0_j - x r_max) / -k_j on. +inf where it never does.
inline float term_reaches(const ReachTerm& r, float limit) {
  const float x = procedurals::iso_fraction(r.w_max, limit);
  if (!(x > 0.0f)) return INFINITY;
  const float reach = x / r.inv_r_max;
  float first = INFINITY;
  for (int j = 0; j < 4; ++j) {
    const float gap = r.d0[j] - reach;
    if (gap <= 0.0f) {
      first = 0.0f;
    } else if (r.k[j] < 0.0f) {
      first = std::min(first, gap / -r.k[j]);
    }
  }
  return first;
}

// s_past >= s_max: where the terms also bound the field up to s_past (the spans active
// now are the only ones until the next box entry: a span leaving keeps its term, which
// only loosens the bound), a step proved safe to s_past is taken whole, past the
// exits before it; otherwise the step stops at s_max as before.
float kernel_solve(const BlobbyField& field, const std::vector<ReachTerm>& reach, float s_max, float s_past,
                   std::vector<uint32_t>& reaching, float& bound0) {
  const bool per_curve = field.options().primitive == Primitive::Curve;
  // Summed in float: a few terms' rounding is far inside the 1e-5 margin.
  const float limit = field.threshold() * (1.0f - 1e-5f);
  const auto term = [&](const ReachTerm& r, float s) {
    const float d = std::max(0.0f, min_line(r, s));
    return r.w_max * density(d * r.inv_r_max);
  };
  // G(s) over the terms `index` lists (all active spans where null); `nonzero`, where
  // not null, receives the indices of the terms not 0 at s.
  const auto bound = [&](float s, const uint32_t* index, size_t n, std::vector<uint32_t>* nonzero = nullptr) {
    float total = 0.0f, curve_max = 0.0f;
    uint32_t curve = UINT32_MAX;
    for (size_t m = 0; m < n; ++m) {
      const uint32_t i = index ? index[m] : static_cast<uint32_t>(m);
      const ReachTerm& r = reach[i];
      const float value = term(r, s);
      if (nonzero && value > 0.0f) nonzero->push_back(i);
      if (!per_curve) {
        total += value;
        continue;
      }
      if (r.curve != curve) {
        total += curve_max;
        curve_max = 0.0f;
        curve = r.curve;
      }
      curve_max = std::max(curve_max, value);
    }
    return total + curve_max;
  };
  // G(s_past) first, keeping the terms that are not 0 there: D_i never grows with s,
  // so a term that is 0 at s_past is 0 over the whole step, and G(s_max), G(0) and
  // the search skip it. G is nondecreasing: where G(s_past) is below the limit, so is
  // G(0).
  reaching.clear();
  float g_max = bound(s_past, nullptr, reach.size(), &reaching);
  if (g_max < limit) {
    bound0 = g_max;
    return s_past;
  }
  const uint32_t* index = reaching.data();
  const size_t n = reaching.size();
  if (s_past > s_max) {  // (the terms not 0 at s_max are among those at s_past)
    g_max = bound(s_max, index, n);
    if (g_max < limit) {
      bound0 = g_max;
      return s_max;
    }
  }
  bound0 = bound(0.0f, index, n);
  if (!(bound0 < limit)) {
    bound0 = INFINITY;
    return 0.0f;
  }
  // (the terms come in span order, so grouped by curve)
  const bool one_curve = n > 0 && reach[reaching.front()].curve == reach[reaching.back()].curve;
  if (n == 1 || (per_curve && one_curve)) {
    // One primitive reaches: G is its largest term, which first reaches the limit
    // where the earliest of its spans' terms does (in closed form); a step a little
    // short of it, checked, is safe.
    float first = INFINITY;
    for (size_t m = 0; m < n; ++m) first = std::min(first, term_reaches(reach[index[m]], limit));
    const float step = std::min(first, s_max) * (1.0f - 1e-4f);
    if (step > 0.0f && bound(step, index, n) < limit) return step;
  }
  // G is nondecreasing: keep a bracket [lo, hi] with G(lo) < limit <= G(hi) and
  // narrow it by the Illinois variant of regula falsi; lo is always safe.
  float lo = 0.0f, hi = s_max;
  double g_lo = bound0, g_hi = g_max;
  int side = 0;
  // A safe step within 2 % of the longest one is as good: fewer bound sweeps.
  for (int i = 0; i < 8 && hi - lo > 2e-2f * hi; ++i) {
    float mid = static_cast<float>(lo + (limit - g_lo) * (hi - lo) / (g_hi - g_lo));
    if (!(mid > lo && mid < hi)) mid = 0.5f * (lo + hi);
    const double g = bound(mid, index, n);
    if (g < limit) {
      lo = mid;
      g_lo = g;
      if (side == -1) g_hi = limit + 0.5 * (g_hi - limit);
      side = -1;
    } else {
      hi = mid;
      g_hi = g;
      if (side == 1) g_lo = limit - 0.5 * (limit - g_lo);
      side = 1;
    }
  }
  return lo;
}

// Lipschitz bound of f over the segment p + s d, 0 <= s <= len, from the active
// spans, as BlobbyField::lipschitz bounds it (each primitive's gradient from the
// range its D / r can take on the segment), with that range narrowed by what the
// evaluation at p found: a primitive found at exact distance D_c has D within
// [D_c - len, D_c + len] on the segment (distance is 1-Lipschitz), so near a
// surface its kernel slope is taken over a sliver of x rather than over most of
// [0, 1], and a primitive whose D_c - len is beyond its support adds nothing.
// The lower end is also at least the capsule's supporting line at len (its
// convex distance lower bound, as kernel_reach takes it; `lines`, where given, holds
// kernel_reach's terms at this p and d, the same lines). Primitives not found at p
// keep that lower end and no upper one.
//
// `curvature` receives M >= |d2f/ds2| on the segment (the second-order step; +inf
// where it cannot be bounded), from each primitive's g = w f_density(D / r) with
// D, r, w taken at the closest point t*(q) on the span holding it, e = q - S(t*),
// n = e / D, A = |S'|^2 - e.S'' > 0 (spline.cpp bounds 1 / A within reach),
// u = grad t*.d = S'.d / A (|u| <= t_grad_max):
//   D' = n.d, |D'| <= 1;  D'' = (1 - (n.d)^2 - (S'.d)^2 / A) / D, within
//     [-|S''| / A, 1 / D] (as (n.d)^2 + (S'.d)^2 / |S'|^2 <= 1, n . S' = 0);
//   r' = r_t u;  r'' = r_tt u^2 + r_t u (2 S''.d - (3 S'.S'' - e.S''') u) / A;
//   the same for w; x = D / r: x' = D'/r - D r'/r^2,
//   x'' = D''/r - 2 D' r'/r^2 - D r''/r^2 + 2 D r'^2/r^3;
//   g'' = w'' f + 2 w' f' x' + w (f'' x'^2 + f' x''),
// each factor bounded over the segment's D range (f'' is -6 below x = 1/3, 3 above:
// f_density is C1, so its f' is continuous and the Taylor bound holds across). A
// curve's closest point moves continuously along consecutive spans; where a curve's
// active spans are not one consecutive run (two parts of it may hold the closest
// point, so D has a ridge), or a span curls within its radius, M is +inf. Where the
// closest point reaches an end of the primitive (a curve's first or last node, any
// span's ends for Span primitives) t* stops moving: r' and w' drop to 0 there, a kink
// in f' of at most the primitive's r and w terms of its slope, which `kink` sums (f'
// stays within f'(0) +- (M s + kink) on the segment).
float local_lipschitz(const BlobbyField& field, const std::vector<Capsule>& caps,
                      const std::vector<uint32_t>& active, const std::vector<Contribution>& found,
                      const std::vector<double>& lower, const float p[3], const float d[3], float len,
                      float& curvature, float& kink, const std::vector<ReachTerm>* lines = nullptr) {
  const bool per_curve = field.options().primitive == Primitive::Curve;
  double total = 0.0, curve_max = 0.0;
  double m_total = 0.0, m_curve = 0.0, kink_total = 0.0, kink_curve = 0.0;
  uint32_t curve = UINT32_MAX, prev_id = UINT32_MAX;
  double dc = -INFINITY;  // exact distance at p of the primitive in hand, -inf where none was found
  for (size_t i = 0; i < active.size(); ++i) {
    const uint32_t id = active[i];
    const Span& s = field.span(id);
    if (per_curve && s.curve == curve && id != prev_id + 1) m_curve = INFINITY;
    prev_id = id;
    if (per_curve && s.curve != curve) {
      total += curve_max;
      curve_max = 0.0;
      m_total += m_curve;
      m_curve = 0.0;
      kink_total += kink_curve;
      kink_curve = 0.0;
      curve = s.curve;
      dc = -INFINITY;
      for (const Contribution& c : found)
        if (field.span_curve(c.span) == curve) dc = c.distance;
    } else if (!per_curve) {
      dc = -INFINITY;
      for (const Contribution& c : found)
        if (c.span == id) dc = c.distance;
    }
    // (D_c carries the closest point's rounding: shrunk and grown a little.)
    const Capsule& cap = caps[id];
    const float line_lo = lines ? min_line((*lines)[i], len) : span_lower_bound_over(cap, p, d, len);
    const double d_lo = std::max(static_cast<double>(line_lo), std::max(dc, lower[i]) * (1.0 - 1e-5) - len);
    const double x_lo = std::max(d_lo, 0.0) * cap.inv_r_max;
    if (x_lo >= 1.0) continue;
    const double d_hi = dc > -INFINITY ? dc * (1.0 + 1e-5) + len : INFINITY;
    const double slope = procedurals::density_max_slope(x_lo, d_hi * cap.inv_r_min);
    const double d_eff = std::min(d_hi, s.r_max);
    const double kernel = density(x_lo);
    const double moving = slope * d_eff * cap.lip_radius + cap.lip_weight * kernel;  // r and w terms of l
    const double l = slope * cap.lip_slope + moving;
    const bool end = !per_curve || id == s.first_span || id + 1 == s.first_span + s.span_count;
    double m = INFINITY;
    if (cap.second_order && d_lo > 0.0) {
      const double x2 = cap.inv_r_min * std::max(1.0 / d_lo, cap.d2_floor) + cap.x2_rest;
      const double f2 = x_lo <= 1.0 / 3.0 ? 6.0 : 3.0;
      m = cap.w2 * kernel + 2.0 * cap.w1 * slope * cap.x1 + s.w_abs_max * (f2 * cap.x1 * cap.x1 + slope * x2);
    }
    if (per_curve) {
      curve_max = std::max(curve_max, l);
      m_curve = std::max(m_curve, m);
      if (end) kink_curve = std::max(kink_curve, moving);
    } else {
      total += l;
      m_total += m;
      kink_total += moving;
    }
  }
  total += curve_max;
  m_total += m_curve;
  kink_total += kink_curve;
  curvature = std::nextafter(static_cast<float>(m_total * (1.0 + 1e-6)), INFINITY);
  kink = kink_total > 0.0 ? std::nextafter(static_cast<float>(kink_total * (1.0 + 1e-6)), INFINITY) : 0.0f;
  // Round up so float rounding of the bound never makes it too small.
  if (total == 0.0) return 0.0f;
  return std::nextafter(static_cast<float>(total * (1.0 + 1e-6)), INFINITY);
}

}  // namespace

LocalBounds local_bounds(const BlobbyField& field, const std::vector<Capsule>& capsules,
                         const std::vector<uint32_t>& spans, const float p[3], const float d[3], float len) {
  std::vector<Contribution> found;
  std::vector<double> lower(spans.size());
  const double q[3] = {p[0], p[1], p[2]};
  field.contributions(q, spans.data(), spans.size(), found, lower.data());
  double sum = -static_cast<double>(field.threshold()), g[3] = {0.0, 0.0, 0.0};
  for (const Contribution& c : found) {
    sum += c.value;
    field.add_gradient(q, c, g);
  }
  LocalBounds out;
  out.f = static_cast<float>(sum);
  out.slope = static_cast<float>(g[0] * d[0] + g[1] * d[1] + g[2] * d[2]);
  out.lipschitz = local_lipschitz(field, capsules, spans, found, lower, p, d, len, out.curvature, out.kink);
  return out;
}

bool march_ray(const BlobbyField& field, const std::vector<Capsule>* capsules,
               const std::vector<BoxHit>& hits, const float origin[3], const float dir[3], float tnear,
               float tfar, const MarchSettings& settings, MarchScratch& scratch, MarchHit& out,
               MarchStats& stats) {
  // The intervals clipped to [tnear, tfar], sorted by entry; pending[next] is the
  // next to enter. The renderer hands a ray its boxes a short chunk of ray at a time
  // (a handful), where sorting them costs less than keeping a heap.
  std::vector<BoxHit>& pending = scratch.pending;
  pending.clear();
  for (const BoxHit& h : hits) {
    const float a = std::max(h.t_enter, tnear), b = std::min(h.t_exit, tfar);
    if (a < b) pending.push_back({h.id, a, b});
  }
  if (pending.empty()) return false;
  ++stats.rays;
  std::sort(pending.begin(), pending.end(),
            [](const BoxHit& x, const BoxHit& y) { return x.t_enter < y.t_enter; });
  size_t next = 0;

  const Ray ray{field, origin, dir, settings, stats};
  std::vector<uint32_t>& bracket = scratch.spans;
  bool have_prev = false;  // a sample known to be outside, at t_prev
  bool prev_known = true;  // whether f_prev holds f(t_prev) (else only its sign is known)
  float t_prev = 0.0f, f_prev = 0.0f;
  bool in_segment = false;
  float grid_origin = 0.0f;
  const uint64_t step_limit = stats.steps + static_cast<uint64_t>(settings.max_steps);

  auto hit_between = [&](float ta, float fa, float tb, float fb, float width) {
    spans_over(hits, ta, tb, bracket);
    float t = settings.mode == MarchMode::Paper ? bisect(ray, ta, tb, bracket)
                                                : refine(ray, ta, fa, tb, fb, bracket, width);
    spans_over(hits, t, t, bracket);
    finish(ray, t, bracket, scratch.found, out);
    return true;
  };
  auto hit_at = [&](float t) {
    spans_over(hits, t, t, bracket);
    finish(ray, t, bracket, scratch.found, out);
    return true;
  };

  // f at p over the active spans, its contributions left in `found`.
  auto evaluate = [&](const float p[3], std::vector<Contribution>& found, std::vector<double>& lower) {
    const double q[3] = {p[0], p[1], p[2]};
    lower.resize(scratch.active.size());
    field.contributions(q, scratch.active.data(), scratch.active.size(), found, lower.data());
    ++stats.evaluations;
    stats.span_visits += scratch.active.size();
    double sum = -static_cast<double>(field.threshold());
    for (const Contribution& c : found) sum += c.value;
    return static_cast<float>(sum);
  };

  // grad f at p from the contributions found there; `along` = grad f . dir.
  auto gradient = [&](const float p[3], const std::vector<Contribution>& found, double g[3], double& along,
                      double& len) {
    const double q[3] = {p[0], p[1], p[2]};
    for (const Contribution& c : found) field.add_gradient(q, c, g);
    along = g[0] * dir[0] + g[1] * dir[1] + g[2] * dir[2];
    len = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
  };

  // Sweep the entry and exit events in t: between consecutive events [a, b] the
  // active set (ids ascending, with their exits) is constant.
  std::vector<uint32_t>& active = scratch.active;
  std::vector<float>& active_exit = scratch.active_exit;
  active.clear();
  active_exit.clear();
  float a = pending[0].t_enter;
  for (;;) {
    while (next < pending.size() && pending[next].t_enter <= a) {
      const BoxHit h = pending[next++];
      if (!(h.t_exit > a)) continue;
      const size_t at = std::lower_bound(active.begin(), active.end(), h.id) - active.begin();
      if (at < active.size() && active[at] == h.id) {
        active_exit[at] = std::max(active_exit[at], h.t_exit);
      } else {
        active.insert(active.begin() + at, h.id);
        active_exit.insert(active_exit.begin() + at, h.t_exit);
      }
    }
    float b = next < pending.size() ? pending[next].t_enter : INFINITY;
    size_t kept = 0;
    for (size_t i = 0; i < active.size(); ++i) {
      if (active_exit[i] > a) {
        active[kept] = active[i];
        active_exit[kept] = active_exit[i];
        b = std::min(b, active_exit[kept]);
        ++kept;
      }
    }
    active.resize(kept);
    active_exit.resize(kept);
    if (active.empty()) {  // a gap between boxes: the field is -threshold there
      in_segment = false;
      have_prev = false;
      if (next == pending.size()) return false;
      a = pending[next].t_enter;
      continue;
    }
    if (!in_segment) {
      in_segment = true;
      grid_origin = a;
    }

    if (settings.mode == MarchMode::Paper) {
      const float step = settings.paper_step;
      double j = std::ceil((static_cast<double>(a) - grid_origin) / step);
      for (float t = grid_origin + static_cast<float>(j * step); t < b;
           j += 1.0, t = grid_origin + static_cast<float>(j * step)) {
        if (t < a) continue;
        ++stats.steps;
        const float f = ray.value(t, active);
        if (f >= 0.0f)
          return have_prev ? hit_between(t_prev, f_prev, t, f, 0.0f /* unused: bisected */) : hit_at(t);
        have_prev = true;
        prev_known = true;
        t_prev = t;
        f_prev = f;
        if (stats.steps > step_limit) return false;
      }
      a = b;
      continue;
    }

    // Lipschitz: segment tracing over [a, b] with the spans active there. Where
    // the kernel bound proves the point outside (G(0) < threshold) and gives a
    // useful step, f is not evaluated; otherwise f is, and the longer of the
    // kernel step and the local bounds' step is taken.
    float t = a;
    float window = b - a;
    bool lipschitz_phase = false;
    bool probed = false;  // f at t is f_probe, scratch.probe_found its contributions
    float f_probe = 0.0f;
    while (t < b) {
      float pa[3], pb[3];
      ray.at(t, pa);
      // The smallest step: a fraction of the hit tolerance, so a forced step can only
      // skip a sliver thinner than that.
      const float eps = 0.125f * settings.tolerance * std::max(t, 1e-3f);
      float bound0 = INFINITY, shape = 0.0f;
      // Once the kernel bound has failed to give a useful step and the last step was
      // Lipschitz-limited, the ray is closing on a surface: the bound would fail
      // again, so the march goes straight to the Lipschitz step.
      const bool reach_here = capsules && !lipschitz_phase;  // scratch.reach holds the lines at t
      if (reach_here) {
        kernel_reach(*capsules, active, pa, dir, scratch.reach);
        // past the exits up to the next entry (or the last exit)
        float past = b;
        if (next < pending.size()) {
          past = pending[next].t_enter;
        } else {
          for (const float x : active_exit) past = std::max(past, x);
        }
        shape = kernel_solve(field, scratch.reach, b - t, past - t, scratch.reaching, bound0);
      }
      const bool proved_outside = bound0 < field.threshold();
      bool known = false;
      float f = 0.0f;
      // A short step is worth an evaluation (for the Lipschitz step) unless it
      // already reaches the end of the sub-interval.
      if (probed || !proved_outside || (shape <= 8.0f * eps && shape < b - t)) {
        if (probed) {
          f = f_probe;  // the probe's evaluation at t
          std::swap(scratch.found, scratch.probe_found);
          std::swap(scratch.lower, scratch.probe_lower);
        } else {
          f = evaluate(pa, scratch.found, scratch.lower);
        }
        probed = false;
        known = true;
        if (f >= 0.0f) {
          if (!have_prev) return hit_at(t);
          if (!prev_known) {
            spans_over(hits, t_prev, t_prev, bracket);
            f_prev = ray.value(t_prev, bracket);
          }
          return hit_between(t_prev, f_prev, t, f, settings.tolerance * std::max(t, 1e-3f));
        }
      }
      float next;
      lipschitz_phase = false;
      if (shape >= b - t) {
        next = std::max(b, t + shape);  // past b: the sweep below takes the exits stepped over
      } else if (shape > 8.0f * eps) {
        next = t + shape;
      } else {
        // Closing on a surface: f's local bounds give a safe step; where f's slope
        // along the ray at t puts the crossing within the hit tolerance, the
        // second-order bounds may already enclose it that closely, else a probe
        // just past it (see the header).
        const float hit_tol = settings.tolerance * std::max(t, 1e-3f);
        window = std::min(window, b - t);
        double grad[3] = {0.0, 0.0, 0.0}, along = 0.0, grad_len = 0.0;
        if (known) gradient(pa, scratch.found, grad, along, grad_len);
        ray.at(t + window, pb);
        float curvature = INFINITY, kink = 0.0f;
        const float lip =
            capsules ? local_lipschitz(field, *capsules, active, scratch.found, scratch.lower, pa, dir,
                                       window, curvature, kink, reach_here ? &scratch.reach : nullptr)
                     : field.lipschitz(pa, pb, active.data(), active.size());
        ++stats.lipschitz;
        // f' = grad f . d at a point of the window is known to within this (its
        // rounding, and the kinks of f' the window holds).
        const auto slope_slack = [kink](double grad_len) { return 1e-6 * grad_len + 1e-9 + kink; };
        float safe = lip > 0.0f ? -f / lip : b - t;
        // Second order: on the window f' = grad f . d (widened a little against
        // rounding and by the kinks) and M bound f(t + s) between f + f' s - M s^2 / 2
        // and f + f' s + M s^2 / 2. The upper one's first root `root` is a safe step;
        // the first crossing lies before the lower one's first root `reached`.
        double root = -1.0, reached = INFINITY;  // -1: no second-order bound here
        if (known && curvature < INFINITY) {
          const double slack = slope_slack(grad_len);
          const double slope_hi = along + slack, slope_lo = along - slack;
          const double q = -static_cast<double>(f) * (1.0 - 1e-6);
          root = 2.0 * q / (slope_hi + std::sqrt(slope_hi * slope_hi + 2.0 * curvature * q));
          safe = std::max(safe, static_cast<float>(std::min(root, static_cast<double>(window))));
          reached = lower_root(f, slope_lo, curvature);
          if (reached <= window) {
            // Within the tolerance of t: t is the hit, with this evaluation's normal.
            if (reached <= hit_tol) return hit_evaluated(field, t, scratch.found, grad, dir, out);
            // Within the tolerance of the safe step: the hit between, evaluated there.
            if (reached - root <= hit_tol) {
              const double newton = std::clamp(-static_cast<double>(f) / along, root, reached);
              ++stats.steps;
              return hit_at(t + static_cast<float>(newton));
            }
          }
        }
        float probe = 0.0f;
        bool probe_proven = false;  // the second-order bound at the probe proved [t + root, probe] outside
        bool probed_newton = false;
        const double reach = known ? -f / along : INFINITY;  // first-order distance to the crossing
        if (root >= 0.0 && along > 0.0) {
          // A probe at the first-order estimate of the crossing, no nearer than the
          // safe step and no farther than the tolerance past it (nor than `reached`).
          const float h =
              static_cast<float>(std::min(std::min(std::max(reach, root), root + hit_tol), reached));
          if (h > 0.0f && h <= window && t + h < b) {
            probed_newton = true;
            float pp[3];
            ray.at(t + h, pp);
            ++stats.steps;
            const float fp = evaluate(pp, scratch.probe_found, scratch.probe_lower);
            double gp[3] = {0.0, 0.0, 0.0}, along_p, len_p;
            gradient(pp, scratch.probe_found, gp, along_p, len_p);
            // Inside: the first crossing lies in [t + root, t + h], within the tolerance.
            if (fp >= 0.0f) return hit_evaluated(field, t + h, scratch.probe_found, gp, dir, out);
            // Outside: M and the kinks hold on the window, so back from the probe f stays
            // below fp - f'_p u + M u^2 / 2 (f'_p narrowed as above), convex in u; where
            // that is below 0 at u = h - root, [t + root, t + h] is outside too.
            const double slope_p = along_p - slope_slack(len_p), u = h - root;
            if (static_cast<double>(fp) * (1.0 - 1e-6) - slope_p * u + 0.5 * curvature * u * u < 0.0) {
              const double reached_p = lower_root(fp, slope_p, curvature);
              if (reached_p <= hit_tol && h + reached_p <= window)
                return hit_evaluated(field, t + h, scratch.probe_found, gp, dir, out);
              probe = h;
              f_probe = fp;
              probe_proven = true;
            }
          }
        }
        if (!probed_newton && known && along > 0.0 && reach < hit_tol) {
          // No second-order probe: one just past the first-order estimate.
          const float h = std::min(hit_tol, std::max(static_cast<float>(1.5 * reach), 2.0f * eps));
          if (t + h < b) {
            float pp[3];
            ray.at(t + h, pp);
            ++stats.steps;
            const float fp = evaluate(pp, scratch.probe_found, scratch.probe_lower);
            if (fp >= 0.0f) {
              // The first crossing lies in [t, t + h], within the tolerance.
              double gp[3] = {0.0, 0.0, 0.0}, along_p, len_p;
              gradient(pp, scratch.probe_found, gp, along_p, len_p);
              return hit_evaluated(field, t + h, scratch.probe_found, gp, dir, out);
            }
            probe = h;
            f_probe = fp;
          }
        }
        if (probe > 0.0f) {
          // The probe, outside, is kept where its second-order bound proved the gap back
          // to t + root outside, or its Lipschitz ball covers the gap [t + safe, t + probe]
          // (L holds on the window); else it was wasted.
          if (probe_proven || (probe <= window && -f_probe >= lip * (probe - safe))) {
            probed = true;
            next = t + probe;
          } else {
            next = t + std::max(std::max(safe, shape), eps);
          }
          lipschitz_phase = true;
          window = std::max(2.0f * std::max(safe, shape), 2.0f * eps);
        } else if (safe >= window) {
          next = t + std::max(window, shape);
          window *= 2.0f;
        } else {
          next = t + std::max(std::max(safe, shape), eps);
          lipschitz_phase = known;
          window = std::max(2.0f * std::max(safe, shape), 2.0f * eps);
        }
      }
      have_prev = true;
      prev_known = known;
      t_prev = t;
      f_prev = f;
      t = shape >= b - t ? next : std::min(next, b);  // only the kernel step goes past b
      ++stats.steps;
      if (stats.steps > step_limit) return false;
    }
    a = t;
  }
}

}  // namespace celhair::render
