// The EXR's channels (see exr_channels.hpp).
#include "image/exr_channels.hpp"

#include <cmath>
#include <cstring>
#include <limits>

#include "common/parallel.hpp"

namespace hairusd {

// Integer arithmetic on the float's bits (F. Giesen's float_to_half_fast3_rtne); values below the
// smallest normal half are rounded by one float addition that lines their bits up. Checked against
// numpy's astype(float16) on every float32 bit pattern once; the tests check a dense sample.
uint16_t float_to_half(float value) {
    uint32_t x;
    std::memcpy(&x, &value, 4);
    const uint32_t sign = (x >> 16) & 0x8000u;
    x &= 0x7fffffffu;
    uint32_t out;
    if (x >= 0x47800000u) {  // 65536 and up, inf, NaN (65520 .. 65536 overflow in the rounding below)
        out = x > 0x7f800000u ? 0x7e00u : 0x7c00u;
    } else if (x < 0x38800000u) {  // below 2^-14: a subnormal half, or zero
        constexpr uint32_t kMagic = ((127 - 15) + (23 - 10) + 1) << 23;  // 0.5f
        float f, magic;
        std::memcpy(&f, &x, 4);
        std::memcpy(&magic, &kMagic, 4);
        f += magic;  // the float adder rounds (to nearest even) at the subnormal half's last bit
        uint32_t u;
        std::memcpy(&u, &f, 4);
        out = u - kMagic;
    } else {
        const uint32_t odd = (x >> 13) & 1u;
        x += (uint32_t(15 - 127) << 23) + 0xfffu + odd;  // rebias the exponent, round half to even
        out = x >> 13;
    }
    return uint16_t(out | sign);
}

void exr_channels(const float* rgba, const float* depth, const int32_t* hair_id, const float* transmittance,
                  size_t n, bool half, ExrChannels out) {
    constexpr float kBig = std::numeric_limits<float>::max();
    parallel_for(n, [&](size_t b, size_t e, unsigned) {
        if (half) {
            uint16_t* p = static_cast<uint16_t*>(out.rgba_planes);
            uint16_t* t = static_cast<uint16_t*>(out.transmittance);
            for (size_t i = b; i < e; ++i) {
                for (size_t k = 0; k < 4; ++k) p[k * n + i] = float_to_half(rgba[i * 4 + k]);
                t[i] = float_to_half(transmittance[i]);
            }
        } else {
            float* p = static_cast<float*>(out.rgba_planes);
            float* t = static_cast<float*>(out.transmittance);
            for (size_t i = b; i < e; ++i) {
                for (size_t k = 0; k < 4; ++k) p[k * n + i] = rgba[i * 4 + k];
                t[i] = transmittance[i];
            }
        }
        for (size_t i = b; i < e; ++i) {
            out.depth[i] = std::isfinite(depth[i]) ? depth[i] : kBig;  // no surface (inf), or anything not finite
            out.hair_id[i] = uint32_t(hair_id[i]) + 1u;                 // -1 (no hair) -> 0: wraps exactly so
        }
    }, 1 << 15);
}

}  // namespace hairusd
