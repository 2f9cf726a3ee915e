// Python bindings of celhair._core.render: hair layers (a blobby field with its
// packet box scene), surface scenes (triangles, round curves) and render().
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "render/cpp/renderer.hpp"

namespace nb = nanobind;

namespace celhair {
namespace {

template <class T, long... S>
using In = nb::ndarray<const T, nb::shape<S...>, nb::c_contig, nb::device::cpu>;
template <class T, long... S>
using Out = nb::ndarray<T, nb::shape<S...>, nb::c_contig, nb::device::cpu>;

SplineKind spline_kind(const std::string& name) {
  if (name == "naturalCubic") return SplineKind::NaturalCubic;
  if (name == "catmullRom") return SplineKind::CatmullRom;
  if (name == "linear") return SplineKind::Linear;
  throw nb::value_error(("unknown spline " + name).c_str());
}

// x with f_density(x) * w = threshold: the iso radius of an isolated skeleton as a
// fraction of its distribution radius (0 where w <= threshold: no surface).
float iso_fraction(float weight, float threshold) {
  if (!(weight > threshold)) return 0.0f;
  const float q = threshold / weight;
  if (q >= 2.0f / 3.0f) return std::sqrt((1.0f - q) / 3.0f);
  return 1.0f - std::sqrt(2.0f * q / 3.0f);
}

HairLayer* new_hair_layer(In<float, -1, 3> points, In<int32_t, -1> counts, In<float, -1> radius,
                          In<float, -1> weight, float threshold, const std::string& spline, bool paper,
                          In<int32_t, -1> curve_material, uint32_t id_base) {
  const size_t n = points.shape(0);
  if (radius.shape(0) != n || weight.shape(0) != n) throw nb::value_error("one radius and weight per point");
  if (curve_material.shape(0) != counts.shape(0)) throw nb::value_error("one material per curve");
  size_t total = 0;
  for (size_t i = 0; i < counts.shape(0); ++i) total += static_cast<size_t>(std::max(0, counts.data()[i]));
  if (total != n) throw nb::value_error("curve vertex counts do not add up to the number of points");
  FieldOptions options;
  // Paper mode: the paper's distance method (section 6.2.1). Both modes sum one
  // primitive per skeleton curve, so they march the same surface and their images
  // agree; the literal span-per-primitive reading of eq. 9 bulges at every node.
  if (paper) options.distance = DistanceMethod::Paper;
  auto* layer = new HairLayer();
  {
    nb::gil_scoped_release release;
    layer->field = std::make_unique<BlobbyField>(points.data(), counts.data(), counts.shape(0), radius.data(),
                                                 weight.data(), threshold, spline_kind(spline), options);
    layer->packets = std::make_unique<PacketBoxScene>(layer->field->boxes());
    layer->capsules = span_capsules(*layer->field);
    layer->chunk = march_chunk(layer->capsules);
  }
  layer->curve_material.assign(curve_material.data(), curve_material.data() + curve_material.shape(0));
  layer->id_base = id_base;
  return layer;
}

// The field's spans as round Bezier curves of the isolated-skeleton iso radius:
// (control (4S, 4) x y z radius, segments (S,) first control index, curve (S,)).
nb::tuple round_bezier(const HairLayer& layer) {
  const BlobbyField& f = *layer.field;
  const size_t s = f.span_count();
  auto* control = new std::vector<float>(16 * s);
  auto* segments = new std::vector<uint32_t>(s);
  auto* curve = new std::vector<uint32_t>(s);
  for (size_t i = 0; i < s; ++i) {
    const Span& sp = f.span(static_cast<uint32_t>(i));
    for (int c = 0; c < 4; ++c) {
      float* v = control->data() + 16 * i + 4 * c;
      for (int k = 0; k < 3; ++k) v[k] = static_cast<float>(sp.bez[k][c]);
      v[3] = static_cast<float>(sp.bez[3][c]) * iso_fraction(static_cast<float>(sp.bez[4][c]), f.threshold());
    }
    (*segments)[i] = static_cast<uint32_t>(4 * i);
    (*curve)[i] = sp.curve;
  }
  auto own = [](auto* v) {
    using V = std::remove_pointer_t<decltype(v)>;
    return nb::capsule(v, [](void* p) noexcept { delete static_cast<V*>(p); });
  };
  return nb::make_tuple(
      nb::ndarray<nb::numpy, float, nb::shape<-1, 4>>(control->data(), {4 * s, 4}, own(control)),
      nb::ndarray<nb::numpy, uint32_t>(segments->data(), {s}, own(segments)),
      nb::ndarray<nb::numpy, uint32_t>(curve->data(), {s}, own(curve)));
}

nb::dict render(const std::vector<const HairLayer*>& hair, const SurfaceScene* surfaces,
                In<float, 4, 3> camera, In<float, 6> frustum, int width, int height, int spp,
                const std::string& mode, float paper_step, int bisection_steps, float normal_delta,
                float tolerance, In<float, -1, 3> lights, In<float, 3, 3> head, In<float, -1, 11> materials,
                Out<float, -1, -1, 4> beauty, Out<float, -1, -1, 3> normal, Out<float, -1, -1, 3> position,
                Out<float, -1, -1> depth, Out<uint32_t, -1, -1> ids, Out<float, -1, -1, 4> intensity,
                Out<int32_t, -1, -1> material, int threads, uint32_t seed, CancelToken* cancel) {
  RenderInputs in;
  const float* c = camera.data();
  for (int k = 0; k < 3; ++k) {
    in.camera.origin[k] = c[k];
    in.camera.right[k] = c[3 + k];
    in.camera.up[k] = c[6 + k];
    in.camera.back[k] = c[9 + k];
  }
  const float* fr = frustum.data();
  in.camera.tan_x = fr[0];
  in.camera.tan_y = fr[1];
  in.camera.offset_x = fr[2];
  in.camera.offset_y = fr[3];
  in.camera.near_clip = fr[4];
  in.camera.far_clip = fr[5];
  in.width = width;
  in.height = height;
  in.spp = spp;
  in.threads = threads;
  in.seed = seed;
  if (mode == "paper") {
    in.march.mode = MarchMode::Paper;
  } else if (mode == "lipschitz") {
    in.march.mode = MarchMode::Lipschitz;
  } else {
    throw nb::value_error(("unknown mode " + mode).c_str());
  }
  if (!(paper_step > 0.0f) || !(normal_delta > 0.0f) || !(tolerance > 0.0f)) {
    throw nb::value_error("paper_step, normal_delta and tolerance must be positive");
  }
  in.march.paper_step = paper_step;
  in.march.bisection_steps = bisection_steps;
  in.march.normal_delta = normal_delta;
  in.march.tolerance = tolerance;
  in.lights.assign(lights.data(), lights.data() + 3 * lights.shape(0));
  const float* h = head.data();
  for (int k = 0; k < 3; ++k) {
    in.head.ex[k] = h[k];
    in.head.ey[k] = h[3 + k];
    in.head.ez[k] = h[6 + k];
  }
  for (size_t m = 0; m < materials.shape(0); ++m) {
    const float* row = materials.data() + 11 * m;
    ToonMaterial tm;
    tm.t_specular = row[0];
    tm.t_diffuse = row[1];
    for (int k = 0; k < 3; ++k) {
      tm.c_specular[k] = row[2 + k];
      tm.c_diffuse[k] = row[5 + k];
      tm.c_shade[k] = row[8 + k];
    }
    in.materials.push_back(tm);
  }
  in.hair = hair;
  in.surfaces = surfaces;
  auto check = [&](size_t h0, size_t w0, const char* name) {
    if (h0 != static_cast<size_t>(height) || w0 != static_cast<size_t>(width)) {
      throw nb::value_error((std::string(name) + " must have shape (height, width, ...)").c_str());
    }
  };
  check(beauty.shape(0), beauty.shape(1), "beauty");
  check(normal.shape(0), normal.shape(1), "normal");
  check(position.shape(0), position.shape(1), "position");
  check(depth.shape(0), depth.shape(1), "depth");
  check(ids.shape(0), ids.shape(1), "id");
  check(intensity.shape(0), intensity.shape(1), "intensity");
  check(material.shape(0), material.shape(1), "material");
  RenderOutputs out{beauty.data(), normal.data(),    position.data(), depth.data(),
                    ids.data(),    intensity.data(), material.data()};
  CancelToken own_token;
  in.cancel = cancel ? cancel : &own_token;
  MarchStats stats;
  {
    nb::gil_scoped_release release;
    stats = render_image(in, out);
  }
  nb::dict result;
  result["rays"] = stats.rays;
  result["evaluations"] = stats.evaluations;
  result["lipschitz"] = stats.lipschitz;
  result["steps"] = stats.steps;
  result["span_visits"] = stats.span_visits;
  result["tiles"] = in.cancel->tiles_done.load();
  result["tiles_total"] = static_cast<uint64_t>((width + kTile - 1) / kTile) * ((height + kTile - 1) / kTile);
  result["cancelled"] = in.cancel->is_cancelled();
  result["tiles_after_cancel"] = in.cancel->tiles_after_cancel();
  return result;
}

}  // namespace

void bind_render(nb::module_& m) {
  nb::class_<CancelToken>(m, "CancelToken",
                          "Cancels a render from another thread: the tile loop checks it before each tile.")
      .def(nb::init<>())
      .def("cancel", &CancelToken::cancel, "Ask the render to stop (safe from any thread).")
      .def_prop_ro("cancelled", &CancelToken::is_cancelled)
      .def_prop_ro("tiles_done", [](const CancelToken& t) { return t.tiles_done.load(); });

  m.doc() = "celhair render kernels in C++: the Embree-backed hair marcher and toon shading.";
  m.def("iso_fraction", &iso_fraction, nb::arg("weight"), nb::arg("threshold"),
        "x with f_density(x) * weight = threshold (0 where weight <= threshold).");

  nb::class_<HairLayer>(m, "HairLayer",
                        "A blobby hair field with its span boxes as a packet-query Embree scene.")
      .def(
          "__init__",
          [](HairLayer* self, In<float, -1, 3> points, In<int32_t, -1> counts, In<float, -1> radius,
             In<float, -1> weight, float threshold, const std::string& spline, bool paper,
             In<int32_t, -1> curve_material, uint32_t id_base) {
            HairLayer* made = new_hair_layer(points, counts, radius, weight, threshold, spline, paper,
                                             curve_material, id_base);
            new (self) HairLayer(std::move(*made));
            delete made;
          },
          nb::arg("points"), nb::arg("counts"), nb::arg("radius"), nb::arg("weight"), nb::arg("threshold"),
          nb::arg("spline"), nb::arg("paper"), nb::arg("curve_material"), nb::arg("id_base"),
          "World-space skeleton arrays; paper=True uses the paper's distance and span primitives.")
      .def_prop_ro("span_count", [](const HairLayer& l) { return l.field->span_count(); })
      .def_prop_ro("curve_count", [](const HairLayer& l) { return l.curve_material.size(); })
      .def_prop_ro("id_base", [](const HairLayer& l) { return l.id_base; })
      .def("round_bezier", &round_bezier,
           "Spans as round Bezier curves of the iso radius: (control (4S,4), segments (S,), curve (S,)).");

  nb::class_<SurfaceScene>(m, "SurfaceScene",
                           "Triangles and round curves intersected by Embree, closest hit.")
      .def(nb::init<>())
      .def(
          "add_triangles",
          [](SurfaceScene& s, In<float, -1, 3> vertices, In<uint32_t, -1, 3> triangles,
             In<int32_t, -1> material, In<uint32_t, -1> ids, std::optional<In<float, -1, 3>> normals) {
            if (material.shape(0) != triangles.shape(0) || ids.shape(0) != triangles.shape(0)) {
              throw nb::value_error("one material and id per triangle");
            }
            if (normals && normals->shape(0) != vertices.shape(0))
              throw nb::value_error("one normal per vertex");
            s.add_triangles(vertices.data(), vertices.shape(0), triangles.data(), triangles.shape(0),
                            material.data(), ids.data(), normals ? normals->data() : nullptr);
          },
          nb::arg("vertices"), nb::arg("triangles"), nb::arg("material"), nb::arg("ids"),
          nb::arg("normals").none() = nb::none())
      .def(
          "add_round_bezier",
          [](SurfaceScene& s, In<float, -1, 4> control, In<uint32_t, -1> segments, In<int32_t, -1> material,
             In<uint32_t, -1> ids) {
            if (material.shape(0) != segments.shape(0) || ids.shape(0) != segments.shape(0)) {
              throw nb::value_error("one material and id per segment");
            }
            s.add_round_bezier(control.data(), control.shape(0), segments.data(), segments.shape(0),
                               material.data(), ids.data());
          },
          nb::arg("control"), nb::arg("segments"), nb::arg("material"), nb::arg("ids"))
      .def("commit",
           [](SurfaceScene& s) {
             nb::gil_scoped_release release;
             s.commit();
           })
      .def_prop_ro("primitive_count", &SurfaceScene::primitive_count);

  m.def("render", &render, nb::arg("hair"), nb::arg("surfaces").none(), nb::arg("camera"), nb::arg("frustum"),
        nb::arg("width"), nb::arg("height"), nb::arg("spp"), nb::arg("mode"), nb::arg("paper_step"),
        nb::arg("bisection_steps"), nb::arg("normal_delta"), nb::arg("tolerance"), nb::arg("lights"),
        nb::arg("head"), nb::arg("materials"), nb::arg("beauty"), nb::arg("normal"), nb::arg("position"),
        nb::arg("depth"), nb::arg("ids"), nb::arg("intensity"), nb::arg("material"), nb::arg("threads") = 0,
        nb::arg("seed") = 0, nb::arg("cancel").none() = nb::none(),
        "Render one image into the given buffers (GIL released, tiles across threads); returns march stats.");
}

}  // namespace celhair
