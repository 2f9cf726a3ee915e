#include "render/cpp/post_process.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <numeric>
#include <unordered_map>

#include "celhair/cpp/block_cache.hpp"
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
// The depth order is tested first: of a pair, only the nearer pixel tests the jump.
bool edge_pixel(const FrameView& f, const OutlineThresholds& t, float slope_jump, const float* slope,
                size_t y, size_t x) {
  const size_t W = f.width, p = y * W + x;
  const float z = f.depth[p];
  if (!std::isfinite(z)) return false;
  if (y + 1 < f.height && z <= f.depth[p + W] && jump(f, t, slope_jump, slope, p, p + W)) return true;
  if (x + 1 < W && z <= f.depth[p + 1] && jump(f, t, slope_jump, slope, p, p + 1)) return true;
  if (y > 0 && !(f.depth[p - W] <= z) && jump(f, t, slope_jump, slope, p - W, p)) return true;
  if (x > 0 && !(f.depth[p - 1] <= z) && jump(f, t, slope_jump, slope, p - 1, p)) return true;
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

void object_indices(const uint32_t* ids, size_t pixels, const std::vector<uint32_t>& firsts, int threads,
                    int64_t* object) {
  const auto search = [&](uint32_t id) -> int64_t {
    return id == 0 ? -1 : std::upper_bound(firsts.begin(), firsts.end(), id) - firsts.begin() - 1;
  };
  // The ids count curves and meshes, far fewer than pixels: each id value's object is
  // looked up once, into a table the pixels read without a branch (sparse huge ids
  // are searched pixel by pixel instead).
  uint32_t top = 0;
  for (size_t p = 0; p < pixels; ++p) top = std::max(top, ids[p]);
  if (top > 4 * pixels + 1024) {
    parallel_for(pixels, threads, 16384, [&](size_t begin, size_t end) {
      for (size_t p = begin; p < end; ++p) object[p] = search(ids[p]);
    });
    return;
  }
  std::vector<int64_t> table(size_t(top) + 1);
  for (uint32_t v = 0; v <= top; ++v) table[v] = search(v);
  parallel_for(pixels, threads, 16384, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) object[p] = table[ids[p]];
  });
}

