// BlobbyField: the hair surface function of many skeleton curves (paper eq. 9),
//
//   f(v) = sum_e f_density(D_e(v) / r_e) * w_e - r_threshold,
//
// with the piecewise quadratic kernel of eq. 10 (kernel.hpp), splines of eqs. 4-8
// (spline.hpp) and closest points by the paper's or an exact method (distance.hpp).
// Which primitives e are summed:
// - Primitive::Span (paper mode): every span (edge) is a primitive, eq. 9 read
//   literally; the two spans meeting at a node both reach a point near it, so an
//   isolated skeleton bulges at its nodes.
// - Primitive::Curve (default): each skeleton curve is one primitive: D is the
//   distance to the whole curve (the minimum over its spans), r and w are taken at
//   that closest point; an isolated skeleton is a smooth tube of its interpolated
//   radius, and blending happens between skeletons.
// Radius values from the spline are floored at 1e-4 of the span's largest radius.
//
// Every span has a box (its Bezier control-point box grown by its largest radius,
// section 6.3) in a SpanBoxScene; box id == span id. Evaluation takes candidate
// spans (ascending ids), e.g. the boxes containing p; spans that do not reach p
// contribute 0, so extra candidates are safe. In Curve mode a curve whose best
// candidate reaches p also checks its other spans, so the value never depends on
// which reaching spans were listed.
//
// Thread-safe: all evaluation methods are const and keep no state.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <new>
#include <utility>
#include <vector>

#include "celhair/cpp/block_cache.hpp"
#include "procedurals/cpp/distance.hpp"
#include "procedurals/cpp/span_boxes.hpp"
#include "procedurals/cpp/spline.hpp"

namespace celhair::procedurals {

enum class DistanceMethod { Paper, Exact };  // paper: 4 quadratic-min + 4 Newton (section 6.2.1)
enum class Primitive {
  Span,
  Curve
};  // Span: eq. 9 read literally (paper mode);
    // Curve: one primitive per skeleton (default)
// Whether a field builds its cell grid (per cell, the spans that may reach it and, per
// curve, the spans curve_closest's second stage may visit there). Point queries
// (eval_point, candidates, cook's lattice) need it to be fast; a render hands the
// field its candidate spans itself and reads only the second stage's lists, which
// spare little on short curves (where the stage scans the curve, visiting exactly the
// spans the lists would), so it builds the grid only where a curve is long.
enum class CellGrid { Always = 0, LongCurves = 1 };

struct FieldOptions {
  DistanceMethod distance = DistanceMethod::Exact;
  Primitive primitive = Primitive::Curve;
  CellGrid cell_grid = CellGrid::Always;
};

// CellGrid::LongCurves builds the grid where some curve has more spans than this.
constexpr uint32_t kGridCurveSpans = 16;

// One primitive's share of the field at a point.
struct Contribution {
  uint32_t span;    // span holding the closest point
  double t;         // parameter of the closest point on that span
  double distance;  // D
  double radius;    // r at the closest point (floored)
  double weight;    // w at the closest point
  double value;     // f_density(D / r) * w
};

// Seconds the parts of a field's build took (the editor's per-stage timings).
struct BuildSeconds {
  double spans = 0.0;       // spline spans (with `previous`: copying them, the changed curves' afresh)
  double span_boxes = 0.0;  // the SpanBoxScene (an Embree BVH over every span box)
  double cell_grid = 0.0;   // the cell grid's lists and packed boxes
  double span_terms = 0.0;  // per-span terms of the Lipschitz bounds
};

class BlobbyField {
 public:
  // `threads`: how many build it (0: every available CPU); the field is the same
  // for any number.
  BlobbyField(const float* points, /* N*3 */ const int* counts, size_t n_curves, const float* radius,
              const float* weight, float threshold, SplineKind spline, FieldOptions options, int threads = 0);
  // `previous` with the curves listed in `changed` (global indices) rebuilt from the
  // new arrays (every curve's, as for the constructor above; the curves not listed
  // must be as in `previous`): an edit rebuilds its own curves' spans and only the
  // cells their old and new boxes meet. Evaluates exactly as a field built from the
  // new arrays (the cell grid only lists candidates). With other node counts, or
  // boxes outside the previous grid, it is built from scratch.
  BlobbyField(const BlobbyField& previous, const float* points, const int* counts, size_t n_curves,
              const float* radius, const float* weight, float threshold, const uint32_t* changed,
              size_t n_changed, int threads = 0);

