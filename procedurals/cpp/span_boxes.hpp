// SpanBoxScene: an Embree scene of axis-aligned boxes, one per skeleton span (the
// Bezier control-point box grown by the span's largest radius, paper section 6.3).
//
// It answers "which boxes does this ray cross, and over which t interval?": every
// overlap is recorded without committing a hit, so traversal goes on through all
// of them, and the result is sorted by (t_enter, box id). The marcher walks the
// union of those intervals; the field evaluator asks the same scene for spans near
// a point.
#pragma once

#include <embree3/rtcore.h>

#include <cstdint>
#include <vector>

namespace celhair::procedurals {

struct Box {
  float lo[3];
  float hi[3];
};

// What every ray query of a SpanBoxScene's Embree scene passes: the scene's one user
// geometry hands each query to the intersect callback its context names, so the
// field's overlap queries and the renderer's packet queries (render/cpp/packet_boxes)
// share one BVH rather than building the same one twice.
struct BoxQueryContext {
  RTCIntersectContext context;  // first: Embree passes a pointer to it
  RTCIntersectFunctionN intersect;
};

struct BoxHit {
  uint32_t id;
  float t_enter;
  float t_exit;
};

class SpanBoxScene {
 public:
  // boxes: count * 6 floats (min x, y, z, max x, y, z).
  SpanBoxScene(const float* boxes, size_t count);
  ~SpanBoxScene();
  SpanBoxScene(const SpanBoxScene&) = delete;
  SpanBoxScene& operator=(const SpanBoxScene&) = delete;

  size_t size() const { return boxes_.size(); }
  const Box& box(size_t i) const { return boxes_[i]; }
  RTCScene scene() const { return scene_; }

  // Appends every box crossed by origin + t * dir for t in [tnear, tfar] to `out`
  // (cleared first), sorted by (t_enter, id). dir need not be normalised.
  void query_ray(const float origin[3], const float dir[3], float tnear, float tfar,
                 std::vector<BoxHit>& out) const;

  // Appends the ids of every box that contains `p` (within the bounds padding) to
  // `out` (cleared first), in increasing id order.
  void query_point(const float p[3], std::vector<uint32_t>& out) const;

  // Appends the ids of every box that overlaps the box [lo, hi] (within the bounds
  // padding) to `out` (cleared first), in increasing id order.
  void query_box(const float lo[3], const float hi[3], std::vector<uint32_t>& out) const;

  // Slab test of one ray against box `id`; returns false when they do not overlap
  // within [tnear, tfar]. Touching counts as overlapping (t_enter == t_exit).
  bool clip_ray(uint32_t id, const float origin[3], const float inv_dir[3], float tnear, float tfar,
                float& t_enter, float& t_exit) const;

  static constexpr float kBoundsPad = 1e-6f;

  // How much a box coordinate is grown in the Embree bounds: Embree drops rays that
  // only touch a box, so every bound is padded a little and callbacks clip exactly.
  static float bounds_pad(float v) { return kBoundsPad * (1.0f + (v < 0 ? -v : v)); }
  // Writes box `id`, padded, into an Embree bounds record.
  void padded_bounds(size_t id, RTCBounds* out) const {
    const Box& b = boxes_[id];
    out->lower_x = b.lo[0] - bounds_pad(b.lo[0]);
    out->lower_y = b.lo[1] - bounds_pad(b.lo[1]);
    out->lower_z = b.lo[2] - bounds_pad(b.lo[2]);
    out->upper_x = b.hi[0] + bounds_pad(b.hi[0]);
    out->upper_y = b.hi[1] + bounds_pad(b.hi[1]);
    out->upper_z = b.hi[2] + bounds_pad(b.hi[2]);
  }

 private:
  std::vector<Box> boxes_;
  RTCScene scene_ = nullptr;
};

}  // namespace celhair::procedurals
