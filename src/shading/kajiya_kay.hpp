// Kajiya-Kay hair shading and the seed's sphere self-shadow model.
// Pure functions of unit vectors, safe for every input: sines are clamped at 0
// so light or view parallel to the tangent gives 0, never NaN.
#pragma once
#include <algorithm>
#include <cmath>

namespace hairusd {

struct Vec3 {
    float x = 0, y = 0, z = 0;
};
inline Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline Vec3 operator*(Vec3 a, float s) { return {a.x * s, a.y * s, a.z * s}; }
inline float dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 cross(Vec3 a, Vec3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
inline float length(Vec3 a) { return std::sqrt(dot(a, a)); }
inline Vec3 normalize_or(Vec3 a, Vec3 fallback) {
    float l = length(a);
    return (l > 1e-20f && std::isfinite(l)) ? a * (1.f / l) : fallback;
}

struct KajiyaKay {
    float diffuse = 0.8f, specular = 0.3f, exponent = 60.f;
};

// Returns (diffuse term, specular term) for tangent T, direction to light L,
// direction to eye E, all unit. Diffuse: sin(T, L). Specular: the cosine between
// E and the cone of mirror directions around T (R.T = -L.T):
// max(0, sinTL sinTE - (T.L)(T.E))^p. Symmetric under T -> -T.
inline void kajiya_kay(Vec3 T, Vec3 L, Vec3 E, float exponent, float& diff, float& spec) {
    const float tl = std::clamp(dot(T, L), -1.f, 1.f), te = std::clamp(dot(T, E), -1.f, 1.f);
    const float sl = std::sqrt(std::max(0.f, 1.f - tl * tl)), se = std::sqrt(std::max(0.f, 1.f - te * te));
    diff = sl;
    const float c = sl * se - tl * te;
    spec = c > 0.f ? std::pow(std::min(c, 1.f), exponent) : 0.f;
}

// Penetration distance in the unit sphere model: a point at normalised depth d
// below the surface along escape normal n, light direction L (unit).
// t(n) = d, t(-n) = 2 - d.
inline float sphere_penetration(Vec3 n, Vec3 L, float d) {
    d = std::clamp(std::isfinite(d) ? d : 0.f, 0.f, 1.f);
    const float r = 1.f - d, c = std::clamp(dot(n, L), -1.f, 1.f);
    // a distance: never negative (float rounding at n = L gives -1e-5, i.e. attenuation > 1)
    return std::max(0.f, -r * c + std::sqrt(std::max(0.f, 1.f - r * r * (1.f - c * c))));
}

}  // namespace hairusd
