#include "render/cpp/post_process.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <numeric>
#include <unordered_map>

#include "celhair/cpp/parallel.hpp"

namespace celhair::render {
namespace {

constexpr size_t kRowGrain = 8;

// numpy's minimum / maximum / clip: a NaN operand wins.
inline float nan_min(float a, float b) { return std::isnan(a) ? a : (std::isnan(b) ? b : (b < a ? b : a)); }
inline float nan_max(float a, float b) { return std::isnan(a) ? a : (std::isnan(b) ? b : (b > a ? b : a)); }

template <class Fn>
void for_rows(size_t height, int threads, Fn&& fn) {
  parallel_for(height, threads, kRowGrain, [&](size_t begin, size_t end) {
    for (size_t y = begin; y < end; ++y) fn(y);
  });
}

// tan of the angle between the normal and the view ray (outlines.py's slope).
float depth_slope(const FrameView& f, const OutlineThresholds& t, size_t p) {
  float v[3];
  for (int k = 0; k < 3; ++k) v[k] = f.position[3 * p + k] - t.camera_origin[k];
  const float length = nan_max(std::sqrt((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2]), 1e-12f);
  for (float& c : v) c /= length;
  const float* n = f.normal + 3 * p;
  const float c = nan_min(nan_max(std::fabs((n[0] * v[0] + n[1] * v[1]) + n[2] * v[2]), 1e-3f), 1.0f);
  return std::sqrt(1.0f - c * c) / c;
}

// Whether neighbours a (above / left) and b show an edge between them.
bool jump(const FrameView& f, const OutlineThresholds& t, float slope_jump, const float* slope, size_t a,
          size_t b) {
  if (f.object[a] != f.object[b]) return true;
  const float za = f.depth[a], zb = f.depth[b];
  if (!std::isfinite(za) || !std::isfinite(zb)) return false;
  const float near = nan_min(za, zb), gap = std::fabs(za - zb);
  if (gap > t.depth_jump * near) return true;
  const float* na = f.normal + 3 * a;
  const float* nb = f.normal + 3 * b;
  if ((na[0] * nb[0] + na[1] * nb[1]) + na[2] * nb[2] < t.cos_crease) return true;
  return gap > slope_jump * near * (1.0f + nan_min(slope[a], slope[b]));
}

// Near side of a jump with any 4-neighbour (a pair's line goes on its nearer pixel).
bool edge_pixel(const FrameView& f, const OutlineThresholds& t, float slope_jump, const float* slope,
                size_t y, size_t x) {
  const size_t W = f.width, p = y * W + x;
  const float z = f.depth[p];
  if (!std::isfinite(z)) return false;
  if (y + 1 < f.height && jump(f, t, slope_jump, slope, p, p + W) && z <= f.depth[p + W]) return true;
  if (x + 1 < W && jump(f, t, slope_jump, slope, p, p + 1) && z <= f.depth[p + 1]) return true;
  if (y > 0 && jump(f, t, slope_jump, slope, p - W, p) && !(f.depth[p - W] <= z)) return true;
  if (x > 0 && jump(f, t, slope_jump, slope, p - 1, p) && !(f.depth[p - 1] <= z)) return true;
  return false;
}

// The id covering most of a pixel whose centre sample missed but whose samples
// cover at least thin_coverage of it; 0 elsewhere (outlines.py's uncentred_ids).
uint32_t uncentred_id(const FrameView& f, const ThinTips& thin, float thin_coverage, size_t p) {
  const float* share = thin.coverage + thin.slots * p;
  size_t best = 0;
  float total = share[0];
  for (size_t s = 1; s < thin.slots; ++s) {
    if (share[s] > share[best]) best = s;
    total += share[s];
  }
  return f.ids[p] == 0 && total >= thin_coverage ? thin.coverage_ids[thin.slots * p + best] : 0;
}

// One line offset of a material's outline_coverage: the coverage c at (dy, dx) from an edge pixel.
struct Offset {
  int dy, dx;
  float cover;
};

std::vector<Offset> line_offsets(double width) {
  std::vector<Offset> out;
  const int reach = static_cast<int>(std::ceil(width / 2.0 + 0.5));
  for (int dy = -reach; dy <= reach; ++dy) {
    for (int dx = -reach; dx <= reach; ++dx) {
      double c = width / 2.0 + 0.5 - std::hypot(static_cast<double>(dx), static_cast<double>(dy));
      if (c <= 0.0) continue;
      out.push_back({dy, dx, static_cast<float>(std::min(c, 1.0))});
    }
  }
  return out;
}

}  // namespace

void draw_outlines(const FrameView& f, const OutlineThresholds& t,
                   const std::vector<OutlineMaterial>& materials, const ThinTips& thin, int threads,
                   float* coverage, uint32_t* owner) {
  const size_t H = f.height, W = f.width, n = H * W;
  const float slope_jump = static_cast<float>(t.slope_jump);
  std::vector<float> slope(n);
  for_rows(H, threads, [&](size_t y) {
    for (size_t x = 0; x < W; ++x) slope[y * W + x] = depth_slope(f, t, y * W + x);
  });
  std::vector<uint8_t> centre_edge(n);
  for_rows(H, threads, [&](size_t y) {
    for (size_t x = 0; x < W; ++x) centre_edge[y * W + x] = edge_pixel(f, t, slope_jump, slope.data(), y, x);
  });

  // Thin tips: uncentred pixels with no edge pixel at or beside them become edge
  // pixels of the id covering most of them (and of that id's material).
  std::vector<uint8_t> edge(centre_edge);
  std::vector<int64_t> line_material(f.material, f.material + n);
  std::vector<uint32_t> line_id(f.ids, f.ids + n);
  if (thin.coverage != nullptr) {
    const float thin_coverage = t.thin_coverage;
    for_rows(H, threads, [&](size_t y) {
      for (size_t x = 0; x < W; ++x) {
        const size_t p = y * W + x;
        const uint32_t id = uncentred_id(f, thin, thin_coverage, p);
        if (id == 0) continue;
        const bool near = centre_edge[p] || (y > 0 && centre_edge[p - W]) ||
                          (y + 1 < H && centre_edge[p + W]) || (x > 0 && centre_edge[p - 1]) ||
                          (x + 1 < W && centre_edge[p + 1]);
        if (near) continue;
        edge[p] = 1;
        line_id[p] = id;
        line_material[p] = id < thin.id_count ? thin.id_material[id] : -1;
      }
    });
  }

  // Summed edge counts, so a pixel far from every edge skips the line offsets.
  std::vector<uint32_t> integral((H + 1) * (W + 1), 0);
  for (size_t y = 0; y < H; ++y) {
    uint32_t row = 0;
    for (size_t x = 0; x < W; ++x) {
      row += edge[y * W + x];
      integral[(y + 1) * (W + 1) + x + 1] = integral[y * (W + 1) + x + 1] + row;
    }
  }
  std::vector<std::vector<Offset>> offsets(materials.size());
  int reach = 0;
  for (size_t m = 0; m < materials.size(); ++m) {
    if (!materials[m].enabled) continue;
    offsets[m] = line_offsets(materials[m].width);
    for (const Offset& o : offsets[m]) reach = std::max({reach, std::abs(o.dy), std::abs(o.dx)});
  }

  for_rows(H, threads, [&](size_t y) {
    const size_t y0 = y >= size_t(reach) ? y - reach : 0, y1 = std::min(H, y + reach + 1);
    for (size_t x = 0; x < W; ++x) {
      const size_t p = y * W + x;
      float total = 0.0f, rgb[3] = {0.0f, 0.0f, 0.0f};
      uint32_t who = 0;
      const size_t x0 = x >= size_t(reach) ? x - reach : 0, x1 = std::min(W, x + reach + 1);
      const uint32_t nearby = integral[y1 * (W + 1) + x1] - integral[y0 * (W + 1) + x1] -
                              integral[y1 * (W + 1) + x0] + integral[y0 * (W + 1) + x0];
      for (size_t m = 0; nearby && m < materials.size(); ++m) {
        float cover = 0.0f;
        uint32_t id = 0;
        for (const Offset& o : offsets[m]) {
          const long sy = static_cast<long>(y) - o.dy, sx = static_cast<long>(x) - o.dx;
          if (sy < 0 || sx < 0 || sy >= long(H) || sx >= long(W)) continue;
          const size_t s = static_cast<size_t>(sy) * W + static_cast<size_t>(sx);
          if (!edge[s] || line_material[s] != static_cast<int64_t>(m)) continue;
          if (o.cover > cover) id = line_id[s];
          cover = nan_max(cover, o.cover);
        }
        if (cover > total) {
          total = cover;
          for (int k = 0; k < 3; ++k) rgb[k] = materials[m].rgb[k];
          who = id;
        }
      }
      float* b = f.beauty + 4 * p;
      const float keep = 1.0f - total;
      for (int k = 0; k < 3; ++k) b[k] = b[k] * keep + rgb[k] * total;
      b[3] = b[3] * keep + total;
      coverage[p] = total;
      owner[p] = who;
    }
  });
}

void fold_outline_coverage(uint32_t* slot_ids, float* slot_cover, size_t slots, size_t pixels,
                           const float* outline, const uint32_t* owner, int threads) {
  parallel_for(pixels, threads, 4096, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) {
      const float c = outline[p];
      uint32_t* ids = slot_ids + slots * p;
      float* cover = slot_cover + slots * p;
      for (size_t s = 0; s < slots; ++s) cover[s] *= 1.0f - c;
      if (!(c > 0.0f)) continue;
      const uint32_t who = owner[p];
      size_t slot = slots, free = slots, smallest = 0;
      for (size_t s = 0; s < slots; ++s) {
        if (ids[s] == who && slot == slots) slot = s;
        if (ids[s] == 0 && free == slots) free = s;
        if (cover[s] < cover[smallest]) smallest = s;
      }
      if (slot == slots) {
        slot = free != slots ? free : smallest;
        cover[slot] = 0.0f;
      }
      ids[slot] = who;
      cover[slot] += c;
    }
  });
}

