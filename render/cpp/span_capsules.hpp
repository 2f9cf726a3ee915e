// Span capsules: a tighter per-ray interval than a span's box. A span's curve lies
// in the convex hull of its Bezier control points v0..v3, so within distance
// h = max(d(v1, [v0 v3]), d(v2, [v0 v3])) of the chord [v0 v3]; its kernel reaches
// at most r_max further. Every point the span's density reaches is therefore in
// the capped cylinder around the chord of radius R = h + r_max, extended by R past
// both ends. Clipping a ray's box interval with that cylinder drops boxes the ray
// crosses only in a corner (most boxes of slanted spans) and shortens the rest,
// so fewer spans are active at each step and the empty stretches are skipped.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "procedurals/cpp/field.hpp"
#include "procedurals/cpp/kernel.hpp"
#include "procedurals/cpp/span_boxes.hpp"

namespace celhair::render {

// The field the renderer marches is procedurals' (the one door from skeletons to it).
using procedurals::BlobbyField;
using procedurals::Box;
using procedurals::BoxHit;
using procedurals::Contribution;
using procedurals::density;
using procedurals::Primitive;
using procedurals::Span;
using procedurals::SpanBoxScene;

struct Capsule {
  float a[3];          // chord start
  float axis[3];       // unit chord direction (zero for a point span)
  float length;        // chord length
  float radius;        // R = hull + r_max (grown a little)
  float hull;          // h: the curve is within h of the chord
  float r_max;         // the span's largest radius
  float w_max;         // the span's largest |weight|
  float lo[3], hi[3];  // control-point box (not grown)
  uint32_t curve;
};

// A lower bound of the distance from p to the span's curve: the larger of the
// distance to its control-point box and the distance to its chord less the hull.
inline float span_distance_lower_bound(const Capsule& c, const float p[3]) {
  float box2 = 0.0f, w[3], along = 0.0f;
  for (int k = 0; k < 3; ++k) {
    const float gap = std::max(std::max(c.lo[k] - p[k], 0.0f), p[k] - c.hi[k]);
    box2 += gap * gap;
    w[k] = p[k] - c.a[k];
    along += w[k] * c.axis[k];
  }
  along = std::clamp(along, 0.0f, c.length);
  float chord2 = 0.0f;
  for (int k = 0; k < 3; ++k) {
    const float q = w[k] - along * c.axis[k];
    chord2 += q * q;
  }
  // Shrink a little against float rounding (a lower bound must never be too large).
  return std::max(std::sqrt(box2), std::sqrt(chord2) - c.hull) * (1.0f - 1e-5f) - 1e-7f;
}

// span_distance_lower_bound at p = o + t d (d unit) with its slope along the ray:
// both the distance to the control-point box and the distance to the chord
// segment are convex functions of t (distances to convex sets), and so is their
// maximum, so lb(t + s) >= lb(t) + slope * s for every s (a supporting line; the
// slope is made a little steeper against float rounding). Near a tube that the
// ray runs along, the slope is close to 0, so the bound stays high over a long
// stretch where the plain lower bound minus s would not.
inline float span_distance_lower_bound_along(const Capsule& c, const float p[3], const float d[3],
                                             float& slope) {
  float box2 = 0.0f, gap_d = 0.0f, w[3], along = 0.0f;
  for (int k = 0; k < 3; ++k) {
    const float gap =
        c.lo[k] - p[k] > 0.0f ? p[k] - c.lo[k] : (p[k] - c.hi[k] > 0.0f ? p[k] - c.hi[k] : 0.0f);
    box2 += gap * gap;
    gap_d += gap * d[k];  // gap points from the box to p
    w[k] = p[k] - c.a[k];
    along += w[k] * c.axis[k];
  }
  along = std::clamp(along, 0.0f, c.length);
  float chord2 = 0.0f, chord_d = 0.0f;
  for (int k = 0; k < 3; ++k) {
    const float q = w[k] - along * c.axis[k];  // from the nearest chord point to p
    chord2 += q * q;
    chord_d += q * d[k];
  }
  const float box = std::sqrt(box2), chord = std::sqrt(chord2);
  float value, g;
  if (box >= chord - c.hull) {
    value = box;
    g = box > 1e-12f ? gap_d / box : 0.0f;
  } else {
    value = chord - c.hull;
    g = chord > 1e-12f ? chord_d / chord : -1.0f;
  }
  slope = std::clamp(g, -1.0f, 1.0f) - 1e-4f;
  return value * (1.0f - 1e-5f) - 1e-7f;
}

inline std::vector<Capsule> span_capsules(const BlobbyField& field) {
  std::vector<Capsule> out(field.span_count());
  for (size_t i = 0; i < out.size(); ++i) {
    const Span& s = field.span(static_cast<uint32_t>(i));
    double a[3], b[3], u[3], len2 = 0.0;
    for (int k = 0; k < 3; ++k) {
      a[k] = s.bez[k][0];
      b[k] = s.bez[k][3];
      u[k] = b[k] - a[k];
      len2 += u[k] * u[k];
    }
    const double len = std::sqrt(len2);
    double hull = 0.0;
    for (int c = 1; c <= 2; ++c) {
      double w[3], along = 0.0;
      for (int k = 0; k < 3; ++k) {
        w[k] = s.bez[k][c] - a[k];
        along += len > 0.0 ? w[k] * u[k] / len : 0.0;
      }
      along = std::clamp(along, 0.0, len);
      double d2 = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double q = w[k] - (len > 0.0 ? along * u[k] / len : 0.0);
        d2 += q * q;
      }
      hull = std::max(hull, std::sqrt(d2));
    }
    Capsule& cap = out[i];
    for (int k = 0; k < 3; ++k) {
      cap.a[k] = static_cast<float>(a[k]);
      cap.axis[k] = len > 0.0 ? static_cast<float>(u[k] / len) : 0.0f;
    }
    cap.length = static_cast<float>(len);
    cap.hull = static_cast<float>(hull * (1.0 + 1e-5) + 1e-7);
    cap.r_max = static_cast<float>(s.r_max * (1.0 + 1e-6));
    cap.w_max = static_cast<float>(s.w_abs_max * (1.0 + 1e-6));
    for (int k = 0; k < 3; ++k) {  // round outwards
      cap.lo[k] = std::nextafter(static_cast<float>(s.lo[k]), -INFINITY);
      cap.hi[k] = std::nextafter(static_cast<float>(s.hi[k]), INFINITY);
    }
    cap.curve = s.curve;
    // Grow a little so float rounding never makes the capsule too small.
    cap.radius = static_cast<float>((hull + s.r_max) * (1.0 + 1e-5) + 1e-7);
  }
  return out;
}

