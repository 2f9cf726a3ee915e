// Time integrators for one component of the mass-spring system.
//
// rk4: the paper's classical 4th-order Runge-Kutta (section 8.1), explicit, dt = 1e-4 s in paper
//   mode. Kinematic (rooted) masses take the root track's position and velocity at every stage.
// implicit Euler: one linearised backward-Euler step per substep (Baraff & Witkin 1998),
//   (M + h c I - h^2 K) dv = h (f + h K v), solved by Jacobi-preconditioned conjugate gradients,
//   with the kinematic masses' dv prescribed (filtered CG). K is the spring Jacobian with the
//   transverse term clamped at zero under compression, so the matrix stays positive definite and
//   the step is stable at frame-rate substeps. An equilibrium (f = 0, v = 0) is a fixed point,
//   so a balanced groom stays still exactly as under RK4.
// bdf2 (the default): the same linearised implicit step with the second-order backward
//   differentiation formula, x' = (4x - x_prev)/3 + (2h/3) v', which damps the slow swinging
//   far less than backward Euler. It needs the state one substep back: the first substep of a
//   run (or one after forget_history / a change of step length) is a backward-Euler step.
// Both implicit integrators stop CG at the caller's relative tolerance or iteration cap
// (celhair:dynamics:cgTolerance, cgMaxIterations).
//
// After each substep every free main mass found inside a collider is moved onto its surface and
// its velocity into it removed (colliders.hpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "sim/cpp/colliders.hpp"
#include "sim/cpp/mass_spring.hpp"
#include "sim/cpp/track.hpp"

namespace celhair::sim {

enum class Method : int { rk4 = 0, implicit_euler = 1, bdf2 = 2 };

struct Scene {
  const Track* roots = nullptr;
  const Track* colliders = nullptr;  // channels: spheres (4 each) then capsules (7 each)
  int64_t spheres = 0, capsules = 0;
};

struct Stats {
  int64_t steps = 0;
  int64_t cg_iterations = 0;
  int64_t cg_max_iterations = 0;
  int64_t contacts = 0;
};

// Coordinates of n masses as three rows.
struct Rows {
  std::vector<double> a;
  int64_t n = 0;
  void resize(int64_t count) {
    n = count;
    a.assign(3 * count, 0.0);
  }
  double* x() { return a.data(); }
  double* y() { return a.data() + n; }
  double* z() { return a.data() + 2 * n; }
  double* row(int c) { return a.data() + c * n; }
};

class ComponentStepper {
 public:
  ComponentStepper(const Component& c, const Params& p, const Scene& scene) : c_(c), p_(p), scene_(scene) {
    const int64_t n = c.n, S = static_cast<int64_t>(c.k.size());
    for (Rows* r : {&x0_, &v0_, &xs_, &vs_, &acc_, &sumx_, &sumv_, &f_}) r->resize(n);
    for (Rows* r : {&rhs_, &res_, &dir_p_, &ap_, &sol_, &pre_, &prescribed_, &xhat_}) r->resize(n);
    dir_.resize(S);
    scratch_.resize(S);
    ja_.assign(S, 0.0);
    jd_.assign(S, 0.0);
    for (int64_t q = 0; q < n; ++q) {
      if (c.kin[q] >= 0)
        kin_.push_back(static_cast<int32_t>(q));
      else if (c.main[q])
        main_free_.push_back(static_cast<int32_t>(q));
    }
    if (scene.colliders) {
      shape_value_.resize(scene.colliders->D);
      shape_rate_.resize(scene.colliders->D);
    }
  }

  // Positions/velocities of the kinematic masses at time t.
  void set_kinematic(double t, double* x[3], double* v[3]) const {
    if (!scene_.roots || scene_.roots->empty() || kin_.empty()) return;
    const Track::Seg seg = scene_.roots->locate(t);
    for (int32_t q : kin_) {
      const int64_t ch = 3 * static_cast<int64_t>(c_.kin[q]);
      for (int d = 0; d < 3; ++d) scene_.roots->eval(seg, ch + d, x[d][q], v[d][q]);
    }
  }