namespace {

size_t find_root(std::vector<uint32_t>& parent, size_t p) {
  while (parent[p] != p) {
    parent[p] = parent[parent[p]];
    p = parent[p];
  }
  return p;
}

void unite(std::vector<uint32_t>& parent, size_t a, size_t b) {
  a = find_root(parent, a);
  b = find_root(parent, b);
  if (a != b) parent[std::max(a, b)] = static_cast<uint32_t>(std::min(a, b));
}

}  // namespace

void clean_shade(const FrameView& f, const float* intensity, const std::vector<ToonMaterial>& materials,
                 size_t min_region, int edge_margin, int threads, uint8_t* lit) {
  const size_t H = f.height, W = f.width, n = H * W;
  const long M = static_cast<long>(materials.size());
  // Pixel-centre classes of eq. 26 (shade_regions.py's lit_classes).
  for_rows(H, threads, [&](size_t y) {
    for (size_t x = 0; x < W; ++x) {
      const size_t p = y * W + x;
      const int32_t m = f.material[p];
      lit[p] = M > 0 && m >= 0 && intensity[4 * p + 1] > materials[std::min<long>(m, M - 1)].t_diffuse;
    }
  });
  // A pixel is interior when nothing within edge_margin (4-connected steps, inside
  // the image) shows another material.
  std::vector<uint8_t> interior(n);
  for_rows(H, threads, [&](size_t y) {
    for (size_t x = 0; x < W; ++x) {
      const int32_t m = f.material[y * W + x];
      bool inside = true;
      for (int dy = -edge_margin; inside && dy <= edge_margin; ++dy) {
        const long sy = static_cast<long>(y) + dy;
        if (sy < 0 || sy >= long(H)) continue;
        const int span = edge_margin - std::abs(dy);
        for (int dx = -span; dx <= span; ++dx) {
          const long sx = static_cast<long>(x) + dx;
          if (sx < 0 || sx >= long(W)) continue;
          if (f.material[static_cast<size_t>(sy) * W + static_cast<size_t>(sx)] != m) {
            inside = false;
            break;
          }
        }
      }
      interior[y * W + x] = inside;
    }
  });
  // 4-connected regions of one material and one class.
  auto key = [&](size_t p) -> long {
    const int32_t m = f.material[p];
    return m >= 0 && m < M ? 2L * m + lit[p] : -1L;
  };
  std::vector<uint32_t> parent(n);
  std::iota(parent.begin(), parent.end(), 0u);
  for (size_t y = 0; y < H; ++y) {
    for (size_t x = 0; x < W; ++x) {
      const size_t p = y * W + x;
      const long k = key(p);
      if (k < 0) continue;
      if (x > 0 && key(p - 1) == k) unite(parent, p, p - 1);
      if (y > 0 && key(p - W) == k) unite(parent, p, p - W);
    }
  }
  std::vector<uint32_t> size(n, 0);
  std::vector<uint8_t> all_interior(n, 1);
  for (size_t p = 0; p < n; ++p) {
    if (key(p) < 0) continue;
    const size_t r = find_root(parent, p);
    parent[p] = static_cast<uint32_t>(r);
    ++size[r];
    all_interior[r] &= interior[p];
  }
  // Small interior specks take the other class: recoloured with its diffuse colour,
  // the highlight of eq. 25 kept.
  for_rows(H, threads, [&](size_t y) {
    for (size_t x = 0; x < W; ++x) {
      const size_t p = y * W + x;
      if (key(p) < 0) continue;
      const size_t r = parent[p];
      if (size[r] >= min_region || !all_interior[r]) continue;
      const ToonMaterial& toon = materials[f.material[p]];
      const float* colour = lit[p] ? toon.c_shade : toon.c_diffuse;
      const bool highlight = intensity[4 * p] > toon.t_specular;
      float* b = f.beauty + 4 * p;
      for (int k = 0; k < 3; ++k) b[k] = b[3] * (colour[k] + (highlight ? toon.c_specular[k] : 0.0f));
      lit[p] = !lit[p];
    }
  });
}

