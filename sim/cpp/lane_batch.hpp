// Lane batches: up to kLanes components of identical topology (same mass count, the same spring
// ends, the same kinematic and main masses; the side tail's 48 equal skeletons) stepped together,
// one component per SIMD lane.
//
// State is interleaved by lane: coordinate row d of mass q of lane l sits at [d][q * kLanes + l].
// A spring then touches two contiguous blocks of kLanes doubles, so the eq. 27 spring loop runs on
// packed loads and stores with no gathers, and its force additions have no conflicts within a
// vector. Spring constants, rest lengths, masses and kinematic channels are per lane. Lanes past
// `count` are padding: copies of lane 0, computed and never written back.
//
// The force is eq27_forces' (mass_spring.hpp), springs added in the same order, written as
// k (1 - rest / l) per spring with 1 / l from a hardware estimate refined by Newton steps where
// the CPU has one; it agrees with the per-component path to round-off (tests/sim/test_lane_batches.py).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <new>
#include <vector>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include "sim/cpp/integrators.hpp"

namespace celhair::sim {

constexpr int64_t kLanes = 8;

// Storage on 64-byte boundaries, so a block of kLanes doubles is one cache line.
template <class T>
struct CacheLineAllocator {
  using value_type = T;
  CacheLineAllocator() = default;
  template <class U>
  CacheLineAllocator(const CacheLineAllocator<U>&) {}
  T* allocate(size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(64))); }
  void deallocate(T* p, size_t) { ::operator delete(p, std::align_val_t(64)); }
  template <class U>
  bool operator==(const CacheLineAllocator<U>&) const {
    return true;
  }
  template <class U>
  bool operator!=(const CacheLineAllocator<U>&) const {
    return false;
  }
};
using LaneValues = std::vector<double, CacheLineAllocator<double>>;

// Coordinates of a batch's masses as three lane-interleaved rows of m = n * kLanes doubles.
struct LaneRows {
  LaneValues a;
  int64_t m = 0;
  void resize(int64_t count) {
    m = count;
    a.assign(3 * count, 0.0);
  }
  double* row(int d) { return a.data() + d * m; }
  double* x() { return row(0); }
  double* y() { return row(1); }
  double* z() { return row(2); }
};

struct LaneBatch {
  std::vector<int64_t> members;  // component indices, one per used lane
  int64_t n = 0;                 // masses per component
  std::vector<int32_t> si, sj;   // spring ends, shared by every lane
  LaneValues k, k_rest;          // N/m and k * rest length (N), [s * kLanes + l]
  LaneValues mass, inv_mass;     // [q * kLanes + l]
  std::vector<int32_t> kin;      // [q * kLanes + l]: root-track channel of a kinematic mass, or -1
  std::vector<int32_t> kin_masses, main_free;  // kinematic masses; free main masses (same in every lane)
  int64_t count() const { return static_cast<int64_t>(members.size()); }
  int64_t springs() const { return static_cast<int64_t>(si.size()); }
};

// Whether two components can share a batch.
inline bool same_topology(const Component& a, const Component& b) {
  if (a.n != b.n || a.si != b.si || a.sj != b.sj || a.main != b.main) return false;
  for (int64_t q = 0; q < a.n; ++q)
    if ((a.kin[q] >= 0) != (b.kin[q] >= 0)) return false;
  return true;
}

inline LaneBatch make_lane_batch(const std::vector<Component>& comps, const std::vector<int64_t>& members) {
  LaneBatch b;
  b.members = members;
  const Component& c0 = comps[members[0]];
  b.n = c0.n;
  b.si = c0.si;
  b.sj = c0.sj;
  const int64_t S = static_cast<int64_t>(c0.k.size());
  b.k.resize(S * kLanes), b.k_rest.resize(S * kLanes);
  b.mass.resize(b.n * kLanes), b.inv_mass.resize(b.n * kLanes), b.kin.resize(b.n * kLanes);
  for (int64_t l = 0; l < kLanes; ++l) {
    const Component& c = comps[members[l < b.count() ? l : 0]];
    for (int64_t s = 0; s < S; ++s)
      b.k[s * kLanes + l] = c.k[s], b.k_rest[s * kLanes + l] = c.k[s] * c.rest[s];
    for (int64_t q = 0; q < b.n; ++q) {
      b.mass[q * kLanes + l] = c.mass[q];
      b.inv_mass[q * kLanes + l] = c.inv_mass[q];
      b.kin[q * kLanes + l] = c.kin[q];
    }
  }
  for (int64_t q = 0; q < b.n; ++q) {
    if (c0.kin[q] >= 0)
      b.kin_masses.push_back(static_cast<int32_t>(q));
    else if (c0.main[q])
      b.main_free.push_back(static_cast<int32_t>(q));
  }
  return b;
}

