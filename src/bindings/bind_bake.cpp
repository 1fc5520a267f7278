// Bindings for the self-shadow bake (src/bake): the whole bake through typed records (BakeInputs,
// BakeOptions in; BakeOutput with BakeStats and, for debugging, BakeDebug out), and each of its
// stages on its own (bake_grid ... bake_interpolate over a BakeGrid), so that a stage can be
// tested or reused without the others. Arrays of the wrong shape are refused with a ValueError
// that names the argument and the shape expected.
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <optional>
#include <string>
#include <vector>

#include "bake/active.hpp"
#include "bake/bake.hpp"
#include "bake/deposit.hpp"
#include "bake/estimator.hpp"
#include "bake/grid.hpp"
#include "bake/interpolate.hpp"
#include "bake/point_lengths.hpp"
#include "bake/skin.hpp"
#include "bake/sweep.hpp"
#include "bindings/ndarray_util.hpp"

namespace nb = nanobind;
using namespace hairusd;
using namespace hairusd::bind;

namespace {

// ---- shape checks -----------------------------------------------------------------------------

constexpr int64_t kAny = -1;  // a dimension of any size

template <class Shape>
std::string shape_text(const Shape& s, size_t ndim) {
    std::string out = "(";
    for (size_t i = 0; i < ndim; ++i) {
        if (i) out += ", ";
        out += s[i] == kAny ? std::string("N") : std::to_string(s[i]);
    }
    return out + (ndim == 1 ? ",)" : ")");
}

// Throws ValueError "fn: name must be <what> of shape (...), got (...)" unless a has that shape.
template <class T>
void require_shape(const In<T>& a, std::initializer_list<int64_t> shape, const char* fn, const char* name,
                   const char* what) {
    bool ok = a.ndim() == shape.size();
    for (size_t i = 0; ok && i < shape.size(); ++i) {
        const int64_t want = shape.begin()[i];
        ok = want == kAny || int64_t(a.shape(i)) == want;
    }
    if (ok) return;
    std::vector<int64_t> got(a.ndim());
    for (size_t i = 0; i < a.ndim(); ++i) got[i] = int64_t(a.shape(i));
    throw std::invalid_argument(std::string(fn) + ": " + name + " must be " + what + " of shape " +
                                shape_text(shape.begin(), shape.size()) + ", got " + shape_text(got, got.size()));
}

// A per-voxel array over grid g: shape (nz, ny, nx).
template <class T>
void require_voxels(const In<T>& a, const BakeGrid& g, const char* fn, const char* name, const char* what) {
    require_shape(a, {g.n[2], g.n[1], g.n[0]}, fn, name, what);
}

std::vector<size_t> voxel_shape(const BakeGrid& g) { return {size_t(g.n[2]), size_t(g.n[1]), size_t(g.n[0])}; }

// A numpy bool array that owns v (0 / 1 bytes).
nb::ndarray<nb::numpy, bool> bool_numpy(std::vector<uint8_t>&& v, std::initializer_list<size_t> shape) {
    auto* heap = new std::vector<uint8_t>(std::move(v));
    nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<uint8_t>*>(p); });
    return nb::ndarray<nb::numpy, bool>(reinterpret_cast<bool*>(heap->data()), shape.size(), shape.begin(), owner);
}

// ---- records ----------------------------------------------------------------------------------

// The bake's input arrays, checked once: points float32[N, 3], weights float32[N] (hair area per
// point), skin_triangles float32[T, 3, 3] (world space).
struct BakeInputs {
    In<float> points, weights, skin_triangles;
    size_t n = 0, t = 0;

    BakeInputs(In<float> p, In<float> w, std::optional<In<float>> tris) : points(p), weights(w) {
        require_shape(points, {kAny, 3}, "BakeInputs", "points", "float32");
        n = points.shape(0);
        require_shape(weights, {int64_t(n)}, "BakeInputs", "weights", "float32, one per point,");
        if (tris) {
            skin_triangles = *tris;
            require_shape(skin_triangles, {kAny, 3, 3}, "BakeInputs", "skin_triangles", "float32");
            t = skin_triangles.shape(0);
        }
    }
    const float* triangle_data() const { return t ? skin_triangles.data() : nullptr; }
};

