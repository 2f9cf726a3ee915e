// Python bindings of celhair._core.sim: the mass-spring system (eq. 27), its integrators
// (RK4, implicit Euler + CG), root and collider tracks, and the collider distance functions.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <cmath>
#include <mutex>
#include <string>
#include <vector>

#include "celhair/cpp/parallel.hpp"
#include "sim/cpp/integrators.hpp"
#include "sim/cpp/lane_batch.hpp"

namespace nb = nanobind;

namespace celhair {

namespace {

template <class T>
using Vec = nb::ndarray<const T, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Rows3 = nb::ndarray<double, nb::shape<3, -1>, nb::c_contig, nb::device::cpu>;
using ConstRows3 = nb::ndarray<const double, nb::shape<3, -1>, nb::c_contig, nb::device::cpu>;
using Table = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Points = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;

template <class T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& values, std::initializer_list<size_t> shape) {
  auto* owned = new std::vector<T>(std::move(values));
  nb::capsule deleter(owned, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T>(owned->data(), shape, deleter);
}

sim::Interp interp_of(int code) {
  if (code != 0 && code != 1) throw nb::value_error("interpolation must be 0 (linear) or 1 (cubic Hermite)");
  return static_cast<sim::Interp>(code);
}

void check_times(Vec<double> times, size_t rows) {
  if (times.shape(0) != rows) throw nb::value_error("one row of values per time is needed");
  for (size_t f = 0; f + 1 < times.shape(0); ++f)
    if (!(times.data()[f + 1] > times.data()[f])) throw nb::value_error("track times must increase");
}

}  // namespace

class System {
 public:
  System(Vec<double> mass, Vec<int32_t> kinematic, Vec<uint8_t> main, Vec<int32_t> si, Vec<int32_t> sj,
         Vec<double> k, Vec<double> rest, Vec<int64_t> components, nb::tuple gravity, double damping,
         double force_epsilon, bool lane_batches) {
    P_ = static_cast<int64_t>(mass.shape(0));
    const int64_t S = static_cast<int64_t>(si.shape(0));
    if (static_cast<int64_t>(kinematic.shape(0)) != P_ || static_cast<int64_t>(main.shape(0)) != P_)
      throw nb::value_error("mass, kinematic and main need one entry per mass");
    if (static_cast<int64_t>(sj.shape(0)) != S || static_cast<int64_t>(k.shape(0)) != S ||
        static_cast<int64_t>(rest.shape(0)) != S)
      throw nb::value_error("spring arrays (i, j, k, rest) need the same length");
    if (nb::len(gravity) != 3) throw nb::value_error("gravity must be 3 numbers");
    for (int d = 0; d < 3; ++d) params_.g[d] = nb::cast<double>(gravity[d]);
    if (!(damping >= 0.0) || !(force_epsilon >= 0.0))
      throw nb::value_error("damping and force_epsilon must be >= 0");
    params_.damping = damping;
    params_.force_epsilon = force_epsilon;
    const int64_t* off = components.data();
    const int64_t C = static_cast<int64_t>(components.shape(0)) - 1;
    if (C < 0 || off[0] != 0 || off[C] != P_) throw nb::value_error("component offsets must run from 0 to P");
    std::vector<int64_t> comp_of(P_);
    for (int64_t c = 0; c < C; ++c) {
      if (off[c + 1] < off[c]) throw nb::value_error("component offsets must not decrease");
      for (int64_t q = off[c]; q < off[c + 1]; ++q) comp_of[q] = c;
    }
    comps_.resize(C);
    max_channel_ = -1;
    for (int64_t c = 0; c < C; ++c) {
      sim::Component& cc = comps_[c];
      cc.m0 = off[c];
      cc.n = off[c + 1] - off[c];
      for (int64_t q = off[c]; q < off[c + 1]; ++q) {
        const double m = mass.data()[q];
        const int32_t kin = kinematic.data()[q];
        if (!(m > 0.0) || !std::isfinite(m)) throw nb::value_error("every mass must be finite and > 0");
        cc.mass.push_back(m);
        cc.inv_mass.push_back(kin >= 0 ? 0.0 : 1.0 / m);
        cc.kin.push_back(kin);
        cc.main.push_back(main.data()[q] ? 1 : 0);
        max_channel_ = std::max<int64_t>(max_channel_, kin);
      }
    }
    for (int64_t s = 0; s < S; ++s) {
      const int32_t i = si.data()[s], j = sj.data()[s];
      if (i < 0 || j < 0 || i >= P_ || j >= P_ || i == j)
        throw nb::value_error("spring ends must be two different masses in range");
      if (comp_of[i] != comp_of[j]) throw nb::value_error("a spring joins two components; merge them");
      if (!(k.data()[s] >= 0.0) || !(rest.data()[s] >= 0.0))
        throw nb::value_error("spring constants and rest lengths must be >= 0");
      sim::Component& cc = comps_[comp_of[i]];
      cc.si.push_back(static_cast<int32_t>(i - cc.m0));
      cc.sj.push_back(static_cast<int32_t>(j - cc.m0));
      cc.k.push_back(k.data()[s]);
      cc.rest.push_back(rest.data()[s]);
    }
    for (sim::Component& cc : comps_) interleave_springs(cc);
    if (lane_batches)
      make_batches();
    else
      for (int64_t c = 0; c < C; ++c) unbatched_.push_back(c);
  }

