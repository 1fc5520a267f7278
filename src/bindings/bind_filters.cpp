// Bindings for the render-time scene filters and the texture lookups (src/filters).
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <optional>
#include <string>

#include "bindings/ndarray_util.hpp"
#include "common/uninit.hpp"
#include "bindings/view_params.hpp"
#include "filters/filters.hpp"
#include "filters/texture.hpp"

namespace nb = nanobind;
using namespace hairusd;
using namespace hairusd::bind;

namespace {

FilterCurves curves_of(const In<float>& points, const In<int32_t>& counts, int type, int basis, int wrap,
                       const In<double>& to_camera, const std::optional<In<float>>& widths, int widths_interp,
                       const std::optional<In<float>>& width_scale, float fallback_width_px) {
    require(type >= 0 && type <= 1 && basis >= 0 && basis <= 2 && wrap >= 0 && wrap <= 2, "unknown curve codes");
    require(to_camera.size() == 16, "to_camera must be a 4x4 matrix");
    require(points.size() % 3 == 0, "points must be (N, 3)");
    FilterCurves in;
    in.topo = Topology{CurveType(type), Basis(basis), Wrap(wrap)};
    in.points = points.data();
    in.counts = counts.data();
    in.curves = counts.size();
    in.point_count = points.size() / 3;
    int64_t total = 0;
    for (size_t c = 0; c < in.curves; ++c) {
        require(counts.data()[c] >= 0, "negative curve vertex count");
        total += counts.data()[c];
    }
    require(total == int64_t(in.point_count), "curve vertex counts do not sum to the number of points");
    std::copy(to_camera.data(), to_camera.data() + 16, in.to_camera);
    if (widths && widths->size() > 0) {
        require(widths_interp >= 0 && widths_interp <= 3, "unknown interpolation code");
        in.widths.values = widths->data();
        in.widths.value_count = widths->size();
        in.widths.components = 1;
        in.widths.interp = Interp(widths_interp);
    }
    in.width_scale = optional_per_curve(width_scale, in.curves, "width_scale");
    in.fallback_width_px = fallback_width_px;
    return in;
}

std::vector<float> weights_of(const std::optional<In<float>>& weight, size_t curves) {
    if (!weight || weight->size() == 0) return std::vector<float>(curves, 1.f);
    require(weight->size() == curves, "weight needs one value per curve");
    return std::vector<float>(weight->data(), weight->data() + curves);
}

nb::dict stats_dict(const FilterStats& s) {
    nb::dict d;
    d["dropped"] = s.changed_to_zero;
    d["faded"] = s.faded;
    d["no_data"] = s.no_data;
    d["judged"] = s.judged;
    d["mean_fraction"] = s.judged ? s.fraction_sum / double(s.judged) : 1.0;
    return d;
}

nb::tuple clip_py(In<float> points, In<int32_t> counts, int type, int basis, int wrap, In<double> to_camera,
                  const nb::dict& view, std::optional<In<float>> widths, int widths_interp,
                  std::optional<In<float>> width_scale, std::optional<In<float>> weight, double margin_px) {
    FilterCurves in = curves_of(points, counts, type, basis, wrap, to_camera, widths, widths_interp, width_scale, 1.f);
    ViewParams vp = view_from_dict(view);
    std::vector<float> w = weights_of(weight, in.curves);
    ClipParams p;
    p.margin_px = margin_px;
    FilterStats st;
    {
        nb::gil_scoped_release release;
        clip_curves(in, vp, p, w.data(), st);
    }
    const size_t C = in.curves;
    return nb::make_tuple(to_numpy(std::move(w), {C}), stats_dict(st));
}

nb::tuple cull_py(In<float> points, In<int32_t> counts, int type, int basis, int wrap, In<double> to_camera,
                  const nb::dict& view, In<float> ss_normal, std::optional<In<float>> fade_deg,
                  std::optional<In<float>> cull_deg, float fade, float cull, bool mean_normal,
                  std::optional<In<float>> weight) {
    FilterCurves in = curves_of(points, counts, type, basis, wrap, to_camera, std::nullopt, 0, std::nullopt, 1.f);
    require(ss_normal.size() == in.point_count * 3, "ss_normal must be (N, 3), one per control point");
    ViewParams vp = view_from_dict(view);
    std::vector<float> w = weights_of(weight, in.curves);
    CullParams p;
    p.fade_deg = optional_per_curve(fade_deg, in.curves, "fade_deg");
    p.cull_deg = optional_per_curve(cull_deg, in.curves, "cull_deg");
    p.fade_const = fade;
    p.cull_const = cull;
    p.mean_normal = mean_normal;
    FilterStats st;
    {
        nb::gil_scoped_release release;
        cull_curves(in, ss_normal.data(), vp, p, w.data(), st);
    }
    const size_t C = in.curves;
    return nb::make_tuple(to_numpy(std::move(w), {C}), stats_dict(st));
}

nb::tuple lod_py(In<float> points, In<int32_t> counts, int type, int basis, int wrap, In<double> to_camera,
                 const nb::dict& view, std::optional<In<float>> widths, int widths_interp,
                 std::optional<In<float>> width_scale, std::optional<In<float>> weight, float hairs_per_pixel,
                 float max_width_px, float band, float min_fraction, int cell_px, uint64_t seed,
                 float fallback_width_px) {
    FilterCurves in = curves_of(points, counts, type, basis, wrap, to_camera, widths, widths_interp, width_scale,
                                fallback_width_px);
    ViewParams vp = view_from_dict(view);
    std::vector<float> w = weights_of(weight, in.curves);
    LodParams p;
    p.hairs_per_pixel = hairs_per_pixel;
    p.max_width_px = max_width_px;
    p.band = band;
    p.min_fraction = min_fraction;
    p.cell_px = cell_px;
    p.seed = seed;
    UninitVector<float> scale(in.curves), frac(in.curves);  // lod_curves writes every curve's
    FilterStats st;
    {
        nb::gil_scoped_release release;
        lod_curves(in, vp, p, w.data(), scale.data(), frac.data(), st);
    }
    const size_t C = in.curves;
    return nb::make_tuple(to_numpy(std::move(w), {C}), to_numpy(std::move(scale), {C}),
                          to_numpy(std::move(frac), {C}), stats_dict(st));
}

TextureLevel level_of(const In<float>& texels, int wrap_s, int wrap_t) {
    require(texels.ndim() == 3, "texels must be (height, width, channels)");
    TextureLevel tex;
    tex.texels = texels.data();
    tex.height = int(texels.shape(0));
    tex.width = int(texels.shape(1));
    tex.channels = int(texels.shape(2));
    tex.wrap_s = TexWrap(wrap_s);
    tex.wrap_t = TexWrap(wrap_t);
    return tex;
}

Out<float> texture_py(In<float> texels, In<float> st, int wrap_s, int wrap_t, int first, int count,
                      std::vector<float> fallback) {
    require(st.ndim() == 2 && st.shape(1) == 2, "st must be (n, 2)");
    require(wrap_s >= 0 && wrap_s <= 3 && wrap_t >= 0 && wrap_t <= 3, "unknown wrap mode");
    require(count >= 1 && first >= 0, "channel range");
    require(fallback.empty() || fallback.size() == size_t(count), "fallback needs one value per channel");
    const TextureLevel tex = level_of(texels, wrap_s, wrap_t);
    const size_t n = st.shape(0);
    std::vector<float> out(n * size_t(count), 0.f);
    if (!fallback.empty())
        for (size_t i = 0; i < n; ++i) std::copy(fallback.begin(), fallback.end(), out.begin() + i * count);
    {
        nb::gil_scoped_release release;
        texture_bilinear(tex, st.data(), n, first, count, out.data());
    }
    return to_numpy(std::move(out), {n, size_t(count)});
}

void texture_rows_py(In<float> lo, std::optional<In<float>> hi, double frac, In<float> st, In<int64_t> rows,
                     nb::ndarray<float, nb::c_contig, nb::device::cpu> out, int sample, int wrap_s, int wrap_t,
                     int first, std::vector<float> fallback) {
    require(wrap_s >= 0 && wrap_s <= 3 && wrap_t >= 0 && wrap_t <= 3, "unknown wrap mode");
    require(st.ndim() == 2 && st.shape(1) == 2, "st must be (curves, 2)");
    require(out.ndim() == 3 && out.shape(0) == st.shape(0), "out must be (curves, samples, channels)");
    const int count = int(out.shape(2));
    require(count >= 1 && count <= 4 && first >= 0 && fallback.size() == size_t(count), "channel range and fallback");
    require(sample >= 0 && size_t(sample) < out.shape(1), "sample outside out");
    const int64_t C = int64_t(st.shape(0));
    const int64_t* r = rows.data();
    for (size_t i = 0; i < rows.size(); ++i) require(r[i] >= 0 && r[i] < C, "rows outside st");
    const TextureLevel tlo = level_of(lo, wrap_s, wrap_t);
    TextureLevel thi;
    if (hi) thi = level_of(*hi, wrap_s, wrap_t);
    nb::gil_scoped_release release;
    texture_trilinear_rows(tlo, hi ? &thi : nullptr, frac, st.data(), r, rows.size(), first, count,
                           fallback.data(), out.data() + size_t(sample) * count, out.shape(1) * size_t(count));
}

}  // namespace

