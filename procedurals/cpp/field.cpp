#include "procedurals/cpp/field.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "celhair/cpp/parallel.hpp"
#include "celhair/cpp/stopwatch.hpp"
#include "procedurals/cpp/kernel.hpp"

#if defined(__SSE2__)
#include <xmmintrin.h>
#endif

namespace celhair::procedurals {

BlobbyField::BlobbyField(const float* points, const int* counts, size_t n_curves, const float* radius,
                         const float* weight, float threshold, SplineKind spline, FieldOptions options,
                         int threads)
    : n_curves_(n_curves),
      build_threads_(threads),
      threshold_(threshold),
      spline_(spline),
      options_(options) {
  if (!std::isfinite(threshold)) throw std::invalid_argument("threshold is not finite");
  Stopwatch clock;
  spans_ = build_spans(points, counts, n_curves, radius, weight, spline);
  build_seconds_.spans = clock.lap();
  finish_build(nullptr, {});
}

BlobbyField::BlobbyField(const BlobbyField& previous, const float* points, const int* counts, size_t n_curves,
                         const float* radius, const float* weight, float threshold, const uint32_t* changed,
                         size_t n_changed, int threads)
    : n_curves_(n_curves),
      build_threads_(threads),
      threshold_(threshold),
      spline_(previous.spline_),
      options_(previous.options_) {
  if (!std::isfinite(threshold)) throw std::invalid_argument("threshold is not finite");
  Stopwatch clock;
  // The same curves with the same node counts, else this is a new field.
  bool same = n_curves == previous.n_curves_;
  std::vector<size_t> first_node(n_curves + 1, 0);
  for (size_t c = 0, e = 0; same && c < n_curves; ++c) {
    if (counts[c] < 1 || e >= previous.spans_.size()) {
      same = false;
      break;
    }
    const size_t n_spans = counts[c] == 1 ? 1 : size_t(counts[c]) - 1;
    same = previous.spans_[e].curve == c && previous.spans_[e].span_count == n_spans;
    first_node[c + 1] = first_node[c] + size_t(counts[c]);
    e += n_spans;
    if (c + 1 == n_curves) same = same && e == previous.spans_.size();
  }
  for (size_t i = 0; same && i < n_changed; ++i) same = changed[i] < n_curves;
  if (!same) {
    spans_ = build_spans(points, counts, n_curves, radius, weight, spline_);
    build_seconds_.spans = clock.lap();
    finish_build(nullptr, {});
    return;
  }
  spans_ = previous.spans_;
  std::vector<uint8_t> changed_span(spans_.size(), 0);
  for (size_t i = 0; i < n_changed; ++i) {
    const uint32_t c = changed[i];
    const size_t node = first_node[c];
    const std::vector<Span> fresh =
        build_spans(points + 3 * node, counts + c, 1, radius + node, weight + node, spline_, c, node);
    const uint32_t first = previous.curve_first_span_[c];
    for (size_t j = 0; j < fresh.size(); ++j) {
      Span s = fresh[j];
      s.first_span = first;
      spans_[first + j] = s;
      changed_span[first + j] = 1;
    }
  }
  build_seconds_.spans = clock.lap();
  finish_build(&previous, changed_span);
}

void BlobbyField::finish_build(const BlobbyField* previous, const std::vector<uint8_t>& changed_span) {
  Stopwatch clock;
  curve_first_span_.resize(n_curves_);
  for (size_t i = 0; i < spans_.size(); ++i)
    if (spans_[i].first_span == i) curve_first_span_[spans_[i].curve] = static_cast<uint32_t>(i);
  std::vector<float> boxes(6 * spans_.size());
  for (size_t i = 0; i < spans_.size(); ++i) {
    const Span& s = spans_[i];
    for (int k = 0; k < 3; ++k) {
      // Round outwards so the float box still holds the double one.
      boxes[6 * i + k] = std::nextafter(static_cast<float>(s.lo[k] - s.r_max), -INFINITY);
      boxes[6 * i + 3 + k] = std::nextafter(static_cast<float>(s.hi[k] + s.r_max), INFINITY);
    }
  }
  build_seconds_.spans += clock.lap();
  boxes_ = std::make_unique<SpanBoxScene>(boxes.data(), spans_.size());
  build_seconds_.span_boxes = clock.lap();
  bool grid = options_.cell_grid == CellGrid::Always;
  for (size_t i = 0; !grid && i < spans_.size(); i += std::max<uint32_t>(spans_[i].span_count, 1))
    grid = spans_[i].span_count > kGridCurveSpans;
  if (grid) build_cell_grid(previous, changed_span);
  build_seconds_.cell_grid = clock.lap();
  span_r_max_.resize(spans_.size());
  for (size_t i = 0; i < spans_.size(); ++i) span_r_max_[i] = spans_[i].r_max;
  bound_terms_.resize(spans_.size());
  for (size_t i = 0; i < spans_.size(); ++i) {
    const Span& s = spans_[i];
    BoundTerms& b = bound_terms_[i];
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) b.points[j][k] = s.value(k, 0.5 * j);
    b.inv_r_min = 1.0 / s.r_min;
    b.r_min2 = s.r_min * s.r_min;
  }
  build_seconds_.span_terms = clock.lap();
}

void BlobbyField::curve_near(const Span& head, const double c[3], double reach,
                             std::vector<uint32_t>& scratch, const uint32_t*& first,
                             const uint32_t*& end) const {
  const uint32_t begin = head.first_span, stop = begin + head.span_count;
  if (head.span_count <= kScanSpans) {
    scratch.resize(head.span_count);
    for (uint32_t e = begin; e < stop; ++e) scratch[e - begin] = e;
    first = scratch.data(), end = scratch.data() + scratch.size();
    return;
  }
  float lo[3], hi[3];
  for (int k = 0; k < 3; ++k) {
    lo[k] = std::nextafter(static_cast<float>(c[k] - reach), -INFINITY);
    hi[k] = std::nextafter(static_cast<float>(c[k] + reach), INFINITY);
  }
  boxes_->query_box(lo, hi, scratch);
  first = scratch.data() + (std::lower_bound(scratch.begin(), scratch.end(), begin) - scratch.begin());
  end = scratch.data() + (std::lower_bound(scratch.begin(), scratch.end(), stop) - scratch.begin());
}

