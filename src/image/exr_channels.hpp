// The EXR's channels from the composited frame (io/images.py writes them with OpenEXR): RGBA split
// into planes (half, or float), depth with every non-finite value as the largest float, hair ids + 1
// (0: no hair), transmittance (half, or float). One threaded pass: numpy's transpose and casts took a
// quarter of a second on one core at 3840x2160.
#pragma once
#include <cstddef>
#include <cstdint>

namespace hairusd {

// float -> IEEE binary16 bits, rounded to nearest even (as numpy's astype(float16) and OpenEXR's half):
// 65520 and up give inf, NaN a quiet NaN.
uint16_t float_to_half(float value);

struct ExrChannels {
    void* rgba_planes;     // 4 planes of n values: uint16 (half bits) or float
    float* depth;          // n
    uint32_t* hair_id;     // n
    void* transmittance;   // n: uint16 (half bits) or float
};

void exr_channels(const float* rgba, const float* depth, const int32_t* hair_id, const float* transmittance,
                  size_t n, bool half, ExrChannels out);

}  // namespace hairusd
