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

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "celhair/cpp/parallel.hpp"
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
  // The span's Bezier split at u = j / kPieces into kPieces pieces (de Casteljau):
  // piece j lies within piece_hull[j] of its own chord, about 1 / kPieces^2 of the
  // span's hull, so the pieces bound the distance to a curved span far more tightly
  // than its one chord less its hull (the kernel step and the local Lipschitz bound
  // use them; see span_lower_bounds_along). Component k of piece j's chord start and
  // unit direction is piece_start[k][j], piece_axis[k][j] (four lanes of one SSE
  // register each).
  static constexpr int kPieces = 4;
  alignas(16) float piece_start[3][kPieces];
  alignas(16) float piece_axis[3][kPieces];
  alignas(16) float piece_length[kPieces];
  alignas(16) float piece_hull[kPieces];
  float a[3];          // chord start
  float axis[3];       // unit chord direction (zero for a point span)
  float length;        // chord length
  float radius;        // R = hull + r_max (grown a little)
  float hull;          // h: the curve is within h of the chord
  float r_max;         // the span's largest radius
  float w_max;         // the span's largest |weight|
  float kernel_inv_r;  // (1 / r_max) * (1 - 1e-6) in float: the kernel step's 1 / r_max, rounded down
  float lo[3], hi[3];  // control-point box (not grown)
  uint32_t curve;
  // The local bounds' per-span factors (marcher.cpp, local_lipschitz), from the
  // Span's: 1 / r_min, 1 / r_max; the Lipschitz bound's w_abs_max / r_min,
  // w_abs_max r_slope_max t_grad_max / r_min^2 (times the distance) and
  // w_slope_max t_grad_max; the second-order bound's x', the part of x'' past
  // D'' / r, w', w'' and the floor of |D''|, with the distance at its largest
  // (r_max); second_order as the Span's.
  double inv_r_min, inv_r_max, lip_slope, lip_radius, lip_weight;
  double x1, x2_rest, w1, w2, d2_floor;
  bool second_order;
};

// Fills the capsule's local-bound factors from its span (see Capsule).
inline void set_bound_factors(const Span& s, Capsule& cap) {
  const double inv_r = 1.0 / s.r_min, tg = s.t_grad_max, far = s.r_max;
  cap.inv_r_min = inv_r;
  cap.inv_r_max = s.r_max > 0.0 ? 1.0 / s.r_max : INFINITY;
  cap.lip_slope = s.w_abs_max * inv_r;
  cap.lip_radius = s.w_abs_max * s.r_slope_max * tg * inv_r * inv_r;
  cap.lip_weight = s.w_slope_max * tg;
  cap.second_order = s.second_order;
  const double t2 =
      tg > 0.0
          ? tg * (2.0 * s.accel_max + (3.0 * s.speed_max * s.accel_max + far * s.jerk) * tg) * s.inv_a_max
          : 0.0;
  const double r1 = s.r_slope_max * tg, r2 = s.r_curv_max * tg * tg + s.r_slope_max * t2;
  cap.w1 = s.w_slope_max * tg;
  cap.w2 = s.w_curv_max * tg * tg + s.w_slope_max * t2;
  cap.x1 = inv_r + far * r1 * inv_r * inv_r;
  cap.x2_rest = inv_r * inv_r * (2.0 * r1 + far * r2 + 2.0 * far * r1 * r1 * inv_r);
  cap.d2_floor = s.accel_max * s.inv_a_max;
}

#if defined(__SSE2__)
// span_lower_bounds_along's lb and slope, the four pieces in one register each.
inline void span_lower_bounds_sse(const Capsule& c, const float p[3], const float d[3], __m128& lb,
                                  __m128& slope) {
  static_assert(Capsule::kPieces == 4, "four pieces, one SSE register");
  __m128 w[3], along = _mm_setzero_ps();
  for (int k = 0; k < 3; ++k) {
    w[k] = _mm_sub_ps(_mm_set1_ps(p[k]), _mm_load_ps(c.piece_start[k]));
    along = _mm_add_ps(along, _mm_mul_ps(w[k], _mm_load_ps(c.piece_axis[k])));
  }
  along = _mm_min_ps(_mm_max_ps(along, _mm_setzero_ps()), _mm_load_ps(c.piece_length));
  __m128 chord2 = _mm_setzero_ps(), chord_d = _mm_setzero_ps();
  for (int k = 0; k < 3; ++k) {
    const __m128 q = _mm_sub_ps(w[k], _mm_mul_ps(along, _mm_load_ps(c.piece_axis[k])));
    chord2 = _mm_add_ps(chord2, _mm_mul_ps(q, q));
    chord_d = _mm_add_ps(chord_d, _mm_mul_ps(q, _mm_set1_ps(d[k])));
  }
  const __m128 chord = _mm_sqrt_ps(chord2);
  // slope = chord_d / chord where chord > 1e-12, else -1 (p on the chord: any way out)
  const __m128 has = _mm_cmpgt_ps(chord, _mm_set1_ps(1e-12f));
  const __m128 g = _mm_or_ps(_mm_and_ps(has, _mm_div_ps(chord_d, _mm_max_ps(chord, _mm_set1_ps(1e-12f)))),
                             _mm_andnot_ps(has, _mm_set1_ps(-1.0f)));
  const __m128 clamped = _mm_min_ps(_mm_max_ps(g, _mm_set1_ps(-1.0f)), _mm_set1_ps(1.0f));
  slope = _mm_sub_ps(clamped, _mm_set1_ps(1e-4f));
  const __m128 value = _mm_sub_ps(chord, _mm_load_ps(c.piece_hull));
  lb = _mm_sub_ps(_mm_mul_ps(value, _mm_set1_ps(1.0f - 1e-5f)), _mm_set1_ps(1e-7f));
}
#endif

