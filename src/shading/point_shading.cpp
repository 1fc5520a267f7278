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

// A batch's shading; the fibre batch's with the points' eye terms where given: gathered from
// pts.eye_terms into terms (in batch order) and read, or computed and scattered back.
void shade_batch(VertexBatch& batch, const VertexBatch::Context& ctx, const PointInputs&, const std::vector<size_t>&,
                 std::vector<float>&) {
    batch.shade(ctx);
}
void shade_batch(FiberBatch& batch, const VertexBatch::Context& ctx, const PointInputs& pts,
                 const std::vector<size_t>& slot, std::vector<float>& terms) {
    if (!pts.eye_terms) {
        batch.shade(ctx);
        return;
    }
    constexpr int K = FiberBatch::kEyeTerms;
    terms.resize(batch.size() * K);
    if (pts.reuse_eye_terms)
        for (size_t k = 0; k < batch.size(); ++k) std::copy_n(pts.eye_terms + slot[k] * K, K, terms.data() + k * K);
    batch.shade(ctx, terms.data(), pts.reuse_eye_terms);
    if (!pts.reuse_eye_terms)
        for (size_t k = 0; k < batch.size(); ++k) std::copy_n(terms.data() + k * K, K, pts.eye_terms + slot[k] * K);
}

// One shade_points call as its workers see it: the prim, the points, the camera (M: world -> camera, row
// vectors), the render's setup, the points shaded (at; null: all) and where the radiance goes. With
// `finish` each point takes pts.base and its sRGB code in shade_range; otherwise fill_between adds them.
struct PointJob {
    const HairInput& in;
    const PointInputs& pts;
    const double* M;
    bool ortho;
    const ShadeSetup& setup;
    const HairPrimvars& pv;
    const uint32_t* at;
    bool finish;
    float* rgb;
    uint8_t* srgb8;
};

// The gathering and shading of points by one worker, with its batch, kBatch points at a time: the
// entries [b, e) of job.at (or the points [b, e) themselves).
template <class Batch>
void shade_range(const PointJob& job, size_t b, size_t e, Batch& batch) {
    const HairInput& in = job.in;
    const PointInputs& pts = job.pts;
    const double* M = job.M;
    const ShadeSetup& setup = job.setup;
    const uint32_t* at = job.at;
    float* rgb = job.rgb;
    const bool finish = job.finish;
    CurveMaterial m{};
    int32_t loaded = -1;  // the curve whose material m holds
    bool drawn = false;
    int nseg = 1;
    std::vector<size_t> slot;  // the point of each batch entry
    slot.reserve(RibbonShader::kBatch);
    const float* base = finish ? pts.base : nullptr;
    std::vector<float> terms;  // the batch's eye terms (shade_batch)
    auto flush = [&]() {
        if (batch.size() == 0) return;
        shade_batch(batch, setup.context(), pts, slot, terms);
        const float *r = batch.r(), *g = batch.g(), *bl = batch.b();
        for (size_t k = 0; k < batch.size(); ++k) {
            float* o = rgb + 3 * slot[k];
            o[0] = r[k], o[1] = g[k], o[2] = bl[k];
            if (base) {
                const float* a = base + 3 * slot[k];
                o[0] += a[0], o[1] += a[1], o[2] += a[2];
            }
        }
        batch.clear();
        slot.clear();
    };
    for (size_t j = b; j < e; ++j) {
        const size_t i = at ? at[j] : j;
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
        const Vec3 color = vertex_color(in, m, job.pv.color, c, u, u / float(nseg));
        const Vec3 pc = transform_point(M, row3(pts.positions, i));
        const Vec3 T = normalize_or(transform_direction(M, row3(pts.tangents, i)), Vec3{0, 1, 0});
        const Vec3 eye = job.ortho ? Vec3{0, 0, 1} : normalize_or(pc * -1.f, Vec3{0, 0, 1});
        Vec3 n{0, 0, 1};
        float depth = 0.f;
        if (pts.normals && pts.depths) {
            const Vec3 nc = transform_direction(M, row3(pts.normals, i));
            const float l = length(nc);
            n = (l > 1e-20f && std::isfinite(l)) ? nc * (1.f / l) : eye;
            depth = pts.depths[i];
        }
        batch.push(pc, T, n, depth, color, m.vertex);
        slot.push_back(i);
        if (batch.size() >= RibbonShader::kBatch) flush();
    }
    flush();
    if (job.srgb8 && finish && !at)
        for (size_t k = 3 * b; k < 3 * e; ++k) job.srgb8[k] = srgb8_code(rgb[k]);
}