// With BakeOptions.debug: the per-active-voxel arrays of BakeDebug, as numpy arrays.
struct BakeDebugPy {
    nb::object voxel_index, voxel_tau, voxel_normal, voxel_depth;
};

struct BakeOutput {
    nb::object normals, depth;  // None when written into out_normals / out_depth
    BakeStats stats;
    nb::object debug;  // BakeDebug, or None
};

// Output arrays handed in are written through their data pointers even though they come in
// read-only: they are meant to be USD's own fresh VtArrays (Vt.Vec3fArray(N), Vt.FloatArray(N)),
// which export their buffers read-only only because USD cannot tell they are not shared yet; the
// bake layer then takes those arrays as they are instead of a copy made by Vt's FromNumpy.
float* output_buffer(const std::optional<In<float>>& a, std::initializer_list<int64_t> shape, const char* name) {
    if (!a) return nullptr;
    require_shape(*a, shape, "bake_self_shadow", name, "float32");
    return const_cast<float*>(a->data());
}

BakeOutput bake_self_shadow_py(const BakeInputs& in, std::optional<BakeParams> given, std::optional<In<float>> out_normals,
                               std::optional<In<float>> out_depth) {
    const BakeParams options = given.value_or(BakeParams{});
    const size_t N = in.n;
    require(bool(out_normals) == bool(out_depth), "bake_self_shadow: give both out_normals and out_depth, or neither");
    float* normals_out = output_buffer(out_normals, {int64_t(N), 3}, "out_normals");
    float* depth_out = output_buffer(out_depth, {int64_t(N)}, "out_depth");
    std::vector<float> normals(normals_out ? 0 : N * 3), depth(depth_out ? 0 : N);
    if (!normals_out) normals_out = normals.data(), depth_out = depth.data();
    BakeResult r;
    {
        nb::gil_scoped_release release;
        r = bake_self_shadow(in.points.data(), in.weights.data(), N, in.triangle_data(), in.t, options, normals_out,
                             depth_out);
    }
    BakeOutput out;
    out.normals = nb::none();
    out.depth = nb::none();
    if (!out_normals) {
        out.normals = nb::cast(to_numpy(std::move(normals), {N, size_t(3)}));
        out.depth = nb::cast(to_numpy(std::move(depth), {N}));
    }
    out.stats = r.stats;
    out.debug = nb::none();
    if (options.debug) {
        const size_t A = r.debug.voxels.size(), K = size_t(r.stats.directions);
        BakeDebugPy d;
        d.voxel_index = nb::cast(to_numpy(std::move(r.debug.voxels), {A}));
        d.voxel_tau = nb::cast(to_numpy(std::move(r.debug.tau), {A, K}));
        d.voxel_normal = nb::cast(to_numpy(std::move(r.debug.normal), {A, size_t(3)}));
        d.voxel_depth = nb::cast(to_numpy(std::move(r.debug.depth), {A}));
        out.debug = nb::cast(std::move(d));
    }
    return out;
}

Out<double> bake_directions_py(int k) {
    require(k >= 1 && k <= kMaxBakeDirections,
            "bake_directions: k must be in 1.." + std::to_string(kMaxBakeDirections));
    return to_numpy(bake_directions(k), {size_t(k), size_t(3)});
}

// ---- the stages one by one --------------------------------------------------------------------

BakeGrid make_grid(std::array<int64_t, 3> dims, std::array<double, 3> origin, double voxel_size) {
    BakeGrid g;
    for (int a = 0; a < 3; ++a) {
        require(dims[a] >= 1, "BakeGrid: dims must be at least 1 on every axis");
        require(std::isfinite(origin[a]), "BakeGrid: origin must be finite");
        g.n[a] = dims[a];
        g.origin[a] = origin[a];
    }
    require(std::isfinite(voxel_size) && voxel_size > 0, "BakeGrid: voxel_size must be finite and positive");
    require(g.voxels() <= (int64_t(1) << 31), "BakeGrid: more than 2^31 voxels");
    g.h = voxel_size;
    g.inv_h = 1.0 / g.h;
    return g;
}