// Lower bounds lb[j] of the distance from p = o + t d (d unit) to each piece j of
// the span (its chord's distance less its hull), with their slopes along the ray:
// the distance to a segment is a convex function of t, so lb[j](t + s) >=
// lb[j] + slope[j] s for every s (supporting lines; slopes a little steeper against
// float rounding). The span's distance is at least min_j of them.
inline void span_lower_bounds_along(const Capsule& c, const float p[3], const float d[3], float lb[4],
                                    float slope[4]) {
#if defined(__SSE2__)
  __m128 lb4, slope4;
  span_lower_bounds_sse(c, p, d, lb4, slope4);
  _mm_storeu_ps(lb, lb4);
  _mm_storeu_ps(slope, slope4);
#else
  for (int j = 0; j < 4; ++j) {
    float w[3], along = 0.0f;
    for (int k = 0; k < 3; ++k) {
      w[k] = p[k] - c.piece_start[k][j];
      along += w[k] * c.piece_axis[k][j];
    }
    along = std::min(std::max(along, 0.0f), c.piece_length[j]);
    float chord2 = 0.0f, chord_d = 0.0f;
    for (int k = 0; k < 3; ++k) {
      const float q = w[k] - along * c.piece_axis[k][j];
      chord2 += q * q;
      chord_d += q * d[k];
    }
    const float chord = std::sqrt(chord2);
    const float g = chord > 1e-12f ? chord_d / std::max(chord, 1e-12f) : -1.0f;
    slope[j] = std::min(std::max(g, -1.0f), 1.0f) - 1e-4f;
    lb[j] = (chord - c.piece_hull[j]) * (1.0f - 1e-5f) - 1e-7f;
  }
#endif
}

// The same lines with each slope clamped to at most 0 (a rising line kept level: the
// bound then never grows along the ray), as the marcher's kernel step takes them;
// lb and falling 16-byte aligned.
inline void span_lower_lines_falling(const Capsule& c, const float p[3], const float d[3], float lb[4],
                                     float falling[4]) {
#if defined(__SSE2__)
  __m128 lb4, slope4;
  span_lower_bounds_sse(c, p, d, lb4, slope4);
  _mm_store_ps(lb, lb4);
  _mm_store_ps(falling, _mm_min_ps(slope4, _mm_setzero_ps()));
#else
  float slope[4];
  span_lower_bounds_along(c, p, d, lb, slope);
  for (int j = 0; j < 4; ++j) falling[j] = std::min(slope[j], 0.0f);
#endif
}

// A lower bound of the span's distance over the segment p + s d, 0 <= s <= len:
// the smallest of the pieces' supporting lines at its far end (or near end, where
// a line rises).
inline float span_lower_bound_over(const Capsule& c, const float p[3], const float d[3], float len) {
  float lb[4], slope[4];
  span_lower_bounds_along(c, p, d, lb, slope);
  float out = INFINITY;
  for (int j = 0; j < 4; ++j) out = std::min(out, lb[j] + std::min(slope[j], 0.0f) * len);
  return out;
}

// Splits the span's Bezier at [u0, u1] (blossoms b(u0,u0,u0) .. b(u1,u1,u1)) into
// piece j of the capsule, in double, rounded outwards to float.
inline void set_capsule_piece(const Span& s, int j, Capsule& cap) {
  const double u0 = static_cast<double>(j) / Capsule::kPieces,
               u1 = static_cast<double>(j + 1) / Capsule::kPieces;
  const double blossom[4][3] = {{u0, u0, u0}, {u0, u0, u1}, {u0, u1, u1}, {u1, u1, u1}};
  double q[4][3];
  for (int m = 0; m < 4; ++m) {
    for (int k = 0; k < 3; ++k) {
      double v[4] = {s.bez[k][0], s.bez[k][1], s.bez[k][2], s.bez[k][3]};
      for (int level = 0; level < 3; ++level) {
        const double u = blossom[m][level];
        for (int i = 0; i < 3 - level; ++i) v[i] = (1.0 - u) * v[i] + u * v[i + 1];
      }
      q[m][k] = v[0];
    }
  }
  double axis[3], len2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    axis[k] = q[3][k] - q[0][k];
    len2 += axis[k] * axis[k];
  }
  const double len = std::sqrt(len2);
  for (int k = 0; k < 3; ++k) axis[k] = len > 0.0 ? axis[k] / len : 0.0;
  // The piece lies in its control points' hull; the farthest of them from the chord
  // bounds its distance to it (distance to a segment is convex).
  double hull = 0.0;
  for (int m = 1; m <= 2; ++m) {
    double w[3], along = 0.0;
    for (int k = 0; k < 3; ++k) {
      w[k] = q[m][k] - q[0][k];
      along += w[k] * axis[k];
    }
    along = std::clamp(along, 0.0, len);
    double d2 = 0.0;
    for (int k = 0; k < 3; ++k) d2 += (w[k] - along * axis[k]) * (w[k] - along * axis[k]);
    hull = std::max(hull, std::sqrt(d2));
  }
  for (int k = 0; k < 3; ++k) {
    cap.piece_start[k][j] = static_cast<float>(q[0][k]);
    cap.piece_axis[k][j] = static_cast<float>(axis[k]);
  }
  cap.piece_length[j] = static_cast<float>(len);
  // The float start, axis and length move the chord by a few float ulps of the
  // coordinates: grown by 1e-6 (absolute, coordinates of order 1) and 1e-5 relative.
  cap.piece_hull[j] =
      static_cast<float>(hull * (1.0 + 1e-5) +
                         1e-6 * (1.0 + std::fabs(q[0][0]) + std::fabs(q[0][1]) + std::fabs(q[0][2]) + len));
}

