// celhair._core: the one extension module. Each area binds its kernels into a
// submodule of its own (celhair._core.procedurals, .render, .sim, .tracking).
//
// C++ namespaces follow the same split: celhair for the core helpers of
// celhair/cpp (threads, Embree device, binding helpers), celhair::procedurals,
// celhair::render, celhair::sim and celhair::tracking for each area's code, with
// file-local helpers in an unnamed namespace.
#include <embree3/rtcore.h>
#include <nanobind/nanobind.h>

#include "celhair/cpp/parallel.hpp"

namespace nb = nanobind;

namespace celhair::procedurals {
void bind_procedurals(nb::module_& m);
}
namespace celhair::render {
void bind_render(nb::module_& m);
}
namespace celhair::sim {
void bind_sim(nb::module_& m);
}
namespace celhair::tracking {
void bind_tracking(nb::module_& m);
}

NB_MODULE(_core, m) {
  m.doc() = "celhair's C++ kernels (Embree " RTC_VERSION_STRING ").";
  m.attr("embree_version") = RTC_VERSION_STRING;
  m.def("thread_count", &celhair::available_cpus,
        "Threads the C++ kernels use when asked for 0: the CPUs in the affinity mask, capped by the "
        "cgroup CPU quota (rounded up).");
  nb::module_ procedurals = m.def_submodule("procedurals");
  nb::module_ render = m.def_submodule("render");
  nb::module_ sim = m.def_submodule("sim");
  nb::module_ tracking = m.def_submodule("tracking");
  celhair::procedurals::bind_procedurals(procedurals);
  celhair::render::bind_render(render);
  celhair::sim::bind_sim(sim);
  celhair::tracking::bind_tracking(tracking);
}