void BlobbyField::build_cell_grid(const BlobbyField* previous, const std::vector<uint8_t>& changed) {
  const size_t m = spans_.size();
  if (m == 0) return;
  double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, mean_size = 0.0;
  for (size_t i = 0; i < m; ++i) {
    const Box& b = boxes_->box(i);
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], double(b.lo[k]));
      hi[k] = std::max(hi[k], double(b.hi[k]));
      mean_size += (b.hi[k] - b.lo[k]) / (3.0 * m);
    }
  }
  // A previous field's grid is kept when every box still lies inside it; its lists
  // then change only in the cells that the changed spans' old or new boxes meet.
  bool keep = previous && !previous->cell_start_.empty();
  for (int k = 0; keep && k < 3; ++k)
    keep = lo[k] >= previous->grid_origin_[k] &&
           hi[k] <= previous->grid_origin_[k] + previous->grid_cell_ * (previous->grid_n_[k] - 1);
  if (!keep) previous = nullptr;
  double cell;
  if (previous) {
    cell = previous->grid_cell_;
    for (int k = 0; k < 3; ++k) lo[k] = previous->grid_origin_[k];
    std::copy(previous->grid_n_, previous->grid_n_ + 3, grid_n_);
  } else {
    // Cells about a quarter of a box across, at most 129^3 of them: the smallest such
    // size, so a long thin skeleton keeps cells as small as a compact head's (a cap of
    // 128 cells a side made its cell lists, and the work per point, grow with its length).
    double extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-30});
    constexpr double kMaxCells = 129.0 * 129.0 * 129.0;
    auto cell_count = [&](double size) {
      double n = 1.0;
      for (int k = 0; k < 3; ++k) n *= std::ceil((hi[k] - lo[k]) / size) + 1.0;
      return n;
    };
    double coarse = extent / 128.0;
    cell = std::max(0.25 * mean_size, coarse * 1e-3);
    if (cell < coarse && cell_count(cell) > kMaxCells) {
      for (int it = 0; it < 40; ++it) {  // bisect: cell_count falls as the size grows
        const double mid = 0.5 * (cell + coarse);
        (cell_count(mid) > kMaxCells ? cell : coarse) = mid;
      }
      cell = coarse;
    }
    if (!(cell > 0.0)) cell = 1.0;
    for (int k = 0; k < 3; ++k)
      grid_n_[k] = std::max(1, static_cast<int>(std::ceil((hi[k] - lo[k]) / cell)) + 1);
  }
  for (int k = 0; k < 3; ++k) {
    grid_origin_[k] = lo[k];
    grid_lo_[k] = static_cast<float>(lo[k]);
  }
  grid_cell_ = cell;
  grid_inv_cell_ = static_cast<float>(1.0 / cell);
  const size_t cells = size_t(grid_n_[0]) * grid_n_[1] * grid_n_[2];
  const size_t slab_cells = size_t(grid_n_[1]) * grid_n_[2];
  // Each cell's query box, grown a little so a point rounding into this cell still
  // finds its boxes, and the bounds padding at its centre, per axis (the box is a
  // product of three intervals).
  std::vector<float> cell_lo[3], cell_hi[3], cell_pad[3];
  for (int k = 0; k < 3; ++k) {
    cell_lo[k].resize(grid_n_[k]);
    cell_hi[k].resize(grid_n_[k]);
    cell_pad[k].resize(grid_n_[k]);
    for (int i = 0; i < grid_n_[k]; ++i) {
      cell_lo[k][i] = static_cast<float>(lo[k] + cell * i - 1e-3 * cell);
      cell_hi[k][i] = static_cast<float>(lo[k] + cell * (i + 1) + 1e-3 * cell);
      cell_pad[k][i] = SpanBoxScene::bounds_pad(0.5f * (cell_lo[k][i] + cell_hi[k][i]));
    }
  }
  // Per box and axis, the cells whose query box overlaps it with the padding taken
  // at the cell's centre: the test boxes().query_box applies to each box its sphere
  // query reaches. That sphere holds the query box with a margin (1e-5 of its half
  // diagonal + 1e-7) far above the few 1e-8 by which the padding at a box's own
  // corner can fall short of it, so it reaches every box this test keeps, and each
  // cell lists the same spans as a query_box per cell (the way this was built
  // before, 70 % of the full head's build) at a small part of the cost. The cells
  // passing on an axis form one run: both bounds of the test rise with the cell
  // index, up to the padding's change across one cell (under 1e-8), far below a
  // cell. runs[6 * e + 2 * k .. + 1] is that run [first, last) on axis k, for every
  // span or, with a kept grid, for the changed ones (the only ones placed).
  auto cell_runs = [&](const SpanBoxScene& scene, std::vector<int>& runs, bool changed_only) {
    runs.resize(6 * m);
    parallel_for(m, build_threads_, 1024, [&](size_t begin, size_t end) {
      for (size_t e = begin; e < end; ++e) {
        if (changed_only && !changed[e]) continue;
        const Box& b = scene.box(e);
        for (int k = 0; k < 3; ++k) {
          const int n = grid_n_[k];
          const double u = (double(b.lo[k]) - lo[k]) / cell;
          int i = std::clamp(static_cast<int>(std::floor(u)) - 2, 0, n);
          while (i < n && !(cell_hi[k][i] >= b.lo[k] - cell_pad[k][i])) ++i;
          int j = i;
          while (j < n && cell_hi[k][j] >= b.lo[k] - cell_pad[k][j] &&
                 cell_lo[k][j] <= b.hi[k] + cell_pad[k][j])
            ++j;
          runs[6 * e + 2 * k] = i;
          runs[6 * e + 2 * k + 1] = j;
        }
      }
    });
  };
  std::vector<int> span_cells;
  cell_runs(*boxes_, span_cells, previous != nullptr);
  // The spans to place afresh (every span, or the changed ones), and with a kept
  // grid the cells their old or new boxes meet (recomputed; the rest are copied),
  // and the x slabs holding any of those (a slab with none is copied whole).
  std::vector<uint8_t> affected, slab_affected;
  std::vector<uint32_t> placed;
  if (previous) {
    std::vector<int> old_cells;
    cell_runs(*previous->boxes_, old_cells, true);
    affected.assign(cells, 0);
    slab_affected.assign(grid_n_[0], 0);
    for (size_t e = 0; e < m; ++e) {
      if (!changed[e]) continue;
      placed.push_back(uint32_t(e));
      for (const int* r : {span_cells.data() + 6 * e, old_cells.data() + 6 * e})
        for (int x = r[0]; x < r[1]; ++x) {
          if (r[2] < r[3] && r[4] < r[5]) slab_affected[x] = 1;
          for (int y = r[2]; y < r[3]; ++y)
            for (int z = r[4]; z < r[5]; ++z) affected[(size_t(x) * grid_n_[1] + y) * grid_n_[2] + z] = 1;
        }
    }
  } else {
    placed.resize(m);
    for (size_t e = 0; e < m; ++e) placed[e] = uint32_t(e);
  }
  // The placed spans meeting each x slab of cells, ascending (a counting sort).
  std::vector<uint32_t> slab_start(grid_n_[0] + 1, 0), slab_spans;
  for (uint32_t e : placed)
    for (int x = span_cells[6 * e]; x < span_cells[6 * e + 1]; ++x) ++slab_start[x + 1];
  for (int x = 0; x < grid_n_[0]; ++x) slab_start[x + 1] += slab_start[x];
  slab_spans.resize(slab_start[grid_n_[0]]);
  {
    std::vector<uint32_t> at(slab_start.begin(), slab_start.end() - 1);
    for (uint32_t e : placed)
      for (int x = span_cells[6 * e]; x < span_cells[6 * e + 1]; ++x) slab_spans[at[x]++] = e;
  }
  // One x slab of cells at a time, each into arrays of its own (no vector per cell),
  // joined in cell order afterwards: the result does not depend on the threads. With
  // a kept grid, runs of cells no changed span meets are not listed again: the join
  // copies them (lists, groups, reach lists) straight from `previous`.
  struct Segment {
    uint32_t begin, end;  // cells of the slab (y * n_z + z), [begin, end)
    bool kept;            // copied from `previous` (else listed in the slab's arrays)
  };
  struct Slab {
    std::vector<Segment> segments;                         // the slab's cells in order
    std::vector<uint32_t> cell_count, ids;                 // per listed cell: listed spans; the lists, joined
    std::vector<uint32_t> group_count, group_curve;        // per listed cell: groups; per group: its curve
    std::vector<uint32_t> group_first, reach_count;        // per group: first entry in ids, reach spans
    std::vector<uint32_t> reach_ids;                       // the reach lists, joined
    size_t kept_ids = 0, kept_groups = 0, kept_reach = 0;  // what the kept segments hold
  };
  std::vector<Slab> slabs(grid_n_[0]);
  // Cells [begin, end) of the slab whose first cell is c0, copied from `previous` by the join.
  auto keep_run = [&](Slab& slab, size_t c0, size_t begin, size_t end) {
    const uint32_t g0 = previous->group_start_[c0 + begin], g1 = previous->group_start_[c0 + end];
    slab.kept_ids += previous->cell_start_[c0 + end] - previous->cell_start_[c0 + begin];
    slab.kept_groups += g1 - g0;
    slab.kept_reach += previous->reach_start_[g1] - previous->reach_start_[g0];
    slab.segments.push_back({uint32_t(begin), uint32_t(end), true});
  };
  parallel_for(size_t(grid_n_[0]), build_threads_, 1, [&](size_t x_begin, size_t x_end) {
    std::vector<uint32_t> raw_start, raw_ids, merged, near;
    for (size_t x = x_begin; x < x_end; ++x) {
      Slab& slab = slabs[x];
      if (previous && !slab_affected[x]) {
        keep_run(slab, x * slab_cells, 0, slab_cells);
        continue;
      }
      // The placed spans of each cell of the slab, ascending ids per cell.
      raw_start.assign(slab_cells + 1, 0);
      for (uint32_t s = slab_start[x]; s < slab_start[x + 1]; ++s) {
        const int* r = span_cells.data() + 6 * slab_spans[s];
        for (int y = r[2]; y < r[3]; ++y)
          for (int z = r[4]; z < r[5]; ++z) ++raw_start[size_t(y) * grid_n_[2] + z + 1];
      }
      for (size_t c = 0; c < slab_cells; ++c) raw_start[c + 1] += raw_start[c];
      raw_ids.resize(raw_start[slab_cells]);
      for (uint32_t s = slab_start[x]; s < slab_start[x + 1]; ++s) {
        const int* r = span_cells.data() + 6 * slab_spans[s];
        for (int y = r[2]; y < r[3]; ++y)
          for (int z = r[4]; z < r[5]; ++z) raw_ids[raw_start[size_t(y) * grid_n_[2] + z]++] = slab_spans[s];
      }
      for (size_t c = slab_cells; c > 0; --c) raw_start[c] = raw_start[c - 1];
      raw_start[0] = 0;
      slab.cell_count.assign(slab_cells, 0);
      slab.group_count.assign(slab_cells, 0);
      for (size_t yz = 0; yz < slab_cells; ++yz) {
        const size_t c = x * slab_cells + yz;
        const size_t list_at = slab.ids.size();
        if (previous && !affected[c]) {
          // A run of cells no changed span meets: the join copies it from the previous field.
          size_t run_end = yz + 1;
          while (run_end < slab_cells && !affected[x * slab_cells + run_end]) ++run_end;
          keep_run(slab, x * slab_cells, yz, run_end);
          yz = run_end - 1;
          continue;
        }
        if (slab.segments.empty() || slab.segments.back().kept)
          slab.segments.push_back({uint32_t(yz), uint32_t(yz + 1), false});
        else
          slab.segments.back().end = uint32_t(yz + 1);
        const uint32_t* raw = raw_ids.data() + raw_start[yz];
        size_t n_raw = raw_start[yz + 1] - raw_start[yz];
        if (previous) {
          // The previous list's unchanged spans (they passed the reach test below,
          // which depends on the span and cell alone) and the changed spans placed here.
          merged.clear();
          for (uint32_t i = previous->cell_start_[c]; i < previous->cell_start_[c + 1]; ++i)
            if (!changed[previous->cell_ids_[i]]) merged.push_back(previous->cell_ids_[i]);
          const size_t mid = merged.size();
          merged.insert(merged.end(), raw, raw + n_raw);
          std::inplace_merge(merged.begin(), merged.begin() + mid, merged.end());
          raw = merged.data();
          n_raw = merged.size();
        }
        const int idx[3] = {int(x), int(yz / grid_n_[2]), int(yz % grid_n_[2])};
        const float clo[3] = {cell_lo[0][idx[0]], cell_lo[1][idx[1]], cell_lo[2][idx[2]]};
        const float chi[3] = {cell_hi[0][idx[0]], cell_hi[1][idx[1]], cell_hi[2][idx[2]]};
        // Keep only spans whose tube can reach the cell: the others contribute 0 in it.
        double centre[3], half2 = 0.0;
        for (int k = 0; k < 3; ++k) {
          centre[k] = 0.5 * (double(clo[k]) + double(chi[k]));
          half2 += 0.25 * (double(chi[k]) - double(clo[k])) * (double(chi[k]) - double(clo[k]));
        }
        const double half = std::sqrt(half2) * (1.0 + 1e-6);
        for (size_t i = 0; i < n_raw; ++i) {
          const uint32_t e = raw[i];
          if (may_be_within(spans_[e], centre, spans_[e].r_max + half)) slab.ids.push_back(e);
        }
        const size_t list_end = slab.ids.size();
        slab.cell_count[yz] = static_cast<uint32_t>(list_end - list_at);
        // Per curve in the list, the spans curve_closest's second stage may visit for
        // a point p of this cell: it visits span e only if r_max(e) < best and
        // lower_bound(e, p) < best, where best < r_max of a listed span of the curve
        // (the best span reaches p, so its box holds p and it was listed), hence
        // best < R (that curve's largest listed r_max) and, the lower bound being
        // 1-Lipschitz in p, lower_bound(e, centre) < R + half.
        for (size_t i = list_at; i < list_end;) {
          const Span& head = spans_[slab.ids[i]];
          double big = 0.0;
          size_t j = i;
          for (; j < list_end && spans_[slab.ids[j]].curve == head.curve; ++j)
            big = std::max(big, spans_[slab.ids[j]].r_max);
          slab.group_first.push_back(static_cast<uint32_t>(i));
          i = j;
          slab.group_curve.push_back(head.curve);
          ++slab.group_count[yz];
          const size_t reach_at = slab.reach_ids.size();
          // Spans within big + half of the centre have padded boxes meeting that cube: a
          // long curve takes them from a local query, a short one is scanned.
          const uint32_t* e_first = nullptr;
          const uint32_t* e_end = nullptr;
          curve_near(head, centre, big + half, near, e_first, e_end);
          for (const uint32_t* e = e_first; e != e_end; ++e)
            if (spans_[*e].r_max < big && may_be_within(spans_[*e], centre, big + half))
              slab.reach_ids.push_back(*e);
          slab.reach_count.push_back(static_cast<uint32_t>(slab.reach_ids.size() - reach_at));
        }
      }
    }
  });
  // The boxes with the scene's padding, packed for the containment tests.
  padded_boxes_.resize(6 * m);
  for (size_t i = 0; i < m; ++i) {
    const Box& b = boxes_->box(i);
    for (int k = 0; k < 3; ++k) {
      padded_boxes_[6 * i + k] = b.lo[k] - SpanBoxScene::bounds_pad(b.lo[k]);
      padded_boxes_[6 * i + 3 + k] = b.hi[k] + SpanBoxScene::bounds_pad(b.hi[k]);
    }
  }
  // Join the slabs: offsets first, then each slab copied in parallel (a kept run's
  // from `previous`).
  std::vector<size_t> ids_at(grid_n_[0] + 1, 0), groups_at(grid_n_[0] + 1, 0), reach_at(grid_n_[0] + 1, 0);
  for (int x = 0; x < grid_n_[0]; ++x) {
    ids_at[x + 1] = ids_at[x] + slabs[x].ids.size() + slabs[x].kept_ids;
    groups_at[x + 1] = groups_at[x] + slabs[x].group_curve.size() + slabs[x].kept_groups;
    reach_at[x + 1] = reach_at[x] + slabs[x].reach_ids.size() + slabs[x].kept_reach;
  }
  const size_t n_groups = groups_at[grid_n_[0]];
  cell_start_.resize(cells + 1);
  group_start_.resize(cells + 1);
  cell_ids_.resize(ids_at[grid_n_[0]]);
  group_curve_.resize(n_groups);
  group_first_.resize(n_groups + 1);
  reach_start_.resize(n_groups + 1);
  reach_ids_.resize(reach_at[grid_n_[0]]);
  cell_start_[0] = group_start_[0] = reach_start_[0] = 0;
  parallel_for(size_t(grid_n_[0]), build_threads_, 1, [&](size_t x_begin, size_t x_end) {
    for (size_t x = x_begin; x < x_end; ++x) {
      const Slab& slab = slabs[x];
      const size_t c0 = x * slab_cells;
      // Cursors: into the joined arrays, and into the slab's own (listed cells only).
      uint32_t ids = static_cast<uint32_t>(ids_at[x]), groups = static_cast<uint32_t>(groups_at[x]);
      uint32_t reach = static_cast<uint32_t>(reach_at[x]);
      size_t own_ids = 0, own_groups = 0, own_reach = 0;
      for (const Segment& seg : slab.segments) {
        if (seg.kept) {
          const BlobbyField& p = *previous;
          const size_t a = c0 + seg.begin, b = c0 + seg.end;
          const uint32_t id0 = p.cell_start_[a], id1 = p.cell_start_[b];
          const uint32_t g0 = p.group_start_[a], g1 = p.group_start_[b];
          const uint32_t r0 = p.reach_start_[g0], r1 = p.reach_start_[g1];
          std::copy(p.cell_ids_.begin() + id0, p.cell_ids_.begin() + id1, cell_ids_.begin() + ids);
          std::copy(p.group_curve_.begin() + g0, p.group_curve_.begin() + g1, group_curve_.begin() + groups);
          std::copy(p.reach_ids_.begin() + r0, p.reach_ids_.begin() + r1, reach_ids_.begin() + reach);
          // Offsets shifted to where the run lands (modulo 2^32, as the sums here).
          for (size_t c = a; c < b; ++c) {
            cell_start_[c + 1] = ids + (p.cell_start_[c + 1] - id0);
            group_start_[c + 1] = groups + (p.group_start_[c + 1] - g0);
          }
          for (uint32_t g = g0; g < g1; ++g) {
            group_first_[groups + (g - g0)] = ids + (p.group_first_[g] - id0);
            reach_start_[groups + (g - g0) + 1] = reach + (p.reach_start_[g + 1] - r0);
          }
          ids += id1 - id0, groups += g1 - g0, reach += r1 - r0;
          continue;
        }
        const size_t ids_from = own_ids, reach_from = own_reach, ids_to = ids, reach_to = reach;
        for (uint32_t yz = seg.begin; yz < seg.end; ++yz) {
          for (uint32_t g = 0; g < slab.group_count[yz]; ++g, ++own_groups, ++groups) {
            group_curve_[groups] = slab.group_curve[own_groups];
            group_first_[groups] = static_cast<uint32_t>(ids_to + (slab.group_first[own_groups] - ids_from));
            reach += slab.reach_count[own_groups];
            own_reach += slab.reach_count[own_groups];
            reach_start_[groups + 1] = reach;
          }
          ids += slab.cell_count[yz];
          own_ids += slab.cell_count[yz];
          cell_start_[c0 + yz + 1] = ids;
          group_start_[c0 + yz + 1] = groups;
        }
        std::copy(slab.ids.begin() + ids_from, slab.ids.begin() + own_ids, cell_ids_.begin() + ids_to);
        std::copy(slab.reach_ids.begin() + reach_from, slab.reach_ids.begin() + own_reach,
                  reach_ids_.begin() + reach_to);
      }
    }
  });
  std::vector<Slab>().swap(slabs);
  group_first_[n_groups] = static_cast<uint32_t>(cell_ids_.size());
  // curve_closest reads a null list as "scan the whole curve": keep data() non-null when
  // no group needs a second stage (a skeleton of constant radius), or every evaluation
  // would scan its whole curve.
  reach_ids_.reserve(reach_ids_.size() + 1);
}