  // Accelerations f / m (zero for kinematic masses, whose inverse mass is zero).
  void accelerations(double* x[3], double* v[3], double* a[3]) {
    eq27_forces(c_, p_, x[0], x[1], x[2], v[0], v[1], v[2], a[0], a[1], a[2], scratch_.a.data());
    const double* __restrict inv = c_.inv_mass.data();
    for (int d = 0; d < 3; ++d) {
      double* __restrict ad = a[d];
      for (int64_t q = 0; q < c_.n; ++q) ad[q] *= inv[q];
    }
  }

  int64_t collide(double t, double* x[3], double* v[3]) {
    if (!scene_.colliders || scene_.colliders->empty() || main_free_.empty()) return 0;
    const Track& tr = *scene_.colliders;
    const Track::Seg seg = tr.locate(t);
    for (int64_t ch = 0; ch < tr.D; ++ch) tr.eval(seg, ch, shape_value_[ch], shape_rate_[ch]);
    int64_t contacts = 0;
    double n[3];
    for (int32_t q : main_free_) {
      for (int64_t s = 0; s < scene_.spheres; ++s) {
        const double* sv = &shape_value_[4 * s];
        const double* sr = &shape_rate_[4 * s];
        const double p[3] = {x[0][q], x[1][q], x[2][q]};
        const double dist = sphere_distance(p, sv, sv[3], 0.0, n);
        contacts += resolve_contact(x[0][q], x[1][q], x[2][q], v[0][q], v[1][q], v[2][q], dist, n, sr);
      }
      for (int64_t s = 0; s < scene_.capsules; ++s) {
        const int64_t base = 4 * scene_.spheres + 7 * s;
        const double* cv = &shape_value_[base];
        const double* cr = &shape_rate_[base];
        const double p[3] = {x[0][q], x[1][q], x[2][q]};
        double u = 0.0;
        const double dist = capsule_distance(p, cv, cv + 3, cv[6], 0.0, n, u);
        const double vs[3] = {cr[0] + u * (cr[3] - cr[0]), cr[1] + u * (cr[4] - cr[1]),
                              cr[2] + u * (cr[5] - cr[2])};
        contacts += resolve_contact(x[0][q], x[1][q], x[2][q], v[0][q], v[1][q], v[2][q], dist, n, vs);
      }
    }
    return contacts;
  }

  // The RK4 stage updates run over the flat 3n arrays (rows x, y, z back to back).
  static void stage(int64_t m, double h, double weight, const double* __restrict x0,
                    const double* __restrict v0, double* __restrict xs, double* __restrict vs,
                    const double* __restrict a, double* __restrict sx, double* __restrict sv, bool first) {
    for (int64_t q = 0; q < m; ++q) {
      const double vq = vs[q];
      sx[q] = first ? vq : sx[q] + 2.0 * vq;
      sv[q] = first ? a[q] : sv[q] + 2.0 * a[q];
      xs[q] = x0[q] + weight * h * vq;
      vs[q] = v0[q] + weight * h * a[q];
    }
  }

  void rk4_step(double t, double h, Rows& X, Rows& V) {
    const int64_t m = 3 * c_.n;
    double* x[3] = {X.x(), X.y(), X.z()};
    double* v[3] = {V.x(), V.y(), V.z()};
    double* xs[3] = {xs_.x(), xs_.y(), xs_.z()};
    double* vs[3] = {vs_.x(), vs_.y(), vs_.z()};
    double* a[3] = {acc_.x(), acc_.y(), acc_.z()};
    x0_.a = X.a;
    v0_.a = V.a;
    vs_.a = V.a;
    const double* x0 = x0_.a.data();
    const double* v0 = v0_.a.data();
    accelerations(x, v, a);  // k1 (the kinematic masses already sit at time t)
    stage(m, h, 0.5, x0, v0, xs_.a.data(), vs_.a.data(), acc_.a.data(), sumx_.a.data(), sumv_.a.data(), true);
    set_kinematic(t + 0.5 * h, xs, vs);
    accelerations(xs, vs, a);  // k2
    stage(m, h, 0.5, x0, v0, xs_.a.data(), vs_.a.data(), acc_.a.data(), sumx_.a.data(), sumv_.a.data(),
          false);
    set_kinematic(t + 0.5 * h, xs, vs);
    accelerations(xs, vs, a);  // k3
    stage(m, h, 1.0, x0, v0, xs_.a.data(), vs_.a.data(), acc_.a.data(), sumx_.a.data(), sumv_.a.data(),
          false);
    set_kinematic(t + h, xs, vs);
    accelerations(xs, vs, a);  // k4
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
    set_kinematic(t + h, x, v);
  }