// The capsule of one span (see Capsule).
inline void set_capsule(const Span& s, Capsule& cap) {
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
  for (int k = 0; k < 3; ++k) {
    cap.a[k] = static_cast<float>(a[k]);
    cap.axis[k] = len > 0.0 ? static_cast<float>(u[k] / len) : 0.0f;
  }
  cap.length = static_cast<float>(len);
  cap.hull = static_cast<float>(hull * (1.0 + 1e-5) + 1e-7);
  cap.r_max = static_cast<float>(s.r_max * (1.0 + 1e-6));
  cap.w_max = static_cast<float>(s.w_abs_max * (1.0 + 1e-6));
  cap.kernel_inv_r = (1.0f / cap.r_max) * (1.0f - 1e-6f);
  for (int k = 0; k < 3; ++k) {  // round outwards
    cap.lo[k] = std::nextafter(static_cast<float>(s.lo[k]), -INFINITY);
    cap.hi[k] = std::nextafter(static_cast<float>(s.hi[k]), INFINITY);
  }
  cap.curve = s.curve;
  for (int j = 0; j < Capsule::kPieces; ++j) set_capsule_piece(s, j, cap);
  set_bound_factors(s, cap);
  // Grow a little so float rounding never makes the capsule too small.
  cap.radius = static_cast<float>((hull + s.r_max) * (1.0 + 1e-5) + 1e-7);
}

// One capsule per span, on `threads` threads (0: every available CPU).
inline std::vector<Capsule> span_capsules(const BlobbyField& field, int threads = 0) {
  std::vector<Capsule> out(field.span_count());
  parallel_for(out.size(), threads, 512, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) set_capsule(field.span(static_cast<uint32_t>(i)), out[i]);
  });
  return out;
}

// Three quarters of the mean capsule diameter: the length of ray whose boxes the
// renderer gathers at a time (doubling while no surface is found), since most
// rays stop within a tube of their first box. Measured on the benchmark's full
// head (960x540): twice the diameter gathered 15.5 boxes per chunk; this gathers
// 1.8x fewer boxes for 1.25x more chunks, 6 % less time. Rounded down to a quarter
// octave (2^(k/4)), so that an edit moving or resizing a few skeletons keeps it, and
// with it the march of every ray that does not reach the edit (render/rerender.py).
inline float march_chunk(const std::vector<Capsule>& caps) {
  double sum = 0.0;
  for (const Capsule& c : caps) sum += c.radius;
  if (caps.empty() || !(sum > 0.0)) return 0.0f;
  return static_cast<float>(std::exp2(std::floor(4.0 * std::log2(1.5 * sum / caps.size())) / 4.0));
}

// Clips [t0, t1] of ray o + t d (d unit) to the capsule's capped cylinder;
// false when nothing is left.
inline bool clip_capsule(const Capsule& c, const float o[3], const float d[3], float& t0, float& t1) {
  const float* a = c.a;
  const float* axis = c.axis;
  const float length = c.length, r = c.radius;
  float w[3];
  for (int k = 0; k < 3; ++k) w[k] = o[k] - a[k];
  const float du = d[0] * axis[0] + d[1] * axis[1] + d[2] * axis[2];
  const float wu = w[0] * axis[0] + w[1] * axis[1] + w[2] * axis[2];
  // Slab along the axis: -R <= (p - a).u <= length + R.
  if (std::fabs(du) > 1e-12f) {
    float ta = (-r - wu) / du, tb = (length + r - wu) / du;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  } else if (wu < -r || wu > length + r) {
    return false;
  }
  // Infinite cylinder: |w_perp + t d_perp|^2 <= R^2.
  float dp[3], wp[3];
  for (int k = 0; k < 3; ++k) {
    dp[k] = d[k] - du * axis[k];
    wp[k] = w[k] - wu * axis[k];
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