void BlobbyField::candidates(const float p[3], std::vector<uint32_t>& out) const {
  out.clear();
  if (cell_start_.empty()) {  // no grid (CellGrid::LongCurves, or no spans)
    boxes_->query_point(p, out);
    return;
  }
  int idx[3];
  for (int k = 0; k < 3; ++k) {
    const float u = (p[k] - grid_lo_[k]) * grid_inv_cell_;
    if (!(u >= 0.0f) || u >= float(grid_n_[k])) {
      // Outside the grid (or NaN): only the padding can still reach a box.
      boxes_->query_point(p, out);
      return;
    }
    idx[k] = std::min(static_cast<int>(u), grid_n_[k] - 1);
  }
  const size_t c = (size_t(idx[0]) * grid_n_[1] + idx[1]) * grid_n_[2] + idx[2];
  const float* boxes = padded_boxes_.data();
  for (uint32_t i = cell_start_[c]; i < cell_start_[c + 1]; ++i) {
    const uint32_t e = cell_ids_[i];
    const float* b = boxes + 6 * e;
    if ((p[0] >= b[0]) & (p[1] >= b[1]) & (p[2] >= b[2]) & (p[0] <= b[3]) & (p[1] <= b[4]) & (p[2] <= b[5]))
      out.push_back(e);
  }
}

