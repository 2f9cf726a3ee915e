#include "render/cpp/surface_scene.hpp"

#include <cstring>
#include <stdexcept>
#include <string>

#include "celhair/cpp/embree_device.hpp"

namespace celhair::render {

SurfaceScene::SurfaceScene() {
  scene_ = rtcNewScene(embree_device());
  rtcSetSceneBuildQuality(scene_, RTC_BUILD_QUALITY_HIGH);
}

SurfaceScene::~SurfaceScene() {
  if (scene_) rtcReleaseScene(scene_);
}

size_t SurfaceScene::primitive_count() const {
  size_t n = 0;
  for (const Geometry& g : geometries_) n += g.ids.size();
  return n;
}

// ---- geometry: triangles -----------------------------------------------------------

void SurfaceScene::add_triangles(const float* vertices, size_t nv, const uint32_t* triangles, size_t nt,
                                 const int* material, const uint32_t* ids, const float* normals) {
  if (committed_) throw std::logic_error("SurfaceScene is already committed");
  if (nt == 0) return;
  for (size_t i = 0; i < 3 * nt; ++i) {
    if (triangles[i] >= nv) throw std::invalid_argument("triangle index out of range");
  }
  RTCGeometry geom = rtcNewGeometry(embree_device(), RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* v = static_cast<float*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), nv));
  std::memcpy(v, vertices, nv * 3 * sizeof(float));
  auto* t = static_cast<uint32_t*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), nt));
  std::memcpy(t, triangles, nt * 3 * sizeof(uint32_t));
  rtcCommitGeometry(geom);
  const unsigned id = rtcAttachGeometry(scene_, geom);
  rtcReleaseGeometry(geom);
  if (id != geometries_.size()) throw std::logic_error("unexpected Embree geometry id");
  Geometry g{std::vector<int>(material, material + nt), std::vector<uint32_t>(ids, ids + nt), {}, {}};
  if (normals) {
    g.normals.assign(normals, normals + 3 * nv);
    g.triangles.assign(triangles, triangles + 3 * nt);
  }
  geometries_.push_back(std::move(g));
}

// ---- geometry: round Bezier curves -------------------------------------------------

void SurfaceScene::add_round_bezier(const float* control, size_t nc, const uint32_t* segments, size_t ns,
                                    const int* material, const uint32_t* ids) {
  if (committed_) throw std::logic_error("SurfaceScene is already committed");
  if (ns == 0) return;
  for (size_t i = 0; i < ns; ++i) {
    if (static_cast<size_t>(segments[i]) + 3 >= nc)
      throw std::invalid_argument("curve segment index out of range");
  }
  RTCGeometry geom = rtcNewGeometry(embree_device(), RTC_GEOMETRY_TYPE_ROUND_BEZIER_CURVE);
  auto* v = static_cast<float*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, 4 * sizeof(float), nc));
  std::memcpy(v, control, nc * 4 * sizeof(float));
  auto* s = static_cast<uint32_t*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT, sizeof(uint32_t), ns));
  std::memcpy(s, segments, ns * sizeof(uint32_t));
  rtcCommitGeometry(geom);
  const unsigned id = rtcAttachGeometry(scene_, geom);
  rtcReleaseGeometry(geom);
  if (id != geometries_.size()) throw std::logic_error("unexpected Embree geometry id");
  geometries_.push_back(
      {std::vector<int>(material, material + ns), std::vector<uint32_t>(ids, ids + ns), {}, {}});
}

void SurfaceScene::commit() {
  commit_scene_checked(scene_, "surface scene");
  committed_ = true;
}

void SurfaceScene::intersect16(const int* valid, RTCRayHit16& rays) const {
  if (!committed_) throw std::logic_error("SurfaceScene is not committed");
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  rtcIntersect16(valid, scene_, &ctx, &rays);
}

}  // namespace celhair::render