void unpremultiply(const float* rgba, size_t pixels, int threads, float* rgb) {
  parallel_for(pixels, threads, 16384, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) {
      const float a = rgba[4 * p + 3];
      const float d = nan_max(a, 1e-12f);
      for (int k = 0; k < 3; ++k) rgb[3 * p + k] = a > 0.0f ? rgba[4 * p + k] / d : 0.0f;
    }
  });
}

namespace {

// [0, 1] -> 0..255, rounded half up; NaN -> 0.
inline uint8_t byte(float v) {
  if (std::isnan(v)) return 0;
  v = std::min(std::max(v, 0.0f), 1.0f);
  return static_cast<uint8_t>(v * 255.0f + 0.5f);
}

}  // namespace

void to_rgba8(const float* rgb, const float* rgba, size_t pixels, int threads, uint8_t* out) {
  parallel_for(pixels, threads, 16384, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) {
      for (int k = 0; k < 3; ++k) out[4 * p + k] = byte(rgb[3 * p + k]);
      out[4 * p + 3] = byte(rgba[4 * p + 3]);
    }
  });
}

void unpremultiply_rgba(const float* rgba, size_t pixels, int threads, float* out) {
  parallel_for(pixels, threads, 16384, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) {
      const float a = rgba[4 * p + 3];
      const float d = nan_max(a, 1e-12f);
      for (int k = 0; k < 3; ++k) out[4 * p + k] = a > 0.0f ? rgba[4 * p + k] / d : 0.0f;
      out[4 * p + 3] = a;
    }
  });
}