BakeGrid bake_grid_py(const BakeInputs& in, std::optional<BakeParams> given) {
    const BakeParams options = given.value_or(BakeParams{});
    check_bake_params(options);
    nb::gil_scoped_release release;
    const PointBounds bounds = point_bounds(in.points.data(), in.weights.data(), in.n);
    require(bounds.valid > 0, "bake_grid: no finite point, so no grid");
    return bake_grid(bounds, options);
}

nb::tuple bake_deposit_py(const BakeGrid& g, const BakeInputs& in) {
    Extinction ex;
    {
        nb::gil_scoped_release release;
        ex = deposit_extinction(g, in.points.data(), in.weights.data(), in.n);
    }
    return nb::make_tuple(to_numpy(std::move(ex.sigma), voxel_shape(g)), to_numpy(std::move(ex.occupancy), voxel_shape(g)));
}

Out<uint8_t> bake_skin_py(const BakeGrid& g, In<float> skin_triangles) {
    require_shape(skin_triangles, {kAny, 3, 3}, "bake_skin", "skin_triangles", "float32");
    SkinVoxels sk;
    {
        nb::gil_scoped_release release;
        sk = skin_voxels(g, skin_triangles.data(), skin_triangles.shape(0));
    }
    return to_numpy(std::move(sk.cls), voxel_shape(g));
}

Out<int64_t> bake_active_py(const BakeGrid& g, In<uint8_t> occupancy) {
    require_voxels(occupancy, g, "bake_active", "occupancy", "uint8 (the deposit's octant bits)");
    ActiveVoxels act;
    {
        nb::gil_scoped_release release;
        act = active_voxels(g, occupancy.data());
    }
    std::vector<int64_t> idx(act.voxels.begin(), act.voxels.end());
    const size_t A = idx.size();
    return to_numpy(std::move(idx), {A});
}

// The active voxels of a list of canonical indices (each once, within the grid).
ActiveVoxels active_from(const BakeGrid& g, const In<int64_t>& active, const char* fn) {
    ActiveVoxels act;
    act.map.assign(size_t(g.voxels()), -1);
    act.voxels.resize(active.shape(0));
    for (size_t i = 0; i < act.voxels.size(); ++i) {
        const int64_t v = active.data()[i];
        if (!(v >= 0 && v < g.voxels())) require(false, std::string(fn) + ": active voxel index outside the grid");
        if (act.map[size_t(v)] >= 0) require(false, std::string(fn) + ": active voxel listed twice");
        act.map[size_t(v)] = int32_t(i);
        act.voxels[i] = uint32_t(v);
    }
    return act;
}

nb::tuple bake_sweep_py(const BakeGrid& g, In<float> sigma, In<float> blocked, In<int64_t> active,
                        In<double> directions) {
    require_voxels(sigma, g, "bake_sweep", "sigma", "float32");
    require_voxels(blocked, g, "bake_sweep", "blocked", "float32");
    require_shape(directions, {kAny, 3}, "bake_sweep", "directions", "float64");
    const size_t K = directions.shape(0);
    require(K >= 1 && K <= size_t(kMaxBakeDirections), "bake_sweep: directions must hold 1.." +
                                                            std::to_string(kMaxBakeDirections) + " directions");
    std::vector<double> dirs(directions.data(), directions.data() + 3 * K);
    for (size_t j = 0; j < K; ++j) {
        const double len = std::sqrt(dirs[3 * j] * dirs[3 * j] + dirs[3 * j + 1] * dirs[3 * j + 1] +
                                     dirs[3 * j + 2] * dirs[3 * j + 2]);
        require(std::fabs(len - 1.0) < 1e-6, "bake_sweep: directions must be unit vectors");
    }
    require_shape(active, {kAny}, "bake_sweep", "active", "int64 voxel indices");
    const size_t A = active.shape(0);
    std::vector<float> tau(A * K);
    std::vector<uint8_t> escapes(A * K);
    {
        nb::gil_scoped_release release;
        const ActiveVoxels act = active_from(g, active, "bake_sweep");
        const std::vector<uint16_t> codes = sweep_directions(g, sigma.data(), blocked.data(), act, dirs);
        for (size_t j = 0; j < K; ++j)
            for (size_t i = 0; i < A; ++i) {
                const uint16_t c = codes[j * A + i];
                tau[i * K + j] = code_tau(uint16_t(c & ~kBlockedBit));
                escapes[i * K + j] = c < kBlockedBit;
            }
    }
    return nb::make_tuple(to_numpy(std::move(tau), {A, K}), bool_numpy(std::move(escapes), {A, K}));
}

