// Batch shading of ribbon vertices (see vertex_shading.hpp). Each loop below runs over the
// batch's arrays without calls or branches that the compiler cannot turn into selects: the
// core is built with -fno-trapping-math and -fno-math-errno so that it may (CMakeLists.txt).
#include "shading/vertex_shading.hpp"

#include <algorithm>
#include <cmath>

#include "common/fastmath.hpp"
#include "shading/light_at.hpp"

namespace hairusd {
namespace {

struct Inputs {
    const float *px, *py, *pz, *tx, *ty, *tz, *cr, *cg, *cb;
    const float *kd, *ks, *exponent, *sr, *sg, *sb, *te, *se;
};

// One light's Kajiya-Kay diffuse and specular, added to r, g, b, attenuated by att (shadow_terms.hpp).
template <bool Positional>
void shade_light(const LightParams Lp, const Inputs& in, size_t n, const float* __restrict att,
                 float* __restrict r, float* __restrict g, float* __restrict b) {
    const float* __restrict px = in.px;
    const float* __restrict py = in.py;
    const float* __restrict pz = in.pz;
    const float* __restrict tx = in.tx;
    const float* __restrict ty = in.ty;
    const float* __restrict tz = in.tz;
    const float* __restrict te = in.te;
    const float* __restrict se = in.se;
    const float* __restrict kd = in.kd;
    const float* __restrict ks = in.ks;
    const float* __restrict exponent = in.exponent;
    const float* __restrict cr = in.cr;
    const float* __restrict cg = in.cg;
    const float* __restrict cb = in.cb;
    const float* __restrict sr = in.sr;
    const float* __restrict sg = in.sg;
    const float* __restrict sb = in.sb;
    const Vec3 rad = Lp.radiance;
    for (size_t i = 0; i < n; ++i) {
        float lx, ly, lz, fall;
        light_at<Positional>(Lp, px[i], py[i], pz[i], lx, ly, lz, fall);
        float diff, spec;
        kajiya_kay_terms(tx[i] * lx + ty[i] * ly + tz[i] * lz, te[i], se[i], exponent[i], diff, spec);
        const float w = fall * att[i], kdw = kd[i] * diff * w, ksw = ks[i] * spec * w;
        r[i] += rad.x * (kdw * cr[i] + ksw * sr[i]);
        g[i] += rad.y * (kdw * cg[i] + ksw * sg[i]);
        b[i] += rad.z * (kdw * cb[i] + ksw * sb[i]);
    }
}

// The cosine and sine of the angle between the tangent and the direction to the eye.
void view_terms(const Inputs& in, size_t n, bool ortho, float* __restrict te, float* __restrict se) {
    const float* __restrict px = in.px;
    const float* __restrict py = in.py;
    const float* __restrict pz = in.pz;
    const float* __restrict tx = in.tx;
    const float* __restrict ty = in.ty;
    const float* __restrict tz = in.tz;
    const float persp = ortho ? 0.f : 1.f;  // orthographic: the eye is along +Z everywhere
    for (size_t i = 0; i < n; ++i) {
        const Vec3 e = normalize_or(Vec3{-px[i], -py[i], -pz[i]}, Vec3{0.f, 0.f, 1.f});
        float c, sn;
        tangent_angle({tx[i], ty[i], tz[i]}, {e.x * persp, e.y * persp, e.z * persp + (1.f - persp)}, c, sn);
        te[i] = c;
        se[i] = sn;
    }
}

// The dome: ambient diffuse, attenuated by its occlusion att (shadow_terms.hpp).
void shade_dome(Vec3 rad, const Inputs& in, size_t n, const float* __restrict att, float* __restrict r,
                float* __restrict g, float* __restrict b) {
    const float* __restrict kd = in.kd;
    const float* __restrict cr = in.cr;
    const float* __restrict cg = in.cg;
    const float* __restrict cb = in.cb;
    for (size_t i = 0; i < n; ++i) {
        const float w = kd[i] * att[i];
        r[i] += rad.x * cr[i] * w;
        g[i] += rad.y * cg[i] * w;
        b[i] += rad.z * cb[i] * w;
    }
}

}  // namespace

void VertexBatch::push(Vec3 p, Vec3 T, Vec3 n, float depth, Vec3 c, const VertexMaterial& m) {
    float* a = cols_.push_common(n_, p, T, n, depth, c);
    const size_t C = cols_.stride();
    a[KD * C] = m.kd, a[KS * C] = m.ks, a[EXPONENT * C] = m.exponent;
    a[SR * C] = m.specular_color.x, a[SG * C] = m.specular_color.y, a[SB * C] = m.specular_color.z;
    a[OPTICAL * C] = m.optical, a[DENSITY * C] = m.density;
    ++n_;
}

void VertexBatch::shade(const Context& ctx) {
    const FlushDenormals ftz;
    const size_t n = size();
    for (std::vector<float>* a : {&te_, &se_, &att_, &r_, &g_, &b_, &key_}) a->resize(n);
    const Inputs in{field(PX), field(PY), field(PZ), field(TX), field(TY), field(TZ), field(CR), field(CG), field(CB),
                    field(KD), field(KS), field(EXPONENT), field(SR), field(SG), field(SB), te_.data(), se_.data()};
    const ShadowInputs sh{field(PX), field(PY), field(PZ), field(NX), field(NY), field(NZ), field(DEPTH),
                          field(OPTICAL), field(DENSITY), field(TX), field(TY), field(TZ)};
    float *att = att_.data(), *r = r_.data(), *g = g_.data(), *b = b_.data(), *key = key_.data();
    view_terms(in, n, ctx.ortho, te_.data(), se_.data());
    std::fill(r, r + n, 0.f);
    std::fill(g, g + n, 0.f);
    std::fill(b, b + n, 0.f);
    std::fill(key, key + n, 1.f);
    bool key_done = false;
    for (const LightParams& Lp : *ctx.lights) {
        if (Lp.kind == LightKind::Dome) {  // ambient, occluded by the depth below the hair's surface
            dome_attenuation(ctx.shadow, Lp, sh, n, att);
            shade_dome(Lp.radiance, in, n, att, r, g, b);
            continue;
        }
        const bool is_key = !key_done;
        key_done = true;
        light_attenuation(ctx.shadow, Lp, sh, n, att);
        if (Lp.kind == LightKind::Distant) shade_light<false>(Lp, in, n, att, r, g, b);
        else shade_light<true>(Lp, in, n, att, r, g, b);
        if (is_key) std::copy(att, att + n, key);
    }
}

}  // namespace hairusd
