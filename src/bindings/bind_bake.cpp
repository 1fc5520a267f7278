// Bindings for the self-shadow bake (src/bake).
#include "bake/bake.hpp"
#include "bindings/ndarray_util.hpp"
#include "bake/point_lengths.hpp"

#include <nanobind/stl/optional.h>

#include <algorithm>
#include <optional>
#include <string>

namespace nb = nanobind;
using namespace hairusd;
using namespace hairusd::bind;

namespace {

// Output arrays handed in are written through their data pointers even though they come in
// read-only: they are meant to be USD's own fresh VtArrays (Vt.Vec3fArray(N), Vt.FloatArray(N)),
// which export their buffers read-only only because USD cannot tell they are not shared yet; the
// bake layer then takes those arrays as they are instead of a copy made by Vt's FromNumpy.
template <class T>
T* output_buffer(const std::optional<In<T>>& a, size_t size, const char* what) {
    if (!a) return nullptr;
    require(a->size() == size, std::string("bake_self_shadow: ") + what + " has the wrong size");
    return const_cast<T*>(a->data());
}

nb::dict bake_self_shadow_py(In<float> points, In<float> weights, In<float> skin_triangles, int resolution,
                             int directions, int padding, bool debug, std::optional<In<float>> out_normals,
                             std::optional<In<float>> out_depth) {
    require(points.size() == 0 || (points.ndim() == 2 && points.shape(1) == 3),
            "bake_self_shadow: points must be float32[N, 3]");
    const size_t N = points.size() == 0 ? 0 : points.shape(0);
    require(weights.size() == N, "bake_self_shadow: weights must be float32[N], one per point");
    require(skin_triangles.size() == 0 ||
                (skin_triangles.ndim() == 3 && skin_triangles.shape(1) == 3 && skin_triangles.shape(2) == 3),
            "bake_self_shadow: skin_triangles must be float32[T, 3, 3]");
    const size_t T = skin_triangles.size() / 9;
    BakeParams params;
    params.resolution = resolution;
    params.directions = directions;
    params.padding = padding;
    params.debug = debug;
    require(bool(out_normals) == bool(out_depth), "bake_self_shadow: give both out_normals and out_depth, or neither");
    float* normals_out = output_buffer(out_normals, N * 3, "out_normals");
    float* depth_out = output_buffer(out_depth, N, "out_depth");
    std::vector<float> normals(normals_out ? 0 : N * 3), depth(depth_out ? 0 : N);
    if (!normals_out) normals_out = normals.data(), depth_out = depth.data();
    BakeResult r;
    {
        nb::gil_scoped_release release;
        r = bake_self_shadow(points.data(), weights.data(), N, skin_triangles.data(), T, params, normals_out,
                             depth_out);
    }
    nb::dict d;
    if (!out_normals) {
        d["normals"] = to_numpy(std::move(normals), {N, size_t(3)});
        d["depth"] = to_numpy(std::move(depth), {N});
    }
    d["grid"] = nb::make_tuple(r.grid[0], r.grid[1], r.grid[2]);
    d["origin"] = nb::make_tuple(r.origin[0], r.origin[1], r.origin[2]);
    d["voxel_size"] = r.voxel_size;
    d["skin_voxels"] = r.skin_voxels;
    d["inside_voxels"] = r.inside_voxels;
    d["enclosed_points"] = r.enclosed_points;
    d["fallback_points"] = r.fallback_points;
    d["skin_points"] = r.skin_points;
    d["invalid_points"] = r.invalid_points;
    d["max_depth"] = r.max_depth;
    d["directions"] = r.directions;
    d["active_voxels"] = r.active_voxels;
    if (debug) {
        const size_t A = r.debug_voxels.size(), K = size_t(r.directions);
        d["voxel_index"] = to_numpy(std::move(r.debug_voxels), {A});
        d["voxel_tau"] = to_numpy(std::move(r.debug_tau), {A, K});
        d["voxel_normal"] = to_numpy(std::move(r.debug_normal), {A, size_t(3)});
        d["voxel_depth"] = to_numpy(std::move(r.debug_depth), {A});
    }
    return d;
}

Out<float> bake_directions_py(int k) {
    require(k >= 1 && k <= kMaxBakeDirections, "bake_directions: k must be in 1..8192");
    std::vector<double> d = bake_directions(k);
    std::vector<float> f(d.begin(), d.end());
    return to_numpy(std::move(f), {size_t(k), size_t(3)});
}

}  // namespace

