// Region growing for fingertips (see fingertips.hpp). One pass finds the nearest
// free valid pixel; a breadth-first queue grows the region. A pixel refused from
// one neighbour may still join from another, so the region is the set of pixels
// reachable from the seed through steps that each satisfy both stopping rules --
// the same set the ring-by-ring numpy reference computes.
#include "tracking/cpp/fingertips.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace celhair {

namespace {

inline bool valid_depth(float d, const FingertipParams& p) {
  return std::isfinite(d) && d > 0.0f && d >= p.min_depth && (p.max_depth <= 0.0f || d <= p.max_depth);
}

// Index of the nearest valid unlabelled pixel, or -1 (first in raster order on ties).
long nearest_free(const float* depth, const uint8_t* labels, long n, const FingertipParams& p) {
  long best = -1;
  float best_depth = std::numeric_limits<float>::infinity();
  for (long i = 0; i < n; ++i) {
    const float d = depth[i];
    if (labels[i] == 0 && d < best_depth && valid_depth(d, p)) {
      best_depth = d;
      best = i;
    }
  }
  return best;
}

}  // namespace

std::vector<RegionStats> find_fingertip_regions(const float* depth, int height, int width,
                                                const FingertipParams& params, uint8_t* labels) {
  const long n = static_cast<long>(height) * width;
  for (long i = 0; i < n; ++i) labels[i] = 0;
  std::vector<RegionStats> out(static_cast<size_t>(params.count > 0 ? params.count : 0));
  std::vector<long> queue;
  queue.reserve(4096);
  int found = 0;
  for (int attempt = 0; attempt < params.max_seeds && found < params.count; ++attempt) {
    const long seed = nearest_free(depth, labels, n, params);
    if (seed < 0) break;
    const float seed_depth = depth[seed];
    const float limit = seed_depth + params.threshold;
    // Grow with a provisional label; relabel below once the size is known.
    const uint8_t label = static_cast<uint8_t>(found + 1);
    bool touches_earlier = false;
    queue.clear();
    queue.push_back(seed);
    labels[seed] = label;
    for (size_t head = 0; head < queue.size(); ++head) {
      const long q = queue[head];
      const int qv = static_cast<int>(q / width), qu = static_cast<int>(q % width);
      const float inner = depth[q] - params.rise_tolerance;
      const long neighbours[4] = {qu > 0 ? q - 1 : -1, qu + 1 < width ? q + 1 : -1, qv > 0 ? q - width : -1,
                                  qv + 1 < height ? q + width : -1};
      for (long p : neighbours) {
        if (p < 0) continue;
        if (labels[p] != 0) {
          if (labels[p] < label) touches_earlier = true;
          continue;
        }
        const float d = depth[p];
        if (!valid_depth(d, params) || d > limit || d < inner) continue;
        labels[p] = label;
        queue.push_back(p);
      }
    }
    double su = 0, sv = 0, sz = 0;
    int u0 = width, v0 = height, u1 = -1, v1 = -1;
    for (long p : queue) {
      const int pv = static_cast<int>(p / width), pu = static_cast<int>(p % width);
      su += pu;
      sv += pv;
      sz += depth[p];
      if (pu < u0) u0 = pu;
      if (pu > u1) u1 = pu;
      if (pv < v0) v0 = pv;
      if (pv > v1) v1 = pv;
    }
    const double pixels = static_cast<double>(queue.size());
    const double mean_depth = sz / pixels;
    const double extent = (std::max(u1 - u0, v1 - v0) + 1) * mean_depth / params.focal;
    const bool speckle = static_cast<int>(queue.size()) < params.min_pixels;
    const bool too_wide = params.max_extent > 0.0f && extent > params.max_extent;
    const int b = params.border;
    const bool on_border = b > 0 && (u0 < b || v0 < b || u1 >= width - b || v1 >= height - b);
    const bool joined = params.separate && touches_earlier;
    if (speckle || too_wide || on_border || joined) {
      for (long p : queue) labels[p] = kRejectedLabel;
      continue;
    }
    RegionStats& s = out[static_cast<size_t>(found)];
    s.seed_u = static_cast<double>(seed % width);
    s.seed_v = static_cast<double>(seed / width);
    s.seed_depth = seed_depth;
    s.pixels = pixels;
    s.mean_u = su / s.pixels;
    s.mean_v = sv / s.pixels;
    s.mean_depth = mean_depth;
    s.u_min = u0;
    s.v_min = v0;
    s.u_max = u1;
    s.v_max = v1;
    ++found;
  }
  return out;
}

}  // namespace celhair
