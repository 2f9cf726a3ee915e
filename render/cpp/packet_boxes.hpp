// PacketBoxScene: the span boxes of a field as an Embree user geometry answering
// 16-ray packets (rtcIntersect16 over a 4x4 pixel tile), in two ways: query_packet
// records every overlap of every lane without committing a hit (like SpanBoxScene's
// single-ray query), so traversal visits all boxes each lane crosses; query_first
// commits each nearer entry as a hit, so traversal culls the boxes behind it.
#pragma once

#include <embree3/rtcore.h>

#include <vector>

#include "procedurals/cpp/span_boxes.hpp"
#include "render/cpp/span_capsules.hpp"

namespace celhair::render {

class PacketBoxScene {
 public:
  // `boxes` must outlive this scene (the field's SpanBoxScene).
  explicit PacketBoxScene(const SpanBoxScene& boxes);
  ~PacketBoxScene();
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
  const SpanBoxScene& boxes_;
  RTCScene scene_ = nullptr;
};

}  // namespace celhair::render
