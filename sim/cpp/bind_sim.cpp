// Python bindings of celhair._core.sim: the mass-spring System (system.hpp) with its
// integrators, root and collider tracks, and the collider distance functions.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <array>
#include <string>
#include <vector>

#include "celhair/cpp/nb_helpers.hpp"
#include "sim/cpp/colliders.hpp"
#include "sim/cpp/ring_frames.hpp"
#include "sim/cpp/system.hpp"

namespace celhair::sim {
namespace {

using Vec = In<double, -1>;
using Table = In<double, -1, -1>;
using Points = In<double, -1, 3>;

// celhair:dynamics:rootInterpolation.
Interp interpolation(const std::string& token) {
  if (token == "linear") return Interp::linear;
  if (token == "cubicHermite") return Interp::hermite;
  throw nb::value_error(("unknown interpolation " + token + "; use linear or cubicHermite").c_str());
}

// celhair:dynamics:integrator.
Method integrator(const std::string& token) {
  if (token == "rk4") return Method::rk4;
  if (token == "implicitEuler") return Method::implicit_euler;
  if (token == "bdf2") return Method::bdf2;
  throw nb::value_error(("unknown integrator " + token + "; use rk4, implicitEuler or bdf2").c_str());
}

void check_state(const System& s, size_t columns) {
  if (static_cast<int64_t>(columns) != s.masses()) throw nb::value_error("state arrays must be (3, P)");
}

std::array<double, 3> triple(const nb::tuple& values, const char* what) {
  if (nb::len(values) != 3) throw nb::value_error((std::string(what) + " must be 3 numbers").c_str());
  return {nb::cast<double>(values[0]), nb::cast<double>(values[1]), nb::cast<double>(values[2])};
}

void new_system(System* self, Vec mass, In<int32_t, -1> kinematic, In<uint8_t, -1> main,
                In<int32_t, -1> spring_i, In<int32_t, -1> spring_j, Vec stiffness, Vec rest,
                In<int64_t, -1> components, nb::tuple gravity, double damping, double force_epsilon,
                bool lane_batches) {
  const size_t P = mass.shape(0), S = spring_i.shape(0);
  if (kinematic.shape(0) != P || main.shape(0) != P)
    throw nb::value_error("mass, kinematic and main need one entry per mass");
  if (spring_j.shape(0) != S || stiffness.shape(0) != S || rest.shape(0) != S)
    throw nb::value_error("spring arrays (i, j, k, rest) need the same length");
  const std::array<double, 3> g = triple(gravity, "gravity");
  new (self) System(static_cast<int64_t>(P), mass.data(), kinematic.data(), main.data(),
                    static_cast<int64_t>(S), spring_i.data(), spring_j.data(), stiffness.data(), rest.data(),
                    static_cast<int64_t>(components.shape(0)), components.data(), g.data(), damping,
                    force_epsilon, lane_batches);
}

void set_root_track(System& s, Vec times, Table values, const std::string& interp) {
  if (times.shape(0) != values.shape(0)) throw nb::value_error("one row of values per time is needed");
  s.set_root_track(static_cast<int64_t>(times.shape(0)), times.data(), static_cast<int64_t>(values.shape(1)),
                   values.data(), interpolation(interp));
}

void set_collider_track(System& s, Vec times, Table spheres, Table capsules, const std::string& interp) {
  const size_t F = times.shape(0);
  if (spheres.shape(0) != F || capsules.shape(0) != F)
    throw nb::value_error("collider tables need one row per time");
  s.set_collider_track(static_cast<int64_t>(F), times.data(), static_cast<int64_t>(spheres.shape(1)),
                       spheres.data(), static_cast<int64_t>(capsules.shape(1)), capsules.data(),
                       interpolation(interp));
}

nb::ndarray<nb::numpy, double> forces(const System& s, In<double, 3, -1> x, In<double, 3, -1> v) {
  check_state(s, x.shape(1)), check_state(s, v.shape(1));
  std::vector<double> out(3 * static_cast<size_t>(s.masses()));
  {
    nb::gil_scoped_release release;
    s.forces(x.data(), v.data(), out.data());
  }
  return to_numpy(std::move(out), {3, static_cast<size_t>(s.masses())});
}

nb::tuple energy(const System& s, In<double, 3, -1> x, In<double, 3, -1> v) {
  check_state(s, x.shape(1)), check_state(s, v.shape(1));
  double e[3];
  {
    nb::gil_scoped_release release;
    s.energy(x.data(), v.data(), e);
  }
  return nb::make_tuple(e[0], e[1], e[2]);
}

nb::dict advance(System& s, Out<double, 3, -1> x, Out<double, 3, -1> v, double t0, double t1, double dt,
                 const std::string& method, double cg_tolerance, int64_t cg_max_iterations, int threads) {
  check_state(s, x.shape(1)), check_state(s, v.shape(1));
  const Method m = integrator(method);
  Stats total;
  {
    nb::gil_scoped_release release;
    total = s.advance(x.data(), v.data(), t0, t1, dt, m, cg_tolerance, cg_max_iterations, threads);
  }
  nb::dict out;
  out["steps"] = total.steps;
  out["cg_iterations"] = total.cg_iterations;
  out["cg_max_iterations"] = total.cg_max_iterations;
  out["contacts"] = total.contacts;
  return out;
}

// Signed distances of points (N, 3) to one sphere / capsule, and the outward unit directions.
nb::tuple sphere_distances(Points points, nb::tuple centre, double radius, double object_radius) {
  const size_t n = points.shape(0);
  const std::array<double, 3> c = triple(centre, "centre");
  std::vector<double> dist(n), dirs(3 * n);
  for (size_t i = 0; i < n; ++i)
    dist[i] = sphere_distance(points.data() + 3 * i, c.data(), radius, object_radius, &dirs[3 * i]);
  return nb::make_tuple(to_numpy(std::move(dist)), to_numpy(std::move(dirs), {n, 3}));
}

nb::tuple capsule_distances(Points points, nb::tuple a, nb::tuple b, double radius, double object_radius) {
  const size_t n = points.shape(0);
  const std::array<double, 3> pa = triple(a, "a"), pb = triple(b, "b");
  std::vector<double> dist(n), dirs(3 * n);
  double u = 0.0;
  for (size_t i = 0; i < n; ++i)
    dist[i] =
        capsule_distance(points.data() + 3 * i, pa.data(), pb.data(), radius, object_radius, &dirs[3 * i], u);
  return nb::make_tuple(to_numpy(std::move(dist)), to_numpy(std::move(dirs), {n, 3}));
}

}  // namespace

// Ring normals (N, 3) carried along each curve (ring_frames.hpp).
nb::ndarray<nb::numpy, double> ring_normals(Points tangent, In<int64_t, -1> counts, Points start,
                                            nb::tuple up) {
  const size_t n = tangent.shape(0), curves = counts.shape(0);
  if (start.shape(0) != curves) throw nb::value_error("start needs one row per curve");
  int64_t total = 0;
  for (size_t c = 0; c < curves; ++c) {
    if (counts.data()[c] < 0) throw nb::value_error("counts must not be negative");
    total += counts.data()[c];
  }
  if (static_cast<size_t>(total) != n) throw nb::value_error("counts must add up to the tangents' rows");
  const std::array<double, 3> u = triple(up, "up");
  std::vector<double> normal(3 * n);
  {
    nb::gil_scoped_release release;
    carry_ring_normals(tangent.data(), counts.data(), curves, start.data(), u.data(), normal.data());
  }
  return to_numpy(std::move(normal), {n, 3});
}

void bind_sim(nb::module_& m) {
  m.doc() = "celhair sim kernels in C++: the mass-spring hair model (eq. 27) and its integrators.";
  nb::class_<System>(m, "System",
                     "Masses and springs in independent components; state as (3, P) float64 arrays.")
      .def("__init__", &new_system, nb::arg("mass"), nb::arg("kinematic"), nb::arg("main"),
           nb::arg("spring_i"), nb::arg("spring_j"), nb::arg("stiffness"), nb::arg("rest"),
           nb::arg("components"), nb::arg("gravity"), nb::arg("damping"), nb::arg("force_epsilon"),
           nb::arg("lane_batches") = true,
           "lane_batches: step components of identical topology together, one per SIMD lane "
           "(RK4 and forces; off gives the per-component path, for comparison).")
      .def("set_root_track", &set_root_track, nb::arg("times"), nb::arg("values"), nb::arg("interpolation"),
           "Kinematic masses follow channel rows 3c..3c+2 of values (F, D) at times (F,); interpolation "
           "'linear' or 'cubicHermite'.")
      .def("set_collider_track", &set_collider_track, nb::arg("times"), nb::arg("spheres"),
           nb::arg("capsules"), nb::arg("interpolation"),
           "Spheres (F, 4 Ns: centre, radius) and capsules (F, 7 Nc: a, b, radius), world metres.")
      .def("forces", &forces, nb::arg("x"), nb::arg("v"), "Eq. 27 forces on every mass, (3, P).")
      .def("energy", &energy, nb::arg("x"), nb::arg("v"),
           "(kinetic, gravitational, spring) energy in joules.")
      .def("advance", &advance, nb::arg("x"), nb::arg("v"), nb::arg("t0"), nb::arg("t1"), nb::arg("dt"),
           nb::arg("method"), nb::arg("cg_tolerance"), nb::arg("cg_max_iterations"), nb::arg("threads") = 0,
           "Integrate x, v (in place) from t0 to t1 in equal substeps of at most dt seconds; method "
           "'rk4', 'implicitEuler' or 'bdf2'; the CG settings are celhair:dynamics:cgTolerance and "
           "cgMaxIterations.")
      .def("forget_history", &System::forget_history,
           "Drop BDF2's remembered previous step (after changing x or v between advance calls).")
      .def_prop_ro("masses", &System::masses)
      .def_prop_ro("springs", &System::springs)
      .def_prop_ro("components", &System::components)
      .def_prop_ro("lane_batches", &System::lane_batch_count, "Lane batches RK4 and forces() step.");
  m.def("ring_normals", &ring_normals, nb::arg("tangent"), nb::arg("counts"), nb::arg("start"), nb::arg("up"),
        "Unit ring normals (N, 3) carried along curves of `counts` nodes by projection, from each "
        "curve's `start` (C, 3).");
  m.def("sphere_distances", &sphere_distances, nb::arg("points"), nb::arg("centre"), nb::arg("radius"),
        nb::arg("object_radius") = 0.0);
  m.def("capsule_distances", &capsule_distances, nb::arg("points"), nb::arg("a"), nb::arg("b"),
        nb::arg("radius"), nb::arg("object_radius") = 0.0);
}

}  // namespace celhair::sim
