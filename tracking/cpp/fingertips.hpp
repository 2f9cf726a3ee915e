// Fingertip regions in a depth image, after the paper's section 9.1 (steps 1-8):
// the nearest valid pixel seeds a region that grows pixel by pixel (4-neighbours)
// and stops where a pixel's depth exceeds the seed's by more than `threshold` or
// where the outer pixel is nearer than the inner one (by more than
// `rise_tolerance`; 0 in paper mode). The region is masked and the search repeats
// for the next fingertip. Beyond the paper, a region is rejected -- masked, and the
// search goes on (at most `max_seeds` seeds in all) -- when it has fewer than
// `min_pixels` pixels (speckle), is wider than `max_extent` metres (a wall, a
// palm) comes within `border` pixels of the image edge (an object not seen whole) or, with
// `separate`, borders an earlier fingertip's region (the rest of the same bump).
#pragma once

#include <cstdint>
#include <vector>

namespace celhair::tracking {

struct FingertipParams {
  float threshold = 0.015f;     // metres past the seed depth
  float rise_tolerance = 0.0f;  // metres an outer pixel may be nearer than its inner neighbour
  float min_depth = 0.0f;       // valid depth range (metres); 0 / NaN is no data
  float max_depth = 0.0f;       // 0: no upper bound
  int min_pixels = 1;           // smaller regions are speckle
  float max_extent = 0.0f;      // metres; wider regions are rejected (0: no bound)
  float focal = 1.0f;           // pixels, converts the region's box to metres
  int border = 0;               // reject regions within this many pixels of the image border
  bool separate = false;        // reject regions bordering an earlier fingertip's region
  int count = 2;                // fingertips wanted
  int max_seeds = 64;           // seeds tried in all (speckle included)
};

// One region's statistics, in pixel coordinates (u right, v down) and metres.
struct RegionStats {
  double seed_u = -1, seed_v = -1, seed_depth = 0;
  double pixels = 0;
  double mean_u = 0, mean_v = 0, mean_depth = 0;
  double u_min = 0, v_min = 0, u_max = 0, v_max = 0;
};

constexpr uint8_t kRejectedLabel = 255;

// Labels: 0 outside, k for fingertip k (1-based), kRejectedLabel for rejected regions.
// Returns `count` stats (pixels == 0 where no region was found).
std::vector<RegionStats> find_fingertip_regions(const float* depth, int height, int width,
                                                const FingertipParams& params, uint8_t* labels);

}  // namespace celhair::tracking
