#include "procedurals/cpp/span_boxes.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "celhair/cpp/embree_device.hpp"

namespace celhair::procedurals {
namespace {

// Context passed through rtcIntersect1 so the intersect callback can record every
// overlap; RTCIntersectContext must be the first member.
struct CollectContext {
  BoxQueryContext base;
  const SpanBoxScene* scene;
  float inv_dir[3];
  std::vector<BoxHit>* hits;
};

struct PointContext {
  const SpanBoxScene* scene;
  std::vector<uint32_t>* ids;
  const float* box_lo = nullptr;  // set for box queries: report boxes overlapping [box_lo, box_hi]
  const float* box_hi = nullptr;
};

// ---- user geometry: span boxes --------------------------------------------------

void span_box_bounds(const RTCBoundsFunctionArguments* args) {
  static_cast<const SpanBoxScene*>(args->geometryUserPtr)->padded_bounds(args->primID, args->bounds_o);
}

void span_box_intersect(const RTCIntersectFunctionNArguments* args) {
  auto* ctx = reinterpret_cast<CollectContext*>(args->context);
  RTCRayN* rays = RTCRayHitN_RayN(args->rayhit, args->N);
  for (unsigned i = 0; i < args->N; ++i) {
    if (!args->valid[i]) continue;
    const float origin[3] = {RTCRayN_org_x(rays, args->N, i), RTCRayN_org_y(rays, args->N, i),
                             RTCRayN_org_z(rays, args->N, i)};
    float t0, t1;
    if (ctx->scene->clip_ray(args->primID, origin, ctx->inv_dir, RTCRayN_tnear(rays, args->N, i),
                             RTCRayN_tfar(rays, args->N, i), t0, t1)) {
      ctx->hits->push_back({args->primID, t0, t1});
    }
    // No hit is committed: tfar stays as it is, so traversal visits every box.
  }
}

// The geometry's intersect callback: the one the query's context names.
void box_query_intersect(const RTCIntersectFunctionNArguments* args) {
  reinterpret_cast<const BoxQueryContext*>(args->context)->intersect(args);
}

void span_box_occluded(const RTCOccludedFunctionNArguments* args) {
  // Overlap queries never use occlusion rays; leave every ray unoccluded.
}

bool span_box_point_query(RTCPointQueryFunctionArguments* args) {
  auto* ctx = static_cast<PointContext*>(args->userPtr);
  const Box& b = ctx->scene->box(args->primID);
  const RTCPointQuery* q = args->query;
  const float p[3] = {q->x, q->y, q->z};
  bool inside = true;
  if (ctx->box_lo) {
    for (int k = 0; k < 3; ++k) {
      float pad = SpanBoxScene::bounds_pad(p[k]);
      inside = inside && ctx->box_hi[k] >= b.lo[k] - pad && ctx->box_lo[k] <= b.hi[k] + pad;
    }
    if (inside) ctx->ids->push_back(args->primID);
    return false;
  }
  for (int k = 0; k < 3; ++k) {
    float pad = SpanBoxScene::bounds_pad(p[k]);
    inside = inside && p[k] >= b.lo[k] - pad && p[k] <= b.hi[k] + pad;
  }
  if (inside) ctx->ids->push_back(args->primID);
  return false;  // the query radius never shrinks
}

RTCScene create_span_box_scene(SpanBoxScene* self, size_t count) {
  RTCDevice device = embree_device();
  RTCScene scene = rtcNewScene(device);
  rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_USER);
  rtcSetGeometryUserPrimitiveCount(geom, static_cast<unsigned>(count));
  rtcSetGeometryUserData(geom, self);
  rtcSetGeometryBoundsFunction(geom, span_box_bounds, self);
  rtcSetGeometryIntersectFunction(geom, box_query_intersect);
  rtcSetGeometryOccludedFunction(geom, span_box_occluded);
  rtcSetGeometryPointQueryFunction(geom, span_box_point_query);
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene, geom);
  rtcReleaseGeometry(geom);
  try {
    commit_scene_checked(scene, "span box scene");
  } catch (...) {
    rtcReleaseScene(scene);
    throw;
  }
  return scene;
}

}  // namespace

