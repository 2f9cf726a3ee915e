// The render loop: 4x4 pixel tiles across threads; per tile and sample one
// 16-ray packet is traced against the surfaces (closest hit), then against each
// hair field's span boxes, and each lane is marched (marcher.hpp) up to the
// nearest surface hit, so hair and meshes composite by depth. In lipschitz mode
// the boxes are gathered from each lane's first box entry in doubling chunks of
// ray, so the boxes behind a hit are never traversed. Hits are shaded
// with the paper's toon model (toon_shading.hpp).
//
// Samples: spp stratified samples per pixel (a gx x gy grid, gx = ceil(sqrt(spp)),
// jittered by a hash of (seed, pixel, sample)) are averaged into the beauty; with
// spp = 1 the one sample is the pixel centre. The AOVs (normal, position, depth,
// id, intensities, material) are point samples at the pixel centre (an extra ray
// per pixel when spp > 1), so they stay exact values.
//
// Adaptive sampling (RenderInputs::adaptive, spp > 1): a first pass traces the
// pixel centres alone, as beauty and AOVs; a second pass, once every centre is
// known, gives the spp stratified samples above (in place of the centre sample)
// only to pixels whose centre differs from a 4-neighbour's in coverage, object or
// material (both pixels), or in toon shading class (the pixel on whose side the
// class boundary lies, by the intensities): what changes the flat toon colour.
// Elsewhere the colour is one flat class colour, which the centre sample already
// holds. The second pass packs the flagged pixels' samples 16 to a packet. The
// AOVs are the centre samples as with uniform sampling, so outlines are the same.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "procedurals/cpp/field.hpp"
#include "render/cpp/cancel_token.hpp"
#include "render/cpp/marcher.hpp"
#include "render/cpp/packet_boxes.hpp"
#include "render/cpp/span_capsules.hpp"
#include "render/cpp/surface_scene.hpp"
#include "render/cpp/toon_shading.hpp"

namespace celhair::render {

constexpr int kTile = 4;  // tiles are kTile x kTile pixels (one 16-ray packet)

struct Camera {
  float origin[3];
  float right[3], up[3], back[3];  // unit camera axes in world space (the camera looks along -back)
  float tan_x, tan_y;              // half extents of the image plane at distance 1
  float offset_x, offset_y;        // image plane offset at distance 1 (aperture offsets)
  float near_clip, far_clip;       // along the view axis
};

// One blobby field with its packet box scene, the material of each curve and the
// id of its first curve (curve c has id id_base + c).
struct HairLayer {
  std::unique_ptr<BlobbyField> field;
  std::unique_ptr<PacketBoxScene> packets;
  std::vector<Capsule> capsules;  // one per span
  float chunk = 0.0f;             // first length of ray queried for boxes at a time (lipschitz)
  std::vector<int> curve_material;
  uint32_t id_base = 1;
  double packets_seconds = 0.0, capsules_seconds = 0.0;  // how long their builds took
};

struct RenderOutputs;

struct RenderInputs {
  Camera camera;
  int width = 0, height = 0, spp = 1;
  uint32_t seed = 0;
  int threads = 0;
  MarchSettings march;
  std::vector<float> lights;  // K * 3 unit vectors towards the lights
  HeadFrame head;
  std::vector<ToonMaterial> materials;
  std::vector<const HairLayer*> hair;
  const SurfaceScene* surfaces = nullptr;
  CancelToken* cancel = nullptr;  // checked before each tile; counts the tiles done
  // Adaptive sampling (with spp > 1): the pixel centres first, then spp samples only
  // where a pixel's centre sample differs from a neighbour's (renderer.cpp).
  bool adaptive = false;
  std::vector<uint32_t> object_firsts;  // ascending first id of each object (for adaptive sampling)
  // A re-render (1 spp, no coverage): the tiles (row-major, 1 = march) marched again,
  // every other tile's pixels copied from `previous`, a render of the same image
  // whose march those tiles alone can change (render/rerender.py).
  const RenderOutputs* previous = nullptr;
  std::vector<uint8_t> tiles;
};

constexpr int kCoverageSlots = 6;

// Caller-owned buffers, row-major with row 0 at the top of the image. render_image
// writes every pixel of each (a cancelled frame's tiles that never ran as empty
// pixels), so they need no zeroing beforehand.
struct RenderOutputs {
  float* beauty;      // H*W*4, scene-linear RGB + alpha (coverage)
  float* normal;      // H*W*3
  float* position;    // H*W*3
  float* depth;       // H*W, camera-space depth (distance along the view axis); +inf where empty
  uint32_t* id;       // H*W, 0 where empty
  float* intensity;   // H*W*4: I_specular, I_diffuse, I_latitude, I_longitude
  int32_t* material;  // H*W, -1 where empty
  // Optional (null: not gathered): per pixel, the ids hit by its samples and the
  // share of the samples each took (kCoverageSlots slots, first come first
  // served; 0 id = unused slot). Their sum is the beauty's alpha before outlines.
  uint32_t* coverage_ids = nullptr;  // H*W*kCoverageSlots
  float* coverage = nullptr;         // H*W*kCoverageSlots
};

MarchStats render_image(const RenderInputs& in, const RenderOutputs& out);

}  // namespace celhair::render
