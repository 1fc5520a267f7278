// Tessellation: motion blur's time sampling (see motion.hpp).
#include "tessellate/motion.hpp"

#include <algorithm>
#include <cmath>

#include "tessellate/projection.hpp"

namespace hairusd {

ShutterTime shutter_time(const HairMotion& m, float tau) {
    const float* t = m.times;
    const int last = m.keys - 1;
    if (!(tau > t[0])) return {0, 0.f};  // also NaN
    if (tau >= t[last]) return {last - 1, 1.f};
    const int j = int(std::upper_bound(t, t + m.keys, tau) - t) - 1;  // t[j] <= tau < t[j + 1]
    const float span = t[j + 1] - t[j];
    return {j, span > 0.f ? std::clamp((tau - t[j]) / span, 0.f, 1.f) : 0.f};
}

int motion_copies(const HairMotion& m, size_t off, int n, const ViewParams& view) {
    if (m.max_copies <= 1) return 1;
    double longest = 0.0;
    for (int i = 0; i < n; ++i) {
        double path = 0.0, lx = 0.0, ly = 0.0;
        bool have = false;
        for (int k = 0; k < m.keys; ++k) {
            const float* p = m.points + (size_t(k) * m.point_count + off + size_t(i)) * 3;
            double px, py, depth, scale;
            if (!project(view, to_cam(m.to_camera + 16 * k, p), px, py, depth, scale)) continue;
            if (have) path += std::hypot(px - lx, py - ly);
            lx = px, ly = py, have = true;
        }
        longest = std::max(longest, path);
    }
    const double step = m.step_px > 0.f ? double(m.step_px) : 1.0;
    const double copies = std::ceil(longest / step);
    return copies >= double(m.max_copies) ? m.max_copies : std::max(1, int(copies));
}

float copy_time(int32_t id, int k, int copies) {
    if (copies <= 1) return 0.5f;
    uint32_t h = uint32_t(id) * 0x9E3779B1u;  // a per-hair offset (integer hash, deterministic)
    h ^= h >> 16;
    h *= 0x85EBCA6Bu;
    h ^= h >> 13;
    const float xi = float(h >> 8) * (1.f / 16777216.f);
    return (float(k) + xi) / float(copies);
}

}  // namespace hairusd
