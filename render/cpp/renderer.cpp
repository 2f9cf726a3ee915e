#include "render/cpp/renderer.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <utility>
#include <vector>

#include "celhair/cpp/parallel.hpp"

namespace celhair::render {
namespace {

constexpr size_t kRefineTiles = 64;  // tiles per chunk of the refine pass
// How far past the midpoint between two pixel centres a class boundary may lie and
// still have the nearer pixel's neighbour sampled too (in pixels): the intensities
// are not quite linear between the centres. On the full head at 1080p (--spp 4
// --adaptive against a uniform 4 spp render; 0.5 % of pixels may be off by more than
// 0.004): 0.05 refines 3.26 % of the pixels, 0.29 % off, at 1.34x the 1 spp CPU time;
// 0.1 3.48 %, 0.25 % off, 1.42x; 0 3.06 %, 0.33 % off, 1.31x; both sides of every
// class boundary 5.1 %.
constexpr float kClassMargin = 0.05f;

uint32_t hash32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

float unit_float(uint32_t x) { return static_cast<float>(hash32(x) >> 8) * (1.0f / 16777216.0f); }

// Sub-pixel position of sample s of pixel (px, py); s < 0 is the pixel centre.
void sample_offset(const RenderInputs& in, int px, int py, int s, float& sx, float& sy) {
  if (s < 0 || in.spp == 1) {
    sx = sy = 0.5f;
    return;
  }
  const int gx = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(in.spp))));
  const int gy = (in.spp + gx - 1) / gx;
  const int cx = s % gx, cy = s / gx;
  const uint32_t key = hash32(in.seed * 0x9E3779B9U ^ hash32(static_cast<uint32_t>(py * in.width + px))) ^
                       static_cast<uint32_t>(s) * 0x85EBCA6BU;
  sx = (cx + unit_float(key)) / gx;
  sy = (cy + unit_float(key ^ 0x68E31DA4U)) / gy;
}

struct Sample {
  bool hit = false;
  float t = std::numeric_limits<float>::infinity();
  float normal[3] = {0, 0, 0};
  uint32_t id = 0;
  int material = -1;
};

void normalise(float v[3]) {
  const float len = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  if (len > 0.0f) {
    for (int k = 0; k < 3; ++k) v[k] /= len;
  }
}

// What one 16-ray packet traces: per lane a pixel and its sample (s < 0: the centre).
struct Lanes {
  int px[16] = {}, py[16] = {}, sample[16] = {};
  bool used[16] = {};
  void set(int i, int x, int y, int s) {
    px[i] = x;
    py[i] = y;
    sample[i] = s;
    used[i] = true;
  }
};

class TileRenderer {
 public:
  TileRenderer(const RenderInputs& in, const RenderOutputs& out) : in_(in), out_(out) {}

  // Uniform sampling: the AOV pass at the pixel centres (with spp > 1), then spp
  // samples averaged into the beauty. Adaptive sampling's first pass: the centre
  // sample alone, as both beauty and AOVs.
  void tile(int x0, int y0) {
    clear_tile(x0, y0, false);
    if (in_.spp == 1 || in_.adaptive) {
      trace(tile_lanes(x0, y0, -1), 1.0f, true);
      return;
    }
    trace(tile_lanes(x0, y0, -1), 0.0f, true);
    for (int s = 0; s < in_.spp; ++s) trace(tile_lanes(x0, y0, s), 1.0f / in_.spp, false);
  }

  // Zeroes the tile's pixels of the buffers its samples add to (the beauty and the
  // coverage), and where `empty` writes its AOVs as an empty pixel's (a cancelled
  // frame's tiles that never ran): here, on the tile's thread, rather than the whole
  // frame on one thread before the tiles start (100 MB of coverage at 1080p).
  void clear_tile(int x0, int y0, bool empty) {
    const int x1 = std::min(x0 + kTile, in_.width), y1 = std::min(y0 + kTile, in_.height);
    for (int py = y0; py < y1; ++py) {
      const size_t first = static_cast<size_t>(py) * in_.width + x0, count = static_cast<size_t>(x1 - x0);
      std::fill(out_.beauty + 4 * first, out_.beauty + 4 * (first + count), 0.0f);
      if (out_.coverage_ids) {
        std::fill(out_.coverage_ids + kCoverageSlots * first,
                  out_.coverage_ids + kCoverageSlots * (first + count), 0u);
        std::fill(out_.coverage + kCoverageSlots * first, out_.coverage + kCoverageSlots * (first + count),
                  0.0f);
      }
      if (!empty) continue;
      std::fill(out_.normal + 3 * first, out_.normal + 3 * (first + count), 0.0f);
      std::fill(out_.position + 3 * first, out_.position + 3 * (first + count), 0.0f);
      std::fill(out_.depth + first, out_.depth + first + count, std::numeric_limits<float>::infinity());
      std::fill(out_.id + first, out_.id + first + count, 0u);
      std::fill(out_.material + first, out_.material + first + count, -1);
      std::fill(out_.intensity + 4 * first, out_.intensity + 4 * (first + count), 0.0f);
    }
  }

