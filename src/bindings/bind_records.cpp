// Bindings for the records the core's stages share (common/records.hpp): the view, the lights in
// camera space, the tessellation options, and each stage's stats, as typed classes. Every field a
// caller gives is required: the defaults are the schema's and the Python options'.
#include <nanobind/stl/array.h>
#include <nanobind/stl/string.h>

#include <array>
#include <string>

#include "bindings/ndarray_util.hpp"
#include "common/records.hpp"
#include "tessellate/hair_input.hpp"

namespace nb = nanobind;
using namespace hairusd;
using namespace hairusd::bind;

namespace {

Vec3 vec3(const std::array<float, 3>& a) { return {a[0], a[1], a[2]}; }
std::array<float, 3> arr3(const Vec3& v) { return {v.x, v.y, v.z}; }

void bind_view(nb::module_& m) {
    nb::class_<ViewParams>(m, "View", "The camera's projection to pixels, as every projecting core call takes it: "
                                      "pixel = (cx + sx X / D, cy - sy Y / D), D = -Z (perspective) or 1 (ortho).")
        .def("__init__", [](ViewParams* v, int width, int height, double sx, double sy, double cx, double cy,
                            bool ortho, double near_clip, double far_clip) {
            require(width >= 1 && height >= 1, "View: width and height must be at least 1");
            new (v) ViewParams{width, height, sx, sy, cx, cy, ortho, near_clip, far_clip};
        }, nb::arg("width"), nb::arg("height"), nb::arg("sx"), nb::arg("sy"), nb::arg("cx"), nb::arg("cy"),
           nb::arg("ortho"), nb::arg("near"), nb::arg("far"))
        .def_ro("width", &ViewParams::width)
        .def_ro("height", &ViewParams::height)
        .def_ro("sx", &ViewParams::sx)
        .def_ro("sy", &ViewParams::sy)
        .def_ro("cx", &ViewParams::cx)
        .def_ro("cy", &ViewParams::cy)
        .def_ro("ortho", &ViewParams::ortho)
        .def_ro("near", &ViewParams::near_clip)
        .def_ro("far", &ViewParams::far_clip);
}

void bind_light(nb::module_& m) {
    nb::class_<LightParams>(m, "Light", "One light sample in camera space: kind 0 distant, 1 sphere, 2 rect, 3 disk, "
                                        "4 dome, 5 cylinder; group: the authored light it belongs to (0: the key); the shaping fields\n"
                                        "default to an unshaped light (records.hpp).")
        .def("__init__", [](LightParams* l, int kind, std::array<float, 3> direction, std::array<float, 3> position,
                            std::array<float, 3> radiance, float area, int group, bool shadow, float cone_lo,
                            float cone_scale, float focus) {
            require(kind >= 0 && kind <= 5, "Light: kind must be 0 (distant) .. 5 (cylinder), not " + std::to_string(kind));
            require(group >= 0, "Light: group must be >= 0, not " + std::to_string(group));
            require(focus >= 0.f && cone_scale > 0.f, "Light: focus must be >= 0 and cone_scale > 0");
            new (l) LightParams{LightKind(kind), vec3(direction), vec3(position), vec3(radiance), area, group, shadow,
                                cone_lo, cone_scale, focus};
        }, nb::arg("kind"), nb::arg("direction"), nb::arg("position"), nb::arg("radiance"), nb::arg("area"),
           nb::arg("group") = LightParams{}.group, nb::arg("shadow") = LightParams{}.shadow,
           nb::arg("cone_lo") = LightParams{}.cone_lo, nb::arg("cone_scale") = LightParams{}.cone_scale,
           nb::arg("focus") = LightParams{}.focus)
        .def_prop_ro("kind", [](const LightParams& l) { return int(l.kind); })
        .def_prop_ro("direction", [](const LightParams& l) { return arr3(l.direction); })
        .def_prop_ro("position", [](const LightParams& l) { return arr3(l.position); })
        .def_prop_ro("radiance", [](const LightParams& l) { return arr3(l.radiance); })
        .def_ro("area", &LightParams::area)
        .def_ro("group", &LightParams::group)
        .def_ro("shadow", &LightParams::shadow)
        .def_ro("cone_lo", &LightParams::cone_lo)
        .def_ro("cone_scale", &LightParams::cone_scale)
        .def_ro("focus", &LightParams::focus);
}

void bind_options(nb::module_& m) {
    nb::class_<TessellateOptions>(m, "TessellateOptions", "How finely the tessellation cuts curves into ribbon pieces.")
        .def("__init__", [](TessellateOptions* o, float tolerance_px, float max_piece_px, float min_width_px,
                            bool adaptive, int fixed_subdivisions) {
            new (o) TessellateOptions{tolerance_px, max_piece_px, min_width_px, adaptive, fixed_subdivisions};
        }, nb::arg("tolerance_px"), nb::arg("max_piece_px"), nb::arg("min_width_px"), nb::arg("adaptive"),
           nb::arg("fixed_subdivisions"))
        .def_ro("tolerance_px", &TessellateOptions::tolerance_px)
        .def_ro("max_piece_px", &TessellateOptions::max_piece_px)
        .def_ro("min_width_px", &TessellateOptions::min_width_px)
        .def_ro("adaptive", &TessellateOptions::adaptive)
        .def_ro("fixed_subdivisions", &TessellateOptions::fixed_subdivisions)
        .def_ro("max_subdivisions", &TessellateOptions::max_subdivisions);
}

void bind_stats(nb::module_& m) {
    nb::class_<TessellateStats>(m, "TessellateStats", "What one tessellate call drew, summed over its curves.")
        .def(nb::init<>())
        .def_ro("curves_drawn", &TessellateStats::curves_drawn)
        .def_ro("samples", &TessellateStats::samples)
        .def_ro("segments", &TessellateStats::segments)
        .def_ro("clipped_samples", &TessellateStats::clipped_samples)
        .def_ro("curves_occluded", &TessellateStats::curves_occluded)
        .def_ro("curves_occluded_early", &TessellateStats::curves_occluded_early);
    nb::class_<FilterStats>(m, "FilterStats", "One scene filter's pass over one prim's curves.")
        .def(nb::init<>())
        .def_ro("dropped", &FilterStats::dropped)
        .def_ro("faded", &FilterStats::faded)
        .def_ro("no_data", &FilterStats::no_data)
        .def_ro("judged", &FilterStats::judged)
        .def_ro("fraction_sum", &FilterStats::fraction_sum)
        .def_prop_ro("mean_fraction", [](const FilterStats& s) { return s.judged ? s.fraction_sum / double(s.judged) : 1.0; },
                     "lod: the mean keep fraction over the hairs it judged (1 with none)");
    nb::class_<SkinShadowStats>(m, "SkinShadowStats", "The skin-normal self-shadow model's figures for one prim.")
        .def(nb::init<>())
        .def_ro("scale", &SkinShadowStats::scale)
        .def_ro("root_density", &SkinShadowStats::root_density)
        .def_ro("mean_hair_area", &SkinShadowStats::mean_hair_area)
        .def_ro("mean_root_spacing", &SkinShadowStats::mean_root_spacing)
        .def_ro("skin_radius", &SkinShadowStats::skin_radius)
        .def_ro("mean_height", &SkinShadowStats::mean_height)
        .def_ro("skin_normal_curves", &SkinShadowStats::skin_normal_curves)
        .def_ro("segment_normal_curves", &SkinShadowStats::segment_normal_curves)
        .def_ro("fallback_curves", &SkinShadowStats::fallback_curves);
}

}  // namespace

void bind_records(nb::module_& m) {
    bind_view(m);
    bind_light(m);
    bind_options(m);
    bind_stats(m);
}