// The points shaded at a stride: along each run of one curve's consecutive points, its first, every
// stride-th after it and its last.
std::vector<uint32_t> stride_points(const PointInputs& pts, int stride) {
    std::vector<uint32_t> at;
    at.reserve(pts.n / size_t(stride) + 1024);
    size_t start = 0;
    for (size_t i = 0; i < pts.n; ++i) {
        if (i > 0 && pts.curve[i] != pts.curve[i - 1]) start = i;
        const bool last = i + 1 == pts.n || pts.curve[i + 1] != pts.curve[i];
        if ((i - start) % size_t(stride) == 0 || last) at.push_back(uint32_t(i));
    }
    return at;
}

// The points between consecutive shaded ones of a curve, linear in the curve parameter u between them
// (the radiance, before pts.base and the encoding), then every point's base and sRGB code.
void fill_between(const PointInputs& pts, const std::vector<uint32_t>& at, float* rgb, uint8_t* srgb8) {
    const size_t gaps = at.size() > 0 ? at.size() - 1 : 0;
    parallel_for_dynamic(gaps, 16 * RibbonShader::kBatch, [&](size_t b, size_t e, unsigned) {
        for (size_t k = b; k < e; ++k) {
            const size_t lo = at[k], hi = at[k + 1];
            if (hi == lo + 1 || pts.curve[lo] != pts.curve[hi]) continue;
            const float u0 = pts.u[lo], du = pts.u[hi] - u0;
            for (size_t i = lo + 1; i < hi; ++i) {
                const float t = du != 0.f ? std::clamp((pts.u[i] - u0) / du, 0.f, 1.f) : float(i - lo) / float(hi - lo);
                for (int c = 0; c < 3; ++c) rgb[3 * i + c] = rgb[3 * lo + c] + t * (rgb[3 * hi + c] - rgb[3 * lo + c]);
            }
        }
    });
    parallel_for_dynamic(pts.n, 16 * RibbonShader::kBatch, [&](size_t b, size_t e, unsigned) {
        if (pts.base)
            for (size_t k = 3 * b; k < 3 * e; ++k) rgb[k] += pts.base[k];
        if (srgb8)
            for (size_t k = 3 * b; k < 3 * e; ++k) srgb8[k] = srgb8_code(rgb[k]);
    });
}

}  // namespace

void shade_points(const HairInput& in, const PointInputs& pts, const double world_to_camera[16], bool ortho,
                  const std::vector<LightParams>& lights, float* rgb, uint8_t* srgb8, int stride) {
    ViewParams view;
    view.ortho = ortho;
    const ShadeSetup setup(in, view, lights);  // the render's Context: lights, baked, exact fractions
    const HairPrimvars pv(in);
    const std::vector<uint32_t> at = stride > 1 ? stride_points(pts, stride) : std::vector<uint32_t>{};
    const size_t count = stride > 1 ? at.size() : pts.n;
    const bool finish = stride <= 1;
    const PointJob job{in, pts, world_to_camera, ortho, setup, pv, stride > 1 ? at.data() : nullptr, finish, rgb, srgb8};
    // chunks taken as the workers go (a worker that loses its core on a shared machine leaves the rest
    // to the others), each worker with its own batch
    const unsigned workers = worker_count();
    std::vector<FiberBatch> fiber(setup.fiber() ? workers : 0);
    std::vector<VertexBatch> kk(setup.fiber() ? 0 : workers);
    parallel_for_dynamic(count, 4 * RibbonShader::kBatch, [&](size_t b, size_t e, unsigned w) {
        if (setup.fiber())
            shade_range(job, b, e, fiber[w]);
        else
            shade_range(job, b, e, kk[w]);
    });
    if (!finish) fill_between(pts, at, rgb, srgb8);
}

}  // namespace hairusd