  // Adaptive sampling's second pass (after every tile's first), over tiles [begin,
  // end): the pixels whose centre sample differs from a 4-neighbour's
  // (needs_samples) get the spp stratified samples of uniform sampling in place of
  // the centre sample. Their (pixel, sample) pairs are packed 16 to a packet
  // across the tiles, pixel by pixel in sample order: a tile's few flagged
  // pixels would otherwise take spp packets of mostly idle lanes, each paying the
  // whole packet's Embree traversal.
  void refine(size_t begin, size_t end, int tiles_x, CancelToken& token) {
    flagged_.clear();
    for (size_t t = begin; t < end && !token.is_cancelled(); ++t) {
      const int x0 = static_cast<int>(t % tiles_x) * kTile, y0 = static_cast<int>(t / tiles_x) * kTile;
      for (int i = 0; i < 16; ++i) {
        const int px = x0 + i % kTile, py = y0 + i / kTile;
        if (px < in_.width && py < in_.height && needs_samples(px, py)) flag(px, py);
      }
      token.tiles_done.fetch_add(1, std::memory_order_relaxed);
    }
    if (token.is_cancelled()) return;
    Lanes lanes;
    int n = 0;
    for (const auto& [px, py] : flagged_) {
      for (int s = 0; s < in_.spp; ++s) {
        lanes.set(n++, px, py, s);
        if (n == 16) {
          trace(lanes, 1.0f / in_.spp, false);
          n = 0;
        }
      }
    }
    if (n > 0) {
      for (int i = n; i < 16; ++i) lanes.used[i] = false;
      trace(lanes, 1.0f / in_.spp, false);
    }
  }

  MarchStats stats;

 private:
  // Whether pixel p needs samples because its centre sample and its neighbour q's
  // (AOVs of the first pass) differ in what changes the flat toon colour: coverage,
  // object, material, or toon shading class (highlight or not, lit or shade). Both
  // pixels of a coverage, object or material edge are sampled (where the edge
  // crosses between them is unknown); a class boundary is placed along the
  // centres by the intensity that crosses its threshold (linear between them), and
  // only the pixel whose half holds it, give or take kClassMargin, is sampled.
  // Depth jumps and creases are no criterion: they draw outlines, from the centre
  // AOVs alone, but leave the flat colour as it is (sampling them too refined 8 %
  // more pixels of the full head for 0.05 % of pixels closer to uniform sampling).
  bool refines(size_t p, size_t q) const {
    const uint32_t ip = out_.id[p], iq = out_.id[q];
    if ((ip == 0) != (iq == 0)) return true;
    if (ip == 0) return false;
    const auto& firsts = in_.object_firsts;
    if (std::upper_bound(firsts.begin(), firsts.end(), ip) !=
        std::upper_bound(firsts.begin(), firsts.end(), iq))
      return true;
    if (out_.material[p] != out_.material[q]) return true;
    const int m = std::clamp(out_.material[p], 0, static_cast<int>(in_.materials.size()) - 1);
    const ToonMaterial& mat = in_.materials[m];
    return crossing_near(p, q, 0, mat.t_specular) || crossing_near(p, q, 1, mat.t_diffuse);
  }

  // Whether intensity k crosses `threshold` between the centres of p and q within
  // p's half of the way (plus kClassMargin).
  bool crossing_near(size_t p, size_t q, int k, float threshold) const {
    const float ip = out_.intensity[4 * p + k], iq = out_.intensity[4 * q + k];
    if ((ip > threshold) == (iq > threshold)) return false;
    return (threshold - ip) / (iq - ip) <= 0.5f + kClassMargin;
  }

