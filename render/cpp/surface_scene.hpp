// SurfaceScene: the geometry Embree intersects directly, closest hit: triangle
// meshes (UsdGeom.Mesh and the other gprims, triangulated in Python) and, for the
// benchmark's physical reference, round Bezier curves (RTC_GEOMETRY_TYPE_ROUND_BEZIER_CURVE).
// Each primitive carries a material index and an id for the id AOV.
#pragma once

#include <embree3/rtcore.h>

#include <cstdint>
#include <vector>

namespace celhair::render {

struct SurfaceInfo {
  int material;
  uint32_t id;
};

class SurfaceScene {
 public:
  SurfaceScene();
  ~SurfaceScene();
  SurfaceScene(const SurfaceScene&) = delete;
  SurfaceScene& operator=(const SurfaceScene&) = delete;

  // vertices: nv*3, triangles: nt*3 vertex indices; one material and id per triangle;
  // normals: nv*3 vertex normals interpolated for shading, or null for flat facets.
  void add_triangles(const float* vertices, size_t nv, const uint32_t* triangles, size_t nt,
                     const int* material, const uint32_t* ids, const float* normals = nullptr);
  // control: nc*4 (x, y, z, radius); segments: ns first-control-point indices (each
  // uses 4 consecutive control points); one material and id per segment.
  void add_round_bezier(const float* control, size_t nc, const uint32_t* segments, size_t ns,
                        const int* material, const uint32_t* ids);
  void commit();
  bool empty() const { return geometries_.empty(); }
  size_t primitive_count() const;

  // Closest hits of a 16-ray packet; rays.hit.geomID is RTC_INVALID_GEOMETRY_ID on a miss.
  void intersect16(const int* valid, RTCRayHit16& rays) const;
  SurfaceInfo info(unsigned geom, unsigned prim) const {
    const Geometry& g = geometries_[geom];
    return {g.material[prim], g.ids[prim]};
  }
  // The shading normal at a hit (barycentric u, v): interpolated vertex normals
  // where the geometry has them; returns false (keep Ng) otherwise.
  bool shading_normal(unsigned geom, unsigned prim, float u, float v, float n[3]) const {
    const Geometry& g = geometries_[geom];
    if (g.normals.empty()) return false;
    const uint32_t* t = &g.triangles[3 * prim];
    for (int k = 0; k < 3; ++k) {
      n[k] = (1.0f - u - v) * g.normals[3 * t[0] + k] + u * g.normals[3 * t[1] + k] +
             v * g.normals[3 * t[2] + k];
    }
    return true;
  }

 private:
  struct Geometry {
    std::vector<int> material;
    std::vector<uint32_t> ids;
    std::vector<float> normals;       // per vertex, triangles only (may be empty)
    std::vector<uint32_t> triangles;  // kept when normals are
  };
  std::vector<Geometry> geometries_;
  RTCScene scene_ = nullptr;
  bool committed_ = false;
};

}  // namespace celhair::render