size_t BlobbyField::cell_of(const float p[3]) const {
  if (cell_start_.empty()) return SIZE_MAX;
  int idx[3];
  for (int k = 0; k < 3; ++k) {
    const float u = (p[k] - grid_lo_[k]) * grid_inv_cell_;
    if (!(u >= 0.0f) || u >= float(grid_n_[k])) return SIZE_MAX;
    idx[k] = std::min(static_cast<int>(u), grid_n_[k] - 1);
  }
  return (size_t(idx[0]) * grid_n_[1] + idx[1]) * grid_n_[2] + idx[2];
}

ClosestPoint BlobbyField::closest(uint32_t span, const double p[3]) const {
  return options_.distance == DistanceMethod::Exact ? closest_point_exact(spans_[span], p)
                                                    : closest_point_paper(spans_[span], p);
}

Contribution BlobbyField::from_closest(uint32_t span, const ClosestPoint& cp) const {
  const Span& s = spans_[span];
  Contribution c;
  c.span = span;
  c.t = cp.t;
  c.distance = cp.distance;
  c.radius = std::max(s.value(3, cp.t), 1e-4 * s.r_max);
  c.weight = s.value(4, cp.t);
  c.value = density(c.distance / c.radius) * c.weight;
  return c;
}

bool BlobbyField::curve_closest(const double p[3], const uint32_t* spans, size_t first, size_t last,
                                const uint32_t* reach_list, size_t n_reach, Contribution& out, double* lower,
                                const ClosestPoint* known, const Span* const* within) const {
  double best = std::numeric_limits<double>::infinity();
  uint32_t best_span = 0;
  ClosestPoint best_cp{};
  double last_distance = 0.0;
  auto take = [&](uint32_t e, const ClosestPoint& cp) {
    last_distance = cp.distance;
    if (cp.distance < best) {
      best = cp.distance;
      best_span = e;
      best_cp = cp;
    }
  };
  auto visit = [&](uint32_t e) { take(e, closest(e, p)); };
  // 1. Candidates that can reach p.
  for (size_t i = first; i < last; ++i) {
    const uint32_t e = spans[i];
    const double limit = std::min(spans_[e].r_max, best);
    if (known) {
      // may_be_within grows with its limit: where it holds for `limit`, it holds for
      // r_max, so known[i] was found.
      if (limit == spans_[e].r_max ? within[i] != nullptr : may_be_within(spans_[e], p, limit)) {
        take(e, known[i]);
        if (lower) lower[i] = last_distance;
      } else if (lower) {
        lower[i] = limit;
      }
    } else if (may_be_within(spans_[e], p, limit)) {
      visit(e);
      if (lower) lower[i] = options_.distance == DistanceMethod::Exact ? last_distance : 0.0;
    } else if (lower) {
      lower[i] = limit;
    }
  }
  if (!(best < std::numeric_limits<double>::infinity())) return false;
  Contribution c = from_closest(best_span, best_cp);
  // If the best reaching span does not reach p at its closest point, the curve's
  // closest point (reaching or not) gives 0 too.
  if (!(c.distance < c.radius)) return false;
  // 2. A span of the curve that is closer still but was not visited. If its largest
  // radius were at least the best distance, being closer would put p inside its
  // box, so it was listed and visited; only thinner spans need a look.
  const double reach = best;
  if (reach_list) {
    for (size_t i = 0; i < n_reach; ++i) {
      const uint32_t e = reach_list[i];
      if (span_r_max_[e] >= reach) continue;
      if (may_be_within(spans_[e], p, best)) visit(e);
    }
  } else {
    const uint32_t first_span = spans_[spans[first]].first_span;
    const uint32_t end_span = first_span + spans_[spans[first]].span_count;
    for (uint32_t e = first_span; e < end_span; ++e) {
      if (span_r_max_[e] >= reach) continue;
      if (may_be_within(spans_[e], p, best)) visit(e);
    }
  }
  if (best_span != c.span) c = from_closest(best_span, best_cp);
  if (!(c.distance < c.radius)) return false;
  out = c;
  return true;
}

