// Derived constants of the fibre model (see fiber_params.hpp).
#include "shading/fiber_params.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace hairusd {

namespace {

void require_range(float value, float lo, float hi, const char* name) {
    if (!(value >= lo && value <= hi))
        throw std::invalid_argument("FiberParams." + std::string(name) + " must be in [" + std::to_string(lo) + ", " +
                                    std::to_string(hi) + "], got " + std::to_string(value));
}

float pow_n(float x, int n) {
    float r = 1.f;
    for (int i = 0; i < n; ++i) r *= x;
    return r;
}

}  // namespace

void fiber_sigma_a_from_melanin(float melanin, float redness, float out[3]) {
    static constexpr float kEumelanin[3] = {0.506f, 0.841f, 1.653f};
    static constexpr float kPheomelanin[3] = {0.343f, 0.733f, 1.924f};
    const float m = std::min(std::max(melanin, 0.f), 1.f), r = std::min(std::max(redness, 0.f), 1.f);
    const float concentration = -std::log(std::max(1.f - m, 1e-4f));
    const float eu = concentration * (1.f - r), pheo = concentration * r;
    for (int c = 0; c < 3; ++c) out[c] = eu * kEumelanin[c] + pheo * kPheomelanin[c];
}

float fiber_color_scale(float radial_roughness) {
    const float b = radial_roughness;
    return 5.969f - 0.215f * b + 2.532f * b * b - 10.73f * pow_n(b, 3) + 5.574f * pow_n(b, 4) + 0.245f * pow_n(b, 5);
}

void fiber_sigma_a_from_color(const float color[3], float radial_roughness, float out[3]) {
    const float scale = fiber_color_scale(radial_roughness);
    for (int c = 0; c < 3; ++c) {
        const float x = std::log(std::min(std::max(color[c], 1e-4f), 1.f)) / scale;
        out[c] = x * x;
    }
}

FiberLobes resolve_fiber(const FiberParams& p) {
    require_range(p.roughness, kFiberMinRoughness, 1.f, "roughness");
    require_range(p.radial_roughness, kFiberMinRadialRoughness, 1.f, "radial_roughness");
    require_range(p.alpha, -kFiberMaxAlphaDegrees, kFiberMaxAlphaDegrees, "alpha");
    require_range(p.eta, 1.0001f, 3.f, "eta");
    FiberLobes l{};
    switch (p.absorption) {
        case FiberAbsorption::Melanin: {
            require_range(p.melanin, 0.f, 1.f, "melanin");
            require_range(p.melanin_redness, 0.f, 1.f, "melanin_redness");
            fiber_sigma_a_from_melanin(p.melanin, p.melanin_redness, l.sigma_a);
            float dye[3];
            for (int c = 0; c < 3; ++c) require_range(p.tint[c], 0.f, 1.f, "tint");
            fiber_sigma_a_from_color(p.tint, p.radial_roughness, dye);
            for (int c = 0; c < 3; ++c) l.sigma_a[c] += dye[c];
            break;
        }
        case FiberAbsorption::Color:
            for (int c = 0; c < 3; ++c) require_range(p.color[c], 0.f, 1.f, "color");
            fiber_sigma_a_from_color(p.color, p.radial_roughness, l.sigma_a);
            break;
        case FiberAbsorption::SigmaA:
            for (int c = 0; c < 3; ++c) require_range(p.sigma_a[c], 0.f, 1e4f, "sigma_a");
            std::copy(p.sigma_a, p.sigma_a + 3, l.sigma_a);
            break;
        default:
            throw std::invalid_argument("FiberParams.absorption: unknown source");
    }
    l.eta = p.eta;
    const float b = p.roughness;
    const float v0 = pow_n(0.726f * b + 0.812f * b * b + 3.7f * pow_n(b, 20), 2);
    l.v[0] = v0;
    l.v[1] = 0.25f * v0;
    l.v[2] = 4.f * v0;
    l.v[3] = 4.f * v0;
    const float bn = p.radial_roughness;
    l.s = 0.626657069f * (0.265f * bn + 1.194f * bn * bn + 5.372f * pow_n(bn, 22));
    // tilts of the eye's longitudinal angle: R by -2 alpha, TT by +alpha, TRT by +4 alpha, so that
    // the highlights sit where Cycles puts them (theta_h = -alpha, alpha / 2, 2 alpha from a
    // root-to-tip tangent: R towards the root)
    const double a = double(p.alpha) * M_PI / 180.0;
    const double tilt[3] = {2 * a, -a, -4 * a};
    for (int k = 0; k < 3; ++k) {
        l.sin_tilt[k] = float(std::sin(tilt[k]));
        l.cos_tilt[k] = float(std::cos(tilt[k]));
    }
    return l;
}

}  // namespace hairusd
