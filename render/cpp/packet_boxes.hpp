// PacketBoxScene: the span boxes of a field (its SpanBoxScene's Embree scene, whose
// BVH it shares through BoxQueryContext) answering 16-ray packets (rtcIntersect16
// over a 4x4 pixel tile), in two ways: query_packet
// records every overlap of every lane without committing a hit (like SpanBoxScene's
// single-ray query), so traversal visits all boxes each lane crosses; query_first
// commits each nearer entry as a hit, so traversal culls the boxes behind it.
#pragma once

#include <embree3/rtcore.h>

#include <vector>

#include "procedurals/cpp/span_boxes.hpp"
#include "render/cpp/span_capsules.hpp"

namespace celhair::render {

// Lane i of a ray packet: origin o, unit direction d over [tnear, tfar], no hit yet.
inline void set_lane(RTCRayHit16& rays, int i, const float o[3], const float d[3], float tnear, float tfar) {
  rays.ray.org_x[i] = o[0];
  rays.ray.org_y[i] = o[1];
  rays.ray.org_z[i] = o[2];
  rays.ray.dir_x[i] = d[0];
  rays.ray.dir_y[i] = d[1];
  rays.ray.dir_z[i] = d[2];
  rays.ray.tnear[i] = tnear;
  rays.ray.tfar[i] = tfar;
  rays.ray.time[i] = 0.0f;
  rays.ray.mask[i] = 0xFFFFFFFFu;
  rays.ray.id[i] = static_cast<unsigned>(i);
  rays.ray.flags[i] = 0;
  rays.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
  rays.hit.primID[i] = RTC_INVALID_GEOMETRY_ID;
  rays.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
}

// How many rays the packet queries clip at a time: 0 the widest this CPU runs (8 with
// AVX2, else 4 with SSE2), or at most 8, 4 or 1 (one ray at a time); returns the width
// now in use. Every width gives the same intervals, bit for bit: tests compare them.
int set_box_clip_width(int width);

class PacketBoxScene {
 public:
  // `boxes` must outlive this scene (the field's SpanBoxScene).
  explicit PacketBoxScene(const SpanBoxScene& boxes);
  PacketBoxScene(const PacketBoxScene&) = delete;
  PacketBoxScene& operator=(const PacketBoxScene&) = delete;

  const SpanBoxScene& boxes() const { return boxes_; }

  // For each valid lane (valid[i] == -1) of `rays` (ray.id must be the lane index),
  // fills lanes[i] with every box it crosses within [tnear, tfar], sorted by
  // (t_enter, id) when `sorted` (else in traversal order). Invalid lanes are left empty.
  // With `capsules` (one per span), each box interval is also clipped to its span's
  // capsule (clip_capsule) inside the callback, and boxes left empty are dropped.
  void query_packet(const int* valid, RTCRayHit16& rays, std::vector<BoxHit> lanes[16], bool sorted = true,
                    const std::vector<Capsule>* capsules = nullptr) const;
  // For each valid lane, first[i] = the smallest entry t of a box (clipped to its
  // capsule when `capsules` is given) within [tnear, tfar], INFINITY if none: a
  // closest-hit query (each found entry shortens the ray, so Embree culls what lies
  // beyond). rays.ray.tfar is left shortened; hit fields are overwritten.
  void query_first(const int* valid, RTCRayHit16& rays, const std::vector<Capsule>* capsules,
                   float first[16]) const;

 private:
  // One rtcIntersect16 over the packet with either per-lane hit lists or first entries.
  void trace(const int* valid, RTCRayHit16& rays, std::vector<BoxHit>* lanes, float* first,
             const std::vector<Capsule>* capsules) const;
  const SpanBoxScene& boxes_;  // its Embree scene is the one traced (BoxQueryContext)
};

}  // namespace celhair::render
