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

// The dome's visibility as a whole at vertices with unit tangents t and eye directions e (rows of
// stride 1), into vis, where no map faces are weighed (dome_face_map null):
//  - the sphere model: its transmittance averaged over four directions on each vertex's specular cone
//    theta_i = -theta_o (the fibre's response lies on the cone; its azimuth taken as uniform);
//  - otherwise (the reference volume, none, a bake of exact fractions, a dome whose shadows are off, a
//    map without faces): the dome's occlusion (dome_attenuation's).
void dome_visibility_whole(const ShadowContext& ctx, const LightParams& dome, const ShadowInputs& in,
                           const float* const t[3], const float* const e[3], size_t n, float* vis);

// Each vertex's light fraction in one face of the dome's map (face[i], a fibre receiver), into out: the
// faces that a shader weighs per vertex (the fibre model's dome term, shading/fiber_shading.hpp).
void dome_face_fractions(const DeepShadowMap& map, const uint16_t* face, const ShadowInputs& in, size_t n, float* out);

// The dome's deep shadow map when a shader can weigh its faces (an averaged map with faces), else null.
const DeepShadowMap* dome_face_map(const ShadowContext& ctx, const LightParams& dome);

}  // namespace hairusd
