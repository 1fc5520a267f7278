// Premultiplied linear RGBA -> 8-bit sRGB with straight alpha (see srgb.hpp).
#include "image/srgb.hpp"

#include <algorithm>
#include <cmath>

#include "common/parallel.hpp"

namespace hairusd {

float srgb_encode(float x) {
    x = x > 0.f ? std::min(x, 1.f) : 0.f;  // NaN fails the test: 0
    return x <= 0.0031308f ? 12.92f * x : 1.055f * std::pow(x, 1.f / 2.4f) - 0.055f;
}

void srgb8_from_premultiplied(const float* rgba, size_t n, uint8_t* out) {
    parallel_for(n, [&](size_t b, size_t e, unsigned) {
        for (size_t i = b; i < e; ++i) {
            const float* p = rgba + i * 4;
            const float a = p[3] > 0.f ? std::min(p[3], 1.f) : 0.f;
            const float inv = p[3] > 0.f ? 1.f / std::max(p[3], 1e-12f) : 0.f;  // straight colour
            for (int k = 0; k < 3; ++k) out[i * 4 + k] = uint8_t(std::lround(srgb_encode(p[k] * inv) * 255.f));
            out[i * 4 + 3] = uint8_t(std::lround(a * 255.f));
        }
    }, 16384);
}

}  // namespace hairusd
