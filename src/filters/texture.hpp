// Texture lookups at the hairs' root uv (seed: hairtype attributes "a map can be specified to provide a
// lookup value at the hair's (u,v) index"). OpenImageIO reads the MIP level in Python
// (hairusd/render/maps.py); the lookup of every hair at once is here.
#pragma once
#include <cstddef>
#include <cstdint>

namespace hairusd {

enum class TexWrap : int { Black = 0, Clamp = 1, Periodic = 2, Mirror = 3 };

struct TextureLevel {
    const float* texels = nullptr;  // (height, width, channels), row 0 at the top of the image (v = 1)
    int width = 0, height = 0, channels = 0;
    TexWrap wrap_s = TexWrap::Periodic, wrap_t = TexWrap::Clamp;
};

// Bilinear lookup of channels [first, first + count) at n USD texture coordinates st (n, 2): s = u
// runs left to right, t = v bottom to top (the image is flipped: row = (1 - v) * height), texel
// centres at half-integers. Writes out[i * count + k]; non-finite coordinates leave out[i] untouched
// (the caller's fallback). Channels past the image's repeat its last one (grey maps give grey RGB).
void texture_bilinear(const TextureLevel& tex, const float* st, size_t n, int first, int count, float* out);

// The lookups of the hairs `rows` (n indices into st (C, 2)), trilinear between `lo` and `hi` (hi null:
// lo alone) with hi's weight `frac`, written in place: out[row * row_stride + k] for k < count (<= 4).
// A coordinate that is not finite gives `fallback` (count values), blended as a lookup is: the values
// of texture_bilinear on each level blended in float, bit for bit, without the arrays in between.
void texture_trilinear_rows(const TextureLevel& lo, const TextureLevel* hi, double frac, const float* st,
                            const int64_t* rows, size_t n, int first, int count, const float* fallback, float* out,
                            size_t row_stride);

}  // namespace hairusd
