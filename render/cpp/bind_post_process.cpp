// Python bindings of the finishing passes (post_process.hpp): numpy buffers in,
// written in place or returned, the GIL released while they run.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <vector>

#include "celhair/cpp/block_cache.hpp"
#include "celhair/cpp/nb_helpers.hpp"
#include "render/cpp/post_process.hpp"

namespace celhair::render {
namespace {

size_t pixel_count(size_t h, size_t w, const char* what, size_t got_h, size_t got_w) {
  if (got_h != h || got_w != w)
    throw nb::value_error((std::string(what) + " must match the beauty's H x W").c_str());
  return h * w;
}

auto outlines(Out<float, -1, -1, 4> beauty, In<float, -1, -1> depth, In<float, -1, -1, 3> normal,
              In<float, -1, -1, 3> position, In<uint32_t, -1, -1> ids, In<int64_t, -1, -1> object,
              In<int32_t, -1, -1> material, const std::vector<bool>& enabled,
              const std::vector<double>& width, In<float, -1, 3> rgb, float depth_jump, double crease_degrees,
              double slope_jump, In<float, 3> camera_origin, float thin_coverage,
              std::optional<In<uint32_t, -1, -1, -1>> coverage_ids,
              std::optional<In<float, -1, -1, -1>> coverage, std::optional<In<int64_t, -1>> id_material,
              int threads) {
  const size_t H = beauty.shape(0), W = beauty.shape(1);
  pixel_count(H, W, "depth", depth.shape(0), depth.shape(1));
  pixel_count(H, W, "normal", normal.shape(0), normal.shape(1));
  pixel_count(H, W, "position", position.shape(0), position.shape(1));
  pixel_count(H, W, "ids", ids.shape(0), ids.shape(1));
  pixel_count(H, W, "object", object.shape(0), object.shape(1));
  pixel_count(H, W, "material", material.shape(0), material.shape(1));
  if (enabled.size() != width.size() || rgb.shape(0) != width.size())
    throw nb::value_error("one outline switch, width and colour per material");
  FrameView frame{H,
                  W,
                  beauty.data(),
                  depth.data(),
                  normal.data(),
                  position.data(),
                  ids.data(),
                  object.data(),
                  material.data()};
  OutlineThresholds t{depth_jump,
                      static_cast<float>(std::cos(crease_degrees * M_PI / 180.0)),
                      slope_jump,
                      {camera_origin.data()[0], camera_origin.data()[1], camera_origin.data()[2]},
                      thin_coverage};
  std::vector<OutlineMaterial> materials(width.size());
  for (size_t m = 0; m < width.size(); ++m) {
    materials[m].enabled = enabled[m];
    materials[m].width = width[m];
    for (int k = 0; k < 3; ++k) materials[m].rgb[k] = rgb.data()[3 * m + k];
  }
  ThinTips thin;
  if (coverage_ids || coverage) {
    if (!coverage_ids || !coverage || !id_material)
      throw nb::value_error("thin tips need coverage_ids, coverage and id_material");
    pixel_count(H, W, "coverage_ids", coverage_ids->shape(0), coverage_ids->shape(1));
    pixel_count(H, W, "coverage", coverage->shape(0), coverage->shape(1));
    if (coverage->shape(2) != coverage_ids->shape(2) || coverage->shape(2) == 0)
      throw nb::value_error("coverage and coverage_ids need the same slots");
    thin = {coverage_ids->data(), coverage->data(), coverage->shape(2), id_material->data(),
            id_material->shape(0)};
  }
  // Written in full; freed blocks are reused frame after frame (BlockCache).
  CachedBuffer<float> cover(H * W);
  CachedBuffer<uint32_t> owner(H * W);
  {
    nb::gil_scoped_release release;
    draw_outlines(frame, t, materials, thin, threads, cover.data(), owner.data());
  }
  return std::make_pair(to_numpy(std::move(cover), {H, W}), to_numpy(std::move(owner), {H, W}));
}

void fold(Out<uint32_t, -1, -1, -1> slot_ids, Out<float, -1, -1, -1> slot_cover, In<float, -1, -1> outline,
          In<uint32_t, -1, -1> owner, int threads) {
  const size_t H = slot_ids.shape(0), W = slot_ids.shape(1), slots = slot_ids.shape(2);
  if (slot_cover.shape(0) != H || slot_cover.shape(1) != W || slot_cover.shape(2) != slots)
    throw nb::value_error("coverage must match coverage_ids");
  pixel_count(H, W, "outline", outline.shape(0), outline.shape(1));
  pixel_count(H, W, "owner", owner.shape(0), owner.shape(1));
  nb::gil_scoped_release release;
  fold_outline_coverage(slot_ids.data(), slot_cover.data(), slots, H * W, outline.data(), owner.data(),
                        threads);
}

auto objects_of(In<uint32_t, -1> ids, const std::vector<uint32_t>& firsts, int threads) {
  if (!std::is_sorted(firsts.begin(), firsts.end())) throw nb::value_error("firsts must be ascending");
  CachedBuffer<int64_t> object(ids.shape(0));
  {
    nb::gil_scoped_release release;
    object_indices(ids.data(), ids.shape(0), firsts, threads, object.data());
  }
  return to_numpy(std::move(object));
}

auto shade(Out<float, -1, -1, 4> beauty, In<float, -1, -1, 4> intensity, In<int32_t, -1, -1> material,
           const std::vector<ToonMaterial>& materials, size_t min_region, int edge_margin, int threads) {
  const size_t H = beauty.shape(0), W = beauty.shape(1);
  pixel_count(H, W, "intensity", intensity.shape(0), intensity.shape(1));
  pixel_count(H, W, "material", material.shape(0), material.shape(1));
  if (edge_margin < 0) throw nb::value_error("edge_margin must be >= 0");
  FrameView frame;
  frame.height = H, frame.width = W, frame.beauty = beauty.data(), frame.material = material.data();
  CachedBuffer<uint8_t> lit(H * W);
  {
    nb::gil_scoped_release release;
    clean_shade(frame, intensity.data(), materials, min_region, edge_margin, threads, lit.data());
  }
  return to_numpy(std::move(lit), {H, W});
}

auto straight(In<float, -1, -1, 4> rgba, int threads) {
  const size_t H = rgba.shape(0), W = rgba.shape(1);
  std::vector<float> rgb(3 * H * W);
  {
    nb::gil_scoped_release release;
    unpremultiply(rgba.data(), H * W, threads, rgb.data(), 3);
  }
  return to_numpy(std::move(rgb), {H, W, 3});
}

auto rgba8(In<float, -1, -1, 3> rgb, In<float, -1, -1, 4> rgba, int threads) {
  const size_t H = rgba.shape(0), W = rgba.shape(1);
  pixel_count(H, W, "rgb", rgb.shape(0), rgb.shape(1));
  std::vector<uint8_t> out(4 * H * W);
  {
    nb::gil_scoped_release release;
    to_rgba8(rgb.data(), rgba.data(), H * W, threads, out.data());
  }
  return to_numpy(std::move(out), {H, W, 4});
}

auto straight_rgba(In<float, -1, -1, 4> rgba, int threads) {
  const size_t H = rgba.shape(0), W = rgba.shape(1);
  std::vector<float, CachedBlockAllocator<float>> out(4 * H * W);  // written in full: not zeroed
  {
    nb::gil_scoped_release release;
    unpremultiply(rgba.data(), H * W, threads, out.data(), 4);
  }
  return to_numpy(std::move(out), {H, W, 4});
}

void alpha8(Out<uint8_t, -1, -1, 4> out, In<float, -1, -1, 4> rgba, int threads) {
  const size_t H = rgba.shape(0), W = rgba.shape(1);
  pixel_count(H, W, "out", out.shape(0), out.shape(1));
  nb::gil_scoped_release release;
  set_alpha8(rgba.data(), H * W, threads, out.data());
}

std::optional<nb::tuple> palette(In<float, -1, -1, 4> rgba, size_t max_colours) {
  const size_t H = rgba.shape(0), W = rgba.shape(1);
  std::vector<uint32_t, CachedBlockAllocator<uint32_t>> index(H * W);
  std::vector<float> colours;
  bool complete;
  {
    nb::gil_scoped_release release;
    complete = straight_palette(rgba.data(), H * W, max_colours, index.data(), colours);
  }
  if (!complete) return std::nullopt;
  const size_t K = colours.size() / 4;
  return nb::make_tuple(to_numpy(std::move(index), {H, W}), to_numpy(std::move(colours), {K, 4}));
}

auto gather(In<uint32_t, -1, -1> index, In<uint8_t, -1, 4> palette8, int threads) {
  const size_t H = index.shape(0), W = index.shape(1);
  std::vector<uint8_t, CachedBlockAllocator<uint8_t>> out(4 * H * W);
  bool valid;
  {
    nb::gil_scoped_release release;
    valid = gather_rgba8(index.data(), H * W, palette8.data(), palette8.shape(0), threads, out.data());
  }
  if (!valid) throw nb::value_error("an index is not below the palette's length");
  return to_numpy(std::move(out), {H, W, 4});
}

}  // namespace

void bind_post_process(nb::module_& m) {
  m.def("outlines", &outlines, nb::arg("beauty"), nb::arg("depth"), nb::arg("normal"), nb::arg("position"),
        nb::arg("ids"), nb::arg("object"), nb::arg("material"), nb::arg("enabled"), nb::arg("width"),
        nb::arg("rgb"), nb::kw_only(), nb::arg("depth_jump"), nb::arg("crease_degrees"),
        nb::arg("slope_jump"), nb::arg("camera_origin"), nb::arg("thin_coverage"),
        nb::arg("coverage_ids").none() = nb::none(), nb::arg("coverage").none() = nb::none(),
        nb::arg("id_material").none() = nb::none(), nb::arg("threads") = 0,
        "Outlines composited over the premultiplied beauty in place (render/outlines.py); returns "
        "(coverage (H, W) float32, owner id (H, W) uint32).");
  m.def("fold_outlines", &fold, nb::arg("coverage_ids"), nb::arg("coverage"), nb::arg("outline"),
        nb::arg("owner"), nb::arg("threads") = 0,
        "Fold outline coverage into the per-pixel (id, share) slots in place (render/cryptomatte.py).");
  m.def("object_ids", &objects_of, nb::arg("ids"), nb::arg("firsts"), nb::arg("threads") = 0,
        "Per id (N,) uint32, the index of its object (N,) int64: of the ascending first ids `firsts`, the "
        "last at or below it (-1 below the first, and where the id is 0).");
  m.def("clean_shade", &shade, nb::arg("beauty"), nb::arg("intensity"), nb::arg("material"),
        nb::arg("materials"), nb::kw_only(), nb::arg("min_region"), nb::arg("edge_margin"),
        nb::arg("threads") = 0,
        "Recolour small interior lit / shade specks in place (render/shade_regions.py); returns the lit "
        "classes after, (H, W) uint8 (1 = lit).");
  m.def("unpremultiply", &straight, nb::arg("rgba"), nb::arg("threads") = 0,
        "Straight RGB (H, W, 3) of a premultiplied RGBA image (H, W, 4); 0 where alpha is 0.");
  m.def("to_rgba8", &rgba8, nb::arg("rgb"), nb::arg("rgba"), nb::arg("threads") = 0,
        "Display-encoded rgb (H, W, 3) with the alpha of rgba (H, W, 4), clipped to [0, 1], as uint8 "
        "RGBA (H, W, 4), rounded half up.");
  m.def("unpremultiply_rgba", &straight_rgba, nb::arg("rgba"), nb::arg("threads") = 0,
        "Straight RGBA (H, W, 4) of a premultiplied RGBA image: RGB as unpremultiply's, alpha as it is.");
  m.def("straight_palette", &palette, nb::arg("rgba"), nb::arg("max_colours"),
        "The straight RGBA of a premultiplied RGBA image (H, W, 4) as (index (H, W) uint32, palette (K, 4) "
        "float32) of its distinct colours, bit for bit; None where there are more than max_colours.");
  m.def("gather_rgba8", &gather, nb::arg("index"), nb::arg("palette8"), nb::arg("threads") = 0,
        "uint8 RGBA (H, W, 4) of palette8 (K, 4) at each index (H, W).");
  m.def("set_alpha8", &alpha8, nb::arg("out"), nb::arg("rgba"), nb::arg("threads") = 0,
        "Write the alpha of rgba (H, W, 4) into uint8 RGBA out (H, W, 4) in place, as to_rgba8 does.");
}

}  // namespace celhair::render