// Twice the mean capsule diameter: the length of ray whose boxes the renderer
// gathers at a time (doubling while no surface is found), since most rays stop
// within a tube or two of their first box.
inline float march_chunk(const std::vector<Capsule>& caps) {
  double sum = 0.0;
  for (const Capsule& c : caps) sum += c.radius;
  return caps.empty() ? 0.0f : static_cast<float>(4.0 * sum / caps.size());
}

// Clips [t0, t1] of ray o + t d (d unit) to the capsule's capped cylinder;
// false when nothing is left.
inline bool clip_capsule(const Capsule& c, const float o[3], const float d[3], float& t0, float& t1) {
  float w[3];
  for (int k = 0; k < 3; ++k) w[k] = o[k] - c.a[k];
  const float du = d[0] * c.axis[0] + d[1] * c.axis[1] + d[2] * c.axis[2];
  const float wu = w[0] * c.axis[0] + w[1] * c.axis[1] + w[2] * c.axis[2];
  const float r = c.radius;
  // Slab along the axis: -R <= (p - a).u <= length + R.
  if (std::fabs(du) > 1e-12f) {
    float ta = (-r - wu) / du, tb = (c.length + r - wu) / du;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  } else if (wu < -r || wu > c.length + r) {
    return false;
  }
  // Infinite cylinder: |w_perp + t d_perp|^2 <= R^2.
  float dp[3], wp[3];
  for (int k = 0; k < 3; ++k) {
    dp[k] = d[k] - du * c.axis[k];
    wp[k] = w[k] - wu * c.axis[k];
  }
  const float A = dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2];
  const float B = wp[0] * dp[0] + wp[1] * dp[1] + wp[2] * dp[2];
  const float C = wp[0] * wp[0] + wp[1] * wp[1] + wp[2] * wp[2] - r * r;
  if (A < 1e-12f) return C <= 0.0f;
  const float disc = B * B - A * C;
  if (disc < 0.0f) return false;
  const float root = std::sqrt(disc);
  const float pad = 1e-6f * (std::fabs(t0) + std::fabs(t1) + 1.0f);
  t0 = std::max(t0, (-B - root) / A - pad);
  t1 = std::min(t1, (-B + root) / A + pad);
  return t0 <= t1;
}

}  // namespace celhair::render
