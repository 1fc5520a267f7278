// The physically based fibre model's parameters, one record per hairtype (issue 15), and what the
// model derives from them: the absorption sigma_a (from melanin, from a colour, or given), the
// longitudinal variances v_p, the azimuthal logistic scale s and the cuticle tilts, as Chiang et al.
// 2016 and Cycles' Principled Hair (Chiang model) define them. The defaults live here and only here:
// the bindings and Python read them from a default-constructed FiberParams.
//
// shading/fiber_bsdf.hpp evaluates the model per offset h; shading/fiber_table.hpp tabulates its
// h-integrated azimuthal terms per hairtype for the per-vertex shading.
#pragma once

namespace hairusd {

// Where a hairtype's absorption comes from.
enum class FiberAbsorption : int {
    Melanin = 0,  // melanin and melanin_redness (Cycles' parametrisation), times the dye `tint`
    Color = 1,    // the colour a mass of such fibres shows (Chiang 2016's inversion, eq. 9)
    SigmaA = 2,   // sigma_a given, per unit fibre radius
};

struct FiberParams {
    FiberAbsorption absorption = FiberAbsorption::Melanin;
    // Melanin: melanin in [0, 1) maps to the concentration -ln(1 - melanin) (Cycles), split into
    // eumelanin (1 - redness) and pheomelanin (redness); tint adds a dye's absorption (white: none)
    float melanin = 0.8f;
    float melanin_redness = 1.0f;
    float tint[3] = {1.f, 1.f, 1.f};
    float color[3] = {0.017513f, 0.005763f, 0.002059f};  // linear RGB in (0, 1]
    float sigma_a[3] = {0.245531f, 0.52f, 1.365f};      // per unit radius (pbrt, Cycles)
    float roughness = 0.3f;         // longitudinal beta_m in [0.01, 1]
    float radial_roughness = 0.3f;  // azimuthal beta_n in [0.02, 1]
    float alpha = 2.f;              // cuticle tilt, degrees, in [-20, 20]
    float eta = 1.55f;              // index of refraction of the fibre, in (1, 3]
};

// Bounds the parameters are checked against (resolve_fiber throws std::invalid_argument outside).
constexpr float kFiberMinRoughness = 0.01f;
constexpr float kFiberMinRadialRoughness = 0.02f;
constexpr float kFiberMaxAlphaDegrees = 20.f;

// The model's own constants, derived once per hairtype.
struct FiberLobes {
    float sigma_a[3];
    float eta;
    float v[4];         // longitudinal variance of R, TT, TRT and the residual p >= 3
    float s;            // azimuthal logistic scale
    // sin and cos of the shifts of the eye's longitudinal angle: R +2 alpha, TT -alpha, TRT -4 alpha
    float sin_tilt[3];
    float cos_tilt[3];
};

// sigma_a from Cycles' melanin parametrisation: concentration -ln(max(1 - melanin, 1e-4)) split into
// eumelanin x (0.506, 0.841, 1.653) and pheomelanin x (0.343, 0.733, 1.924).
void fiber_sigma_a_from_melanin(float melanin, float redness, float out[3]);
// sigma_a from a colour: (ln c / (5.969 - 0.215 b + 2.532 b^2 - 10.73 b^3 + 5.574 b^4 + 0.245 b^5))^2,
// b the radial roughness (Chiang 2016 eq. 9); c is clamped to [1e-4, 1].
void fiber_sigma_a_from_color(const float color[3], float radial_roughness, float out[3]);
// The inversion's divisor for radial roughness b: sigma_a = (ln c / fiber_color_scale(b))^2.
float fiber_color_scale(float radial_roughness);

// Validates the parameters (std::invalid_argument naming the field that is out of range) and
// derives the lobes' constants: v_0 = (0.726 b + 0.812 b^2 + 3.7 b^20)^2, v_TT = v_0 / 4,
// v_TRT = v_res = 4 v_0; s = sqrt(pi / 8) (0.265 b_n + 1.194 b_n^2 + 5.372 b_n^22).
FiberLobes resolve_fiber(const FiberParams& p);

}  // namespace hairusd