void BlobbyField::contributions(const double p[3], const uint32_t* spans, size_t n_spans,
                                std::vector<Contribution>& out, double* lower) const {
  out.clear();
  if (options_.primitive == Primitive::Span) {
    for (size_t i = 0; i < n_spans; ++i) {
      const uint32_t e = spans[i];
      if (!may_be_within(spans_[e], p, spans_[e].r_max)) {
        if (lower) lower[i] = spans_[e].r_max;
        continue;
      }
      const Contribution c = from_closest(e, closest(e, p));
      if (lower) lower[i] = options_.distance == DistanceMethod::Exact ? c.distance : 0.0;
      if (c.distance < c.radius) out.push_back(c);
    }
    return;
  }
  // The cell of p, whose per-curve lists bound curve_closest's second stage. p is
  // rounded to float as candidates() does; the cells were grown by 1e-3 of a cell,
  // far more than that rounding, and a point outside the grid scans whole curves.
  const float pf[3] = {static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2])};
  const size_t cell = cell_of(pf);
  uint32_t g = 0, g_end = 0;
  if (cell != SIZE_MAX) {
    g = group_start_[cell];
    g_end = group_start_[cell + 1];
  }
  // The exact closest point of every candidate that may reach p, found together
  // (closest_points_exact overlaps their work) before curve_closest's sequential
  // first stage reads them: it visits those whose test passes with its limit
  // min(r_max, best), a subset of these (about 1 in 12 more are found). On the
  // stack: a thread_local costs a call in a shared library. Longer lists, rare,
  // are visited one by one.
  ClosestPoint known_cp[kClosestBatch];
  const Span* known_span[kClosestBatch];
  const ClosestPoint* known = nullptr;
  const Span* const* within = nullptr;
  if (options_.distance == DistanceMethod::Exact && n_spans > 0 && n_spans <= kClosestBatch) {
    for (size_t k = 0; k < n_spans; ++k) {
      const Span& s = spans_[spans[k]];
      known_span[k] = may_be_within(s, p, s.r_max) ? &s : nullptr;
    }
    closest_points_exact(known_span, n_spans, p, known_cp);
    known = known_cp;
    within = known_span;
  }
  size_t i = 0;
  while (i < n_spans) {
    const uint32_t curve = spans_[spans[i]].curve;
    size_t j = i + 1;
    while (j < n_spans && spans_[spans[j]].curve == curve) ++j;
    // Groups ascend by curve, as candidate lists do; an unsorted list just falls back.
    while (g < g_end && group_curve_[g] < curve) ++g;
    const bool listed = g < g_end && group_curve_[g] == curve;
    const uint32_t* reach = listed ? reach_ids_.data() + reach_start_[g] : nullptr;
    const size_t n_reach = listed ? reach_start_[g + 1] - reach_start_[g] : 0;
    Contribution c;
    if (curve_closest(p, spans, i, j, reach, n_reach, c, lower, known, within)) out.push_back(c);
    i = j;
  }
}

