// The hairusd._core extension module: each concern registers its functions.
#include <nanobind/nanobind.h>

namespace nb = nanobind;

void bind_records(nb::module_& m);
void bind_hair_batch(nb::module_& m);
void bind_tessellate_stages(nb::module_& m);
void bind_curves(nb::module_& m);
void bind_render(nb::module_& m);
void bind_bake(nb::module_& m);
void bind_filters(nb::module_& m);
void bind_skin_shadow(nb::module_& m);

NB_MODULE(_core, m) {
    m.doc() = "hairusd C++ core: curve evaluation, tessellation, shading, raster, bake, scene filters";
    bind_records(m);  // first: the classes that the functions below take
    bind_hair_batch(m);
    bind_curves(m);
    bind_render(m);
    bind_bake(m);
    bind_filters(m);
    bind_skin_shadow(m);
    bind_tessellate_stages(m);
}
