// Sphere and capsule colliders: signed distances (as three-vrm's spring-bone colliders define
// them, an object of radius r_obj against a shape) and the projection that moves a point
// out of a shape and removes its velocity into it.
//
// Per frame a sphere is 4 values (centre xyz, radius) and a capsule 7 (end a xyz, end b xyz,
// radius), world space, metres; between frames they follow the same interpolation as the roots.
#pragma once

#include <algorithm>
#include <cmath>

namespace celhair::sim {

constexpr double kContactSkin = 1e-9;  // m

// Signed distance from a sphere (c, r) to an object at p of radius r_obj; outward unit normal in n.
inline double sphere_distance(const double p[3], const double c[3], double r, double r_obj, double n[3]) {
  double d[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
  double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  if (len > 0.0) {
    n[0] = d[0] / len, n[1] = d[1] / len, n[2] = d[2] / len;
  } else {
    n[0] = 0.0, n[1] = 0.0, n[2] = 1.0;
  }
  return len - r - r_obj;
}

// Signed distance from a capsule (segment a-b, radius r); `u` returns the segment parameter
// (0 at a, 1 at b) of the closest axis point.
inline double capsule_distance(const double p[3], const double a[3], const double b[3], double r,
                               double r_obj, double n[3], double& u) {
  const double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  const double ap[3] = {p[0] - a[0], p[1] - a[1], p[2] - a[2]};
  const double len2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
  u = len2 > 0.0 ? std::clamp((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / len2, 0.0, 1.0) : 0.0;
  const double q[3] = {a[0] + u * ab[0], a[1] + u * ab[1], a[2] + u * ab[2]};
  return sphere_distance(p, q, r, r_obj, n);
}

// Push a point that is inside (distance < 0) onto the surface, and cancel its velocity into
// the shape relative to the shape's own velocity vs. Returns whether it was inside.
inline bool resolve_contact(double& x, double& y, double& z, double& vx, double& vy, double& vz, double dist,
                            const double n[3], const double vs[3]) {
  if (!(dist < 0.0)) return false;
  const double push = kContactSkin - dist;  // lands just outside, never on the rounding edge
  x += push * n[0];
  y += push * n[1];
  z += push * n[2];
  const double vn = (vx - vs[0]) * n[0] + (vy - vs[1]) * n[1] + (vz - vs[2]) * n[2];
  if (vn < 0.0) {
    vx -= vn * n[0];
    vy -= vn * n[1];
    vz -= vn * n[2];
  }
  return true;
}

}  // namespace celhair::sim
