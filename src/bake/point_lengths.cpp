// Hair length per control point (see point_lengths.hpp).
#include "bake/point_lengths.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "common/parallel.hpp"
#include "curves/curves.hpp"

namespace hairusd {

namespace {

// Shares of curve c's points into out[a..z), then, with widths, the weights.
inline void curve_shares(const float* points, int64_t a, int64_t z, float* out) {
    for (int64_t i = a; i < z; ++i) out[i] = 0.f;
    for (int64_t i = a; i + 1 < z; ++i) {
        const float* p = points + i * 3;
        const float dx = p[3] - p[0], dy = p[4] - p[1], dz = p[5] - p[2];
        float l = std::sqrt(dx * dx + dy * dy + dz * dz);
        if (!std::isfinite(l)) l = 0.f;
        out[i] += 0.5f * l;
        out[i + 1] += 0.5f * l;
    }
}

}  // namespace

void point_length_shares(const float* points, const int32_t* counts, size_t curves, float* out) {
    const Offsets off = prefix_offsets(counts, curves);
    parallel_for(curves, [&](size_t b, size_t e, unsigned) {
        for (size_t c = b; c < e; ++c) curve_shares(points, off[c], off[c + 1], out);
    }, 1024);
}

void point_hair_areas(const float* points, const int32_t* counts, size_t curves, const float* widths,
                      float scale, float* out) {
    const Offsets off = prefix_offsets(counts, curves);
    parallel_for(curves, [&](size_t b, size_t e, unsigned) {
        for (size_t c = b; c < e; ++c) {
            const int64_t a = off[c], z = off[c + 1];
            curve_shares(points, a, z, out);
            for (int64_t i = a; i < z; ++i) out[i] = (out[i] * std::max(widths[i], 0.f)) * scale;
        }
    }, 1024);
}

}  // namespace hairusd
