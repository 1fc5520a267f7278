// The physically based fibre model's parameters, one record per hairtype (issue 15), and what the
// model derives from them: the absorption sigma_a (from melanin, from a colour, or given), the
// longitudinal variances v_p, the azimuthal logistic scale s and the cuticle tilts, as Chiang et al.
// 2016 and Cycles' Principled Hair (Chiang model) define them; and the artist controls over the
// lobes (issue 16, FiberControls: hairusd/lobes.py reads them from HairLobesAPI). The defaults live
// here and only here: the bindings and Python read them from a default-constructed FiberParams.
//
// shading/fiber_bsdf.hpp evaluates the model per offset h; shading/fiber_table.hpp tabulates its
// h-integrated azimuthal terms per hairtype for the per-vertex shading.
#pragma once
#include <cstdint>

namespace hairusd {

// Where a hairtype's absorption comes from.
enum class FiberAbsorption : int {
    Melanin = 0,  // melanin and melanin_redness (Cycles' parametrisation), times the dye `tint`
    Color = 1,    // the colour a mass of such fibres shows (Chiang 2016's inversion, eq. 9)
    SigmaA = 2,   // sigma_a given, per unit fibre radius
};

// One lobe's artist controls (R, TT or TRT), in the spirit of Sadeghi et al. 2010. The defaults are
// the physical model's.
struct FiberLobeControls {
    float color[3] = {1.f, 1.f, 1.f};  // multiplies the lobe's term, RGB, each in [0, kFiberMaxLobeWeight]
    float intensity = 1.f;             // multiplies it too, in [0, kFiberMaxLobeWeight]
    float shift = 0.f;                 // degrees the highlight moves towards the root, in [-kFiberMaxShift, kFiberMaxShift]
    float width = 1.f;                 // multiplies the lobe's longitudinal width (std), in [kFiberMinWidth, kFiberMaxWidth]
};

// A hairtype's artist controls: per lobe, and the glints on TRT. What each means for the model is in
// FiberLobes (resolve_fiber) and FiberModel::evaluate (shading/fiber_table.hpp).
struct FiberControls {
    FiberLobeControls lobe[3];     // R, TT, TRT
    float glint_intensity = 0.f;   // the glints' height over the TRT term's azimuthal peak, in [0, kFiberMaxLobeWeight]
    float glint_width = 10.f;      // their azimuthal standard deviation, degrees, in [kFiberMinGlintWidth, 90]
    float glint_variation = 0.5f;  // per-strand spread of their azimuth, a fraction of the caustic's, in [0, 1]
};

// True where every control is the default's (the physical model: FiberModel then takes the exact
// physical path, bit for bit).
bool fiber_controls_physical(const FiberControls& c);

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
    FiberControls controls;         // the artist controls (issue 16), the physical model's by default
};

// Bounds the parameters are checked against (resolve_fiber throws std::invalid_argument outside).
constexpr float kFiberMinRoughness = 0.01f;
constexpr float kFiberMinRadialRoughness = 0.02f;
constexpr float kFiberMaxAlphaDegrees = 20.f;
constexpr float kFiberMaxLobeWeight = 100.f;
constexpr float kFiberMaxShift = 45.f;
constexpr float kFiberMinWidth = 0.1f, kFiberMaxWidth = 10.f;
constexpr float kFiberMinGlintWidth = 0.5f;

// The model's own constants, derived once per hairtype.
struct FiberLobes {
    float sigma_a[3];
    float eta;
    float v[4];         // longitudinal variance of R, TT, TRT (times their width^2) and the residual p >= 3
    float v_forward;    // the physical TT variance (no width): the dual scattering's forward spread
    float s;            // azimuthal logistic scale
    // sin and cos of the shifts of the eye's longitudinal angle: R +2 alpha, TT -alpha, TRT -4 alpha,
    // each + 2 x the lobe's shift
    float sin_tilt[3];
    float cos_tilt[3];
    // the artist controls' terms (FiberModel::evaluate): false where they are the physical model's
    bool controlled;
    float weight[3][3];     // [lobe][rgb]: colour x intensity
    float intensity[3];     // per lobe, for per-strand colours (FiberStrand)
    float glint;            // glint intensity (0: none)
    float glint_inv_2var;   // 1 / (2 glint_width^2), radians
    float glint_phi;        // the TRT caustic azimuth of a smooth fibre (fiber_glint_azimuth), radians
    float glint_variation;  // the per-strand azimuth offset is glint_variation x glint_phi x u, u in [-1/2, 1/2)
};

// sigma_a from Cycles' melanin parametrisation: concentration -ln(max(1 - melanin, 1e-4)) split into
// eumelanin x (0.506, 0.841, 1.653) and pheomelanin x (0.343, 0.733, 1.924).
void fiber_sigma_a_from_melanin(float melanin, float redness, float out[3]);
// sigma_a from a colour: (ln c / (5.969 - 0.215 b + 2.532 b^2 - 10.73 b^3 + 5.574 b^4 + 0.245 b^5))^2,
// b the radial roughness (Chiang 2016 eq. 9); c is clamped to [1e-4, 1].
void fiber_sigma_a_from_color(const float color[3], float radial_roughness, float out[3]);
// The inversion's divisor for radial roughness b: sigma_a = (ln c / fiber_color_scale(b))^2.
float fiber_color_scale(float radial_roughness);

// The TRT caustic azimuth (radians, in [0, pi]) of a smooth fibre of index eta seen at theta = 0
// (Marschner et al. 2003): Phi(h) = 4 gamma_t - 2 gamma_i + 2 pi is stationary at
// h_c^2 = (4 - eta^2) / 3; 0 for eta >= 2 (no caustic).
float fiber_glint_azimuth(float eta);

// A hair's stable random number in [-1/2, 1/2) from its id (an integer hash): the per-strand glint
// azimuth offset.
float fiber_strand_random(int32_t id);

// Validates the parameters (std::invalid_argument naming the field that is out of range) and
// derives the lobes' constants: v_0 = (0.726 b + 0.812 b^2 + 3.7 b^20)^2, v_TT = v_0 / 4,
// v_TRT = v_res = 4 v_0, the first three times their lobe's width^2; s = sqrt(pi / 8) (0.265 b_n +
// 1.194 b_n^2 + 5.372 b_n^22); the tilts; the controls' weights and glint constants.
FiberLobes resolve_fiber(const FiberParams& p);

}  // namespace hairusd
