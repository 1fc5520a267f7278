// The direction to a light and its falloff at a shading point, for every light kind the core knows
// (common/records.hpp): shared by the hair shading models and anything else that shades towards a
// LightParams. Inline: it sits inside the shading loops, which the compiler vectorises.
#pragma once
#include <algorithm>
#include <cmath>

#include "common/fastmath.hpp"
#include "common/records.hpp"
#include "common/vec3.hpp"

namespace hairusd {

// the direction to the light at a vertex and the light's falloff there (distant: 1)
template <bool Positional>
inline void light_at(const LightParams& Lp, float px, float py, float pz, float& lx, float& ly, float& lz,
                     float& falloff) {
    if (!Positional) {
        lx = Lp.direction.x, ly = Lp.direction.y, lz = Lp.direction.z;
        falloff = 1.f;
        return;
    }
    const Vec3 toL{Lp.position.x - px, Lp.position.y - py, Lp.position.z - pz};
    const float d2 = std::max(dot(toL, toL), 1e-12f);
    const Vec3 L = normalize_or(toL, Vec3{0.f, 0.f, 1.f});
    lx = L.x, ly = L.y, lz = L.z;
    // the emitter's projected area towards the point: rect/disk one-sided, cos to the emission axis;
    // cylinder (lateral surface) sin to its axis; sphere isotropic. Then the shaping cone and focus
    // (1 for unshaped lights). The kind is the same for the whole loop.
    const bool facing = Lp.kind == LightKind::Rect || Lp.kind == LightKind::Disk;
    const bool tube = Lp.kind == LightKind::Cylinder;
    const float c = -(lx * Lp.direction.x + ly * Lp.direction.y + lz * Lp.direction.z);
    const float tube_sin = std::sqrt(std::max(0.f, 1.f - c * c));
    const float projected = facing ? std::max(0.f, c) : tube ? tube_sin : 1.f;
    const float t = std::min(1.f, std::max(0.f, (c - Lp.cone_lo) * Lp.cone_scale));
    const float focus = Lp.focus > 0.f ? fast_pow(std::max(std::fabs(c), 1e-30f), Lp.focus) : 1.f;
    falloff = Lp.area / d2 * (projected * (t * t * (3.f - 2.f * t)) * focus);
}

}  // namespace hairusd
