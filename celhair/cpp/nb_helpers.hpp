// What the binding files (procedurals, render, sim, tracking) share: the ndarray
// types they accept, handing a std::vector to numpy without a copy, and the choice
// idiom. Choices cross the boundary as the schema's tokens (strings), never as int
// codes or bools, and each is parsed here or beside its binding with an error that
// lists the accepted tokens.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "procedurals/cpp/spline.hpp"

namespace celhair {

namespace nb = nanobind;

// A read-only / writable C-contiguous CPU array of T with shape S (-1: any size).
template <class T, long... S>
using In = nb::ndarray<const T, nb::shape<S...>, nb::c_contig, nb::device::cpu>;
template <class T, long... S>
using Out = nb::ndarray<T, nb::shape<S...>, nb::c_contig, nb::device::cpu>;

// A numpy array owning `values` (moved, not copied), of the given shape (default 1-D).
template <class T, class A>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T, A>&& values, std::initializer_list<size_t> shape) {
  auto* owned = new std::vector<T, A>(std::move(values));
  nb::capsule deleter(owned, [](void* p) noexcept { delete static_cast<std::vector<T, A>*>(p); });
  return nb::ndarray<nb::numpy, T>(owned->data(), shape, deleter);
}
template <class T, class A>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T, A>&& values) {
  const size_t n = values.size();
  return to_numpy(std::move(values), {n});
}

// The interpolation token of a skeleton (celhair:interpolation).
inline procedurals::SplineKind spline_kind(const std::string& name) {
  using procedurals::SplineKind;
  if (name == "naturalCubic") return SplineKind::NaturalCubic;
  if (name == "catmullRom") return SplineKind::CatmullRom;
  if (name == "linear") return SplineKind::Linear;
  throw nb::value_error(("unknown spline " + name + "; use naturalCubic, catmullRom or linear").c_str());
}

}  // namespace celhair