void BlobbyField::add_gradient(const double p[3], const Contribution& c, double grad[3]) const {
  const Span& s = spans_[c.span];
  const double t = c.t;
  double e[3], d1[3], d2[3];
  for (int k = 0; k < 3; ++k) {
    e[k] = p[k] - s.value(k, t);
    d1[k] = s.deriv(k, t);
    d2[k] = s.deriv2(k, t);
  }
  const double x = c.distance / c.radius;
  const double kv = density(x);
  const double ks = density_slope(x);
  // grad t* (zero at a clamped end of the span).
  double gt[3] = {0.0, 0.0, 0.0};
  if (t > 0.0 && t < 1.0) {
    const double den =
        (d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]) - (e[0] * d2[0] + e[1] * d2[1] + e[2] * d2[2]);
    if (den > 0.0)
      for (int k = 0; k < 3; ++k) gt[k] = d1[k] / den;
  }
  const bool floored = s.value(3, t) < c.radius;
  const double dr = floored ? 0.0 : s.deriv(3, t);
  const double dw = s.deriv(4, t);
  const double inv_d = c.distance > 0.0 ? 1.0 / c.distance : 0.0;
  for (int k = 0; k < 3; ++k) {
    const double grad_x = e[k] * inv_d / c.radius - c.distance * dr * gt[k] / (c.radius * c.radius);
    grad[k] += c.weight * ks * grad_x + dw * kv * gt[k];
  }
}