  bool needs_samples(int px, int py) const {
    const size_t p = static_cast<size_t>(py) * in_.width + px;
    return (px > 0 && refines(p, p - 1)) || (px + 1 < in_.width && refines(p, p + 1)) ||
           (py > 0 && refines(p, p - in_.width)) || (py + 1 < in_.height && refines(p, p + in_.width));
  }

  // One 16-ray packet, a sample of a pixel per used lane: its colour added to the
  // beauty with `weight` (none when 0), its hit written to the AOVs when `aov`.
  void trace(const Lanes& lanes, float weight, bool aov) {
    const Camera& cam = in_.camera;
    alignas(64) int valid[16];
    alignas(64) RTCRayHit16 rays;
    float dirs[16][3];
    float cosines[16];
    Sample samples[16];
    for (int i = 0; i < 16; ++i) {
      const int px = lanes.px[i], py = lanes.py[i];
      valid[i] = lanes.used[i] ? -1 : 0;
      float sx = 0.5f, sy = 0.5f;
      if (valid[i]) sample_offset(in_, px, py, lanes.sample[i], sx, sy);
      const float u = ((px + sx) / in_.width) * 2.0f - 1.0f;
      const float v = 1.0f - ((py + sy) / in_.height) * 2.0f;
      const float a = u * cam.tan_x + cam.offset_x, b = v * cam.tan_y + cam.offset_y;
      float* d = dirs[i];
      for (int k = 0; k < 3; ++k) d[k] = -cam.back[k] + a * cam.right[k] + b * cam.up[k];
      normalise(d);
      cosines[i] = -(d[0] * cam.back[0] + d[1] * cam.back[1] + d[2] * cam.back[2]);
      set_lane(rays, i, cam.origin, d, cam.near_clip / cosines[i], cam.far_clip / cosines[i]);
    }
    float tfar[16];
    for (int i = 0; i < 16; ++i) tfar[i] = rays.ray.tfar[i];

    // Surfaces first, closest hit.
    if (in_.surfaces && !in_.surfaces->empty()) {
      in_.surfaces->intersect16(valid, rays);
      for (int i = 0; i < 16; ++i) {
        if (!valid[i] || rays.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID) continue;
        Sample& smp = samples[i];
        smp.hit = true;
        smp.t = rays.ray.tfar[i];
        tfar[i] = smp.t;
        smp.normal[0] = rays.hit.Ng_x[i];
        smp.normal[1] = rays.hit.Ng_y[i];
        smp.normal[2] = rays.hit.Ng_z[i];
        float shading[3];
        if (in_.surfaces->shading_normal(rays.hit.geomID[i], rays.hit.primID[i], rays.hit.u[i], rays.hit.v[i],
                                         shading)) {
          // Interpolated normals face the same side as the facet.
          const float side =
              shading[0] * smp.normal[0] + shading[1] * smp.normal[1] + shading[2] * smp.normal[2];
          for (int k = 0; k < 3; ++k) smp.normal[k] = side < 0.0f ? -shading[k] : shading[k];
        }
        normalise(smp.normal);
        const float* d = dirs[i];
        if (smp.normal[0] * d[0] + smp.normal[1] * d[1] + smp.normal[2] * d[2] > 0.0f) {
          for (int k = 0; k < 3; ++k) smp.normal[k] = -smp.normal[k];
        }
        const SurfaceInfo info = in_.surfaces->info(rays.hit.geomID[i], rays.hit.primID[i]);
        smp.material = info.material;
        smp.id = info.id;
      }
    }

    // Hair: each field marched up to the nearest hit so far.
    for (const HairLayer* layer : in_.hair) {
      for (int i = 0; i < 16; ++i) {
        rays.ray.tfar[i] = tfar[i];
        rays.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
      }
      if (in_.march.mode == MarchMode::Lipschitz) {
        march_chunked(*layer, valid, rays, dirs, tfar, samples);
        continue;
      }
      // Paper mode marches the paper's boxes (section 6.3) as they are, every box
      // of the ray at once (its fixed steps stay on one grid); the marcher takes
      // the hits in any order.
      layer->packets->query_packet(valid, rays, lanes_, false, nullptr);
      for (int i = 0; i < 16; ++i) {
        if (!valid[i] || lanes_[i].empty()) continue;
        MarchHit hit;
        if (march_ray(*layer->field, nullptr, lanes_[i], in_.camera.origin, dirs[i], rays.ray.tnear[i],
                      tfar[i], in_.march, scratch_, hit, stats) &&
            hit.t < tfar[i]) {
          record(*layer, hit, samples[i], tfar[i]);
        }
      }
    }

    // Shade and write.
    const size_t nlights = in_.lights.size() / 3;
    for (int i = 0; i < 16; ++i) {
      if (!valid[i]) continue;
      const int px = lanes.px[i], py = lanes.py[i];
      const size_t pix = static_cast<size_t>(py) * in_.width + px;
      const Sample& smp = samples[i];
      ToonIntensities inten{0, 0, 0, 0};
      float rgb[3] = {0, 0, 0};
      if (smp.hit) {
        const int m = std::clamp(smp.material, 0, static_cast<int>(in_.materials.size()) - 1);
        if (nlights > 0) {
          inten = toon_intensities(smp.normal, in_.lights.data(), static_cast<int>(nlights), in_.head);
        }
        toon_colour(inten, in_.materials[m], rgb);
      }
      if (weight > 0.0f && smp.hit) {
        float* b = out_.beauty + 4 * pix;
        for (int k = 0; k < 3; ++k) b[k] += weight * rgb[k];
        b[3] += weight;
        if (out_.coverage_ids) add_coverage(pix, smp.id, weight);
      }
      if (aov) {
        const float* d = dirs[i];
        if (smp.hit) {
          for (int k = 0; k < 3; ++k) {
            out_.normal[3 * pix + k] = smp.normal[k];
            out_.position[3 * pix + k] = in_.camera.origin[k] + smp.t * d[k];
          }
          out_.depth[pix] = smp.t * cosines[i];
          out_.id[pix] = smp.id;
          out_.material[pix] = smp.material;
          out_.intensity[4 * pix + 0] = inten.specular;
          out_.intensity[4 * pix + 1] = inten.diffuse;
          out_.intensity[4 * pix + 2] = inten.latitude;
          out_.intensity[4 * pix + 3] = inten.longitude;
        } else {
          for (int k = 0; k < 3; ++k) out_.normal[3 * pix + k] = out_.position[3 * pix + k] = 0.0f;
          out_.depth[pix] = std::numeric_limits<float>::infinity();
          out_.id[pix] = 0;
          out_.material[pix] = -1;
          for (int k = 0; k < 4; ++k) out_.intensity[4 * pix + k] = 0.0f;
        }
      }
    }
  }