  // Components of identical topology are stepped kLanes at a time, one per SIMD lane
  // (lane_batch.hpp); a group is split into batches of nearly equal size.
  void make_batches() {
    const int64_t C = static_cast<int64_t>(comps_.size());
    std::vector<bool> grouped(C, false);
    for (int64_t c = 0; c < C; ++c) {
      if (grouped[c]) continue;
      std::vector<int64_t> group{c};
      for (int64_t d = c + 1; d < C; ++d)
        if (!grouped[d] && sim::same_topology(comps_[c], comps_[d])) group.push_back(d), grouped[d] = true;
      if (group.size() < 2) {
        unbatched_.push_back(c);
        continue;
      }
      const int64_t G = static_cast<int64_t>(group.size());
      const int64_t parts = (G + sim::kLanes - 1) / sim::kLanes;
      for (int64_t part = 0; part < parts; ++part) {
        const std::vector<int64_t> members(group.begin() + part * G / parts,
                                           group.begin() + (part + 1) * G / parts);
        batches_.push_back(sim::make_lane_batch(comps_, members));
      }
    }
  }

  // Springs arrive grouped (the 8 main-aux springs of a node one after another), so
  // consecutive force additions hit the same mass and wait on each other. Taking every
  // 16th spring in turn spreads them over different nodes.
  static void interleave_springs(sim::Component& c) {
    const size_t S = c.k.size(), stride = 16;
    std::vector<size_t> order;
    order.reserve(S);
    for (size_t start = 0; start < stride; ++start)
      for (size_t s = start; s < S; s += stride) order.push_back(s);
    auto permute = [&](auto& values) {
      auto copy = values;
      for (size_t s = 0; s < S; ++s) values[s] = copy[order[s]];
    };
    permute(c.si), permute(c.sj), permute(c.k), permute(c.rest);
  }

  void set_root_track(Vec<double> times, Table values, int interp) {
    check_times(times, values.shape(0));
    if (static_cast<int64_t>(values.shape(1)) < 3 * (max_channel_ + 1))
      throw nb::value_error("the root track needs 3 values per kinematic channel");
    roots_.times.assign(times.data(), times.data() + times.shape(0));
    roots_.values.assign(values.data(), values.data() + values.size());
    roots_.D = static_cast<int64_t>(values.shape(1));
    roots_.interp = interp_of(interp);
  }

  void set_collider_track(Vec<double> times, Table spheres, Table capsules, int interp) {
    const size_t F = times.shape(0);
    if (spheres.shape(0) != F || capsules.shape(0) != F)
      throw nb::value_error("collider tables need one row per time");
    if (spheres.shape(1) % 4 != 0 || capsules.shape(1) % 7 != 0)
      throw nb::value_error("spheres take 4 values each (centre, radius), capsules 7 (a, b, radius)");
    check_times(times, F);
    spheres_ = static_cast<int64_t>(spheres.shape(1) / 4);
    capsules_ = static_cast<int64_t>(capsules.shape(1) / 7);
    colliders_.D = 4 * spheres_ + 7 * capsules_;
    colliders_.times.assign(times.data(), times.data() + F);
    colliders_.values.resize(F * colliders_.D);
    for (size_t f = 0; f < F; ++f) {
      double* row = colliders_.values.data() + f * colliders_.D;
      for (int64_t c = 0; c < 4 * spheres_; ++c) row[c] = spheres.data()[f * spheres.shape(1) + c];
      for (int64_t c = 0; c < 7 * capsules_; ++c)
        row[4 * spheres_ + c] = capsules.data()[f * capsules.shape(1) + c];
    }
    colliders_.interp = interp_of(interp);
  }

