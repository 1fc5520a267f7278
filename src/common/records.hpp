// The records the core's stages share across folders: the view (common/view.hpp), the lights in
// camera space, and what each stage counts (scene filters, tessellation, skin shadow). The raster's
// counts stay with the raster (raster/raster_options.hpp). The bindings expose these as typed classes.
#pragma once
#include <cstdint>

#include "common/vec3.hpp"
#include "common/view.hpp"

namespace hairusd {

// One light sample (hairusd/render/lights.py turns each authored UsdLux light into a few): distant,
// a point of a sphere/rect/disk/cylinder light's surface, or the dome's ambient term.
enum class LightKind : int { Distant = 0, Sphere = 1, Rect = 2, Disk = 3, Dome = 4, Cylinder = 5 };

struct LightParams {
    LightKind kind = LightKind::Distant;
    Vec3 direction;  // distant: unit vector towards the light; rect/disk: emission axis; cylinder: its axis
    Vec3 position;   // camera space
    Vec3 radiance;   // colour * intensity * 2^exposure (per unit area when normalized)
    float area = 1.f;  // the sample's share of the emitter's projected area (for the solid angle)
    int group = 0;   // which authored light the sample belongs to (0: the key light)
    bool shadow = true;  // false: the light's inputs:shadow:enable is off (never attenuated)
    // shaping (UsdLux ShapingAPI) of sphere/rect/disk samples, in the cosine c between the emission
    // axis (direction) and the emission towards the point: the cone's smoothstep of
    // (c - cone_lo) * cone_scale (unshaped: -3, 1, i.e. 1 everywhere), times |c|^focus for rect/disk
    float cone_lo = -3.f, cone_scale = 1.f, focus = 0.f;
};

// Tessellation (tessellate/ribbons.hpp), summed over the curves of one call.
struct TessellateStats {
    int64_t curves_drawn = 0, samples = 0, segments = 0, clipped_samples = 0;
    int64_t curves_occluded = 0;  // wholly behind the occluder: never shaded
    int64_t curves_occluded_early = 0;  // of those, found from the control points' box alone (no samples)

    TessellateStats& operator+=(const TessellateStats& s) {
        curves_drawn += s.curves_drawn, samples += s.samples, segments += s.segments;
        clipped_samples += s.clipped_samples, curves_occluded += s.curves_occluded;
        curves_occluded_early += s.curves_occluded_early;
        return *this;
    }
};

// One scene filter's pass over one prim's curves (filters/filters.hpp).
struct FilterStats {
    int64_t dropped = 0;          // hairs this filter dropped (weight > 0 before, 0 after)
    int64_t faded = 0;            // hairs left with 0 < factor < 1
    int64_t no_data = 0;          // cull: hairs without a usable normal (left as they were)
    double fraction_sum = 0.0;    // lod: sum of f over the hairs it judged
    int64_t judged = 0;           // hairs with weight > 0 on entry

    FilterStats& operator+=(const FilterStats& s) {
        dropped += s.dropped, faded += s.faded, no_data += s.no_data;
        fraction_sum += s.fraction_sum, judged += s.judged;
        return *this;
    }
};

// The skin-normal self-shadow model's figures for one prim (shading/skin_shadow.hpp).
struct SkinShadowStats {
    double scale = 1.0;             // optical depth at depth 1 (the root), >= 1e-6
    double root_density = 0.0;      // roots per unit area (object space)
    double mean_hair_area = 0.0;    // mean over hairs of length x mean width (object space)
    double mean_root_spacing = 0.0; // mean nearest-root distance of the sampled roots
    double skin_radius = 0.0;       // 1 / the mean curvature used (inf: flat)
    double mean_height = 0.0;       // mean of the hairs' greatest height above their roots, along the normal
    int64_t skin_normal_curves = 0;    // normal from root_normals
    int64_t segment_normal_curves = 0; // normal from the first non-degenerate segment
    int64_t fallback_curves = 0;       // no usable direction: (0, 0, 1)
};

}  // namespace hairusd
