#include "render/cpp/packet_boxes.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "celhair/cpp/embree_device.hpp"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace celhair::render {
namespace {

using procedurals::BoxQueryContext;

// Passed through rtcIntersect16 into the span box scene (BoxQueryContext first).
struct PacketContext {
  BoxQueryContext base;
  const SpanBoxScene* boxes;
  std::vector<BoxHit>* lanes;
  const Capsule* capsules;  // null: boxes only
  float* first;             // non-null: closest entry only (query_first)
  // Per lane (ray.id), set once per packet.
  float origin[16][3];
  float dir[16][3];
  float inv_dir[16][3];
  // The ray's tfar as the query began: query_first clips every box to it, not to the
  // ray's tfar as closer entries shorten it, so each entry (whose capsule padding
  // grows with the interval's ends) and their minimum do not depend on the order in
  // which Embree visits the boxes, and so not on the BVH (a re-render relies on it).
  float tfar[16];
};

// Lane `lane` (slot i of the callback's rays) crosses the box, clipped to its
// capsule, over [t0, t1]: record it.
inline void record_crossing(PacketContext* ctx, const RTCIntersectFunctionNArguments* args, unsigned i,
                            unsigned lane, float t0, float t1) {
  const unsigned n = args->N;
  if (ctx->first) {
    if (t0 < ctx->first[lane]) {
      // Closest entry (query_first): commit it as a hit, so the ray ends there and
      // farther boxes are culled.
      ctx->first[lane] = t0;
      RTCRayN_tfar(RTCRayHitN_RayN(args->rayhit, n), n, i) = t0;
      RTCHitN* hit = RTCRayHitN_HitN(args->rayhit, n);
      RTCHitN_geomID(hit, n, i) = args->geomID;
      RTCHitN_primID(hit, n, i) = args->primID;
    }
  } else {
    // Every box (query_packet): record it and commit no hit, so tfar stays and
    // traversal goes on through every box the lane crosses.
    ctx->lanes[lane].push_back({args->primID, t0, t1});
  }
}

#if defined(__SSE2__)
// SpanBoxScene::clip_ray then clip_capsule for four slots l..l+3 of the callback's
// rays (`rays`: RTCRayN of width n, read in place), each lane by the same float
// operations in the same order as those, so each interval is bit-identical to
// theirs; Embree hands the callback 8 rays at a time with most of them valid, so
// the divisions and the square root run four at a time. Returns the mask of valid
// lanes with an interval left, their [t0, t1] in t0s, t1s.
// `tfar`, where not null, replaces the slots' tfar.
int clip_four(const float* rays, unsigned n, unsigned l, __m128 valid, const Box& box, const Capsule* cap,
              const float* tfar, float t0s[4], float t1s[4]) {
  const __m128 inf = _mm_set1_ps(INFINITY), zero = _mm_setzero_ps();
  const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
  const __m128 sign = _mm_castsi128_ps(_mm_set1_epi32(static_cast<int>(0x80000000u)));
  const __m128 all = _mm_castsi128_ps(_mm_set1_epi32(-1));
  const auto select = [](__m128 mask, __m128 a, __m128 b) {  // mask ? a : b
    return _mm_or_ps(_mm_and_ps(mask, a), _mm_andnot_ps(mask, b));
  };
  __m128 t0 = _mm_loadu_ps(rays + 3 * n + l), t1 = _mm_loadu_ps(tfar ? tfar : rays + 8 * n + l);
  __m128 ok = valid;
  __m128 o[3], d[3];
  for (int k = 0; k < 3; ++k) {
    o[k] = _mm_loadu_ps(rays + k * n + l);
    d[k] = _mm_loadu_ps(rays + (4 + k) * n + l);
    const __m128 inv = _mm_div_ps(_mm_set1_ps(1.0f), d[k]);
    const __m128 lo = _mm_set1_ps(box.lo[k]), hi = _mm_set1_ps(box.hi[k]);
    // A ray parallel to this slab passes where its origin is within it.
    const __m128 parallel = _mm_cmpeq_ps(_mm_and_ps(inv, abs_mask), inf);
    ok = _mm_andnot_ps(_mm_and_ps(parallel, _mm_or_ps(_mm_cmplt_ps(o[k], lo), _mm_cmpgt_ps(o[k], hi))), ok);
    const __m128 ta = _mm_mul_ps(_mm_sub_ps(lo, o[k]), inv), tb = _mm_mul_ps(_mm_sub_ps(hi, o[k]), inv);
    t0 = select(parallel, t0, _mm_max_ps(_mm_min_ps(ta, tb), t0));
    t1 = select(parallel, t1, _mm_min_ps(_mm_max_ps(ta, tb), t1));
  }
  ok = _mm_and_ps(ok, _mm_cmple_ps(t0, t1));
  if (cap && _mm_movemask_ps(ok)) {
    const __m128 r = _mm_set1_ps(cap->radius), length = _mm_set1_ps(cap->length);
    __m128 w[3], axis[3];
    for (int k = 0; k < 3; ++k) {
      axis[k] = _mm_set1_ps(cap->axis[k]);
      w[k] = _mm_sub_ps(o[k], _mm_set1_ps(cap->a[k]));
    }
    const auto dot = [](const __m128* x, const __m128* y) {
      return _mm_add_ps(_mm_add_ps(_mm_mul_ps(x[0], y[0]), _mm_mul_ps(x[1], y[1])), _mm_mul_ps(x[2], y[2]));
    };
    const __m128 du = dot(d, axis), wu = dot(w, axis);
    // Slab along the axis: -R <= (p - a).u <= length + R.
    const __m128 oblique = _mm_cmpgt_ps(_mm_and_ps(du, abs_mask), _mm_set1_ps(1e-12f));
    const __m128 neg_r = _mm_xor_ps(r, sign), far_end = _mm_add_ps(length, r);
    const __m128 ta = _mm_div_ps(_mm_sub_ps(neg_r, wu), du), tb = _mm_div_ps(_mm_sub_ps(far_end, wu), du);
    t0 = select(oblique, _mm_max_ps(_mm_min_ps(ta, tb), t0), t0);
    t1 = select(oblique, _mm_min_ps(_mm_max_ps(ta, tb), t1), t1);
    const __m128 within = _mm_xor_ps(_mm_or_ps(_mm_cmplt_ps(wu, neg_r), _mm_cmpgt_ps(wu, far_end)), all);
    ok = _mm_and_ps(ok, select(oblique, _mm_cmple_ps(t0, t1), within));
    // Infinite cylinder: |w_perp + t d_perp|^2 <= R^2.
    __m128 dp[3], wp[3];
    for (int k = 0; k < 3; ++k) {
      dp[k] = _mm_sub_ps(d[k], _mm_mul_ps(du, axis[k]));
      wp[k] = _mm_sub_ps(w[k], _mm_mul_ps(wu, axis[k]));
    }
    const __m128 A = dot(dp, dp), B = dot(wp, dp), C = _mm_sub_ps(dot(wp, wp), _mm_mul_ps(r, r));
    const __m128 along_axis = _mm_cmplt_ps(A, _mm_set1_ps(1e-12f));  // inside the cylinder or not at all
    const __m128 disc = _mm_sub_ps(_mm_mul_ps(B, B), _mm_mul_ps(A, C));
    const __m128 root = _mm_sqrt_ps(_mm_max_ps(disc, zero));
    const __m128 pad = _mm_mul_ps(
        _mm_set1_ps(1e-6f),
        _mm_add_ps(_mm_add_ps(_mm_and_ps(t0, abs_mask), _mm_and_ps(t1, abs_mask)), _mm_set1_ps(1.0f)));
    const __m128 neg_b = _mm_xor_ps(B, sign);
    const __m128 c0 = _mm_max_ps(_mm_sub_ps(_mm_div_ps(_mm_sub_ps(neg_b, root), A), pad), t0);
    const __m128 c1 = _mm_min_ps(_mm_add_ps(_mm_div_ps(_mm_add_ps(neg_b, root), A), pad), t1);
    const __m128 crosses = _mm_and_ps(_mm_cmpge_ps(disc, zero), _mm_cmple_ps(c0, c1));
    ok = _mm_and_ps(ok, select(along_axis, _mm_cmple_ps(C, zero), crosses));
    t0 = select(along_axis, t0, c0);
    t1 = select(along_axis, t1, c1);
  }
  _mm_storeu_ps(t0s, t0);
  _mm_storeu_ps(t1s, t1);
  return _mm_movemask_ps(ok);
}
#endif

// ---- packet queries of the span box scene's user geometry ----------------------

void packet_box_intersect(const RTCIntersectFunctionNArguments* args) {
  auto* ctx = reinterpret_cast<PacketContext*>(args->context);
  RTCRayN* rays = RTCRayHitN_RayN(args->rayhit, args->N);
  const unsigned n = args->N;
#if defined(__SSE2__)
  if (n % 4 == 0) {
    const Box& box = ctx->boxes->box(args->primID);
    const Capsule* cap = ctx->capsules ? &ctx->capsules[args->primID] : nullptr;
    const float* soa = reinterpret_cast<const float*>(rays);
    for (unsigned l = 0; l < n; l += 4) {
      const __m128i slots = _mm_loadu_si128(reinterpret_cast<const __m128i*>(args->valid + l));
      const __m128 valid =
          _mm_castsi128_ps(_mm_andnot_si128(_mm_cmpeq_epi32(slots, _mm_setzero_si128()), _mm_set1_epi32(-1)));
      if (!_mm_movemask_ps(valid)) continue;
      alignas(16) float t0[4], t1[4], tfar[4];
      if (ctx->first)
        for (unsigned j = 0; j < 4; ++j) tfar[j] = ctx->tfar[RTCRayN_id(rays, n, l + j) & 15u];
      const int ok = clip_four(soa, n, l, valid, box, cap, ctx->first ? tfar : nullptr, t0, t1);
      for (unsigned j = 0; j < 4; ++j)
        if (ok & (1 << j)) record_crossing(ctx, args, l + j, RTCRayN_id(rays, n, l + j), t0[j], t1[j]);
    }
    return;
  }
#endif
  for (unsigned i = 0; i < n; ++i) {
    if (!args->valid[i]) continue;
    const unsigned lane = RTCRayN_id(rays, n, i);
    float t0, t1;
    const float tfar = ctx->first ? ctx->tfar[lane] : RTCRayN_tfar(rays, n, i);
    if (ctx->boxes->clip_ray(args->primID, ctx->origin[lane], ctx->inv_dir[lane], RTCRayN_tnear(rays, n, i),
                             tfar, t0, t1) &&
        (!ctx->capsules ||
         clip_capsule(ctx->capsules[args->primID], ctx->origin[lane], ctx->dir[lane], t0, t1)))
      record_crossing(ctx, args, i, lane, t0, t1);
  }
}

void set_lanes(PacketContext& ctx, const RTCRayHit16& rays) {
  for (int i = 0; i < 16; ++i) {
    const float o[3] = {rays.ray.org_x[i], rays.ray.org_y[i], rays.ray.org_z[i]};
    const float d[3] = {rays.ray.dir_x[i], rays.ray.dir_y[i], rays.ray.dir_z[i]};
    for (int k = 0; k < 3; ++k) {
      ctx.origin[i][k] = o[k];
      ctx.dir[i][k] = d[k];
      ctx.inv_dir[i][k] = 1.0f / d[k];
    }
    ctx.tfar[i] = rays.ray.tfar[i];
  }
}

}  // namespace