  nb::ndarray<nb::numpy, double> forces(ConstRows3 x, ConstRows3 v) const {
    check_rows(x), check_rows(v);
    std::vector<double> out(3 * P_);
    {
      nb::gil_scoped_release release;
      for (const sim::LaneBatch& b : batches_) {
        sim::LaneRows X, V, F;
        load_lanes(b, x.data(), X), load_lanes(b, v.data(), V);
        F.resize(b.n * sim::kLanes);
        sim::lane_forces(b, params_, X.x(), X.y(), X.z(), V.x(), V.y(), V.z(), F.x(), F.y(), F.z());
        store_lanes(b, F, out.data());
      }
      for_components(
          unbatched_,
          [&](const sim::Component& c, sim::Rows& X, sim::Rows& V) {
            sim::Rows F, scratch;
            F.resize(c.n);
            scratch.resize(static_cast<int64_t>(c.k.size()));
            sim::eq27_forces(c, params_, X.x(), X.y(), X.z(), V.x(), V.y(), V.z(), F.x(), F.y(), F.z(),
                             scratch.a.data());
            for (int d = 0; d < 3; ++d)
              for (int64_t q = 0; q < c.n; ++q) out[d * P_ + c.m0 + q] = F.row(d)[q];
          },
          x.data(), v.data());
    }
    return to_numpy(std::move(out), {3, static_cast<size_t>(P_)});
  }

  nb::tuple energy(ConstRows3 x, ConstRows3 v) const {
    check_rows(x), check_rows(v);
    double e[3] = {0.0, 0.0, 0.0};
    {
      nb::gil_scoped_release release;
      for_components(
          all_components(),
          [&](const sim::Component& c, sim::Rows& X, sim::Rows& V) {
            sim::component_energy(c, params_, X.x(), X.y(), X.z(), V.x(), V.y(), V.z(), e);
          },
          x.data(), v.data());
    }
    return nb::make_tuple(e[0], e[1], e[2]);
  }

  nb::dict advance(Rows3 x, Rows3 v, double t0, double t1, double dt, const std::string& method,
                   double cg_tol, int64_t cg_max_iterations, int threads) {
    check_rows(x), check_rows(v);
    if (!(dt > 0.0) || !std::isfinite(dt)) throw nb::value_error("dt must be a positive number");
    if (!std::isfinite(t0) || !std::isfinite(t1)) throw nb::value_error("t0 and t1 must be finite");
    sim::Method m;
    if (method == "rk4")
      m = sim::Method::rk4;
    else if (method == "implicitEuler")
      m = sim::Method::implicit_euler;
    else if (method == "bdf2")
      m = sim::Method::bdf2;
    else
      throw nb::value_error("method must be 'rk4', 'implicitEuler' or 'bdf2'");
    if (history_.size() != comps_.size()) history_.resize(comps_.size());
    sim::Scene scene{&roots_, &colliders_, spheres_, capsules_};
    sim::Stats total;
    std::mutex lock;
    double* xd = x.data();
    double* vd = v.data();
    auto add = [&](const sim::Stats& st) {
      std::lock_guard<std::mutex> guard(lock);
      total.steps = std::max(total.steps, st.steps);
      total.cg_iterations += st.cg_iterations;
      total.cg_max_iterations = std::max(total.cg_max_iterations, st.cg_max_iterations);
      total.contacts += st.contacts;
    };
    if (m == sim::Method::rk4) {
      nb::gil_scoped_release release;
      const size_t B = batches_.size();
      parallel_for(B + unbatched_.size(), threads, 1, [&](size_t begin, size_t end) {
        for (size_t item = begin; item < end; ++item) {
          if (item < B) {
            const sim::LaneBatch& b = batches_[item];
            sim::LaneRows X, V;
            load_lanes(b, xd, X), load_lanes(b, vd, V);
            sim::LaneStepper stepper(b, params_, scene);
            const sim::Stats st = stepper.advance(t0, t1, dt, X, V);
            store_lanes(b, X, xd), store_lanes(b, V, vd);
            add(st);
          } else {
            sim::Rows X, V;
            const sim::Component& c = comps_[unbatched_[item - B]];
            load(c, xd, X), load(c, vd, V);
            sim::ComponentStepper stepper(c, params_, scene);
            const sim::Stats st = stepper.advance(t0, t1, dt, m, cg_tol, cg_max_iterations, X, V);
            store(c, X, xd), store(c, V, vd);
            add(st);
          }
        }
      });
    } else {
      nb::gil_scoped_release release;
      parallel_for(comps_.size(), threads, 1, [&](size_t begin, size_t end) {
        for (size_t ci = begin; ci < end; ++ci) {
          const sim::Component& c = comps_[ci];
          sim::Rows X, V;
          load(c, xd, X), load(c, vd, V);
          sim::ComponentStepper stepper(c, params_, scene);
          const sim::Stats st =
              stepper.advance(t0, t1, dt, m, cg_tol, cg_max_iterations, X, V, &history_[ci]);
          store(c, X, xd), store(c, V, vd);
          add(st);
        }
      });
    }
    nb::dict out;
    out["steps"] = total.steps;
    out["cg_iterations"] = total.cg_iterations;
    out["cg_max_iterations"] = total.cg_max_iterations;
    out["contacts"] = total.contacts;
    return out;
  }

