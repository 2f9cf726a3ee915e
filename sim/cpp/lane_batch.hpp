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
// The arithmetic per spring and per mass, and the order of the force additions, are those of
// eq27_forces (mass_spring.hpp), so a batched component gets bitwise the same forces.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "sim/cpp/integrators.hpp"

namespace celhair::sim {

constexpr int64_t kLanes = 8;

struct LaneBatch {
  std::vector<int64_t> members;  // component indices, one per used lane
  int64_t n = 0;  // masses per component
  std::vector<int32_t> si, sj;  // spring ends, shared by every lane
  std::vector<double> k, rest;  // [s * kLanes + l]
  std::vector<double> mass, inv_mass;  // [q * kLanes + l]
  std::vector<int32_t> kin;  // [q * kLanes + l]: root-track channel of a kinematic mass, or -1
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
  b.k.resize(S * kLanes), b.rest.resize(S * kLanes);
  b.mass.resize(b.n * kLanes), b.inv_mass.resize(b.n * kLanes), b.kin.resize(b.n * kLanes);
  for (int64_t l = 0; l < kLanes; ++l) {
    const Component& c = comps[members[l < b.count() ? l : 0]];
    for (int64_t s = 0; s < S; ++s) b.k[s * kLanes + l] = c.k[s], b.rest[s * kLanes + l] = c.rest[s];
    for (int64_t q = 0; q < b.n; ++q) {
      b.mass[q * kLanes + l] = c.mass[q];
      b.inv_mass[q * kLanes + l] = c.inv_mass[q];
      b.kin[q * kLanes + l] = c.kin[q];
    }
  }
  for (int64_t q = 0; q < b.n; ++q) {
    if (c0.kin[q] >= 0) b.kin_masses.push_back(static_cast<int32_t>(q));
    else if (c0.main[q]) b.main_free.push_back(static_cast<int32_t>(q));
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
#pragma GCC diagnostic pop

// Eq. 27 on every lane, scaled by the inverse masses when `accelerate` (f / m, zero for the
// kinematic masses). x.. v.. f.. are the lane-interleaved rows (n * kLanes each).
CELHAIR_SIMD_CLONES
inline void lane_forces(const LaneBatch& b, const Params& p, const double* __restrict x, const double* __restrict y,
                        const double* __restrict z, const double* __restrict vx, const double* __restrict vy,
                        const double* __restrict vz, double* __restrict fx, double* __restrict fy,
                        double* __restrict fz, bool accelerate) {
  const int64_t m = b.n * kLanes;
  const double* __restrict mass = b.mass.data();
  for (int64_t q = 0; q < m; ++q) fx[q] = mass[q] * p.g[0], fy[q] = mass[q] * p.g[1], fz[q] = mass[q] * p.g[2];
  const int64_t S = b.springs();
  const int32_t* si = b.si.data();
  const int32_t* sj = b.sj.data();
  const double* __restrict k = b.k.data();
  const double* __restrict rest = b.rest.data();
  for (int64_t s = 0; s < S; ++s) {
    const int64_t i = int64_t(si[s]) * kLanes, j = int64_t(sj[s]) * kLanes;
    double tx[kLanes], ty[kLanes], tz[kLanes];
    for (int64_t l = 0; l < kLanes; ++l) {
      const double dx = x[j + l] - x[i + l], dy = y[j + l] - y[i + l], dz = z[j + l] - z[i + l];
      const double len = std::sqrt(dx * dx + dy * dy + dz * dz);
      const double coef = k[s * kLanes + l] * (len - rest[s * kLanes + l]) / std::max(len, 1e-150);
      tx[l] = coef * dx, ty[l] = coef * dy, tz[l] = coef * dz;
    }
    // Whole-block additions (the compiler cannot tell that i != j keeps the blocks apart).
    const LaneVec vtx = load_lanes(tx), vty = load_lanes(ty), vtz = load_lanes(tz);
    store_lanes(fx + i, load_lanes(fx + i) + vtx), store_lanes(fy + i, load_lanes(fy + i) + vty);
    store_lanes(fz + i, load_lanes(fz + i) + vtz);
    store_lanes(fx + j, load_lanes(fx + j) - vtx), store_lanes(fy + j, load_lanes(fy + j) - vty);
    store_lanes(fz + j, load_lanes(fz + j) - vtz);
  }
  const double eps2 = p.force_epsilon * p.force_epsilon;
  const double c = p.damping;
  const double* __restrict inv = b.inv_mass.data();
  for (int64_t q = 0; q < m; ++q) {
    const bool small = fx[q] * fx[q] + fy[q] * fy[q] + fz[q] * fz[q] < eps2;
    const double scale = accelerate ? inv[q] : 1.0;
    fx[q] = ((small ? 0.0 : fx[q]) - c * vx[q]) * scale;
    fy[q] = ((small ? 0.0 : fy[q]) - c * vy[q]) * scale;
    fz[q] = ((small ? 0.0 : fz[q]) - c * vz[q]) * scale;
  }
}

// Classical RK4 (the paper's integrator) over a lane batch; see ComponentStepper::rk4_step.
class LaneStepper {
 public:
  LaneStepper(const LaneBatch& b, const Params& p, const Scene& scene) : b_(b), p_(p), scene_(scene) {
    for (Rows* r : {&x0_, &v0_, &xs_, &vs_, &acc_, &sumx_, &sumv_}) r->resize(b.n * kLanes);
    if (scene.colliders) {
      shape_value_.resize(scene.colliders->D);
      shape_rate_.resize(scene.colliders->D);
    }
  }

  void set_kinematic(double t, Rows& X, Rows& V) const {
    if (!scene_.roots || scene_.roots->empty() || b_.kin_masses.empty()) return;
    const Track::Seg seg = scene_.roots->locate(t);
    for (int32_t q : b_.kin_masses)
      for (int64_t l = 0; l < kLanes; ++l) {
        const int64_t at = q * kLanes + l;
        const int64_t ch = 3 * static_cast<int64_t>(b_.kin[at]);
        for (int d = 0; d < 3; ++d) scene_.roots->eval(seg, ch + d, X.row(d)[at], V.row(d)[at]);
      }
  }

  void accelerations(Rows& X, Rows& V, Rows& A) {
    lane_forces(b_, p_, X.x(), X.y(), X.z(), V.x(), V.y(), V.z(), A.x(), A.y(), A.z(), true);
  }

  // Contacts of the used lanes (padding lanes are moved too but not counted).
  int64_t collide(double t, Rows& X, Rows& V) {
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
          const double vs[3] = {cr[0] + u * (cr[3] - cr[0]), cr[1] + u * (cr[4] - cr[1]), cr[2] + u * (cr[5] - cr[2])};
          hits += resolve_contact(x[at], y[at], z[at], vx[at], vy[at], vz[at], dist, n, vs);
        }
        if (l < b_.count()) contacts += hits;
      }
    return contacts;
  }

