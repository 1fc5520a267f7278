// Bindings for the "skin normal" self-shadow model (src/shading/skin_shadow).
#include <nanobind/stl/optional.h>

#include <algorithm>
#include <optional>
#include <string>

#include "bindings/ndarray_util.hpp"
#include "common/records.hpp"
#include "shading/skin_shadow.hpp"

namespace nb = nanobind;
using namespace hairusd;
using namespace hairusd::bind;

namespace {

nb::tuple skin_shadow_py(In<float> points, In<int32_t> counts, std::optional<In<float>> widths,
                        std::optional<In<float>> root_normals, size_t density_samples,
                        std::optional<In<float>> root_curvature) {
    const size_t N = checked_point_total(points, counts, "skin_shadow"), C = counts.size();
    const float* w = nullptr;
    if (widths && widths->size() != 0) {
        require(widths->size() == N, "skin_shadow: widths must be float32[N], one per point");
        w = widths->data();
    }
    const float* rn = nullptr;
    if (root_normals && root_normals->size() != 0) {
        require(root_normals->size() == C * 3, "skin_shadow: root_normals must be float32[C, 3], one per curve");
        rn = root_normals->data();
    }
    const float* rk = nullptr;
    if (root_curvature && root_curvature->size() != 0) {
        require(root_curvature->size() == C, "skin_shadow: root_curvature must be float32[C], one per curve");
        rk = root_curvature->data();
    }
    std::vector<float> normal(N * 3), depth(N);
    SkinShadowStats st;
    {
        nb::gil_scoped_release release;
        st = skin_shadow(points.data(), counts.data(), C, w, rn, normal.data(), depth.data(), density_samples, rk);
    }
    return nb::make_tuple(to_numpy(std::move(normal), {N, size_t(3)}), to_numpy(std::move(depth), {N}), st);
}

Out<int64_t> nearest_points_py(In<float> points, In<float> queries, int max_rings) {
    require(points.size() % 3 == 0 && queries.size() % 3 == 0,
            "nearest_points: points and queries must be float32[*, 3]");
    const size_t n = points.size() / 3, q = queries.size() / 3;
    std::vector<int64_t> out(q, -1);
    {
        nb::gil_scoped_release release;
        nearest_points(points.data(), n, queries.data(), q, out.data(), max_rings);
    }
    return to_numpy(std::move(out), {q});
}

}  // namespace

void bind_skin_shadow(nb::module_& m) {
    m.def("skin_shadow", &skin_shadow_py, nb::arg("points"), nb::arg("counts"), nb::arg("widths").none() = nb::none(),
          nb::arg("root_normals").none() = nb::none(), nb::arg("density_samples") = 20000,
          nb::arg("root_curvature").none() = nb::none(),
          "The skin-normal self-shadow model per control point: normals float32[N, 3] (the skin normal at\n"
          "each hair's root: root_normals[C, 3], else the direction of its first non-degenerate segment) and\n"
          "depth float32[N] (the share of the hair's width x length above the point's height along the normal,\n"
          "thinned by (R / (R + height))^2: 1 at the root, 0 at the tip), with scale (the optical depth at\n"
          "depth 1: (pi/4) x root density x the mean thinned hair area; the density from the roots within\n"
          "2.5-4x the mean nearest-root distance of each sampled root (density_samples of them); 1/R, the\n"
          "skin's curvature under each root, from root_curvature[C] where given and finite, else from the\n"
          "normals of neighbouring roots; 1 without widths) and counts of where each curve's normal came\n"
          "from (SkinShadowStats). Returns (normals, depth, stats).");
    m.def("nearest_points", &nearest_points_py, nb::arg("points"), nb::arg("queries"), nb::arg("max_rings") = 8,
          "For each query (float32[Q, 3]) the index of the nearest row of points (float32[N, 3]), int64[Q];\n"
          "-1 where none lies within max_rings cells of the hash grid.");
}
