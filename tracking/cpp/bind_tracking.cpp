// Python bindings of celhair._core.tracking: fingertip region growing.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <vector>

#include "celhair/cpp/nb_helpers.hpp"
#include "tracking/cpp/fingertips.hpp"

namespace celhair::tracking {

using DepthImage = In<float, -1, -1>;
using LabelImage = Out<uint8_t, -1, -1>;

// Fills `labels` and returns (count, 11) float64 region statistics: seed_u, seed_v,
// seed_depth, pixels, mean_u, mean_v, mean_depth, u_min, v_min, u_max, v_max.
static nb::ndarray<nb::numpy, double> fingertip_regions(DepthImage depth, LabelImage labels, float threshold,
                                                        float rise_tolerance, float min_depth,
                                                        float max_depth, int min_pixels, float max_extent,
                                                        float focal, int border, bool separate, int count,
                                                        int max_seeds) {
  const int height = static_cast<int>(depth.shape(0)), width = static_cast<int>(depth.shape(1));
  if (labels.shape(0) != depth.shape(0) || labels.shape(1) != depth.shape(1))
    throw nb::value_error("labels must have the depth image's shape");
  if (count < 0 || count > 250) throw nb::value_error("count must be in [0, 250]");
  if (!(focal > 0.0f)) throw nb::value_error("focal must be positive");
  FingertipParams p;
  p.threshold = threshold;
  p.rise_tolerance = rise_tolerance;
  p.min_depth = min_depth;
  p.max_depth = max_depth;
  p.min_pixels = min_pixels;
  p.max_extent = max_extent;
  p.focal = focal;
  p.border = border;
  p.separate = separate;
  p.count = count;
  p.max_seeds = max_seeds;
  std::vector<RegionStats> stats;
  {
    nb::gil_scoped_release release;
    stats = find_fingertip_regions(depth.data(), height, width, p, labels.data());
  }
  std::vector<double> table;
  table.reserve(stats.size() * 11);
  for (const RegionStats& s : stats) {
    const double row[11] = {s.seed_u,     s.seed_v, s.seed_depth, s.pixels, s.mean_u, s.mean_v,
                            s.mean_depth, s.u_min,  s.v_min,      s.u_max,  s.v_max};
    table.insert(table.end(), row, row + 11);
  }
  return to_numpy(std::move(table), {stats.size(), size_t(11)});
}

void bind_tracking(nb::module_& m) {
  m.doc() = "celhair tracking kernels in C++: fingertip region growing (paper section 9.1).";
  m.def("fingertip_regions", &fingertip_regions, nb::arg("depth"), nb::arg("labels"), nb::arg("threshold"),
        nb::arg("rise_tolerance"), nb::arg("min_depth"), nb::arg("max_depth"), nb::arg("min_pixels"),
        nb::arg("max_extent"), nb::arg("focal"), nb::arg("border"), nb::arg("separate"), nb::arg("count"),
        nb::arg("max_seeds"),
        "Fingertip regions of a float32 depth image in metres (section 9.1); fills the uint8 label image "
        "and returns (count, 11) statistics.");
}

}  // namespace celhair::tracking
