// Python bindings of celhair._core.procedurals: the span box scene.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include <cmath>
#include <limits>
#include <vector>

#include "celhair/cpp/parallel.hpp"
#include "procedurals/cpp/span_boxes.hpp"

namespace nb = nanobind;

namespace celhair {

using FloatRows3 = nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using FloatRows6 = nb::ndarray<const float, nb::shape<-1, 6>, nb::c_contig, nb::device::cpu>;

template <class T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& values) {
  auto* owned = new std::vector<T>(std::move(values));
  nb::capsule deleter(owned, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T>(owned->data(), {owned->size()}, deleter);
}

// Returns (offsets, ids, t_enter, t_exit) in CSR form: the hits of ray i are
// entries offsets[i]..offsets[i+1], sorted by (t_enter, id).
static nb::tuple query_rays(const SpanBoxScene& scene, FloatRows3 origins, FloatRows3 directions, float tnear,
                            float tfar, int threads) {
  const size_t n = origins.shape(0);
  if (directions.shape(0) != n) throw nb::value_error("origins and directions must have the same length");
  std::vector<std::vector<BoxHit>> per_ray(n);
  {
    nb::gil_scoped_release release;
    const float* o = origins.data();
    const float* d = directions.data();
    parallel_for(n, threads, 256, [&](size_t begin, size_t end) {
      for (size_t i = begin; i < end; ++i) scene.query_ray(o + 3 * i, d + 3 * i, tnear, tfar, per_ray[i]);
    });
  }
  std::vector<int64_t> offsets(n + 1, 0);
  for (size_t i = 0; i < n; ++i) offsets[i + 1] = offsets[i] + static_cast<int64_t>(per_ray[i].size());
  const size_t total = static_cast<size_t>(offsets[n]);
  std::vector<uint32_t> ids(total);
  std::vector<float> t_enter(total), t_exit(total);
  for (size_t i = 0; i < n; ++i) {
    size_t k = static_cast<size_t>(offsets[i]);
    for (const BoxHit& h : per_ray[i]) {
      ids[k] = h.id;
      t_enter[k] = h.t_enter;
      t_exit[k] = h.t_exit;
      ++k;
    }
  }
  return nb::make_tuple(to_numpy(std::move(offsets)), to_numpy(std::move(ids)), to_numpy(std::move(t_enter)),
                        to_numpy(std::move(t_exit)));
}

// Returns (offsets, ids): the boxes containing point i are ids[offsets[i]:offsets[i+1]].
static nb::tuple query_points(const SpanBoxScene& scene, FloatRows3 points, int threads) {
  const size_t n = points.shape(0);
  std::vector<std::vector<uint32_t>> per_point(n);
  {
    nb::gil_scoped_release release;
    const float* p = points.data();
    parallel_for(n, threads, 1024, [&](size_t begin, size_t end) {
      for (size_t i = begin; i < end; ++i) scene.query_point(p + 3 * i, per_point[i]);
    });
  }
  std::vector<int64_t> offsets(n + 1, 0);
  for (size_t i = 0; i < n; ++i) offsets[i + 1] = offsets[i] + static_cast<int64_t>(per_point[i].size());
  std::vector<uint32_t> ids;
  ids.reserve(static_cast<size_t>(offsets[n]));
  for (auto& v : per_point) ids.insert(ids.end(), v.begin(), v.end());
  return nb::make_tuple(to_numpy(std::move(offsets)), to_numpy(std::move(ids)));
}

void bind_procedurals(nb::module_& m) {
  m.doc() = "Skeleton procedurals in C++: span boxes in Embree.";
  nb::class_<SpanBoxScene>(m, "SpanBoxScene",
                           "Embree scene of axis-aligned span boxes answering per-ray overlap queries.")
      .def(
          "__init__",
          [](SpanBoxScene* self, FloatRows6 boxes) {
            new (self) SpanBoxScene(boxes.data(), boxes.shape(0));
          },
          nb::arg("boxes"), "boxes: float32 (M, 6) rows of (min x, y, z, max x, y, z).")
      .def("__len__", &SpanBoxScene::size)
      .def("query_rays", &query_rays, nb::arg("origins"), nb::arg("directions"), nb::arg("tnear") = 0.0f,
           nb::arg("tfar") = std::numeric_limits<float>::infinity(), nb::arg("threads") = 0,
           "Every box each ray crosses: (offsets, ids, t_enter, t_exit), CSR by ray, sorted by (t_enter, id).")
      .def("query_points", &query_points, nb::arg("points"), nb::arg("threads") = 0,
           "Every box containing each point: (offsets, ids), CSR by point, ids increasing.");
}

}  // namespace celhair
