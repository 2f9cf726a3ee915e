// Ray marching of the blobby hair field along the span-box intervals a ray crosses.
//
// The ray's box hits (from PacketBoxScene) are swept in t: between consecutive
// box entry/exit events the set of active spans is constant, and the field is
// evaluated over exactly those spans (paper section 6.3: spans whose box does not
// hold the point contribute 0). Gaps between boxes are skipped. Two modes:
//
// Either mode marches whichever field the layer was built with (render --field:
// one primitive per skeleton curve, or one per span as eq. 9 reads literally).
//
// - Paper (section 6.1, eq. 17): fixed steps of `paper_step`, bisection
//   (`bisection_steps` halvings) between the last outside and first inside sample,
//   and normals by forward differences of step `normal_delta` (eq. 17).
// - Lipschitz (default): segment tracing. At t, with f(t) < 0 (outside), the
//   field's Lipschitz bound L over the next window [t, t + s] gives a step
//   |f(t)| / L that cannot cross the surface; windows grow by 2x while the whole
//   window is safe. A second safe step comes from the kernel's shape (see
//   kernel_step in marcher.cpp): each curve's contribution after moving s is at
//   most w_max f_density(max(0, D_lo - s) / r_max), with D_lo a lower bound of
//   its distance (span_capsules.hpp); the largest s keeping the sum of those
//   bounds below the threshold is safe too. Until the next box entry no other
//   span reaches the ray, so where the sum stays below the threshold that far
//   the step goes on past the exits before it (a span that leaves keeps its
//   term, which only loosens the bound) instead of stopping at each. Near the
//   edge of a kernel's support the kernel is flat (slope 0 at x = 1), where the
//   Lipschitz bound (slope 2) is very pessimistic; the march takes the longer of
//   the two safe steps. The kernel step bounds each span's distance along the
//   ray by the supporting lines of its four pieces' convex lower bounds
//   (span_capsules.hpp), so a ray running along a tube outside its reach keeps
//   long steps, and the local bounds below take over where it fails. A step
//   that the Lipschitz bound limited after an evaluation means the ray is closing
//   on a surface, where the kernel bound fails again: the next step skips it.
//   There the Lipschitz bound narrows each primitive's distance range on the
//   window to within the window's length of its exact distance at t (found by
//   the evaluation there), so it takes the kernel's slope over a sliver of its
//   support rather than over most of it. Where the field's second derivative
//   along the ray is bounded on the window (M, marcher.cpp, local_lipschitz), the
//   step is at least the first root of f + f' s + M s^2 / 2 (f' = grad f . d): a
//   second-order step, close to exact where a ray meets a tube and long where it
//   grazes one (f' near 0, where the Lipschitz step crawls); the first crossing
//   lies before the first root of the lower bound f + f' s - M s^2 / 2. A hit is
//   any point within the hit tolerance `tolerance * t` of the first crossing, and
//   where the march has evaluated f there its normal and curve come from that
//   evaluation: where the lower bound's root is within the tolerance of t, t is
//   the hit; where it is within the tolerance of the upper one's root, the hit is
//   the Newton point between them, evaluated. Otherwise a probe evaluates f at
//   the first-order estimate of the crossing, clamped to [root, root + tolerance]:
//   inside, the first crossing lies between the root and the probe, which is the
//   hit; outside, the second-order bound at the probe (M holds on the window)
//   proves the gap back to the root outside, and the probe is the hit where its
//   own lower bound reaches 0 within the tolerance, else the march's next point.
//   Where no second-order bound holds and f's slope along the ray at t puts the
//   crossing within the tolerance, a probe just past it (inside: the hit) is kept
//   where its Lipschitz ball covers the gap back to the proven step, so the
//   geometric crawl of safe steps towards the surface ends in one or two
//   evaluations. A step that lands inside brackets [outside, inside], refined by
//   the Illinois variant of regula falsi to the tolerance (its secant point is
//   the hit, evaluated). Normals are the
//   analytic gradient, N = -grad f / |grad f| (f grows inwards).
#pragma once

#include <cstdint>
#include <vector>

