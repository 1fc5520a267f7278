// The preview's point shading through the render's vertex shading (see point_shading.hpp).
#include "shading/point_shading.hpp"

#include <algorithm>
#include <cmath>

#include "common/parallel.hpp"
#include "common/view.hpp"
#include "image/srgb.hpp"
#include "shading/fiber_shading.hpp"
#include "shading/vertex_shading.hpp"
#include "tessellate/curve_rows.hpp"
#include "tessellate/material.hpp"
#include "tessellate/shade_step.hpp"
#include "tessellate/strand_sample.hpp"

namespace hairusd {
namespace {

Vec3 row3(const float* a, size_t i) { return {a[3 * i], a[3 * i + 1], a[3 * i + 2]}; }

// row-vector transforms by a 4x4 (double), as the tessellator's rows go to camera space
Vec3 to_point(const double* M, Vec3 p) {
    return {float(p.x * M[0] + p.y * M[4] + p.z * M[8] + M[12]), float(p.x * M[1] + p.y * M[5] + p.z * M[9] + M[13]),
            float(p.x * M[2] + p.y * M[6] + p.z * M[10] + M[14])};
}
Vec3 to_direction(const double* M, Vec3 d) {
    return {float(d.x * M[0] + d.y * M[4] + d.z * M[8]), float(d.x * M[1] + d.y * M[5] + d.z * M[9]),
            float(d.x * M[2] + d.y * M[6] + d.z * M[10])};
}

// The gathering and shading of points [b, e) by one worker, with its batch, kBatch points at a time.
template <class Batch>
void shade_range(const HairInput& in, const PointInputs& pts, const double* M, bool ortho, const ShadeSetup& setup,
                 const HairPrimvars& pv, size_t b, size_t e, Batch& batch, float* rgb, uint8_t* srgb8) {
    CurveMaterial m{};
    int32_t loaded = -1;  // the curve whose material m holds
    bool drawn = false;
    int nseg = 1;
    std::vector<size_t> slot;  // the point of each batch entry
    slot.reserve(RibbonShader::kBatch);
    auto flush = [&]() {
        if (batch.size() == 0) return;
        batch.shade(setup.context());
        const float *r = batch.r(), *g = batch.g(), *bl = batch.b();
        for (size_t k = 0; k < batch.size(); ++k) {
            float* o = rgb + 3 * slot[k];
            o[0] = r[k], o[1] = g[k], o[2] = bl[k];
            if (pts.base) {
                const float* a = pts.base + 3 * slot[k];
                o[0] += a[0], o[1] += a[1], o[2] += a[2];
            }
        }
        batch.clear();
        slot.clear();
    };
    for (size_t i = b; i < e; ++i) {
        const int32_t c = pts.curve[i];
        if (c != loaded) {
            loaded = c;
            drawn = c >= 0 && size_t(c) < in.curves && curve_material(in, c, m);
            nseg = drawn ? std::max(1, segment_count(in.topo, in.counts[c])) : 1;
        }
        if (!drawn) {
            rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = 0.f;  // not drawn by the render: black, base too
            continue;
        }
        const float u = pts.u[i];
        const Vec3 color = vertex_color(in, m, pv.color, c, u, u / float(nseg));
        const Vec3 pc = to_point(M, row3(pts.positions, i));
        const Vec3 T = normalize_or(to_direction(M, row3(pts.tangents, i)), Vec3{0, 1, 0});
        const Vec3 eye = ortho ? Vec3{0, 0, 1} : normalize_or(pc * -1.f, Vec3{0, 0, 1});
        Vec3 n{0, 0, 1};
        float depth = 0.f;
        if (pts.normals && pts.depths) {
            const Vec3 nc = to_direction(M, row3(pts.normals, i));
            const float l = length(nc);
            n = (l > 1e-20f && std::isfinite(l)) ? nc * (1.f / l) : eye;
            depth = pts.depths[i];
        }
        batch.push(pc, T, n, depth, color, m.vertex);
        slot.push_back(i);
        if (batch.size() >= RibbonShader::kBatch) flush();
    }
    flush();
    if (srgb8)
        for (size_t k = 3 * b; k < 3 * e; ++k) srgb8[k] = srgb8_code(rgb[k]);
}

}  // namespace

void shade_points(const HairInput& in, const PointInputs& pts, const double world_to_camera[16], bool ortho,
                  const std::vector<LightParams>& lights, float* rgb, uint8_t* srgb8) {
    ViewParams view;
    view.ortho = ortho;
    const ShadeSetup setup(in, view, lights);  // the render's Context: lights, baked, exact fractions
    const HairPrimvars pv(in);
    // chunks taken as the workers go (a worker that loses its core on a shared machine leaves the rest
    // to the others), each worker with its own batch
    const unsigned workers = worker_count();
    std::vector<FiberBatch> fiber(setup.fiber() ? workers : 0);
    std::vector<VertexBatch> kk(setup.fiber() ? 0 : workers);
    parallel_for_dynamic(pts.n, 4 * RibbonShader::kBatch, [&](size_t b, size_t e, unsigned w) {
        if (setup.fiber()) shade_range(in, pts, world_to_camera, ortho, setup, pv, b, e, fiber[w], rgb, srgb8);
        else shade_range(in, pts, world_to_camera, ortho, setup, pv, b, e, kk[w], rgb, srgb8);
    });
}

}  // namespace hairusd
