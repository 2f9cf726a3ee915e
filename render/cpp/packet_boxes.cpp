#include "render/cpp/packet_boxes.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "celhair/cpp/embree_device.hpp"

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
};

// ---- packet queries of the span box scene's user geometry ----------------------

void packet_box_intersect(const RTCIntersectFunctionNArguments* args) {
  auto* ctx = reinterpret_cast<PacketContext*>(args->context);
  RTCRayN* rays = RTCRayHitN_RayN(args->rayhit, args->N);
  const unsigned n = args->N;
  for (unsigned i = 0; i < n; ++i) {
    if (!args->valid[i]) continue;
    const unsigned lane = RTCRayN_id(rays, n, i);
    float t0, t1;
    if (ctx->boxes->clip_ray(args->primID, ctx->origin[lane], ctx->inv_dir[lane], RTCRayN_tnear(rays, n, i),
                             RTCRayN_tfar(rays, n, i), t0, t1) &&
        (!ctx->capsules ||
         clip_capsule(ctx->capsules[args->primID], ctx->origin[lane], ctx->dir[lane], t0, t1))) {
      if (ctx->first) {
        if (t0 < ctx->first[lane]) {
          // Closest entry (query_first): commit it as a hit, so the ray ends there and
          // farther boxes are culled.
          ctx->first[lane] = t0;
          RTCRayN_tfar(rays, n, i) = t0;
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
