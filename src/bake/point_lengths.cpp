// Hair length per control point (see point_lengths.hpp).
#include "bake/point_lengths.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "common/parallel.hpp"
#include "curves/curves.hpp"

namespace hairusd {

void point_length_shares(const float* points, const int32_t* counts, size_t curves, float* out) {
    const std::vector<int64_t> off = prefix_offsets(counts, curves);
    parallel_for(curves, [&](size_t b, size_t e, unsigned) {
        for (size_t c = b; c < e; ++c) {
            const int64_t a = off[c], z = off[c + 1];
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
    }, 1024);
}

}  // namespace hairusd
