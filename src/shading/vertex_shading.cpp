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

enum class Attenuation { None, Sphere, Given };

struct Inputs {
    const float *px, *py, *pz, *tx, *ty, *tz, *nx, *ny, *nz, *depth, *cr, *cg, *cb;
    const float *kd, *ks, *exponent, *sr, *sg, *sb, *optical, *te, *se;
};

// One light's Kajiya-Kay diffuse and specular, added to r, g, b. att: the attenuation towards the
// light, computed here by the sphere model, 1 (None), or given (the reference's volume).
template <bool Positional>
void shade_light(const LightParams Lp, Attenuation mode, const Inputs& in, size_t n, float* __restrict att,
                 float* __restrict r, float* __restrict g, float* __restrict b) {
    const float* __restrict px = in.px;
    const float* __restrict py = in.py;
    const float* __restrict pz = in.pz;
    const float* __restrict tx = in.tx;
    const float* __restrict ty = in.ty;
    const float* __restrict tz = in.tz;
    if (mode == Attenuation::Sphere) {  // penetration from depth d along the self-shadow normal
        const float* __restrict nx = in.nx;
        const float* __restrict ny = in.ny;
        const float* __restrict nz = in.nz;
        const float* __restrict depth = in.depth;
        const float* __restrict optical = in.optical;
        for (size_t i = 0; i < n; ++i) {
            float lx, ly, lz, fall;
            light_at<Positional>(Lp, px[i], py[i], pz[i], lx, ly, lz, fall);
            att[i] = fast_exp(-optical[i] * sphere_penetration({nx[i], ny[i], nz[i]}, {lx, ly, lz}, depth[i]));
        }
    } else if (mode == Attenuation::None) {
        for (size_t i = 0; i < n; ++i) att[i] = 1.f;
    }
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

// The dome: ambient diffuse, attenuated by exp(-optical * depth) (Sphere), 1, or att (Given).
void shade_dome(Vec3 rad, Attenuation mode, const Inputs& in, size_t n, float* __restrict att, float* __restrict r,
                float* __restrict g, float* __restrict b) {
    const float* __restrict depth = in.depth;
    const float* __restrict optical = in.optical;
    const float* __restrict kd = in.kd;
    const float* __restrict cr = in.cr;
    const float* __restrict cg = in.cg;
    const float* __restrict cb = in.cb;
    if (mode == Attenuation::Sphere)
        for (size_t i = 0; i < n; ++i) att[i] = fast_exp(-optical[i] * depth[i]);
    else if (mode == Attenuation::None)
        for (size_t i = 0; i < n; ++i) att[i] = 1.f;
    for (size_t i = 0; i < n; ++i) {
        const float w = kd[i] * att[i];
        r[i] += rad.x * cr[i] * w;
        g[i] += rad.y * cg[i] * w;
        b[i] += rad.z * cb[i] * w;
    }
}

}  // namespace

void VertexBatch::grow() {
    const size_t cap = std::max<size_t>(1024, 2 * cap_), stride = cap + 16;
    std::vector<float> in(size_t(kFields) * stride);
    for (int f = 0; f < kFields; ++f) std::copy_n(field(f), n_, in.data() + size_t(f) * stride);
    in_.swap(in);
    cap_ = cap;
}

void VertexBatch::push(Vec3 p, Vec3 T, Vec3 n, float depth, Vec3 c, const VertexMaterial& m) {
    if (n_ == cap_) grow();
    float* a = in_.data() + n_;
    const size_t C = stride();
    a[PX * C] = p.x, a[PY * C] = p.y, a[PZ * C] = p.z;
    a[TX * C] = T.x, a[TY * C] = T.y, a[TZ * C] = T.z;
    a[NX * C] = n.x, a[NY * C] = n.y, a[NZ * C] = n.z;
    // the sphere model's depth: non-finite reads as the surface (0)
    a[DEPTH * C] = std::isfinite(depth) ? std::clamp(depth, 0.f, 1.f) : 0.f;
    a[CR * C] = c.x, a[CG * C] = c.y, a[CB * C] = c.z;
    a[KD * C] = m.kd, a[KS * C] = m.ks, a[EXPONENT * C] = m.exponent;
    a[SR * C] = m.specular_color.x, a[SG * C] = m.specular_color.y, a[SB * C] = m.specular_color.z;
    a[OPTICAL * C] = m.optical, a[DENSITY * C] = m.density;
    ++n_;
}

