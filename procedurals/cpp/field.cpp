#include "procedurals/cpp/field.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "procedurals/cpp/kernel.hpp"

namespace celhair {

BlobbyField::BlobbyField(const float* points, const int* counts, size_t n_curves, const float* radius,
                         const float* weight, float threshold, SplineKind spline, FieldOptions options)
    : n_curves_(n_curves), threshold_(threshold), options_(options) {
  if (!std::isfinite(threshold)) throw std::invalid_argument("threshold is not finite");
  spans_ = build_spans(points, counts, n_curves, radius, weight, spline);
  std::vector<float> boxes(6 * spans_.size());
  for (size_t i = 0; i < spans_.size(); ++i) {
    const Span& s = spans_[i];
    for (int k = 0; k < 3; ++k) {
      // Round outwards so the float box still holds the double one.
      boxes[6 * i + k] = std::nextafter(static_cast<float>(s.lo[k] - s.r_max), -INFINITY);
      boxes[6 * i + 3 + k] = std::nextafter(static_cast<float>(s.hi[k] + s.r_max), INFINITY);
    }
  }
  boxes_ = std::make_unique<SpanBoxScene>(boxes.data(), spans_.size());
}

ClosestPoint BlobbyField::closest(uint32_t span, const double p[3]) const {
  return options_.distance == DistanceMethod::Exact ? closest_point_exact(spans_[span], p)
                                                    : closest_point_paper(spans_[span], p);
}

Contribution BlobbyField::from_closest(uint32_t span, const ClosestPoint& cp) const {
  const Span& s = spans_[span];
  Contribution c;
  c.span = span;
  c.t = cp.t;
  c.distance = cp.distance;
  c.radius = std::max(s.value(3, cp.t), 1e-4 * s.r_max);
  c.weight = s.value(4, cp.t);
  c.value = density(c.distance / c.radius) * c.weight;
  return c;
}

bool BlobbyField::curve_closest(const double p[3], const uint32_t* spans, size_t first, size_t last,
                                Contribution& out) const {
  double best = std::numeric_limits<double>::infinity();
  uint32_t best_span = 0;
  ClosestPoint best_cp{};
  auto visit = [&](uint32_t e) {
    const ClosestPoint cp = closest(e, p);
    if (cp.distance < best) {
      best = cp.distance;
      best_span = e;
      best_cp = cp;
    }
  };
  // 1. Candidates that can reach p.
  for (size_t i = first; i < last; ++i) {
    const uint32_t e = spans[i];
    const double lb = box_distance(spans_[e], p);
    if (lb < spans_[e].r_max && lb < best) visit(e);
  }
  if (!(best < std::numeric_limits<double>::infinity())) return false;
  Contribution c = from_closest(best_span, best_cp);
  // If the best reaching span does not reach p at its closest point, the curve's
  // closest point (reaching or not) gives 0 too.
  if (!(c.distance < c.radius)) return false;
  // 2. Any other span of the curve that might be closer still.
  const Span& head = spans_[spans[first]];
  size_t cand = first;
  for (uint32_t e = head.first_span; e < head.first_span + head.span_count; ++e) {
    while (cand < last && spans[cand] < e) ++cand;
    const bool listed = cand < last && spans[cand] == e;
    const double lb = box_distance(spans_[e], p);
    if (lb >= best) continue;
    if (listed && lb < spans_[e].r_max) continue;  // already visited in step 1
    visit(e);
  }
  if (best_span != c.span) c = from_closest(best_span, best_cp);
  if (!(c.distance < c.radius)) return false;
  out = c;
  return true;
}

void BlobbyField::contributions(const double p[3], const uint32_t* spans, size_t n_spans,
                                std::vector<Contribution>& out) const {
  out.clear();
  if (options_.primitive == Primitive::Span) {
    for (size_t i = 0; i < n_spans; ++i) {
      const uint32_t e = spans[i];
      if (box_distance(spans_[e], p) >= spans_[e].r_max) continue;
      const Contribution c = from_closest(e, closest(e, p));
      if (c.distance < c.radius) out.push_back(c);
    }
    return;
  }
  size_t i = 0;
  while (i < n_spans) {
    const uint32_t curve = spans_[spans[i]].curve;
    size_t j = i + 1;
    while (j < n_spans && spans_[spans[j]].curve == curve) ++j;
    Contribution c;
    if (curve_closest(p, spans, i, j, c)) out.push_back(c);
    i = j;
  }
}

void BlobbyField::add_gradient(const double p[3], const Contribution& c, double grad[3]) const {
  const Span& s = spans_[c.span];
  const double t = c.t;
  double e[3], d1[3], d2[3];
  for (int k = 0; k < 3; ++k) {
    e[k] = p[k] - s.value(k, t);
    d1[k] = s.deriv(k, t);
    d2[k] = s.deriv2(k, t);
  }
  const double x = c.distance / c.radius;
  const double kv = density(x);
  const double ks = density_slope(x);
  // grad t* (zero at a clamped end of the span).
  double gt[3] = {0.0, 0.0, 0.0};
  if (t > 0.0 && t < 1.0) {
    const double den = (d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]) - (e[0] * d2[0] + e[1] * d2[1] + e[2] * d2[2]);
    if (den > 0.0)
      for (int k = 0; k < 3; ++k) gt[k] = d1[k] / den;
  }
  const bool floored = s.value(3, t) < c.radius;
  const double dr = floored ? 0.0 : s.deriv(3, t);
  const double dw = s.deriv(4, t);
  const double inv_d = c.distance > 0.0 ? 1.0 / c.distance : 0.0;
  for (int k = 0; k < 3; ++k) {
    const double grad_x = e[k] * inv_d / c.radius - c.distance * dr * gt[k] / (c.radius * c.radius);
    grad[k] += c.weight * ks * grad_x + dw * kv * gt[k];
  }
}

