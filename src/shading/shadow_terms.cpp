// The shadow transmittance towards a light (see shadow_terms.hpp). The loops run over the batch's
// arrays and vectorise (fast_exp); the reference volume's march is one call per vertex.
#include "shading/shadow_terms.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "common/fastmath.hpp"
#include "shading/kajiya_kay.hpp"
#include "shading/light_at.hpp"
#include "shading/shadow_volume.hpp"
#include "shadow/deep_shadow_map.hpp"

namespace hairusd {
namespace {

// the sphere model: penetration from depth d along the self-shadow normal
template <bool Positional>
void sphere_attenuation(const LightParams& Lp, const ShadowInputs& in, size_t n, float* __restrict att,
                        float* __restrict tau) {
    const float* __restrict px = in.px;
    const float* __restrict py = in.py;
    const float* __restrict pz = in.pz;
    const float* __restrict nx = in.nx;
    const float* __restrict ny = in.ny;
    const float* __restrict nz = in.nz;
    const float* __restrict depth = in.depth;
    const float* __restrict optical = in.optical;
    for (size_t i = 0; i < n; ++i) {
        float lx, ly, lz, fall;
        light_at<Positional>(Lp, px[i], py[i], pz[i], lx, ly, lz, fall);
        const float od = optical[i] * sphere_penetration({nx[i], ny[i], nz[i]}, {lx, ly, lz}, depth[i]);
        att[i] = fast_exp(-od);
        if (tau) tau[i] = od;
    }
}

template <bool Positional>
void volume_attenuation(const ShadowContext& ctx, const LightParams& Lp, const ShadowInputs& in, size_t n,
                        float* att, float* tau) {
    for (size_t i = 0; i < n; ++i) {
        float lx, ly, lz, fall;
        light_at<Positional>(Lp, in.px[i], in.py[i], in.pz[i], lx, ly, lz, fall);
        const float od = in.density[i] * ctx.volume->optical_depth({in.px[i], in.py[i], in.pz[i]}, {lx, ly, lz},
                                                                   ctx.volume_skip);
        att[i] = std::exp(-od);
        if (tau) tau[i] = od;
    }
}

void unshadowed(size_t n, float* att, float* tau) {
    for (size_t i = 0; i < n; ++i) att[i] = 1.f;
    if (tau)
        for (size_t i = 0; i < n; ++i) tau[i] = 0.f;
}

// A worker's last map lookup: the samples of one area light share one map (render/shadow_maps.py
// map_lights), and a shader asks for each sample in turn at the same vertices, so that a lookup
// repeats the previous one exactly when the map (and its version), the vertices' positions and their
// tangents are the same: it is then copied, not looked up again (the inputs are compared by value, not
// by address, as a batch's arrays are reused for the next batch).
class MapMemo {
public:
    // True (and att filled) when map's lookup at in's n vertices is the one kept.
    bool recall(const DeepShadowMap& map, const ShadowInputs& in, size_t n, float* att) const {
        if (&map != map_ || map.version() != version_ || n != n_) return false;
        const float* const cur[6] = {in.px, in.py, in.pz, in.tx, in.ty, in.tz};
        for (int c = 0; c < 6; ++c)
            if (std::memcmp(cur[c], key_.data() + c * n, n * sizeof(float)) != 0) return false;
        std::copy_n(att_.data(), n, att);
        return true;
    }
    void keep(const DeepShadowMap& map, const ShadowInputs& in, size_t n, const float* att) {
        map_ = &map, version_ = map.version(), n_ = n;
        key_.resize(6 * n);
        const float* const cur[6] = {in.px, in.py, in.pz, in.tx, in.ty, in.tz};
        for (int c = 0; c < 6; ++c) std::copy_n(cur[c], n, key_.data() + c * n);
        att_.assign(att, att + n);
    }

private:
    const DeepShadowMap* map_ = nullptr;  // compared, never read through
    uint64_t version_ = 0;
    size_t n_ = 0;
    std::vector<float> key_, att_;
};

// The transmittance from a light's deep shadow map at each vertex (a fibre receiver: its tangent sets
// the bias), and its optical depth.
void map_attenuation(const DeepShadowMap& map, const ShadowInputs& in, size_t n, float* __restrict att,
                     float* __restrict tau) {
    thread_local MapMemo memo;
    if (!memo.recall(map, in, n, att)) {
        map.light_fraction_batch(in.px, in.py, in.pz, in.tx, in.ty, in.tz, n, att, Receiver::Fibre);
        memo.keep(map, in, n, att);
    }
    if (tau)
        for (size_t i = 0; i < n; ++i) tau[i] = -std::log(std::max(att[i], 1e-30f));
}

// The specular cone theta_i = -theta_o around unit tangent T for unit eye direction E: its four
// directions at phi = 0, pi / 2, pi, 3 pi / 2 (the cone: -(E.T) T + cos theta_o (cos phi u + sin phi w)).
void cone_directions(Vec3 T, Vec3 E, Vec3 out[4]) {
    const float so = clamp_unit(dot(E, T));
    const Vec3 En = E - T * so;
    const float co = length(En);
    const Vec3 u = normalize_or(En, normalize_or(cross(T, Vec3{0.f, 0.f, 1.f}), Vec3{1.f, 0.f, 0.f}));
    const Vec3 w = cross(T, u), along = T * -so;
    for (int k = 0; k < 4; ++k) {
        const float cu = k == 0 ? 1.f : k == 2 ? -1.f : 0.f, cw = k == 1 ? 1.f : k == 3 ? -1.f : 0.f;
        out[k] = along + (u * cu + w * cw) * co;
    }
}

// The sphere model's transmittance averaged over four directions on each vertex's specular cone.
void sphere_cone_visibility(const ShadowInputs& in, const float* const t[3], const float* const e[3], size_t n,
                            float* __restrict vis) {
    const float* __restrict tx = t[0];
    const float* __restrict ty = t[1];
    const float* __restrict tz = t[2];
    const float* __restrict ex = e[0];
    const float* __restrict ey = e[1];
    const float* __restrict ez = e[2];
    for (size_t i = 0; i < n; ++i) {
        const Vec3 T{tx[i], ty[i], tz[i]}, E{ex[i], ey[i], ez[i]}, nrm{in.nx[i], in.ny[i], in.nz[i]};
        Vec3 cone[4];
        cone_directions(T, E, cone);
        float sum = 0.f;
        for (const Vec3& d : cone) sum += fast_exp(-in.optical[i] * sphere_penetration(nrm, d, in.depth[i]));
        vis[i] = 0.25f * sum;
    }
}

}  // namespace

const DeepShadowMap* ShadowContext::map_of(const LightParams& Lp) const {
    if (!lights || !light_map || !shadow_maps || lights->empty()) return nullptr;
    const ptrdiff_t l = &Lp - lights->data();
    if (l < 0 || size_t(l) >= light_map->size()) return nullptr;
    const int m = (*light_map)[size_t(l)];
    return m >= 0 && size_t(m) < shadow_maps->size() ? (*shadow_maps)[size_t(m)] : nullptr;
}

void light_attenuation(const ShadowContext& ctx, const LightParams& Lp, const ShadowInputs& in, size_t n,
                       float* att, float* tau) {
    const bool positional = Lp.kind != LightKind::Distant;
    const DeepShadowMap* map = Lp.shadow ? ctx.map_of(Lp) : nullptr;
    if (!Lp.shadow) {
        unshadowed(n, att, tau);
    } else if (map) {
        map_attenuation(*map, in, n, att, tau);
    } else if (ctx.volume) {
        if (positional) volume_attenuation<true>(ctx, Lp, in, n, att, tau);
        else volume_attenuation<false>(ctx, Lp, in, n, att, tau);
    } else if (ctx.baked) {
        if (positional) sphere_attenuation<true>(Lp, in, n, att, tau);
        else sphere_attenuation<false>(Lp, in, n, att, tau);
    } else {
        unshadowed(n, att, tau);
    }
}

void dome_attenuation(const ShadowContext& ctx, const LightParams& dome, const ShadowInputs& in, size_t n,
                      float* __restrict att, float* __restrict tau) {
    const DeepShadowMap* map = dome.shadow ? ctx.map_of(dome) : nullptr;
    if (!dome.shadow) {
        unshadowed(n, att, tau);
    } else if (map) {  // the map's mean over the dome's directions
        map_attenuation(*map, in, n, att, tau);
    } else if (ctx.volume) {  // reference: the mean transmittance over the sphere
        const std::vector<Vec3>& dirs = *ctx.dome_dirs;
        for (size_t i = 0; i < n; ++i) {
            float occ = 0.f;
            for (const Vec3& d : dirs)
                occ += std::exp(-in.density[i] * ctx.volume->optical_depth({in.px[i], in.py[i], in.pz[i]}, d,
                                                                         ctx.volume_skip));
            att[i] = occ / float(dirs.size());
            if (tau) tau[i] = -std::log(std::max(att[i], 1e-30f));
        }
    } else if (ctx.baked) {  // occluded by the depth below the hair's surface
        const float* __restrict depth = in.depth;
        const float* __restrict optical = in.optical;
        for (size_t i = 0; i < n; ++i) att[i] = fast_exp(-optical[i] * depth[i]);
        if (tau)
            for (size_t i = 0; i < n; ++i) tau[i] = optical[i] * depth[i];
    } else {
        unshadowed(n, att, tau);
    }
}

const DeepShadowMap* dome_face_map(const ShadowContext& ctx, const LightParams& dome) {
    const DeepShadowMap* map = dome.shadow ? ctx.map_of(dome) : nullptr;
    return map && !map->faces().empty() && map->combine == DeepShadowMap::Combine::Average ? map : nullptr;
}

void dome_visibility_whole(const ShadowContext& ctx, const LightParams& dome, const ShadowInputs& in,
                           const float* const t[3], const float* const e[3], size_t n, float* vis) {
    const DeepShadowMap* map = dome.shadow ? ctx.map_of(dome) : nullptr;
    const bool faces = map && !map->faces().empty();
    if (dome.shadow && ctx.baked && !ctx.volume && !ctx.exact && !faces)
        sphere_cone_visibility(in, t, e, n, vis);
    else  // the dome's occlusion, as it stands
        dome_attenuation(ctx, dome, in, n, vis);
}

void dome_face_fractions(const DeepShadowMap& map, const uint16_t* face, const ShadowInputs& in, size_t n, float* out) {
    map.chosen_face_fractions(face, in.px, in.py, in.pz, in.tx, in.ty, in.tz, n, out);
}

}  // namespace hairusd
