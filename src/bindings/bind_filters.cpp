// Bindings for the render-time scene filters and the texture lookups (src/filters).
#include <nanobind/stl/optional.h>
#include <nanobind/stl/variant.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <optional>
#include <variant>
#include <string>

#include "bindings/ndarray_util.hpp"
#include "common/uninit.hpp"
#include "bindings/hair_batch.hpp"
#include "filters/filters.hpp"
#include "filters/texture.hpp"

namespace nb = nanobind;
using namespace hairusd;
using namespace hairusd::bind;

namespace {

// The filters' view of a hair batch: its points, topology and widths, with the per-curve width
// multiplier `width_scale` (hairtype widthScale x earlier filters').
FilterCurves curves_of(const HairBatch& hair, const std::optional<In<float>>& width_scale, float fallback_width_px) {
    const HairInput& h = hair.raw();
    FilterCurves in;
    in.topo = h.topo;
    in.points = h.points;
    in.counts = h.counts;
    in.curves = h.curves;
    in.point_count = hair.points();
    std::copy(h.to_camera, h.to_camera + 16, in.to_camera);
    in.widths = h.widths;
    in.width_scale = optional_per_curve(width_scale, in.curves, "width_scale");
    in.fallback_width_px = fallback_width_px;
    return in;
}

std::vector<float> weights_of(const std::optional<In<float>>& weight, size_t curves) {
    if (!weight || weight->size() == 0) return std::vector<float>(curves, 1.f);
    require(weight->size() == curves, "weight must have shape (" + std::to_string(curves) +
                                          ",), one value per curve, got " + std::to_string(weight->size()) + " values");
    return std::vector<float>(weight->data(), weight->data() + curves);
}

nb::tuple clip_py(const HairBatch& hair, const ViewParams& view, double margin_px,
                  std::optional<In<float>> width_scale, std::optional<In<float>> weight) {
    // hair without widths is judged 1 px wide: the caller's margin covers any wider fallback
    FilterCurves in = curves_of(hair, width_scale, 1.f);
    std::vector<float> w = weights_of(weight, in.curves);
    ClipParams p;
    p.margin_px = margin_px;
    FilterStats st;
    {
        nb::gil_scoped_release release;
        clip_curves(in, view, p, w.data(), st);
    }
    const size_t C = in.curves;
    return nb::make_tuple(to_numpy(std::move(w), {C}), st);
}

nb::tuple cull_py(const HairBatch& hair, const ViewParams& view, In<float> ss_normal, float fade, float cull,
                  bool mean_normal, std::optional<In<float>> fade_deg, std::optional<In<float>> cull_deg,
                  std::optional<In<float>> weight, std::optional<In<float>> depth,
                  std::variant<In<float>, float> optical, float max_visibility) {
    FilterCurves in = curves_of(hair, std::nullopt, 1.f);
    require(ss_normal.size() == in.point_count * 3, "cull_curves: ss_normal must be float32 (" +
                                                        std::to_string(in.point_count) + ", 3), one per control point");
    std::vector<float> w = weights_of(weight, in.curves);
    CullParams p;
    p.fade_deg = optional_per_curve(fade_deg, in.curves, "fade_deg");
    p.cull_deg = optional_per_curve(cull_deg, in.curves, "cull_deg");
    p.fade_const = fade;
    p.cull_const = cull;
    p.mean_normal = mean_normal;
    if (depth) {
        require(depth->size() == in.point_count, "cull_curves: depth must be float32 (" +
                                                     std::to_string(in.point_count) + ",), one per control point");
        require(max_visibility > 0.f && max_visibility <= 1.f, "cull_curves: max_visibility must be in (0, 1]");
        p.depth = depth->data();
        if (const float* one = std::get_if<float>(&optical))
            p.optical_const = *one;
        else
            p.optical = optional_per_curve(std::optional<In<float>>(std::get<In<float>>(optical)), in.curves, "optical");
        p.max_visibility = max_visibility;
    }
    FilterStats st;
    {
        nb::gil_scoped_release release;
        cull_curves(in, ss_normal.data(), view, p, w.data(), st);
    }
    const size_t C = in.curves;
    return nb::make_tuple(to_numpy(std::move(w), {C}), st);
}

nb::tuple lod_py(const HairBatch& hair, const ViewParams& view, const LodParams& p, float fallback_width_px,
                 std::optional<In<float>> width_scale, std::optional<In<float>> weight) {
    FilterCurves in = curves_of(hair, width_scale, fallback_width_px);
    std::vector<float> w = weights_of(weight, in.curves);
    UninitVector<float> scale(in.curves), frac(in.curves);  // lod_curves writes every curve's
    FilterStats st;
    {
        nb::gil_scoped_release release;
        lod_curves(in, view, p, w.data(), scale.data(), frac.data(), st);
    }
    const size_t C = in.curves;
    return nb::make_tuple(to_numpy(std::move(w), {C}), to_numpy(std::move(scale), {C}),
                          to_numpy(std::move(frac), {C}), st);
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
    nb::class_<LodParams>(m, "LodParams", "The hair-count LOD's settings (FilterSettings.lod_*).")
        .def("__init__", [](LodParams* p, float hairs_per_pixel, float max_width_px, float band, float min_fraction,
                            int cell_px, uint64_t seed) {
            new (p) LodParams{hairs_per_pixel, max_width_px, band, min_fraction, cell_px, seed};
        }, nb::arg("hairs_per_pixel"), nb::arg("max_width_px"), nb::arg("band"), nb::arg("min_fraction"),
           nb::arg("cell_px"), nb::arg("seed"))
        .def_ro("hairs_per_pixel", &LodParams::hairs_per_pixel)
        .def_ro("max_width_px", &LodParams::max_width_px)
        .def_ro("band", &LodParams::band)
        .def_ro("min_fraction", &LodParams::min_fraction)
        .def_ro("cell_px", &LodParams::cell_px)
        .def_ro("seed", &LodParams::seed);
    m.def("clip_curves", &clip_py, nb::arg("hair"), nb::arg("view"), nb::arg("margin_px"),
          nb::arg("width_scale").none() = nb::none(), nb::arg("weight").none() = nb::none(),
          "Frustum clipping of whole hairs (cubic hull + widths): returns (weight, FilterStats); "
          "clipped hairs get weight 0.");
    m.def("cull_curves", &cull_py, nb::arg("hair"), nb::arg("view"), nb::arg("ss_normal"), nb::arg("fade"),
          nb::arg("cull"), nb::arg("mean_normal"), nb::arg("fade_deg").none() = nb::none(),
          nb::arg("cull_deg").none() = nb::none(), nb::arg("weight").none() = nb::none(),
          nb::arg("depth").none() = nb::none(), nb::arg("optical") = 0.f, nb::arg("max_visibility") = 1.f,
          "Hair culling by the self-shadow normal against the view direction, two angles (per-curve fade_deg "
          "and cull_deg where given, else fade and cull): (weight, FilterStats). With depth (the baked depth "
          "per point), only as far as the hair is hidden: the factor scales by max(0, 1 - V / max_visibility), "
          "V the sphere model's mean transmittance towards the eye at optical depth scale optical (per curve, "
          "or one value for all).");
    m.def("lod_curves", &lod_py, nb::arg("hair"), nb::arg("view"), nb::arg("params"), nb::arg("fallback_width_px"),
          nb::arg("width_scale").none() = nb::none(), nb::arg("weight").none() = nb::none(),
          "Hair-count LOD by projected density: (weight, width_scale, keep_fraction, FilterStats).");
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
