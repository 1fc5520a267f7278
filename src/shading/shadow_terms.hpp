// The shadow transmittance towards a light at a batch of shading points: the one place that decides
// how much of a light reaches a hair vertex, for every shading model (Kajiya-Kay in
// shading/vertex_shading.hpp, the fibre model in shading/fiber_shading.hpp). Today's methods: none
// (1), the sphere model from the baked or skin-derived self-shadow normal and depth, or, for
// --reference, the optical depth through a shadow volume of the actual strands. Another method (deep
// shadow maps) is another branch of these functions.
//
// Besides the transmittance the functions give the optical depth tau behind it (att = exp(-tau)),
// which the fibre model's multiple scattering reads as the mean number of fibres crossed.
#pragma once
#include <cstddef>
#include <vector>

#include "common/records.hpp"
#include "common/vec3.hpp"

namespace hairusd {

class ShadowVolume;
class DeepShadowMap;

// How a call's vertices are shadowed, shared by its workers.
struct ShadowContext {
    bool baked = false;                    // the sphere model from (normal, depth)
    bool exact = false;                    // baked with exact fractions (HairInput.exact_self_shadow)
    const ShadowVolume* volume = nullptr;  // reference: through this volume instead
    float volume_skip = 0.f;               // world units of the shading point's own strand not counted
    const std::vector<Vec3>* dome_dirs = nullptr;  // reference: the dome's occlusion directions
    // deep shadow maps: light l of *lights (the call's) is attenuated by (*shadow_maps)[(*light_map)[l]]
    // (an index of -1, or none given: by the method above)
    const std::vector<LightParams>* lights = nullptr;
    const std::vector<const DeepShadowMap*>* shadow_maps = nullptr;
    const std::vector<int>* light_map = nullptr;

    // Lp's map (Lp an element of *lights), or null.
    const DeepShadowMap* map_of(const LightParams& Lp) const;
};

// A batch's per-vertex inputs to the shadow terms, arrays of n entries: camera-space position, the
// unit self-shadow normal and depth in [0, 1] (read when baked), the sphere model's optical-depth
// scale, the reference volume's extinction scale and the unit tangent (a shadow map's fibre bias).
struct ShadowInputs {
    const float *px, *py, *pz, *nx, *ny, *nz, *depth, *optical, *density, *tx, *ty, *tz;
};

// The transmittance towards the (non-dome) light Lp (an element of ctx.lights when maps are given) into
// att[0..n), and its optical depth into tau (when not null).
void light_attenuation(const ShadowContext& ctx, const LightParams& Lp, const ShadowInputs& in, size_t n,
                       float* att, float* tau = nullptr);

// The dome's occlusion (the mean transmittance over the sphere: its map's mean over its directions; the
// sphere model: exp(-optical x depth)) into att, and its optical depth into tau (when not null).
void dome_attenuation(const ShadowContext& ctx, const LightParams& dome, const ShadowInputs& in, size_t n, float* att,
                      float* tau = nullptr);

// The dome's visibility at each vertex along a few directions over the sphere, for a term that weights
// them (the fibre model's dome term weighs a map's faces by the fibre's response, looking up only the
// faces it weighs: dome_face_map below, shading/fiber_shading.hpp):
// direction k (dirs[k], camera space, unit) has visibility vis[k * n + i] at vertex i, and mean[i] is
// their mean. count 0: no directions, and mean is the dome's visibility as a whole.
struct DomeSamples {
    size_t count = 0;
    std::vector<Vec3> dirs;
    std::vector<float> vis, mean;
};

// Fills out for vertices with unit tangents t and eye directions e (rows of stride 1):
//  - the dome's deep shadow map (its faces averaged): its faces' directions and each
//    face's light fraction;
//  - the sphere model: count 0, and in mean the sphere model's transmittance averaged over four
//    directions on each vertex's specular cone theta_i = -theta_o (the fibre's response lies on the
//    cone; its azimuth taken as uniform);
//  - otherwise (the reference volume, none, a bake of exact fractions, a dome whose shadows are off, a
//    map without faces): count 0 and the dome's occlusion (dome_attenuation's) in mean.
void dome_samples(const ShadowContext& ctx, const LightParams& dome, const ShadowInputs& in, const float* const t[3],
                  const float* const e[3], size_t n, DomeSamples& out);

// The dome's deep shadow map when dome_samples takes its faces (an averaged map with faces), else null:
// a shader that weighs only some faces per vertex looks them up itself
// (DeepShadowMap::chosen_face_fractions).
const DeepShadowMap* dome_face_map(const ShadowContext& ctx, const LightParams& dome);

}  // namespace hairusd
