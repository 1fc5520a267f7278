// The view dict that Python's render.view.View.core_params() hands to the core, for every binding
// that projects (render, filters).
#pragma once
#include <nanobind/nanobind.h>

#include "bindings/ndarray_util.hpp"
#include "common/view.hpp"

namespace hairusd::bind {

inline ViewParams view_from_dict(const nanobind::dict& d) {
    namespace nb = nanobind;
    ViewParams v;
    v.width = nb::cast<int>(d["width"]);
    v.height = nb::cast<int>(d["height"]);
    v.sx = nb::cast<double>(d["sx"]);
    v.sy = nb::cast<double>(d["sy"]);
    v.cx = nb::cast<double>(d["cx"]);
    v.cy = nb::cast<double>(d["cy"]);
    v.ortho = nb::cast<bool>(d["ortho"]);
    v.near_clip = nb::cast<double>(d["near"]);
    v.far_clip = nb::cast<double>(d["far"]);
    require(v.width >= 1 && v.height >= 1, "view resolution must be at least 1x1");
    return v;
}

}  // namespace hairusd::bind