float BlobbyField::sum_contributions(const double q[3], const std::vector<Contribution>& found,
                                     float* grad) const {
  double f = -static_cast<double>(threshold_);
  if (!grad) {
    for (const Contribution& c : found) f += c.value;
    return static_cast<float>(f);
  }
  double g[3] = {0.0, 0.0, 0.0};
  for (const Contribution& c : found) {
    f += c.value;
    add_gradient(q, c, g);
  }
  for (int k = 0; k < 3; ++k) grad[k] = static_cast<float>(g[k]);
  return static_cast<float>(f);
}

float BlobbyField::value(const float p[3], const uint32_t* spans, size_t n_spans) const {
  const double q[3] = {p[0], p[1], p[2]};
  thread_local std::vector<Contribution> found;
  contributions(q, spans, n_spans, found);
  return sum_contributions(q, found, nullptr);
}

float BlobbyField::value_grad(const float p[3], const uint32_t* spans, size_t n_spans, float grad[3]) const {
  const double q[3] = {p[0], p[1], p[2]};
  thread_local std::vector<Contribution> found;
  contributions(q, spans, n_spans, found);
  return sum_contributions(q, found, grad);
}

float BlobbyField::lipschitz(const float a[3], const float b[3], const uint32_t* spans,
                             size_t n_spans) const {
  double lo[3], hi[3], corners[2][3];
  for (int k = 0; k < 3; ++k) {
    lo[k] = std::min(a[k], b[k]);
    hi[k] = std::max(a[k], b[k]);
    corners[0][k] = a[k];
    corners[1][k] = b[k];
  }
  const Segment segment(corners[0], corners[1]);
  return lipschitz_region(lo, hi, corners, 2, spans, n_spans, &segment);
}

float BlobbyField::lipschitz_box(const float lo[3], const float hi[3], const uint32_t* spans,
                                 size_t n_spans) const {
  double dlo[3], dhi[3], corners[8][3];
  for (int k = 0; k < 3; ++k) {
    dlo[k] = lo[k];
    dhi[k] = hi[k];
  }
  for (int c = 0; c < 8; ++c)
    for (int k = 0; k < 3; ++k) corners[c][k] = (c >> k) & 1 ? dhi[k] : dlo[k];
  return lipschitz_region(dlo, dhi, corners, 8, spans, n_spans, nullptr);
}

// Each span within reach contributes slope * |grad x| + |w'| f_density * |grad t*|
// with x = D / r (see spline.cpp for the bounds). The region's distance interval to
// a span: below, the gap between the region's box and the span's control-point
// box, and for a segment (corners[0], corners[1]) also its distance to the span's
// chord less the hull (segment_lower_bound_distance: near a tube, where the boxes
// overlap, this keeps x_lo near the true D / r and the slope bound near the kernel's
// actual slope there); above, the farthest region corner from one of three span points (distance
// to a fixed point is convex, so it peaks at a corner). In Curve mode a curve is
// one primitive whose closest point lies on one span at a time: the largest of its
// spans' bounds, not their sum.
float BlobbyField::lipschitz_region(const double lo[3], const double hi[3], const double (*corners)[3],
                                    int n_corners, const uint32_t* spans, size_t n_spans,
                                    const Segment* segment) const {
  double total = 0.0;
  double curve_max = 0.0;
  uint32_t curve = std::numeric_limits<uint32_t>::max();
  for (size_t i = 0; i < n_spans; ++i) {
    const Span& s = spans_[spans[i]];
    const BoundTerms& terms = bound_terms_[spans[i]];
    double lo2 = 0.0;
    for (int k = 0; k < 3; ++k) {
      const double gap = std::max(std::max(s.lo[k] - hi[k], 0.0), lo[k] - s.hi[k]);
      lo2 += gap * gap;
    }
    double d_lo = std::sqrt(lo2);
    if (segment && d_lo < s.r_max) d_lo = std::max(d_lo, segment_lower_bound_distance(s, *segment));
    const double x_lo = d_lo / s.r_max;
    if (x_lo >= 1.0) continue;
    // min over the points of their farthest corner; one square root (it is monotone).
    double near2 = std::numeric_limits<double>::infinity();
    for (int j = 0; j < 3; ++j) {
      const double* v = terms.points[j];
      double far2 = 0.0;
      for (int c = 0; c < n_corners; ++c) {
        double d2 = 0.0;
        for (int k = 0; k < 3; ++k) d2 += (corners[c][k] - v[k]) * (corners[c][k] - v[k]);
        far2 = std::max(far2, d2);
      }
      near2 = std::min(near2, far2);
    }
    const double d_hi = std::sqrt(near2);
    const double x_hi = d_hi / s.r_min;
    const double slope = density_max_slope(x_lo, x_hi);
    const double d_eff = std::min(d_hi, s.r_max);
    const double l =
        slope * s.w_abs_max * (terms.inv_r_min + d_eff * s.r_slope_max * s.t_grad_max / terms.r_min2) +
        s.w_slope_max * density(x_lo) * s.t_grad_max;
    if (options_.primitive == Primitive::Span) {
      total += l;
    } else {
      if (s.curve != curve) {
        total += curve_max;
        curve_max = 0.0;
        curve = s.curve;
      }
      curve_max = std::max(curve_max, l);
    }
  }
  total += curve_max;
  // Round up so float rounding of the bound never makes it too small.
  if (total == 0.0) return 0.0f;
  return std::nextafter(static_cast<float>(total * (1.0 + 1e-6)), INFINITY);
}