float BlobbyField::value(const float p[3], const uint32_t* spans, size_t n_spans) const {
  const double q[3] = {p[0], p[1], p[2]};
  thread_local std::vector<Contribution> found;
  contributions(q, spans, n_spans, found);
  double f = -static_cast<double>(threshold_);
  for (const Contribution& c : found) f += c.value;
  return static_cast<float>(f);
}

float BlobbyField::value_grad(const float p[3], const uint32_t* spans, size_t n_spans, float grad[3]) const {
  const double q[3] = {p[0], p[1], p[2]};
  thread_local std::vector<Contribution> found;
  contributions(q, spans, n_spans, found);
  double f = -static_cast<double>(threshold_);
  double g[3] = {0.0, 0.0, 0.0};
  for (const Contribution& c : found) {
    f += c.value;
    add_gradient(q, c, g);
  }
  for (int k = 0; k < 3; ++k) grad[k] = static_cast<float>(g[k]);
  return static_cast<float>(f);
}

float BlobbyField::lipschitz(const float a[3], const float b[3], const uint32_t* spans, size_t n_spans) const {
  double seg_lo[3], seg_hi[3];
  for (int k = 0; k < 3; ++k) {
    seg_lo[k] = std::min(a[k], b[k]);
    seg_hi[k] = std::max(a[k], b[k]);
  }
  double total = 0.0;
  double curve_max = 0.0;
  uint32_t curve = std::numeric_limits<uint32_t>::max();
  for (size_t i = 0; i < n_spans; ++i) {
    const Span& s = spans_[spans[i]];
    // Distance interval from the segment to the span: a lower bound from the boxes,
    // an upper bound from three points of the span (distance to a fixed point is
    // convex along the segment, so its maximum is at an end).
    double lo2 = 0.0;
    for (int k = 0; k < 3; ++k) {
      const double gap = std::max(std::max(s.lo[k] - seg_hi[k], 0.0), seg_lo[k] - s.hi[k]);
      lo2 += gap * gap;
    }
    const double d_lo = std::sqrt(lo2);
    const double x_lo = d_lo / s.r_max;
    if (x_lo >= 1.0) continue;
    double d_hi = std::numeric_limits<double>::infinity();
    for (double t : {0.0, 0.5, 1.0}) {
      double da = 0.0, db = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double v = s.value(k, t);
        da += (a[k] - v) * (a[k] - v);
        db += (b[k] - v) * (b[k] - v);
      }
      d_hi = std::min(d_hi, std::sqrt(std::max(da, db)));
    }
    const double x_hi = d_hi / s.r_min;
    const double slope = density_max_slope(x_lo, x_hi);
    const double d_eff = std::min(d_hi, s.r_max);
    const double l = slope * s.w_abs_max * (1.0 / s.r_min + d_eff * s.r_slope_max * s.t_grad_max / (s.r_min * s.r_min)) +
                     s.w_slope_max * density(x_lo) * s.t_grad_max;
    if (options_.primitive == Primitive::Span) {
      total += l;
    } else {
      if (s.curve != curve) {
        total += curve_max;
        curve_max = 0.0;
        curve = s.curve;
      }
      curve_max = std::max(curve_max, l);
    }
  }
  total += curve_max;
  // Round up so float rounding of the bound never makes it too small.
  if (total == 0.0) return 0.0f;
  return std::nextafter(static_cast<float>(total * (1.0 + 1e-6)), INFINITY);
}

uint32_t BlobbyField::dominant_curve(const float p[3], const uint32_t* spans, size_t n_spans) const {
  const double q[3] = {p[0], p[1], p[2]};
  thread_local std::vector<Contribution> found;
  contributions(q, spans, n_spans, found);
  uint32_t best = std::numeric_limits<uint32_t>::max();
  double best_value = 0.0;
  for (const Contribution& c : found) {
    if (c.value > best_value) {
      best_value = c.value;
      best = spans_[c.span].curve;
    }
  }
  return best;
}

float BlobbyField::eval_point(const float p[3], std::vector<uint32_t>& scratch, float* grad) const {
  boxes_->query_point(p, scratch);
  if (grad) return value_grad(p, scratch.data(), scratch.size(), grad);
  return value(p, scratch.data(), scratch.size());
}

}  // namespace celhair
