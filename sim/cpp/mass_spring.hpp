// The mass-spring hair model of the paper's section 8.1 (eq. 27), structure of arrays.
//
// A system is a set of independent components (one per skeleton, or one per prim when wisp
// springs join its skeletons). Each component keeps its own contiguous copy of its masses and
// springs with component-local indices, so a component's whole frame of substeps runs in one
// thread on data that stays in cache. Positions and velocities travel as (3, P) arrays: one row
// per coordinate (x row, y row, z row).
//
// Force on mass p (eq. 27), SI units:
//   f_p = sum_s k_s (l_s - l_s,natural) d_s,p + m_p g - c v_p
// where d_s,p is the unit vector from p to the other end of spring s. As in the paper, a
// spring-plus-gravity force smaller than `force_epsilon` (N) is treated as zero, so the tiny
// residual of the rest-length balance (eq. 28) does not make a still head's hair creep.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace celhair::sim {

struct Component {
  int64_t m0 = 0;                      // first global mass index
  int64_t n = 0;                       // masses
  std::vector<int32_t> si, sj;         // spring ends, component-local
  std::vector<double> k, rest;         // N/m, m
  std::vector<double> mass, inv_mass;  // kg, 1/kg
  std::vector<int32_t> kin;   // root-track channel of a kinematic mass (3 channels from 3*kin), or -1
  std::vector<uint8_t> main;  // 1 for a node's main mass (the visible skeleton)
};

struct Params {
  double g[3] = {0.0, 0.0, -9.80665};  // m/s^2
  double damping = 0.0;                // c_damp, kg/s (N s/m)
  double force_epsilon = 0.0;          // N; spring + gravity forces below this are zero
};

// Where the CPU has AVX-512 or AVX2 the hot loops run in a build for it, picked at load time (GCC's
// target_clones); elsewhere in the baseline build. Same arithmetic either way.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define CELHAIR_SIMD_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define CELHAIR_SIMD_CLONES
#endif

// Per-spring force on end i (toward j when stretched): written branch-free so the loop
// vectorises (gathered loads, packed sqrt and divide).
CELHAIR_SIMD_CLONES
inline void spring_forces(int64_t S, const int32_t* __restrict si, const int32_t* __restrict sj,
                          const double* __restrict k, const double* __restrict rest,
                          const double* __restrict x, const double* __restrict y, const double* __restrict z,
                          double* __restrict sx, double* __restrict sy, double* __restrict sz) {
  for (int64_t s = 0; s < S; ++s) {
    const int32_t i = si[s], j = sj[s];
    const double dx = x[j] - x[i], dy = y[j] - y[i], dz = z[j] - z[i];
    const double l = std::sqrt(dx * dx + dy * dy + dz * dz);
    // l = 0 gives dx = dy = dz = 0 and a finite coef, so no force
    const double coef = k[s] * (l - rest[s]) / std::max(l, 1e-150);
    sx[s] = coef * dx;
    sy[s] = coef * dy;
    sz[s] = coef * dz;
  }
}

// Eq. 27 for every mass of the component; `scratch` holds 3 S doubles (per-spring forces).
// One thread owns a component, so the springs' forces are added straight into both ends.
inline void eq27_forces(const Component& c, const Params& p, const double* x, const double* y,
                        const double* z, const double* vx, const double* vy, const double* vz, double* fx,
                        double* fy, double* fz, double* scratch) {
  for (int64_t q = 0; q < c.n; ++q) {
    const double m = c.mass[q];
    fx[q] = m * p.g[0], fy[q] = m * p.g[1], fz[q] = m * p.g[2];
  }
  const int64_t S = static_cast<int64_t>(c.k.size());
  double* sx = scratch;
  double* sy = scratch + S;
  double* sz = scratch + 2 * S;
  spring_forces(S, c.si.data(), c.sj.data(), c.k.data(), c.rest.data(), x, y, z, sx, sy, sz);
  const int32_t* si = c.si.data();
  const int32_t* sj = c.sj.data();
  for (int64_t s = 0; s < S; ++s) {
    const int32_t i = si[s], j = sj[s];
    fx[i] += sx[s], fy[i] += sy[s], fz[i] += sz[s];
    fx[j] -= sx[s], fy[j] -= sy[s], fz[j] -= sz[s];
  }
  const double eps2 = p.force_epsilon * p.force_epsilon;
  for (int64_t q = 0; q < c.n; ++q) {
    if (fx[q] * fx[q] + fy[q] * fy[q] + fz[q] * fz[q] < eps2) fx[q] = fy[q] = fz[q] = 0.0;
    fx[q] -= p.damping * vx[q];
    fy[q] -= p.damping * vy[q];
    fz[q] -= p.damping * vz[q];
  }
}

// Kinetic, gravitational and spring energy of the component (J).
inline void component_energy(const Component& c, const Params& p, const double* x, const double* y,
                             const double* z, const double* vx, const double* vy, const double* vz,
                             double out[3]) {
  double kinetic = 0.0, gravity = 0.0, spring = 0.0;
  for (int64_t q = 0; q < c.n; ++q) {
    kinetic += 0.5 * c.mass[q] * (vx[q] * vx[q] + vy[q] * vy[q] + vz[q] * vz[q]);
    gravity -= c.mass[q] * (p.g[0] * x[q] + p.g[1] * y[q] + p.g[2] * z[q]);
  }
  const int64_t S = static_cast<int64_t>(c.k.size());
  for (int64_t s = 0; s < S; ++s) {
    const int32_t i = c.si[s], j = c.sj[s];
    const double dx = x[j] - x[i], dy = y[j] - y[i], dz = z[j] - z[i];
    const double stretch = std::sqrt(dx * dx + dy * dy + dz * dz) - c.rest[s];
    spring += 0.5 * c.k[s] * stretch * stretch;
  }
  out[0] += kinetic;
  out[1] += gravity;
  out[2] += spring;
}

}  // namespace celhair::sim
