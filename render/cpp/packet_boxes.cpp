#include "render/cpp/packet_boxes.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <stdexcept>
#include <string>

#include "celhair/cpp/embree_device.hpp"
#include "render/cpp/box_clip_lanes.hpp"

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
// SSE2's four lanes for clip_lanes (box_clip_lanes.hpp).
struct Sse4 {
  using F = __m128;
  static F load(const float* p) { return _mm_loadu_ps(p); }
  static void store(float* p, F v) { _mm_storeu_ps(p, v); }
  static F set1(float x) { return _mm_set1_ps(x); }
  static F bits(uint32_t x) { return _mm_castsi128_ps(_mm_set1_epi32(static_cast<int>(x))); }
  static F valid(const int* slots) {  // lanes whose slot is not 0
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(slots));
    return _mm_castsi128_ps(_mm_andnot_si128(_mm_cmpeq_epi32(v, _mm_setzero_si128()), _mm_set1_epi32(-1)));
  }
  static F add(F a, F b) { return _mm_add_ps(a, b); }
  static F sub(F a, F b) { return _mm_sub_ps(a, b); }
  static F mul(F a, F b) { return _mm_mul_ps(a, b); }
  static F div(F a, F b) { return _mm_div_ps(a, b); }
  static F min(F a, F b) { return _mm_min_ps(a, b); }
  static F max(F a, F b) { return _mm_max_ps(a, b); }
  static F sqrt(F a) { return _mm_sqrt_ps(a); }
  static F band(F a, F b) { return _mm_and_ps(a, b); }
  static F bor(F a, F b) { return _mm_or_ps(a, b); }
  static F bandnot(F a, F b) { return _mm_andnot_ps(a, b); }  // ~a & b
  static F bxor(F a, F b) { return _mm_xor_ps(a, b); }
  static F cmpeq(F a, F b) { return _mm_cmpeq_ps(a, b); }
  static F cmplt(F a, F b) { return _mm_cmplt_ps(a, b); }
  static F cmpgt(F a, F b) { return _mm_cmpgt_ps(a, b); }
  static F cmple(F a, F b) { return _mm_cmple_ps(a, b); }
  static F cmpge(F a, F b) { return _mm_cmpge_ps(a, b); }
  static int movemask(F a) { return _mm_movemask_ps(a); }
};
#endif

// ---- packet queries of the span box scene's user geometry ----------------------

// The widest clip this CPU runs: 8 lanes where box_clip_avx2.cpp was built for AVX2
// and the CPU has it, else SSE2's 4, else 1 (clip_ray and clip_capsule, a lane at a time).
int widest_clip() {
#if defined(__x86_64__)
  __builtin_cpu_init();  // (called while the module loads, maybe before libgcc's own init)
  if (box_clip_avx2_built() && __builtin_cpu_supports("avx2")) return 8;
#endif
#if defined(__SSE2__)
  return 4;
#else
  return 1;
#endif
}

std::atomic<int> g_clip_width{widest_clip()};  // set_box_clip_width may narrow it

#if defined(__SSE2__)
// The callback's rays W at a time (Embree hands it 8 with most of them valid on CPUs
// with AVX2, 4 or 16 on others), so the divisions and the square root run a group at
// once: clip(rays, n, l, valid, box, capsule, tfar, t0s, t1s) -> the mask of lanes
// crossing, as clip_lanes.
template <unsigned W, class Clip>
void clip_groups(PacketContext* ctx, const RTCIntersectFunctionNArguments* args, Clip clip) {
  RTCRayN* rays = RTCRayHitN_RayN(args->rayhit, args->N);
  const unsigned n = args->N;
  const Box& box = ctx->boxes->box(args->primID);
  const Capsule* cap = ctx->capsules ? &ctx->capsules[args->primID] : nullptr;
  const float* soa = reinterpret_cast<const float*>(rays);
  for (unsigned l = 0; l < n; l += W) {
    const int* valid = args->valid + l;
    bool any = false;
    for (unsigned j = 0; j < W; ++j) any |= valid[j] != 0;
    if (!any) continue;
    alignas(32) float t0[W], t1[W], tfar[W];
    if (ctx->first)
      for (unsigned j = 0; j < W; ++j) tfar[j] = ctx->tfar[RTCRayN_id(rays, n, l + j) & 15u];
    const int ok = clip(soa, n, l, valid, box, cap, ctx->first ? tfar : nullptr, t0, t1);
    for (unsigned j = 0; j < W; ++j)
      if (ok & (1 << j)) record_crossing(ctx, args, l + j, RTCRayN_id(rays, n, l + j), t0[j], t1[j]);
  }
}

int clip_four(const float* rays, unsigned n, unsigned l, const int* valid, const Box& box, const Capsule* cap,
              const float* tfar, float* t0s, float* t1s) {
  return clip_lanes<Sse4>(rays, n, l, valid, box, cap, tfar, t0s, t1s);
}
#endif

void packet_box_intersect(const RTCIntersectFunctionNArguments* args) {
  auto* ctx = reinterpret_cast<PacketContext*>(args->context);
  RTCRayN* rays = RTCRayHitN_RayN(args->rayhit, args->N);
  const unsigned n = args->N;
#if defined(__SSE2__)
  const int width = g_clip_width.load(std::memory_order_relaxed);
  if (width == 8 && n % 8 == 0) return clip_groups<8>(ctx, args, clip_eight_avx2);
  if (width >= 4 && n % 4 == 0) return clip_groups<4>(ctx, args, clip_four);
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

int set_box_clip_width(int width) {
  const int widest = widest_clip();
  const int chosen = width <= 0   ? widest
                     : width >= 8 ? std::min(8, widest)
                     : width >= 4 ? std::min(4, widest)
                                  : 1;
  g_clip_width.store(chosen, std::memory_order_relaxed);
  return chosen;
}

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
