// Sampling the field on a lattice for marching cubes (cook --to mesh), and the
// interval bounds of f over a ball that let whole blocks of the lattice be
// classified without evaluating them. Members of BlobbyField (field.hpp).
//
// A block whose bounds exclude 0 holds no surface: it is filled with a bound of
// the right sign. Blocks that no span box meets read -threshold exactly. Every
// lattice point of any other block is evaluated exactly, so each marching cube
// either has exact corners or no sign change, and the polygonised surface is the
// exact field's.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "celhair/cpp/parallel.hpp"
#include "procedurals/cpp/field.hpp"
#include "procedurals/cpp/kernel.hpp"

namespace celhair::procedurals {

namespace {

// Bounds of w * f_density(D / r) for D in [d_lo, d_hi], r in [r_lo, r_hi], w in [w_lo, w_hi].
void kernel_interval(double d_lo, double d_hi, double r_lo, double r_hi, double w_lo, double w_hi, double& lo,
                     double& hi) {
  const double k_hi = density(std::max(d_lo, 0.0) / r_hi);  // f_density falls with x
  const double k_lo = density(d_hi / r_lo);
  lo = std::min(w_lo * k_lo, w_lo * k_hi);
  hi = std::max(w_hi * k_lo, w_hi * k_hi);
}

}  // namespace

void BlobbyField::value_bounds(const float cf[3], double h, const uint32_t* spans, size_t n_spans, double& lo,
                               double& hi) const {
  const double c[3] = {cf[0], cf[1], cf[2]};
  lo = hi = -static_cast<double>(threshold_);
  double a, b;
  // The paper's iteration may stop at a local minimum, so its distance is at least
  // the exact one but has no upper bound: it bounds f from above only.
  const bool paper = options_.distance == DistanceMethod::Paper;
  if (options_.primitive == Primitive::Span) {
    for (size_t i = 0; i < n_spans; ++i) {
      const Span& s = spans_[spans[i]];
      if (!may_be_within(s, c, s.r_max + h)) continue;
      const double d = closest_point_exact(s, c).distance;
      if (d - h >= s.r_max) continue;
      kernel_interval(d - h, paper ? INFINITY : d + h, s.r_min, s.r_max, s.w_lo, s.w_hi, a, b);
      lo += a;
      hi += b;
    }
    return;
  }
  thread_local std::vector<uint32_t> near;
  size_t i = 0;
  while (i < n_spans) {
    const Span& head = spans_[spans[i]];
    // An upper bound on the curve's distance at c, from its listed spans.
    double listed_best = std::numeric_limits<double>::infinity();
    for (; i < n_spans && spans_[spans[i]].curve == head.curve; ++i)
      if (may_be_within(spans_[spans[i]], c, listed_best))
        listed_best = std::min(listed_best, closest_point_exact(spans_[spans[i]], c).distance);
    // Every span of the curve that the two loops below can use lies within
    // max(listed_best, listed_best + 2h or h) of c, so its padded box meets the cube of
    // that half-size around c: on a long curve a local query, not a scan of the whole
    // curve (which made cooking one long curve quadratic in its length).
    const double reach = std::max(listed_best, paper ? h : listed_best + 2.0 * h);
    const uint32_t* near_first = nullptr;
    const uint32_t* near_end = nullptr;
    curve_near(head, c, reach, near, near_first, near_end);
    // The curve's exact distance at c, over all its spans.
    double best = std::numeric_limits<double>::infinity();
    for (const uint32_t* e = near_first; e != near_end; ++e) {
      if (!may_be_within(spans_[*e], c, best)) continue;
      best = std::min(best, closest_point_exact(spans_[*e], c).distance);
    }
    // At any p in the ball the closest point lies on a span within best + 2h of c
    // (for the paper's iteration: on any span that reaches the ball).
    double r_lo = std::numeric_limits<double>::infinity(), r_hi = 0.0, w_lo = 0.0, w_hi = 0.0;
    bool any = false;
    for (const uint32_t* e = near_first; e != near_end; ++e) {
      const Span& s = spans_[*e];
      if (!may_be_within(s, c, paper ? s.r_max + h : best + 2.0 * h)) continue;
      r_lo = std::min(r_lo, s.r_min);
      r_hi = std::max(r_hi, s.r_max);
      w_lo = any ? std::min(w_lo, s.w_lo) : s.w_lo;
      w_hi = any ? std::max(w_hi, s.w_hi) : s.w_hi;
      any = true;
    }
    if (!any || best - h >= r_hi) continue;
    // (A closest span whose box misses the ball gives 0, which the interval holds:
    // its r_max, hence r_lo, is below the distance.)
    kernel_interval(best - h, paper ? INFINITY : best + h, r_lo, r_hi, w_lo, w_hi, a, b);
    lo += a;
    hi += b;
  }
}

size_t BlobbyField::sample_grid(const double origin[3], double spacing, const int shape[3], int block,
                                int threads, float* out) const {
  const int nx = shape[0], ny = shape[1], nz = shape[2];
  if (nx < 1 || ny < 1 || nz < 1 || block < 1 || !(spacing > 0.0)) throw std::invalid_argument("bad grid");
  const size_t total = size_t(nx) * ny * nz;
  std::fill(out, out + total, -threshold_);
  // Blocks of `block` cells per axis: block b spans lattice points [b B, b B + B].
  const int bx = std::max(1, (nx - 1 + block - 1) / block), by = std::max(1, (ny - 1 + block - 1) / block),
            bz = std::max(1, (nz - 1 + block - 1) / block);
  const size_t n_blocks = size_t(bx) * by * bz;
  enum : uint8_t { kEmpty, kFill, kExact };
  std::vector<uint8_t> state(n_blocks, kEmpty);
  std::vector<float> fill(n_blocks, 0.0f);
  auto block_range = [&](size_t id, int lo[3], int hi[3]) {
    const int b[3] = {int(id / (size_t(by) * bz)), int((id / bz) % by), int(id % bz)};
    const int n[3] = {nx, ny, nz};
    for (int k = 0; k < 3; ++k) {
      lo[k] = b[k] * block;
      hi[k] = std::min(lo[k] + block, n[k] - 1);
    }
  };
  auto index = [&](int i, int j, int k) { return (size_t(i) * ny + j) * nz + k; };
  // 1. Classify every block: empty (no span box meets it: f = -threshold exactly),
  // fill (value bounds exclude 0) or exact. Coarse blocks of kCoarse^3 blocks are
  // classified first, so large empty or deep regions cost one bound each.
  auto classify = [&](const int lo[3], const int hi[3], std::vector<uint32_t>& ids,
                      float& value_out) -> uint8_t {
    float flo[3], fhi[3], c[3];
    double half2 = 0.0;
    for (int k = 0; k < 3; ++k) {
      flo[k] = static_cast<float>(origin[k] + spacing * lo[k]);
      fhi[k] = static_cast<float>(origin[k] + spacing * hi[k]);
      c[k] = 0.5f * (flo[k] + fhi[k]);
      half2 += 0.25 * double(fhi[k] - flo[k]) * double(fhi[k] - flo[k]);
    }
    boxes_->query_box(flo, fhi, ids);
    if (ids.empty()) return kEmpty;
    double f_lo, f_hi;
    value_bounds(c, std::sqrt(half2) * (1.0 + 1e-6) + 1e-9, ids.data(), ids.size(), f_lo, f_hi);
    if (f_lo > 1e-6 || f_hi < -1e-6) {
      value_out = static_cast<float>(f_lo > 0.0 ? f_lo : f_hi);
      return kFill;
    }
    return kExact;
  };
  constexpr int kCoarse = 4;
  const int cx = (bx + kCoarse - 1) / kCoarse, cy = (by + kCoarse - 1) / kCoarse,
            cz = (bz + kCoarse - 1) / kCoarse;
  const size_t n_coarse = size_t(cx) * cy * cz;
  std::vector<uint8_t> coarse_state(n_coarse, kEmpty);
  std::vector<float> coarse_fill(n_coarse, 0.0f);
  parallel_for(n_coarse, threads, 4, [&](size_t begin, size_t end) {
    std::vector<uint32_t> ids;
    for (size_t id = begin; id < end; ++id) {
      const int b[3] = {int(id / (size_t(cy) * cz)), int((id / cz) % cy), int(id % cz)};
      const int n[3] = {nx, ny, nz};
      int lo[3], hi[3];
      for (int k = 0; k < 3; ++k) {
        lo[k] = b[k] * kCoarse * block;
        hi[k] = std::min(lo[k] + kCoarse * block, n[k] - 1);
      }
      coarse_state[id] = classify(lo, hi, ids, coarse_fill[id]);
    }
  });
  parallel_for(n_blocks, threads, 16, [&](size_t begin, size_t end) {
    std::vector<uint32_t> ids;
    for (size_t id = begin; id < end; ++id) {
      const int b[3] = {int(id / (size_t(by) * bz)), int((id / bz) % by), int(id % bz)};
      const size_t coarse = (size_t(b[0] / kCoarse) * cy + b[1] / kCoarse) * cz + b[2] / kCoarse;
      if (coarse_state[coarse] != kExact) {
        state[id] = coarse_state[coarse];
        fill[id] = coarse_fill[coarse];
        continue;
      }
      int lo[3], hi[3];
      block_range(id, lo, hi);
      state[id] = classify(lo, hi, ids, fill[id]);
    }
  });
  // 2. Fill blocks with their centre value: each lattice point written once, by the
  // block that owns it (half-open ranges; the last block also owns the far face).
  parallel_for(n_blocks, threads, 16, [&](size_t begin, size_t end) {
    for (size_t id = begin; id < end; ++id) {
      if (state[id] != kFill) continue;
      int lo[3], hi[3];
      block_range(id, lo, hi);
      const int n[3] = {nx, ny, nz};
      int top[3];
      for (int k = 0; k < 3; ++k) top[k] = hi[k] == n[k] - 1 ? hi[k] : hi[k] - 1;
      for (int i = lo[0]; i <= top[0]; ++i)
        for (int j = lo[1]; j <= top[1]; ++j)
          for (int k = lo[2]; k <= top[2]; ++k) out[index(i, j, k)] = fill[id];
    }
  });
  // 3. Exact values on every lattice point of an exact block, each written by the
  // first exact block (in id order) that holds it.
  auto first_exact_owner = [&](int i, int j, int k) -> size_t {
    const int p[3] = {i, j, k};
    const int nb[3] = {bx, by, bz};
    int cand[3][2], nc[3];
    for (int a = 0; a < 3; ++a) {
      nc[a] = 0;
      const int b = p[a] / block;
      if (p[a] % block == 0 && b > 0) cand[a][nc[a]++] = b - 1;
      if (b < nb[a]) cand[a][nc[a]++] = b;
      if (nc[a] == 0) cand[a][nc[a]++] = nb[a] - 1;
    }
    for (int x = 0; x < nc[0]; ++x)
      for (int y = 0; y < nc[1]; ++y)
        for (int z = 0; z < nc[2]; ++z) {
          const size_t id = (size_t(cand[0][x]) * by + cand[1][y]) * bz + cand[2][z];
          if (state[id] == kExact) return id;
        }
    return n_blocks;
  };
  std::atomic<size_t> evaluations{0};
  const bool curve_mode = options_.primitive == Primitive::Curve;
  parallel_for(n_blocks, threads, 4, [&](size_t begin, size_t end) {
    std::vector<uint32_t> block_ids, ids;
    size_t count = 0;
    for (size_t id = begin; id < end; ++id) {
      if (state[id] != kExact) continue;
      int lo[3], hi[3];
      block_range(id, lo, hi);
      float flo[3], fhi[3];
      for (int k = 0; k < 3; ++k) {
        flo[k] = static_cast<float>(origin[k] + spacing * lo[k]);
        fhi[k] = static_cast<float>(origin[k] + spacing * hi[k]);
      }
      boxes_->query_box(flo, fhi, block_ids);
      for (int i = lo[0]; i <= hi[0]; ++i)
        for (int j = lo[1]; j <= hi[1]; ++j)
          for (int k = lo[2]; k <= hi[2]; ++k) {
            const bool boundary = i == lo[0] || j == lo[1] || k == lo[2];
            if (boundary && first_exact_owner(i, j, k) != id) continue;
            const float p[3] = {static_cast<float>(origin[0] + spacing * i),
                                static_cast<float>(origin[1] + spacing * j),
                                static_cast<float>(origin[2] + spacing * k)};
            // In Curve mode inside the cell grid, the cell's lists give the same value:
            // a span whose box misses p fails the first test of every evaluation.
            const size_t cell = curve_mode ? cell_of(p) : SIZE_MAX;
            if (cell != SIZE_MAX) {
              out[index(i, j, k)] = eval_cell(p, cell, ids, nullptr);
              ++count;
              continue;
            }
            ids.clear();
            for (uint32_t e : block_ids) {
              const Box& b = boxes_->box(e);
              if (p[0] >= b.lo[0] && p[0] <= b.hi[0] && p[1] >= b.lo[1] && p[1] <= b.hi[1] &&
                  p[2] >= b.lo[2] && p[2] <= b.hi[2])
                ids.push_back(e);
            }
            out[index(i, j, k)] = value(p, ids.data(), ids.size());
            ++count;
          }
    }
    evaluations += count;
  });
  return evaluations.load();
}

}  // namespace celhair::procedurals