#include "procedurals/cpp/field.hpp"
#include "procedurals/cpp/span_boxes.hpp"
#include "render/cpp/span_capsules.hpp"

namespace celhair::render {

enum class MarchMode { Paper = 0, Lipschitz = 1 };

// Set from Python (render/renderer.py derives them from the scene); max_steps is a
// guard, not a setting.
struct MarchSettings {
  MarchMode mode = MarchMode::Lipschitz;
  float paper_step = 0.0f;    // world units, paper mode's fixed step
  int bisection_steps = 0;    // paper mode
  float normal_delta = 0.0f;  // world units, forward differences (paper mode)
  float tolerance = 0.0f;     // hit accuracy per unit of ray distance (lipschitz); the
                              // smallest step taken is 1/8 of it
  int max_steps = 1 << 20;    // per ray, a guard against pathological input
};

struct MarchStats {
  uint64_t rays = 0;            // rays marched (those that crossed at least one box)
  uint64_t evaluations = 0;     // field value / gradient evaluations
  uint64_t lipschitz = 0;       // Lipschitz bound evaluations
  uint64_t steps = 0;           // marching steps (refinement iterations included)
  uint64_t span_visits = 0;     // candidate spans handed to the field, summed over evaluations
  uint64_t refined_pixels = 0;  // the renderer's: pixels adaptive sampling gave spp samples
  void add(const MarchStats& o) {
    span_visits += o.span_visits;
    refined_pixels += o.refined_pixels;
    rays += o.rays;
    evaluations += o.evaluations;
    lipschitz += o.lipschitz;
    steps += o.steps;
  }
};

struct MarchHit {
  float t;
  float normal[3];  // outward unit normal
  uint32_t curve;   // dominant curve at the hit (global index within the field)
};

// One active span's term of the kernel-shape bound (marcher.cpp, kernel_solve).
struct ReachTerm {
  alignas(16) float d0[4];  // supporting lines D0 + k s of its pieces' convex distance lower
  alignas(16) float k[4];   // bounds (span_capsules.hpp), k <= 0
  float inv_r_max;          // 1 / r_max, rounded down
  float w_max;
  uint32_t curve;
};

// Per-thread scratch space, reused across rays.
struct MarchScratch {
  std::vector<BoxHit> pending;
  std::vector<uint32_t> active;
  std::vector<float> active_exit;
  std::vector<uint32_t> spans;
  std::vector<ReachTerm> reach;           // kernel step, per active span
  std::vector<uint32_t> reaching;         // kernel step: the terms of `reach` not 0 over the step
  std::vector<Contribution> found;        // at the march's current point
  std::vector<Contribution> probe_found;  // at a probe past it (marcher.cpp)
  std::vector<double> lower;              // per active span, its distance bound where found was taken
  std::vector<double> probe_lower;        // the same at the probe
};

// The lipschitz march's bounds at p over the segment p + s d, 0 <= s <= len (d unit
// length), from the candidate `spans` (ascending; any superset of those whose boxes
// the segment meets): f(p), f' = grad f . d, the Lipschitz bound L, the
// second-order bound M (+inf where it has none) and the kink bound K that its steps
// rely on (marcher.cpp, local_lipschitz). For tests.
struct LocalBounds {
  float f, slope, lipschitz, curvature;
  float kink;  // f' stays within slope +- (curvature s + kink) on the segment
};
LocalBounds local_bounds(const BlobbyField& field, const std::vector<Capsule>& capsules,
                         const std::vector<uint32_t>& spans, const float p[3], const float d[3], float len);

// Marches origin + t * dir (dir unit length) over t in [tnear, tfar] through the
// boxes `hits` (in any order). Returns true and fills `out` at the nearest
// surface crossing.
// `capsules` (one per span, may be null) enables the kernel-shape step.
bool march_ray(const BlobbyField& field, const std::vector<Capsule>* capsules,
               const std::vector<BoxHit>& hits, const float origin[3], const float dir[3], float tnear,
               float tfar, const MarchSettings& settings, MarchScratch& scratch, MarchHit& out,
               MarchStats& stats);

}  // namespace celhair::render