  // The sample's share to its id's slot (a pixel belongs to one tile, so to one
  // thread). Past kCoverageSlots distinct ids the rest goes uncounted.
  void add_coverage(size_t pix, uint32_t id, float w) {
    uint32_t* ids = out_.coverage_ids + kCoverageSlots * pix;
    float* cover = out_.coverage + kCoverageSlots * pix;
    for (int k = 0; k < kCoverageSlots; ++k) {
      if (ids[k] == id || ids[k] == 0) {
        ids[k] = id;
        cover[k] += w;
        return;
      }
    }
  }

  void record(const HairLayer& layer, const MarchHit& hit, Sample& smp, float& tfar) {
    smp.hit = true;
    smp.t = hit.t;
    tfar = hit.t;
    for (int k = 0; k < 3; ++k) smp.normal[k] = hit.normal[k];
    smp.id = layer.id_base + hit.curve;
    smp.material = hit.curve < layer.curve_material.size() ? layer.curve_material[hit.curve] : 0;
  }

  // Lipschitz mode: each lane's first box entry (a closest-hit query), then its
  // boxes in chunks of ray [lo, lo + len] (len doubling from layer.chunk) marched
  // one after the other until a surface is found: boxes behind the hit are never
  // gathered. Box intervals are clipped to the span capsules in the callback.
  void march_chunked(const HairLayer& layer, const int* valid, RTCRayHit16& rays, const float (*dirs)[3],
                     float* tfar, Sample* samples) {
    float first[16];
    float start[16];
    for (int i = 0; i < 16; ++i) start[i] = rays.ray.tnear[i];
    layer.packets->query_first(valid, rays, &layer.capsules, first);
    alignas(64) int live[16];
    float lo[16], len[16];
    bool counted[16] = {};     // stats count a ray once, however many chunks it takes
    alignas(64) int gone[16];  // live lanes whose last chunk held no box
    bool any = false;
    for (int i = 0; i < 16; ++i) {
      live[i] = valid[i] && first[i] < tfar[i] ? -1 : 0;
      lo[i] = std::max(first[i], start[i]);
      len[i] = layer.chunk;
      any = any || live[i];
    }
    while (any) {
      for (int i = 0; i < 16; ++i) {
        rays.ray.tnear[i] = live[i] ? lo[i] : start[i];
        rays.ray.tfar[i] = live[i] ? std::min(lo[i] + len[i], tfar[i]) : tfar[i];
        rays.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
      }
      layer.packets->query_packet(live, rays, lanes_, false, &layer.capsules);
      any = false;
      for (int i = 0; i < 16; ++i) {
        if (!live[i]) continue;
        const float hi = rays.ray.tfar[i];
        MarchHit hit;
        const uint64_t rays_before = stats.rays;
        const bool found =
            !lanes_[i].empty() && march_ray(*layer.field, &layer.capsules, lanes_[i], in_.camera.origin,
                                            dirs[i], lo[i], hi, in_.march, scratch_, hit, stats);
        if (stats.rays != rays_before) {
          if (counted[i]) stats.rays = rays_before;
          counted[i] = true;
        }
        if (found) {
          if (hit.t < tfar[i]) record(layer, hit, samples[i], tfar[i]);
          live[i] = 0;
        } else if (!(hi < tfar[i])) {
          live[i] = 0;
        } else {
          lo[i] = hi;
          len[i] *= 2.0f;
        }
        gone[i] = live[i] && lanes_[i].empty() ? -1 : 0;
        any = any || live[i];
      }
      if (any) skip_empty_chunks(layer, gone, rays, tfar, live, lo, len);
    }
    for (int i = 0; i < 16; ++i) rays.ray.tnear[i] = start[i];
  }