void bind_bake(nb::module_& m) {
    m.def("bake_self_shadow", &bake_self_shadow_py, nb::arg("points"), nb::arg("weights"),
          nb::arg("skin_triangles"), nb::arg("resolution"), nb::arg("directions"), nb::arg("padding") = 2,
          nb::arg("debug") = false, nb::arg("out_normals") = nb::none(), nb::arg("out_depth") = nb::none(),
          "Self-shadow bake: per point a unit escape normal and the optical depth (absolute, not\n"
          "normalised) along it. weights: hair area per point (segment length x width).\n"
          "out_normals (N*3 floats) and out_depth (N floats), when given, receive the results instead\n"
          "(written even when the arrays are read-only: meant for fresh VtArrays) and the dict then\n"
          "has no normals and depth.\n"
          "Returns a dict: normals, depth, grid, origin, voxel_size, skin_voxels, inside_voxels,\n"
          "enclosed_points, fallback_points, skin_points, invalid_points, max_depth, directions,\n"
          "active_voxels; with debug=True also voxel_index (canonical x + nx*(y + ny*z)),\n"
          "voxel_tau [A, K] (inf: no escape), voxel_normal, voxel_depth (-1: no escape).");
    m.def("scale_into_unit", [](In<float> values, float factor) {
        // in place, the same float32 arithmetic as numpy's values *= factor; np.clip(values, 0, 1)
        // for finite values; written through a read-only array as bake_self_shadow's outputs are
        float* v = const_cast<float*>(values.data());
        const size_t n = values.size();
        nb::gil_scoped_release release;
        for (size_t i = 0; i < n; ++i) v[i] = std::min(std::max(v[i] * factor, 0.f), 1.f);
    }, nb::arg("values"), nb::arg("factor"),
       "values = clip(values * factor, 0, 1) in place (finite values; the bake's depth normalisation).");
    m.def("bake_directions", &bake_directions_py, nb::arg("k"),
          "The k deterministic unit directions (Fibonacci sphere) the bake sweeps, float32[k, 3].");
    m.def("point_length_shares", [](In<float> points, In<int32_t> counts) {
        const size_t total = checked_point_total(points, counts, "point_length_shares");
        std::vector<float> out(static_cast<size_t>(total));
        {
            nb::gil_scoped_release release;
            point_length_shares(points.data(), counts.data(), counts.size(), out.data());
        }
        return to_numpy(std::move(out), {size_t(total)});
    }, nb::arg("points"), nb::arg("counts"),
       "Per control point: half the length of the polyline segments touching it (never across curves).");
    m.def("point_hair_areas", [](In<float> points, In<int32_t> counts, In<float> widths, float scale) {
        const size_t total = checked_point_total(points, counts, "point_hair_areas");
        require(widths.size() == total, "widths must have one value per point");
        std::vector<float> out(static_cast<size_t>(total));
        {
            nb::gil_scoped_release release;
            point_hair_areas(points.data(), counts.data(), counts.size(), widths.data(), scale, out.data());
        }
        return to_numpy(std::move(out), {size_t(total)});
    }, nb::arg("points"), nb::arg("counts"), nb::arg("widths"), nb::arg("scale"),
       "The bake's hair area per control point in one pass: point_length_shares x max(widths, 0) x scale\n"
       "(float32, the same values as doing it in numpy).");
}