void draw_outlines(const FrameView& f, const OutlineThresholds& t,
                   const std::vector<OutlineMaterial>& materials, const ThinTips& thin, int threads,
                   float* coverage, uint32_t* owner) {
  const size_t H = f.height, W = f.width, n = H * W;
  const float slope_jump = static_cast<float>(t.slope_jump);
  // A jump reads the slopes only of pixels with a finite depth; the others' are left unset.
  CachedBuffer<float> slope(n);
  for_rows(H, threads, [&](size_t y) {
    for (size_t p = y * W; p < (y + 1) * W; ++p)
      if (std::isfinite(f.depth[p])) slope[p] = depth_slope(f, t, p);
  });
  CachedBuffer<uint8_t> centre_edge(n);
  for_rows(H, threads, [&](size_t y) {
    for (size_t x = 0; x < W; ++x) centre_edge[y * W + x] = edge_pixel(f, t, slope_jump, slope.data(), y, x);
  });

  // Thin tips: uncentred pixels with no edge pixel at or beside them become edge
  // pixels of the id covering most of them (and of that id's material). Without
  // sample coverage the lines are the centre samples' own edges, ids and materials.
  const uint8_t* edge = centre_edge.data();
  const int32_t* line_material = f.material;
  const uint32_t* line_id = f.ids;
  CachedBuffer<uint8_t> thin_edge;
  CachedBuffer<int32_t> thin_material;
  CachedBuffer<uint32_t> thin_id;
  if (thin.coverage != nullptr) {
    thin_edge.resize(n), thin_material.resize(n), thin_id.resize(n);
    const float thin_coverage = t.thin_coverage;
    const int64_t material_count = static_cast<int64_t>(materials.size());
    for_rows(H, threads, [&](size_t y) {
      for (size_t x = 0; x < W; ++x) {
        const size_t p = y * W + x;
        thin_edge[p] = centre_edge[p], thin_material[p] = f.material[p], thin_id[p] = f.ids[p];
        const uint32_t id = uncentred_id(f, thin, thin_coverage, p);
        if (id == 0) continue;
        const bool near = centre_edge[p] || (y > 0 && centre_edge[p - W]) ||
                          (y + 1 < H && centre_edge[p + W]) || (x > 0 && centre_edge[p - 1]) ||
                          (x + 1 < W && centre_edge[p + 1]);
        if (near) continue;
        thin_edge[p] = 1;
        thin_id[p] = id;
        // An id's material outside the materials draws no line, as -1 does.
        const int64_t m = id < thin.id_count ? thin.id_material[id] : -1;
        thin_material[p] = m >= 0 && m < material_count ? static_cast<int32_t>(m) : -1;
      }
    });
    edge = thin_edge.data(), line_material = thin_material.data(), line_id = thin_id.data();
  }

  // The line offsets of every material as one list of taps in raster order (the
  // order of each material's own offsets), with each material's coverage at each
  // tap (0: not one of its offsets), so a pixel visits each neighbour once.
  const size_t M = materials.size();
  std::vector<std::vector<Offset>> offsets(M);
  int reach = 0;
  for (size_t m = 0; m < M; ++m) {
    if (!materials[m].enabled) continue;
    offsets[m] = line_offsets(materials[m].width);
    for (const Offset& o : offsets[m]) reach = std::max({reach, std::abs(o.dy), std::abs(o.dx)});
  }
  std::vector<Offset> taps;
  std::vector<float> tap_cover;  // taps x M
  for (int dy = -reach; dy <= reach; ++dy) {
    for (int dx = -reach; dx <= reach; ++dx) {
      std::vector<float> cover(M, 0.0f);
      for (size_t m = 0; m < M; ++m)
        for (const Offset& o : offsets[m])
          if (o.dy == dy && o.dx == dx) cover[m] = o.cover;
      if (std::all_of(cover.begin(), cover.end(), [](float c) { return c == 0.0f; })) continue;
      taps.push_back({dy, dx, 0.0f});
      tap_cover.insert(tap_cover.end(), cover.begin(), cover.end());
    }
  }
  // Per pixel, whether its row holds an edge pixel within `reach` columns, so a
  // pixel with none in the rows within `reach` either skips the taps.
  CachedBuffer<uint8_t> row_near(n);
  for_rows(H, threads, [&](size_t y) {
    const uint8_t* row = edge + y * W;
    size_t count = 0;  // edge pixels in columns [x - reach, x + reach]
    for (size_t x = 0; x < std::min<size_t>(reach, W); ++x) count += row[x];
    for (size_t x = 0; x < W; ++x) {
      if (x + reach < W) count += row[x + reach];
      if (x > size_t(reach)) count -= row[x - reach - 1];
      row_near[y * W + x] = count > 0;
    }
  });

  for_rows(H, threads, [&](size_t y) {
    const size_t y0 = y >= size_t(reach) ? y - reach : 0, y1 = std::min(H, y + reach + 1);
    std::vector<float> cover(M);
    std::vector<uint32_t> cover_id(M);
    for (size_t x = 0; x < W; ++x) {
      const size_t p = y * W + x;
      float total = 0.0f, rgb[3] = {0.0f, 0.0f, 0.0f};
      uint32_t who = 0;
      bool nearby = false;
      for (size_t sy = y0; sy < y1 && !nearby; ++sy) nearby = row_near[sy * W + x];
      if (nearby) {
        std::fill(cover.begin(), cover.end(), 0.0f);
        std::fill(cover_id.begin(), cover_id.end(), 0u);
        for (size_t i = 0; i < taps.size(); ++i) {
          const long sy = static_cast<long>(y) - taps[i].dy, sx = static_cast<long>(x) - taps[i].dx;
          if (sy < 0 || sx < 0 || sy >= long(H) || sx >= long(W)) continue;
          const size_t s = static_cast<size_t>(sy) * W + static_cast<size_t>(sx);
          if (!edge[s]) continue;
          const int32_t m = line_material[s];
          if (m < 0 || static_cast<size_t>(m) >= M) continue;
          const float c = tap_cover[i * M + m];
          if (c == 0.0f) continue;
          if (c > cover[m]) cover_id[m] = line_id[s];
          cover[m] = nan_max(cover[m], c);
        }
        for (size_t m = 0; m < M; ++m) {
          if (cover[m] > total) {
            total = cover[m];
            for (int k = 0; k < 3; ++k) rgb[k] = materials[m].rgb[k];
            who = cover_id[m];
          }
        }
      }
      coverage[p] = total;
      owner[p] = who;
      float* b = f.beauty + 4 * p;
      if (total == 0.0f) {  // b * 1 + 0: b itself, but for -0, which becomes +0
        for (int k = 0; k < 4; ++k)
          if (b[k] == 0.0f && std::signbit(b[k])) b[k] = 0.0f;
        continue;
      }
      const float keep = 1.0f - total;
      for (int k = 0; k < 3; ++k) b[k] = b[k] * keep + rgb[k] * total;
      b[3] = b[3] * keep + total;
    }
  });
}