  // A lane whose last chunk held no box (it has left the hair, or crosses a gap) would
  // gather empty chunks, doubling, up to its next box or its end (ten or more packet
  // traversals for a ray that passes through the hair): its next capsule entry (one
  // closest-hit query over the rest of the lane) says which of them are empty, and
  // those are skipped; the chunks the lane still gathers and marches are the ones it
  // gathered before. Both queries clip a box by the same operations but for the
  // capsule's padding, 1e-6 (|t0| + |t1| + 1) with the interval's own ends
  // (clip_capsule), so an entry found by either is within 2e-6 (2 tfar + 1) of the
  // other's, and a chunk is skipped only where it ends that much before the entry
  // (an interval thinner than that, which one may keep and the other drop, lies on
  // its capsule's surface, where the span's kernel is 0).
  void skip_empty_chunks(const HairLayer& layer, const int* gone, RTCRayHit16& rays, const float* tfar,
                         int* live, float* lo, float* len) {
    if (std::none_of(gone, gone + 16, [](int g) { return g != 0; })) return;
    for (int i = 0; i < 16; ++i) {
      rays.ray.tnear[i] = lo[i];
      rays.ray.tfar[i] = tfar[i];
      rays.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    }
    float next[16];
    layer.packets->query_first(gone, rays, &layer.capsules, next);
    for (int i = 0; i < 16; ++i) {
      if (!gone[i]) continue;
      const float margin = 2e-6f * (2.0f * tfar[i] + 1.0f);
      for (;;) {
        const float hi = std::min(lo[i] + len[i], tfar[i]);
        if (!(hi < next[i] - margin)) break;  // this chunk may hold the entry: gathered as before
        if (!(hi < tfar[i])) {
          live[i] = 0;  // no box left before the lane's end
          break;
        }
        lo[i] = hi;
        len[i] *= 2.0f;
      }
    }
  }