  // ---- implicit Euler -----------------------------------------------------------------------

  // Per spring: unit direction and the two coefficients of its PSD Jacobian block
  // J = ja I + jd d d^T, from the current positions.
  void spring_jacobians(double* x[3]) {
    const int64_t S = static_cast<int64_t>(c_.k.size());
    for (int64_t s = 0; s < S; ++s) {
      const int32_t i = c_.si[s], j = c_.sj[s];
      const double dx = x[0][j] - x[0][i], dy = x[1][j] - x[1][i], dz = x[2][j] - x[2][i];
      const double l = std::sqrt(dx * dx + dy * dy + dz * dz);
      if (l > 0.0) {
        dir_.x()[s] = dx / l, dir_.y()[s] = dy / l, dir_.z()[s] = dz / l;
        const double transverse = std::max(0.0, 1.0 - c_.rest[s] / l);
        ja_[s] = c_.k[s] * transverse;
        jd_[s] = c_.k[s] * (1.0 - transverse);
      } else {
        dir_.x()[s] = dir_.y()[s] = dir_.z()[s] = 0.0;
        ja_[s] = c_.k[s];
      }
    }
  }

  // out_q = sum over springs of J_s (y_q - y_other): the stiffness operator -K applied to y.
  void stiffness_apply(double* y[3], double* out[3]) {
    const int64_t S = static_cast<int64_t>(c_.k.size());
    const double* d0 = dir_.x();
    const double* d1 = dir_.y();
    const double* d2 = dir_.z();
    for (int d = 0; d < 3; ++d) std::fill(out[d], out[d] + c_.n, 0.0);
    for (int64_t s = 0; s < S; ++s) {
      const int32_t i = c_.si[s], j = c_.sj[s];
      const double ex = y[0][i] - y[0][j], ey = y[1][i] - y[1][j], ez = y[2][i] - y[2][j];
      const double proj = jd_[s] * (d0[s] * ex + d1[s] * ey + d2[s] * ez);
      const double tx = ja_[s] * ex + proj * d0[s];
      const double ty = ja_[s] * ey + proj * d1[s];
      const double tz = ja_[s] * ez + proj * d2[s];
      out[0][i] += tx, out[1][i] += ty, out[2][i] += tz;
      out[0][j] -= tx, out[1][j] -= ty, out[2][j] -= tz;
    }
  }

  // A y = (m + h c) y + h^2 (-K) y, with the kinematic rows zeroed (filtered CG).
  void system_apply(double h, double* y[3], double* out[3]) {
    stiffness_apply(y, out);
    const double h2 = h * h;
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < c_.n; ++q)
        out[d][q] = c_.inv_mass[q] == 0.0 ? 0.0 : (c_.mass[q] + h * p_.damping) * y[d][q] + h2 * out[d][q];
  }