void fold_outline_coverage(uint32_t* slot_ids, float* slot_cover, size_t slots, size_t pixels,
                           const float* outline, const uint32_t* owner, int threads) {
  parallel_for(pixels, threads, 4096, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) {
      const float c = outline[p];
      if (c == 0.0f) continue;  // the slots would scale by exactly 1: most pixels, left unwritten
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

// Union-find over pixel indices. unite links the larger root under the smaller, so a
// component's root is its smallest pixel index: a raster scan meets the root first.
uint32_t find_root(uint32_t* parent, uint32_t p) {
  while (parent[p] != p) {
    parent[p] = parent[parent[p]];
    p = parent[p];
  }
  return p;
}

void unite(uint32_t* parent, uint32_t a, uint32_t b) {
  a = find_root(parent, a);
  b = find_root(parent, b);
  if (a != b) parent[std::max(a, b)] = std::min(a, b);
}

// Rows a band of the shade clean-up's labelling holds at least.
constexpr size_t kMinBandRows = 8;

}  // namespace

void clean_shade(const FrameView& f, const float* intensity, const std::vector<ToonMaterial>& materials,
                 size_t min_region, int edge_margin, int threads, uint8_t* lit) {
  const size_t H = f.height, W = f.width, n = H * W;
  const long M = static_cast<long>(materials.size());
  // Pixel-centre classes of eq. 26 (shade_regions.py's lit_classes).
  auto lit_class = [&](size_t p) -> uint8_t {
    const int32_t m = f.material[p];
    return M > 0 && m >= 0 && intensity[4 * p + 1] > materials[std::min<long>(m, M - 1)].t_diffuse;
  };
  // 4-connected regions of one material and one class.
  auto key = [&](size_t p) -> long {
    const int32_t m = f.material[p];
    return m >= 0 && m < M ? 2L * m + lit[p] : -1L;
  };
  // A pixel is interior when nothing within edge_margin (4-connected steps, inside
  // the image) shows another material.
  auto interior = [&](size_t y, size_t x) -> bool {
    const int32_t m = f.material[y * W + x];
    for (int dy = -edge_margin; dy <= edge_margin; ++dy) {
      const long sy = static_cast<long>(y) + dy;
      if (sy < 0 || sy >= long(H)) continue;
      const int span = edge_margin - std::abs(dy);
      for (int dx = -span; dx <= span; ++dx) {
        const long sx = static_cast<long>(x) + dx;
        if (sx < 0 || sx >= long(W)) continue;
        if (f.material[static_cast<size_t>(sy) * W + static_cast<size_t>(sx)] != m) return false;
      }
    }
    return true;
  };

  // The regions are labelled in row bands on the threads (a band's unions stay
  // inside it, so no two threads write one entry), then joined where they meet
  // across the bands' seams. Per region root: its pixel count and whether all its
  // pixels are interior; each band lists the roots it found.
  const size_t workers = static_cast<size_t>(resolve_threads(threads));
  const size_t band_rows = std::max(kMinBandRows, (H + 4 * workers - 1) / (4 * workers));
  const size_t bands = (H + band_rows - 1) / band_rows;
  std::vector<uint32_t, CachedBlockAllocator<uint32_t>> parent(n), size(n);
  std::vector<uint8_t, CachedBlockAllocator<uint8_t>> all_interior(n);
  std::vector<std::vector<uint32_t>> band_roots(bands);
  parallel_for(bands, threads, 1, [&](size_t first_band, size_t end_band) {
    for (size_t b = first_band; b < end_band; ++b) {
      const size_t y0 = b * band_rows, y1 = std::min(H, y0 + band_rows);
      for (size_t y = y0; y < y1; ++y) {
        for (size_t x = 0; x < W; ++x) {
          const size_t p = y * W + x;
          lit[p] = lit_class(p);
          parent[p] = static_cast<uint32_t>(p);
          const long k = key(p);
          if (k < 0) continue;
          if (x > 0 && key(p - 1) == k) unite(parent.data(), p, p - 1);
          if (y > y0 && key(p - W) == k) unite(parent.data(), p, p - W);
        }
      }
      for (size_t y = y0; y < y1; ++y) {
        for (size_t x = 0; x < W; ++x) {
          const size_t p = y * W + x;
          if (key(p) < 0) continue;
          const uint32_t r = find_root(parent.data(), p);
          parent[p] = r;
          if (r == p) {  // the region's first pixel in this band
            size[r] = 0;
            all_interior[r] = 1;
            band_roots[b].push_back(r);
          }
          ++size[r];
          if (all_interior[r] && !interior(y, x)) all_interior[r] = 0;
        }
      }
    }
  });
  // Join the bands at their seams, then fold each band root's counts into its
  // region's root and point it there: a pixel's region root is then
  // parent[parent[p]] (a pixel points at its band root or beyond).
  for (size_t b = 1; b < bands; ++b) {
    const size_t seam = b * band_rows * W;
    for (size_t p = seam; p < seam + W; ++p) {
      const long k = key(p);
      if (k >= 0 && key(p - W) == k) unite(parent.data(), p, p - W);
    }
  }
  for (const std::vector<uint32_t>& roots : band_roots) {
    for (const uint32_t r : roots) {
      const uint32_t g = find_root(parent.data(), r);
      if (g == r) continue;
      size[g] += size[r];
      all_interior[g] &= all_interior[r];
      parent[r] = g;
    }
  }
  // Small interior specks take the other class: recoloured with its diffuse colour,
  // the highlight of eq. 25 kept.
  for_rows(H, threads, [&](size_t y) {
    for (size_t x = 0; x < W; ++x) {
      const size_t p = y * W + x;
      if (key(p) < 0) continue;
      const uint32_t r = parent[parent[p]];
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

void unpremultiply(const float* rgba, size_t pixels, int threads, float* out, int channels) {
  const size_t stride = channels == 4 ? 4 : 3;
  parallel_for(pixels, threads, 16384, [&](size_t begin, size_t end) {
    for (size_t p = begin; p < end; ++p) {
      const float a = rgba[4 * p + 3];
      const float d = nan_max(a, 1e-12f);
      for (int k = 0; k < 3; ++k) out[stride * p + k] = a > 0.0f ? rgba[4 * p + k] / d : 0.0f;
      if (stride == 4) out[4 * p + 3] = a;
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