nb::tuple bake_estimate_py(In<float> tau, In<bool> escapes) {
    require(tau.ndim() == 2, "bake_estimate: tau must be float32 of shape (A, K)");
    const size_t A = tau.shape(0), K = tau.shape(1);
    require(K >= 1 && K <= size_t(kMaxBakeDirections),
            "bake_estimate: tau must have 1.." + std::to_string(kMaxBakeDirections) + " directions (columns)");
    require_shape(escapes, {int64_t(A), int64_t(K)}, "bake_estimate", "escapes", "bool, like tau,");
    std::vector<float> normals(A * 3), depth(A);
    {
        nb::gil_scoped_release release;
        std::vector<uint16_t> codes(A * K);  // [direction][voxel], as the sweep writes them
        for (size_t i = 0; i < A; ++i)
            for (size_t j = 0; j < K; ++j) {
                const float t = tau.data()[i * K + j];
                require(t >= 0.f && t <= kMaxTau, "bake_estimate: tau must be finite and >= 0");
                codes[j * A + i] = uint16_t(tau_code(t) | (escapes.data()[i * K + j] ? 0u : kBlockedBit));
            }
        std::vector<uint32_t> voxels(A);
        std::iota(voxels.begin(), voxels.end(), 0u);
        const std::vector<uint8_t> free_voxels(A, kVoxelFree);
        const HugeVector<VoxelRec> rec =
            estimate_voxels(A, codes.data(), voxels, free_voxels.data(), bake_directions(int(K)));
        for (size_t i = 0; i < A; ++i) {
            for (int a = 0; a < 3; ++a) normals[3 * i + size_t(a)] = rec[i].n[a];
            depth[i] = voxel_record_depth(rec[i]);
        }
    }
    return nb::make_tuple(to_numpy(std::move(normals), {A, size_t(3)}), to_numpy(std::move(depth), {A}));
}

nb::tuple bake_interpolate_py(const BakeGrid& g, In<float> voxel_normals, In<float> voxel_depth,
                              In<uint8_t> voxel_classes, In<float> points, float max_depth) {
    const char* fn = "bake_interpolate";
    require_shape(voxel_normals, {g.n[2], g.n[1], g.n[0], 3}, fn, "voxel_normals", "float32");
    require_voxels(voxel_depth, g, fn, "voxel_depth", "float32 (< 0: no escape)");
    require_voxels(voxel_classes, g, fn, "voxel_classes", "uint8 (0 free, 1 skin, 2 inside)");
    require_shape(points, {kAny, 3}, fn, "points", "float32");
    const size_t V = size_t(g.voxels()), N = points.shape(0);
    std::vector<float> normals(N * 3), depth(N);
    PointCounts pc;
    {
        nb::gil_scoped_release release;
        HugeVector<VoxelRec> rec(V);  // the records as estimate_voxels writes them
        for (size_t v = 0; v < V; ++v) {
            const uint8_t c = voxel_classes.data()[v];
            require(c <= kVoxelInside, "bake_interpolate: voxel_classes must be 0 (free), 1 (skin) or 2 (inside)");
            const float d = voxel_depth.data()[v];
            for (int a = 0; a < 3; ++a) rec[v].n[a] = voxel_normals.data()[3 * v + size_t(a)];
            rec[v].d = voxel_record_d(d >= 0.f, d, c);
        }
        pc = interpolate_points(g, rec.data(), max_depth, points.data(), N, normals.data(), depth.data());
    }
    return nb::make_tuple(to_numpy(std::move(normals), {N, size_t(3)}), to_numpy(std::move(depth), {N}), pc);
}

// ---- class and function registration ----------------------------------------------------------

