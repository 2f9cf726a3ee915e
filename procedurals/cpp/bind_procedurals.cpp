// Python bindings of celhair._core.procedurals: the span box scene, splines and the
// blobby field, evaluated in batches with the GIL released across threads.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <vector>

#include "celhair/cpp/nb_helpers.hpp"
#include "celhair/cpp/parallel.hpp"
#include "procedurals/cpp/field.hpp"
#include "procedurals/cpp/field_options.hpp"
#include "procedurals/cpp/kernel.hpp"
#include "procedurals/cpp/span_boxes.hpp"

namespace celhair::procedurals {

using FloatRows3 = In<float, -1, 3>;
using FloatRows6 = In<float, -1, 6>;
using FloatVec = In<float, -1>;
using IntVec = In<int, -1>;
using UIntVec = In<uint32_t, -1>;
using DoubleVec = In<double, -1>;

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

static nb::ndarray<nb::numpy, float> field_values(const BlobbyField& field, FloatRows3 points, int threads) {
  const size_t n = points.shape(0);
  std::vector<float> out(n);
  {
    nb::gil_scoped_release release;
    const float* p = points.data();
    parallel_for(n, threads, 512, [&](size_t begin, size_t end) {
      std::vector<uint32_t> scratch;
      for (size_t i = begin; i < end; ++i) out[i] = field.eval_point(p + 3 * i, scratch, nullptr);
    });
  }
  return to_numpy(std::move(out));
}

static nb::tuple field_value_grad(const BlobbyField& field, FloatRows3 points, int threads) {
  const size_t n = points.shape(0);
  std::vector<float> values(n), grads(3 * n);
  {
    nb::gil_scoped_release release;
    const float* p = points.data();
    parallel_for(n, threads, 512, [&](size_t begin, size_t end) {
      std::vector<uint32_t> scratch;
      for (size_t i = begin; i < end; ++i)
        values[i] = field.eval_point(p + 3 * i, scratch, grads.data() + 3 * i);
    });
  }
  return nb::make_tuple(to_numpy(std::move(values)), to_numpy(std::move(grads), {n, 3}));
}

// Candidate spans of segment [a, b]: the boxes the segment meets, ascending ids.
static void segment_spans(const BlobbyField& field, const float* a, const float* b, std::vector<BoxHit>& hits,
                          std::vector<uint32_t>& ids) {
  const float dir[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  if (dir[0] == 0.0f && dir[1] == 0.0f && dir[2] == 0.0f) {
    field.boxes().query_point(a, ids);
    return;
  }
  field.boxes().query_ray(a, dir, 0.0f, 1.0f, hits);
  ids.clear();
  for (const BoxHit& h : hits) ids.push_back(h.id);
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
}

static nb::ndarray<nb::numpy, float> field_lipschitz(const BlobbyField& field, FloatRows3 a, FloatRows3 b,
                                                     int threads) {
  const size_t n = a.shape(0);
  if (b.shape(0) != n) throw nb::value_error("a and b must have the same length");
  std::vector<float> out(n);
  {
    nb::gil_scoped_release release;
    parallel_for(n, threads, 256, [&](size_t begin, size_t end) {
      std::vector<BoxHit> hits;
      std::vector<uint32_t> ids;
      for (size_t i = begin; i < end; ++i) {
        segment_spans(field, a.data() + 3 * i, b.data() + 3 * i, hits, ids);
        out[i] = field.lipschitz(a.data() + 3 * i, b.data() + 3 * i, ids.data(), ids.size());
      }
    });
  }
  return to_numpy(std::move(out));
}

static nb::ndarray<nb::numpy, uint32_t> field_dominant(const BlobbyField& field, FloatRows3 points,
                                                       int threads) {
  const size_t n = points.shape(0);
  std::vector<uint32_t> out(n);
  {
    nb::gil_scoped_release release;
    parallel_for(n, threads, 512, [&](size_t begin, size_t end) {
      std::vector<uint32_t> ids;
      for (size_t i = begin; i < end; ++i) {
        field.boxes().query_point(points.data() + 3 * i, ids);
        out[i] = field.dominant_curve(points.data() + 3 * i, ids.data(), ids.size());
      }
    });
  }
  return to_numpy(std::move(out));
}

// Closest point on span ids[i] to points[i]: (t, distance). `reference`: the exact
// method's reference refinement (closest_point_exhaustive), for its tests.
// `together`: runs of rows with the same point (up to kClosestBatch) are found by one
// closest_points_exact call, as a field evaluation finds them.
static nb::tuple field_closest(const BlobbyField& field, FloatRows3 points, UIntVec ids, bool reference,
                               bool together) {
  const size_t n = points.shape(0);
  if (ids.shape(0) != n) throw nb::value_error("points and span ids must have the same length");
  if (together && (reference || field.options().distance != DistanceMethod::Exact))
    throw nb::value_error("together needs the exact distance and no reference");
  std::vector<double> t(n), d(n);
  const float* xyz = points.data();
  for (size_t i = 0; i < n;) {
    const double p[3] = {xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]};
    size_t end = i + 1;
    if (together)
      while (end < n && end - i < kClosestBatch && xyz[3 * end] == xyz[3 * i] &&
             xyz[3 * end + 1] == xyz[3 * i + 1] && xyz[3 * end + 2] == xyz[3 * i + 2])
        ++end;
    const Span* spans[kClosestBatch];
    ClosestPoint found[kClosestBatch];
    for (size_t k = i; k < end; ++k) {
      if (ids.data()[k] >= field.span_count()) throw nb::index_error("span id out of range");
      spans[k - i] = &field.span(ids.data()[k]);
    }
    if (together)
      closest_points_exact(spans, end - i, p, found);
    else
      found[0] = reference ? closest_point_exhaustive(*spans[0], p) : field.closest(ids.data()[i], p);
    for (size_t k = i; k < end; ++k) {
      t[k] = found[k - i].t;
      d[k] = found[k - i].distance;
    }
    i = end;
  }
  return nb::make_tuple(to_numpy(std::move(t)), to_numpy(std::move(d)));
}

static nb::ndarray<nb::numpy, double> span_table(const BlobbyField& field, bool bezier) {
  const size_t m = field.span_count();
  std::vector<double> out(m * kChannels * 4);
  for (size_t i = 0; i < m; ++i) {
    const Span& s = field.span(static_cast<uint32_t>(i));
    for (int ch = 0; ch < kChannels; ++ch)
      for (int k = 0; k < 4; ++k) out[(i * kChannels + ch) * 4 + k] = bezier ? s.bez[ch][k] : s.coef[ch][k];
  }
  return to_numpy(std::move(out), {m, size_t(kChannels), 4});
}

static nb::ndarray<nb::numpy, float> span_boxes(const BlobbyField& field) {
  const size_t m = field.span_count();
  std::vector<float> out(6 * m);
  for (size_t i = 0; i < m; ++i) {
    const Box& b = field.boxes().box(i);
    for (int k = 0; k < 3; ++k) {
      out[6 * i + k] = b.lo[k];
      out[6 * i + 3 + k] = b.hi[k];
    }
  }
  return to_numpy(std::move(out), {m, 6});
}

// iso_fraction (kernel.hpp) of every weight, in the weights' precision.
template <class T>
nb::ndarray<nb::numpy, T> iso_fractions(In<T, -1> weight, double threshold) {
  std::vector<T> out(weight.shape(0));
  for (size_t i = 0; i < out.size(); ++i) out[i] = iso_fraction(weight.data()[i], static_cast<T>(threshold));
  return to_numpy(std::move(out));
}

// Skeleton arrays as every field constructor takes them: one radius and weight a point,
// counts summing to the points.
static void check_curve_arrays(FloatRows3 points, IntVec counts, FloatVec radius, FloatVec weight) {
  const size_t n = points.shape(0);
  if (radius.shape(0) != n || weight.shape(0) != n)
    throw nb::value_error("radius and weight need one value per point");
  int64_t total = 0;
  for (size_t c = 0; c < counts.shape(0); ++c) total += counts.data()[c];
  if (total != static_cast<int64_t>(n)) throw nb::value_error("counts must sum to the number of points");
}

// The spans of skeleton curves without a field (the editor's overlay samples their
// splines): power-form coefficients (M, 5, 4) as a BlobbyField's span_coefficients,
// and each span's curve (M,).
static nb::tuple spline_spans(FloatRows3 points, IntVec counts, FloatVec radius, FloatVec weight,
                              const std::string& spline) {
  check_curve_arrays(points, counts, radius, weight);
  const SplineKind kind = spline_kind(spline);
  std::vector<Span> spans;
  {
    nb::gil_scoped_release release;
    spans = build_spans(points.data(), counts.data(), counts.shape(0), radius.data(), weight.data(), kind);
  }
  const size_t m = spans.size();
  std::vector<double> coef(m * kChannels * 4);
  std::vector<uint32_t> curve(m);
  for (size_t i = 0; i < m; ++i) {
    for (int ch = 0; ch < kChannels; ++ch)
      for (int k = 0; k < 4; ++k) coef[(i * kChannels + ch) * 4 + k] = spans[i].coef[ch][k];
    curve[i] = spans[i].curve;
  }
  return nb::make_tuple(to_numpy(std::move(coef), {m, size_t(kChannels), 4}), to_numpy(std::move(curve)));
}

void bind_procedurals(nb::module_& m) {
  m.doc() = "Skeleton procedurals in C++: splines, span boxes in Embree, the blobby field.";
  const char* iso_doc =
      "x with f_density(x) * weight = threshold for every weight (0 where weight <= threshold): the iso "
      "radius "
      "of an isolated skeleton as a fraction of its radius, in the weights' precision (float32 or float64).";
  m.def("iso_fraction", &iso_fractions<float>, nb::arg("weight"), nb::arg("threshold"), iso_doc);
  m.def("iso_fraction", &iso_fractions<double>, nb::arg("weight"), nb::arg("threshold"), iso_doc);
  m.def(
      "spline_spans", &spline_spans, nb::arg("points"), nb::arg("counts"), nb::arg("radius"),
      nb::arg("weight"), nb::arg("spline"),
      "The curves' spans without a field: (coefficients (M, 5, 4) float64 as BlobbyField.span_coefficients, "
      "curve (M,) uint32).");
  nb::class_<SpanBoxScene>(m, "SpanBoxScene",
                           "Embree scene of axis-aligned span boxes answering per-ray overlap queries.")
      .def(
          "__init__",
          [](SpanBoxScene* self, FloatRows6 boxes) { new (self) SpanBoxScene(boxes.data(), boxes.shape(0)); },
          nb::arg("boxes"), "boxes: float32 (M, 6) rows of (min x, y, z, max x, y, z).")
      .def("__len__", &SpanBoxScene::size)
      .def(
          "query_rays", &query_rays, nb::arg("origins"), nb::arg("directions"), nb::arg("tnear") = 0.0f,
          nb::arg("tfar") = std::numeric_limits<float>::infinity(), nb::arg("threads") = 0,
          "Every box each ray crosses: (offsets, ids, t_enter, t_exit), CSR by ray, sorted by (t_enter, id).")
      .def("query_points", &query_points, nb::arg("points"), nb::arg("threads") = 0,
           "Every box containing each point: (offsets, ids), CSR by point, ids increasing.")
      .def(
          "query_box",
          [](const SpanBoxScene& scene, std::tuple<float, float, float> lo,
             std::tuple<float, float, float> hi) {
            const float l[3] = {std::get<0>(lo), std::get<1>(lo), std::get<2>(lo)};
            const float h[3] = {std::get<0>(hi), std::get<1>(hi), std::get<2>(hi)};
            std::vector<uint32_t> ids;
            scene.query_box(l, h, ids);
            return to_numpy(std::move(ids));
          },
          nb::arg("lo"), nb::arg("hi"), "Ids of every box overlapping the box [lo, hi], increasing.");
  m.def(
      "spline_coefficients",
      [](DoubleVec values, const std::string& spline) {
        std::vector<double> c = spline_coefficients(values.data(), values.shape(0), spline_kind(spline));
        const size_t spans = c.size() / 4;
        return to_numpy(std::move(c), {spans, 4});
      },
      nb::arg("values"), nb::arg("spline") = "naturalCubic",
      "Power-form coefficients (a, b, c, d) of every span of one channel of one curve: (spans, 4).");

  nb::class_<BlobbyField>(
      m, "BlobbyField",
      "The blobby field of many skeleton curves (eq. 9) with its gradient and Lipschitz bounds.")
      .def(
          "__init__",
          [](BlobbyField* self, FloatRows3 points, IntVec counts, FloatVec radius, FloatVec weight,
             float threshold, const std::string& spline, const std::string& distance,
             const std::string& primitive, int threads) {
            check_curve_arrays(points, counts, radius, weight);
            const SplineKind kind = spline_kind(spline);
            const FieldOptions options = field_options(distance, primitive);
            nb::gil_scoped_release release;
            new (self) BlobbyField(points.data(), counts.data(), counts.shape(0), radius.data(),
                                   weight.data(), threshold, kind, options, threads);
          },
          nb::arg("points"), nb::arg("counts"), nb::arg("radius"), nb::arg("weight"), nb::arg("threshold"),
          nb::arg("spline") = "naturalCubic", nb::arg("distance") = "exact", nb::arg("primitive") = "curve",
          nb::arg("threads") = 0,
          "points float32 (N, 3) world space, counts int32 (C,), radius/weight float32 (N,); threads: "
          "how many build it (0: every CPU), the same field for any number.")
      .def(
          "with_changed_curves",
          [](const BlobbyField& previous, FloatRows3 points, IntVec counts, FloatVec radius, FloatVec weight,
             float threshold, nb::ndarray<const uint32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu> changed,
             int threads) {
            check_curve_arrays(points, counts, radius, weight);
            nb::gil_scoped_release release;
            return new BlobbyField(previous, points.data(), counts.data(), counts.shape(0), radius.data(),
                                   weight.data(), threshold, changed.data(), changed.shape(0), threads);
          },
          nb::arg("points"), nb::arg("counts"), nb::arg("radius"), nb::arg("weight"), nb::arg("threshold"),
          nb::arg("changed"), nb::arg("threads") = 0, nb::rv_policy::take_ownership,
          "This field with the curves `changed` (uint32 curve indices) rebuilt from the new arrays (all "
          "curves', the others as here): evaluates exactly as BlobbyField(points, ...) with this field's "
          "spline and options, and builds only what the changed curves touch.")
      .def_prop_ro("span_count", &BlobbyField::span_count)
      .def_prop_ro("curve_count", &BlobbyField::curve_count)
      .def_prop_ro("threshold", &BlobbyField::threshold)
      .def_prop_ro("boxes", &BlobbyField::boxes, nb::rv_policy::reference_internal,
                   "The SpanBoxScene of the span boxes (box id == span id).")
      .def_prop_ro(
          "span_curves",
          [](const BlobbyField& f) {
            std::vector<uint32_t> out(f.span_count());
            for (size_t i = 0; i < out.size(); ++i) out[i] = f.span_curve(static_cast<uint32_t>(i));
            return to_numpy(std::move(out));
          },
          nb::rv_policy::move, "Global curve index of every span.")
      .def_prop_ro("span_boxes", &span_boxes, nb::rv_policy::move,
                   "(M, 6) float32 box rows (min xyz, max xyz), grown by the radius.")
      .def_prop_ro(
          "span_coefficients", [](const BlobbyField& f) { return span_table(f, false); }, nb::rv_policy::move,
          "(M, 5, 4) power-form coefficients (a, b, c, d) of x, y, z, radius, weight per span.")
      .def_prop_ro(
          "span_bezier", [](const BlobbyField& f) { return span_table(f, true); }, nb::rv_policy::move,
          "(M, 5, 4) Bezier control points v0..v3 of x, y, z, radius, weight per span.")
      .def(
          "candidates",
          [](const BlobbyField& f, FloatRows3 points) {
            const size_t n = points.shape(0);
            std::vector<int64_t> offsets(n + 1, 0);
            std::vector<uint32_t> ids, one;
            {
              nb::gil_scoped_release release;
              for (size_t i = 0; i < n; ++i) {
                f.candidates(points.data() + 3 * i, one);
                ids.insert(ids.end(), one.begin(), one.end());
                offsets[i + 1] = static_cast<int64_t>(ids.size());
              }
            }
            return nb::make_tuple(to_numpy(std::move(offsets)), to_numpy(std::move(ids)));
          },
          nb::arg("points"),
          "The spans the cell grid gives each point (those whose boxes hold it and may reach its cell): "
          "(offsets, ids), CSR by point, ids increasing.")
      .def("value", &field_values, nb::arg("points"), nb::arg("threads") = 0,
           "f at every point (N,), spans found through the Embree box scene.")
      .def("value_grad", &field_value_grad, nb::arg("points"), nb::arg("threads") = 0,
           "(f (N,), grad f (N, 3)).")
      .def("lipschitz", &field_lipschitz, nb::arg("a"), nb::arg("b"), nb::arg("threads") = 0,
           "Upper bound of |f(x) - f(y)| / |x - y| on each segment [a_i, b_i], (M,).")
      .def("dominant_curve", &field_dominant, nb::arg("points"), nb::arg("threads") = 0,
           "Curve with the largest contribution at each point; 2**32 - 1 where none reaches.")
      .def(
          "sample_grid",
          [](const BlobbyField& f, std::tuple<double, double, double> origin, double spacing,
             std::tuple<int, int, int> shape, int block, int threads) {
            const double o[3] = {std::get<0>(origin), std::get<1>(origin), std::get<2>(origin)};
            const int n[3] = {std::get<0>(shape), std::get<1>(shape), std::get<2>(shape)};
            if (n[0] < 1 || n[1] < 1 || n[2] < 1) throw nb::value_error("grid shape must be positive");
            if (!(spacing > 0.0)) throw nb::value_error("spacing must be positive");
            std::vector<float> out(size_t(n[0]) * n[1] * n[2]);
            size_t evaluations;
            {
              nb::gil_scoped_release release;
              evaluations = f.sample_grid(o, spacing, n, block, threads, out.data());
            }
            return nb::make_tuple(to_numpy(std::move(out), {size_t(n[0]), size_t(n[1]), size_t(n[2])}),
                                  evaluations);
          },
          nb::arg("origin"), nb::arg("spacing"), nb::arg("shape"), nb::arg("block") = 3,
          nb::arg("threads") = 0,
          "f on the lattice origin + spacing * (i, j, k) for marching cubes: (volume (nx, ny, nz) float32, "
          "exact evaluations). Blocks that provably hold no surface (Lipschitz bound) carry their centre "
          "value.")
      .def(
          "lipschitz_boxes",
          [](const BlobbyField& f, FloatRows3 lo, FloatRows3 hi, int threads) {
            const size_t n = lo.shape(0);
            if (hi.shape(0) != n) throw nb::value_error("lo and hi must have the same length");
            std::vector<float> out(n);
            {
              nb::gil_scoped_release release;
              parallel_for(n, threads, 64, [&](size_t begin, size_t end) {
                std::vector<uint32_t> ids;
                for (size_t i = begin; i < end; ++i) {
                  f.boxes().query_box(lo.data() + 3 * i, hi.data() + 3 * i, ids);
                  out[i] = f.lipschitz_box(lo.data() + 3 * i, hi.data() + 3 * i, ids.data(), ids.size());
                }
              });
            }
            return to_numpy(std::move(out));
          },
          nb::arg("lo"), nb::arg("hi"), nb::arg("threads") = 0,
          "Upper bound of |f(x) - f(y)| / |x - y| for x, y in each box [lo_i, hi_i], (M,).")
      .def("closest", &field_closest, nb::arg("points"), nb::arg("spans"), nb::arg("reference") = false,
           nb::arg("together") = false,
           "Closest point on span spans[i] to points[i] by the field's method: (t, distance), float64; "
           "reference: the exact method's reference refinement (Newton stopped by a measured step); "
           "together: runs of rows with the same point (up to 32) found at once, as a field evaluation "
           "finds them (the same results).");
}

}  // namespace celhair::procedurals
