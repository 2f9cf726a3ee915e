// Region growing for fingertips (see fingertips.hpp). The valid pixels are sorted
// by depth once per frame (NearestFree) for the nearest-pixel steps; a
// breadth-first queue grows each region. A pixel refused from
// one neighbour may still join from another, so the region is the set of pixels
// reachable from the seed through steps that each satisfy both stopping rules --
// the same set the ring-by-ring numpy reference computes.
#include "tracking/cpp/fingertips.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace celhair::tracking {

namespace {

inline bool valid_depth(float d, const FingertipParams& p) {
  return std::isfinite(d) && d > 0.0f && d >= p.min_depth && (p.max_depth <= 0.0f || d <= p.max_depth);
}

// The valid pixels in order of depth, for step 1 and 5 ("the nearest pixel not yet
// taken"): a counting sort into bins of kBinWidth metres, raster order within a
// bin. Each seed is at least as far as the one before (everything nearer was taken),
// so a cursor walks the bins forward once; inside a bin the exact minimum is found,
// ties going to the first pixel in raster order (as numpy's argmin does).
class NearestFree {
 public:
  static constexpr float kBinWidth = 0.00025f;

  NearestFree(const float* depth, long n, const FingertipParams& p) : depth_(depth) {
    std::vector<uint32_t> valid;
    valid.reserve(static_cast<size_t>(n / 2));
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (long i = 0; i < n; ++i) {
      const float d = depth[i];
      if (!valid_depth(d, p)) continue;
      valid.push_back(static_cast<uint32_t>(i));
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
    if (valid.empty()) return;
    lo_ = lo;
    const size_t bins = std::min<size_t>(static_cast<size_t>((hi - lo) / kBinWidth) + 1, size_t(1) << 20);
    scale_ = static_cast<float>(bins - 1) / std::max(hi - lo, 1e-12f);
    last_bin_ = bins - 1;
    start_.assign(bins + 1, 0);
    for (uint32_t i : valid) ++start_[bin_of(depth[i]) + 1];
    for (size_t b = 0; b < bins; ++b) start_[b + 1] += start_[b];
    order_.resize(valid.size());
    std::vector<uint32_t> fill(start_.begin(), start_.end() - 1);
    for (uint32_t i : valid) order_[fill[bin_of(depth[i])]++] = i;
  }

  long next(const uint8_t* labels) {
    const size_t bins = start_.empty() ? 0 : start_.size() - 1;
    for (; bin_ < bins; ++bin_) {
      long best = -1;
      float best_depth = std::numeric_limits<float>::infinity();
      for (uint32_t k = start_[bin_]; k < start_[bin_ + 1]; ++k) {
        const uint32_t i = order_[k];
        if (labels[i] == 0 && depth_[i] < best_depth) {
          best_depth = depth_[i];
          best = i;
        }
      }
      if (best >= 0) return best;
    }
    return -1;
  }

 private:
  size_t bin_of(float d) const { return std::min(static_cast<size_t>((d - lo_) * scale_), last_bin_); }

  const float* depth_;
  float lo_ = 0.0f, scale_ = 1.0f;
  size_t last_bin_ = 0;
  std::vector<uint32_t> start_, order_;
  size_t bin_ = 0;
};

}  // namespace

std::vector<RegionStats> find_fingertip_regions(const float* depth, int height, int width,
                                                const FingertipParams& params, uint8_t* labels) {
  const long n = static_cast<long>(height) * width;
  for (long i = 0; i < n; ++i) labels[i] = 0;
  std::vector<RegionStats> out(static_cast<size_t>(params.count > 0 ? params.count : 0));
  std::vector<long> queue;
  queue.reserve(4096);
  int found = 0;
  NearestFree nearest(depth, n, params);
  for (int attempt = 0; attempt < params.max_seeds && found < params.count; ++attempt) {
    const long seed = nearest.next(labels);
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

}  // namespace celhair::tracking
