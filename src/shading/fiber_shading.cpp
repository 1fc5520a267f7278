// Batch shading with the fibre model (see fiber_shading.hpp). The fibre response comes from the
// hairtype's FiberModel over runs of vertices that share it; the dual-scattering terms are loops over
// the batch's arrays without calls or unpredictable branches, so that they vectorise (fast_exp; the
// core is built with -fno-trapping-math and -fno-math-errno, CMakeLists.txt).
#include "shading/fiber_shading.hpp"

#include <algorithm>
#include <cmath>

#include "common/fastmath.hpp"
#include "shading/fiber_bsdf.hpp"
#include "shading/kajiya_kay.hpp"
#include "shading/light_at.hpp"
#include "shading/shadow_terms.hpp"

namespace hairusd {
namespace {

constexpr float kInv2Pi = 0.159154943f;

// asin on [-1, 1], branch-free (fiber::fast_acos)
inline float fast_asin(float x) { return 1.57079633f - fiber::fast_acos(x); }

// the normalised Gaussian of variance v at x
inline float gauss(float x, float v) { return fast_exp(-0.5f * x * x / v) * (1.f / std::sqrt(6.28318531f * v)); }

template <bool Positional>
void directions(const LightParams& Lp, const float* __restrict px, const float* __restrict py,
                const float* __restrict pz, size_t n, float* __restrict lx, float* __restrict ly, float* __restrict lz,
                float* __restrict fall) {
    for (size_t i = 0; i < n; ++i) light_at<Positional>(Lp, px[i], py[i], pz[i], lx[i], ly[i], lz[i], fall[i]);
}

DirRows rows3(const float* x, const float* y, const float* z, size_t at) { return {x + at, y + at, z + at, 1}; }
RgbRows rgb3(float* r, float* g, float* b, size_t at) { return {r + at, g + at, b + at, 1}; }

}  // namespace

void FiberBatch::grow() {
    const size_t cap = std::max<size_t>(1024, 2 * cap_), stride = cap + 16;
    std::vector<float> in(size_t(kFields) * stride);
    for (int f = 0; f < kFields; ++f) std::copy_n(field(f), n_, in.data() + size_t(f) * stride);
    in_.swap(in);
    cap_ = cap;
}

void FiberBatch::push(Vec3 p, Vec3 T, Vec3 n, float depth, Vec3 c, const VertexMaterial& m) {
    if (n_ == cap_) grow();
    float* a = in_.data() + n_;
    const size_t C = stride();
    a[PX * C] = p.x, a[PY * C] = p.y, a[PZ * C] = p.z;
    a[TX * C] = T.x, a[TY * C] = T.y, a[TZ * C] = T.z;
    a[NX * C] = n.x, a[NY * C] = n.y, a[NZ * C] = n.z;
    a[DEPTH * C] = std::isfinite(depth) ? std::clamp(depth, 0.f, 1.f) : 0.f;  // as VertexBatch
    a[CR * C] = c.x, a[CG * C] = c.y, a[CB * C] = c.z;
    a[OPTICAL * C] = m.optical, a[DENSITY * C] = m.density;
    uint32_t strand = 0;
    if (m.fiber_lobe_color || m.fiber_random != 0.f) {  // a strand with its own controls
        const FiberStrand s{m.fiber_lobe_color, m.fiber_random};
        if (strands_.empty() || strands_.back() != s) strands_.push_back(s);
        strand = uint32_t(strands_.size());
    }
    model_.push_back({m.fiber, strand, m.fiber_color});
    ++n_;
}

std::vector<FiberBatch::Run> FiberBatch::runs() const {
    std::vector<Run> out;
    for (size_t i = 0; i < n_; ++i) {
        const Model& m = model_[i];
        if (out.empty() || out.back().model != m.model || out.back().from_color != m.from_color ||
            model_[i - 1].strand != m.strand)
            out.push_back({i, i + 1, m.model, m.from_color, m.strand ? strands_[m.strand - 1] : FiberStrand{}});
        else
            out.back().end = i + 1;
    }
    return out;
}

void FiberBatch::absorption_from_color(const std::vector<Run>& runs) {
    const float* col[3] = {field(CR), field(CG), field(CB)};
    float* sig[3] = {scratch(SR), scratch(SG), scratch(SB)};
    for (const Run& run : runs) {
        if (!run.from_color) continue;
        const float inv = 1.f / fiber_color_scale(run.model->params().radial_roughness);
        for (int c = 0; c < 3; ++c) {
            const float* __restrict v = col[c];
            float* __restrict s = sig[c];
            for (size_t i = run.begin; i < run.end; ++i) {  // Chiang's inversion, the colour within [1e-4, 1]
                const float x = fast_log(std::min(std::max(v[i], 1e-4f), 1.f)) * inv;
                s[i] = x * x;
            }
        }
    }
}

void FiberBatch::mass_color(const std::vector<Run>& runs) {
    const float* col[3] = {field(CR), field(CG), field(CB)};
    float* mass[3] = {scratch(MR), scratch(MG), scratch(MB)};
    for (const Run& run : runs) {
        const float k = fiber_color_scale(run.model->params().radial_roughness);
        for (int c = 0; c < 3; ++c) {
            float* __restrict o = mass[c];
            if (run.from_color) {  // the colour the inversion started from
                const float* __restrict v = col[c];
                for (size_t i = run.begin; i < run.end; ++i) o[i] = std::min(std::max(v[i], 1e-4f), 1.f);
            } else {  // Chiang's relation forwards: c = exp(-k sqrt(sigma_a))
                const float own = std::exp(-k * std::sqrt(std::max(run.model->lobes().sigma_a[c], 0.f)));
                for (size_t i = run.begin; i < run.end; ++i) o[i] = own;
            }
        }
    }
}

void FiberBatch::light_directions(const LightParams& Lp) {
    if (Lp.kind == LightKind::Distant)
        directions<false>(Lp, field(PX), field(PY), field(PZ), n_, scratch(LX), scratch(LY), scratch(LZ), scratch(FALL));
    else
        directions<true>(Lp, field(PX), field(PY), field(PZ), n_, scratch(LX), scratch(LY), scratch(LZ), scratch(FALL));
}

void FiberBatch::shade_light(const VertexBatch::Context& ctx, const std::vector<Run>& runs, const LightParams& Lp) {
    const ShadowInputs sh{field(PX), field(PY), field(PZ), field(NX), field(NY), field(NZ), field(DEPTH),
                          field(OPTICAL), field(DENSITY), field(TX), field(TY), field(TZ)};
    light_attenuation(ctx.shadow, Lp, sh, n_, scratch(ATT), scratch(TAU));
    light_directions(Lp);
    // S per run from its model's tables, and the forward / back fractions at the light's angle
    for (const Run& run : runs) {
        const size_t b = run.begin, len = run.end - run.begin;
        const SigmaRows sigma = run.from_color ? SigmaRows{scratch(SR) + b, scratch(SG) + b, scratch(SB) + b, 1}
                                               : SigmaRows{};
        const DirRows t = rows3(field(TX), field(TY), field(TZ), b), l = rows3(scratch(LX), scratch(LY), scratch(LZ), b);
        run.model->evaluate(t, l, rows3(scratch(EX), scratch(EY), scratch(EZ), b), len,
                            rgb3(scratch(QR), scratch(QG), scratch(QB), b), fiber::kLobesAll, sigma, run.strand);
        run.model->scatter_fractions(t, l, len, rgb3(scratch(FR), scratch(FG), scratch(FB), b),
                                     rgb3(scratch(BR), scratch(BG), scratch(BB), b), sigma);
    }
    const float* __restrict tx = field(TX);
    const float* __restrict ty = field(TY);
    const float* __restrict tz = field(TZ);
    const float* __restrict lx = scratch(LX);
    const float* __restrict ly = scratch(LY);
    const float* __restrict lz = scratch(LZ);
    const float* __restrict ex = scratch(EX);
    const float* __restrict ey = scratch(EY);
    const float* __restrict ez = scratch(EZ);
    const float* __restrict fall = scratch(FALL);
    const float* __restrict att = scratch(ATT);
    const float* __restrict tau = scratch(TAU);
    const float* q[3] = {scratch(QR), scratch(QG), scratch(QB)};
    const float* alb[3] = {scratch(AR), scratch(AG), scratch(AB)};
    const float* fwd[3] = {scratch(FR), scratch(FG), scratch(FB)};
    const float* bwd[3] = {scratch(BR), scratch(BG), scratch(BB)};
    const float* mass[3] = {scratch(MR), scratch(MG), scratch(MB)};
    float* out[3] = {r_.data(), g_.data(), b_.data()};
    const float rad[3] = {Lp.radiance.x, Lp.radiance.y, Lp.radiance.z};
    float* __restrict spread = scratch(G);
    for (const Run& run : runs) {
        const float v_f = run.model->lobes().v_forward;
        for (size_t i = run.begin; i < run.end; ++i) {  // g(theta_i + theta_o; v_TT (1 + tau)) / (2 pi)
            const float si = clamp_unit(tx[i] * lx[i] + ty[i] * ly[i] + tz[i] * lz[i]);
            const float so = clamp_unit(tx[i] * ex[i] + ty[i] * ey[i] + tz[i] * ez[i]);
            const float x = fast_asin(si) + fast_asin(so);  // off the mirror cone theta_i = -theta_o
            spread[i] = kInv2Pi * gauss(x, v_f * (1.f + tau[i]));
        }
    }
    for (int c = 0; c < 3; ++c) {
        const float* __restrict S = q[c];
        const float* __restrict A = alb[c];
        const float* __restrict af = fwd[c];
        const float* __restrict ab = bwd[c];
        const float* __restrict cm = mass[c];
        float* __restrict o = out[c];
        const float L = rad[c];
        for (size_t i = 0; i < n_; ++i) {
            const float a = af[i] + ab[i] * cm[i];  // the per-crossing transmittance
            const float scattered = kFiberForwardDensity * std::max(0.f, fast_exp(-tau[i] * (1.f - a)) - att[i]);
            const float back = kFiberBackDensity * A[i] * cm[i] * kInv2Pi;  // S_b
            o[i] += L * fall[i] * (att[i] * (S[i] + back) + scattered * (A[i] * spread[i] + back));
        }
    }
}

void FiberBatch::cone_visibility(const VertexBatch::Context& ctx, const LightParams& dome) {
    const ShadowInputs sh{field(PX), field(PY), field(PZ), field(NX), field(NY), field(NZ), field(DEPTH),
                          field(OPTICAL), field(DENSITY), field(TX), field(TY), field(TZ)};
    const float* t[3] = {field(TX), field(TY), field(TZ)};
    const float* e[3] = {scratch(EX), scratch(EY), scratch(EZ)};
    cone_attenuation(ctx.shadow, dome, sh, t, e, n_, scratch(V));
}

void FiberBatch::shade_dome(const VertexBatch::Context& ctx, const LightParams& Lp) {
    cone_visibility(ctx, Lp);
    const float* __restrict vis = scratch(V);
    const float* alb[3] = {scratch(AR), scratch(AG), scratch(AB)};
    const float* mass[3] = {scratch(MR), scratch(MG), scratch(MB)};
    float* out[3] = {r_.data(), g_.data(), b_.data()};
    const float rad[3] = {Lp.radiance.x, Lp.radiance.y, Lp.radiance.z};
    for (int c = 0; c < 3; ++c) {
        const float* __restrict A = alb[c];
        const float* __restrict cm = mass[c];
        float* __restrict o = out[c];
        const float L = rad[c];
        for (size_t i = 0; i < n_; ++i) o[i] += L * A[i] * (vis[i] + (1.f - vis[i]) * cm[i]);
    }
}

void FiberBatch::shade(const VertexBatch::Context& ctx) {
    const FlushDenormals ftz;
    const size_t n = n_;
    tmp_.resize(size_t(kScratch) * (n + 16));
    for (std::vector<float>* a : {&r_, &g_, &b_, &key_}) a->assign(n, 0.f);
    std::fill(key_.begin(), key_.end(), 1.f);
    if (n == 0) return;
    // the direction to the eye (orthographic: +Z everywhere)
    {
        const float* __restrict px = field(PX);
        const float* __restrict py = field(PY);
        const float* __restrict pz = field(PZ);
        float* __restrict ex = scratch(EX);
        float* __restrict ey = scratch(EY);
        float* __restrict ez = scratch(EZ);
        const float persp = ctx.ortho ? 0.f : 1.f;
        for (size_t i = 0; i < n; ++i) {
            const Vec3 e = normalize_or(Vec3{-px[i] * persp, -py[i] * persp, -pz[i] * persp + (1.f - persp)},
                                        Vec3{0.f, 0.f, 1.f});
            ex[i] = e.x, ey[i] = e.y, ez[i] = e.z;
        }
    }
    const std::vector<Run> rs = runs();
    absorption_from_color(rs);
    mass_color(rs);
    // the albedo towards the eye: the dome's and the scattered light's response
    for (const Run& run : rs) {
        const size_t b = run.begin;
        const SigmaRows sigma = run.from_color ? SigmaRows{scratch(SR) + b, scratch(SG) + b, scratch(SB) + b, 1}
                                               : SigmaRows{};
        run.model->albedo(rows3(field(TX), field(TY), field(TZ), b), rows3(scratch(EX), scratch(EY), scratch(EZ), b),
                          run.end - b, rgb3(scratch(AR), scratch(AG), scratch(AB), b), fiber::kLobesAll, sigma,
                          run.strand);
    }
    bool key_done = false;
    for (const LightParams& Lp : *ctx.lights) {
        if (Lp.kind == LightKind::Dome) {
            shade_dome(ctx, Lp);
            continue;
        }
        shade_light(ctx, rs, Lp);
        if (!key_done) std::copy_n(scratch(ATT), n, key_.data());
        key_done = true;
    }
}

}  // namespace hairusd
