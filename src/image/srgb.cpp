// Premultiplied linear RGBA -> 8-bit sRGB with straight alpha (see srgb.hpp).
#include "image/srgb.hpp"

#include <algorithm>
#include <cmath>

#include "common/fastmath.hpp"
#include "common/parallel.hpp"

namespace hairusd {
namespace {

// The 8-bit code of a linear value: what the PNG holds.
inline int srgb_code(float x) { return int(std::lround(srgb_encode(x) * 255.f)); }

// threshold[k], k = 1..255: the smallest float whose code is k or more (the code never falls as the
// value grows), found by bisection over the floats in [0, 1] with srgb_code itself, so that counting
// the thresholds at or below a value gives exactly its code: eight comparisons instead of a pow
// per channel (tools/phase_bench.py --phase write times the PNG with the EXR).
struct SrgbThresholds {
    float t[256];
    SrgbThresholds() {
        t[0] = -INFINITY;
        for (int k = 1; k < 256; ++k) {
            uint32_t lo = 0, hi = float_to_bits(1.f);  // srgb_code(1) = 255 >= k
            while (lo < hi) {
                const uint32_t mid = lo + (hi - lo) / 2;
                if (srgb_code(bits_to_float(mid)) >= k) hi = mid;
                else lo = mid + 1;
            }
            t[k] = bits_to_float(lo);
        }
    }
    uint8_t code(float x) const {  // NaN compares false everywhere: 0, as srgb_encode
        int k = 0;
        for (int step = 128; step >= 1; step >>= 1) k = t[k + step] <= x ? k + step : k;
        return uint8_t(k);
    }
};

const SrgbThresholds& thresholds() {
    static const SrgbThresholds table;
    return table;
}

}  // namespace

uint8_t srgb8_code(float x) { return thresholds().code(x); }

float srgb_encode(float x) {
    x = x > 0.f ? std::min(x, 1.f) : 0.f;  // NaN fails the test: 0
    return x <= 0.0031308f ? 12.92f * x : 1.055f * std::pow(x, 1.f / 2.4f) - 0.055f;
}

void srgb8_from_premultiplied(const float* rgba, size_t n, uint8_t* out) {
    const SrgbThresholds& table = thresholds();
    parallel_for(n, [&](size_t b, size_t e, unsigned) {
        for (size_t i = b; i < e; ++i) {
            const float* p = rgba + i * 4;
            const float a = p[3] > 0.f ? std::min(p[3], 1.f) : 0.f;
            const float inv = p[3] > 0.f ? 1.f / std::max(p[3], 1e-12f) : 0.f;  // straight colour
            for (int k = 0; k < 3; ++k) out[i * 4 + k] = table.code(p[k] * inv);
            out[i * 4 + 3] = uint8_t(std::lround(a * 255.f));
        }
    }, 16384);
}

}  // namespace hairusd
