// A 3-vector of floats and its few operations: what the lights, the shading and the tessellator's
// camera-space tangents and normals share.
#pragma once
#include <cmath>
#include <limits>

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
// a / |a|, or the fallback where |a| is 0 or not finite. Branch-free (selects), so that the vertex
// shading's batch loops that call it vectorise.
inline Vec3 normalize_or(Vec3 a, Vec3 fallback) {
    const float l = length(a);
    const bool ok = l > 1e-20f && l < std::numeric_limits<float>::infinity();
    const float k = ok ? 1.f / l : 0.f;
    return {ok ? a.x * k : fallback.x, ok ? a.y * k : fallback.y, ok ? a.z * k : fallback.z};
}

// Row-vector transforms by a 4x4 double matrix (p' = [p, 1] M, d' = [d, 0] M), as the tessellator's
// rows go to camera space and the shadow maps' to light space.
inline Vec3 transform_point(const double* M, Vec3 p) {
    return {float(p.x * M[0] + p.y * M[4] + p.z * M[8] + M[12]), float(p.x * M[1] + p.y * M[5] + p.z * M[9] + M[13]),
            float(p.x * M[2] + p.y * M[6] + p.z * M[10] + M[14])};
}
inline Vec3 transform_direction(const double* M, Vec3 d) {
    return {float(d.x * M[0] + d.y * M[4] + d.z * M[8]), float(d.x * M[1] + d.y * M[5] + d.z * M[9]),
            float(d.x * M[2] + d.y * M[6] + d.z * M[10])};
}

}  // namespace hairusd