  const SpanBoxScene& boxes() const { return *boxes_; }  // one box per span; box id == span id
  const BuildSeconds& build_seconds() const { return build_seconds_; }
  bool has_cell_grid() const { return !cell_start_.empty(); }
  size_t span_count() const { return spans_.size(); }
  uint32_t span_curve(uint32_t span) const { return spans_[span].curve; }  // global curve index of a span
  float threshold() const { return threshold_; }

  // f(p) over the candidate spans (ascending ids).
  float value(const float p[3], const uint32_t* spans, size_t n_spans) const;
  float value_grad(const float p[3], const uint32_t* spans, size_t n_spans, float grad[3]) const;
  // Upper bound L on |f(x) - f(y)| / |x - y| for x, y on segment [a, b], from the
  // candidate spans (those whose boxes the segment meets). Holds for the exact
  // distance (the paper's iteration may jump between local minima) on spans that
  // curl less tightly than their radius (else the grad t* factor is a heuristic,
  // see spline.cpp), and in Curve mode away from closest-point jumps between far
  // parts of one curve whose r or w differ (f itself is discontinuous there).
  float lipschitz(const float a[3], const float b[3], const uint32_t* spans, size_t n_spans) const;
  // Curve with the largest kernel contribution at p, UINT32_MAX where none reaches.
  uint32_t dominant_curve(const float p[3], const uint32_t* spans, size_t n_spans) const;

  // Structure, closest points, contributions and batch evaluation.
  size_t curve_count() const { return n_curves_; }
  const Span& span(uint32_t id) const { return spans_[id]; }
  const std::vector<Span>& spans() const { return spans_; }
  FieldOptions options() const { return options_; }
  SplineKind spline() const { return spline_; }
  // Closest point on one span by the configured method.
  ClosestPoint closest(uint32_t span, const double p[3]) const;
  // Every non-zero primitive contribution at p, appended to `out` (cleared first).
  // Where `lower` is not null, lower[i] receives a lower bound of span spans[i]'s own
  // distance to p: exact where its closest point was found, else the distance its
  // box-and-hull test proved it beyond (the marcher narrows its bounds with them).
  void contributions(const double p[3], const uint32_t* spans, size_t n_spans, std::vector<Contribution>& out,
                     double* lower = nullptr) const;
  // Upper bound L on |f(x) - f(y)| / |x - y| for x, y in the box [lo, hi], from the
  // candidate spans (those whose boxes overlap it).
  float lipschitz_box(const float lo[3], const float hi[3], const uint32_t* spans, size_t n_spans) const;
  // f on the lattice origin + spacing * (i, j, k), i < shape[0], ..., written to
  // out[(i * shape[1] + j) * shape[2] + k], for marching cubes. Cells are grouped in
  // blocks of `block`^3; a block whose value bounds (value_bounds over the ball
  // around it) exclude 0 holds no surface and is filled with a bound (right sign,
  // not exact);
  // every lattice point of a block that may hold surface is exact, as are blocks
  // outside every span box (f = -threshold). So each marching cube either has
  // exact corners or no sign change. Returns the number of exact evaluations.
  size_t sample_grid(const double origin[3], double spacing, const int shape[3], int block, int threads,
                     float* out) const;
  // Bounds [lo, hi] of f over the ball of radius h around c, from the candidate
  // spans (those whose boxes overlap it): distance is 1-Lipschitz, so each
  // primitive's distance lies within h of its exact distance at c, and its radius
  // and weight within the bounds of the spans that can be that close. With the
  // paper's distance (never below the exact one, but unbounded above) only the
  // upper bound is tight; lo then counts no positive kernel.
  void value_bounds(const float c[3], double h, const uint32_t* spans, size_t n_spans, double& lo,
                    double& hi) const;
  // The spans whose boxes contain p (as boxes().query_point, padding included) and
  // whose tube may reach p's grid cell, ascending: a uniform grid of cells whose
  // span lists were gathered by Embree box queries when the field was built, less
  // the spans provably farther than their radius from the cell (they contribute 0).
  void candidates(const float p[3], std::vector<uint32_t>& out) const;
  // Convenience: f and grad f at p with candidates from boxes().query_point
  // (scratch must be per thread). grad may be null.
  float eval_point(const float p[3], std::vector<uint32_t>& scratch, float* grad) const;

  // Adds d f / d p of one contribution `c` at p to grad: the term value_grad sums,
  // public so the renderer's normals use exactly the same expression.
  void add_gradient(const double p[3], const Contribution& c, double grad[3]) const;