  void forget_history() { history_.clear(); }

  int64_t masses() const { return P_; }
  int64_t springs() const {
    int64_t s = 0;
    for (const auto& c : comps_) s += static_cast<int64_t>(c.k.size());
    return s;
  }
  int64_t components() const { return static_cast<int64_t>(comps_.size()); }
  int64_t lane_batch_count() const { return static_cast<int64_t>(batches_.size()); }

 private:
  void check_rows(const ConstRows3& a) const {
    if (static_cast<int64_t>(a.shape(1)) != P_) throw nb::value_error("state arrays must be (3, P)");
  }
  void check_rows(const Rows3& a) const {
    if (static_cast<int64_t>(a.shape(1)) != P_) throw nb::value_error("state arrays must be (3, P)");
  }
  void load(const sim::Component& c, const double* global, sim::Rows& local) const {
    local.resize(c.n);
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < c.n; ++q) local.row(d)[q] = global[d * P_ + c.m0 + q];
  }
  void store(const sim::Component& c, sim::Rows& local, double* global) const {
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < c.n; ++q) global[d * P_ + c.m0 + q] = local.row(d)[q];
  }
  // Lane-interleaved rows of a batch; padding lanes repeat lane 0.
  void load_lanes(const sim::LaneBatch& b, const double* global, sim::LaneRows& local) const {
    local.resize(b.n * sim::kLanes);
    for (int64_t l = 0; l < sim::kLanes; ++l) {
      const sim::Component& c = comps_[b.members[l < b.count() ? l : 0]];
      for (int d = 0; d < 3; ++d)
        for (int64_t q = 0; q < c.n; ++q) local.row(d)[q * sim::kLanes + l] = global[d * P_ + c.m0 + q];
    }
  }
  void store_lanes(const sim::LaneBatch& b, sim::LaneRows& local, double* global) const {
    for (int64_t l = 0; l < b.count(); ++l) {
      const sim::Component& c = comps_[b.members[l]];
      for (int d = 0; d < 3; ++d)
        for (int64_t q = 0; q < c.n; ++q) global[d * P_ + c.m0 + q] = local.row(d)[q * sim::kLanes + l];
    }
  }
  std::vector<int64_t> all_components() const {
    std::vector<int64_t> all(comps_.size());
    for (size_t c = 0; c < all.size(); ++c) all[c] = static_cast<int64_t>(c);
    return all;
  }
  template <class Fn>
  void for_components(const std::vector<int64_t>& which, Fn&& fn, const double* x, const double* v) const {
    for (int64_t ci : which) {
      const sim::Component& c = comps_[ci];
      sim::Rows X, V;
      load(c, x, X), load(c, v, V);
      fn(c, X, V);
    }
  }

  int64_t P_ = 0;
  int64_t max_channel_ = -1;
  sim::Params params_;
  std::vector<sim::Component> comps_;
  std::vector<sim::LaneBatch> batches_;  // RK4 and forces() step these kLanes components at a time
  std::vector<int64_t> unbatched_;       // components in no batch
  sim::Track roots_, colliders_;
  std::vector<sim::ComponentStepper::History> history_;  // BDF2's previous step, per component
  int64_t spheres_ = 0, capsules_ = 0;
};

