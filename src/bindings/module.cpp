// The hairusd._core extension module: each concern registers its functions.
#include <nanobind/nanobind.h>

#include "common/parallel.hpp"

namespace nb = nanobind;

void bind_records(nb::module_& m);
void bind_hair_batch(nb::module_& m);
void bind_tessellate_stages(nb::module_& m);
void bind_curves(nb::module_& m);
void bind_render(nb::module_& m);
void bind_raster(nb::module_& m);
void bind_bake(nb::module_& m);
void bind_filters(nb::module_& m);
void bind_skin_shadow(nb::module_& m);
void bind_fiber(nb::module_& m);
void bind_shadow(nb::module_& m);
void bind_point_shading(nb::module_& m);

NB_MODULE(_core, m) {
    m.doc() = "hairusd C++ core: curve evaluation, tessellation, shading, raster, bake, scene filters";
    bind_records(m);  // first: the classes that the functions below take
    bind_hair_batch(m);
    bind_curves(m);
    bind_render(m);
    bind_raster(m);
    bind_bake(m);
    bind_filters(m);
    bind_skin_shadow(m);
    bind_tessellate_stages(m);
    bind_fiber(m);
    bind_shadow(m);
    bind_point_shading(m);
    m.def("worker_count", &hairusd::worker_count,
          "Threads the core's parallel loops use: HAIRUSD_THREADS when set to a positive number, else one "
          "per hardware thread (read once per process).");
}
