// The packet box query's clip (packet_boxes.cpp), several rays at a time: one body,
// instantiated for SSE2's four lanes (packet_boxes.cpp, the baseline build) and AVX2's
// eight (box_clip_avx2.cpp, built with -mavx2 and run only where the CPU has AVX2), so
// both widths clip by the same float operations in the same order, as
// SpanBoxScene::clip_ray then clip_capsule do one ray at a time: every interval is
// bit-identical to theirs whatever the width.
//
// Internal linkage on purpose: each file that includes this gets its own copy,
// compiled for its own instruction set; nothing here may be shared between them
// (an inline function emitted by the AVX2 file could otherwise be linked into the
// baseline code).
#pragma once

#include "procedurals/cpp/span_boxes.hpp"
#include "render/cpp/span_capsules.hpp"

namespace celhair::render {

// box_clip_avx2.cpp: clip_lanes over eight lanes (valid: the slots' masks, as
// RTCIntersectFunctionNArguments::valid), callable only where the CPU has AVX2, and
// whether that file was built for AVX2 at all (not on other architectures).
int clip_eight_avx2(const float* rays, unsigned n, unsigned l, const int* valid, const procedurals::Box& box,
                    const Capsule* cap, const float* tfar, float* t0s, float* t1s);
bool box_clip_avx2_built();

namespace {

using procedurals::Box;

// For the slots from l on of the callback's rays, as many as V has lanes (`rays`:
// RTCRayN of width n, read in place; `valid` their masks, 0 or -1, as
// RTCIntersectFunctionNArguments::valid), the box interval clipped to the capsule
// `cap` (when not null). Returns the mask of valid lanes with an interval left, their
// [t0, t1] in t0s, t1s. `tfar`, where not null, replaces the slots' tfar.
//
// V: the lane type and its operations (F, load, store, set1, bits, valid, add, sub,
// mul, div, min, max, sqrt, bit and / or / and-not / xor, ordered compares,
// movemask), their semantics those of the SSE instructions of the same names.
template <class V>
int clip_lanes(const float* rays, unsigned n, unsigned l, const int* valid, const Box& box,
               const Capsule* cap, const float* tfar, float* t0s, float* t1s) {
  using F = typename V::F;
  const F inf = V::set1(INFINITY), zero = V::set1(0.0f);
  const F abs_mask = V::bits(0x7fffffff), sign = V::bits(0x80000000u), all = V::bits(0xffffffffu);
  const auto select = [](F mask, F a, F b) { return V::bor(V::band(mask, a), V::bandnot(mask, b)); };
  F t0 = V::load(rays + 3 * n + l), t1 = V::load(tfar ? tfar : rays + 8 * n + l);
  F ok = V::valid(valid);
  F o[3], d[3];
  for (int k = 0; k < 3; ++k) {
    o[k] = V::load(rays + k * n + l);
    d[k] = V::load(rays + (4 + k) * n + l);
    const F inv = V::div(V::set1(1.0f), d[k]);
    const F lo = V::set1(box.lo[k]), hi = V::set1(box.hi[k]);
    // A ray parallel to this slab passes where its origin is within it.
    const F parallel = V::cmpeq(V::band(inv, abs_mask), inf);
    ok = V::bandnot(V::band(parallel, V::bor(V::cmplt(o[k], lo), V::cmpgt(o[k], hi))), ok);
    const F ta = V::mul(V::sub(lo, o[k]), inv), tb = V::mul(V::sub(hi, o[k]), inv);
    t0 = select(parallel, t0, V::max(V::min(ta, tb), t0));
    t1 = select(parallel, t1, V::min(V::max(ta, tb), t1));
  }
  ok = V::band(ok, V::cmple(t0, t1));
  if (cap && V::movemask(ok)) {
    const F r = V::set1(cap->radius), length = V::set1(cap->length);
    F w[3], axis[3];
    for (int k = 0; k < 3; ++k) {
      axis[k] = V::set1(cap->axis[k]);
      w[k] = V::sub(o[k], V::set1(cap->a[k]));
    }
    const auto dot = [](const F* x, const F* y) {
      return V::add(V::add(V::mul(x[0], y[0]), V::mul(x[1], y[1])), V::mul(x[2], y[2]));
    };
    const F du = dot(d, axis), wu = dot(w, axis);
    // Slab along the axis: -R <= (p - a).u <= length + R.
    const F oblique = V::cmpgt(V::band(du, abs_mask), V::set1(1e-12f));
    const F neg_r = V::bxor(r, sign), far_end = V::add(length, r);
    const F ta = V::div(V::sub(neg_r, wu), du), tb = V::div(V::sub(far_end, wu), du);
    t0 = select(oblique, V::max(V::min(ta, tb), t0), t0);
    t1 = select(oblique, V::min(V::max(ta, tb), t1), t1);
    const F within = V::bxor(V::bor(V::cmplt(wu, neg_r), V::cmpgt(wu, far_end)), all);
    ok = V::band(ok, select(oblique, V::cmple(t0, t1), within));
    // Infinite cylinder: |w_perp + t d_perp|^2 <= R^2.
    F dp[3], wp[3];
    for (int k = 0; k < 3; ++k) {
      dp[k] = V::sub(d[k], V::mul(du, axis[k]));
      wp[k] = V::sub(w[k], V::mul(wu, axis[k]));
    }
    const F A = dot(dp, dp), B = dot(wp, dp), C = V::sub(dot(wp, wp), V::mul(r, r));
    const F along_axis = V::cmplt(A, V::set1(1e-12f));  // inside the cylinder or not at all
    const F disc = V::sub(V::mul(B, B), V::mul(A, C));
    const F root = V::sqrt(V::max(disc, zero));
    const F pad =
        V::mul(V::set1(1e-6f), V::add(V::add(V::band(t0, abs_mask), V::band(t1, abs_mask)), V::set1(1.0f)));
    const F neg_b = V::bxor(B, sign);
    const F c0 = V::max(V::sub(V::div(V::sub(neg_b, root), A), pad), t0);
    const F c1 = V::min(V::add(V::div(V::add(neg_b, root), A), pad), t1);
    const F crosses = V::band(V::cmpge(disc, zero), V::cmple(c0, c1));
    ok = V::band(ok, select(along_axis, V::cmple(C, zero), crosses));
    t0 = select(along_axis, t0, c0);
    t1 = select(along_axis, t1, c1);
  }
  V::store(t0s, t0);
  V::store(t1s, t1);
  return V::movemask(ok);
}

}  // namespace
}  // namespace celhair::render