SpanBoxScene::SpanBoxScene(const float* boxes, size_t count) : boxes_(count) {
  if (count > std::numeric_limits<unsigned>::max()) throw std::invalid_argument("too many span boxes");
  for (size_t i = 0; i < count; ++i) {
    for (int k = 0; k < 3; ++k) {
      float lo = boxes[6 * i + k], hi = boxes[6 * i + 3 + k];
      if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi) {
        throw std::invalid_argument("span box " + std::to_string(i) + " is not finite or has min > max");
      }
      boxes_[i].lo[k] = lo;
      boxes_[i].hi[k] = hi;
    }
  }
  scene_ = create_span_box_scene(this, count);
}

SpanBoxScene::~SpanBoxScene() {
  if (scene_) rtcReleaseScene(scene_);
}

bool SpanBoxScene::clip_ray(uint32_t id, const float origin[3], const float inv_dir[3], float tnear,
                            float tfar, float& t_enter, float& t_exit) const {
  const Box& b = boxes_[id];
  float t0 = tnear, t1 = tfar;
  for (int k = 0; k < 3; ++k) {
    if (std::isinf(inv_dir[k])) {  // ray parallel to this slab
      if (origin[k] < b.lo[k] || origin[k] > b.hi[k]) return false;
      continue;
    }
    float ta = (b.lo[k] - origin[k]) * inv_dir[k];
    float tb = (b.hi[k] - origin[k]) * inv_dir[k];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  t_enter = t0;
  t_exit = t1;
  return true;
}

void SpanBoxScene::query_ray(const float origin[3], const float dir[3], float tnear, float tfar,
                             std::vector<BoxHit>& out) const {
  out.clear();
  if (boxes_.empty()) return;
  CollectContext ctx;
  rtcInitIntersectContext(&ctx.base.context);
  ctx.base.intersect = span_box_intersect;
  ctx.scene = this;
  ctx.hits = &out;
  for (int k = 0; k < 3; ++k) ctx.inv_dir[k] = 1.0f / dir[k];  // +-inf for an axis-parallel ray

  RTCRayHit rh;
  rh.ray.org_x = origin[0];
  rh.ray.org_y = origin[1];
  rh.ray.org_z = origin[2];
  rh.ray.dir_x = dir[0];
  rh.ray.dir_y = dir[1];
  rh.ray.dir_z = dir[2];
  rh.ray.tnear = tnear;
  rh.ray.tfar = tfar;
  rh.ray.time = 0.0f;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene_, &ctx.base.context, &rh);

  std::sort(out.begin(), out.end(), [](const BoxHit& a, const BoxHit& b) {
    return a.t_enter < b.t_enter || (a.t_enter == b.t_enter && a.id < b.id);
  });
}

void SpanBoxScene::query_point(const float p[3], std::vector<uint32_t>& out) const {
  out.clear();
  if (boxes_.empty()) return;
  RTCPointQuery query;
  query.x = p[0];
  query.y = p[1];
  query.z = p[2];
  query.radius = 0.0f;
  query.time = 0.0f;
  RTCPointQueryContext qctx;
  rtcInitPointQueryContext(&qctx);
  PointContext ctx{this, &out};
  rtcPointQuery(scene_, &query, &qctx, nullptr, &ctx);
  std::sort(out.begin(), out.end());
}

void SpanBoxScene::query_box(const float lo[3], const float hi[3], std::vector<uint32_t>& out) const {
  out.clear();
  if (boxes_.empty()) return;
  // A sphere around the query box reaches every box that overlaps it; the callback
  // keeps the ones that really do.
  RTCPointQuery query;
  query.x = 0.5f * (lo[0] + hi[0]);
  query.y = 0.5f * (lo[1] + hi[1]);
  query.z = 0.5f * (lo[2] + hi[2]);
  const float ex = hi[0] - lo[0], ey = hi[1] - lo[1], ez = hi[2] - lo[2];
  query.radius = 0.5f * std::sqrt(ex * ex + ey * ey + ez * ez) * (1.0f + 1e-5f) + 1e-7f;
  query.time = 0.0f;
  RTCPointQueryContext qctx;
  rtcInitPointQueryContext(&qctx);
  PointContext ctx{this, &out, lo, hi};
  rtcPointQuery(scene_, &query, &qctx, nullptr, &ctx);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
}

}  // namespace celhair::procedurals
