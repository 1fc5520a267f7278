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

void require_controls(const FiberControls& c) {
    static const char* names[3] = {"R", "TT", "TRT"};
    for (int p = 0; p < 3; ++p) {
        const FiberLobeControls& l = c.lobe[p];
        const std::string lobe = std::string("controls.") + names[p] + ".";
        for (int k = 0; k < 3; ++k) require_range(l.color[k], 0.f, kFiberMaxLobeWeight, (lobe + "color").c_str());
        require_range(l.intensity, 0.f, kFiberMaxLobeWeight, (lobe + "intensity").c_str());
        require_range(l.shift, -kFiberMaxShift, kFiberMaxShift, (lobe + "shift").c_str());
        require_range(l.width, kFiberMinWidth, kFiberMaxWidth, (lobe + "width").c_str());
    }
    require_range(c.glint_intensity, 0.f, kFiberMaxLobeWeight, "controls.glint_intensity");
    require_range(c.glint_width, kFiberMinGlintWidth, 90.f, "controls.glint_width");
    require_range(c.glint_variation, 0.f, 1.f, "controls.glint_variation");
}

}  // namespace

bool fiber_controls_physical(const FiberControls& c) {
    const FiberControls d;
    for (int p = 0; p < 3; ++p) {
        const FiberLobeControls &a = c.lobe[p], &b = d.lobe[p];
        if (!std::equal(a.color, a.color + 3, b.color) || a.intensity != b.intensity || a.shift != b.shift ||
            a.width != b.width)
            return false;
    }
    return c.glint_intensity == d.glint_intensity && c.glint_width == d.glint_width &&
           c.glint_variation == d.glint_variation;
}

float fiber_glint_azimuth(float eta) {
    if (!(eta < 2.f)) return 0.f;
    const double e = eta, h = std::sqrt((4.0 - e * e) / 3.0);
    const double phi = 4.0 * std::asin(h / e) - 2.0 * std::asin(h) + 2.0 * M_PI;
    return float(std::fabs(std::remainder(phi, 2.0 * M_PI)));
}

float fiber_strand_random(int32_t id) {
    uint64_t x = uint64_t(uint32_t(id)) + 0x9E3779B97F4A7C15ull;  // splitmix64's finaliser
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    x ^= x >> 31;
    return float(x >> 40) * (1.f / 16777216.f) - 0.5f;
}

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
    require_controls(p.controls);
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
    const FiberControls& c = p.controls;
    const float physical_v[4] = {v0, 0.25f * v0, 4.f * v0, 4.f * v0};
    for (int k = 0; k < 4; ++k) l.v[k] = physical_v[k];
    for (int k = 0; k < 3; ++k) {
        const float w = c.lobe[k].width;
        if (w != 1.f) l.v[k] = physical_v[k] * (w * w);
    }
    l.v_forward = physical_v[1];
    const float bn = p.radial_roughness;
    l.s = 0.626657069f * (0.265f * bn + 1.194f * bn * bn + 5.372f * pow_n(bn, 22));
    // tilts of the eye's longitudinal angle: R by -2 alpha, TT by +alpha, TRT by +4 alpha, so that
    // the highlights sit where Cycles puts them (theta_h = -alpha, alpha / 2, 2 alpha from a
    // root-to-tip tangent: R towards the root); a lobe's shift adds 2 shift (its highlight, at half
    // the tilt, moves by the shift towards the root, as alpha moves R)
    const double a = double(p.alpha) * M_PI / 180.0;
    const double tilt[3] = {2 * a, -a, -4 * a};
    for (int k = 0; k < 3; ++k) {
        const double shift = double(c.lobe[k].shift) * M_PI / 180.0;
        const double t = shift != 0.0 ? tilt[k] + 2.0 * shift : tilt[k];
        l.sin_tilt[k] = float(std::sin(t));
        l.cos_tilt[k] = float(std::cos(t));
    }
    l.controlled = c.glint_intensity > 0.f;
    for (int k = 0; k < 3; ++k) {
        l.intensity[k] = c.lobe[k].intensity;
        for (int ch = 0; ch < 3; ++ch) {
            l.weight[k][ch] = c.lobe[k].color[ch] * c.lobe[k].intensity;
            l.controlled = l.controlled || l.weight[k][ch] != 1.f;
        }
    }
    const double gw = double(c.glint_width) * M_PI / 180.0;
    l.glint = c.glint_intensity;
    l.glint_inv_2var = float(0.5 / (gw * gw));
    l.glint_phi = fiber_glint_azimuth(p.eta);
    l.glint_variation = c.glint_variation;
    return l;
}

}  // namespace hairusd