  void rk4_step(double t, double h, Rows& X, Rows& V) {
    const int64_t m = 3 * b_.n * kLanes;
    x0_.a = X.a;
    v0_.a = V.a;
    vs_.a = V.a;
    const double* x0 = x0_.a.data();
    const double* v0 = v0_.a.data();
    accelerations(X, V, acc_);  // k1 (the kinematic masses already sit at time t)
    ComponentStepper::stage(m, h, 0.5, x0, v0, xs_.a.data(), vs_.a.data(), acc_.a.data(), sumx_.a.data(),
                            sumv_.a.data(), true);
    set_kinematic(t + 0.5 * h, xs_, vs_);
    accelerations(xs_, vs_, acc_);  // k2
    ComponentStepper::stage(m, h, 0.5, x0, v0, xs_.a.data(), vs_.a.data(), acc_.a.data(), sumx_.a.data(),
                            sumv_.a.data(), false);
    set_kinematic(t + 0.5 * h, xs_, vs_);
    accelerations(xs_, vs_, acc_);  // k3
    ComponentStepper::stage(m, h, 1.0, x0, v0, xs_.a.data(), vs_.a.data(), acc_.a.data(), sumx_.a.data(),
                            sumv_.a.data(), false);
    set_kinematic(t + h, xs_, vs_);
    accelerations(xs_, vs_, acc_);  // k4
    const double w = h / 6.0;
    double* __restrict xo = X.a.data();
    double* __restrict vo = V.a.data();
    const double* __restrict sx = sumx_.a.data();
    const double* __restrict sv = sumv_.a.data();
    const double* __restrict v4 = vs_.a.data();
    const double* __restrict a4 = acc_.a.data();
    for (int64_t q = 0; q < m; ++q) {
      xo[q] = x0[q] + w * (sx[q] + v4[q]);
      vo[q] = v0[q] + w * (sv[q] + a4[q]);
    }
    set_kinematic(t + h, X, V);
  }

  Stats advance(double t0, double t1, double dt, Rows& X, Rows& V) {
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
  Rows x0_, v0_, xs_, vs_, acc_, sumx_, sumv_;
  std::vector<double> shape_value_, shape_rate_;
};

}  // namespace celhair::sim
