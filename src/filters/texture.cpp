// Bilinear texture lookups (see texture.hpp).
#include "filters/texture.hpp"

#include <algorithm>
#include <cmath>

#include "common/parallel.hpp"

namespace hairusd {
namespace {

// Texel index under the wrap mode; -1 for black outside.
inline int wrap_index(int i, int n, TexWrap mode) {
    if (i >= 0 && i < n) return i;
    switch (mode) {
        case TexWrap::Black: return -1;
        case TexWrap::Clamp: return std::clamp(i, 0, n - 1);
        case TexWrap::Periodic: {
            const int r = i % n;
            return r < 0 ? r + n : r;
        }
        case TexWrap::Mirror: {
            const int p = 2 * n, r0 = i % p, r = r0 < 0 ? r0 + p : r0;
            return r < n ? r : p - 1 - r;
        }
    }
    return -1;
}

// One lookup at (u, v) into o[0, count); false (o untouched) where the coordinates are not finite or
// too far out.
inline bool bilinear_at(const TextureLevel& tex, double u, double v, int first, int count, float* o) {
    const int W = tex.width, H = tex.height, C = tex.channels;
    if (!std::isfinite(u) || !std::isfinite(v)) return false;
    // far-out coordinates: bring them near the image first (periodic/mirror keep their phase)
    double x = u * W - 0.5, y = (1.0 - v) * H - 0.5;
    if (std::fabs(x) > 1e8 || std::fabs(y) > 1e8) return false;
    const double fx0 = std::floor(x), fy0 = std::floor(y);
    const float fx = float(x - fx0), fy = float(y - fy0);
    const int x0 = int(fx0), y0 = int(fy0);
    const int xs[2] = {wrap_index(x0, W, tex.wrap_s), wrap_index(x0 + 1, W, tex.wrap_s)};
    const int ys[2] = {wrap_index(y0, H, tex.wrap_t), wrap_index(y0 + 1, H, tex.wrap_t)};
    const float wx[2] = {1.f - fx, fx}, wy[2] = {1.f - fy, fy};
    for (int k = 0; k < count; ++k) o[k] = 0.f;
    for (int jy = 0; jy < 2; ++jy) {
        if (ys[jy] < 0) continue;
        for (int jx = 0; jx < 2; ++jx) {
            if (xs[jx] < 0) continue;
            const float wgt = wx[jx] * wy[jy];
            const float* t = tex.texels + (size_t(ys[jy]) * W + xs[jx]) * C;
            for (int k = 0; k < count; ++k) o[k] += wgt * t[std::min(first + k, C - 1)];
        }
    }
    return true;
}

inline bool usable(const TextureLevel& tex, int count) {
    return tex.texels && tex.width > 0 && tex.height > 0 && tex.channels > 0 && count > 0;
}

}  // namespace

void texture_bilinear(const TextureLevel& tex, const float* st, size_t n, int first, int count, float* out) {
    if (!usable(tex, count)) return;
    parallel_for(n, [&](size_t b, size_t e, unsigned) {
        for (size_t i = b; i < e; ++i) bilinear_at(tex, st[i * 2], st[i * 2 + 1], first, count, out + i * size_t(count));
    }, 8192);
}

void texture_trilinear_rows(const TextureLevel& lo, const TextureLevel* hi, double frac, const float* st,
                            const int64_t* rows, size_t n, int first, int count, const float* fallback, float* out,
                            size_t row_stride) {
    if (!usable(lo, count) || count > 4) return;
    const float w_lo = float(1.0 - frac), w_hi = float(frac);
    parallel_for(n, [&](size_t b, size_t e, unsigned) {
        for (size_t i = b; i < e; ++i) {
            const size_t c = size_t(rows[i]);
            float a[4], z[4];
            for (int k = 0; k < count; ++k) a[k] = z[k] = fallback[k];
            bilinear_at(lo, st[c * 2], st[c * 2 + 1], first, count, a);
            float* o = out + c * row_stride;
            if (!hi) {
                for (int k = 0; k < count; ++k) o[k] = a[k];
                continue;
            }
            bilinear_at(*hi, st[c * 2], st[c * 2 + 1], first, count, z);
            for (int k = 0; k < count; ++k) o[k] = a[k] * w_lo + z[k] * w_hi;  // (numpy's blend, in float)
        }
    }, 8192);
}

}  // namespace hairusd