void VertexBatch::shade(const Context& ctx) {
    const FlushDenormals ftz;
    const size_t n = size();
    for (std::vector<float>* a : {&te_, &se_, &att_, &r_, &g_, &b_, &key_}) a->resize(n);
    const Inputs in{field(PX), field(PY), field(PZ), field(TX), field(TY), field(TZ), field(NX), field(NY),
                    field(NZ), field(DEPTH), field(CR), field(CG), field(CB), field(KD), field(KS), field(EXPONENT),
                    field(SR), field(SG), field(SB), field(OPTICAL), te_.data(), se_.data()};
    const float* density = field(DENSITY);
    float *att = att_.data(), *r = r_.data(), *g = g_.data(), *b = b_.data(), *key = key_.data();
    view_terms(in, n, ctx.ortho, te_.data(), se_.data());
    std::fill(r, r + n, 0.f);
    std::fill(g, g + n, 0.f);
    std::fill(b, b + n, 0.f);
    std::fill(key, key + n, 1.f);
    const ShadowVolume* vol = ctx.volume;
    const Attenuation ctx_mode = vol ? Attenuation::Given : ctx.baked ? Attenuation::Sphere : Attenuation::None;
    bool key_done = false;
    for (const LightParams& Lp : *ctx.lights) {
        // deep shadow maps: the light's transmittance at each vertex from its map, given to the terms
        const size_t li = size_t(&Lp - ctx.lights->data());
        const int mi = ctx.light_map && li < ctx.light_map->size() ? (*ctx.light_map)[li] : -1;
        const DeepShadowMap* map = mi >= 0 && size_t(mi) < ctx.shadow_maps->size() ? (*ctx.shadow_maps)[size_t(mi)] : nullptr;
        if (map) map->light_fraction_batch(in.px, in.py, in.pz, in.tx, in.ty, in.tz, n, att, Receiver::Fibre);
        const Attenuation mode = map ? Attenuation::Given : ctx_mode;
        if (Lp.kind == LightKind::Dome) {  // ambient, occluded by the depth below the hair's surface
            if (vol && !map && Lp.shadow) {  // reference: the mean transmittance over the sphere
                const std::vector<Vec3>& dirs = *ctx.dome_dirs;
                for (size_t i = 0; i < n; ++i) {
                    float occ = 0.f;
                    for (const Vec3& d : dirs)
                        occ += std::exp(-density[i] * vol->optical_depth({in.px[i], in.py[i], in.pz[i]}, d, ctx.volume_skip));
                    att[i] = occ / float(dirs.size());
                }
            }
            shade_dome(Lp.radiance, Lp.shadow ? mode : Attenuation::None, in, n, att, r, g, b);
            continue;
        }
        const bool is_key = !key_done;
        key_done = true;
        const Attenuation lmode = Lp.shadow ? mode : Attenuation::None;  // inputs:shadow:enable off: unshadowed
        if (vol && !map && lmode == Attenuation::Given) {  // reference: the optical depth through the strands
            for (size_t i = 0; i < n; ++i) {
                float lx, ly, lz, fall;
                if (Lp.kind == LightKind::Distant) light_at<false>(Lp, in.px[i], in.py[i], in.pz[i], lx, ly, lz, fall);
                else light_at<true>(Lp, in.px[i], in.py[i], in.pz[i], lx, ly, lz, fall);
                att[i] = std::exp(-density[i] * vol->optical_depth({in.px[i], in.py[i], in.pz[i]}, {lx, ly, lz}, ctx.volume_skip));
            }
        }
        if (Lp.kind == LightKind::Distant) shade_light<false>(Lp, lmode, in, n, att, r, g, b);
        else shade_light<true>(Lp, lmode, in, n, att, r, g, b);
        if (is_key) std::copy(att, att + n, key);
    }
}

}  // namespace hairusd
