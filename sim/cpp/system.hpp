// System: the whole mass-spring hair of a shot (eq. 27) as independent components
// (one per skeleton, or per group of skeletons joined by wisp springs), with the
// root and collider tracks that drive it and the integrators that advance it.
//
// State is two (3, P) row-major arrays, x and v, over all P masses; each component
// is copied out, stepped on its own (in parallel: components never share a mass)
// and copied back. Components of identical topology are stepped kLanes at a time,
// one per SIMD lane (lane_batch.hpp), by RK4 and forces(). Bad arguments throw
// std::invalid_argument naming what is wrong.
#pragma once

#include <cstdint>
#include <vector>

#include "sim/cpp/integrators.hpp"
#include "sim/cpp/lane_batch.hpp"

namespace celhair::sim {

class System {
 public:
  // P masses (mass kg, kinematic channel or -1, main-mass flag), S springs (ends,
  // stiffness N/m, rest length m) and C + 1 component offsets into the masses.
  System(int64_t masses, const double* mass, const int32_t* kinematic, const uint8_t* main, int64_t springs,
         const int32_t* spring_i, const int32_t* spring_j, const double* stiffness, const double* rest,
         int64_t offsets, const int64_t* components, const double gravity[3], double damping,
         double force_epsilon, bool lane_batches);

  // Kinematic masses follow channel rows 3c..3c+2 of `values` (frames x width) at `times`.
  void set_root_track(int64_t frames, const double* times, int64_t width, const double* values,
                      Interp interp);
  // Spheres (frames x 4 Ns: centre, radius) and capsules (frames x 7 Nc: a, b, radius).
  void set_collider_track(int64_t frames, const double* times, int64_t sphere_width, const double* spheres,
                          int64_t capsule_width, const double* capsules, Interp interp);

  // Eq. 27 forces on every mass into `out` (3, P).
  void forces(const double* x, const double* v, double* out) const;
  // (kinetic, gravitational, spring) energy in joules.
  void energy(const double* x, const double* v, double out[3]) const;
  // Integrates x, v (in place) from t0 to t1 in equal substeps of at most dt seconds.
  Stats advance(double* x, double* v, double t0, double t1, double dt, Method method, double cg_tolerance,
                int64_t cg_max_iterations, int threads);
  // Drops BDF2's remembered previous step (after x or v changed between advance calls).
  void forget_history() { history_.clear(); }

  int64_t masses() const { return P_; }
  int64_t springs() const;
  int64_t components() const { return static_cast<int64_t>(comps_.size()); }
  int64_t lane_batch_count() const { return static_cast<int64_t>(batches_.size()); }

 private:
  void make_batches();
  void load(const Component& c, const double* global, Rows& local) const;
  void store(const Component& c, Rows& local, double* global) const;
  void load_lanes(const LaneBatch& b, const double* global, LaneRows& local) const;
  void store_lanes(const LaneBatch& b, LaneRows& local, double* global) const;
  std::vector<int64_t> all_components() const;
  template <class Fn>
  void for_components(const std::vector<int64_t>& which, Fn&& fn, const double* x, const double* v) const {
    for (int64_t ci : which) {
      const Component& c = comps_[ci];
      Rows X, V;
      load(c, x, X), load(c, v, V);
      fn(c, X, V);
    }
  }

  int64_t P_ = 0;
  int64_t max_channel_ = -1;
  Params params_;
  std::vector<Component> comps_;
  std::vector<LaneBatch> batches_;  // RK4 and forces() step these kLanes components at a time
  std::vector<int64_t> unbatched_;  // components in no batch
  Track roots_, colliders_;
  std::vector<ComponentStepper::History> history_;  // BDF2's previous step, per component
  int64_t spheres_ = 0, capsules_ = 0;
};

}  // namespace celhair::sim
