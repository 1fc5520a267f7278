// Kajiya-Kay hair shading and the seed's sphere self-shadow model.
// Pure functions of unit vectors, safe for every input: sines are clamped at 0
// so light or view parallel to the tangent gives 0, never NaN.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>

#include "common/fastmath.hpp"
#include "common/vec3.hpp"

namespace hairusd {

inline float clamp_unit(float c) { return std::min(std::max(c, -1.f), 1.f); }

// Kajiya-Kay from the cosines of the tangent with the light (tl) and the eye (te) and the eye's
// sine (se): diffuse sin(T, L); specular, the cosine between E and the cone of mirror directions
// around T (R.T = -L.T), max(0, sinTL sinTE - (T.L)(T.E))^p. Branch-free: the vertex shading's
// batch loops (vertex_shading.cpp) call it, and vectorise.
inline void kajiya_kay_terms(float tl, float te, float se, float exponent, float& diff, float& spec) {
    tl = clamp_unit(tl);
    const float sl = std::sqrt(std::max(0.f, 1.f - tl * tl));
    diff = sl;
    const float c = sl * se - tl * te;
    const float lobe = fast_pow(std::min(c, 1.f), exponent);  // computed either way: no branch
    spec = c > 0.f ? lobe : 0.f;
}

// The cosine and sine of the angle between the unit tangent T and the unit direction E.
inline void tangent_angle(Vec3 T, Vec3 E, float& cosine, float& sine) {
    cosine = clamp_unit(dot(T, E));
    sine = std::sqrt(std::max(0.f, 1.f - cosine * cosine));
}

// Returns (diffuse term, specular term) for tangent T, direction to light L, direction to eye E,
// all unit. Symmetric under T -> -T.
inline void kajiya_kay(Vec3 T, Vec3 L, Vec3 E, float exponent, float& diff, float& spec) {
    float te, se;
    tangent_angle(T, E, te, se);
    kajiya_kay_terms(dot(T, L), te, se, exponent, diff, spec);
}

// Penetration distance in the unit sphere model: a point at normalised depth d
// below the surface along escape normal n, light direction L (unit).
// t(n) = d, t(-n) = 2 - d.
inline float sphere_penetration(Vec3 n, Vec3 L, float d) {
    d = std::fabs(d) <= std::numeric_limits<float>::max() ? std::min(std::max(d, 0.f), 1.f) : 0.f;  // non-finite: the surface
    const float r = 1.f - d, c = clamp_unit(dot(n, L));
    // a distance: never negative (float rounding at n = L gives -1e-5, i.e. attenuation > 1)
    return std::max(0.f, -r * c + std::sqrt(std::max(0.f, 1.f - r * r * (1.f - c * c))));
}

}  // namespace hairusd
