// Ring normals of the hair model (sim/hair_model.py ring_frames): along each curve the
// normal is carried from node to node by projection onto the next node's normal plane,
// so the aux-mass rings of neighbouring nodes stay aligned. The recurrence is
// sequential along a curve, so it runs here rather than as a numpy loop over the node
// index (one Python iteration per node of the longest curve).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

namespace celhair::sim {

// tangent, normal: (N, 3) row-major; curves of counts[c] nodes in order; start: (C, 3),
// the unnormalised first normal of each curve. A normal that degenerates (a tangent
// parallel to the carried one) is cross(t, up), or cross(t, x) where t is near up.
inline void carry_ring_normals(const double* tangent, const int64_t* counts, size_t n_curves,
                               const double* start, const double up[3], double* normal) {
  size_t node = 0;
  for (size_t c = 0; c < n_curves; ++c) {
    double prev[3] = {start[3 * c], start[3 * c + 1], start[3 * c + 2]};
    for (int64_t k = 0; k < counts[c]; ++k, ++node) {
      const double* t = tangent + 3 * node;
      const double along = prev[0] * t[0] + prev[1] * t[1] + prev[2] * t[2];
      double p[3] = {prev[0] - t[0] * along, prev[1] - t[1] * along, prev[2] - t[2] * along};
      const double norm = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
      if (norm > 1e-12) {
        for (int d = 0; d < 3; ++d) p[d] /= norm;
      } else {
        const bool near_up = !(std::fabs(t[0] * up[0] + t[1] * up[1] + t[2] * up[2]) < 0.9);
        const double r[3] = {near_up ? 1.0 : up[0], near_up ? 0.0 : up[1], near_up ? 0.0 : up[2]};
        p[0] = t[1] * r[2] - t[2] * r[1];
        p[1] = t[2] * r[0] - t[0] * r[2];
        p[2] = t[0] * r[1] - t[1] * r[0];
        const double len = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        for (int d = 0; d < 3; ++d) p[d] /= len;
      }
      for (int d = 0; d < 3; ++d) normal[3 * node + d] = prev[d] = p[d];
    }
  }
}

}  // namespace celhair::sim