PacketBoxScene::PacketBoxScene(const SpanBoxScene& boxes) : boxes_(boxes) {}

void PacketBoxScene::trace(const int* valid, RTCRayHit16& rays, std::vector<BoxHit>* lanes, float* first,
                           const std::vector<Capsule>* capsules) const {
  PacketContext ctx;
  rtcInitIntersectContext(&ctx.base.context);
  ctx.base.context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  ctx.base.intersect = packet_box_intersect;
  ctx.boxes = &boxes_;
  ctx.lanes = lanes;
  ctx.first = first;
  ctx.capsules = capsules ? capsules->data() : nullptr;
  set_lanes(ctx, rays);
  rtcIntersect16(valid, boxes_.scene(), &ctx.base.context, &rays);
}

void PacketBoxScene::query_packet(const int* valid, RTCRayHit16& rays, std::vector<BoxHit> lanes[16],
                                  bool sorted, const std::vector<Capsule>* capsules) const {
  for (int i = 0; i < 16; ++i) lanes[i].clear();
  if (boxes_.size() == 0) return;
  trace(valid, rays, lanes, nullptr, capsules);
  if (!sorted) return;
  for (int i = 0; i < 16; ++i) {
    std::sort(lanes[i].begin(), lanes[i].end(), [](const BoxHit& a, const BoxHit& b) {
      return a.t_enter < b.t_enter || (a.t_enter == b.t_enter && a.id < b.id);
    });
  }
}

void PacketBoxScene::query_first(const int* valid, RTCRayHit16& rays, const std::vector<Capsule>* capsules,
                                 float first[16]) const {
  for (int i = 0; i < 16; ++i) first[i] = INFINITY;
  if (boxes_.size() == 0) return;
  trace(valid, rays, nullptr, first, capsules);
}

}  // namespace celhair::render
