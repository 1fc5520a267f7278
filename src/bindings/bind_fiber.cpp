// Bindings for the physically based fibre model (src/shading/fiber_params, fiber_bsdf, fiber_table):
// the per-hairtype parameter record, the model with its tables, and batch evaluation; and the fibre
// shading of a batch of vertices (shading/fiber_shading.hpp), for its tests.
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <utility>
#include <optional>
#include <string>

#include "bindings/ndarray_util.hpp"
#include "common/parallel.hpp"
#include "shading/fiber_shading.hpp"
#include "shading/fiber_table.hpp"

namespace nb = nanobind;
using namespace hairusd;
using namespace hairusd::bind;

namespace {

using Rgb = std::array<float, 3>;

Rgb to_rgb(const float* v) { return {v[0], v[1], v[2]}; }
void from_rgb(float* dst, const Rgb& v) { std::copy(v.begin(), v.end(), dst); }

FiberParams make_params(FiberAbsorption absorption, float melanin, float melanin_redness, Rgb tint, Rgb color,
                        Rgb sigma_a, float roughness, float radial_roughness, float alpha, float eta,
                        const std::optional<FiberControls>& controls) {
    FiberParams p;
    if (controls) p.controls = *controls;
    p.absorption = absorption;
    p.melanin = melanin;
    p.melanin_redness = melanin_redness;
    from_rgb(p.tint, tint);
    from_rgb(p.color, color);
    from_rgb(p.sigma_a, sigma_a);
    p.roughness = roughness;
    p.radial_roughness = radial_roughness;
    p.alpha = alpha;
    p.eta = eta;
    resolve_fiber(p);  // range checks: ValueError here rather than at the model's build
    return p;
}

// The record's every value, in field order, as a flat tuple of numbers: a key for caches and equality.
nb::tuple controls_key(const FiberControls& c) {
    nb::list out;
    for (const FiberLobeControls& l : c.lobe) {
        for (float v : l.color) out.append(v);
        out.append(l.intensity), out.append(l.shift), out.append(l.width);
    }
    out.append(c.glint_intensity), out.append(c.glint_width), out.append(c.glint_variation);
    return nb::tuple(out);
}

nb::tuple params_key(const FiberParams& p) {
    nb::list out;
    out.append(int(p.absorption)), out.append(p.melanin), out.append(p.melanin_redness);
    for (const float* rgb : {p.tint, p.color, p.sigma_a})
        for (int c = 0; c < 3; ++c) out.append(rgb[c]);
    out.append(p.roughness), out.append(p.radial_roughness), out.append(p.alpha), out.append(p.eta);
    out.append(controls_key(p.controls));
    return nb::tuple(out);
}

// A strand's lobe colours for evaluate / albedo: float32[3, 3] (or [9]), R, TT, TRT RGB; absent: the
// controls'.
FiberStrand strand_of(const std::optional<In<float>>& colors, float random) {
    require(!colors || colors->size() == 9, "FiberModel: lobe_colors must be float32[3, 3] (R, TT, TRT RGB)");
    require(std::isfinite(random) && random >= -0.5f && random <= 0.5f,
            "FiberModel: strand_random must be in [-1/2, 1/2]");
    return FiberStrand{colors ? colors->data() : nullptr, random};
}

// A float32[N, 3] or float32[3] array as direction rows; a single row repeats (stride 0).
DirRows rows_of(const In<float>& a, const char* name, size_t& n) {
    const bool single = (a.ndim() == 1 && a.shape(0) == 3) || (a.ndim() == 2 && a.shape(0) == 1 && a.shape(1) == 3);
    require(single || (a.ndim() == 2 && a.shape(1) == 3),
            std::string("FiberModel.evaluate: ") + name + " must be float32[N, 3] or float32[3]");
    if (single) return DirRows::of_rows(a.data(), 0);
    const size_t rows = a.shape(0);
    require(n == 0 || n == rows, std::string("FiberModel.evaluate: ") + name + " has " + std::to_string(rows) +
                                     " rows, the other directions " + std::to_string(n));
    n = rows;
    return DirRows::of_rows(a.data(), 3);
}

struct Batch {
    DirRows t, l, e;
    size_t n = 0;
};

Batch batch_of(const In<float>& tangents, const In<float>& lights, const In<float>& eyes) {
    Batch b;
    b.t = rows_of(tangents, "tangents", b.n);
    b.l = rows_of(lights, "lights", b.n);
    b.e = rows_of(eyes, "eyes", b.n);
    if (b.n == 0) b.n = 1;  // three single directions
    return b;
}

// Per-entry absorption: float32[N, 3] (N the batch's entries) or float32[3]; absent: the hairtype's.
SigmaRows sigma_of(const std::optional<In<float>>& a, size_t n) {
    if (!a) return {};
    size_t rows = n;
    const DirRows d = rows_of(*a, "sigma_a", rows);
    require(rows == n || d.stride == 0, "FiberModel.evaluate: sigma_a needs one row per entry");
    return {d.x, d.y, d.z, d.stride};
}

void check_lobes(int lobes) {
    require(lobes >= 0 && lobes <= fiber::kLobesAll, "FiberModel.evaluate: lobes is a mask of R=1, TT=2, TRT=4, residual=8");
}

// FiberModel::eye_terms of n entries into fresh columns (for the calls from them, in one thread)
std::vector<float> eye_terms_of(const FiberModel& m, DirRows t, DirRows e, size_t n, SigmaRows sigma) {
    std::vector<float> cols(size_t(FiberEyeRows::kColumns) * n);
    m.eye_terms(t, e, n, FiberEyeRows{cols.data(), n}, sigma);
    return cols;
}

Out<float> evaluate_py(const FiberModel& m, In<float> tangents, In<float> lights, In<float> eyes, int lobes,
                       std::optional<In<float>> sigma_a, std::optional<In<float>> lobe_colors, float strand_random,
                       bool via_eye_terms) {
    check_lobes(lobes);
    const Batch b = batch_of(tangents, lights, eyes);
    const SigmaRows sigma = sigma_of(sigma_a, b.n);
    const FiberStrand strand = strand_of(lobe_colors, strand_random);
    std::vector<float> out(b.n * 3);
    {
        nb::gil_scoped_release release;
        if (via_eye_terms) {
            std::vector<float> eye = eye_terms_of(m, b.t, b.e, b.n, sigma);
            m.evaluate(FiberEyeRows{eye.data(), b.n}, b.l, b.n, RgbRows::of_rows(out.data()), lobes, sigma, strand);
        } else {
            m.evaluate_parallel(b.t, b.l, b.e, b.n, RgbRows::of_rows(out.data()), lobes, sigma, strand);
        }
    }
    return to_numpy(std::move(out), {b.n, size_t(3)});
}

Out<float> evaluate_integrated_py(const FiberModel& m, In<float> tangents, In<float> lights, In<float> eyes,
                                  int samples, int lobes, std::optional<In<float>> sigma_a) {
    check_lobes(lobes);
    require(samples >= 1 && samples <= (1 << 22), "FiberModel.evaluate_integrated: samples must be in [1, 2^22]");
    const Batch b = batch_of(tangents, lights, eyes);
    const SigmaRows sigma = sigma_of(sigma_a, b.n);
    std::vector<float> out(b.n * 3);
    {
        nb::gil_scoped_release release;
        parallel_for(b.n, [&](size_t lo, size_t hi, unsigned) {
            DirRows t = b.t, l = b.l, e = b.e;
            auto shift = [lo](DirRows d) {
                const size_t k = lo * d.stride;
                return DirRows{d.x + k, d.y + k, d.z + k, d.stride};
            };
            SigmaRows sig = sigma;
            if (sig.r) {
                const size_t k = lo * sig.stride;
                sig = SigmaRows{sig.r + k, sig.g + k, sig.b + k, sig.stride};
            }
            m.evaluate_integrated(shift(t), shift(l), shift(e), hi - lo, RgbRows::of_rows(out.data()).offset(lo), samples,
                                  lobes, sig);
        }, 64);
    }
    return to_numpy(std::move(out), {b.n, size_t(3)});
}

Out<float> albedo_py(const FiberModel& m, In<float> tangents, In<float> eyes, int lobes,
                     std::optional<In<float>> sigma_a, std::optional<In<float>> lobe_colors, bool via_eye_terms) {
    check_lobes(lobes);
    Batch b;
    b.t = rows_of(tangents, "tangents", b.n);
    b.e = rows_of(eyes, "eyes", b.n);
    if (b.n == 0) b.n = 1;
    const SigmaRows sigma = sigma_of(sigma_a, b.n);
    const FiberStrand strand = strand_of(lobe_colors, 0.f);
    std::vector<float> out(b.n * 3);
    {
        nb::gil_scoped_release release;
        if (via_eye_terms) {
            std::vector<float> eye = eye_terms_of(m, b.t, b.e, b.n, sigma);
            m.albedo(FiberEyeRows{eye.data(), b.n}, b.n, RgbRows::of_rows(out.data()), lobes, sigma, strand);
        } else {
            m.albedo(b.t, b.e, b.n, RgbRows::of_rows(out.data()), lobes, sigma, strand);
        }
    }
    return to_numpy(std::move(out), {b.n, size_t(3)});
}

nb::tuple scatter_fractions_py(const FiberModel& m, In<float> tangents, In<float> directions,
                               std::optional<In<float>> sigma_a, std::optional<In<float>> eyes) {
    Batch b;
    b.t = rows_of(tangents, "tangents", b.n);
    b.e = rows_of(directions, "directions", b.n);
    if (b.n == 0) b.n = 1;
    std::optional<DirRows> eye_dirs;
    if (eyes) {
        size_t rows = b.n;
        eye_dirs = rows_of(*eyes, "eyes", rows);
        require(rows == b.n, "FiberModel.scatter_fractions: eyes needs one row per entry");
    }
    const SigmaRows sigma = sigma_of(sigma_a, b.n);
    std::vector<float> fwd(b.n * 3), back(b.n * 3);
    {
        nb::gil_scoped_release release;
        if (eye_dirs) {
            std::vector<float> eye = eye_terms_of(m, b.t, *eye_dirs, b.n, sigma);
            m.scatter_fractions(FiberEyeRows{eye.data(), b.n}, b.e, b.n, RgbRows::of_rows(fwd.data()),
                                RgbRows::of_rows(back.data()), sigma);
        } else {
            m.scatter_fractions(b.t, b.e, b.n, RgbRows::of_rows(fwd.data()), RgbRows::of_rows(back.data()), sigma);
        }
    }
    return nb::make_tuple(to_numpy(std::move(fwd), {b.n, size_t(3)}), to_numpy(std::move(back), {b.n, size_t(3)}));
}

// rows i of a float32 (N, 3) array as a Vec3
Vec3 row3(const In<float>& a, size_t i) { return {a.data()[3 * i], a.data()[3 * i + 1], a.data()[3 * i + 2]}; }

nb::tuple shade_vertices_py(const FiberModel& model, In<float> positions, In<float> tangents, In<float> colors,
                            const std::vector<LightParams>& lights, bool ortho, bool from_color,
                            std::optional<In<float>> normals, std::optional<In<float>> depths, float optical) {
    const size_t n = positions.size() / 3;
    require(positions.size() == 3 * n && tangents.size() == 3 * n && colors.size() == 3 * n,
            "fiber_shade_vertices: positions, tangents and colors must be float32 (N, 3) alike");
    require(normals.has_value() == depths.has_value(), "fiber_shade_vertices: normals and depths go together");
    require(!normals || (normals->size() == 3 * n && depths->size() == n),
            "fiber_shade_vertices: normals must be float32 (N, 3) and depths (N,)");
    std::vector<float> rgb(n * 3), key(n);
    {
        nb::gil_scoped_release release;
        VertexBatch::Context ctx;
        ctx.lights = &lights;
        ctx.ortho = ortho;
        ctx.shadow.baked = normals.has_value();
        VertexMaterial m{};
        m.optical = optical;
        m.fiber = &model;
        m.fiber_color = from_color;
        FiberBatch batch;
        for (size_t i = 0; i < n; ++i)
            batch.push(row3(positions, i), row3(tangents, i), normals ? row3(*normals, i) : Vec3{0.f, 0.f, 1.f},
                       depths ? depths->data()[i] : 0.f, row3(colors, i), m);
        batch.shade(ctx);
        for (size_t i = 0; i < n; ++i) {
            rgb[3 * i] = batch.r()[i], rgb[3 * i + 1] = batch.g()[i], rgb[3 * i + 2] = batch.b()[i];
            key[i] = batch.key_transmittance()[i];
        }
    }
    return nb::make_tuple(to_numpy(std::move(rgb), {n, size_t(3)}), to_numpy(std::move(key), {n}));
}

FiberModel* make_model(const FiberParams& p, int n_theta, int n_phi, int n_sigma, int h_samples) {
    FiberTableSize size{n_theta, n_phi, n_sigma, h_samples};
    nb::gil_scoped_release release;
    return new FiberModel(p, size);
}

void bind_controls(nb::module_& m) {
    const FiberLobeControls dl;  // the defaults, defined once in shading/fiber_params.hpp
    nb::class_<FiberLobeControls>(m, "FiberLobeControls",
                                  "One lobe's artist controls (R, TT or TRT); the defaults are the physical model's.")
        .def("__init__", [](FiberLobeControls* l, Rgb color, float intensity, float shift, float width) {
            new (l) FiberLobeControls;
            from_rgb(l->color, color);
            l->intensity = intensity, l->shift = shift, l->width = width;
        }, nb::arg("color") = to_rgb(dl.color), nb::arg("intensity") = dl.intensity, nb::arg("shift") = dl.shift,
           nb::arg("width") = dl.width)
        .def_prop_rw("color", [](const FiberLobeControls& l) { return to_rgb(l.color); },
                     [](FiberLobeControls& l, Rgb v) { from_rgb(l.color, v); }, "multiplies the lobe's term, RGB")
        .def_rw("intensity", &FiberLobeControls::intensity, "multiplies the lobe's term")
        .def_rw("shift", &FiberLobeControls::shift, "degrees the highlight moves towards the root")
        .def_rw("width", &FiberLobeControls::width, "multiplies the lobe's longitudinal width (standard deviation)");
    const FiberControls d;
    auto lobe = [](int p) {
        return std::make_pair([p](const FiberControls& c) { return c.lobe[p]; },
                              [p](FiberControls& c, const FiberLobeControls& l) { c.lobe[p] = l; });
    };
    const auto r = lobe(0), tt = lobe(1), trt = lobe(2);
    nb::class_<FiberControls>(m, "FiberControls",
                              "A hairtype's artist controls over the fibre model (hairusd.lobes reads them from\n"
                              "HairLobesAPI): per lobe R, TT, TRT (FiberLobeControls) and the glints on TRT. The\n"
                              "defaults are the physical model's; ranges are checked by FiberParams (ValueError).")
        // (None for a default lobe: a bound instance as a default argument outlives the module)
        .def("__init__", [](FiberControls* c, const std::optional<FiberLobeControls>& R,
                            const std::optional<FiberLobeControls>& TT, const std::optional<FiberLobeControls>& TRT,
                            float gi, float gw, float gv) {
            new (c) FiberControls;
            const std::optional<FiberLobeControls>* lobes[3] = {&R, &TT, &TRT};
            for (int p = 0; p < 3; ++p)
                if (*lobes[p]) c->lobe[p] = **lobes[p];
            c->glint_intensity = gi, c->glint_width = gw, c->glint_variation = gv;
        }, nb::arg("R").none() = nb::none(), nb::arg("TT").none() = nb::none(), nb::arg("TRT").none() = nb::none(),
           nb::arg("glint_intensity") = d.glint_intensity, nb::arg("glint_width") = d.glint_width,
           nb::arg("glint_variation") = d.glint_variation)
        .def_prop_rw("R", r.first, r.second, "the R lobe's controls (a copy: set the whole lobe)")
        .def_prop_rw("TT", tt.first, tt.second, "the TT lobe's controls (a copy)")
        .def_prop_rw("TRT", trt.first, trt.second, "the TRT lobe's controls (a copy)")
        .def_rw("glint_intensity", &FiberControls::glint_intensity, "the glints' height over TRT's azimuthal peak")
        .def_rw("glint_width", &FiberControls::glint_width, "the glints' azimuthal standard deviation, degrees")
        .def_rw("glint_variation", &FiberControls::glint_variation,
                "per-strand spread of the glints' azimuth, a fraction of the caustic's")
        .def_prop_ro("physical", &fiber_controls_physical, "every control at the physical model's default")
        .def("key", &controls_key, "Every value as a flat tuple (R, TT, TRT: colour, intensity, shift, width; glints).");
    m.def("fiber_glint_azimuth", &fiber_glint_azimuth, nb::arg("eta"),
          "The TRT caustic azimuth (radians) of a smooth fibre of index eta at theta = 0, where the glints sit\n"
          "(Marschner et al. 2003; 0 for eta >= 2).");
    m.def("fiber_strand_random", &fiber_strand_random, nb::arg("id"),
          "A hair's stable random number in [-1/2, 1/2) from its id: its glints' azimuth offset.");
}

void bind_params(nb::module_& m) {
    nb::enum_<FiberAbsorption>(m, "FiberAbsorption", "Where a hairtype's fibre absorption comes from.")
        .value("MELANIN", FiberAbsorption::Melanin, "melanin, melanin_redness and the dye tint (Cycles)")
        .value("COLOR", FiberAbsorption::Color, "the colour of a mass of fibres (Chiang 2016's inversion)")
        .value("SIGMA_A", FiberAbsorption::SigmaA, "sigma_a given, per unit radius");
    bind_controls(m);
    const FiberParams d;  // the defaults, defined once in shading/fiber_params.hpp
    nb::class_<FiberParams>(m, "FiberParams",
                            "The fibre model's parameters for one hairtype. Defaults are Cycles' Principled Hair\n"
                            "node's: melanin 0.8, redness 1, roughness 0.3, radial roughness 0.3, offset 2 degrees,\n"
                            "IOR 1.55; controls: the artist controls (FiberControls, the physical model's by default). Ranges\n"
                            "are checked on construction and by FiberModel (ValueError).")
        .def(nb::new_(&make_params), nb::arg("absorption") = d.absorption, nb::arg("melanin") = d.melanin,
             nb::arg("melanin_redness") = d.melanin_redness, nb::arg("tint") = to_rgb(d.tint),
             nb::arg("color") = to_rgb(d.color), nb::arg("sigma_a") = to_rgb(d.sigma_a),
             nb::arg("roughness") = d.roughness, nb::arg("radial_roughness") = d.radial_roughness,
             nb::arg("alpha") = d.alpha, nb::arg("eta") = d.eta,
             nb::arg("controls").none() = nb::none())
        .def_rw("absorption", &FiberParams::absorption)
        .def_rw("melanin", &FiberParams::melanin)
        .def_rw("melanin_redness", &FiberParams::melanin_redness)
        .def_prop_rw("tint", [](const FiberParams& p) { return to_rgb(p.tint); },
                     [](FiberParams& p, Rgb v) { from_rgb(p.tint, v); })
        .def_prop_rw("color", [](const FiberParams& p) { return to_rgb(p.color); },
                     [](FiberParams& p, Rgb v) { from_rgb(p.color, v); })
        .def_prop_rw("sigma_a", [](const FiberParams& p) { return to_rgb(p.sigma_a); },
                     [](FiberParams& p, Rgb v) { from_rgb(p.sigma_a, v); })
        .def_rw("roughness", &FiberParams::roughness, "longitudinal roughness beta_m")
        .def_rw("radial_roughness", &FiberParams::radial_roughness, "azimuthal roughness beta_n")
        .def_rw("alpha", &FiberParams::alpha, "cuticle tilt in degrees (R shifts towards the root)")
        .def_rw("eta", &FiberParams::eta, "index of refraction")
        .def_prop_rw("controls", [](const FiberParams& p) { return p.controls; },
                     [](FiberParams& p, const FiberControls& c) { p.controls = c; },
                     "the artist controls (FiberControls; a copy: set the whole record)")
        .def("key", &params_key, "Every value of the record as a flat tuple (a cache key).")
        .def("__repr__", [](const FiberParams& p) {
            static const char* names[] = {"MELANIN", "COLOR", "SIGMA_A"};
            auto rgb = [](const float* v) {
                return "(" + std::to_string(v[0]) + ", " + std::to_string(v[1]) + ", " + std::to_string(v[2]) + ")";
            };
            const int a = int(p.absorption);
            std::string source = a == 0   ? "melanin=" + std::to_string(p.melanin) + ", melanin_redness=" +
                                                std::to_string(p.melanin_redness) + ", tint=" + rgb(p.tint)
                                 : a == 1 ? "color=" + rgb(p.color)
                                          : "sigma_a=" + rgb(p.sigma_a);
            return std::string("FiberParams(absorption=") + (a >= 0 && a <= 2 ? names[a] : "?") + ", " + source +
                   ", roughness=" + std::to_string(p.roughness) + ", radial_roughness=" +
                   std::to_string(p.radial_roughness) + ", alpha=" + std::to_string(p.alpha) +
                   ", eta=" + std::to_string(p.eta) +
                   (fiber_controls_physical(p.controls) ? std::string() : ", controls=(not the physical model's)") + ")";
        })
        .def("resolved_sigma_a", [](const FiberParams& p) { return to_rgb(resolve_fiber(p).sigma_a); },
             "The absorption the model uses, per unit radius, RGB.");
    m.def("fiber_sigma_a_from_melanin", [](float melanin, float redness) {
        float out[3];
        fiber_sigma_a_from_melanin(melanin, redness, out);
        return to_rgb(out);
    }, nb::arg("melanin"), nb::arg("redness"),
          "sigma_a (RGB) of Cycles' melanin parametrisation: -ln(1 - melanin) x ((1 - redness) eumelanin +\n"
          "redness pheomelanin), eumelanin (0.506, 0.841, 1.653), pheomelanin (0.343, 0.733, 1.924).");
    m.def("fiber_sigma_a_from_color", [](Rgb color, float radial_roughness) {
        float out[3];
        fiber_sigma_a_from_color(color.data(), radial_roughness, out);
        return to_rgb(out);
    }, nb::arg("color"), nb::arg("radial_roughness"),
          "sigma_a (RGB) that gives a mass of fibres this colour (Chiang et al. 2016, eq. 9).");
}

void bind_model(nb::module_& m) {
    nb::class_<FiberModel>(m, "FiberModel",
                           "The fibre model of one hairtype (Chiang et al. 2016's far field, h-integrated) with its\n"
                           "tables, built on construction (GIL released). n_theta, n_phi, n_sigma, h_samples: the tables'\n"
                           "resolution, 0 for the default (picked from the radial roughness).")
        .def(nb::new_(&make_model), nb::arg("params") = FiberParams(), nb::arg("n_theta") = 0, nb::arg("n_phi") = 0,
             nb::arg("n_sigma") = 0, nb::arg("h_samples") = 0)
        .def("evaluate", &evaluate_py, nb::arg("tangents"), nb::arg("lights"), nb::arg("eyes"),
             nb::arg("lobes") = int(fiber::kLobesAll), nb::arg("sigma_a").none() = nb::none(),
             nb::arg("lobe_colors").none() = nb::none(), nb::arg("strand_random") = 0.f,
             nb::arg("via_eye_terms") = false,
             "S (float32[N, 3], RGB, per steradian) for unit tangents, directions to the light and to the eye\n"
             "(each float32[N, 3], or float32[3] for one direction shared by all), from the tables: the\n"
             "radiance of a fully covering fibre is S x the light's irradiance normal to its direction.\n"
             "lobes: mask of R=1, TT=2, TRT=4, residual=8. sigma_a: each entry's absorption (float32[N, 3] or\n"
             "[3], e.g. fiber_sigma_a_from_color of a colour ramp), else the hairtype's. With the params' artist\n"
             "controls; lobe_colors (float32[3, 3], R, TT, TRT RGB): one strand's lobe colours in place of the\n"
             "controls' (a lobe colour map), strand_random in [-1/2, 1/2]: its glints' azimuth offset (u).\n"
             "via_eye_terms: through the eye's half computed once (FiberModel::eye_terms, as the shading\n"
             "does it; one core), the same values bit for bit. GIL released; all cores.")
        .def("albedo", &albedo_py, nb::arg("tangents"), nb::arg("eyes"), nb::arg("lobes") = int(fiber::kLobesAll),
             nb::arg("sigma_a").none() = nb::none(), nb::arg("lobe_colors").none() = nb::none(),
             nb::arg("via_eye_terms") = false,
             "The integral of S over all light directions (float32[N, 3]): the fibre's albedo towards the\n"
             "eye, the response to a uniform dome of radiance 1 (1 for a clear fibre), each lobe weighted by\n"
             "the artist controls (lobe_colors as in evaluate); the glints are left out. via_eye_terms as in\n"
             "evaluate.")
        .def("evaluate_integrated", &evaluate_integrated_py, nb::arg("tangents"), nb::arg("lights"),
             nb::arg("eyes"), nb::arg("samples") = 4096, nb::arg("lobes") = int(fiber::kLobesAll),
             nb::arg("sigma_a").none() = nb::none(),
             "The same S by direct numerical integration over h (midpoint rule, `samples` points, double):\n"
             "the reference the tables are measured against. Slow.")
        .def("scatter_fractions", &scatter_fractions_py, nb::arg("tangents"), nb::arg("directions"),
             nb::arg("sigma_a").none() = nb::none(), nb::arg("eyes").none() = nb::none(),
             "(forward, back), each float32[N, 3]: the albedo for light along `directions` split into its\n"
             "forward and backward azimuthal halves (the dual scattering's a_f and a_b), the physical model's\n"
             "(the artist controls do not change the transport); forward + back is albedo(tangents, directions)\n"
             "at the default controls. eyes (float32[N, 3]): through the eye's half at these eye directions\n"
             "(FiberModel::eye_terms, as the shading does it), the same values bit for bit.")
        .def("with_controls", [](const FiberModel& f, const FiberControls& c) { return FiberModel(f, c); },
             nb::arg("controls"),
             "The model of these parameters with other artist controls, sharing this model's tables (the\n"
             "controls do not change them): the same as FiberModel(params with controls), without the build.")
        .def_prop_ro("params", [](const FiberModel& f) { return f.params(); })
        .def_prop_ro("sigma_a", [](const FiberModel& f) { return to_rgb(f.lobes().sigma_a); })
        .def_prop_ro("v", [](const FiberModel& f) {
            const float* v = f.lobes().v;
            return std::array<float, 4>{v[0], v[1], v[2], v[3]};
        }, "longitudinal variances of R, TT, TRT and the residual")
        .def_prop_ro("s", [](const FiberModel& f) { return f.lobes().s; }, "azimuthal logistic scale")
        .def_prop_ro("table_size", [](const FiberModel& f) {
            const FiberTableSize& s = f.size();
            return std::array<int, 4>{s.n_theta, s.n_phi, s.n_sigma, s.h_samples};
        }, "(n_theta, n_phi, n_sigma, h_samples)")
        .def_prop_ro("table_bytes", &FiberModel::table_bytes);
}

}  // namespace

void bind_fiber(nb::module_& m) {
    bind_params(m);
    bind_model(m);
    m.def("fiber_shade_vertices", &shade_vertices_py, nb::arg("model"), nb::arg("positions"), nb::arg("tangents"),
          nb::arg("colors"), nb::arg("lights"), nb::arg("ortho") = false, nb::arg("from_color") = false,
          nb::arg("normals").none() = nb::none(), nb::arg("depths").none() = nb::none(), nb::arg("optical") = 1.f,
          "The fibre shading of a batch of vertices as the tessellator shades them (shading/fiber_shading.hpp):\n"
          "camera-space positions, unit tangents and colours (float32 (N, 3)), lights; from_color: the colour\n"
          "gives the absorption; normals (N, 3) and depths (N,): the sphere self-shadow model with optical-depth\n"
          "scale `optical` (none: unshadowed). Returns (rgb (N, 3), key-light transmittance (N,)).");
}
