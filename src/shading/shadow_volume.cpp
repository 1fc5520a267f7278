// Reference self-shadowing by marching rays through splatted strands (see shadow_volume.hpp).
#include "shading/shadow_volume.hpp"

#include <algorithm>
#include <cmath>

#include "common/fastmath.hpp"

namespace hairusd {

void ShadowVolume::set_bounds(Vec3 lo, Vec3 hi, int resolution) {
    const float ext = std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z, 1e-6f});
    resolution = std::max(2, resolution);
    h_ = ext / float(resolution);
    origin_ = lo - Vec3{2 * h_, 2 * h_, 2 * h_};
    n_[0] = int(std::ceil((hi.x - lo.x) / h_)) + 5;
    n_[1] = int(std::ceil((hi.y - lo.y) / h_)) + 5;
    n_[2] = int(std::ceil((hi.z - lo.z) / h_)) + 5;
    sigma_.assign(size_t(n_[0]) * n_[1] * n_[2], 0.f);
}

void ShadowVolume::build(const float* points, const int32_t* counts, size_t curves, const float* widths,
                         int resolution) {
    size_t n = 0;
    for (size_t c = 0; c < curves; ++c) n += size_t(std::max(0, counts[c]));
    Vec3 lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
    for (size_t i = 0; i < n; ++i) {
        const float* p = points + i * 3;
        if (!(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) continue;
        lo = {std::min(lo.x, p[0]), std::min(lo.y, p[1]), std::min(lo.z, p[2])};
        hi = {std::max(hi.x, p[0]), std::max(hi.y, p[1]), std::max(hi.z, p[2])};
    }
    if (!(lo.x <= hi.x)) return;
    set_bounds(lo, hi, resolution);
    add_polylines(points, counts, curves, widths);
}

void ShadowVolume::splat(float x, float y, float z, float amount) {
    const int i = floor_int(x), j = floor_int(y), k = floor_int(z);
    const float fx = x - i, fy = y - j, fz = z - k;
    for (int c = 0; c < 8; ++c) {
        const int ii = i + (c & 1), jj = j + ((c >> 1) & 1), kk = k + ((c >> 2) & 1);
        if (ii < 0 || jj < 0 || kk < 0 || ii >= n_[0] || jj >= n_[1] || kk >= n_[2]) continue;
        const float w = ((c & 1) ? fx : 1 - fx) * (((c >> 1) & 1) ? fy : 1 - fy) * (((c >> 2) & 1) ? fz : 1 - fz);
        sigma_[(size_t(kk) * n_[1] + jj) * n_[0] + ii] += w * amount;
    }
}

void ShadowVolume::add_polylines(const float* points, const int32_t* counts, size_t curves, const float* widths) {
    if (sigma_.empty()) return;
    const float inv_volume = 1.f / (h_ * h_ * h_);
    size_t off = 0;
    for (size_t c = 0; c < curves; ++c) {
        const int n = std::max(0, counts[c]);
        for (int i = 0; i + 1 < n; ++i) {
            const float* a = points + (off + i) * 3;
            const float* b = points + (off + i + 1) * 3;
            const float wa = widths[off + i], wb = widths[off + i + 1];
            const Vec3 d{b[0] - a[0], b[1] - a[1], b[2] - a[2]};
            const float len = length(d);
            if (!(len > 0.f) || !std::isfinite(len) || !(wa >= 0.f) || !(wb >= 0.f)) continue;
            const int pieces = std::max(1, int(std::ceil(len / (0.25f * h_))));
            for (int s = 0; s < pieces; ++s) {
                const float t = (s + 0.5f) / pieces;
                const float w = wa + t * (wb - wa);
                const float amount = 0.78539816f * w * (len / pieces) * inv_volume;  // pi/4 * w * l / V
                splat((a[0] + t * d.x - origin_.x) / h_ - 0.5f, (a[1] + t * d.y - origin_.y) / h_ - 0.5f,
                      (a[2] + t * d.z - origin_.z) / h_ - 0.5f, amount);
            }
        }
        off += size_t(n);
    }
}

void ShadowVolume::add_opaque(const float* points, size_t count, float optical_depth) {
    if (sigma_.empty()) return;
    std::vector<uint8_t> hit(sigma_.size(), 0);
    for (size_t i = 0; i < count; ++i) {
        const float* p = points + i * 3;
        if (!(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) continue;
        const int x = floor_int((p[0] - origin_.x) / h_), y = floor_int((p[1] - origin_.y) / h_),
                  z = floor_int((p[2] - origin_.z) / h_);
        if (x < 0 || y < 0 || z < 0 || x >= n_[0] || y >= n_[1] || z >= n_[2]) continue;
        hit[(size_t(z) * n_[1] + y) * n_[0] + x] = 1;
    }
    const float sigma = optical_depth / h_;
    for (size_t v = 0; v < sigma_.size(); ++v)
        if (hit[v]) sigma_[v] += sigma;
}

float ShadowVolume::sample(float x, float y, float z) const {
    const int i = floor_int(x), j = floor_int(y), k = floor_int(z);
    const float fx = x - i, fy = y - j, fz = z - k;
    float v = 0.f;
    for (int c = 0; c < 8; ++c) {
        const int ii = i + (c & 1), jj = j + ((c >> 1) & 1), kk = k + ((c >> 2) & 1);
        if (ii < 0 || jj < 0 || kk < 0 || ii >= n_[0] || jj >= n_[1] || kk >= n_[2]) continue;
        const float w = ((c & 1) ? fx : 1 - fx) * (((c >> 1) & 1) ? fy : 1 - fy) * (((c >> 2) & 1) ? fz : 1 - fz);
        v += w * sigma_[(size_t(kk) * n_[1] + jj) * n_[0] + ii];
    }
    return v;
}

float ShadowVolume::optical_depth(Vec3 p, Vec3 d, float skip) const {
    if (sigma_.empty() || !std::isfinite(p.x + p.y + p.z) || !std::isfinite(d.x + d.y + d.z)) return 0.f;
    // clip the ray to the grid's box, then march it in half-voxel steps
    const float o[3] = {p.x, p.y, p.z}, v[3] = {d.x, d.y, d.z};
    const float lo[3] = {origin_.x, origin_.y, origin_.z};
    float t0 = std::max(skip, 0.f), t1 = 1e30f;
    for (int a = 0; a < 3; ++a) {
        const float hi = lo[a] + h_ * float(n_[a]);
        if (std::fabs(v[a]) < 1e-12f) {
            if (o[a] < lo[a] || o[a] > hi) return 0.f;
            continue;
        }
        float ta = (lo[a] - o[a]) / v[a], tb = (hi - o[a]) / v[a];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
    }
    const float step = 0.5f * h_;
    float tau = 0.f;
    for (float s = t0 + 0.5f * step; s < t1; s += step) {
        tau += step * sample((p.x + d.x * s - origin_.x) / h_ - 0.5f, (p.y + d.y * s - origin_.y) / h_ - 0.5f,
                             (p.z + d.z * s - origin_.z) / h_ - 0.5f);
    }
    return tau;
}

}  // namespace hairusd