void set_alpha8(const float* rgba, size_t pixels, int threads, uint8_t* out) {
  parallel_for(pixels, threads, 65536, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) out[4 * p + 3] = byte(rgba[4 * p + 3]);
  });
}

bool straight_palette(const float* rgba, size_t pixels, size_t max_colours, uint32_t* index,
                      std::vector<float>& palette) {
  struct Colour {
    uint32_t bits[4];
    bool operator==(const Colour& o) const { return std::memcmp(bits, o.bits, sizeof(bits)) == 0; }
  };
  struct Hash {
    size_t operator()(const Colour& c) const {
      uint64_t h = 1469598103934665603ull;
      for (uint32_t b : c.bits) h = (h ^ b) * 1099511628211ull;
      return static_cast<size_t>(h);
    }
  };
  std::unordered_map<Colour, uint32_t, Hash> found;
  palette.clear();
  Colour previous{};
  uint32_t previous_index = 0;
  for (size_t p = 0; p < pixels; ++p) {
    const float a = rgba[4 * p + 3];
    const float d = nan_max(a, 1e-12f);
    float straight[4];
    for (int k = 0; k < 3; ++k) straight[k] = a > 0.0f ? rgba[4 * p + k] / d : 0.0f;
    straight[3] = a;
    Colour c;
    std::memcpy(c.bits, straight, sizeof(c.bits));
    if (p == 0 || !(c == previous)) {  // toon regions: runs of one colour along a row
      auto [it, added] = found.try_emplace(c, static_cast<uint32_t>(found.size()));
      if (added) {
        if (found.size() > max_colours) return false;
        palette.insert(palette.end(), straight, straight + 4);
      }
      previous = c;
      previous_index = it->second;
    }
    index[p] = previous_index;
  }
  return true;
}

bool gather_rgba8(const uint32_t* index, size_t pixels, const uint8_t* palette8, size_t colours, int threads,
                  uint8_t* out) {
  std::atomic<bool> valid{true};
  parallel_for(pixels, threads, 65536, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) {
      const uint32_t i = index[p];
      if (i >= colours) {
        valid = false;
        return;
      }
      std::memcpy(out + 4 * p, palette8 + 4 * size_t(i), 4);
    }
  });
  return valid;
}

}  // namespace celhair::render
