// Python bindings of celhair._core.render.
#include <nanobind/nanobind.h>

namespace nb = nanobind;

namespace celhair {

void bind_render(nb::module_& m) { m.doc() = "celhair render kernels in C++."; }

}  // namespace celhair