void bind_records(nb::module_& m) {
    const BakeParams defaults;
    nb::class_<BakeParams>(m, "BakeOptions", "The bake's settings.")
        .def("__init__", [](BakeParams* p, int resolution, int directions, int padding, bool debug) {
            new (p) BakeParams{resolution, directions, padding, debug};
        }, nb::arg("resolution") = defaults.resolution, nb::arg("directions") = defaults.directions,
           nb::arg("padding") = defaults.padding, nb::arg("debug") = defaults.debug)
        .def_rw("resolution", &BakeParams::resolution, "voxels along the longest axis of the points' box")
        .def_rw("directions", &BakeParams::directions, "Fibonacci-sphere directions swept")
        .def_rw("padding", &BakeParams::padding, "empty voxels around the points' box")
        .def_rw("debug", &BakeParams::debug, "also return the per-voxel results (BakeOutput.debug)")
        .def("__repr__", [](const BakeParams& p) {
            return "BakeOptions(resolution=" + std::to_string(p.resolution) + ", directions=" +
                   std::to_string(p.directions) + ", padding=" + std::to_string(p.padding) +
                   ", debug=" + (p.debug ? "True" : "False") + ")";
        });
    nb::class_<BakeInputs>(m, "BakeInputs",
                           "The bake's input arrays: points float32[N, 3], weights float32[N] (hair area per\n"
                           "point: segment length x width), skin_triangles float32[T, 3, 3] (world space).")
        .def(nb::init<In<float>, In<float>, std::optional<In<float>>>(), nb::arg("points"), nb::arg("weights"),
             nb::arg("skin_triangles") = nb::none())
        .def_prop_ro("point_count", [](const BakeInputs& in) { return in.n; })
        .def_prop_ro("triangle_count", [](const BakeInputs& in) { return in.t; });
    nb::class_<BakeStats>(m, "BakeStats", "What a bake did, beside its per-point results.")
        .def_prop_ro("grid", [](const BakeStats& s) { return nb::make_tuple(s.grid[0], s.grid[1], s.grid[2]); },
                     "voxels per axis (x, y, z)")
        .def_prop_ro("origin", [](const BakeStats& s) { return nb::make_tuple(s.origin[0], s.origin[1], s.origin[2]); })
        .def_ro("voxel_size", &BakeStats::voxel_size)
        .def_ro("skin_voxels", &BakeStats::skin_voxels)
        .def_ro("inside_voxels", &BakeStats::inside_voxels)
        .def_ro("enclosed_points", &BakeStats::enclosed_points)
        .def_ro("fallback_points", &BakeStats::fallback_points)
        .def_ro("skin_points", &BakeStats::skin_points)
        .def_ro("invalid_points", &BakeStats::invalid_points)
        .def_ro("max_depth", &BakeStats::max_depth)
        .def_ro("directions", &BakeStats::directions)
        .def_ro("active_voxels", &BakeStats::active_voxels);
    nb::class_<BakeDebugPy>(m, "BakeDebug",
                            "Per active voxel: voxel_index (canonical x + nx*(y + ny*z)), voxel_tau [A, K] (inf:\n"
                            "no escape), voxel_normal [A, 3], voxel_depth [A] (-1: no escape).")
        .def_ro("voxel_index", &BakeDebugPy::voxel_index)
        .def_ro("voxel_tau", &BakeDebugPy::voxel_tau)
        .def_ro("voxel_normal", &BakeDebugPy::voxel_normal)
        .def_ro("voxel_depth", &BakeDebugPy::voxel_depth);
    nb::class_<BakeOutput>(m, "BakeOutput", "bake_self_shadow's result.")
        .def_ro("normals", &BakeOutput::normals, "float32[N, 3] unit escape normals (None: written into out_normals)")
        .def_ro("depth", &BakeOutput::depth, "float32[N] optical depth, absolute (None: written into out_depth)")
        .def_ro("stats", &BakeOutput::stats)
        .def_ro("debug", &BakeOutput::debug, "BakeDebug with BakeOptions(debug=True), else None");
    nb::class_<BakeGrid>(m, "BakeGrid", "The bake's voxel grid: voxel (x, y, z) spans origin + voxel_size * [x, x+1) x ...")
        .def(nb::new_(&make_grid), nb::arg("dims"), nb::arg("origin"), nb::arg("voxel_size"))
        .def_prop_ro("dims", [](const BakeGrid& g) { return nb::make_tuple(g.n[0], g.n[1], g.n[2]); },
                     "voxels per axis (x, y, z); per-voxel arrays have shape (nz, ny, nx)")
        .def_prop_ro("origin", [](const BakeGrid& g) { return nb::make_tuple(g.origin[0], g.origin[1], g.origin[2]); })
        .def_prop_ro("voxel_size", [](const BakeGrid& g) { return g.h; })
        .def_prop_ro("voxels", &BakeGrid::voxels);
    nb::class_<PointCounts>(m, "BakePointCounts", "What the interpolation met, in points.")
        .def_ro("enclosed", &PointCounts::enclosed)
        .def_ro("fallback", &PointCounts::fallback)
        .def_ro("skin", &PointCounts::skin)
        .def_ro("invalid", &PointCounts::invalid);
}