void bind_filters(nb::module_& m) {
    m.def("texture_lookup_rows", &texture_rows_py, nb::arg("lo"), nb::arg("hi").none(), nb::arg("frac"),
          nb::arg("st"), nb::arg("rows"), nb::arg("out"), nb::arg("sample"), nb::arg("wrap_s") = 2,
          nb::arg("wrap_t") = 1, nb::arg("first") = 0, nb::arg("fallback") = std::vector<float>{},
          "Trilinear lookups (levels lo and hi, hi's weight frac; hi None: lo alone) of the curves `rows` at "
          "their st (curves, 2), written in place into out[rows, sample, :] (out (curves, samples, channels)).");
    m.def("clip_curves", &clip_py, nb::arg("points"), nb::arg("counts"), nb::arg("type"), nb::arg("basis"),
          nb::arg("wrap"), nb::arg("to_camera"), nb::arg("view"), nb::arg("widths").none() = nb::none(),
          nb::arg("widths_interp") = 0, nb::arg("width_scale").none() = nb::none(),
          nb::arg("weight").none() = nb::none(), nb::arg("margin_px") = 2.0,
          "Frustum clipping of whole hairs (cubic hull + widths): returns (weight, stats); "
          "clipped hairs get weight 0.");
    m.def("cull_curves", &cull_py, nb::arg("points"), nb::arg("counts"), nb::arg("type"), nb::arg("basis"),
          nb::arg("wrap"), nb::arg("to_camera"), nb::arg("view"), nb::arg("ss_normal"),
          nb::arg("fade_deg").none() = nb::none(), nb::arg("cull_deg").none() = nb::none(),
          nb::arg("fade") = 60.f, nb::arg("cull") = 90.f, nb::arg("mean_normal") = true,
          nb::arg("weight").none() = nb::none(),
          "Hair culling by the self-shadow normal against the view direction, two angles: (weight, stats).");
    m.def("lod_curves", &lod_py, nb::arg("points"), nb::arg("counts"), nb::arg("type"), nb::arg("basis"),
          nb::arg("wrap"), nb::arg("to_camera"), nb::arg("view"), nb::arg("widths").none() = nb::none(),
          nb::arg("widths_interp") = 0, nb::arg("width_scale").none() = nb::none(),
          nb::arg("weight").none() = nb::none(), nb::arg("hairs_per_pixel") = 16.f, nb::arg("max_width_px") = 1.f,
          nb::arg("band") = 0.5f, nb::arg("min_fraction") = 0.02f, nb::arg("cell_px") = 4,
          nb::arg("seed") = 0, nb::arg("fallback_width_px") = 1.f,
          "Hair-count LOD by projected density: (weight, width_scale, keep_fraction, stats).");
    m.def("lod_rank", [](In<int64_t> curves, uint64_t seed) {
        std::vector<float> r(curves.size());
        for (size_t i = 0; i < r.size(); ++i) r[i] = lod_rank(uint64_t(curves.data()[i]), seed);
        return to_numpy(std::move(r), {curves.size()});
    }, nb::arg("curves"), nb::arg("seed") = 0, "The stable LOD rank in [0, 1) of each curve index.");
    m.def("lod_threshold", &lod_threshold, nb::arg("fraction"), nb::arg("band"),
          "Rank threshold s for a keep fraction f (expected weight f for small f, every hair at f = 1).");
    m.def("lod_expected", &lod_expected, nb::arg("threshold"), nb::arg("band"),
          "Mean LOD weight over ranks uniform in [0, 1) at this threshold (the width boost is its inverse).");
    m.def("lod_weight", &lod_weight, nb::arg("rank"), nb::arg("threshold"), nb::arg("band"),
          "LOD weight of a hair of this rank: clamp((s - r) / (band s), 0, 1).");
    m.def("cull_factor", &cull_factor, nb::arg("angle"), nb::arg("fade"), nb::arg("cull"),
          "Culling weight at an angle (degrees) between normal and view direction.");
    m.def("texture_lookup", &texture_py, nb::arg("texels"), nb::arg("st"), nb::arg("wrap_s") = 2,
          nb::arg("wrap_t") = 1, nb::arg("first") = 0, nb::arg("count") = 3,
          nb::arg("fallback") = std::vector<float>{},
          "Bilinear lookups of one texture level at USD st (n, 2); wrap 0 black, 1 clamp, 2 periodic, 3 mirror.");
}