uint32_t BlobbyField::dominant_curve(const float p[3], const uint32_t* spans, size_t n_spans) const {
  const double q[3] = {p[0], p[1], p[2]};
  thread_local std::vector<Contribution> found;
  contributions(q, spans, n_spans, found);
  uint32_t best = std::numeric_limits<uint32_t>::max();
  double best_value = 0.0;
  for (const Contribution& c : found) {
    if (c.value > best_value) {
      best_value = c.value;
      best = spans_[c.span].curve;
    }
  }
  return best;
}

const float* BlobbyField::cell_boxes() const {
  std::call_once(cell_boxes_once_, [this] {
    cell_boxes_.resize(8 * cell_ids_.size());
    parallel_for(cell_ids_.size(), build_threads_, size_t(1) << 16, [&](size_t begin, size_t end) {
      for (size_t i = begin; i < end; ++i) {
        const float* box = padded_boxes_.data() + 6 * cell_ids_[i];
        float* o = cell_boxes_.data() + 8 * i;
        for (int k = 0; k < 3; ++k) {
          o[k] = box[k];
          o[4 + k] = box[3 + k];
        }
        o[3] = -INFINITY;
        o[7] = INFINITY;
      }
    });
  });
  return cell_boxes_.data();
}

float BlobbyField::eval_cell(const float p[3], size_t cell, std::vector<uint32_t>& scratch,
                             float* grad) const {
  // What candidates() + value() do, walking the cell's curve groups directly: the
  // spans of a group whose padded box holds p go to curve_closest with the
  // group's second-stage list; a group with none is skipped.
  const double q[3] = {p[0], p[1], p[2]};
  // Summed as they come, in the order sum_contributions would sum them.
  double f = -static_cast<double>(threshold_);
  double g3[3] = {0.0, 0.0, 0.0};
  // Room for the whole cell list; each entry is written, and kept by advancing n.
  const size_t listed = cell_start_[cell + 1] - cell_start_[cell];
  if (scratch.size() < listed) scratch.resize(listed);
  uint32_t* ids = scratch.data();
  const float* boxes = cell_boxes();
#if defined(__SSE2__)
  const __m128 pv = _mm_set_ps(0.0f, p[2], p[1], p[0]);
#endif
  size_t n = 0;
  for (uint32_t g = group_start_[cell]; g < group_start_[cell + 1]; ++g) {
    const size_t first = n;
    for (uint32_t i = group_first_[g]; i < group_first_[g + 1]; ++i) {
      const float* b = boxes + 8 * i;
#if defined(__SSE2__)
      const __m128 inside =
          _mm_and_ps(_mm_cmpge_ps(pv, _mm_loadu_ps(b)), _mm_cmple_ps(pv, _mm_loadu_ps(b + 4)));
      ids[n] = cell_ids_[i];
      n += _mm_movemask_ps(inside) == 0xf;
#else
      ids[n] = cell_ids_[i];
      n +=
          (p[0] >= b[0]) & (p[1] >= b[1]) & (p[2] >= b[2]) & (p[0] <= b[4]) & (p[1] <= b[5]) & (p[2] <= b[6]);
#endif
    }
    if (n == first) continue;
    Contribution c;
    if (curve_closest(q, ids, first, n, reach_ids_.data() + reach_start_[g],
                      reach_start_[g + 1] - reach_start_[g], c, nullptr)) {
      f += c.value;
      if (grad) add_gradient(q, c, g3);
    }
  }
  if (grad)
    for (int k = 0; k < 3; ++k) grad[k] = static_cast<float>(g3[k]);
  return static_cast<float>(f);
}

float BlobbyField::eval_point(const float p[3], std::vector<uint32_t>& scratch, float* grad) const {
  const size_t cell = cell_of(p);
  if (cell != SIZE_MAX && options_.primitive == Primitive::Curve) return eval_cell(p, cell, scratch, grad);
  // Inside the grid, p's whole cell list serves as the candidates: a listed span
  // whose box misses p is more than its r_max from p on some axis, so every
  // evaluation rejects it by its first (box) test, exactly as if it were unlisted.
  if (cell != SIZE_MAX) {
    const uint32_t* ids = cell_ids_.data() + cell_start_[cell];
    const size_t n = cell_start_[cell + 1] - cell_start_[cell];
    if (grad) return value_grad(p, ids, n, grad);
    return value(p, ids, n);
  }
  candidates(p, scratch);
  if (grad) return value_grad(p, scratch.data(), scratch.size(), grad);
  return value(p, scratch.data(), scratch.size());
}

}  // namespace celhair::procedurals
