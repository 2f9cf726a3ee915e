// System (system.hpp): building the components from flat arrays, and stepping them.
#include "sim/cpp/system.hpp"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <stdexcept>

#include "celhair/cpp/parallel.hpp"

namespace celhair::sim {
namespace {

void check_times(int64_t frames, const double* times) {
  for (int64_t f = 0; f + 1 < frames; ++f)
    if (!(times[f + 1] > times[f])) throw std::invalid_argument("track times must increase");
}

// Springs arrive grouped (the 8 main-aux springs of a node one after another), so
// consecutive force additions hit the same mass and wait on each other. Taking every
// 16th spring in turn spreads them over different nodes.
void interleave_springs(Component& c) {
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

}  // namespace

System::System(int64_t masses, const double* mass, const int32_t* kinematic, const uint8_t* main,
               int64_t springs, const int32_t* si, const int32_t* sj, const double* k, const double* rest,
               int64_t offsets, const int64_t* off, const double gravity[3], double damping,
               double force_epsilon, bool lane_batches) {
  P_ = masses;
  const int64_t S = springs;
  for (int d = 0; d < 3; ++d) params_.g[d] = gravity[d];
  if (!(damping >= 0.0) || !(force_epsilon >= 0.0))
    throw std::invalid_argument("damping and force_epsilon must be >= 0");
  params_.damping = damping;
  params_.force_epsilon = force_epsilon;
  const int64_t C = offsets - 1;
  if (C < 0 || off[0] != 0 || off[C] != P_)
    throw std::invalid_argument("component offsets must run from 0 to P");
  std::vector<int64_t> comp_of(P_);
  for (int64_t c = 0; c < C; ++c) {
    if (off[c + 1] < off[c]) throw std::invalid_argument("component offsets must not decrease");
    for (int64_t q = off[c]; q < off[c + 1]; ++q) comp_of[q] = c;
  }
  comps_.resize(C);
  max_channel_ = -1;
  for (int64_t c = 0; c < C; ++c) {
    Component& cc = comps_[c];
    cc.m0 = off[c];
    cc.n = off[c + 1] - off[c];
    for (int64_t q = off[c]; q < off[c + 1]; ++q) {
      const double m = mass[q];
      const int32_t kin = kinematic[q];
      if (!(m > 0.0) || !std::isfinite(m)) throw std::invalid_argument("every mass must be finite and > 0");
      cc.mass.push_back(m);
      cc.inv_mass.push_back(kin >= 0 ? 0.0 : 1.0 / m);
      cc.kin.push_back(kin);
      cc.main.push_back(main[q] ? 1 : 0);
      max_channel_ = std::max<int64_t>(max_channel_, kin);
    }
  }
  for (int64_t s = 0; s < S; ++s) {
    const int32_t i = si[s], j = sj[s];
    if (i < 0 || j < 0 || i >= P_ || j >= P_ || i == j)
      throw std::invalid_argument("spring ends must be two different masses in range");
    if (comp_of[i] != comp_of[j]) throw std::invalid_argument("a spring joins two components; merge them");
    if (!(k[s] >= 0.0) || !(rest[s] >= 0.0))
      throw std::invalid_argument("spring constants and rest lengths must be >= 0");
    Component& cc = comps_[comp_of[i]];
    cc.si.push_back(static_cast<int32_t>(i - cc.m0));
    cc.sj.push_back(static_cast<int32_t>(j - cc.m0));
    cc.k.push_back(k[s]);
    cc.rest.push_back(rest[s]);
  }
  for (Component& cc : comps_) interleave_springs(cc);
  if (lane_batches)
    make_batches();
  else
    for (int64_t c = 0; c < C; ++c) unbatched_.push_back(c);
}

// Components of identical topology are stepped kLanes at a time, one per SIMD lane
// (lane_batch.hpp); a group is split into batches of nearly equal size.
void System::make_batches() {
  const int64_t C = static_cast<int64_t>(comps_.size());
  std::vector<bool> grouped(C, false);
  for (int64_t c = 0; c < C; ++c) {
    if (grouped[c]) continue;
    std::vector<int64_t> group{c};
    for (int64_t d = c + 1; d < C; ++d)
      if (!grouped[d] && same_topology(comps_[c], comps_[d])) group.push_back(d), grouped[d] = true;
    if (group.size() < 2) {
      unbatched_.push_back(c);
      continue;
    }
    const int64_t G = static_cast<int64_t>(group.size());
    const int64_t parts = (G + kLanes - 1) / kLanes;
    for (int64_t part = 0; part < parts; ++part) {
      const std::vector<int64_t> members(group.begin() + part * G / parts,
                                         group.begin() + (part + 1) * G / parts);
      batches_.push_back(make_lane_batch(comps_, members));
    }
  }
}

void System::set_root_track(int64_t frames, const double* times, int64_t width, const double* values,
                            Interp interp) {
  check_times(frames, times);
  if (width < 3 * (max_channel_ + 1))
    throw std::invalid_argument("the root track needs 3 values per kinematic channel");
  roots_.times.assign(times, times + frames);
  roots_.values.assign(values, values + frames * width);
  roots_.D = width;
  roots_.interp = interp;
}

void System::set_collider_track(int64_t frames, const double* times, int64_t sphere_width,
                                const double* spheres, int64_t capsule_width, const double* capsules,
                                Interp interp) {
  if (sphere_width % 4 != 0 || capsule_width % 7 != 0)
    throw std::invalid_argument("spheres take 4 values each (centre, radius), capsules 7 (a, b, radius)");
  check_times(frames, times);
  spheres_ = sphere_width / 4;
  capsules_ = capsule_width / 7;
  colliders_.D = 4 * spheres_ + 7 * capsules_;
  colliders_.times.assign(times, times + frames);
  colliders_.values.resize(frames * colliders_.D);
  for (int64_t f = 0; f < frames; ++f) {
    double* row = colliders_.values.data() + f * colliders_.D;
    for (int64_t c = 0; c < 4 * spheres_; ++c) row[c] = spheres[f * sphere_width + c];
    for (int64_t c = 0; c < 7 * capsules_; ++c) row[4 * spheres_ + c] = capsules[f * capsule_width + c];
  }
  colliders_.interp = interp;
}

void System::forces(const double* x, const double* v, double* out) const {
  std::fill(out, out + 3 * P_, 0.0);
  for (const LaneBatch& b : batches_) {
    LaneRows X, V, F;
    load_lanes(b, x, X), load_lanes(b, v, V);
    F.resize(b.n * kLanes);
    lane_forces(b, params_, X.x(), X.y(), X.z(), V.x(), V.y(), V.z(), F.x(), F.y(), F.z());
    store_lanes(b, F, out);
  }
  for_components(
      unbatched_,
      [&](const Component& c, Rows& X, Rows& V) {
        Rows F, scratch;
        F.resize(c.n);
        scratch.resize(static_cast<int64_t>(c.k.size()));
        eq27_forces(c, params_, X.x(), X.y(), X.z(), V.x(), V.y(), V.z(), F.x(), F.y(), F.z(),
                    scratch.a.data());
        for (int d = 0; d < 3; ++d)
          for (int64_t q = 0; q < c.n; ++q) out[d * P_ + c.m0 + q] = F.row(d)[q];
      },
      x, v);
}

void System::energy(const double* x, const double* v, double out[3]) const {
  out[0] = out[1] = out[2] = 0.0;
  for_components(
      all_components(),
      [&](const Component& c, Rows& X, Rows& V) {
        component_energy(c, params_, X.x(), X.y(), X.z(), V.x(), V.y(), V.z(), out);
      },
      x, v);
}

Stats System::advance(double* xd, double* vd, double t0, double t1, double dt, Method m, double cg_tol,
                      int64_t cg_max_iterations, int threads) {
  if (!(dt > 0.0) || !std::isfinite(dt)) throw std::invalid_argument("dt must be a positive number");
  if (!std::isfinite(t0) || !std::isfinite(t1)) throw std::invalid_argument("t0 and t1 must be finite");
  if (history_.size() != comps_.size()) history_.resize(comps_.size());
  Scene scene{&roots_, &colliders_, spheres_, capsules_};
  Stats total;
  std::mutex lock;
  auto add = [&](const Stats& st) {
    std::lock_guard<std::mutex> guard(lock);
    total.steps = std::max(total.steps, st.steps);
    total.cg_iterations += st.cg_iterations;
    total.cg_max_iterations = std::max(total.cg_max_iterations, st.cg_max_iterations);
    total.contacts += st.contacts;
  };
  if (m == Method::rk4) {
    const size_t B = batches_.size();
    parallel_for(B + unbatched_.size(), threads, 1, [&](size_t begin, size_t end) {
      for (size_t item = begin; item < end; ++item) {
        if (item < B) {
          const LaneBatch& b = batches_[item];
          LaneRows X, V;
          load_lanes(b, xd, X), load_lanes(b, vd, V);
          LaneStepper stepper(b, params_, scene);
          const Stats st = stepper.advance(t0, t1, dt, X, V);
          store_lanes(b, X, xd), store_lanes(b, V, vd);
          add(st);
        } else {
          Rows X, V;
          const Component& c = comps_[unbatched_[item - B]];
          load(c, xd, X), load(c, vd, V);
          ComponentStepper stepper(c, params_, scene);
          const Stats st = stepper.advance(t0, t1, dt, m, cg_tol, cg_max_iterations, X, V);
          store(c, X, xd), store(c, V, vd);
          add(st);
        }
      }
    });
  } else {
    parallel_for(comps_.size(), threads, 1, [&](size_t begin, size_t end) {
      for (size_t ci = begin; ci < end; ++ci) {
        const Component& c = comps_[ci];
        Rows X, V;
        load(c, xd, X), load(c, vd, V);
        ComponentStepper stepper(c, params_, scene);
        const Stats st = stepper.advance(t0, t1, dt, m, cg_tol, cg_max_iterations, X, V, &history_[ci]);
        store(c, X, xd), store(c, V, vd);
        add(st);
      }
    });
  }
  return total;
}

int64_t System::springs() const {
  int64_t s = 0;
  for (const auto& c : comps_) s += static_cast<int64_t>(c.k.size());
  return s;
}

void System::load(const Component& c, const double* global, Rows& local) const {
  local.resize(c.n);
  for (int d = 0; d < 3; ++d)
    for (int64_t q = 0; q < c.n; ++q) local.row(d)[q] = global[d * P_ + c.m0 + q];
}

void System::store(const Component& c, Rows& local, double* global) const {
  for (int d = 0; d < 3; ++d)
    for (int64_t q = 0; q < c.n; ++q) global[d * P_ + c.m0 + q] = local.row(d)[q];
}

// Lane-interleaved rows of a batch; padding lanes repeat lane 0.
void System::load_lanes(const LaneBatch& b, const double* global, LaneRows& local) const {
  local.resize(b.n * kLanes);
  for (int64_t l = 0; l < kLanes; ++l) {
    const Component& c = comps_[b.members[l < b.count() ? l : 0]];
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < c.n; ++q) local.row(d)[q * kLanes + l] = global[d * P_ + c.m0 + q];
  }
}

void System::store_lanes(const LaneBatch& b, LaneRows& local, double* global) const {
  for (int64_t l = 0; l < b.count(); ++l) {
    const Component& c = comps_[b.members[l]];
    for (int d = 0; d < 3; ++d)
      for (int64_t q = 0; q < c.n; ++q) global[d * P_ + c.m0 + q] = local.row(d)[q * kLanes + l];
  }
}

std::vector<int64_t> System::all_components() const {
  std::vector<int64_t> all(comps_.size());
  for (size_t c = 0; c < all.size(); ++c) all[c] = static_cast<int64_t>(c);
  return all;
}

}  // namespace celhair::sim