// Signed distances of points (N, 3) to one sphere / capsule, and the outward unit directions.
static nb::tuple sphere_distances(Points points, nb::tuple centre, double radius, double object_radius) {
  const size_t n = points.shape(0);
  const double c[3] = {nb::cast<double>(centre[0]), nb::cast<double>(centre[1]), nb::cast<double>(centre[2])};
  std::vector<double> dist(n), dirs(3 * n);
  for (size_t i = 0; i < n; ++i)
    dist[i] = sim::sphere_distance(points.data() + 3 * i, c, radius, object_radius, &dirs[3 * i]);
  return nb::make_tuple(to_numpy(std::move(dist), {n}), to_numpy(std::move(dirs), {n, 3}));
}

static nb::tuple capsule_distances(Points points, nb::tuple a, nb::tuple b, double radius,
                                   double object_radius) {
  const size_t n = points.shape(0);
  const double pa[3] = {nb::cast<double>(a[0]), nb::cast<double>(a[1]), nb::cast<double>(a[2])};
  const double pb[3] = {nb::cast<double>(b[0]), nb::cast<double>(b[1]), nb::cast<double>(b[2])};
  std::vector<double> dist(n), dirs(3 * n);
  double u = 0.0;
  for (size_t i = 0; i < n; ++i)
    dist[i] = sim::capsule_distance(points.data() + 3 * i, pa, pb, radius, object_radius, &dirs[3 * i], u);
  return nb::make_tuple(to_numpy(std::move(dist), {n}), to_numpy(std::move(dirs), {n, 3}));
}

void bind_sim(nb::module_& m) {
  m.doc() = "celhair sim kernels in C++: the mass-spring hair model (eq. 27) and its integrators.";
  nb::class_<System>(m, "System",
                     "Masses and springs in independent components; state as (3, P) float64 arrays.")
      .def(nb::init<Vec<double>, Vec<int32_t>, Vec<uint8_t>, Vec<int32_t>, Vec<int32_t>, Vec<double>,
                    Vec<double>, Vec<int64_t>, nb::tuple, double, double, bool>(),
           nb::arg("mass"), nb::arg("kinematic"), nb::arg("main"), nb::arg("spring_i"), nb::arg("spring_j"),
           nb::arg("stiffness"), nb::arg("rest"), nb::arg("components"), nb::arg("gravity"),
           nb::arg("damping"), nb::arg("force_epsilon"), nb::arg("lane_batches") = true,
           "lane_batches: step components of identical topology together, one per SIMD lane "
           "(RK4 and forces; off gives the per-component path, for comparison).")
      .def("set_root_track", &System::set_root_track, nb::arg("times"), nb::arg("values"),
           nb::arg("interpolation"),
           "Kinematic masses follow channel rows 3c..3c+2 of values (F, D) at times (F,).")
      .def("set_collider_track", &System::set_collider_track, nb::arg("times"), nb::arg("spheres"),
           nb::arg("capsules"), nb::arg("interpolation"),
           "Spheres (F, 4 Ns: centre, radius) and capsules (F, 7 Nc: a, b, radius), world metres.")
      .def("forces", &System::forces, nb::arg("x"), nb::arg("v"), "Eq. 27 forces on every mass, (3, P).")
      .def("energy", &System::energy, nb::arg("x"), nb::arg("v"),
           "(kinetic, gravitational, spring) energy in joules.")
      .def("advance", &System::advance, nb::arg("x"), nb::arg("v"), nb::arg("t0"), nb::arg("t1"),
           nb::arg("dt"), nb::arg("method"), nb::arg("cg_tolerance") = 1e-6,
           nb::arg("cg_max_iterations") = 200, nb::arg("threads") = 0,
           "Integrate x, v (in place) from t0 to t1 in equal substeps of at most dt seconds.")
      .def("forget_history", &System::forget_history,
           "Drop BDF2's remembered previous step (after changing x or v between advance calls).")
      .def_prop_ro("masses", &System::masses)
      .def_prop_ro("springs", &System::springs)
      .def_prop_ro("components", &System::components)
      .def_prop_ro("lane_batches", &System::lane_batch_count, "Lane batches RK4 and forces() step.");
  m.def("sphere_distances", &sphere_distances, nb::arg("points"), nb::arg("centre"), nb::arg("radius"),
        nb::arg("object_radius") = 0.0);
  m.def("capsule_distances", &capsule_distances, nb::arg("points"), nb::arg("a"), nb::arg("b"),
        nb::arg("radius"), nb::arg("object_radius") = 0.0);
}

}  // namespace celhair
