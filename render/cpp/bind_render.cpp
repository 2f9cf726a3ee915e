// Python bindings of celhair._core.render: hair layers (a blobby field with its
// packet box scene), surface scenes (triangles, round curves), the typed values a
// frame needs (Camera, ToonMaterial, MarchSettings) and render().
//
// Every value is given by Python (render/renderer.py), which takes the material
// defaults from the shader definition (schemas/shaderDefs.usda): nothing here has
// a default of its own.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "celhair/cpp/block_cache.hpp"
#include "celhair/cpp/nb_helpers.hpp"
#include "celhair/cpp/stopwatch.hpp"
#include "procedurals/cpp/field_options.hpp"
#include "render/cpp/renderer.hpp"

namespace celhair::render {
namespace {

using Vec3 = std::array<float, 3>;

void copy3(const Vec3& from, float to[3]) {
  for (int k = 0; k < 3; ++k) to[k] = from[k];
}
Vec3 as_vec3(const float v[3]) { return {v[0], v[1], v[2]}; }

// celhair render --mode.
MarchMode march_mode(const std::string& token) {
  if (token == "lipschitz") return MarchMode::Lipschitz;
  if (token == "paper") return MarchMode::Paper;
  throw nb::value_error(("unknown mode " + token + "; use lipschitz or paper").c_str());
}
const char* march_mode_token(MarchMode mode) { return mode == MarchMode::Paper ? "paper" : "lipschitz"; }

// The packet box scene and capsules of a layer whose field is built.
void finish_hair_layer(HairLayer& layer) {
  Stopwatch clock;
  layer.packets = std::make_unique<PacketBoxScene>(layer.field->boxes());
  layer.packets_seconds = clock.lap();
  layer.capsules = span_capsules(*layer.field);
  layer.chunk = march_chunk(layer.capsules);
  layer.capsules_seconds = clock.lap();
}

// finish_hair_layer for a layer whose field is `previous`'s with the curves `changed`
// rebuilt: the capsules of the other spans are the previous layer's (a capsule is
// its span's alone, and those spans are as they were); each changed curve's come
// from a field of that curve alone (its spans equal the whole field's). Where the
// field was built afresh (other node counts), every capsule is computed.
void finish_changed_hair_layer(const HairLayer& previous, HairLayer& layer, const float* points,
                               const int* counts, const float* radius, const float* weight,
                               const uint32_t* changed, size_t n_changed) {
  const BlobbyField& field = *layer.field;
  const BlobbyField& old = *previous.field;
  bool same = field.span_count() == old.span_count() && previous.capsules.size() == old.span_count();
  for (size_t i = 0; same && i < field.span_count(); ++i) {
    const Span &a = field.span(uint32_t(i)), &b = old.span(uint32_t(i));
    same = a.curve == b.curve && a.first_span == b.first_span && a.span_count == b.span_count;
  }
  if (!same) return finish_hair_layer(layer);
  Stopwatch clock;
  layer.packets = std::make_unique<PacketBoxScene>(field.boxes());
  layer.packets_seconds = clock.lap();
  layer.capsules = previous.capsules;
  std::vector<uint32_t> first_span(field.curve_count(), 0), first_node(field.curve_count() + 1, 0);
  for (size_t i = 0; i < field.span_count(); ++i)
    first_span[field.span(uint32_t(i)).curve] = field.span(uint32_t(i)).first_span;
  for (size_t c = 0; c < field.curve_count(); ++c) first_node[c + 1] = first_node[c] + size_t(counts[c]);
  for (size_t i = 0; i < n_changed; ++i) {
    const uint32_t c = changed[i];
    const size_t node = first_node[c];
    const BlobbyField alone(points + 3 * node, counts + c, 1, radius + node, weight + node, field.threshold(),
                            field.spline(), field.options(), 1);
    const std::vector<Capsule> fresh = span_capsules(alone, 1);
    for (size_t j = 0; j < fresh.size(); ++j) {
      Capsule& cap = layer.capsules[first_span[c] + j];
      cap = fresh[j];
      cap.curve = c;
    }
  }
  layer.chunk = march_chunk(layer.capsules);
  layer.capsules_seconds = clock.lap();
}

// Seconds each part of a layer's build took, in build order.
nb::dict layer_build_seconds(const HairLayer& layer) {
  const procedurals::BuildSeconds& f = layer.field->build_seconds();
  nb::dict out;
  out["spans"] = f.spans;
  out["span_boxes"] = f.span_boxes;
  out["cell_grid"] = f.cell_grid;
  out["span_terms"] = f.span_terms;
  out["packet_boxes"] = layer.packets_seconds;
  out["capsules"] = layer.capsules_seconds;
  return out;
}

// One radius and weight per point, one material per curve, counts adding up to the
// points: what a hair layer's arrays must hold (ValueError otherwise).
void check_layer_arrays(In<float, -1, 3> points, In<int32_t, -1> counts, In<float, -1> radius,
                        In<float, -1> weight, In<int32_t, -1> curve_material) {
  const size_t n = points.shape(0);
  if (radius.shape(0) != n || weight.shape(0) != n) throw nb::value_error("one radius and weight per point");
  if (curve_material.shape(0) != counts.shape(0)) throw nb::value_error("one material per curve");
  size_t total = 0;
  for (size_t i = 0; i < counts.shape(0); ++i) total += static_cast<size_t>(std::max(0, counts.data()[i]));
  if (total != n) throw nb::value_error("curve vertex counts do not add up to the number of points");
}

void new_hair_layer(HairLayer* self, In<float, -1, 3> points, In<int32_t, -1> counts, In<float, -1> radius,
                    In<float, -1> weight, float threshold, const std::string& spline,
                    const std::string& distance, const std::string& primitive, In<int32_t, -1> curve_material,
                    uint32_t id_base, const std::string& cell_grid) {
  check_layer_arrays(points, counts, radius, weight, curve_material);
  // Either distance method with either field: "curve" (one primitive per skeleton,
  // render --field skeleton) or "span" (eq. 9 read literally, --field span).
  procedurals::FieldOptions options = procedurals::field_options(distance, primitive);
  options.cell_grid = procedurals::cell_grid_policy(cell_grid);
  const procedurals::SplineKind kind = spline_kind(spline);
  HairLayer layer;
  {
    nb::gil_scoped_release release;
    layer.field = std::make_unique<BlobbyField>(points.data(), counts.data(), counts.shape(0), radius.data(),
                                                weight.data(), threshold, kind, options);
    finish_hair_layer(layer);
  }
  layer.curve_material.assign(curve_material.data(), curve_material.data() + curve_material.shape(0));
  layer.id_base = id_base;
  new (self) HairLayer(std::move(layer));
}

// `previous` with the curves `changed` rebuilt from the new arrays (the others as
// there): BlobbyField's incremental constructor, the packet scene and capsules anew.
HairLayer* changed_hair_layer(const HairLayer& previous, In<float, -1, 3> points, In<int32_t, -1> counts,
                              In<float, -1> radius, In<float, -1> weight, float threshold,
                              In<uint32_t, -1> changed, In<int32_t, -1> curve_material, uint32_t id_base) {
  check_layer_arrays(points, counts, radius, weight, curve_material);
  auto layer = std::make_unique<HairLayer>();
  {
    nb::gil_scoped_release release;
    layer->field = std::make_unique<BlobbyField>(*previous.field, points.data(), counts.data(),
                                                 counts.shape(0), radius.data(), weight.data(), threshold,
                                                 changed.data(), changed.shape(0));
    finish_changed_hair_layer(previous, *layer, points.data(), counts.data(), radius.data(), weight.data(),
                              changed.data(), changed.shape(0));
  }
  layer->curve_material.assign(curve_material.data(), curve_material.data() + curve_material.shape(0));
  layer->id_base = id_base;
  return layer.release();
}

// The field's spans as round Bezier curves of the isolated-skeleton iso radius:
// (control (4S, 4) x y z radius, segments (S,) first control index, curve (S,)).
nb::tuple round_bezier(const HairLayer& layer) {
  const BlobbyField& f = *layer.field;
  const size_t s = f.span_count();
  std::vector<float> control(16 * s);
  std::vector<uint32_t> segments(s), curve(s);
  for (size_t i = 0; i < s; ++i) {
    const Span& sp = f.span(static_cast<uint32_t>(i));
    for (int c = 0; c < 4; ++c) {
      float* v = control.data() + 16 * i + 4 * c;
      for (int k = 0; k < 3; ++k) v[k] = static_cast<float>(sp.bez[k][c]);
      v[3] = static_cast<float>(sp.bez[3][c]) *
             procedurals::iso_fraction(static_cast<float>(sp.bez[4][c]), f.threshold());
    }
    segments[i] = static_cast<uint32_t>(4 * i);
    curve[i] = sp.curve;
  }
  return nb::make_tuple(to_numpy(std::move(control), {4 * s, 4}), to_numpy(std::move(segments)),
                        to_numpy(std::move(curve)));
}

// Buffer `name` of a previous render's dict, checked to be an H x W image of
// `channels` (1: a plane); `held` keeps it alive. Read only (RenderOutputs is the
// writable struct the previous render filled).
template <class T>
T* previous_buffer(const nb::dict& buffers, const char* name, size_t H, size_t W, size_t channels,
                   std::vector<nb::object>& held) {
  if (!buffers.contains(name)) throw nb::value_error("previous lacks a buffer of the render");
  const nb::object array = buffers[name];
  const auto a = nb::cast<nb::ndarray<const T, nb::c_contig, nb::device::cpu>>(array);
  const bool shaped = a.ndim() == (channels > 1 ? 3u : 2u) && a.shape(0) == H && a.shape(1) == W &&
                      (channels == 1 || a.shape(2) == channels);
  if (!shaped) throw nb::value_error("previous buffers must be those of an image of this size");
  held.push_back(array);
  return const_cast<T*>(a.data());
}

// One image: the buffers (row 0 at the top) and the march statistics.
nb::dict render(const std::vector<const HairLayer*>& hair, const SurfaceScene* surfaces, const Camera& camera,
                const MarchSettings& march, int width, int height, int spp, In<float, -1, 3> lights,
                In<float, 3, 3> head, const std::vector<ToonMaterial>& materials, int threads, uint32_t seed,
                bool coverage, bool adaptive, const std::vector<uint32_t>& objects, CancelToken* cancel,
                nb::object previous, nb::object tiles) {
  if (width <= 0 || height <= 0) throw nb::value_error("image size must be positive");
  RenderInputs in;
  in.camera = camera;
  in.width = width;
  in.height = height;
  in.spp = spp;
  in.threads = threads;
  in.seed = seed;
  in.adaptive = adaptive;
  in.object_firsts = objects;
  if (!std::is_sorted(in.object_firsts.begin(), in.object_firsts.end()))
    throw nb::value_error("objects must be ascending first ids");
  in.march = march;
  in.lights.assign(lights.data(), lights.data() + 3 * lights.shape(0));
  const float* h = head.data();
  for (int k = 0; k < 3; ++k) {
    in.head.ex[k] = h[k];
    in.head.ey[k] = h[3 + k];
    in.head.ez[k] = h[6 + k];
  }
  in.materials = materials;
  in.hair = hair;
  in.surfaces = surfaces;
  const size_t H = static_cast<size_t>(height), W = static_cast<size_t>(width), n = H * W;
  // The frame's buffers reuse freed blocks (BlockCache): a viewport renders frame after frame.
  // Each tile writes (or clears) all of its pixels on its thread: none is zeroed here.
  CachedBuffer<float> beauty(4 * n), normal(3 * n), position(3 * n), depth(n), intensity(4 * n);
  CachedBuffer<uint32_t> ids(n);
  CachedBuffer<int32_t> material(n);
  RenderOutputs out{beauty.data(), normal.data(),    position.data(), depth.data(),
                    ids.data(),    intensity.data(), material.data()};
  // Per-sample id coverage (Cryptomatte), kCoverageSlots (id, share) pairs a pixel.
  CachedBuffer<uint32_t> coverage_ids(coverage ? kCoverageSlots * n : 0);
  CachedBuffer<float> coverage_share(coverage ? kCoverageSlots * n : 0);
  if (coverage) {
    out.coverage_ids = coverage_ids.data();
    out.coverage = coverage_share.data();
  }
  // A re-render: the tiles flagged marched again, the rest copied from `previous`.
  RenderOutputs previous_out{};
  std::vector<nb::object> held;  // the previous buffers, alive through the render
  if (!previous.is_none() || !tiles.is_none()) {
    if (previous.is_none() || tiles.is_none()) throw nb::value_error("previous and tiles go together");
    const size_t tiles_y = (H + kTile - 1) / kTile, tiles_x = (W + kTile - 1) / kTile;
    const auto flags = nb::cast<In<uint8_t, -1, -1>>(tiles);
    if (flags.shape(0) != tiles_y || flags.shape(1) != tiles_x)
      throw nb::value_error("tiles must hold one flag per tile of the image");
    in.tiles.assign(flags.data(), flags.data() + tiles_y * tiles_x);
    const nb::dict buffers = nb::cast<nb::dict>(previous);
    previous_out.beauty = previous_buffer<float>(buffers, "beauty", H, W, 4, held);
    previous_out.normal = previous_buffer<float>(buffers, "normal", H, W, 3, held);
    previous_out.position = previous_buffer<float>(buffers, "position", H, W, 3, held);
    previous_out.depth = previous_buffer<float>(buffers, "depth", H, W, 1, held);
    previous_out.id = previous_buffer<uint32_t>(buffers, "ids", H, W, 1, held);
    previous_out.intensity = previous_buffer<float>(buffers, "intensity", H, W, 4, held);
    previous_out.material = previous_buffer<int32_t>(buffers, "material", H, W, 1, held);
    in.previous = &previous_out;
  }
  CancelToken own_token;
  in.cancel = cancel ? cancel : &own_token;
  MarchStats stats;
  {
    nb::gil_scoped_release release;
    stats = render_image(in, out);
  }
  nb::dict counts;
  counts["rays"] = stats.rays;
  counts["evaluations"] = stats.evaluations;
  counts["lipschitz"] = stats.lipschitz;
  counts["steps"] = stats.steps;
  counts["span_visits"] = stats.span_visits;
  counts["refined_pixels"] = stats.refined_pixels;
  nb::dict result;
  result["beauty"] = to_numpy(std::move(beauty), {H, W, 4});
  result["normal"] = to_numpy(std::move(normal), {H, W, 3});
  result["position"] = to_numpy(std::move(position), {H, W, 3});
  result["depth"] = to_numpy(std::move(depth), {H, W});
  result["ids"] = to_numpy(std::move(ids), {H, W});
  result["intensity"] = to_numpy(std::move(intensity), {H, W, 4});
  result["material"] = to_numpy(std::move(material), {H, W});
  counts["tiles"] = in.cancel->tiles_done.load();
  const uint64_t passes = in.adaptive && spp > 1 ? 2 : 1;  // adaptive sampling walks the tiles twice
  counts["tiles_total"] =
      passes * static_cast<uint64_t>((width + kTile - 1) / kTile) * ((height + kTile - 1) / kTile);
  counts["cancelled"] = in.cancel->is_cancelled();
  counts["tiles_after_cancel"] = in.cancel->tiles_after_cancel();
  if (coverage) {
    result["coverage_ids"] = to_numpy(std::move(coverage_ids), {H, W, size_t(kCoverageSlots)});
    result["coverage"] = to_numpy(std::move(coverage_share), {H, W, size_t(kCoverageSlots)});
  }
  result["stats"] = counts;
  return result;
}

void bind_values(nb::module_& m) {
  nb::class_<Camera>(m, "Camera", "A pinhole camera in world space; it looks along -back.")
      .def(
          "__init__",
          [](Camera* self, Vec3 origin, Vec3 right, Vec3 up, Vec3 back, float tan_x, float tan_y,
             float offset_x, float offset_y, float near_clip, float far_clip) {
            Camera c;
            copy3(origin, c.origin), copy3(right, c.right), copy3(up, c.up), copy3(back, c.back);
            c.tan_x = tan_x, c.tan_y = tan_y, c.offset_x = offset_x, c.offset_y = offset_y;
            c.near_clip = near_clip, c.far_clip = far_clip;
            new (self) Camera(c);
          },
          nb::kw_only(), nb::arg("origin"), nb::arg("right"), nb::arg("up"), nb::arg("back"),
          nb::arg("tan_x"), nb::arg("tan_y"), nb::arg("offset_x"), nb::arg("offset_y"), nb::arg("near_clip"),
          nb::arg("far_clip"),
          "Unit axes right, up, back; tan_x, tan_y: half extents of the image plane at distance 1; "
          "offset_x, offset_y: its offset at distance 1; near_clip, far_clip along the view axis.")
      .def_prop_ro("origin", [](const Camera& c) { return as_vec3(c.origin); })
      .def_prop_ro("right", [](const Camera& c) { return as_vec3(c.right); })
      .def_prop_ro("up", [](const Camera& c) { return as_vec3(c.up); })
      .def_prop_ro("back", [](const Camera& c) { return as_vec3(c.back); })
      .def_ro("tan_x", &Camera::tan_x)
      .def_ro("tan_y", &Camera::tan_y)
      .def_ro("offset_x", &Camera::offset_x)
      .def_ro("offset_y", &Camera::offset_y)
      .def_ro("near_clip", &Camera::near_clip)
      .def_ro("far_clip", &Camera::far_clip);

  nb::class_<ToonMaterial>(m, "ToonMaterial",
                           "The paper's five toon parameters (eqs. 25, 26), colours scene-linear RGB.")
      .def(
          "__init__",
          [](ToonMaterial* self, float t_specular, float t_diffuse, Vec3 c_specular, Vec3 c_diffuse,
             Vec3 c_shade) {
            ToonMaterial t;
            t.t_specular = t_specular, t.t_diffuse = t_diffuse;
            copy3(c_specular, t.c_specular), copy3(c_diffuse, t.c_diffuse), copy3(c_shade, t.c_shade);
            new (self) ToonMaterial(t);
          },
          nb::kw_only(), nb::arg("t_specular"), nb::arg("t_diffuse"), nb::arg("c_specular"),
          nb::arg("c_diffuse"), nb::arg("c_shade"))
      .def_ro("t_specular", &ToonMaterial::t_specular)
      .def_ro("t_diffuse", &ToonMaterial::t_diffuse)
      .def_prop_ro("c_specular", [](const ToonMaterial& t) { return as_vec3(t.c_specular); })
      .def_prop_ro("c_diffuse", [](const ToonMaterial& t) { return as_vec3(t.c_diffuse); })
      .def_prop_ro("c_shade", [](const ToonMaterial& t) { return as_vec3(t.c_shade); });

  nb::class_<MarchSettings>(m, "MarchSettings", "How rays are marched through the hair field.")
      .def(
          "__init__",
          [](MarchSettings* self, const std::string& mode, float paper_step, int bisection_steps,
             float normal_delta, float tolerance) {
            if (!(paper_step > 0.0f) || !(normal_delta > 0.0f) || !(tolerance > 0.0f))
              throw nb::value_error("paper_step, normal_delta and tolerance must be positive");
            MarchSettings s;
            s.mode = march_mode(mode);
            s.paper_step = paper_step, s.bisection_steps = bisection_steps;
            s.normal_delta = normal_delta, s.tolerance = tolerance;
            new (self) MarchSettings(s);
          },
          nb::kw_only(), nb::arg("mode"), nb::arg("paper_step"), nb::arg("bisection_steps"),
          nb::arg("normal_delta"), nb::arg("tolerance"),
          "mode 'lipschitz' or 'paper'; paper_step, normal_delta: world units (paper mode); tolerance: hit "
          "accuracy per unit of ray distance (lipschitz).")
      .def_prop_ro("mode", [](const MarchSettings& s) { return std::string(march_mode_token(s.mode)); })
      .def_ro("paper_step", &MarchSettings::paper_step)
      .def_ro("bisection_steps", &MarchSettings::bisection_steps)
      .def_ro("normal_delta", &MarchSettings::normal_delta)
      .def_ro("tolerance", &MarchSettings::tolerance);
}

// Rays start .. start + 15 of (origins, directions) as one 16-ray packet over [0, tfar]
// (`unit`: each direction normalised), its lanes' origins and directions in o and d;
// lanes past the last ray are invalid.
void load_packet(const In<float, -1, 3>& origins, const In<float, -1, 3>& directions, size_t start,
                 float tfar, bool unit, int valid[16], RTCRayHit16& rays, float o[16][3], float d[16][3]) {
  const size_t n = origins.shape(0);
  for (int i = 0; i < 16; ++i) {
    const size_t r = start + i;
    valid[i] = r < n ? -1 : 0;
    float len2 = 0.0f;
    for (int k = 0; k < 3; ++k) {
      o[i][k] = r < n ? origins(r, k) : 0.0f;
      d[i][k] = r < n ? directions(r, k) : (k == 0 ? 1.0f : 0.0f);
      len2 += d[i][k] * d[i][k];
    }
    if (unit)
      for (int k = 0; k < 3; ++k) d[i][k] /= std::sqrt(len2);
    set_lane(rays, i, o[i], d[i], 0.0f, tfar);
  }
}

// Every span box each ray crosses within [0, tfar] (clipped to the span's capsule
// where `capsules`), twice: as the packet query's Embree callback records them and
// as SpanBoxScene::clip_ray and clip_capsule give them box by box. Each is (ray,
// box, t0, t1) arrays sorted by (ray, box); then each ray's first entry from
// query_first and from the boxes (inf: none). For tests of the packet callback.
nb::tuple box_crossings(const HairLayer& layer, In<float, -1, 3> origins, In<float, -1, 3> directions,
                        float tfar, bool capsules) {
  const size_t n = origins.shape(0);
  if (directions.shape(0) != n) throw nb::value_error("one direction per origin");
  struct Crossing {
    uint32_t ray, box;
    float t0, t1;
    bool operator<(const Crossing& o) const { return ray < o.ray || (ray == o.ray && box < o.box); }
  };
  std::vector<Crossing> packet, boxes;
  std::vector<float> first_packet(n, INFINITY), first_boxes(n, INFINITY);
  const std::vector<Capsule>* caps = capsules ? &layer.capsules : nullptr;
  {
    nb::gil_scoped_release release;
    std::vector<BoxHit> lanes[16];
    for (size_t start = 0; start < n; start += 16) {
      alignas(64) int valid[16];
      alignas(64) RTCRayHit16 rays;
      float o[16][3], d[16][3];
      load_packet(origins, directions, start, tfar, false, valid, rays, o, d);
      layer.packets->query_packet(valid, rays, lanes, false, caps);
      float first[16];
      for (int i = 0; i < 16; ++i) set_lane(rays, i, o[i], d[i], 0.0f, tfar);
      layer.packets->query_first(valid, rays, caps, first);
      for (int i = 0; i < 16 && start + i < n; ++i) {
        const uint32_t r = static_cast<uint32_t>(start + i);
        for (const BoxHit& h : lanes[i]) packet.push_back({r, h.id, h.t_enter, h.t_exit});
        first_packet[r] = first[i];
        const float inv[3] = {1.0f / d[i][0], 1.0f / d[i][1], 1.0f / d[i][2]};
        const SpanBoxScene& scene = layer.packets->boxes();
        for (uint32_t b = 0; b < scene.size(); ++b) {
          float t0, t1;
          if (scene.clip_ray(b, o[i], inv, 0.0f, tfar, t0, t1) &&
              (!caps || clip_capsule((*caps)[b], o[i], d[i], t0, t1))) {
            boxes.push_back({r, b, t0, t1});
            first_boxes[r] = std::min(first_boxes[r], t0);
          }
        }
      }
    }
    std::sort(packet.begin(), packet.end());
    std::sort(boxes.begin(), boxes.end());
  }
  const auto arrays = [](const std::vector<Crossing>& c) {
    std::vector<uint32_t> ray(c.size()), box(c.size());
    std::vector<float> t0(c.size()), t1(c.size());
    for (size_t i = 0; i < c.size(); ++i) {
      ray[i] = c[i].ray;
      box[i] = c[i].box;
      t0[i] = c[i].t0;
      t1[i] = c[i].t1;
    }
    return nb::make_tuple(to_numpy(std::move(ray)), to_numpy(std::move(box)), to_numpy(std::move(t0)),
                          to_numpy(std::move(t1)));
  };
  return nb::make_tuple(arrays(packet), arrays(boxes), to_numpy(std::move(first_packet)),
                        to_numpy(std::move(first_boxes)));
}

// Marches arbitrary rays through a layer's field (lipschitz or paper, as the
// renderer does, with every box of the whole ray in [0, tfar] gathered at once):
// the marcher's own answers, for tests that check them against a reference.
nb::tuple march_rays(const HairLayer& layer, In<float, -1, 3> origins, In<float, -1, 3> directions,
                     float tfar, const MarchSettings& settings) {
  const size_t n = origins.shape(0);
  if (directions.shape(0) != n) throw nb::value_error("one direction per origin");
  std::vector<uint8_t> hit(n, 0);
  std::vector<float> t(n, INFINITY);
  std::vector<uint32_t> curve(n, UINT32_MAX);
  const bool lipschitz = settings.mode == MarchMode::Lipschitz;
  {
    nb::gil_scoped_release release;
    MarchScratch scratch;
    MarchStats stats;
    std::vector<BoxHit> lanes[16];
    for (size_t first = 0; first < n; first += 16) {
      alignas(64) int valid[16];
      alignas(64) RTCRayHit16 rays;
      float o[16][3], d[16][3];
      load_packet(origins, directions, first, tfar, true, valid, rays, o, d);
      layer.packets->query_packet(valid, rays, lanes, false, lipschitz ? &layer.capsules : nullptr);
      for (int i = 0; i < 16; ++i) {
        if (!valid[i] || lanes[i].empty()) continue;
        MarchHit h;
        if (march_ray(*layer.field, lipschitz ? &layer.capsules : nullptr, lanes[i], o[i], d[i], 0.0f, tfar,
                      settings, scratch, h, stats)) {
          hit[first + i] = 1;
          t[first + i] = h.t;
          curve[first + i] = h.curve;
        }
      }
    }
  }
  return nb::make_tuple(to_numpy(std::move(hit)), to_numpy(std::move(t)), to_numpy(std::move(curve)));
}

// The lipschitz march's local bounds (marcher.hpp, local_bounds) at each point along
// its direction over its window, from every span of the layer, for tests.
nb::tuple march_bounds(const HairLayer& layer, In<float, -1, 3> points, In<float, -1, 3> directions,
                       In<float, -1> windows) {
  const size_t n = points.shape(0);
  if (directions.shape(0) != n || windows.shape(0) != n)
    throw nb::value_error("one direction and one window per point");
  std::vector<float> f(n), slope(n), lipschitz(n), curvature(n), kink(n);
  {
    nb::gil_scoped_release release;
    std::vector<uint32_t> spans(layer.field->span_count());
    for (size_t i = 0; i < spans.size(); ++i) spans[i] = static_cast<uint32_t>(i);
    for (size_t r = 0; r < n; ++r) {
      float p[3], d[3], len2 = 0.0f;
      for (int k = 0; k < 3; ++k) {
        p[k] = points(r, k);
        d[k] = directions(r, k);
        len2 += d[k] * d[k];
      }
      for (int k = 0; k < 3; ++k) d[k] /= std::sqrt(len2);
      const LocalBounds b = local_bounds(*layer.field, layer.capsules, spans, p, d, windows(r));
      f[r] = b.f;
      slope[r] = b.slope;
      lipschitz[r] = b.lipschitz;
      curvature[r] = b.curvature;
      kink[r] = b.kink;
    }
  }
  return nb::make_tuple(to_numpy(std::move(f)), to_numpy(std::move(slope)), to_numpy(std::move(lipschitz)),
                        to_numpy(std::move(curvature)), to_numpy(std::move(kink)));
}

}  // namespace

void bind_post_process(nb::module_& m);  // bind_post_process.cpp

void bind_render(nb::module_& m) {
  nb::class_<CancelToken>(m, "CancelToken",
                          "Cancels a render from another thread: the tile loop checks it before each tile.")
      .def(nb::init<>())
      .def("cancel", &CancelToken::cancel, "Ask the render to stop (safe from any thread).")
      .def_prop_ro("cancelled", &CancelToken::is_cancelled)
      .def_prop_ro("tiles_done", [](const CancelToken& t) { return t.tiles_done.load(); });

  m.doc() = "celhair render kernels in C++: the Embree-backed hair marcher and toon shading.";
  bind_values(m);

  nb::class_<HairLayer>(m, "HairLayer",
                        "A blobby hair field with its span boxes as a packet-query Embree scene.")
      .def("__init__", &new_hair_layer, nb::arg("points"), nb::arg("counts"), nb::arg("radius"),
           nb::arg("weight"), nb::arg("threshold"), nb::arg("spline"), nb::arg("distance"),
           nb::arg("primitive"), nb::arg("curve_material"), nb::arg("id_base"),
           nb::arg("cell_grid") = "long-curves",
           "World-space skeleton arrays; distance 'exact' or 'paper' (the paper's distance, section 6.2.1); "
           "primitive 'curve' (one per skeleton curve) or 'span' (one per span: eq. 9 read literally); "
           "cell_grid 'long-curves' (the field's cell grid only where a curve has over 16 spans: the march "
           "reads it alone, to bound the closest point's search along long curves) or 'always'.")
      .def_prop_ro("has_cell_grid", [](const HairLayer& l) { return l.field->has_cell_grid(); })
      .def("with_changed_curves", &changed_hair_layer, nb::arg("points"), nb::arg("counts"),
           nb::arg("radius"), nb::arg("weight"), nb::arg("threshold"), nb::arg("changed"),
           nb::arg("curve_material"), nb::arg("id_base"), nb::rv_policy::take_ownership,
           "This layer with the curves `changed` (uint32 curve indices) rebuilt from the new arrays (every "
           "curve's; the others must be as here), with this layer's spline, distance and primitive: renders "
           "exactly as a new HairLayer of those arrays, building only what the changed curves touch.")
      .def_prop_ro("build_seconds", &layer_build_seconds,
                   "Seconds each part of this layer's build took: spans, span_boxes (Embree), cell_grid, "
                   "span_terms, packet_boxes (Embree), capsules.")
      .def_prop_ro("span_count", [](const HairLayer& l) { return l.field->span_count(); })
      .def_prop_ro("curve_count", [](const HairLayer& l) { return l.curve_material.size(); })
      .def_prop_ro("id_base", [](const HairLayer& l) { return l.id_base; })
      .def_prop_ro(
          "chunk", [](const HairLayer& l) { return l.chunk; },
          "The length of ray whose boxes the march gathers first (it doubles on a miss).")
      .def_prop_ro(
          "span_bounds",
          [](const HairLayer& l) {
            const size_t n = l.field->span_count();
            std::vector<float> out(6 * n);
            for (size_t i = 0; i < n; ++i) {
              RTCBounds b;
              l.field->boxes().padded_bounds(i, &b);
              const float v[6] = {b.lower_x, b.lower_y, b.lower_z, b.upper_x, b.upper_y, b.upper_z};
              std::copy(v, v + 6, out.data() + 6 * i);
            }
            return to_numpy(std::move(out), {n, 2, 3});
          },
          nb::rv_policy::move,
          "(S, 2, 3) each span's box (lo, hi) as the march's Embree scene bounds it: a ray that misses "
          "it never marches the span.")
      .def_prop_ro(
          "span_curves",
          [](const HairLayer& l) {
            std::vector<uint32_t> out(l.field->span_count());
            for (size_t i = 0; i < out.size(); ++i) out[i] = l.field->span_curve(uint32_t(i));
            return to_numpy(std::move(out));
          },
          nb::rv_policy::move, "(S,) the curve (within the layer) of each span.")
      .def("march", &march_rays, nb::arg("origins"), nb::arg("directions"), nb::arg("tfar"), nb::arg("march"),
           "March rays (origins, directions (N, 3)) over [0, tfar] as the renderer does: (hit (N,) uint8, "
           "t (N,), dominant curve (N,), within the layer) at the first surface crossing.")
      .def("box_crossings", &box_crossings, nb::arg("origins"), nb::arg("directions"), nb::arg("tfar"),
           nb::arg("capsules"),
           "Every span box each ray (unit directions) crosses in [0, tfar], clipped to the span capsules "
           "where "
           "`capsules`, from the packet query and box by box: ((ray, box, t0, t1), the same, first entry "
           "(N,) from query_first, the same box by box); for tests of the packet query.")
      .def("march_bounds", &march_bounds, nb::arg("points"), nb::arg("directions"), nb::arg("windows"),
           "The lipschitz march's bounds at each point along its direction over its window (every span a "
           "candidate): (f, f' along the direction, Lipschitz bound, second-order bound (inf: none), kink "
           "bound), each (N,).")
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

  bind_post_process(m);
  m.attr("COVERAGE_SLOTS") = kCoverageSlots;
  m.def("render", &render, nb::arg("hair"), nb::arg("surfaces").none(), nb::arg("camera"), nb::arg("march"),
        nb::arg("width"), nb::arg("height"), nb::arg("spp"), nb::arg("lights"), nb::arg("head"),
        nb::arg("materials"), nb::arg("threads") = 0, nb::arg("seed") = 0, nb::arg("coverage") = false,
        nb::arg("adaptive") = false, nb::arg("objects") = std::vector<uint32_t>(),
        nb::arg("cancel").none() = nb::none(), nb::arg("previous").none() = nb::none(),
        nb::arg("tiles").none() = nb::none(),
        "Render one image (GIL released, tiles across threads): a dict of the buffers beauty (H, W, 4), "
        "normal, position (H, W, 3), depth, ids, material (H, W), intensity (H, W, 4) and the march stats. "
        "adaptive: spp samples only where a pixel's centre differs from a neighbour's (objects: the "
        "ascending first id of each object, which tells objects apart). previous (such a dict of an "
        "image of this size) and tiles (uint8, one flag per 4x4 tile, row-major): a re-render at 1 spp "
        "with no coverage, marching the flagged tiles and copying the others from previous.");
  m.def("set_box_clip_width", &set_box_clip_width, nb::arg("width") = 0,
        "How many rays the hair's box queries clip at a time: 0 the widest this CPU runs (8 with AVX2, "
        "else 4), or at most 8, 4 or 1; returns the width now in use. Every width gives the same "
        "frames, bit for bit (for tests and benchmarks).");
}

}  // namespace celhair::render
