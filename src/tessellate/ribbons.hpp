// Tessellation of curves into camera-facing ribbons, shaded at their vertices.
//
// Each curve becomes strips of screen-space vertices (x, y in pixels, depth,
// half-width in pixels); consecutive vertices of a strip bound one trapezoid.
// Subdivision is adaptive (Neulander & van de Panne): a cubic segment is split
// until its projected deviation from the chord is below a tolerance in pixels,
// so straight or small hairs get few pieces. Shading (Kajiya-Kay with the
// sphere self-shadow model) is evaluated per vertex, as the seed does.
#pragma once
#include <cstdint>
#include <vector>

#include "common/ribbon_buffer.hpp"
#include "common/view.hpp"
#include "curves/curves.hpp"
#include "raster/mesh_layer.hpp"
#include "shading/kajiya_kay.hpp"
#include "shading/shadow_volume.hpp"
#include "shading/vertex_shading.hpp"

namespace hairusd {

struct HairShading {
    KajiyaKay kk;
    Vec3 specular_color{1, 1, 1};
    float shadow_density = 1.f;
    float self_shadow_scale = 1.f;
};

struct HairInput {
    Topology topo;
    const float* points = nullptr;  // object space (N, 3)
    const int32_t* counts = nullptr;
    size_t curves = 0;
    double to_camera[16];  // row-vector convention: p_cam = [p, 1] * M
    PrimvarView widths, color, opacity, normals;  // values == nullptr when absent
    const float* ss_normal = nullptr;  // (N, 3) object space, or null
    const float* ss_depth = nullptr;   // (N,)
    const float* curve_shading = nullptr;  // optional (C, 8): kd ks exp spec_rgb density width_scale
    // optional hairtype attributes along the strand, per curve: S colour and So opacity samples
    // root -> tip (Catmull-Rom between them); they override color/opacity when given
    const float* strand_color = nullptr;    // (C, S, 3)
    // optional per-curve results of the scene filters: opacity weight in [0, 1] (0: not drawn)
    // and a width multiplier (LOD thickness boost)
    const float* curve_weight = nullptr;       // (C,)
    // reference self-shadowing: when set, attenuation is counted through this volume of the
    // actual strands (camera space) instead of the baked sphere model
    const ShadowVolume* shadow_volume = nullptr;
    // occlusion culling: a hair wholly behind this opaque layer is dropped before it is shaded
    const MeshLayer* occluder = nullptr;
    const float* curve_width_scale = nullptr;  // (C,)
    int color_samples = 0;
    const float* strand_opacity = nullptr;  // (C, So)
    int opacity_samples = 0;
    // optional per-hairtype tables, a row per hairtype (the per-curve arrays above win where given):
    // curve c takes row hairtype_row[c], so that the curves need not each carry a copy (80 MB of
    // fresh pages for 1M hairs, written on one core)
    const int32_t* hairtype_row = nullptr;     // (C,), each in [0, rows of the tables)
    const float* hairtype_shading = nullptr;   // (R, 8), as curve_shading
    const float* hairtype_color = nullptr;     // (R, S, 3), S = color_samples
    const float* hairtype_opacity = nullptr;   // (R, So), So = opacity_samples
    HairShading shading;
    float width_scale = 1.f;
    float fallback_width = 0.f;  // world width when none is authored (0: min_width_px applies)
    float tolerance_px = 0.5f;
    float max_piece_px = 16.f;  // adaptive: pieces no longer than this on screen (per-vertex shading)
    float min_width_px = 0.f;  // thinner hair is widened to this and its opacity lowered in proportion
    int max_subdivisions = 64;
    bool adaptive = true;
    int fixed_subdivisions = 8;  // when !adaptive
    int32_t id_base = 0;
};

struct TessellateStats {
    int64_t curves_drawn = 0, samples = 0, segments = 0, clipped_samples = 0;
    int64_t curves_occluded = 0;  // wholly behind the occluder: never shaded
    int64_t curves_occluded_early = 0;  // of those, found from the control points' box alone (no samples)
};

void tessellate_and_shade(const HairInput& in, const ViewParams& view, const std::vector<LightParams>& lights,
                          Ribbons& out, TessellateStats& stats);

}  // namespace hairusd
