// A vertex's colour along its curve, as the strips (tessellate/strips.cpp) and the preview's point
// shading (shading/point_shading.hpp) both take it: the curve's hairtype strand samples root -> tip
// (Catmull-Rom), else the colour primvar at the curve parameter, else the prim's base colour.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "curves/curves.hpp"
#include "tessellate/material.hpp"

namespace hairusd {

// Catmull-Rom through S equidistant samples (K components) from root (0) to tip (1),
// end samples repeated: the seed's "spline-interpolated" hairtype attributes.
inline void strand_sample(const float* v, int S, int K, float s, float* out) {
    if (S <= 1) {
        std::copy(v, v + K, out);
        return;
    }
    const float x = std::clamp(std::isfinite(s) ? s : 0.f, 0.f, 1.f) * float(S - 1);
    const int i = std::min(int(x), S - 2);
    const float t = x - float(i), t2 = t * t, t3 = t2 * t;
    const int i0 = std::max(0, i - 1), i3 = std::min(S - 1, i + 2);
    for (int k = 0; k < K; ++k) {
        const float p0 = v[i0 * K + k], p1 = v[i * K + k], p2 = v[(i + 1) * K + k], p3 = v[i3 * K + k];
        out[k] = 0.5f * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t2 + (3 * p1 - p0 - 3 * p2 + p3) * t3);
    }
}

// The colour of curve c at parameter u (along = u / segments, 0 at the root, 1 at the tip).
inline Vec3 vertex_color(const HairInput& in, const CurveMaterial& m, const PrimvarSampler& color, int32_t c, float u,
                         float along) {
    float tmp[3];
    if (m.strand_color) {
        strand_sample(m.strand_color, in.color_samples, 3, along, tmp);
        return {tmp[0], tmp[1], tmp[2]};
    }
    if (color.valid()) {
        color.eval(c, u, tmp);
        return {tmp[0], tmp[1], tmp[2]};
    }
    return in.shading.base_color;
}

}  // namespace hairusd
