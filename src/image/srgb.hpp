// Display encoding of the composited frame: premultiplied linear RGBA -> straight-alpha 8-bit sRGB
// (the PNG written beside the EXR).
#pragma once
#include <cstddef>
#include <cstdint>

namespace hairusd {

// The sRGB transfer function of a linear value, clamped to [0, 1] (NaN -> 0).
float srgb_encode(float linear);

// The 8-bit sRGB code of a linear value: exactly lround(srgb_encode(x) * 255) (the table below).
uint8_t srgb8_code(float linear);

// rgba: n pixels of premultiplied linear RGBA; out: n pixels of straight-alpha sRGB bytes,
// rounded to nearest (exactly lround(srgb_encode(x) * 255), from a table of the 255 code
// thresholds). Threaded.
void srgb8_from_premultiplied(const float* rgba, size_t n, uint8_t* out);

}  // namespace hairusd
