// Mesh shading (see mesh_shading.hpp). The per-triangle pass keeps the order of operations of the
// numpy code it replaced (delegate.sync_meshes), in double precision, so that its colours are the
// same to the bit.
#include "shading/mesh_shading.hpp"

#include <algorithm>
#include <cmath>

#include "common/parallel.hpp"

namespace hairusd {
namespace {

void flat_normal(const double* t, double n[3]) {
    const double u[3] = {t[3] - t[0], t[4] - t[1], t[5] - t[2]};
    const double v[3] = {t[6] - t[0], t[7] - t[1], t[8] - t[2]};
    n[0] = u[1] * v[2] - u[2] * v[1];
    n[1] = u[2] * v[0] - u[0] * v[2];
    n[2] = u[0] * v[1] - u[1] * v[0];
    const double len = std::max(std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), 1e-30);
    n[0] /= len, n[1] /= len, n[2] /= len;
}

}  // namespace

void shade_mesh_triangles(const double* cam, const double* base, size_t count, const std::vector<MeshLight>& lights,
                          float* out) {
    parallel_for(count, [&](size_t b, size_t e, unsigned) {
        for (size_t i = b; i < e; ++i) {
            const double* t = cam + 9 * i;
            double n[3];
            flat_normal(t, n);
            double centre[3];
            for (int k = 0; k < 3; ++k) centre[k] = (t[k] + t[3 + k] + t[6 + k]) / 3.0;
            const double* c = base + 3 * i;
            double shade[3] = {0.0, 0.0, 0.0};
            for (const MeshLight& li : lights) {
                if (li.kind == int(LightKind::Dome)) {
                    for (int k = 0; k < 3; ++k) shade[k] += li.radiance[k] * c[k];
                    continue;
                }
                double L[3], fall = 1.0;
                if (li.kind == int(LightKind::Distant)) {
                    for (int k = 0; k < 3; ++k) L[k] = li.direction[k];
                } else {
                    double toL[3];
                    for (int k = 0; k < 3; ++k) toL[k] = li.position[k] - centre[k];
                    const double d2 = std::max(toL[0] * toL[0] + toL[1] * toL[1] + toL[2] * toL[2], 1e-12);
                    const double d = std::sqrt(d2);
                    for (int k = 0; k < 3; ++k) L[k] = toL[k] / d;
                    fall = li.area / d2;
                }
                const double ndl = std::fabs(n[0] * L[0] + n[1] * L[1] + n[2] * L[2]);
                const double w = kMeshDiffuse * ndl * fall;
                for (int k = 0; k < 3; ++k) shade[k] += li.radiance[k] * c[k] * w;
            }
            for (int k = 0; k < 3; ++k) out[3 * i + k] = float(shade[k]);
        }
    }, 4096);
}

void shade_mesh_pixels(MeshLayer& layer, const int32_t* tri_index, const double* cam, const double* base,
                       size_t count, const ViewParams& view, const std::vector<LightParams>& lights,
                       const std::vector<const DeepShadowMap*>& maps, const std::vector<int>& light_map) {
    const size_t W = size_t(layer.width), n = W * size_t(layer.height);
    parallel_for(n, [&](size_t b, size_t e, unsigned) {
        for (size_t p = b; p < e; ++p) {
            const int32_t t = tri_index[p];
            const float depth = layer.depth[p];
            if (t < 0 || size_t(t) >= count || !std::isfinite(depth)) continue;
            double nd[3];
            flat_normal(cam + 9 * size_t(t), nd);
            const Vec3 N{float(nd[0]), float(nd[1]), float(nd[2])};
            // the pixel centre back to camera space at the layer's depth
            const double qx = double(p % W) + 0.5, qy = double(p / W) + 0.5;
            const double D = view.ortho ? 1.0 : double(depth);
            const Vec3 P{float((qx - view.cx) / view.sx * D), float(-(qy - view.cy) / view.sy * D), -depth};
            const double* c = base + 3 * size_t(t);
            float shade[3] = {0.f, 0.f, 0.f};
            for (size_t l = 0; l < lights.size(); ++l) {
                const LightParams& Lp = lights[l];
                const int m = l < light_map.size() ? light_map[l] : -1;
                const DeepShadowMap* map = m >= 0 && size_t(m) < maps.size() ? maps[size_t(m)] : nullptr;
                const float frac = map ? map->light_fraction(P, N, Receiver::Surface) : 1.f;
                float w;
                if (Lp.kind == LightKind::Dome) {
                    w = frac;
                } else {
                    // as the per-triangle pass: the light's direction, and area / d^2 for a positional
                    // light (two-sided, without the hair's one-sided emitter factor)
                    Vec3 L = Lp.direction;
                    float fall = 1.f;
                    if (Lp.kind != LightKind::Distant) {
                        const Vec3 toL = Lp.position - P;
                        const float d2 = std::max(dot(toL, toL), 1e-12f);
                        L = toL * (1.f / std::sqrt(d2));
                        fall = Lp.area / d2;
                    }
                    w = float(kMeshDiffuse) * std::fabs(dot(N, L)) * fall * frac;
                }
                shade[0] += Lp.radiance.x * float(c[0]) * w;
                shade[1] += Lp.radiance.y * float(c[1]) * w;
                shade[2] += Lp.radiance.z * float(c[2]) * w;
            }
            for (int k = 0; k < 3; ++k) layer.rgb[3 * p + k] = shade[k];
        }
    }, 4096);
}

}  // namespace hairusd