 private:
  // Closest point on the whole curve holding candidate spans [first, last) of `spans`.
  // `reach` lists, ascending, every span of the curve that the second stage may
  // need (see build_cell_grid), or is null to scan the whole curve. Where `known` is
  // not null, known[i] is closest(spans[i], p) wherever may_be_within(spans[i], p,
  // r_max) holds (where within[i] is not null), so the first stage need not find it.
  bool curve_closest(const double p[3], const uint32_t* spans, size_t first, size_t last,
                     const uint32_t* reach, size_t n_reach, Contribution& out, double* lower,
                     const ClosestPoint* known = nullptr, const Span* const* within = nullptr) const;
  // The spans of `head`'s curve whose padded boxes may meet the cube of half-size
  // `reach` around c, ascending, as [first, end) into `scratch`:
  // the whole curve when it has at most kScanSpans spans, else a box query, so work
  // near a point stays local on a long curve.
  static constexpr uint32_t kScanSpans = 64;
  void curve_near(const Span& head, const double c[3], double reach, std::vector<uint32_t>& scratch,
                  const uint32_t*& first, const uint32_t*& end) const;
  // Grid cell holding p, or SIZE_MAX outside the grid (same rounding as candidates).
  size_t cell_of(const float p[3]) const;
  // `segment`: where not null, the region is that segment, corners[0] corners[1]
  // (its box is lo, hi).
  float lipschitz_region(const double lo[3], const double hi[3], const double (*corners)[3], int n_corners,
                         const uint32_t* spans, size_t n_spans, const Segment* segment) const;
  // Curve mode, p in grid cell `cell` (cell_of): f (and grad f where grad is not
  // null) from the cell's curve groups, the same value as candidates() + value().
  float eval_cell(const float p[3], size_t cell, std::vector<uint32_t>& scratch, float* grad) const;
  // cell_boxes_, built on the first call (thread-safe).
  const float* cell_boxes() const;
  // f (and grad f where grad is not null) from p's contributions.
  float sum_contributions(const double q[3], const std::vector<Contribution>& found, float* grad) const;
  Contribution from_closest(uint32_t span, const ClosestPoint& cp) const;

  std::vector<Span> spans_;
  std::vector<double> span_r_max_;  // spans_[i].r_max, packed for the scan in curve_closest
  // What lipschitz_region reads of a span besides the Span, computed once rather
  // than per span and bound: S(0), S(1/2), S(1) (its far-distance points), 1 / r_min
  // and r_min^2 (bit for bit the values it computed before).
  struct BoundTerms {
    double points[3][3];
    double inv_r_min, r_min2;
  };
  std::vector<BoundTerms> bound_terms_;
  size_t n_curves_ = 0;
  int build_threads_ = 0;
  float threshold_ = 0.5f;
  SplineKind spline_ = SplineKind::NaturalCubic;
  std::vector<uint32_t> curve_first_span_;  // per curve, its first span
  FieldOptions options_;
  std::unique_ptr<SpanBoxScene> boxes_;
  BuildSeconds build_seconds_;
  // Cell grid over the span boxes: cell (i, j, k) lists cell_ids_[cell_start_[c] .. cell_start_[c + 1]).
  float grid_lo_[3] = {0, 0, 0};
  float grid_inv_cell_ = 0.0f;
  int grid_n_[3] = {0, 0, 0};
  std::vector<uint32_t> cell_start_, cell_ids_;
  // Per cell, per curve with a span in the cell's list: the curve's spans that can
  // come within R of the cell, R the largest r_max of the curve's spans in that list
  // (curve_closest's second stage needs no others). Cell c's groups are
  // group_start_[c] .. group_start_[c + 1]; group g is curve group_curve_[g], spans
  // reach_ids_[reach_start_[g] .. reach_start_[g + 1]).
  std::vector<uint32_t> group_start_, group_curve_, reach_start_, reach_ids_;
  // Group g's spans in the cell list: cell_ids_[group_first_[g] .. group_first_[g + 1]).
  std::vector<uint32_t> group_first_;
  // The padded box of every cell_ids_ entry, packed {lo x, y, z, -inf, hi x, y, z, +inf}
  // for eval_cell's containment test, built at its first call (cell_boxes()): a render
  // never reads them (40 MB for the full head, which an edit's rebuild copied whole).
  mutable std::once_flag cell_boxes_once_;
  mutable std::vector<float, CachedBlockAllocator<float>> cell_boxes_;
  std::vector<float> padded_boxes_;                      // 6 per span
  double grid_origin_[3] = {0, 0, 0}, grid_cell_ = 0.0;  // grid_lo_ and the cell size in double
  // Boxes, cell grid and per-span terms of spans_; with `previous`, the cell lists
  // of cells no changed span meets (old or new box) are taken from it.
  void finish_build(const BlobbyField* previous, const std::vector<uint8_t>& changed_span);
  void build_cell_grid(const BlobbyField* previous, const std::vector<uint8_t>& changed_span);
};

}  // namespace celhair::procedurals