  // A y on the free rows without filtering the input (kinematic entries of y act through springs).
  void system_apply_full(double h, double* y[3], double* out[3]) {
    stiffness_apply(y, out);
    const double h2 = h * h;
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < c_.n; ++q) out[d][q] = (c_.mass[q] + h * p_.damping) * y[d][q] + h2 * out[d][q];
  }

  // One step of backward Euler (xp == nullptr) or of BDF2 from the previous state (xp, vp) one
  // step of the same length back. With beta = h (Euler) or 2h/3 (BDF2), x^ = x or (4x - xp)/3,
  // v^ = v or (4v - vp)/3:  x' = x^ + beta v',  M v' = M v^ + beta f(x', v'), linearised at (x, v):
  //   (M + beta c + beta^2 (-K)) dv = M (v^ - v) + beta f - beta (-K) (x^ - x + beta v).
  int64_t implicit_step(double t, double h, Rows& X, Rows& V, double cg_tol, int64_t cg_max,
                        const Rows* xp = nullptr, const Rows* vp = nullptr) {
    const int64_t n = c_.n;
    const int64_t S = static_cast<int64_t>(c_.k.size());
    double* x[3] = {X.x(), X.y(), X.z()};
    double* v[3] = {V.x(), V.y(), V.z()};
    double* f[3] = {f_.x(), f_.y(), f_.z()};
    double* b[3] = {rhs_.x(), rhs_.y(), rhs_.z()};
    double* r[3] = {res_.x(), res_.y(), res_.z()};
    double* pd[3] = {dir_p_.x(), dir_p_.y(), dir_p_.z()};
    double* ap[3] = {ap_.x(), ap_.y(), ap_.z()};
    double* y[3] = {sol_.x(), sol_.y(), sol_.z()};
    double* pre[3] = {pre_.x(), pre_.y(), pre_.z()};
    double* z[3] = {prescribed_.x(), prescribed_.y(), prescribed_.z()};
    const double t_end = t + h;
    const bool bdf2 = xp != nullptr && vp != nullptr;
    if (bdf2) h = 2.0 * h / 3.0;  // from here on h is beta
    const double h2 = h * h;
    double* xh[3] = {xhat_.x(), xhat_.y(), xhat_.z()};
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < n; ++q) xh[d][q] = bdf2 ? (4.0 * x[d][q] - xp->a[d * n + q]) / 3.0 : x[d][q];

    eq27_forces(c_, p_, x[0], x[1], x[2], v[0], v[1], v[2], f[0], f[1], f[2], scratch_.a.data());
    spring_jacobians(x);
    // b = M (v^ - v) + h f - h (-K) (x^ - x + h v)
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < n; ++q) ap[d][q] = xh[d][q] - x[d][q] + h * v[d][q];
    stiffness_apply(ap, b);
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < n; ++q) {
        const double dvhat = bdf2 ? (v[d][q] - vp->a[d * n + q]) / 3.0 : 0.0;  // v^ - v
        b[d][q] = c_.mass[q] * dvhat + h * f[d][q] - h * b[d][q];
      }
    // Prescribed velocity change of the kinematic masses: land exactly on the track at t + h.
    std::fill(prescribed_.a.begin(), prescribed_.a.end(), 0.0);
    if (scene_.roots && !scene_.roots->empty() && !kin_.empty()) {
      const Track::Seg seg = scene_.roots->locate(t_end);
      for (int32_t q : kin_) {
        const int64_t ch = 3 * static_cast<int64_t>(c_.kin[q]);
        for (int d = 0; d < 3; ++d) {
          double target, rate;
          scene_.roots->eval(seg, ch + d, target, rate);
          z[d][q] = (target - xh[d][q]) / h - v[d][q];
        }
      }
    }
    // r = b - A (z + y0) on the free rows; the rows of kinematic masses are not solved for.
    // y0, the previous substep's solution, is a good first guess: dv changes smoothly.
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < n; ++q) ap[d][q] = z[d][q] + (c_.inv_mass[q] != 0.0 ? y[d][q] : 0.0);
    system_apply_full(h, ap, r);
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < n; ++q) {
        const bool free = c_.inv_mass[q] != 0.0;
        r[d][q] = free ? b[d][q] - r[d][q] : 0.0;
        if (!free) y[d][q] = 0.0;
      }
    // Jacobi preconditioner: the diagonal of A.
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < n; ++q) pre[d][q] = c_.mass[q] + h * p_.damping;
    for (int64_t s = 0; s < S; ++s) {
      const double dd[3] = {dir_.x()[s], dir_.y()[s], dir_.z()[s]};
      for (int d = 0; d < 3; ++d) {
        const double diag = h2 * (ja_[s] + jd_[s] * dd[d] * dd[d]);
        pre[d][c_.si[s]] += diag;
        pre[d][c_.sj[s]] += diag;
      }
    }
    auto dot = [&](double* a[3], double* bb[3]) {
      double acc = 0.0;
      for (int d = 0; d < 3; ++d)
        for (int64_t q = 0; q < n; ++q) acc += a[d][q] * bb[d][q];
      return acc;
    };
    // Preconditioned residual into pd, then CG.
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < n; ++q) pd[d][q] = r[d][q] / pre[d][q];
    double rz = dot(r, pd);
    double bnorm = 0.0;
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < n; ++q)
        if (c_.inv_mass[q] != 0.0) bnorm += b[d][q] * b[d][q];
    const double stop = cg_tol * std::sqrt(bnorm);
    int64_t it = 0;
    if (std::sqrt(dot(r, r)) > stop && stop > 1e-300) {
      for (; it < cg_max; ++it) {
        system_apply(h, pd, ap);
        const double pap = dot(pd, ap);
        if (!(pap > 0.0)) break;
        const double alpha = rz / pap;
        for (int d = 0; d < 3; ++d)
          for (int64_t q = 0; q < n; ++q) {
            y[d][q] += alpha * pd[d][q];
            r[d][q] -= alpha * ap[d][q];
          }
        if (std::sqrt(dot(r, r)) <= stop) {
          ++it;
          break;
        }
        // new preconditioned residual, reusing ap as its storage
        for (int d = 0; d < 3; ++d)
          for (int64_t q = 0; q < n; ++q) ap[d][q] = r[d][q] / pre[d][q];
        const double rz_new = dot(r, ap);
        const double beta = rz_new / rz;
        rz = rz_new;
        for (int d = 0; d < 3; ++d)
          for (int64_t q = 0; q < n; ++q) pd[d][q] = ap[d][q] + beta * pd[d][q];
      }
    }
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < n; ++q) {
        v[d][q] += y[d][q] + z[d][q];
        x[d][q] = xh[d][q] + h * v[d][q];
      }
    // Kinematic masses: exactly on the track, with its velocity.
    set_kinematic(t_end, x, v);
    return it;
  }

  // The state one BDF2 step back, carried from one advance() call (frame) to the next.
  struct History {
    Rows x, v;
    double h = 0.0, t_end = 0.0;
    bool valid = false;
  };

  Stats advance(double t0, double t1, double dt, Method method, double cg_tol, int64_t cg_max, Rows& X,
                Rows& V, History* history = nullptr) {
    Stats st;
    if (!(t1 > t0)) return st;
    const int64_t steps = std::max<int64_t>(1, static_cast<int64_t>(std::ceil((t1 - t0) / dt - 1e-9)));
    const double h = (t1 - t0) / static_cast<double>(steps);
    double* x[3] = {X.x(), X.y(), X.z()};
    double* v[3] = {V.x(), V.y(), V.z()};
    for (int64_t k = 0; k < steps; ++k) {
      const double t = t0 + h * static_cast<double>(k);
      const double t_next = (k + 1 == steps) ? t1 : t0 + h * static_cast<double>(k + 1);
      if (method == Method::rk4) {
        set_kinematic(t, x, v);
        rk4_step(t, t_next - t, X, V);
      } else if (method == Method::bdf2 && history) {
        const double hk = t_next - t;
        const bool continues = history->valid && std::abs(history->h - hk) <= 1e-9 * hk &&
                               std::abs(history->t_end - t) <= 1e-9 * std::max(1.0, std::abs(t));
        saved_x_.a = X.a, saved_v_.a = V.a;
        const int64_t it = continues ? implicit_step(t, hk, X, V, cg_tol, cg_max, &history->x, &history->v)
                                     : implicit_step(t, hk, X, V, cg_tol, cg_max);
        history->x.a.swap(saved_x_.a), history->v.a.swap(saved_v_.a);
        history->x.n = history->v.n = c_.n;
        history->h = hk, history->t_end = t_next, history->valid = true;
        st.cg_iterations += it;
        st.cg_max_iterations = std::max(st.cg_max_iterations, it);
      } else {
        const int64_t it = implicit_step(t, t_next - t, X, V, cg_tol, cg_max);
        st.cg_iterations += it;
        st.cg_max_iterations = std::max(st.cg_max_iterations, it);
      }
      st.contacts += collide(t_next, x, v);
    }
    st.steps = steps;
    return st;
  }

 private:
  const Component& c_;
  const Params& p_;
  const Scene& scene_;
  std::vector<int32_t> kin_, main_free_;
  Rows x0_, v0_, xs_, vs_, acc_, sumx_, sumv_, f_, saved_x_, saved_v_, scratch_;
  Rows dir_, rhs_, res_, dir_p_, ap_, sol_, pre_, prescribed_, xhat_;
  std::vector<double> ja_, jd_, shape_value_, shape_rate_;
};

}  // namespace celhair::sim