void bind_stages(nb::module_& m) {
    m.def("bake_grid", &bake_grid_py, nb::arg("inputs"), nb::arg("options") = nb::none(),
          "Stage 1: the grid the bake would use for these inputs (options None: BakeOptions());\n"
          "ValueError without a finite point.");
    m.def("bake_deposit", &bake_deposit_py, nb::arg("grid"), nb::arg("inputs"),
          "Stage 2: (sigma float32[nz, ny, nx], occupancy uint8[nz, ny, nx]): extinction\n"
          "pi/4 * sum(weights) / voxel volume, and per voxel the octants (bit x + 2y + 4z) holding points.");
    m.def("bake_skin", &bake_skin_py, nb::arg("grid"), nb::arg("skin_triangles"),
          "Stage 3: voxel classes uint8[nz, ny, nx]: 0 free, 1 skin (touched by a triangle),\n"
          "2 inside closed skin.");
    m.def("bake_active", &bake_active_py, nb::arg("grid"), nb::arg("occupancy"),
          "Stage 4: the canonical indices (x + nx*(y + ny*z)) of the voxels some point interpolates from.");
    m.def("bake_sweep", &bake_sweep_py, nb::arg("grid"), nb::arg("sigma"), nb::arg("blocked"), nb::arg("active"),
          nb::arg("directions"),
          "Stage 5: per active voxel and unit direction (float64[K, 3]), the optical depth to the grid's\n"
          "exit (bfloat16 precision) and whether the ray escapes the blocked voxels (blocked: float32\n"
          "per voxel, 1 for skin and inside). Returns (tau float32[A, K], escapes bool[A, K]).");
    m.def("bake_estimate", &bake_estimate_py, nb::arg("tau"), nb::arg("escapes"),
          "Stage 6: per voxel, from its tau and escapes over bake_directions(K), the escape normal and\n"
          "depth (normals float32[A, 3], depth float32[A], -1 where nothing escapes; the normal is then\n"
          "the least-tau direction).");
    m.def("bake_interpolate", &bake_interpolate_py, nb::arg("grid"), nb::arg("voxel_normals"),
          nb::arg("voxel_depth"), nb::arg("voxel_classes"), nb::arg("points"), nb::arg("max_depth"),
          "Stage 7: per point the mix of the 8 surrounding voxels' normals and depths (voxel_depth < 0:\n"
          "no escape). Returns (normals float32[N, 3], depth float32[N], BakePointCounts).");
}

}  // namespace

void bind_bake(nb::module_& m) {
    bind_records(m);
    m.def("bake_self_shadow", &bake_self_shadow_py, nb::arg("inputs"), nb::arg("options") = nb::none(),
          nb::arg("out_normals") = nb::none(), nb::arg("out_depth") = nb::none(),
          "Self-shadow bake: per point a unit escape normal and the optical depth (absolute, not\n"
          "normalised) along it (options None: BakeOptions()). out_normals float32[N, 3] and out_depth\n"
          "float32[N], when given, receive the results instead (written even when the arrays are\n"
          "read-only: meant for fresh VtArrays), and BakeOutput.normals and .depth are then None.");
    bind_stages(m);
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
          "The k deterministic unit directions (Fibonacci sphere) the bake sweeps, float64[k, 3].");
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
        require(widths.size() == total, "point_hair_areas: widths must have one value per point");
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