  // The samples replace the centre sample, in the beauty and the coverage.
  void flag(int px, int py) {
    const size_t pix = static_cast<size_t>(py) * in_.width + px;
    std::fill(out_.beauty + 4 * pix, out_.beauty + 4 * pix + 4, 0.0f);
    if (out_.coverage_ids) {
      std::fill(out_.coverage_ids + kCoverageSlots * pix, out_.coverage_ids + kCoverageSlots * (pix + 1), 0u);
      std::fill(out_.coverage + kCoverageSlots * pix, out_.coverage + kCoverageSlots * (pix + 1), 0.0f);
    }
    flagged_.emplace_back(px, py);
    ++stats.refined_pixels;
  }

  // Sample s (s < 0: the centre) of each of the tile's pixels inside the image.
  Lanes tile_lanes(int x0, int y0, int s) const {
    Lanes lanes;
    for (int i = 0; i < 16; ++i) {
      const int px = x0 + i % kTile, py = y0 + i / kTile;
      lanes.set(i, px, py, s);
      lanes.used[i] = px < in_.width && py < in_.height;
    }
    return lanes;
  }

  const RenderInputs& in_;
  const RenderOutputs& out_;
  std::vector<std::pair<int, int>> flagged_;  // refine: the pixels to sample, in tile order
  std::vector<BoxHit> lanes_[16];
  MarchScratch scratch_;
};

}  // namespace

MarchStats render_image(const RenderInputs& in, const RenderOutputs& out) {
  if (in.width <= 0 || in.height <= 0) throw std::invalid_argument("image size must be positive");
  if (in.spp < 1) throw std::invalid_argument("samples per pixel must be at least 1");
  if (in.materials.empty()) throw std::invalid_argument("at least one material is needed");
  const int tiles_x = (in.width + kTile - 1) / kTile, tiles_y = (in.height + kTile - 1) / kTile;
  MarchStats total;
  std::mutex total_mutex;
  CancelToken uncancellable;
  CancelToken& token = in.cancel ? *in.cancel : uncancellable;
  const size_t tiles = static_cast<size_t>(tiles_x) * tiles_y;
  if (in.previous) {
    if (in.spp != 1 || out.coverage_ids) throw std::invalid_argument("a re-render is 1 spp with no coverage");
    if (in.tiles.size() != tiles) throw std::invalid_argument("a re-render needs one flag per tile");
    // Whole buffers at once (a tile's rows are 4 pixels: copied tile by tile, this took
    // 10x longer); the flagged tiles are then marched over them.
    const size_t n = static_cast<size_t>(in.width) * in.height;
    const RenderOutputs& p = *in.previous;
    std::copy(p.beauty, p.beauty + 4 * n, out.beauty);
    std::copy(p.normal, p.normal + 3 * n, out.normal);
    std::copy(p.position, p.position + 3 * n, out.position);
    std::copy(p.depth, p.depth + n, out.depth);
    std::copy(p.id, p.id + n, out.id);
    std::copy(p.intensity, p.intensity + 4 * n, out.intensity);
    std::copy(p.material, p.material + n, out.material);
  }
  parallel_for(tiles, in.threads, 8, [&](size_t begin, size_t end) {
    TileRenderer renderer(in, out);
    for (size_t t = begin; t < end; ++t) {
      const int x0 = static_cast<int>(t % tiles_x) * kTile, y0 = static_cast<int>(t / tiles_x) * kTile;
      if (token.is_cancelled()) {
        renderer.clear_tile(x0, y0, true);  // a cancelled frame's tiles not rendered are empty
        continue;
      }
      if (in.previous && !in.tiles[t]) {
        token.tiles_done.fetch_add(1, std::memory_order_relaxed);
        continue;  // its pixels are the previous frame's, copied already
      }
      renderer.tile(x0, y0);
      token.tiles_done.fetch_add(1, std::memory_order_relaxed);
    }
    std::lock_guard<std::mutex> lock(total_mutex);
    total.add(renderer.stats);
  });
  if (in.adaptive && in.spp > 1) {
    // Chunks of kRefineTiles tiles (a strip of the image), so that a chunk's few
    // flagged pixels fill whole packets.
    parallel_for(tiles, in.threads, kRefineTiles, [&](size_t begin, size_t end) {
      TileRenderer renderer(in, out);
      renderer.refine(begin, end, tiles_x, token);
      std::lock_guard<std::mutex> lock(total_mutex);
      total.add(renderer.stats);
    });
  }
  return total;
}

}  // namespace celhair::render
