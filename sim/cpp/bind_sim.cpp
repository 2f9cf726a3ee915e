// Python bindings of celhair._core.sim.
#include <nanobind/nanobind.h>

namespace nb = nanobind;

namespace celhair {

void bind_sim(nb::module_& m) { m.doc() = "celhair sim kernels in C++."; }

}  // namespace celhair
