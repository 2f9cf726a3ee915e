// celhair._core: the one extension module. Each area binds its kernels into a
// submodule of its own (celhair._core.procedurals, .render, .sim, .tracking).
#include <embree3/rtcore.h>
#include <nanobind/nanobind.h>

namespace nb = nanobind;

namespace celhair {
void bind_procedurals(nb::module_& m);
void bind_render(nb::module_& m);
void bind_sim(nb::module_& m);
void bind_tracking(nb::module_& m);
}  // namespace celhair

NB_MODULE(_core, m) {
  m.doc() = "celhair's C++ kernels (Embree " RTC_VERSION_STRING ").";
  m.attr("embree_version") = RTC_VERSION_STRING;
  nb::module_ procedurals = m.def_submodule("procedurals");
  nb::module_ render = m.def_submodule("render");
  nb::module_ sim = m.def_submodule("sim");
  nb::module_ tracking = m.def_submodule("tracking");
  celhair::bind_procedurals(procedurals);
  celhair::bind_render(render);
  celhair::bind_sim(sim);
  celhair::bind_tracking(tracking);
}
