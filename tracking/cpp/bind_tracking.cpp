// Python bindings of celhair._core.tracking.
#include <nanobind/nanobind.h>

namespace nb = nanobind;

namespace celhair {

void bind_tracking(nb::module_& m) { m.doc() = "celhair tracking kernels in C++."; }

}  // namespace celhair
