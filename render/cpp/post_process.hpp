// The per-pixel passes after the march (render/outlines.py, render/shade_regions.py,
// render/cryptomatte.py's outline fold): run here, over threads, so a frame's
// finishing does not hold Python's GIL (the editor's UI thread waits on it).
//
// Each pass repeats the float32 arithmetic of the numpy formulation it replaced, in
// the same order, so the results are bit for bit those of that formulation
// (tests/render/post_oracle.py keeps it as the tests' oracle). Every threshold is
// given by the Python module that documents it; nothing here has a default.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "render/cpp/toon_shading.hpp"

namespace celhair::render {

// Images are row-major (row 0 at the top), H x W pixels, channels interleaved.
struct FrameView {
  size_t height = 0, width = 0;
  float* beauty = nullptr;            // (H, W, 4) premultiplied, written in place
  const float* depth = nullptr;       // (H, W), +inf where empty
  const float* normal = nullptr;      // (H, W, 3)
  const float* position = nullptr;    // (H, W, 3)
  const uint32_t* ids = nullptr;      // (H, W), 0 where empty
  const int64_t* object = nullptr;    // (H, W), prim index of the id, -1 where empty
  const int32_t* material = nullptr;  // (H, W), -1 where empty
};

struct OutlineThresholds {
  float depth_jump;   // DEPTH_JUMP of the nearer depth
  float cos_crease;   // cos(CREASE_DEGREES)
  double slope_jump;  // SLOPE_JUMP_PX x a pixel's footprint per unit depth
  float camera_origin[3];
  float thin_coverage;  // THIN_COVERAGE
};

struct OutlineMaterial {
  bool enabled;
  double width;  // pixels
  float rgb[3];  // scene linear
};

// Optional sample coverage (more than one sample per pixel): kCoverageSlots-wide
// (id, share) pairs a pixel and, per id, its material index.
struct ThinTips {
  const uint32_t* coverage_ids = nullptr;
  const float* coverage = nullptr;
  size_t slots = 0;
  const int64_t* id_material = nullptr;
  size_t id_count = 0;
};

// Per pixel, the index of the object an id belongs to: of the ascending first ids
// `firsts`, the last at or below the id (numpy's searchsorted(firsts, ids, "right")
// - 1, so -1 below the first); -1 where the id is 0 (nothing hit).
void object_indices(const uint32_t* ids, size_t pixels, const std::vector<uint32_t>& firsts, int threads,
                    int64_t* object);

// Edge pixels, their lines per material, composited over the beauty in place;
// fills coverage (H x W) and owner (H x W: the id of the edge pixel whose line covers it).
void draw_outlines(const FrameView& frame, const OutlineThresholds& thresholds,
                   const std::vector<OutlineMaterial>& materials, const ThinTips& thin, int threads,
                   float* coverage, uint32_t* owner);

// The outline coverage folded into the per-pixel (id, share) slots as the beauty's
// alpha is: every slot scales by (1 - c) and c goes to the owner id's slot.
void fold_outline_coverage(uint32_t* slot_ids, float* slot_cover, size_t slots, size_t pixels,
                           const float* outline, const uint32_t* owner, int threads);

// Small interior lit / shade specks recoloured in place; fills lit (H x W, the classes after).
// The regions are labelled in row bands on the threads and joined at the bands' seams.
void clean_shade(const FrameView& frame, const float* intensity, const std::vector<ToonMaterial>& materials,
                 size_t min_region, int edge_margin, int threads, uint8_t* lit);

// Straight (un-premultiplied) colour of a premultiplied RGBA image, 0 where alpha is 0,
// `channels` a pixel in `out`: 3 (RGB), or 4 (RGBA, alpha as it is: the display
// transform's input, as OCIO runs RGBA scanlines 2.4x faster than RGB ones).
void unpremultiply(const float* rgba, size_t pixels, int threads, float* out, int channels);

// Display-encoded RGB and the alpha of `rgba`, clipped to [0, 1], as 8-bit RGBA
// (rounded half up).
void to_rgba8(const float* rgb, const float* rgba, size_t pixels, int threads, uint8_t* out);

// The alpha of `rgba` as to_rgba8 writes it, into 8-bit RGBA `out` (after OCIO's
// 8-bit display transform, whose alpha a non-finite colour can spoil).
void set_alpha8(const float* rgba, size_t pixels, int threads, uint8_t* out);

// A toon-shaded frame holds a few colours: the straight RGBA of each pixel of a
// premultiplied image as an index into a palette of its distinct colours (equal bit
// for bit), so the display transform runs once a colour. False, with the palette
// left partial, once it would hold more than max_colours.
bool straight_palette(const float* rgba, size_t pixels, size_t max_colours, uint32_t* index,
                      std::vector<float>& palette);

// out[p] = palette8[index[p]] (8-bit RGBA); false where an index is not below colours.
bool gather_rgba8(const uint32_t* index, size_t pixels, const uint8_t* palette8, size_t colours, int threads,
                  uint8_t* out);

}  // namespace celhair::render