// kLanes doubles as one value (one zmm register with AVX-512, two ymm with AVX2, ...).
// Always inlined, so no vector crosses a call (GCC's -Wpsabi note about that does not apply).
typedef double LaneVec __attribute__((vector_size(kLanes * sizeof(double))));
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"
__attribute__((always_inline)) inline LaneVec load_lanes(const double* p) {
  LaneVec v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
__attribute__((always_inline)) inline void store_lanes(double* p, LaneVec v) { std::memcpy(p, &v, sizeof v); }

// 1 / sqrt(d2) per lane for d2 >= kMinSquaredLength: correctly rounded sqrt and divide in the
// portable build; where the CPU has them, a hardware estimate refined by Newton steps
// y <- y (3/2 - d2 y^2 / 2), each of which squares the relative error, to within a few ulp.
constexpr double kMinSquaredLength = 1e-300;  // m^2; a zero-length spring pulls with no force
struct ExactInvSqrt {
  LaneVec operator()(LaneVec d2) const {
    LaneVec r;
    for (int64_t l = 0; l < kLanes; ++l) r[l] = 1.0 / std::sqrt(d2[l]);
    return r;
  }
};
__attribute__((always_inline)) inline LaneVec newton_inv_sqrt(LaneVec d2, LaneVec y, int steps) {
  const LaneVec half = d2 * 0.5;
  for (int it = 0; it < steps; ++it) y = y * (1.5 - half * y * y);
  return y;
}
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define CELHAIR_LANE_DISPATCH 1
struct Avx512InvSqrt {  // vrsqrt14pd: relative error below 2^-14, two Newton steps
  __attribute__((target("avx512f"), always_inline)) LaneVec operator()(LaneVec d2) const {
    __m512d e = _mm512_maskz_rsqrt14_pd(0xFF, reinterpret_cast<__m512d&>(d2));
    return newton_inv_sqrt(d2, reinterpret_cast<LaneVec&>(e), 2);
  }
};
struct Avx2InvSqrt {  // vrsqrtps on floats: relative error below 1.5 2^-12, three Newton steps
  __attribute__((target("avx2,fma"), always_inline)) LaneVec operator()(LaneVec d2) const {
    // float range only; outside it (lengths beyond 1e-15 .. 1e15 m) the exact path
    LaneVec y;
    int inside = 0xF;
    for (int64_t h = 0; h < kLanes; h += 4) {
      const __m256d part = _mm256_loadu_pd(reinterpret_cast<const double*>(&d2) + h);
      inside &= _mm256_movemask_pd(_mm256_and_pd(_mm256_cmp_pd(part, _mm256_set1_pd(1e-30), _CMP_GE_OQ),
                                                 _mm256_cmp_pd(part, _mm256_set1_pd(1e30), _CMP_LE_OQ)));
      _mm256_storeu_pd(reinterpret_cast<double*>(&y) + h,
                       _mm256_cvtps_pd(_mm_rsqrt_ps(_mm256_cvtpd_ps(part))));
    }
    if (inside != 0xF) return ExactInvSqrt{}(d2);
    return newton_inv_sqrt(d2, y, 3);
  }
};
#endif

// The spring and gravity part of eq. 27 on every lane, into f.. (lane-interleaved rows,
// n * kLanes each): f = m g + sum_s k_s (1 - rest_s / l_s) (x_other - x). A macro, so each build
// below gets the loop compiled for its own instruction set around its own INV_SQRT.
#define CELHAIR_LANE_SPRING_FORCES(NAME, TARGET, INV_SQRT)                                               \
  TARGET inline void NAME(const LaneBatch& b, const Params& p, const double* __restrict x,               \
                          const double* __restrict y, const double* __restrict z, double* __restrict fx, \
                          double* __restrict fy, double* __restrict fz) {                                \
    const int64_t m = b.n * kLanes;                                                                      \
    const double* __restrict mass = b.mass.data();                                                       \
    for (int64_t q = 0; q < m; ++q)                                                                      \
      fx[q] = mass[q] * p.g[0], fy[q] = mass[q] * p.g[1], fz[q] = mass[q] * p.g[2];                      \
    const int64_t S = b.springs();                                                                       \
    const int32_t* si = b.si.data();                                                                     \
    const int32_t* sj = b.sj.data();                                                                     \
    const double* __restrict k = b.k.data();                                                             \
    const double* __restrict krest = b.k_rest.data();                                                    \
    const INV_SQRT inv_sqrt;                                                                             \
    for (int64_t s = 0; s < S; ++s) {                                                                    \
      const int64_t i = int64_t(si[s]) * kLanes, j = int64_t(sj[s]) * kLanes;                            \
      const LaneVec dx = load_lanes(x + j) - load_lanes(x + i);                                          \
      const LaneVec dy = load_lanes(y + j) - load_lanes(y + i);                                          \
      const LaneVec dz = load_lanes(z + j) - load_lanes(z + i);                                          \
      LaneVec d2 = dx * dx + dy * dy + dz * dz;                                                          \
      d2 = d2 > kMinSquaredLength ? d2 : kMinSquaredLength; /* NaN stays NaN for the guard */            \
      const LaneVec coef = load_lanes(k + s * kLanes) - load_lanes(krest + s * kLanes) * inv_sqrt(d2);   \
      const LaneVec tx = coef * dx, ty = coef * dy, tz = coef * dz;                                      \
      store_lanes(fx + i, load_lanes(fx + i) + tx), store_lanes(fy + i, load_lanes(fy + i) + ty);        \
      store_lanes(fz + i, load_lanes(fz + i) + tz);                                                      \
      store_lanes(fx + j, load_lanes(fx + j) - tx), store_lanes(fy + j, load_lanes(fy + j) - ty);        \
      store_lanes(fz + j, load_lanes(fz + j) - tz);                                                      \
    }                                                                                                    \
  }

CELHAIR_LANE_SPRING_FORCES(lane_spring_forces_portable, , ExactInvSqrt)
#ifdef CELHAIR_LANE_DISPATCH
CELHAIR_LANE_SPRING_FORCES(lane_spring_forces_avx512, __attribute__((target("avx512f"))), Avx512InvSqrt)
CELHAIR_LANE_SPRING_FORCES(lane_spring_forces_avx2, __attribute__((target("avx2,fma"))), Avx2InvSqrt)
#endif
#undef CELHAIR_LANE_SPRING_FORCES

using LaneSpringKernel = void (*)(const LaneBatch&, const Params&, const double*, const double*,
                                  const double*, double*, double*, double*);

// The build for this CPU, chosen once.
inline LaneSpringKernel lane_spring_kernel() {
#ifdef CELHAIR_LANE_DISPATCH
  static const LaneSpringKernel kernel = [] {
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx512f")) return &lane_spring_forces_avx512;
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return &lane_spring_forces_avx2;
    return &lane_spring_forces_portable;
  }();
  return kernel;
#else
  return &lane_spring_forces_portable;
#endif
}

// Eq. 27 on every lane (lane-interleaved rows): springs, gravity, the 1e-6 N rule, damping.
inline void lane_forces(const LaneBatch& b, const Params& p, const double* x, const double* y,
                        const double* z, const double* vx, const double* vy, const double* vz, double* fx,
                        double* fy, double* fz) {
  lane_spring_kernel()(b, p, x, y, z, fx, fy, fz);
  const double eps2 = p.force_epsilon * p.force_epsilon;
  for (int64_t q = 0; q < b.n * kLanes; ++q) {
    if (fx[q] * fx[q] + fy[q] * fy[q] + fz[q] * fz[q] < eps2) fx[q] = fy[q] = fz[q] = 0.0;
    fx[q] -= p.damping * vx[q];
    fy[q] -= p.damping * vy[q];
    fz[q] -= p.damping * vz[q];
  }
}

// One RK4 stage after a force evaluation at (stage positions, velocity vin), in one pass over
// the masses: the acceleration a = (f, zero below epsilon, - c vin) / m (0 for kinematic masses),
// then the running sums sx += w vin, sv += w a (w = 1 at the first stage, else 2) and the next
// stage state xs = x + hs vin, vs = v + hs a. The last stage instead ends the step:
// x += hs (sx + vin), v += hs (sv + a), hs = h / 6. x, v hold the step's start until then.
enum class Stage : int { first = 0, middle = 1, last = 2 };

template <Stage kind>
__attribute__((always_inline)) inline void lane_stage_body(const LaneBatch& b, const Params& p,
                                                           double* const f[3], const double* const vin[3],
                                                           double* const x[3], double* const v[3],
                                                           double* const xs[3], double* const vs[3],
                                                           double* const sx[3], double* const sv[3],
                                                           double hs) {
  const int64_t m = b.n * kLanes;
  const double eps2 = p.force_epsilon * p.force_epsilon, c = p.damping;
  const LaneVec zero = {};
  for (int64_t q = 0; q < m; q += kLanes) {
    const LaneVec f0 = load_lanes(f[0] + q), f1 = load_lanes(f[1] + q), f2 = load_lanes(f[2] + q);
    const auto small = f0 * f0 + f1 * f1 + f2 * f2 < eps2;
    const LaneVec fd[3] = {small ? zero : f0, small ? zero : f1, small ? zero : f2};
    const LaneVec inv = load_lanes(b.inv_mass.data() + q);
    for (int d = 0; d < 3; ++d) {
      const LaneVec vq = load_lanes(vin[d] + q);
      const LaneVec a = (fd[d] - c * vq) * inv;
      if constexpr (kind == Stage::last) {
        store_lanes(x[d] + q, load_lanes(x[d] + q) + hs * (load_lanes(sx[d] + q) + vq));
        store_lanes(v[d] + q, load_lanes(v[d] + q) + hs * (load_lanes(sv[d] + q) + a));
      } else {
        if constexpr (kind == Stage::first) {
          store_lanes(sx[d] + q, vq), store_lanes(sv[d] + q, a);
        } else {
          store_lanes(sx[d] + q, load_lanes(sx[d] + q) + 2.0 * vq);
          store_lanes(sv[d] + q, load_lanes(sv[d] + q) + 2.0 * a);
        }
        store_lanes(xs[d] + q, load_lanes(x[d] + q) + hs * vq);
        store_lanes(vs[d] + q, load_lanes(v[d] + q) + hs * a);
      }
    }
  }
}

CELHAIR_SIMD_CLONES
inline void lane_stage(const LaneBatch& b, const Params& p, double* const f[3], const double* const vin[3],
                       double* const x[3], double* const v[3], double* const xs[3], double* const vs[3],
                       double* const sx[3], double* const sv[3], double hs, Stage kind) {
  if (kind == Stage::first)
    lane_stage_body<Stage::first>(b, p, f, vin, x, v, xs, vs, sx, sv, hs);
  else if (kind == Stage::middle)
    lane_stage_body<Stage::middle>(b, p, f, vin, x, v, xs, vs, sx, sv, hs);
  else
    lane_stage_body<Stage::last>(b, p, f, vin, x, v, xs, vs, sx, sv, hs);
}
#pragma GCC diagnostic pop

// Classical RK4 (the paper's integrator) over a lane batch; the same steps as
// ComponentStepper::rk4_step, with each stage's bookkeeping fused into one pass (lane_stage).
class LaneStepper {
 public:
  LaneStepper(const LaneBatch& b, const Params& p, const Scene& scene) : b_(b), p_(p), scene_(scene) {
    for (LaneRows* r : {&xs_, &vs_, &f_, &sumx_, &sumv_}) r->resize(b.n * kLanes);
    if (scene.colliders) {
      shape_value_.resize(scene.colliders->D);
      shape_rate_.resize(scene.colliders->D);
    }
  }

  void set_kinematic(double t, LaneRows& X, LaneRows& V) const {
    if (!scene_.roots || scene_.roots->empty() || b_.kin_masses.empty()) return;
    const Track::Seg seg = scene_.roots->locate(t);
    for (int32_t q : b_.kin_masses)
      for (int64_t l = 0; l < kLanes; ++l) {
        const int64_t at = q * kLanes + l;
        const int64_t ch = 3 * static_cast<int64_t>(b_.kin[at]);
        for (int d = 0; d < 3; ++d) scene_.roots->eval(seg, ch + d, X.row(d)[at], V.row(d)[at]);
      }
  }

  // Contacts of the used lanes (padding lanes are moved too but not counted).
  int64_t collide(double t, LaneRows& X, LaneRows& V) {
    if (!scene_.colliders || scene_.colliders->empty() || b_.main_free.empty()) return 0;
    const Track& tr = *scene_.colliders;
    const Track::Seg seg = tr.locate(t);
    for (int64_t ch = 0; ch < tr.D; ++ch) tr.eval(seg, ch, shape_value_[ch], shape_rate_[ch]);
    int64_t contacts = 0;
    double n[3];
    double *x = X.x(), *y = X.y(), *z = X.z(), *vx = V.x(), *vy = V.y(), *vz = V.z();
    for (int32_t q : b_.main_free)
      for (int64_t l = 0; l < kLanes; ++l) {
        const int64_t at = q * kLanes + l;
        int64_t hits = 0;
        for (int64_t s = 0; s < scene_.spheres; ++s) {
          const double* sv = &shape_value_[4 * s];
          const double* sr = &shape_rate_[4 * s];
          const double pt[3] = {x[at], y[at], z[at]};
          const double dist = sphere_distance(pt, sv, sv[3], 0.0, n);
          hits += resolve_contact(x[at], y[at], z[at], vx[at], vy[at], vz[at], dist, n, sr);
        }
        for (int64_t s = 0; s < scene_.capsules; ++s) {
          const int64_t base = 4 * scene_.spheres + 7 * s;
          const double* cv = &shape_value_[base];
          const double* cr = &shape_rate_[base];
          const double pt[3] = {x[at], y[at], z[at]};
          double u = 0.0;
          const double dist = capsule_distance(pt, cv, cv + 3, cv[6], 0.0, n, u);
          const double vs[3] = {cr[0] + u * (cr[3] - cr[0]), cr[1] + u * (cr[4] - cr[1]),
                                cr[2] + u * (cr[5] - cr[2])};
          hits += resolve_contact(x[at], y[at], z[at], vx[at], vy[at], vz[at], dist, n, vs);
        }
        if (l < b_.count()) contacts += hits;
      }
    return contacts;
  }

  // One step from t (the kinematic masses of X, V already at t).
  void rk4_step(double t, double h, LaneRows& X, LaneRows& V) {
    double* x[3] = {X.x(), X.y(), X.z()};
    double* v[3] = {V.x(), V.y(), V.z()};
    double* xs[3] = {xs_.x(), xs_.y(), xs_.z()};
    double* vs[3] = {vs_.x(), vs_.y(), vs_.z()};
    double* f[3] = {f_.x(), f_.y(), f_.z()};
    double* sx[3] = {sumx_.x(), sumx_.y(), sumx_.z()};
    double* sv[3] = {sumv_.x(), sumv_.y(), sumv_.z()};
    const LaneSpringKernel springs = lane_spring_kernel();
    springs(b_, p_, x[0], x[1], x[2], f[0], f[1], f[2]);  // k1
    lane_stage(b_, p_, f, v, x, v, xs, vs, sx, sv, 0.5 * h, Stage::first);
    set_kinematic(t + 0.5 * h, xs_, vs_);
    springs(b_, p_, xs[0], xs[1], xs[2], f[0], f[1], f[2]);  // k2
    lane_stage(b_, p_, f, vs, x, v, xs, vs, sx, sv, 0.5 * h, Stage::middle);
    set_kinematic(t + 0.5 * h, xs_, vs_);
    springs(b_, p_, xs[0], xs[1], xs[2], f[0], f[1], f[2]);  // k3
    lane_stage(b_, p_, f, vs, x, v, xs, vs, sx, sv, h, Stage::middle);
    set_kinematic(t + h, xs_, vs_);
    springs(b_, p_, xs[0], xs[1], xs[2], f[0], f[1], f[2]);  // k4
    lane_stage(b_, p_, f, vs, x, v, xs, vs, sx, sv, h / 6.0, Stage::last);
    set_kinematic(t + h, X, V);
  }

  Stats advance(double t0, double t1, double dt, LaneRows& X, LaneRows& V) {
    Stats st;
    if (!(t1 > t0)) return st;
    const int64_t steps = std::max<int64_t>(1, static_cast<int64_t>(std::ceil((t1 - t0) / dt - 1e-9)));
    const double h = (t1 - t0) / static_cast<double>(steps);
    for (int64_t k = 0; k < steps; ++k) {
      const double t = t0 + h * static_cast<double>(k);
      const double t_next = (k + 1 == steps) ? t1 : t0 + h * static_cast<double>(k + 1);
      set_kinematic(t, X, V);
      rk4_step(t, t_next - t, X, V);
      st.contacts += collide(t_next, X, V);
    }
    st.steps = steps;
    return st;
  }

 private:
  const LaneBatch& b_;
  const Params& p_;
  const Scene& scene_;
  LaneRows xs_, vs_, f_, sumx_, sumv_;
  std::vector<double> shape_value_, shape_rate_;
};

}  // namespace celhair::sim
